"""FlexibleAircraft FMU: build, validation, FMI behaviour, isolation, reproducibility."""

from __future__ import annotations

import contextlib
import math
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Terminated
from fmpy.validation import validate_fmu

from conftest import trivial_controller
from fmi_host import Host, fmi_status
from flexase.fmi.build import build_plant_fmu
from flexase.fmi.controller_file import save_controller

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "models"
WING_OUTPUTS = ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid", "x_ref_m", "y_ref_m", "z_ref_m",
                "pitch_deg", "roll_deg", "yaw_deg", "alpha_ref_deg"]
WING_INPUTS = ["flap_symmetric_deg", "flap_differential_deg", "thrust_symmetric_N",
               "thrust_differential_N", "gust_velocity_m_s"]
FAST = {"n_modes": 8}  # few modes keep every instance cheap


@pytest.fixture(scope="session")
def wing_fmu(tmp_path_factory) -> Path:
    return build_plant_fmu(MODELS / "flying_wing.toml", tmp_path_factory.mktemp("wing_fmu"))


GOLAND_MEASUREMENTS = """
[[measurement]]
name = "v3_tip"
node_set = "tip"
quantity = "v3"

[[measurement]]
name = "M1_root"
node_set = "root"
quantity = "M1"

[[measurement]]
name = "Psi2_tip"
node_set = "tip"
quantity = "Psi2"
"""
GOLAND_OUTPUTS = ["v3_tip", "M1_root", "Psi2_tip"]


@pytest.fixture(scope="session")
def goland_fmu(tmp_path_factory) -> Path:
    """The Goland wing with tip/root measurements (the shipped file has none)."""
    folder = tmp_path_factory.mktemp("goland_fmu")
    model = folder / "goland_measured.toml"
    model.write_text((MODELS / "goland.toml").read_text() + GOLAND_MEASUREMENTS)
    return build_plant_fmu(model, folder)


def _run(host: Host, fmu: FMU2Slave, names, n_steps: int, h: float, inputs=None) -> np.ndarray:
    rows = [fmu.getReal(host.vr(names))]
    for k in range(n_steps):
        if inputs:
            fmu.setReal(host.vr(list(inputs)), [float(f(k * h)) for f in inputs.values()])
        fmu.doStep(k * h, h)
        rows.append(fmu.getReal(host.vr(names)))
    return np.array(rows)


def _close(fmu: FMU2Slave) -> None:
    fmu.terminate()
    fmu.freeInstance()


# ---------------------------------------------------------------------------------- build
def test_plant_fmus_validate_and_name_variables(wing_fmu, goland_fmu):
    assert validate_fmu(str(wing_fmu)) == []
    assert validate_fmu(str(goland_fmu)) == []
    md = read_model_description(str(wing_fmu))
    v = {x.name: x for x in md.modelVariables}
    assert [x.name for x in md.modelVariables if x.causality == "input"] == WING_INPUTS
    assert [x.name for x in md.modelVariables if x.causality == "output"] == WING_OUTPUTS + ["diverged"]
    assert [x.name for x in md.modelVariables if x.causality == "calculatedParameter"] == [
        "trim.alpha_deg"] + [f"trim.{n}" for n in WING_INPUTS[:-1]]
    assert v["diverged"].type == "Boolean" and v["diverged"].variability == "discrete"
    assert v["M2_mid"].unit == "N.m" and v["Psi1_mid"].unit == "rad"
    assert v["flap_symmetric_deg"].unit == "deg" and v["thrust_symmetric_N"].unit == "N"
    assert v["start_at_trim"].start == "true" and v["n_modes"].start == "150"
    assert float(v["payload_kg"].max) == 227.0
    gv = {x.name: x for x in read_model_description(str(goland_fmu)).modelVariables}
    assert gv["start_at_trim"].start == "false" and gv["n_modes"].start == "12"
    assert [x.name for x in gv.values() if x.causality == "input"] == ["gust_velocity_m_s"]
    assert [x.name for x in gv.values() if x.causality == "output"][:3] == GOLAND_OUTPUTS


def test_plant_fmu_parameters_are_the_params_table(wing_fmu):
    """The FMU's fixed parameters are flexase.params.FMU_PARAMETERS: same order (value
    references), type, unit, description and (inclusive) range."""
    from flexase.params import FMU_PARAMETERS

    variables = read_model_description(str(wing_fmu)).modelVariables
    fixed = [x for x in variables if x.causality == "parameter"][:len(FMU_PARAMETERS)]
    assert [x.name for x in fixed] == [f.name for f in FMU_PARAMETERS]
    assert [x.valueReference for x in fixed] == list(range(len(FMU_PARAMETERS)))
    for x, f in zip(fixed, FMU_PARAMETERS):
        assert (x.type, x.unit or "", x.description) == (f.fmu_type, f.unit, f.description), f.name
        if f.name not in ("n_modes", "payload_kg") and not f.exclusive and f.minimum is not None:
            assert float(x.min) == f.minimum, f.name
    names = [x.name for x in variables]
    assert not [n for n in names if n.startswith("darpa_")]


def test_plant_fmu_bundles_flexase_and_the_model(wing_fmu):
    with zipfile.ZipFile(wing_fmu) as zf:
        names = zf.namelist()
        assert zf.read("resources/model.toml") == (MODELS / "flying_wing.toml").read_bytes()
    assert "resources/flexase/runtime/plant.py" in names and "resources/FlexibleAircraft.py" in names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)


def test_plant_fmu_build_is_reproducible(goland_fmu, tmp_path):
    first = build_plant_fmu(MODELS / "flying_wing.toml", tmp_path / "a")
    again = build_plant_fmu(MODELS / "flying_wing.toml", tmp_path / "b")
    assert again.read_bytes() == first.read_bytes()
    assert read_model_description(str(first)).guid != read_model_description(str(goland_fmu)).guid


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """``build_fmu.py`` output for the flying wing and a trivial matching controller."""
    sys.path.insert(0, str(REPO))
    try:
        import build_fmu
    finally:
        sys.path.remove(str(REPO))
    folder = tmp_path_factory.mktemp("dist")
    ctrl = trivial_controller(folder / "controller.npz")
    out = folder / "dist"
    assert build_fmu.main(["--model", str(MODELS / "flying_wing.toml"), "--controller", str(ctrl),
                           "--out", str(out)]) == 0
    return out


def test_build_fmu_script_builds_plant_controller_and_ssp(dist):
    assert {p.name for p in dist.iterdir()} == {"FlexibleAircraft.fmu", "HinfController.fmu",
                                                "ClosedLoop.ssp"}
    with zipfile.ZipFile(dist / "HinfController.fmu") as zf:
        assert not any("flexase" in n for n in zf.namelist())  # bundled in the plant only
    with zipfile.ZipFile(dist / "ClosedLoop.ssp") as zf:
        ssd = zf.read("SystemStructure.ssd").decode()
    assert 'startConnector="v3_mid"' in ssd and 'endConnector="flap_symmetric_deg"' in ssd


def test_closed_loop_cosimulation_from_trim(dist):
    from flexase.fmi.cosim import cosimulate

    res = cosimulate(dist / "FlexibleAircraft.fmu", dist / "HinfController.fmu", step=0.02,
                     t_end=0.06, gust={"n_modes": 8}, start_at_trim=True)
    assert res.completed, res.status
    assert len(res) == 4 and not res["diverged"].any()
    assert res["flap_symmetric_deg"][0] == pytest.approx(0.5)  # the controller's u0
    assert np.all(np.isfinite(res["v3_mid"]))


# ------------------------------------------------------------------------------- running
def test_simulate_fmu_from_trim(wing_fmu):
    """A naive host (fmpy's simulate_fmu, nothing set) at the default parameters flies the
    inputs' start values, the build's trim of those parameters: the outputs stay steady."""
    res = simulate_fmu(str(wing_fmu), stop_time=0.1, step_size=0.02, output_interval=0.02)
    assert list(res.dtype.names) == ["time"] + WING_OUTPUTS + ["diverged"]
    assert len(res) == 6 and not res["diverged"].any()
    assert res["v2_mid"][0] == pytest.approx(12.2, rel=0.01)  # trimmed: level flight
    assert res["Psi1_mid"][0] == 0.0
    assert res["pitch_deg"][0] == pytest.approx(res["alpha_ref_deg"][0], abs=1e-6)
    assert res["x_ref_m"][-1] == pytest.approx(12.2 * 0.1, rel=0.01)
    # steady (off trim, v3 moves about 1e-2 m/s per step: tests/test_fmu_inputs.py)
    for name, scale in (("v3_mid", 1.0), ("M2_mid", 100.0), ("pitch_deg", 1.0), ("alpha_ref_deg", 1.0)):
        assert np.abs(res[name] - res[name][0]).max() < 1e-9 * scale, name


def test_calculated_trim_parameters_and_inputs(wing_fmu):
    host = Host(wing_fmu)
    fmu = host.new("trim", FAST)
    alpha, thrust, flap = fmu.getReal(host.vr(["trim.alpha_deg", "trim.thrust_symmetric_N",
                                               "trim.flap_symmetric_deg"]))
    assert 2.0 < alpha < 8.0 and 10.0 < thrust < 100.0 and -10.0 < flap < 10.0
    # The trim of these 8 modes is not the inputs' start (the 150-mode trim): the plant
    # keeps the inputs as they are and says so; alpha at the reference node is the output at t = 0.
    assert fmu.getReal(host.vr(["thrust_symmetric_N", "flap_symmetric_deg"])) == [
        float(host.var["thrust_symmetric_N"].start), float(host.var["flap_symmetric_deg"].start)]
    assert fmu.getReal(host.vr(["alpha_ref_deg"]))[0] == pytest.approx(alpha)
    assert any("differ from it" in m for _, s, m in host.messages if s == 1)
    _close(fmu)


def test_goland_fmu_without_trim_and_gust(goland_fmu):
    host = Host(goland_fmu)
    fmu = host.new("g", {"n_modes": 6, "u_g_m_s": 3.0, "t_g_s": 0.1})
    rows = _run(host, fmu, GOLAND_OUTPUTS, 4, 0.025)
    assert rows[0].tolist() == [0.0, 0.0, 0.0]
    assert np.all(np.isfinite(rows)) and np.all(np.abs(rows[-1]) > 1e-6)
    assert fmu.getBoolean(host.vr(["diverged"])) == [False]
    _close(fmu)


def test_nan_input_is_rejected_and_host_survives(wing_fmu):
    host = Host(wing_fmu)
    fmu = host.new("bad", FAST)
    fmu.setReal(host.vr(["flap_symmetric_deg"]), [math.nan])
    errors = host.errors("bad")
    assert errors and "flap_symmetric_deg" in errors[-1]
    with pytest.raises(FMICallException) as info:
        fmu.doStep(0.0, 0.01)
    assert info.value.status == 2  # fmi2Discard (pythonfmu cannot return fmi2Error)
    assert any("doStep" in m and "flap_symmetric_deg" in m for m in host.errors("bad"))
    assert fmu.getBoolean(host.vr(["diverged"])) == [True]
    _close(fmu)

    fmu = host.new("good", FAST)
    fmu.doStep(0.0, 0.01)
    assert fmu.getBoolean(host.vr(["diverged"])) == [False]
    assert all(np.isfinite(fmu.getReal(host.vr(WING_OUTPUTS))))
    _close(fmu)


@pytest.mark.parametrize("params, name", [
    ({"payload_kg": 1000.0}, "payload_kg"),
    ({"n_modes": 0}, "n_modes"),
    ({"gust_shape": 7}, "gust_shape"),
    ({"t_g_s": math.nan}, "t_g_s"),
    ({"flap_symmetric_limit_deg": -1.0}, "flap_symmetric_limit_deg"),
])
def test_bad_parameter_is_logged_and_steps_are_refused(goland_fmu, wing_fmu, params, name):
    host = Host(wing_fmu if name in ("payload_kg", "flap_symmetric_limit_deg") else goland_fmu)
    fmu = host.new("p", params)
    assert any(name in m for m in host.errors("p"))
    with pytest.raises(FMICallException) as info:
        fmu.doStep(0.0, 0.01)
    assert info.value.status == 2
    assert any("doStep" in m and name in m for m in host.errors("p"))
    _close(fmu)


def test_actuator_limit_parameters_reach_the_plant(wing_fmu):
    """Off by default; set, the FMU steps as the in-process plant with the same limits (the
    plant's limits are checked against analytic answers in tests/test_actuators.py), and
    its state carries the servo."""
    from flexase.dynamics.actuators import ActuatorLimits
    from flexase.runtime.plant import AircraftPlant

    v = {x.name: x for x in read_model_description(str(wing_fmu)).modelVariables}
    for group in ("flap_symmetric", "flap_differential"):
        assert v[f"{group}_limit_deg"].unit == "deg" and float(v[f"{group}_limit_deg"].start) == 0.0
        rate = v[f"{group}_rate_limit_deg_s"]
        assert rate.unit == "deg/s" and rate.causality == "parameter"
    assert v["thrust_symmetric_max_N"].unit == "N" and float(v["thrust_symmetric_max_N"].start) == 0.0
    assert float(v["actuator_bandwidth_rad_s"].start) == 50.0
    from flexase.analyses.campaign.fmu_route import limit_parameters

    campaign = limit_parameters({"deflection_deg": {"flap_symmetric_deg": 10.0}, "rate_deg_s":
                                 {"flap_differential_deg": 20.0}, "thrust_N": {"thrust_symmetric_N": [0.0, 60.0]},
                                 "bandwidth_rad_s": 40.0})  # a campaign's [limits] on the fmu route
    assert set(campaign) <= set(v) and all(v[n].causality == "parameter" for n in campaign)
    host = Host(wing_fmu)
    params = {**FAST, "flap_symmetric_limit_deg": 10.0, "flap_symmetric_rate_limit_deg_s": 20.0,
              "thrust_symmetric_min_N": 0.0, "thrust_symmetric_max_N": 60.0}
    command = {"flap_symmetric_deg": lambda t: 30.0, "thrust_symmetric_N": lambda t: 100.0}
    limited = _run(host, f := host.new("limited", params), WING_OUTPUTS, 10, 0.02, command)
    state = f.getFMUstate()
    f.doStep(0.2, 0.02)
    expected = f.getReal(host.vr(WING_OUTPUTS))
    f.setFMUstate(state)
    f.doStep(0.2, 0.02)
    assert f.getReal(host.vr(WING_OUTPUTS)) == expected
    f.freeFMUstate(state)
    _close(f)
    free = _run(host, f := host.new("free", FAST), WING_OUTPUTS, 10, 0.02, command)
    _close(f)
    plant = AircraftPlant(MODELS / "flying_wing.toml", n_modes=FAST["n_modes"], limits=ActuatorLimits(
        {"flap_symmetric_deg": 10.0}, {"flap_symmetric_deg": 20.0}, {"thrust_symmetric_N": (0.0, 60.0)}))
    plant.initialize(start_at_trim=True)
    rows = [[plant.outputs()[n] for n in WING_OUTPUTS]]
    for k in range(10):
        plant.set_inputs({"flap_symmetric_deg": 30.0, "thrust_symmetric_N": 100.0})
        assert plant.do_step(0.02 * k, 0.02)
        rows.append([plant.outputs()[n] for n in WING_OUTPUTS])
    assert np.array_equal(limited, np.array(rows))
    assert np.abs(free - limited).max() > 1e-3 * np.abs(free).max()


def test_fmu_state_get_set_and_serialize(goland_fmu):
    host = Host(goland_fmu)
    names = GOLAND_OUTPUTS
    fmu = host.new("s", {"n_modes": 6, "u_g_m_s": 3.0, "t_g_s": 0.1})
    fmu.doStep(0.0, 0.02)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    fmu.doStep(0.02, 0.02)
    expected = fmu.getReal(host.vr(names))
    fmu.setFMUstate(state)
    fmu.doStep(0.02, 0.02)
    assert fmu.getReal(host.vr(names)) == expected
    fmu.freeFMUstate(state)
    _close(fmu)
    # A fresh instance with other parameters takes the serialized state (rebuilds its plant).
    other = host.new("s2", {"n_modes": 4})
    restored = other.deSerializeFMUstate(blob)
    other.setFMUstate(restored)
    other.doStep(0.02, 0.02)
    assert other.getReal(host.vr(names)) == expected
    other.freeFMUstate(restored)
    _close(other)


def test_two_plant_fmus_in_one_process_do_not_interfere(wing_fmu, goland_fmu):
    wing, goland = Host(wing_fmu), Host(goland_fmu)
    gust = {"gust_velocity_m_s": lambda t: 2.0 * (t > 0.0)}
    g_params = {"n_modes": 6}
    alone_w = _run(wing, f := wing.new("w1", FAST), WING_OUTPUTS, 3, 0.02, gust)
    _close(f)
    alone_g = _run(goland, f := goland.new("g1", g_params), GOLAND_OUTPUTS, 3, 0.02, gust)
    _close(f)
    fw, fg = wing.new("w2", FAST), goland.new("g2", g_params)
    both_w = [fw.getReal(wing.vr(WING_OUTPUTS))]
    both_g = [fg.getReal(goland.vr(GOLAND_OUTPUTS))]
    for k in range(3):  # interleaved steps
        for host, fmu, rows, names in ((wing, fw, both_w, WING_OUTPUTS),
                                       (goland, fg, both_g, GOLAND_OUTPUTS)):
            fmu.setReal(host.vr(["gust_velocity_m_s"]), [gust["gust_velocity_m_s"](k * 0.02)])
            fmu.doStep(k * 0.02, 0.02)
            rows.append(fmu.getReal(host.vr(names)))
    _close(fw)
    _close(fg)
    np.testing.assert_array_equal(np.array(both_w), alone_w)
    np.testing.assert_array_equal(np.array(both_g), alone_g)


def test_planned_reads_and_writes_equal_the_checked_ones(wing_fmu):
    """A host's calls on inputs only or outputs only take the slave's planned path; a call
    that also names another variable (here the fixed parameter max_step_s) takes the
    checked one, variable by variable.  Both give the same bits, in any order of the
    value references; a non-finite value in a planned write is still logged by name and
    refused at doStep."""
    host = Host(wing_fmu)
    rng = np.random.default_rng(7)
    commands = 0.5 * rng.standard_normal((6, 3))
    names = ["flap_symmetric_deg", "flap_differential_deg", "gust_velocity_m_s"]
    extra = host.ref("max_step_s")
    planned, checked = host.new("planned", FAST), host.new("checked", FAST)
    step = planned.getReal([extra])[0]
    rows_p, rows_c = [], []
    for k, values in enumerate(commands):
        planned.setReal(host.vr(names), list(values))
        checked.setReal(host.vr(names[::-1]) + [extra], list(values[::-1]) + [step])
        planned.doStep(k * 0.01, 0.01)
        checked.doStep(k * 0.01, 0.01)
        rows_p.append(planned.getReal(host.vr(WING_OUTPUTS)))
        rows_c.append(checked.getReal(host.vr(WING_OUTPUTS[::-1]) + [extra])[:-1][::-1])
        assert planned.getReal(host.vr(WING_OUTPUTS[::-1])) == rows_p[-1][::-1]
    np.testing.assert_array_equal(rows_p, rows_c)
    assert np.ptp(np.array(rows_p)[:, 0]) > 0.0  # the inputs moved the outputs
    assert host.errors("checked") and all("max_step_s" in m for m in host.errors("checked"))  # fixed parameter
    assert not host.errors("planned")
    planned.setReal(host.vr(names), [0.0, math.inf, 0.0])
    assert any("flap_differential_deg" in m for m in host.errors("planned"))
    assert fmi_status(planned.doStep, 6 * 0.01, 0.01) == 2  # fmi2Discard
    _close(planned)
    _close(checked)


def test_fresh_process_uses_the_bundled_package(goland_fmu, tmp_path):
    """Without flexase on the path the FMU imports its bundled copy, and a second FMU
    still runs after the first one (and its unpacked folder) is gone."""
    script = textwrap.dedent(f"""
        import sys
        sys.path = [p for p in sys.path if not p.rstrip("/").endswith("src")]
        from fmpy import simulate_fmu
        for _ in range(2):
            r = simulate_fmu({str(goland_fmu)!r}, stop_time=0.02, step_size=0.01,
                             start_values={{"n_modes": 4}})
            assert len(r) == 3 and not r["diverged"].any()
        import flexase
        print(flexase.__file__)
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "/resources/flexase/" in run.stdout.replace("\\", "/")


# --------------------------------------------------------------- FMI call sequence, limits
class _Deadline(BaseException):
    """Raised by the alarm of :func:`_deadline` (not an Exception: the slave lets it through)."""


@contextlib.contextmanager
def _deadline(seconds: float):
    """Turn a call that never returns into a failure (a generous guard, not a timing)."""
    def alarm(signum, frame):
        raise _Deadline(f"still running after {seconds} s")
    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _bare(host: Host, name: str, logging: bool = True) -> FMU2Slave:
    fmu = FMU2Slave(guid=host.md.guid, unzipDirectory=host.dir,
                    modelIdentifier=host.md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=host.callbacks, loggingOn=logging)
    return fmu


def test_huge_steps_are_refused_at_once_and_the_instance_goes_on(wing_fmu):
    """doStep(0, 1e6) and max_step_s = 1e-9 used to integrate for hours."""
    host = Host(wing_fmu)
    fmu = host.new("big", FAST)
    with _deadline(300):
        assert fmi_status(fmu.doStep, 0.0, 1e6) == 2
    assert "1e+08 internal steps" in host.errors("big")[-1] and "max_step_s" in host.errors("big")[-1]
    assert fmu.getBoolean(host.vr(["diverged"])) == [False]
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 0
    _close(fmu)
    fmu = host.new("tiny", {**FAST, "max_step_s": 1e-9})
    with _deadline(300):
        assert fmi_status(fmu.doStep, 0.0, 0.01) == 2
    assert "max_step_s = 1e-09" in host.errors("tiny")[-1]
    assert fmu.getBoolean(host.vr(["diverged"])) == [False]
    _close(fmu)


def test_bad_step_sizes_are_refused_without_spoiling_the_instance(wing_fmu):
    """h = 0 and h < 0 used to mark the plant diverged, refusing every later step."""
    host = Host(wing_fmu)
    fmu = host.new("h", FAST)
    for h in (0.0, -0.01, math.nan, math.inf):
        assert fmi_status(fmu.doStep, 0.0, h) == 2
        assert "step size must be positive and finite" in host.errors("h")[-1]
    assert fmu.getBoolean(host.vr(["diverged"])) == [False]
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 0
    assert all(np.isfinite(fmu.getReal(host.vr(WING_OUTPUTS))))
    _close(fmu)


def test_calls_out_of_the_fmi_sequence_are_refused_and_logged(wing_fmu):
    """doStep before or inside initialisation, and time jumping 0.01 -> 5 -> 0, used to be
    accepted silently."""
    host = Host(wing_fmu)
    fmu = _bare(host, "seq")
    fmu.setupExperiment(startTime=0.0)
    fmu.setInteger(host.vr(["n_modes"]), [FAST["n_modes"]])
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 2
    assert "in instantiated" in host.errors("seq")[-1]
    fmu.enterInitializationMode()
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 2
    assert "in initialisation mode" in host.errors("seq")[-1]
    fmu.exitInitializationMode()
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 0
    for t in (5.0, 0.0):
        assert fmi_status(fmu.doStep, t, 0.01) == 2
        assert "must be where the previous step ended, t = 0.01 s" in host.errors("seq")[-1]
    assert fmi_status(fmu.doStep, 0.01, 0.01) == 0
    payload = fmu.getReal(host.vr(["payload_kg"]))
    fmu.setReal(host.vr(["payload_kg"]), [0.0])  # fixed after initialisation: ignored
    assert fmu.getReal(host.vr(["payload_kg"])) == payload
    assert "'payload_kg' is fixed" in host.errors("seq")[-1]
    fmu.enterInitializationMode()  # a second initialisation: ignored
    assert "fmi2EnterInitializationMode ignored" in host.errors("seq")[-1]
    assert fmi_status(fmu.doStep, 0.02, 0.01) == 0
    fmu.terminate()
    assert fmi_status(fmu.doStep, 0.03, 0.01) == 2 and "terminated" in host.errors("seq")[-1]
    fmu.freeInstance()


def test_bad_parameter_gives_a_non_ok_first_step_with_logging_off(wing_fmu):
    """Logging off: the status still reports it; pythonfmu then drops every message."""
    host = Host(wing_fmu)
    fmu = _bare(host, "quiet", logging=False)
    fmu.setDebugLogging(False, [])
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal(host.vr(["payload_kg"]), [1000.0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()  # pythonfmu: fmi2OK (only an exception, fmi2Fatal, is non-OK)
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 2
    assert fmu.getBooleanStatus(fmi2Terminated)
    assert host.messages == []
    fmu.setDebugLogging(True, [])
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 2
    assert "payload_kg = 1000" in host.errors("quiet")[-1]
    _close(fmu)


def test_state_rollback_repeats_the_run_bit_for_bit(wing_fmu):
    """30 modes, u_g = 1 m/s: getFMUstate/setFMUstate (and serialisation) used to differ
    from the original run by ~1 ulp (3.6e-12)."""
    host = Host(wing_fmu)
    fmu = host.new("rb", {"u_g_m_s": 1.0, "t_g_s": 1.0})
    h = 0.01
    for k in range(20):
        fmu.doStep(k * h, h)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)

    def run():
        rows = []
        for k in range(20, 50):
            fmu.doStep(k * h, h)
            rows.append(fmu.getReal(host.vr(WING_OUTPUTS)))
        return np.array(rows)

    first = run()
    fmu.setFMUstate(state)
    again = run()
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    third = run()
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(third, first)
    assert np.ptp(first[:, WING_OUTPUTS.index("M2_mid")]) > 1.0  # the gust moves the wing
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
    _close(fmu)


def test_garbage_state_is_refused_and_the_instance_recovers(goland_fmu):
    """Deserialising garbage used to be fmi2Fatal (the instance released)."""
    host = Host(goland_fmu)
    fmu = host.new("g", {"n_modes": 4})
    fmu.doStep(0.0, 0.01)
    good = fmu.getFMUstate()
    for blob in (b"\x00garbage", b'{"some": "json"}', b"[1, 2]"):
        bad = fmu.deSerializeFMUstate(blob)  # fmi2OK: pythonfmu cannot give fmi2Error
        fmu.setFMUstate(bad)
        assert "fmi2SetFMUstate ignored" in host.errors("g")[-1]
        assert fmi_status(fmu.doStep, 0.01, 0.01) == 2
        assert "invalid state" in host.errors("g")[-1]
        fmu.freeFMUstate(bad)
        fmu.setFMUstate(good)
        assert fmi_status(fmu.doStep, 0.01, 0.01) == 0
        fmu.setFMUstate(good)
    fmu.freeFMUstate(good)
    _close(fmu)


def test_fmu_in_a_python_without_numba(wing_fmu, tmp_path):
    """A host Python where numba cannot be imported runs the FMU on the numpy path
    (flexase.dynamics.kernels), with the outputs of this process's run (numba if
    installed) to 1e-10."""
    options = dict(stop_time=0.3, step_size=0.01, start_values={"n_modes": 12, "u_g_m_s": 1.0,
                                                                "t_g_s": 0.2})
    script = textwrap.dedent(f"""
        import sys
        sys.modules["numba"] = None
        import numpy as np
        from fmpy import simulate_fmu
        r = simulate_fmu({str(wing_fmu)!r}, **{options!r})
        np.save({str(tmp_path / "numpy.npy")!r}, np.column_stack([r[n] for n in {WING_OUTPUTS!r}]))
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    here = simulate_fmu(str(wing_fmu), **options)
    reference = np.column_stack([here[n] for n in WING_OUTPUTS])
    other = np.load(tmp_path / "numpy.npy")
    assert np.abs(reference - reference[0]).max() > 1e-3  # the gust moves the aircraft
    assert np.abs(other - reference).max() <= 1e-10 * np.abs(reference).max()


# ---------------------------------------------------------------- range of validity (issue 11)
def test_a_50_ms_darpa_gust_sets_diverged_in_the_fmu(wing_fmu):
    """The FMU ran 30 s of a 50 m/s DARPA gust with every status OK (pitch 89.99 deg, alpha
    27 deg); now doStep is discarded once a strip's angle of attack passes 15 deg, `diverged`
    turns true and the log names the reason."""
    host = Host(wing_fmu)
    fmu = host.new("gust50", {**FAST, "u_g_m_s": 50.0, "t_g_s": 1.0})
    h, t = 0.01, 0.0
    try:
        while t < 1.0:
            fmu.doStep(t, h)
            t += h
    except FMICallException as exc:
        assert exc.status == 2  # fmi2Discard
    assert t < 0.5 and fmu.getBoolean(host.vr(["diverged"]))[0]
    assert any("outside the model's range of validity: angle of attack" in m for m in host.errors("gust50"))
    fmu.freeInstance()


def test_a_model_the_slave_refuses_is_named_by_the_users_file_and_leaves_no_partial_dist(tmp_path):
    """Build errors named pythonfmu's temporary copy (/tmp/pythonfmu_*/model.toml) and left
    the controller FMU in dist/ after the plant failed."""
    from flexase.errors import InputError
    from flexase.fmi.build import build_all

    clash = tmp_path / "clash.toml"
    clash.write_text((MODELS / "flying_wing.toml").read_text().replace('name = "v2_mid"', 'name = "pitch_deg"'))
    controller = save_controller(tmp_path / "k.npz", [[-1.0]], [[1.0, 0.0]], [[0.0]], [[0.0, 0.0]], [0.0],
                                 [0.0, 0.0], ["pitch_deg", "v3_mid"], ["deg", "m/s"], ["flap_symmetric_deg"],
                                 ["deg"])
    dist = tmp_path / "dist"
    dist.mkdir()
    (dist / "old.txt").write_text("kept")
    with pytest.raises(InputError) as info:
        build_all(clash, controller, dist)
    message = str(info.value)
    assert f"{clash}: measurement names" in message and "pythonfmu_" not in message
    assert sorted(p.name for p in dist.iterdir()) == ["old.txt"]
