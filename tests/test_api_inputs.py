"""Every public API function refuses a wrong type and an out-of-range value with a
:class:`flexase.errors.InputError` whose message names the bad argument (issue #19): no
raw ``TypeError``/``ValueError``/``AttributeError`` reaches the caller.

Each case fails in validation, before any long computation (the Goland wing and the
flying wing build their structures in well under a second)."""

from __future__ import annotations

from pathlib import Path

import pytest

import flexase
from flexase.analyses import campaign
from flexase.errors import FlexaseError, InputError

MODELS = Path(__file__).resolve().parents[1] / "models"
GOLAND = MODELS / "goland.toml"
WING = MODELS / "flying_wing.toml"
MISSING = MODELS / "no_such_model.toml"


def wrong(function, *args, **kwargs):
    """A call of ``flexase.<function>`` (or of a callable) with bad arguments."""
    return function, args, kwargs


def api(name):
    return lambda *args, **kwargs: getattr(flexase, name)(*args, **kwargs)


# (call, text the message must contain: the bad argument's name)
CASES = {
    # load_model
    "load_model None": (wrong(api("load_model"), None), "file name"),
    "load_model dict": (wrong(api("load_model"), {"beam": []}), "file name"),
    "load_model missing file": (wrong(api("load_model"), MISSING), "no_such_model.toml"),
    # modes
    "modes model None": (wrong(api("modes"), None), "model"),
    "modes model dict": (wrong(api("modes"), {"beam": []}), "model"),
    "modes missing file": (wrong(api("modes"), MISSING), "no_such_model.toml"),
    "modes n_modes string": (wrong(api("modes"), GOLAND, n_modes="3"), "n_modes"),
    "modes n_modes 0": (wrong(api("modes"), GOLAND, n_modes=0), "n_modes"),
    "modes n_modes 10**6": (wrong(api("modes"), GOLAND, n_modes=10 ** 6), "n_modes"),
    "modes payload string": (wrong(api("modes"), WING, payload_kg="heavy"), "payload_kg"),
    "modes payload negative": (wrong(api("modes"), WING, payload_kg=-1.0), "payload"),
    # static
    "static model None": (wrong(api("static"), None), "model"),
    "static load_scale string": (wrong(api("static"), GOLAND, load_scale="1"), "load_scale"),
    "static load_scale nan": (wrong(api("static"), GOLAND, load_scale=float("nan")), "load_scale"),
    "static n_modes 0": (wrong(api("static"), GOLAND, n_modes=0), "n_modes"),
    "static n_modes 10**6": (wrong(api("static"), GOLAND, n_modes=10 ** 6), "n_modes"),
    # flutter
    "flutter model int": (wrong(api("flutter"), 42), "model"),
    "flutter v_min string": (wrong(api("flutter"), GOLAND, v_min="fast"), "v_min"),
    "flutter v_min negative": (wrong(api("flutter"), GOLAND, v_min=-10.0), "v_min"),
    "flutter v_max below v_min": (wrong(api("flutter"), GOLAND, v_min=100.0, v_max=50.0), "v_max"),
    "flutter points float": (wrong(api("flutter"), GOLAND, points=4.5), "points"),
    "flutter points 0": (wrong(api("flutter"), GOLAND, points=0), "points"),
    "flutter air_density negative": (wrong(api("flutter"), GOLAND, air_density=-1.0), "air_density"),
    "flutter n_modes string": (wrong(api("flutter"), GOLAND, n_modes="12"), "n_modes"),
    "flutter n_modes 10**6": (wrong(api("flutter"), GOLAND, n_modes=10 ** 6), "n_modes"),
    # trim
    "trim None": (wrong(api("trim"), None), "model"),
    "trim dict": (wrong(api("trim"), {"flight": {}}), "model"),
    "trim missing file": (wrong(api("trim"), MISSING), "no_such_model.toml"),
    "trim payload string": (wrong(api("trim"), WING, payload_kg="227"), "payload_kg"),
    "trim payload negative": (wrong(api("trim"), WING, payload_kg=-5.0), "payload"),
    "trim n_modes string": (wrong(api("trim"), WING, n_modes="6"), "n_modes"),
    "trim n_modes 0": (wrong(api("trim"), WING, n_modes=0), "n_modes"),
    "trim n_modes 10**6": (wrong(api("trim"), WING, n_modes=10 ** 6), "n_modes"),
    "trim rigid string": (wrong(api("trim"), WING, rigid="yes"), "rigid"),
    "trim clamped model": (wrong(api("trim"), GOLAND), "free"),
    # stability
    "stability None": (wrong(api("stability"), None), "model"),
    "stability payload negative": (wrong(api("stability"), WING, payload_kg=-5.0), "payload"),
    "stability n_modes 10**6": (wrong(api("stability"), WING, n_modes=10 ** 6), "n_modes"),
    "stability rigid int": (wrong(api("stability"), WING, rigid=1), "rigid"),
    # linearise
    "linearise None": (wrong(api("linearise"), None), "model"),
    "linearise gust_shapes string": (wrong(api("linearise"), WING, rigid=True, gust_shapes="cosine"),
                                     "gust_shapes"),
    "linearise gust_shapes of strings": (wrong(api("linearise"), WING, rigid=True, gust_shapes=["cosine"]),
                                         "gust_shapes"),
    "linearise rotations string": (wrong(api("linearise"), WING, rigid=True, rotations="no"), "rotations"),
    "linearise n_modes 0": (wrong(api("linearise"), WING, n_modes=0), "n_modes"),
    # simulate
    "simulate None": (wrong(api("simulate"), None, rigid=True), "model"),
    "simulate t_end 0": (wrong(api("simulate"), WING, t_end=0.0, rigid=True), "t_end"),
    "simulate t_end negative": (wrong(api("simulate"), WING, t_end=-1.0, rigid=True), "t_end"),
    "simulate t_end string": (wrong(api("simulate"), WING, t_end="25", rigid=True), "t_end"),
    "simulate step negative": (wrong(api("simulate"), WING, step=-0.02, rigid=True), "step"),
    "simulate flap_pulse_deg string": (wrong(api("simulate"), WING, flap_pulse_deg="2", rigid=True),
                                       "flap_pulse_deg"),
    "simulate pulse_duration_s 0": (wrong(api("simulate"), WING, pulse_duration_s=0.0, rigid=True),
                                    "pulse_duration_s"),
    "simulate envelope dict": (wrong(api("simulate"), WING, envelope={"max_alpha_deg": 10}, rigid=True),
                               "envelope"),
    "simulate out int": (wrong(api("simulate"), WING, out=3, rigid=True), "out"),
    "simulate payload negative": (wrong(api("simulate"), WING, payload_kg=-1.0, rigid=True), "payload"),
    # design_hinf
    "design_hinf None": (wrong(api("design_hinf"), None), "model"),
    "design_hinf spec int": (wrong(api("design_hinf"), WING, spec=3), "spec"),
    "design_hinf spec missing": (wrong(api("design_hinf"), WING, spec=MISSING), "no_such_model.toml"),
    "design_hinf checks string": (wrong(api("design_hinf"), WING, checks="no"), "checks"),
    "design_hinf out dict": (wrong(api("design_hinf"), WING, out={}), "out"),
    "design_hinf n_modes string": (wrong(api("design_hinf"), WING, n_modes="30"), "n_modes"),
    "design_hinf n_modes 0": (wrong(api("design_hinf"), WING, n_modes=0), "n_modes"),
    "design_hinf n_modes 10**6": (wrong(api("design_hinf"), WING, n_modes=10 ** 6), "n_modes"),
    "design_hinf payload negative": (wrong(api("design_hinf"), WING, payload_kg=-1.0), "payload"),
    "design_hinf clamped model": (wrong(api("design_hinf"), GOLAND), "free"),
    # cosimulate (validation comes before any FMU is opened)
    "cosimulate plant None": (wrong(api("cosimulate"), None, "c.fmu", step=0.1, t_end=1.0), "plant_fmu"),
    "cosimulate controller int": (wrong(api("cosimulate"), "p.fmu", 5, step=0.1, t_end=1.0), "controller_fmu"),
    "cosimulate step string": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step="0.1", t_end=1.0), "step"),
    "cosimulate step 0": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.0, t_end=1.0), "step"),
    "cosimulate t_end negative": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.1, t_end=-1.0), "t_end"),
    "cosimulate t_end None": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.1, t_end=None), "t_end"),
    "cosimulate gust list": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.1, t_end=1.0, gust=[1.0]),
                             "gust"),
    "cosimulate start_at_trim string": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.1, t_end=1.0,
                                              start_at_trim="yes"), "start_at_trim"),
    "cosimulate progress int": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.1, t_end=1.0, progress=1),
                                "progress"),
    "cosimulate input_csv int": (wrong(api("cosimulate"), "p.fmu", "c.fmu", step=0.1, t_end=1.0, input_csv=2),
                                 "input_csv"),
    "cosimulate missing plant file": (wrong(api("cosimulate"), MODELS / "missing.fmu", MODELS / "missing_c.fmu",
                                            step=0.1, t_end=1.0), "missing.fmu"),
    # the campaign API (flexase.analyses.campaign)
    "load_spec None": (wrong(campaign.load_spec, None), "path"),
    "load_spec missing file": (wrong(campaign.load_spec, MISSING), "no_such_model.toml"),
    "spec_from_dict string": (wrong(campaign.spec_from_dict, "grid", "spec.toml"), "expected a table"),
    "spec_from_dict path None": (wrong(campaign.spec_from_dict, {}, None), "path"),
    "run_campaign spec None": (wrong(campaign.run_campaign, None, "out"), "spec"),
}

PLANT_CASES = {
    "AircraftPlant model None": ((None,), {}, "model = None"),
    "AircraftPlant model dict": (({"beam": []},), {}, "model = "),
    "AircraftPlant missing file": ((MISSING,), {}, "no_such_model.toml"),
    "AircraftPlant airspeed string": ((WING,), {"airspeed_m_s": "fast"}, "airspeed_m_s"),
    "AircraftPlant airspeed negative": ((WING,), {"airspeed_m_s": -10.0}, "airspeed_m_s"),
    "AircraftPlant payload negative": ((WING,), {"payload_kg": -1.0}, "payload_kg"),
    "AircraftPlant payload string": ((WING,), {"payload_kg": "heavy"}, "payload_kg"),
    "AircraftPlant n_modes string": ((WING,), {"n_modes": "30"}, "n_modes"),
    "AircraftPlant n_modes 0": ((WING,), {"n_modes": 0}, "n_modes"),
    "AircraftPlant n_modes 10**6": ((WING,), {"n_modes": 10 ** 6}, "n_modes"),
    "AircraftPlant max_step_s 0": ((WING,), {"max_step_s": 0.0}, "max_step_s"),
}


def check_refused(call, text):
    function, args, kwargs = call
    with pytest.raises(FlexaseError) as info:
        function(*args, **kwargs)
    assert isinstance(info.value, InputError), f"{type(info.value).__name__}: {info.value}"
    assert text in str(info.value)
    return info.value


@pytest.mark.parametrize("name", sorted(CASES))
def test_api_refuses_bad_arguments(name):
    call, text = CASES[name]
    check_refused(call, text)


@pytest.mark.parametrize("name", sorted(PLANT_CASES))
def test_aircraft_plant_refuses_bad_arguments(name):
    args, kwargs, text = PLANT_CASES[name]
    check_refused(wrong(api("AircraftPlant"), *args, **kwargs), text)


def test_every_public_function_is_covered():
    functions = {n for n in flexase.__all__ if n[0].islower()} | {"AircraftPlant"}
    covered = {name.split()[0] for name in CASES} | {name.split()[0] for name in PLANT_CASES}
    assert functions <= covered
    assert {"load_spec", "spec_from_dict", "run_campaign"} <= covered


def test_start_client_refuses_bad_workers():
    for workers, text in ((0, "workers = 0"), ("2", "workers = '2'")):
        with pytest.raises(InputError, match=text), campaign.start_client(workers=workers):
            pass


def test_the_message_shows_the_value():
    error = check_refused(wrong(api("simulate"), WING, t_end=-1.0), "t_end")
    assert str(error) == "t_end = -1.0: must be positive (got -1)"
    error = check_refused(wrong(api("trim"), None), "model")
    assert str(error) == "model = None: expected a file name (str or os.PathLike), got None"
