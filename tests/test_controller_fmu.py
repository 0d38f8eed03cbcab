"""HinfController FMU: numpy expm/ZOH, controller file, build, FMI behaviour."""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from fmi_host import Host, fmi_status
from flexase.fmi.build import build_controller_fmu
from flexase.fmi.controller_file import (ControllerFileError, load_controller, save_controller,
                                         validate_controller)

REPO = Path(__file__).resolve().parents[1]

# A 3-state controller with 2 inputs (one without feed-through) and 2 outputs (one with).
A_K = np.array([[-4.0, 1.0, 0.0], [-1.0, -4.0, 0.5], [0.0, 0.0, -0.5]])
B_K = np.array([[1.0, 0.0], [0.0, 2.0], [0.3, -0.1]])
C_K = np.array([[1.0, -2.0, 0.5], [0.0, 1.0, 1.0]])
D_K = np.array([[-3.0, 0.0], [0.0, 0.0]])
U0 = np.array([1.5, -0.25])
Y0 = np.array([0.1, 20.0])
IN, IN_UNITS = ["v3_mid", "M2_root"], ["m/s", "N.m"]
OUT, OUT_UNITS = ["flap_sym", "thrust_sym"], ["rad", "N"]


def _save(path: Path, **over) -> Path:
    kw = dict(A=A_K, B=B_K, C=C_K, D=D_K, u0=U0, y0=Y0, input_names=IN, input_units=IN_UNITS,
              output_names=OUT, output_units=OUT_UNITS)
    kw.update(over)
    return save_controller(path, **kw, description="unit-test controller")


def _slave_module():
    """fmu_src/HinfController.py imported under a private name (not 'HinfController')."""
    spec = importlib.util.spec_from_file_location("_hinf_controller_under_test",
                                                  REPO / "fmu_src" / "HinfController.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def ctrl_npz(tmp_path_factory) -> Path:
    return _save(tmp_path_factory.mktemp("ctrl") / "controller.npz")


@pytest.fixture(scope="session")
def controller_fmu(ctrl_npz, tmp_path_factory) -> Path:
    return build_controller_fmu(ctrl_npz, tmp_path_factory.mktemp("ctrl_fmu"))


# --------------------------------------------------------------------------------------
# numpy-only expm and ZOH
# --------------------------------------------------------------------------------------
def test_expm_matches_scipy():
    expm = _slave_module().expm
    rng = np.random.default_rng(1)
    assert expm(np.zeros((0, 0))).shape == (0, 0)
    np.testing.assert_allclose(expm(np.zeros((3, 3))), np.eye(3), atol=0)
    for n in (1, 2, 5, 12, 30):
        for scale in (1e-3, 0.3, 3.0, 40.0):
            M = rng.standard_normal((n, n)) * scale / np.sqrt(n)
            M -= 0.5 * scale * np.eye(n)  # mostly stable, as controller dynamics are
            ref = scipy.linalg.expm(M)
            err = np.linalg.norm(expm(M) - ref) / max(np.linalg.norm(ref), 1e-300)
            assert err < 1e-12, (n, scale, err)
    # lightly damped oscillator with large h (many squarings)
    M = np.array([[0.0, 1.0], [-400.0, -0.2]]) * 2.0
    np.testing.assert_allclose(expm(M), scipy.linalg.expm(M), rtol=1e-9, atol=1e-12)


def test_zoh_matches_cont2discrete():
    zoh = _slave_module().zoh_discretise
    for h in (1e-3, 0.05, 0.7):
        Ad, Bd = zoh(A_K, B_K, h)
        ref = scipy.signal.cont2discrete((A_K, B_K, C_K, D_K), h, method="zoh")
        np.testing.assert_allclose(Ad, ref[0], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(Bd, ref[1], rtol=1e-13, atol=1e-15)


def test_controller_module_is_numpy_only():
    for name in ("HinfController.py", "pyfmu_host.py", "pyfmu_checks.py"):  # with its helpers
        src = (REPO / "fmu_src" / name).read_text()
        imports = [ln.strip() for ln in src.splitlines() if ln.strip().startswith(("import ", "from "))]
        for line in imports:
            assert "flexase" not in line and "scipy" not in line, (name, line)
    # and what a fresh process holds after importing it
    script = ("import sys; sys.path[:0] = [sys.argv[1]]; import HinfController; "
              "print(sorted(m for m in sys.modules if m.split('.')[0] in ('flexase', 'scipy')))")
    run = subprocess.run([sys.executable, "-c", script, str(REPO / "fmu_src")], capture_output=True,
                         text=True, cwd=REPO / "fmu_src", timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


# --------------------------------------------------------------------------------------
# controller file
# --------------------------------------------------------------------------------------
def test_controller_file_round_trip_and_deterministic(tmp_path):
    a = _save(tmp_path / "a.npz")
    b = _save(tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    data = load_controller(a)
    np.testing.assert_array_equal(data.A, A_K)
    np.testing.assert_array_equal(data.D, D_K)
    assert (data.nz, data.ny, data.nu) == (3, 2, 2)
    assert data.input_names == tuple(IN) and data.output_units == tuple(OUT_UNITS)
    assert data.description == "unit-test controller"


@pytest.mark.parametrize("over, match", [
    (dict(B=np.ones((3, 3))), r"B has shape \(3, 3\), expected \(3, 2\)"),
    (dict(C=np.ones((2, 2))), r"C has shape"),
    (dict(A=np.ones((3, 2))), r"A must be square"),
    (dict(A=np.where(np.eye(3) > 0, np.nan, A_K)), r"A\[0, 0\] is not finite"),
    (dict(u0=[1.0]), r"u0 has length 1, expected 2"),
    (dict(y0=[0.0, math.inf]), r"y0\[1\] is not finite"),
    (dict(input_names=["a", "a"]), r"duplicate 'a'"),
    (dict(input_names=["a b", "c"]), r"not a valid FMI structured variable name"),
    (dict(output_names=["v3_mid", "x"]), r"both as input and output"),
    (dict(input_units=["m"]), r"input_units must hold 2 strings"),
])
def test_controller_file_errors(over, match):
    kw = dict(A=A_K, B=B_K, C=C_K, D=D_K, u0=U0, y0=Y0, input_names=IN, input_units=IN_UNITS,
              output_names=OUT, output_units=OUT_UNITS)
    kw.update(over)
    with pytest.raises(ControllerFileError, match=match):
        validate_controller(**kw)


def test_load_controller_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_controller(tmp_path / "missing.npz")
    np.savez(tmp_path / "partial.npz", A=A_K)
    with pytest.raises(ControllerFileError, match="missing keys"):
        load_controller(tmp_path / "partial.npz")


def test_static_gain_controller_allowed(tmp_path):
    path = _save(tmp_path / "static.npz", A=np.zeros((0, 0)), B=np.zeros((0, 2)), C=np.zeros((2, 0)))
    assert load_controller(path).nz == 0


# --------------------------------------------------------------------------------------
# where the slave finds its file
# --------------------------------------------------------------------------------------
def test_slave_locates_file_in_resources_then_env(ctrl_npz, tmp_path, monkeypatch):
    module = _slave_module()
    monkeypatch.delenv(module.CONTROLLER_FILE_ENV, raising=False)
    slave = module.HinfController(instance_name="a", resources=str(ctrl_npz.parent))
    assert [v.name for v in slave.vars.values()][:4] == IN + OUT
    with pytest.raises(FileNotFoundError, match=module.CONTROLLER_FILE_ENV):
        module.HinfController(instance_name="b", resources=str(tmp_path))
    monkeypatch.setenv(module.CONTROLLER_FILE_ENV, str(ctrl_npz))
    slave = module.HinfController(instance_name="c", resources=None)
    assert slave.nz == 3


# --------------------------------------------------------------------------------------
# the built FMU
# --------------------------------------------------------------------------------------
def test_controller_fmu_validates(controller_fmu):
    assert validate_fmu(str(controller_fmu)) == []
    md = read_model_description(str(controller_fmu))
    v = {x.name: x for x in md.modelVariables}
    assert [x.name for x in md.modelVariables if x.causality == "input"] == IN
    assert [x.name for x in md.modelVariables if x.causality == "output"] == OUT
    assert v["flap_sym"].initial == "calculated"          # D row non-zero
    assert v["thrust_sym"].initial == "exact" and float(v["thrust_sym"].start) == U0[1]
    assert v["M2_root"].unit == "N.m" and float(v["y0.M2_root"].start) == Y0[1]
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.generationDateAndTime is None
    with zipfile.ZipFile(controller_fmu) as zf:
        names = zf.namelist()
    assert "resources/controller.npz" in names
    assert not any(n.startswith("resources/flexase") for n in names)


def test_strictly_proper_controller_validates(tmp_path):
    npz = _save(tmp_path / "controller.npz", D=np.zeros((2, 2)))
    fmu = build_controller_fmu(npz, tmp_path / "out")
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    outs = [x for x in md.modelVariables if x.causality == "output"]
    assert all(x.initial == "exact" for x in outs)
    assert [float(x.start) for x in outs] == list(U0)


def test_simulate_fmu_step_response(controller_fmu):
    """fmpy.simulate_fmu with a step in the inputs; compare with the exact step response."""
    dy = np.array([0.2, -3.0])
    t_end, h = 2.0, 0.01
    signal = np.array([(0.0, *(Y0 + dy)), (t_end, *(Y0 + dy))],
                      dtype=[("time", float), (IN[0], float), (IN[1], float)])
    res = simulate_fmu(str(controller_fmu), stop_time=t_end, output_interval=h, input=signal,
                       output=OUT)
    t = res["time"]
    ref = []
    for tk in t:
        aug = scipy.linalg.expm(np.block([[A_K, B_K], [np.zeros((2, 5))]]) * tk)
        z = aug[:3, 3:] @ dy
        ref.append(U0 + C_K @ z + D_K @ dy)
    ref = np.array(ref)
    np.testing.assert_allclose(res[OUT[0]], ref[:, 0], atol=1e-12)
    np.testing.assert_allclose(res[OUT[1]], ref[:, 1], atol=1e-12)


def test_nan_input_is_rejected_and_host_survives(controller_fmu):
    host = Host(controller_fmu)
    fmu = host.new("bad")
    fmu.setReal([host.ref("M2_root")], [math.nan])
    with pytest.raises(FMICallException) as info:
        fmu.doStep(0.0, 0.01)
    assert info.value.status == 2  # fmi2Discard: pythonfmu cannot return fmi2Error
    errors = [m for _, s, m in host.messages if s == 3]
    assert errors and all("M2_root" in m for m in errors)
    assert any("doStep" in m and "M2_root=nan" in m for m in errors)
    fmu.terminate()
    fmu.freeInstance()

    fmu = host.new("good")
    fmu.setReal([host.ref("M2_root"), host.ref("v3_mid")], [Y0[1] + 1.0, Y0[0]])
    fmu.doStep(0.0, 0.01)
    out = fmu.getReal(host.vr(OUT))
    assert all(np.isfinite(out))
    fmu.terminate()
    fmu.freeInstance()


def test_planned_reads_and_writes_equal_the_checked_ones(controller_fmu):
    """Calls on the measurements only or the commands only take the slave's planned path; a
    call that also names a parameter (y0.M2_root) the checked one, variable by variable:
    the same bits in any order; a non-finite value in a planned write is still logged by
    name and refused."""
    host = Host(controller_fmu)
    planned, checked = host.new("planned"), host.new("checked")
    extra = host.ref("y0.M2_root")
    rng = np.random.default_rng(3)
    for k in range(8):
        y = Y0 + rng.standard_normal(2)
        planned.setReal(host.vr(IN), list(y))
        checked.setReal(host.vr(IN[::-1]) + [extra], list(y[::-1]) + [Y0[1]])
        assert planned.getReal(host.vr(OUT)) == checked.getReal(host.vr(OUT) + [extra])[:-1]
        assert planned.getReal(host.vr(OUT[::-1])) == planned.getReal(host.vr(OUT))[::-1]
        planned.doStep(k * 0.01, 0.01)
        checked.doStep(k * 0.01, 0.01)
    assert planned.getReal(host.vr(OUT)) == checked.getReal(host.vr(OUT) + [extra])[:-1]
    assert not host.errors("planned")
    assert host.errors("checked") and all("y0.M2_root" in m for m in host.errors("checked"))
    planned.setReal(host.vr(IN), [math.nan, Y0[1]])
    assert any("v3_mid" in m for m in host.errors("planned"))
    assert fmi_status(planned.doStep, 0.08, 0.01) == 2  # fmi2Discard
    for fmu in (planned, checked):
        fmu.terminate()
        fmu.freeInstance()


def test_fmu_state_get_set_and_serialize(controller_fmu):
    host = Host(controller_fmu)
    fmu = host.new("state")
    vr_in, vr_out = host.vr(IN), host.vr(OUT)
    fmu.setReal(vr_in, list(Y0 + [0.1, 1.0]))
    fmu.doStep(0.0, 0.05)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    fmu.doStep(0.05, 0.05)
    expected = fmu.getReal(vr_out)
    fmu.setFMUstate(state)
    fmu.doStep(0.05, 0.05)
    assert fmu.getReal(vr_out) == expected
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    fmu.doStep(0.05, 0.05)
    assert fmu.getReal(vr_out) == expected
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
    fmu.terminate()
    fmu.freeInstance()


def test_fixed_operating_point_set_after_initialisation_is_ignored(controller_fmu):
    """y0.* set after initialisation used to be accepted silently."""
    host = Host(controller_fmu)
    fmu = host.new("fixed")
    vr_y0, vr_out = host.ref("y0.v3_mid"), host.vr(OUT)
    before = fmu.getReal(vr_out)
    fmu.setReal([vr_y0], [Y0[0] + 5.0])
    assert fmu.getReal([vr_y0]) == [Y0[0]]
    assert "'y0.v3_mid' is fixed" in [m for _, s, m in host.messages if s == 3][-1]
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 0
    assert fmu.getReal(vr_out) == before  # inputs at y0: no deviation, u = u0
    fmu.terminate()
    fmu.freeInstance()


def test_controller_refuses_calls_out_of_sequence_and_stays_usable(controller_fmu):
    """doStep before initialisation, h <= 0 and time jumps are refused (logged, fmi2Discard);
    a garbage state is refused (it used to be fmi2Fatal)."""
    host = Host(controller_fmu)
    fmu = FMU2Slave(guid=host.md.guid, unzipDirectory=host.dir,
                    modelIdentifier=host.md.coSimulation.modelIdentifier, instanceName="seq")
    fmu.instantiate(callbacks=host.callbacks, loggingOn=True)
    fmu.setupExperiment(startTime=1.0)

    def last_error():
        return [m for _, s, m in host.messages if s == 3][-1]

    assert fmi_status(fmu.doStep, 1.0, 0.01) == 2 and "in instantiated" in last_error()
    fmu.enterInitializationMode()
    fmu.setReal([host.ref("y0.v3_mid")], [Y0[0]])  # allowed in initialisation mode
    fmu.exitInitializationMode()
    vr_in, vr_out = host.vr(IN), host.vr(OUT)
    fmu.setReal(vr_in, list(Y0 + [0.1, 1.0]))
    for h in (0.0, -0.01, math.nan):
        assert fmi_status(fmu.doStep, 1.0, h) == 2 and "positive and finite" in last_error()
    assert fmi_status(fmu.doStep, 0.0, 0.01) == 2 and "t = 1.0 s" in last_error()
    assert fmi_status(fmu.doStep, 1.0, 0.01) == 0
    good = fmu.getFMUstate()
    # a huge step is bounded work (scaling and squaring) and reaches the steady state
    assert fmi_status(fmu.doStep, 1.01, 1e6) == 0
    dy = np.array([0.1, 1.0])
    z_ss = -np.linalg.solve(A_K, B_K @ dy)
    np.testing.assert_allclose(fmu.getReal(vr_out), U0 + C_K @ z_ss + D_K @ dy, rtol=1e-9)
    fmu.setFMUstate(good)
    bad = fmu.deSerializeFMUstate(b"\x00 not a state")
    fmu.setFMUstate(bad)
    assert "fmi2SetFMUstate ignored" in last_error()
    assert fmi_status(fmu.doStep, 1.01, 0.01) == 2 and "invalid state" in last_error()
    fmu.setFMUstate(good)
    assert fmi_status(fmu.doStep, 1.01, 0.01) == 0
    for state in (good, bad):
        fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()


def test_controller_fmu_is_reproducible(ctrl_npz, controller_fmu, tmp_path):
    os.utime(ctrl_npz, (1e9, 1e9))  # a different mtime must not matter
    again = build_controller_fmu(ctrl_npz, tmp_path)
    assert again.read_bytes() == controller_fmu.read_bytes()
    guid = read_model_description(str(again)).guid
    assert uuid.UUID(guid).version == 5
    with zipfile.ZipFile(again) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert zf.namelist()[0] == "modelDescription.xml"
    # a different controller gives a different GUID
    other = build_controller_fmu(_save(tmp_path / "other" / "c.npz", u0=[0.0, 0.0]), tmp_path / "o")
    assert read_model_description(str(other)).guid != guid


def test_a_build_after_an_fmu_ran_in_the_process_is_the_same(ctrl_npz, controller_fmu, tmp_path):
    """Once an FMU has run, the imported pythonfmu is the FMU's bundled copy (shared
    sys.modules) whose folder fmpy has removed: the build used to write an FMU without
    binaries and without pythonfmu's Python files."""
    script = (f"from fmpy import simulate_fmu\n"
              f"simulate_fmu({str(controller_fmu)!r}, stop_time=0.02, step_size=0.01)\n"
              f"from flexase.fmi.build import build_controller_fmu\n"
              f"build_controller_fmu({str(ctrl_npz)!r}, {str(tmp_path)!r})\n")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "HinfController.fmu").read_bytes() == controller_fmu.read_bytes()


@pytest.mark.parametrize("content, match", [
    ("empty", r"empty.npz: not a readable .npz archive"),
    ("complex", r"complex.npz: A is complex \(complex128, imaginary parts up to 0.001\): a controller must be real"),
    ("strings", r"strings.npz: A must hold real numbers, got dtype <U1"),
    ("npy", r"npy.npz: a single array \(.npy\), not an .npz archive"),
])
def test_hostile_controller_files_name_the_file_and_the_key(tmp_path, content, match):
    """An empty .npz raised EOFError (a traceback in build_fmu.py), a complex A lost its
    imaginary part with only a warning, an A of strings gave a message without file or key."""
    path = tmp_path / f"{content}.npz"
    if content == "empty":
        path.write_bytes(b"")
    elif content == "npy":
        with open(path, "wb") as fh:
            np.save(fh, A_K)
    else:
        good = dict(np.load(_save(tmp_path / "good.npz")))
        good["A"] = A_K + 1e-3j if content == "complex" else np.full(A_K.shape, "a")
        np.savez(path, **good)
    with pytest.raises(ControllerFileError, match=match):
        load_controller(path)


def test_build_script_reports_a_hostile_controller_file_without_a_traceback(tmp_path):
    import subprocess
    import sys

    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    repo = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, str(repo / "build_fmu.py"), "--controller", str(empty), "--out",
                          str(tmp_path / "dist")], capture_output=True, text=True, cwd=repo, timeout=300)
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert f"{empty}: not a readable .npz archive" in run.stderr
    assert not any((tmp_path / "dist").glob("*.fmu"))
