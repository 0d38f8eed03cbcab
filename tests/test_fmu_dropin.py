"""The FMUs as a drop-in component (issue 21): bad value references and type mismatches
never take the host down, and the instance goes on exactly as a clean one."""

from __future__ import annotations

import gc
import importlib.metadata
import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import read_model_description

from fmi_host import Host, fmi_status
from flexase.fmi.build import build_controller_fmu, build_plant_fmu
from flexase.fmi.controller_file import save_controller

REPO = Path(__file__).resolve().parents[1]
FATAL = 4
BAD_VR = 9999
N_STEPS, H = 100, 0.01


@pytest.fixture(scope="module")
def wing_fmu(tmp_path_factory) -> Path:
    return build_plant_fmu(REPO / "models" / "flying_wing.toml", tmp_path_factory.mktemp("dropin_wing"))


@pytest.fixture(scope="module")
def small_controller_fmu(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("dropin_ctrl")
    npz = save_controller(
        folder / "controller.npz", A=np.array([[-2.0, 1.0], [0.0, -3.0]]), B=np.array([[1.0], [0.5]]),
        C=np.array([[1.0, -1.0]]), D=np.array([[0.2]]), u0=np.array([0.5]), y0=np.array([0.1]),
        input_names=["v3_mid"], input_units=["m/s"], output_names=["flap_symmetric_deg"],
        output_units=["deg"], description="drop-in test controller")
    return build_controller_fmu(npz, folder)


def _hostile_calls(host: Host, fmu) -> list[tuple[str, int]]:
    """Every get/set of Real, Integer, Boolean and String on an unknown reference and on a
    reference of another type; returns (call, status) pairs."""
    by_type = {t: next(v.valueReference for v in host.md.modelVariables if v.type == t)
               for t in ("Real", "Integer", "Boolean")}
    other = {"Real": by_type["Boolean"], "Integer": by_type["Real"], "Boolean": by_type["Real"],
             "String": by_type["Real"]}
    calls = []
    for vr in (BAD_VR, None):
        for kind, value in (("Real", 1.5), ("Integer", 3), ("Boolean", True), ("String", "x")):
            ref = BAD_VR if vr is not None else other[kind]
            calls.append((f"get{kind}({ref})", fmi_status(getattr(fmu, f"get{kind}"), [ref])))
            calls.append((f"set{kind}({ref})", fmi_status(getattr(fmu, f"set{kind}"), [ref], [value])))
    outputs = [v.valueReference for v in host.md.modelVariables if v.causality == "output"
               and v.type == "Real"]
    calls.append(("setReal(output)", fmi_status(fmu.setReal, outputs[:1], [123.0])))
    return calls


def _run(host: Host, fmu, n_steps: int) -> np.ndarray:
    outputs = [v.valueReference for v in host.md.modelVariables if v.causality == "output"
               and v.type == "Real"]
    inputs = [v.valueReference for v in host.md.modelVariables if v.causality == "input"]
    rows = [fmu.getReal(outputs)]
    for k in range(n_steps):
        fmu.setReal(inputs[:1], [0.01 * np.sin(0.3 * k)])
        fmu.doStep(k * H, H)
        rows.append(fmu.getReal(outputs))
    return np.array(rows)


@pytest.mark.parametrize("which", ["plant", "controller"])
def test_bad_references_are_logged_errors_and_the_run_is_unchanged(which, wing_fmu, small_controller_fmu):
    path = wing_fmu if which == "plant" else small_controller_fmu
    host = Host(path)
    params = {"n_modes": 8} if which == "plant" else {}
    clean = host.new("clean", params)
    expected = _run(host, clean, N_STEPS)
    clean.terminate()
    clean.freeInstance()

    fmu = host.new("hostile", params, init=False)
    before = _hostile_calls(host, fmu)       # instantiated
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    after = _hostile_calls(host, fmu)        # stepping
    assert [c for c, s in before + after if s >= FATAL] == []
    errors = host.errors("hostile")
    assert len(errors) >= len(before) + len(after)   # every bad call logged
    assert any(f"value reference {BAD_VR}" in m for m in errors)
    assert any("not a Real" in m for m in errors) and any("not a String" in m for m in errors)
    assert any("cannot set" in m for m in errors)
    got = _run(host, fmu, N_STEPS)
    np.testing.assert_array_equal(got, expected)  # the instance went on exactly as a clean one
    assert host.errors("clean") == []
    fmu.terminate()
    fmu.freeInstance()


def test_getters_serve_the_good_references_of_a_mixed_call(wing_fmu):
    host = Host(wing_fmu)
    fmu = host.new("mixed", {"n_modes": 8})
    good = host.ref("trim.alpha_deg")
    values = fmu.getReal([good, BAD_VR, good])
    assert values[0] == values[2] and np.isfinite(values[0]) and np.isnan(values[1])
    assert read_model_description(str(wing_fmu)).modelVariables[good].name == "trim.alpha_deg"
    fmu.terminate()
    fmu.freeInstance()


# ---------------------------------------------------------------- first use, environment
FIRST_USE = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy import calloc, free
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
path, n = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
messages = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: messages.append([status, msg.decode()]))
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
path_before, modules_before = list(sys.path), set(sys.modules)
folders = []
for i in range(n):
    folder = extract(path)
    folders.append(str(folder))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=f"p{i}")
    fmu.instantiate(callbacks=cb, loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.01)
    fmu.terminate()
    fmu.freeInstance()
new_modules = {m: str(getattr(sys.modules[m], "__file__", None) or "") for m in set(sys.modules) - modules_before}
print(json.dumps({"messages": messages, "path_before": [str(p) for p in path_before],
                  "path_after": [str(p) for p in sys.path],
                  "new_modules": new_modules, "folders": folders, "prefix": sys.prefix,
                  "base_prefix": sys.base_prefix}))
"""


def _first_use(fmu: Path, n: int = 1, **env) -> dict:
    import json
    import os
    import subprocess
    import sys

    clean = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "FLEXASE_NUMBA_CACHE")
             and not k.startswith("NUMBA_")}
    run = subprocess.run([sys.executable, "-c", FIRST_USE, str(fmu), str(n)], capture_output=True, text=True,
                         env={**clean, "OPENBLAS_NUM_THREADS": "1", **env}, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def _shipped(fmu: Path) -> dict[str, bytes]:
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        return {Path(n).name: zf.read(n) for n in zf.namelist() if n.startswith("resources/numba_kernels/")}


def _cache_files(folder: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in folder.rglob("*") if f.suffix in (".nbi", ".nbc")}


def test_first_use_loads_the_shipped_kernels_and_logs_versions_and_path(wing_fmu, tmp_path):
    """An empty user cache: the FMU seeds it with the generic kernels it ships and numba
    loads them -- the cache files afterwards are exactly the shipped ones (a compile would
    have rewritten the index and added code).  One log line names the versions and the
    compute path."""
    shipped = _shipped(wing_fmu)
    assert any(n.endswith(".nbi") for n in shipped) and any(n.endswith(".nbc") for n in shipped)
    xdg = tmp_path / "xdg"
    xdg.mkdir()
    out = _first_use(wing_fmu, XDG_CACHE_HOME=str(xdg))
    assert _cache_files(xdg) == shipped
    lines = [m for s, m in out["messages"] if "compute path" in m]
    assert len(lines) == 1
    import numba
    import numpy
    import scipy

    assert f"numpy {numpy.__version__}, scipy {scipy.__version__}, numba {numba.__version__}" in lines[0]
    assert "generic x86-64 code shipped in the FMU" in lines[0]
    assert not [m for s, m in out["messages"] if s >= 1]  # no warning, no error


def test_unwritable_cache_uses_the_fmu_folder_once_with_one_warning(wing_fmu, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")  # under a file no one can create a folder, root included
    out = _first_use(wing_fmu, n=2, XDG_CACHE_HOME=str(blocker / "cache"))
    warnings = [m for s, m in out["messages"] if s == 1]
    assert len(warnings) == 1 and "cannot be written" in warnings[0]
    assert not [m for s, m in out["messages"] if s >= 2]
    first = Path(out["folders"][0]) / "resources" / "kernel_cache"
    assert _cache_files(first) == _shipped(wing_fmu)  # loaded, not compiled
    assert not (Path(out["folders"][1]) / "resources" / "kernel_cache").exists()  # once per process


def test_a_python_host_keeps_its_own_path_and_modules(wing_fmu, small_controller_fmu, tmp_path):
    """After the plant ran in fmpy, sys.path is as the host left it, and every module
    imported since comes from the FMU's own folder or from the host's own Python."""
    out = _first_use(wing_fmu, XDG_CACHE_HOME=str(tmp_path))
    assert out["path_after"] == out["path_before"]
    own = [out["prefix"], out["base_prefix"], *out["folders"], str(tmp_path)]  # tmp_path: the kernel copies
    strays = {m: f for m, f in out["new_modules"].items()
              if f and not any(str(Path(f).resolve()).startswith(str(Path(p).resolve())) for p in own)}
    assert strays == {}
    assert any(m.startswith("flexase") for m in out["new_modules"])


def test_versions_outside_the_range_refuse_instantiation(small_controller_fmu, tmp_path):
    """A build record of numpy 1.26 (the running numpy is 2.x): fmi2Instantiate refuses,
    naming the version, instead of running on a numpy the FMU was not built with."""
    import json
    import zipfile

    from fmpy import extract

    folder = Path(extract(str(small_controller_fmu)))
    record_file = folder / "resources" / "python_env.json"
    record = json.loads(record_file.read_text())
    record["packages"]["numpy"] = "1.26.4"
    record_file.write_text(json.dumps(record))
    script = f"""
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description({str(small_controller_fmu)!r})
fmu = FMU2Slave(guid=md.guid, unzipDirectory={str(folder)!r}, modelIdentifier="HinfController", instanceName="c")
try:
    fmu.instantiate()
except Exception as exc:
    print("REFUSED", exc)
"""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert "REFUSED" in run.stdout, run.stdout + run.stderr
    assert "numpy" in run.stderr and "1.26.4" in run.stderr and "outside the versions it supports" in run.stderr
    assert zipfile.is_zipfile(small_controller_fmu)


def test_a_python_host_is_never_given_the_build_environment(tmp_path):
    """pyfmu_host.require in a Python host whose environment lacks a module that the
    build's recorded site-packages have: ImportError naming it, and sys.path unchanged
    (the build's folders are offered to embedded interpreters only)."""
    import json
    import subprocess
    import sys

    build_site = tmp_path / "build-site"
    (build_site / "flexase_probe_pkg").mkdir(parents=True)
    (build_site / "flexase_probe_pkg" / "__init__.py").write_text("")
    resources = tmp_path / "resources"
    resources.mkdir()
    (resources / "python_env.json").write_text(json.dumps({
        "python": {"version": ".".join(map(str, sys.version_info[:3]))}, "packages": {},
        "site_packages": [str(build_site)]}))
    script = f"""
import sys
sys.path.insert(0, {str(REPO / "fmu_src")!r})
import pyfmu_host
before = list(sys.path)
try:
    pyfmu_host.require({str(resources)!r}, ("flexase_probe_pkg",), "probe")
except ImportError as exc:
    print("REFUSED", "cannot import flexase_probe_pkg" in str(exc))
print("PATH_SAME", sys.path == before)
"""
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert "REFUSED True" in run.stdout and "PATH_SAME True" in run.stdout, run.stdout + run.stderr


# The SI definitions of the units the FMUs may use, written out here from the units'
# definitions (1 N = 1 kg m s^-2, 1 deg = pi/180 rad), not from the build's unit parser.
SI_UNITS = {
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "deg": {"rad": 1, "factor": math.pi / 180}, "deg/s": {"rad": 1, "s": -1, "factor": math.pi / 180},
    "kg": {"kg": 1}, "kg/m3": {"kg": 1, "m": -3}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "s": {"s": 1}, "1/s": {"s": -1},
}


@pytest.mark.parametrize("which", ["plant", "controller"])
def test_the_model_description_tells_the_truth(which, wing_fmu, small_controller_fmu):
    """Issue 21, item 7: the package's version, a DefaultExperiment, a BaseUnit with the SI
    definition on every unit a variable uses, and binaries only for the platform built here."""
    fmu = wing_fmu if which == "plant" else small_controller_fmu
    with zipfile.ZipFile(fmu) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        binaries = {name.split("/")[1] for name in archive.namelist()
                    if name.startswith("binaries/") and not name.endswith("/")}
    assert root.get("version") == importlib.metadata.version("flexase")
    experiment = root.find("DefaultExperiment")
    assert experiment is not None and float(experiment.get("stepSize")) > 0
    assert float(experiment.get("stopTime")) > float(experiment.get("startTime", "0"))
    assert binaries == {"linux64"}
    units = {unit.get("name"): unit.find("BaseUnit") for unit in root.iter("Unit")}
    used = {real.get("unit") for real in root.iter("Real") if real.get("unit")}
    assert used and used <= set(units), used - set(units)
    for name in used:
        base = units[name]
        assert base is not None, f"unit {name} has no BaseUnit"
        got = {key: (float(value) if key == "factor" else int(value)) for key, value in base.attrib.items()
               if key != "offset"}
        want = SI_UNITS[name]
        assert set(got) == set(want) and all(math.isclose(got[k], want[k], rel_tol=1e-12) for k in want), (name, got)



@pytest.mark.parametrize("which", ["FlexibleAircraft", "HinfController"])
def test_a_freed_instance_is_freed_at_once_not_by_the_cyclic_collector(wing_fmu, small_controller_fmu, which):
    """No reference cycle holds a slave (its getters hold it weakly): fmi2FreeInstance frees
    it at once, and instantiation no longer runs gc.collect().  The instance is frozen
    (gc.freeze: out of the collector's reach) once initialised, so only reference counting
    can free it; the plant's stepping garbage made later is collected."""
    host = Host(wing_fmu if which == "FlexibleAircraft" else small_controller_fmu)

    def alive() -> set[int]:
        return {id(o) for o in gc.get_objects() if type(o).__name__ in (which, "AircraftPlant")}

    gc.collect()
    before = alive()
    fmu = host.new("freed", {"n_modes": 8} if which == "FlexibleAircraft" else {})
    created = alive() - before
    gc.freeze()
    try:
        fmu.doStep(0.0, H)
        fmu.terminate()
        fmu.freeInstance()
        gc.collect()  # the objects made after the freeze only
    finally:
        gc.unfreeze()
    left = alive() - before
    assert len(created) == (2 if which == "FlexibleAircraft" else 1)  # the slave (and its plant)
    assert left == set()
    assert host.errors("freed") == []


def test_numba_cache_dir_at_build_time_still_ships_the_kernels(wing_fmu, tmp_path, monkeypatch):
    """numba caches in NUMBA_CACHE_DIR when it is set, where the build did not look: the FMU
    shipped no kernels, silently.  The build compiles without it."""
    elsewhere = tmp_path / "numba-cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(elsewhere))
    notices: list[str] = []
    fmu = build_plant_fmu(REPO / "models" / "flying_wing.toml", tmp_path / "out", notices=notices)
    shipped = _shipped(fmu)
    assert any(n.endswith(".nbc") for n in shipped) and shipped == _shipped(wing_fmu)
    assert notices == []
    # numba did not compile into NUMBA_CACHE_DIR (with it, a fresh kernel cache shipped nothing)
    assert not elsewhere.exists() or not any(elsewhere.rglob("*.nbi"))
