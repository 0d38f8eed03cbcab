"""The FMUs as a drop-in component (issue 21): bad value references and type mismatches
never take the host down, and the instance goes on exactly as a clean one."""

from __future__ import annotations

from pathlib import Path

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
    good = host.ref("alpha_deg")
    values = fmu.getReal([good, BAD_VR, good])
    assert values[0] == values[2] and np.isfinite(values[0]) and np.isnan(values[1])
    assert read_model_description(str(wing_fmu)).modelVariables[good].name == "alpha_deg"
    fmu.terminate()
    fmu.freeInstance()
