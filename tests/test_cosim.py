"""Co-simulation of a test plant FMU with the HinfController FMU; SSP; build script.

The plant is the TEST-ONLY ``tests/fixtures/LinearPlant.py``: a lightly damped two-mass
oscillator (masses m1, m2; springs ground-m1 and m1-m2), force F1 on m1 from the
controller, disturbance force F2 on m2 (exogenous), outputs x1, x2, v1, v2 (absolute).
The controller filters v1 (rate damping), feeds x1 back proportionally and integrates x2.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from fmpy.ssp.simulation import simulate_ssp
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from flexase.errors import InputError
from flexase.fmi.cosim import connect_by_name, cosimulate, read_csv, write_csv
from flexase.fmi.build import build_controller_fmu, build_pythonfmu
from flexase.fmi.ssp import build_ssp
from flexase.fmi.controller_file import save_controller

REPO = Path(__file__).resolve().parents[1]
PLANT_SCRIPT = REPO / "tests" / "fixtures" / "LinearPlant.py"

# ---- plant --------------------------------------------------------------------------
M1, M2, K1, K2, C1, C2 = 1.0, 0.5, 40.0, 20.0, 0.05, 0.05
AP = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
               [-(K1 + K2) / M1, K2 / M1, -(C1 + C2) / M1, C2 / M1],
               [K2 / M2, -K2 / M2, C2 / M2, -C2 / M2]])
BP = np.array([[0, 0], [0, 0], [1 / M1, 0], [0, 1 / M2]])
CP, DP = np.eye(4), np.zeros((4, 2))
UP0 = np.array([2.0, 0.0])                                     # trim forces F1, F2 [N]
_Q = np.linalg.solve([[K1 + K2, -K2], [-K2, K2]], UP0)         # static deflection [m]
YP0 = np.array([_Q[0], _Q[1], 0.0, 0.0])
XP0 = np.array([0.02, -0.01, 0.0, 0.1])                        # initial deviation
P_IN, P_IN_UNITS = ["F1", "F2"], ["N", "N"]
P_OUT, P_OUT_UNITS = ["x1", "x2", "v1", "v2"], ["m", "m", "m/s", "m/s"]

# ---- controller (inputs x1, v1, x2; output F1) --------------------------------------
A_F, G_V, K_P, K_I = 20.0, 8.0, 2.0, 30.0
AC = np.array([[-A_F, 0.0], [0.0, 0.0]])
BC = np.array([[0.0, A_F, 0.0], [0.0, 0.0, 1.0]])
CC = np.array([[-G_V, -K_I]])
DC = np.array([[-K_P, 0.0, 0.0]])
C_IN = ["x1", "v1", "x2"]
SEL = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0]], dtype=float)  # y -> controller input
YC0 = SEL @ YP0
UC0 = UP0[:1]

T_G, W_G = 1.0, 1.0  # 1-cos force pulse on m2: duration [s], amplitude [N]


def gust(t: float) -> float:
    return 0.5 * W_G * (1.0 - np.cos(2.0 * np.pi * t / T_G)) if 0.0 <= t < T_G else 0.0


def _save_plant(path: Path, **over) -> Path:
    d = dict(A=AP, B=BP, C=CP, D=DP, u0=UP0, y0=YP0, x0=XP0,
             input_names=np.array(P_IN), input_units=np.array(P_IN_UNITS),
             output_names=np.array(P_OUT), output_units=np.array(P_OUT_UNITS),
             divergence_limit=np.array(10.0))
    d.update(over)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **d)
    return path


@pytest.fixture(scope="session")
def plant_fmu(tmp_path_factory) -> Path:
    stage = tmp_path_factory.mktemp("plant_src")
    return build_pythonfmu(PLANT_SCRIPT, tmp_path_factory.mktemp("plant_fmu"),
                           [_save_plant(stage / "plant.npz")])


@pytest.fixture(scope="session")
def ctrl_npz(tmp_path_factory) -> Path:
    return save_controller(tmp_path_factory.mktemp("ctrl") / "two_mass.npz", AC, BC, CC, DC, UC0, YC0,
                           C_IN, ["m", "m/s", "m"], ["F1"], ["N"], description="two-mass test")


@pytest.fixture(scope="session")
def controller_fmu(ctrl_npz, tmp_path_factory) -> Path:
    return build_controller_fmu(ctrl_npz, tmp_path_factory.mktemp("ctrl_fmu"))


@pytest.fixture(scope="session")
def offset_controller_fmu(tmp_path_factory) -> Path:
    """The same controller, designed at x1 = trim + 1 mm."""
    stage = tmp_path_factory.mktemp("offset")
    npz = save_controller(stage / "offset.npz", AC, BC, CC, DC, UC0, YC0 + [1e-3, 0.0, 0.0],
                          C_IN, ["m", "m/s", "m"], ["F1"], ["N"])
    return build_controller_fmu(npz, stage / "fmu")


@pytest.fixture(scope="session")
def unstable_fmus(tmp_path_factory):
    """An unstable 1-state plant and a controller without authority (C = D = 0)."""
    stage = tmp_path_factory.mktemp("unstable")
    plant = _save_plant(stage / "plant.npz", A=np.array([[0.5]]), B=np.array([[0.0]]),
                        C=np.array([[1.0]]), D=np.array([[0.0]]), u0=np.array([0.0]),
                        y0=np.array([0.0]), x0=np.array([1.0]), input_names=np.array(["u"]),
                        input_units=np.array(["N"]), output_names=np.array(["y"]),
                        output_units=np.array(["m"]))
    ctrl = save_controller(stage / "null.npz", [[-1.0]], [[1.0]], [[0.0]], [[0.0]], [0.0], [0.0],
                           ["y"], ["m"], ["u"], ["N"])
    return (build_pythonfmu(PLANT_SCRIPT, stage / "p", [plant]),
            build_controller_fmu(ctrl, stage / "c"))


# ---- references -----------------------------------------------------------------------
def closed_loop_matrix() -> np.ndarray:
    b1 = BP[:, :1]
    return np.block([[AP + b1 @ DC @ SEL, b1 @ CC], [BC @ SEL, AC]])


def continuous_reference(t: np.ndarray) -> np.ndarray:
    """Plant outputs (absolute), shape (len(t), 4), of the continuous closed loop."""
    Acl = closed_loop_matrix()
    bw = np.concatenate([BP[:, 1], np.zeros(2)])
    s0 = np.concatenate([XP0, np.zeros(2)])
    sol = solve_ivp(lambda s, x: Acl @ x + bw * gust(s), (0.0, t[-1]), s0, method="DOP853",
                    t_eval=t, rtol=1e-12, atol=1e-14, max_step=0.01)
    return YP0 + sol.y[:4].T


def _zoh(A, B, h):
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    return E[:n, :n], E[:n, n:]


def gauss_seidel_reference(h: float, n: int, *, handshake: bool):
    """The exact discrete recursion that cosimulate must reproduce (plant first)."""
    Adp, Bdp = _zoh(AP, BP, h)
    Adc, Bdc = _zoh(AC, BC, h)
    x, z = XP0.copy(), np.zeros(2)
    y = YP0 + CP @ x
    y0c = SEL @ y if handshake else YC0
    u = UC0 + DC @ (SEL @ y - y0c)
    rows = [np.concatenate([y, u])]
    for k in range(n):
        x = Adp @ x + Bdp @ (np.array([u[0], gust(k * h)]) - UP0)
        y = YP0 + CP @ x
        z = Adc @ z + Bdc @ (SEL @ y - y0c)
        u = UC0 + CC @ z + DC @ (SEL @ y - y0c)
        rows.append(np.concatenate([y, u]))
    return np.array(rows)


# ---- tests ----------------------------------------------------------------------------
def test_closed_loop_is_stable_and_damped():
    eig = np.linalg.eigvals(closed_loop_matrix())
    assert np.all(eig.real < -0.5)
    assert np.max(np.linalg.eigvals(AP).real) > -0.1   # the open loop is lightly damped


def test_test_plant_validates(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_cosim_reproduces_exact_gauss_seidel_recursion(plant_fmu, controller_fmu):
    h, t_end = 0.02, 2.0
    res = cosimulate(plant_fmu, controller_fmu, step=h, t_end=t_end, gust={"F2": gust},
                     start_at_trim=False)
    assert res.completed and len(res) == 101
    ref = gauss_seidel_reference(h, 100, handshake=False)
    got = np.column_stack([res[n] for n in P_OUT + ["F1"]])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["F2"], [gust(t) for t in res.time], atol=0)
    assert res.units["x1"] == "m" and res.units["F1"] == "N" and res.units["time"] == "s"
    assert res.origin["F1"] == "controller output" and res.origin["v2"] == "plant output"
    assert res.operating_point["y0.x1"] == pytest.approx(YC0[0], abs=0)  # no handshake
    assert not np.any(res["diverged"])


def test_cosim_converges_first_order(plant_fmu, controller_fmu):
    t_end = 4.0
    errors = []
    for h in (0.02, 0.01, 0.005):
        res = cosimulate(plant_fmu, controller_fmu, step=h, t_end=t_end, gust={"F2": gust},
                         start_at_trim=False)
        ref = continuous_reference(res.time)
        errors.append(np.max(np.abs(np.column_stack([res[n] for n in P_OUT]) - ref)))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    print(f"cosim errors {errors}, ratios {ratios}, order {np.log2(ratios)}")
    assert errors[-1] < 1e-2  # velocities reach ~0.3 m/s
    for r in ratios:
        assert 1.8 < r < 2.2, ratios  # first order: the error halves with h


def test_start_at_trim_handshake_keeps_equilibrium(plant_fmu, controller_fmu):
    res = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, start_at_trim=True)
    assert res.completed
    assert res.parameters["start_at_trim"] == 1.0
    for n, y in zip(P_OUT, YP0):
        np.testing.assert_allclose(res[n], y, atol=1e-15)
    np.testing.assert_allclose(res["F1"], UC0[0], atol=1e-14)
    assert res.operating_point["y0.x1"] == pytest.approx(YP0[0], rel=1e-15)


def test_handshake_aligns_y0_with_plant(plant_fmu, offset_controller_fmu):
    """Controller designed at a slightly different point than the plant's trim."""
    aligned = cosimulate(plant_fmu, offset_controller_fmu, step=0.05, t_end=1.0,
                         start_at_trim=True)
    assert aligned.completed
    assert any("[handshake] plant initial x1" in m and "differs" in m for m in aligned.messages)
    assert aligned.operating_point["y0.x1"] == pytest.approx(YP0[0], rel=1e-15)
    np.testing.assert_allclose(aligned["F1"], UC0[0], atol=1e-14)   # no kick: stays at trim
    np.testing.assert_allclose(aligned["x1"], YP0[0], atol=1e-15)
    # without the handshake the controller sees the offset as an error and acts on it
    kept = cosimulate(plant_fmu, offset_controller_fmu, step=0.05, t_end=1.0,
                      start_at_trim=False, gust={"F2": 0.0})
    assert kept.operating_point["y0.x1"] == pytest.approx(YC0[0] + 1e-3, rel=1e-15)
    assert abs(kept["F1"][0] - UC0[0]) > 1e-4
    assert kept.parameters == {"start_at_trim": 0.0, "F2": 0.0}


def test_input_csv_equals_gust_callable(plant_fmu, controller_fmu, tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    csv = tmp_path / "inputs.csv"
    np.savetxt(csv, np.column_stack([t, 0.3 * t]), delimiter=",", header="time [s],F2 [N]",
               comments="")
    a = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, input_csv=csv,
                   start_at_trim=False)
    b = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, start_at_trim=False,
                   gust={"F2": lambda s: 0.3 * s})
    for n in P_OUT + ["F1", "F2"]:
        np.testing.assert_allclose(a[n], b[n], rtol=1e-14, atol=1e-15)


def test_write_csv_round_trip_and_plots(plant_fmu, controller_fmu, tmp_path):
    res = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=0.5, gust={"F2": gust},
                     start_at_trim=False, out_dir=tmp_path / "run")
    names, units, values = read_csv(tmp_path / "run" / "cosim.csv")
    assert names == ["time", *P_OUT, "F1", "F2", "diverged"]
    assert units[:3] == ["s", "m", "m"]
    header = (tmp_path / "run" / "cosim.csv").read_text().splitlines()[0]
    assert header.startswith("time [s],x1 [m],x2 [m],v1 [m/s]")
    for j, n in enumerate(names):
        np.testing.assert_array_equal(values[:, j], res[n])
    pngs = sorted(p.name for p in (tmp_path / "run").glob("*.png"))
    assert pngs == ["cosim_controller_outputs.png", "cosim_exogenous_inputs.png",
                    "cosim_flags.png", "cosim_plant_outputs.png"]
    assert (tmp_path / "run" / "cosim_status.txt").read_text().startswith("completed")


def test_progress_callback_and_cancel(plant_fmu, controller_fmu):
    seen = []
    res = cosimulate(plant_fmu, controller_fmu, step=0.1, t_end=1.0,
                     progress=lambda t, t_end: seen.append(t) or (t < 0.45))
    assert seen[0] == pytest.approx(0.1) and res.status == "cancelled at t = 0.5 s"
    assert len(res) == 6


def test_divergence_keeps_rows(unstable_fmus, tmp_path):
    plant, ctrl = unstable_fmus
    h = 0.05
    res = cosimulate(plant, ctrl, step=h, t_end=10.0, start_at_trim=False, out_dir=tmp_path)
    t_div = np.log(10.0) / 0.5                  # |x| = e^{0.5 t} crosses the limit 10
    k = int(np.floor(t_div / h)) + 1
    assert res.status.startswith(f"diverged at t = {k * h:.6g} s")
    assert "plant reports diverged" in res.status
    assert len(res) == k + 1 and res.time[-1] == pytest.approx(k * h)
    np.testing.assert_allclose(res["y"], np.exp(0.5 * res.time), rtol=1e-12)
    assert res["diverged"][-1] == 1.0 and not np.any(res["diverged"][:-1])
    _, _, values = read_csv(tmp_path / "cosim.csv")
    assert values.shape[0] == len(res)
    assert (tmp_path / "cosim_status.txt").read_text().startswith("diverged at t = ")


def test_plant_step_failure_keeps_rows(unstable_fmus):
    plant, ctrl = unstable_fmus
    res = cosimulate(plant, ctrl, step=0.05, t_end=10.0, start_at_trim=False,
                     gust={"fail_when_diverged": True})
    # the failing step [4.6, 4.65] produces no row; the run ends at the last good point
    assert res.status.startswith("diverged at t = 4.6 s: plant fmi2DoStep returned discard")
    assert "state left |x| <= 10" in res.status
    assert len(res) == 93 and res.time[-1] == pytest.approx(4.6)
    assert np.all(np.isfinite(res["y"])) and not np.any(res["diverged"])


def test_nan_from_plant_stops_run_and_names_variable(plant_fmu, controller_fmu):
    res = cosimulate(plant_fmu, controller_fmu, step=0.1, t_end=2.0, start_at_trim=True,
                     gust={"F2": lambda t: np.nan if t >= 0.5 else 0.0})
    # F2 = nan from t = 0.5 s: the plant step [0.5, 0.6] gives nan outputs, the controller
    # rejects them (fmi2Discard) -- the row at 0.6 s is kept with nan commands.
    assert res.status.startswith("diverged at t = 0.6 s: controller fmi2DoStep returned discard")
    assert "x1=nan" in res.status
    assert len(res) == 7 and np.isnan(res["F1"][-1]) and np.isfinite(res["F1"][-2])
    assert any("[controller] ERROR" in m and "'x1'" in m for m in res.messages)


def test_unmatched_names_are_listed(plant_fmu, unstable_fmus):
    _, null_ctrl = unstable_fmus
    with pytest.raises(InputError) as info:
        cosimulate(plant_fmu, null_ctrl, step=0.1, t_end=1.0)
    text = str(info.value)
    assert "controller inputs without a plant output of the same name: ['y']" in text
    assert "controller outputs without a plant input of the same name: ['u']" in text
    assert "'x1'" in text  # the available names are listed


def test_bad_arguments(plant_fmu, controller_fmu):
    with pytest.raises(InputError, match="not a multiple"):
        cosimulate(plant_fmu, controller_fmu, step=0.3, t_end=1.0)
    with pytest.raises(InputError, match="driven by the controller"):
        cosimulate(plant_fmu, controller_fmu, step=0.1, t_end=1.0, gust={"F1": gust})
    with pytest.raises(InputError, match="not a plant input"):
        cosimulate(plant_fmu, controller_fmu, step=0.1, t_end=1.0, gust={"x1": gust})


# ---- SSP ------------------------------------------------------------------------------
def jacobi_reference(h: float, n: int) -> dict[str, np.ndarray]:
    """What fmpy.ssp.simulate_ssp computes: connectors start at 0, Jacobi updates, and each
    row (labelled with the step's start time) holds the values after the step."""
    Adp, Bdp = _zoh(AP, BP, h)
    Adc, Bdc = _zoh(AC, BC, h)
    x, z = XP0.copy(), np.zeros(2)
    c_f1, c_in = 0.0, np.zeros(3)
    rows = {"F1": [], **{n_: [] for n_ in P_OUT}, "ctrl_F1": []}
    for _ in range(n):
        x = Adp @ x + Bdp @ (np.array([c_f1, 0.0]) - UP0)
        y = YP0 + CP @ x
        z_new = Adc @ z + Bdc @ (c_in - YC0)
        u = UC0 + CC @ z_new + DC @ (c_in - YC0)
        z = z_new
        c_f1, c_in = u[0], SEL @ y
        for j, name in enumerate(P_OUT):
            rows[name].append(y[j])
        rows["ctrl_F1"].append(u[0])
    return {k: np.array(v) for k, v in rows.items()}


def test_ssp_structure_and_fmpy_simulation(plant_fmu, controller_fmu, tmp_path):
    ssp = build_ssp(plant_fmu, controller_fmu, tmp_path / "ClosedLoop.ssp")
    again = build_ssp(plant_fmu, controller_fmu, tmp_path / "again.ssp")
    assert ssp.read_bytes() == again.read_bytes()
    with zipfile.ZipFile(ssp) as zf:
        assert zf.namelist() == ["SystemStructure.ssd", "resources/HinfController.fmu",
                                 "resources/LinearPlant.fmu"]
        ssd = zf.read("SystemStructure.ssd").decode()
    assert 'startElement="LinearPlant" startConnector="x1" endElement="HinfController"' in ssd
    assert 'startElement="HinfController" startConnector="F1" endElement="LinearPlant"' in ssd

    h = 0.01
    res = simulate_ssp(str(ssp), stop_time=1.0, step_size=h)
    ref = jacobi_reference(h, len(res))
    for name in P_OUT:
        np.testing.assert_allclose(res[f"LinearPlant.{name}"], ref[name], atol=1e-12)
    np.testing.assert_allclose(res["HinfController.F1"], ref["ctrl_F1"], atol=1e-12)
    np.testing.assert_allclose(res["LinearPlant.F1"], ref["ctrl_F1"], atol=1e-12)
    assert not np.any(res["LinearPlant.diverged"])


LIBCOSIM_RUN = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
ex = CosimExecution.from_ssp_file(sys.argv[1])  # no step size: the SSP's own
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
assert ex.simulate_until(target_time=int(float(sys.argv[2]) * 1e9))
print("t_ns", ex.status().current_time)
slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
plant = slaves["LinearPlant"]
refs = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
print("x1", obs.last_real_values(plant, [refs["x1"]])[0])
"""


def test_ssp_carries_its_experiment_and_runs_in_libcosim_without_a_step(plant_fmu, controller_fmu, tmp_path):
    """SSP DefaultExperiment (start, stop) plus the OSP FixedStepAlgorithm annotation (the
    step): libcosim's from_ssp_file runs it with no step size, to the x1 of fmpy's run."""
    from xml.etree.ElementTree import fromstring

    ssp = build_ssp(plant_fmu, controller_fmu, tmp_path / "ClosedLoop.ssp")
    with zipfile.ZipFile(ssp) as zf:
        ssd_text = zf.read("SystemStructure.ssd").decode()
    assert '<osp:FixedStepAlgorithm baseStepSize="0.01"/>' in ssd_text
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    de = fromstring(ssd_text).find("ssd:DefaultExperiment", ns)
    assert (de.get("startTime"), de.get("stopTime")) == ("0.0", "10.0")
    import libcosimpy  # noqa: F401  (in the test extra: a missing libcosim fails, it is not skipped)
    t_end = 0.5
    run = subprocess.run([sys.executable, "-c", LIBCOSIM_RUN, str(ssp), str(t_end)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    values = dict(line.split() for line in run.stdout.splitlines() if line.startswith(("t_ns", "x1")))
    assert int(values["t_ns"]) == int(t_end * 1e9)
    ref = simulate_ssp(str(ssp), stop_time=t_end, step_size=0.01)
    assert np.isfinite(float(values["x1"]))
    # the same loop and step; the two tools start their connectors differently (fmpy at 0,
    # libcosim at the FMUs' initial values), a difference of order h in the transient
    assert float(values["x1"]) == pytest.approx(ref["LinearPlant.x1"][-1], rel=2e-3)
    assert abs(float(values["x1"])) > 0.01


def test_connect_by_name_links(plant_fmu, controller_fmu):
    from fmpy import read_model_description

    links = connect_by_name(read_model_description(str(plant_fmu)),
                            read_model_description(str(controller_fmu)))
    assert [(lk.name, lk.unit, lk.source) for lk in links] == [
        ("x1", "m", "plant"), ("v1", "m/s", "plant"), ("x2", "m", "plant"), ("F1", "N", "controller")]


def test_build_fmu_script(plant_fmu, ctrl_npz, tmp_path):
    cmd = [sys.executable, str(REPO / "build_fmu.py"), "--controller", str(ctrl_npz),
           "--out", str(tmp_path / "dist")]
    # With the default model the plant FMU is built, and a controller whose
    # signal names do not match it is a clear error (no SSP written).
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert run.returncode != 0
    assert "do not connect by name" in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "dist" / "ClosedLoop.ssp").exists()

    run = subprocess.run(cmd + ["--plant-fmu", str(plant_fmu)], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert run.returncode == 0, run.stderr
    first = (tmp_path / "dist" / "ClosedLoop.ssp").read_bytes()
    fmu_first = (tmp_path / "dist" / "HinfController.fmu").read_bytes()
    run = subprocess.run(cmd + ["--plant-fmu", str(plant_fmu)], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "dist" / "ClosedLoop.ssp").read_bytes() == first
    assert (tmp_path / "dist" / "HinfController.fmu").read_bytes() == fmu_first

    bad = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--controller",
                          str(tmp_path / "missing.npz"), "--out", str(tmp_path / "x")],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert bad.returncode == 1 and "controller file not found" in bad.stderr


def test_csv_writer_on_empty_and_units(tmp_path):
    from flexase.fmi.cosim import CosimResult

    data = np.zeros(0, dtype=[("time", float), ("a", float)])
    res = CosimResult(data=data, units={"time": "s", "a": ""}, origin={"time": "time", "a": "flag"},
                      status="diverged at t = 0 s: x", step=0.1, t_end=1.0)
    path = write_csv(res, tmp_path / "empty.csv")
    assert path.read_text().splitlines() == ["time [s],a []"]


# ---- hardening: limits, streaming, interruption (issue 11) ----------------------------
def _sigint():
    import os
    import signal

    os.kill(os.getpid(), signal.SIGINT)


def test_ctrl_c_stops_after_the_step_and_keeps_every_row(plant_fmu, controller_fmu, tmp_path):
    """SIGINT was reported as "diverged ... KeyboardInterrupt" (exit 1): now the run stops
    after the current step, every row kept (equal to an uninterrupted run's) and written."""
    full = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, gust={"F2": gust}, start_at_trim=False)
    sent = []

    def progress(t, t_end):
        if t >= 0.5 and not sent:
            sent.append(t)
            _sigint()

    res = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, gust={"F2": gust}, start_at_trim=False,
                     progress=progress, out_dir=tmp_path)
    assert res.status == "interrupted at t = 0.55 s" and res.interrupted and not res.completed
    assert len(res) == 12
    for name in P_OUT + ["F1"]:
        np.testing.assert_array_equal(res[name], full[name][:12])
    _, _, values = read_csv(tmp_path / "cosim.csv")
    np.testing.assert_array_equal(values[:, 1], res["x1"])
    assert (tmp_path / "cosim_status.txt").read_text().startswith("interrupted at t = 0.55 s")
    assert (tmp_path / "cosim_plant_outputs.png").stat().st_size > 0


def test_ctrl_c_during_initialisation_gives_the_first_row(plant_fmu, controller_fmu, tmp_path):
    """A SIGINT during the FMUs' initialisation left a traceback and nothing written."""
    sent = []

    def force(t):
        if not sent:
            sent.append(t)
            _sigint()  # while the plant inputs are set before initialisation
        return 0.0

    res = cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, gust={"F2": force}, start_at_trim=False,
                     out_dir=tmp_path)
    assert res.status == "interrupted at t = 0 s" and len(res) == 1
    assert read_csv(tmp_path / "cosim.csv")[2].shape == (1, len(res.names) + 1)


def test_a_second_ctrl_c_aborts_and_the_streamed_rows_stay(plant_fmu, controller_fmu, tmp_path):
    def progress(t, t_end):
        if t >= 0.5:
            _sigint()  # the first only sets the flag
            _sigint()  # the second raises KeyboardInterrupt here

    with pytest.raises(KeyboardInterrupt):
        cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, start_at_trim=False, progress=progress,
                   out_dir=tmp_path)
    _, _, values = read_csv(tmp_path / "cosim.csv")
    assert values[-1, 0] == pytest.approx(0.5) and len(values) == 11  # streamed as computed


def test_rows_reach_the_file_while_the_run_goes_on(plant_fmu, controller_fmu, tmp_path):
    seen = {}

    def progress(t, t_end):
        if abs(t - 0.5) < 1e-9:
            seen["lines"] = len((tmp_path / "cosim.csv").read_text().splitlines())

    cosimulate(plant_fmu, controller_fmu, step=0.05, t_end=1.0, start_at_trim=False, progress=progress,
               out_dir=tmp_path)
    assert seen["lines"] == 1 + 11  # header and the rows 0 .. 0.5 s


def test_huge_runs_are_refused_before_anything_is_loaded(plant_fmu, controller_fmu, tmp_path, monkeypatch):
    """cosim --t-end 2e4 --step 1e-3 allocated 2.8 GB before the first step; 1e9 at 1e-6
    raised ArrayMemoryError."""
    from flexase.errors import ResourceError

    for t_end, step in ((2e4, 1e-3), (1e9, 1e-6)):
        with pytest.raises(ResourceError, match="steps is beyond the limit of 1,000,000 steps"):
            cosimulate(tmp_path / "not_read.fmu", controller_fmu, step=step, t_end=t_end)
    monkeypatch.setenv("FLEXASE_MEMORY_LIMIT_MB", "1")  # 10001 rows of 7 signals, 206 bytes each
    with pytest.raises(ResourceError, match=r"a co-simulation of 10,001 rows of 7 signals: needs about 2.06 MB"):
        cosimulate(plant_fmu, controller_fmu, step=0.01, t_end=100.0)


def test_files_that_are_not_fmus_or_csv_are_input_errors(plant_fmu, controller_fmu, tmp_path, capsys):
    from flexase.cli import main
    from flexase.errors import InputError

    fake = tmp_path / "fake.fmu"
    fake.write_text("not a zip")
    assert main(["cosim", "--plant", str(fake), "--controller", str(controller_fmu), "--t-end", "1",
                 "-o", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert f"plant FMU {fake}: not a readable FMU" in err and "BadZipFile" in err and "Traceback" not in err
    assert main(["cosim", "--plant", str(plant_fmu), "--controller", str(controller_fmu), "--t-end", "1",
                 "--input", str(tmp_path / "missing.csv"), "-o", str(tmp_path / "b")]) == 2
    assert "--input" in capsys.readouterr().err and not (tmp_path / "b").exists()
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("time [s],F2 [N]\n0,abc\n")
    with pytest.raises(InputError, match="garbage.csv: not a CSV table of numbers"):
        cosimulate(plant_fmu, controller_fmu, step=0.1, t_end=1.0, input_csv=garbage)


def test_an_extreme_input_diverges_and_still_plots_and_reports(plant_fmu, controller_fmu, tmp_path, capsys):
    """An extreme --input force: the plant diverged, then plotting crashed ("arange: cannot
    compute length") and no summary was printed."""
    from flexase.cli import main
    from flexase.fmi.cosim import CosimResult
    from flexase.io.plots import plot_cosim_result

    extreme = tmp_path / "extreme.csv"
    extreme.write_text("time [s],F2 [N]\n0,1e308\n1,1e308\n")
    status = main(["cosim", "--plant", str(plant_fmu), "--controller", str(controller_fmu), "--t-end", "1",
                   "--step", "0.1", "--input", str(extreme), "--no-trim", "--quiet", "-o", str(tmp_path / "run"),
                   "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert status == 1 and summary["status"].startswith("diverged at t = ") and summary["rows"] >= 1
    assert (tmp_path / "run" / "cosim_status.txt").read_text().startswith("diverged")
    data = np.zeros(3, dtype=[("time", float), ("x1", float)])
    data["time"], data["x1"] = [0.0, 1.0, 2.0], [0.0, 1e308, -1e308]
    figures = plot_cosim_result(CosimResult(data=data, units={}, origin={"x1": "plant output"}, status="x",
                                            step=1.0, t_end=2.0), tmp_path)
    assert (tmp_path / "cosim_plant_outputs.png").stat().st_size > 0 and len(figures) == 1


def test_ssp_units_are_the_fmus_own(plant_fmu, controller_fmu, tmp_path):
    """The SSD's unit definitions are those the FMUs' model descriptions give (one parser of
    unit symbols, pyfmu_checks.base_unit, for both), for every unit a connector carries."""
    from xml.etree.ElementTree import fromstring

    ssp = build_ssp(plant_fmu, controller_fmu, tmp_path / "ClosedLoop.ssp")
    with zipfile.ZipFile(ssp) as zf:
        ssd = fromstring(zf.read("SystemStructure.ssd").decode())
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    in_ssd = {u.get("name"): dict(u.find("ssc:BaseUnit", ns).attrib) for u in ssd.iterfind("ssd:Units/ssc:Unit", ns)}
    carried = {r.get("unit") for r in ssd.iterfind(".//ssd:Connector/ssc:Real", ns)} - {None}
    assert set(in_ssd) == carried and {"m", "m/s", "N"} <= carried
    assert in_ssd["m/s"] == {"m": "1", "s": "-1"} and in_ssd["N"] == {"kg": "1", "m": "1", "s": "-2"}
    compared = set()
    for fmu in (plant_fmu, controller_fmu):  # the test plant's units have no BaseUnit; the controller's do
        with zipfile.ZipFile(fmu) as zf:
            md = fromstring(zf.read("modelDescription.xml").decode())
        for unit in md.iterfind("UnitDefinitions/Unit"):
            if unit.get("name") in in_ssd and unit.find("BaseUnit") is not None:
                assert dict(unit.find("BaseUnit").attrib) == in_ssd[unit.get("name")], unit.get("name")
                compared.add(unit.get("name"))
    assert "N" in compared
