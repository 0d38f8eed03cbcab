"""The plant FMU's inputs mean what its model description says (issue 21, item 6).

The inputs are absolute; the plant never overwrites them.  Their ``start`` is the trim
of the default parameters (computed by the build), every input's trim value is a
calculated parameter ``trim.<input>``, and ``flexase.fmi.cosim`` feeds those, so a
co-simulation at another payload still starts trimmed.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from conftest import trivial_controller
from fmi_host import Host
from flexase.fmi.build import build_controller_fmu, build_plant_fmu
from flexase.fmi.cosim import cosimulate
from flexase.fmi.input_starts import INPUT_STARTS_FILE

REPO = Path(__file__).resolve().parents[1]
WING = REPO / "models" / "flying_wing.toml"
OTHER = {"payload_kg": 150.0, "n_modes": 8}  # not the default payload (the model file's) or basis
OUTPUTS = ["v2_mid", "v3_mid", "M2_mid", "pitch_deg", "alpha_ref_deg"]
OFF_TRIM = "differ from it"


@pytest.fixture(scope="module")
def wing_fmu(tmp_path_factory) -> Path:
    return build_plant_fmu(WING, tmp_path_factory.mktemp("inputs_wing"))


@pytest.fixture(scope="module")
def controller_fmu(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("inputs_ctrl")
    npz = trivial_controller(folder / "controller.npz")
    return build_controller_fmu(npz, folder)


def _inputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "input"]


def _off_trim_warnings(host: Host, instance: str) -> list[str]:
    return [m for i, s, m in host.messages if i == instance and s == 1 and OFF_TRIM in m]


@pytest.mark.parametrize("params", [{}, OTHER, {**OTHER, "start_at_trim": False}],
                         ids=["default", "other-payload", "no-trim"])
def test_every_plant_input_start_is_its_value_after_initialisation(wing_fmu, params):
    host = Host(wing_fmu)
    names = _inputs(host.md)
    fmu = host.new("plant", params)
    assert fmu.getReal(host.vr(names)) == [float(host.var[n].start) for n in names]
    fmu.terminate()
    fmu.freeInstance()


def test_every_controller_input_start_is_its_value_after_initialisation(controller_fmu):
    host = Host(controller_fmu)
    names = _inputs(host.md)
    fmu = host.new("controller")
    got = fmu.getReal(host.vr(names))
    assert got == [float(host.var[n].start) for n in names]
    assert got == [float(host.var[f"y0.{n}"].start) for n in names] == [-0.9, 0.0]
    fmu.terminate()
    fmu.freeInstance()


def test_the_starts_are_the_trim_of_the_default_parameters(wing_fmu):
    """Cross-check with the Python API: the trim of AircraftPlant at the FMU's defaults."""
    from flexase.runtime.plant import AircraftPlant

    with zipfile.ZipFile(wing_fmu) as zf:
        shipped = json.loads(zf.read(f"resources/{INPUT_STARTS_FILE}"))["inputs"]
    md = read_model_description(str(wing_fmu))
    start = {n: float(v.start) for n in _inputs(md) for v in md.modelVariables if v.name == n}
    assert start == shipped  # the model description round-trips the shipped values exactly
    plant = AircraftPlant(WING)
    plant.initialize(True)
    trim = plant.trim_inputs()
    assert trim["flap_symmetric_deg"] != 0.0 and trim["thrust_symmetric_N"] > 10.0
    for name, value in trim.items():
        assert start[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
    assert start["gust_velocity_m_s"] == 0.0
    host = Host(wing_fmu)
    fmu = host.new("default")
    trims = [f"trim.{n}" for n in trim]
    assert fmu.getReal(host.vr(trims)) == pytest.approx([start[n] for n in trim], rel=1e-9, abs=1e-12)
    assert _off_trim_warnings(host, "default") == []
    fmu.terminate()
    fmu.freeInstance()


def test_off_trim_inputs_warn_once_and_run_as_set(wing_fmu):
    host = Host(wing_fmu)
    naive = host.new("naive", OTHER)
    warnings = _off_trim_warnings(host, "naive")
    assert len(warnings) == 1
    assert "flap_symmetric_deg = " in warnings[0] and "thrust_symmetric_N = " in warnings[0]
    assert "flap_differential_deg" not in warnings[0] and "trim.<input>" in warnings[0]

    fed = host.new("fed", OTHER, init=False)
    fed.enterInitializationMode()
    names = [n for n in _inputs(host.md) if f"trim.{n}" in host.var]
    trim = fed.getReal(host.vr([f"trim.{n}" for n in names]))
    assert trim != [float(host.var[n].start) for n in names]  # another payload, another trim
    fed.setReal(host.vr(names), trim)
    fed.exitInitializationMode()
    assert _off_trim_warnings(host, "fed") == [] and fed.getReal(host.vr(names)) == trim

    rates = {}
    for name, fmu in (("naive", naive), ("fed", fed)):
        y0 = np.array(fmu.getReal(host.vr(OUTPUTS)))
        fmu.doStep(0.0, 0.01)
        rates[name] = np.abs(np.array(fmu.getReal(host.vr(OUTPUTS))) - y0) / 0.01
        fmu.terminate()
        fmu.freeInstance()
    # the naive host runs its inputs (off trim): the aircraft moves (measured: v3 about
    # 1 m/s^2, M2 about 10 N.m/s); fed the trim, it stays (about 1e-9 per second)
    assert rates["naive"][OUTPUTS.index("v3_mid")] > 0.1 and rates["naive"][OUTPUTS.index("M2_mid")] > 1.0
    assert np.all(rates["fed"] < 1e-6), rates["fed"]


def test_cosimulation_at_another_payload_starts_trimmed(wing_fmu, controller_fmu):
    """flexase.cosim feeds trim.<input> to the exogenous inputs and aligns the controller's
    u0 with it (the campaigns' call): the first step barely moves the aircraft."""
    res = cosimulate(wing_fmu, controller_fmu, step=0.01, t_end=0.03, gust=dict(OTHER),
                     start_at_trim=True, align_commands=True)
    assert res.completed, res.status
    assert not [m for m in res.messages if OFF_TRIM in m]
    host = Host(wing_fmu)
    fmu = host.new("trim", OTHER)
    trim = dict(zip(["flap_symmetric_deg", "thrust_symmetric_N"],
                    fmu.getReal(host.vr(["trim.flap_symmetric_deg", "trim.thrust_symmetric_N"]))))
    fmu.terminate()
    fmu.freeInstance()
    for name, value in trim.items():
        assert res.operating_point[f"u0.{name}"] == value and res[name][0] == value
        assert value != float(host.var[name].start)
    for name in OUTPUTS:
        rate = abs(res[name][1] - res[name][0]) / 0.01
        assert rate < 1e-6, (name, rate)  # off trim: about 1 (test above)


def test_a_trim_that_fails_at_build_is_a_notice_not_silent(models_dir, monkeypatch, tmp_path):
    """No trim at the default parameters: the inputs start at 0 and the build says why (the
    note becomes a build notice); a clamped model has no trim to find and says nothing."""
    from flexase.errors import TrimFailed
    from flexase.fmi.input_starts import default_trim_inputs
    from flexase.runtime.plant import AircraftPlant

    assert default_trim_inputs(models_dir / "goland.toml") == ({}, "")

    def fail(self, *args, **kwargs):
        raise TrimFailed("trim: did not converge (injected)")

    monkeypatch.setattr(AircraftPlant, "initialize", fail)
    inputs, note = default_trim_inputs(WING)
    assert inputs == {} and note.startswith("no trim at the default parameters (trim: did not converge (injected))")
    notices = []
    fmu = build_plant_fmu(WING, tmp_path, ship_kernels=False, notices=notices)
    assert notices == [f"plant FMU: {note}"]
    with zipfile.ZipFile(fmu) as archive:
        assert json.loads(archive.read(f"resources/{INPUT_STARTS_FILE}"))["inputs"] == {}
