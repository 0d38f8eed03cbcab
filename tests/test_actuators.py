"""Actuator limits (flexase.dynamics.actuators) in the plant and in the in-process closed
loop, against the analytic answers: a rate-limited servo answers a large step with a ramp
at the rate limit, then an exponential approach; deflection limits and thrust ranges
clip; no limits change nothing."""

from __future__ import annotations

import numpy as np
import pytest

from flexase.dynamics.actuators import ActuatorLimits, Actuators
from flexase.dynamics.integrate import integrate
from flexase.errors import InputError, PlantError
from flexase.runtime.plant import AircraftPlant

RATE_DEG_S = 20.0
LIMIT_DEG = 10.0
BANDWIDTH = 50.0
LIMITS = ActuatorLimits({"flap_symmetric_deg": LIMIT_DEG}, {"flap_symmetric_deg": RATE_DEG_S},
                        {"thrust_symmetric_N": (0.0, 60.0)}, bandwidth_rad_s=BANDWIDTH)
INPUTS = ["flap_symmetric_deg", "flap_differential_deg", "thrust_symmetric_N", "thrust_differential_N"]


def servo_step(t, start_deg, target_deg, rate=RATE_DEG_S, omega=BANDWIDTH):
    """The servo's answer to a step of the (clipped) command from rest at ``start_deg``:
    a ramp at ``rate`` until it is ``rate / omega`` from the target, then
    ``target - (rate / omega) exp(-omega (t - t1))``."""
    gap = target_deg - start_deg
    sign = np.sign(gap)
    t1 = max(abs(gap) - rate / omega, 0.0) / rate
    ramp = start_deg + sign * rate * t
    tail = target_deg - sign * min(rate / omega, abs(gap)) * np.exp(-omega * (t - t1))
    return np.where(t < t1, ramp, tail)


def test_the_servo_alone_is_a_ramp_then_an_exponential():
    act = Actuators(LIMITS, INPUTS)
    command = np.array([np.radians(30.0), 0.0, 40.0, 0.0])  # beyond the 10 deg limit
    state0 = act.initial_state(np.array([np.radians(1.0), 0.0, 40.0, 0.0]))
    run = integrate(lambda t, a: act.state_rate(a, command), lambda t, a: np.diag(act.derivatives(a, command)[1]),
                    (0.0, 1.0), state0, 1e-3)
    got = np.degrees(run.x[:, 0])
    assert np.abs(got - servo_step(run.t, 1.0, LIMIT_DEG)).max() < 2e-4
    assert got.max() <= LIMIT_DEG + 1e-12


def test_limits_are_checked_by_name_and_value():
    with pytest.raises(InputError, match="rate limit on 'thrust_symmetric_N': not a plant input of that kind"):
        Actuators(ActuatorLimits(rate_deg_s={"thrust_symmetric_N": 1.0}), INPUTS)
    with pytest.raises(InputError, match="deflection limit on 'aileron_deg'"):
        Actuators(ActuatorLimits(deflection_deg={"aileron_deg": 5.0}), INPUTS)
    with pytest.raises(InputError, match="must be positive and finite"):
        Actuators(ActuatorLimits(deflection_deg={"flap_symmetric_deg": -5.0}), INPUTS)
    with pytest.raises(InputError, match="needs finite min < max"):
        Actuators(ActuatorLimits(thrust_N={"thrust_symmetric_N": (50.0, 10.0)}), INPUTS)
    none = Actuators(None, INPUTS)
    assert not none.active and none.n_states == 0
    u = np.array([0.3, -0.2, 1e4, -1e4])
    assert np.array_equal(none.applied(np.zeros(0), u), u)


@pytest.fixture(scope="module")
def wing_model(models_dir):
    from flexase.model import load_model

    return load_model(models_dir / "flying_wing.toml")


def test_the_plant_rate_limits_and_clips_a_step_command(wing_model):
    """A flap command of 30 deg against a 10 deg, 20 deg/s flap: the ramp from the trim
    deflection, then the approach to 10 deg; a 100 N thrust command held at 60 N."""
    plant = AircraftPlant(wing_model, n_modes=8, limits=LIMITS)
    plant.initialize(start_at_trim=True)
    trim_flap = plant.inputs["flap_symmetric_deg"]
    assert plant.applied_inputs()["flap_symmetric_deg"] == pytest.approx(trim_flap)
    plant.set_inputs({"flap_symmetric_deg": 30.0, "thrust_symmetric_N": 100.0})
    t, applied = [], []
    for k in range(60):
        assert plant.do_step(0.01 * k, 0.01), plant.message
        t.append(0.01 * (k + 1))
        applied.append(plant.applied_inputs())
    flap = np.array([a["flap_symmetric_deg"] for a in applied])
    expected = servo_step(np.array(t), trim_flap, LIMIT_DEG)
    ramp = np.array(t) < (LIMIT_DEG - RATE_DEG_S / BANDWIDTH - trim_flap) / RATE_DEG_S  # before the kink
    assert np.abs(flap - expected)[ramp].max() < 1e-9  # TR-BDF2 is exact on the ramp
    assert np.abs(flap - expected).max() < 5e-3  # and second order through the kink
    assert all(a["thrust_symmetric_N"] == 60.0 for a in applied)
    # get/set state carries the servo
    saved = plant.get_state()
    plant.set_input("flap_symmetric_deg", -30.0)
    assert plant.do_step(0.6, 0.01)
    plant.set_state(saved)
    assert plant.applied_inputs()["flap_symmetric_deg"] == pytest.approx(flap[-1])


def test_no_limits_leave_the_plant_as_it_was(wing_model):
    """No limits, and limits that are never reached without a rate limit, give the plant's
    trajectory bit for bit."""
    runs = []
    for limits in (None, ActuatorLimits(deflection_deg={"flap_symmetric_deg": 30.0},
                                        thrust_N={"thrust_symmetric_N": (0.0, 1e3)})):
        plant = AircraftPlant(wing_model, n_modes=8, limits=limits)
        plant.initialize(start_at_trim=True)
        plant.set_input("flap_symmetric_deg", plant.inputs["flap_symmetric_deg"] + 2.0)
        for k in range(20):
            assert plant.do_step(0.01 * k, 0.01)
        runs.append(plant.x.copy())
    assert np.array_equal(runs[0], runs[1])


def test_the_plant_refuses_a_trim_beyond_its_limits(wing_model):
    plant = AircraftPlant(wing_model, n_modes=8, limits=ActuatorLimits(thrust_N={"thrust_symmetric_N": (0.0, 5.0)}))
    with pytest.raises(PlantError, match=r"thrust_symmetric_N = .* N outside \[0, 5\] N"):
        plant.initialize(start_at_trim=True)
    with pytest.raises(PlantError, match="actuator limits: rate limit on 'flap_deg'"):
        AircraftPlant(wing_model, n_modes=8, limits=ActuatorLimits(rate_deg_s={"flap_deg": 5.0}))


def test_the_closed_loop_rate_limits_a_commanded_step(wing_model):
    """A controller without dynamics whose operating point asks 20 deg more flap than the
    trim: the step at t = 0 comes through the servo from the trim deflection, up to the
    10 deg limit, whatever the aircraft does."""
    import dataclasses

    from flexase.aero.gust import GustShape
    from flexase.fmi.controller_file import validate_controller
    from flexase.solvers.trim import trimmed_aircraft
    from flexase.structure import build_structure
    from flexase.synthesis.closed_loop import ClosedLoop

    system, trim = trimmed_aircraft(build_structure(wing_model), 8, [GustShape.cosine()])
    trim_flap = float(np.degrees(trim.inputs[0]))
    ctrl = validate_controller(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)),
                               [trim_flap + 20.0], [0.0], ["v2_mid"], ["m/s"], ["flap_symmetric_deg"], ["deg"])
    loop = ClosedLoop(system, trim.state, trim.inputs, ctrl,
                      limits=dataclasses.replace(LIMITS, thrust_N={}))
    sim = loop.simulate(0.6, 0.01)
    assert sim.integration.success
    flap = np.degrees(sim.plant_inputs[:, 0])
    assert np.abs(flap - servo_step(sim.t, trim_flap, LIMIT_DEG)).max() < 5e-3
    assert np.all(sim.commands[:, 0] == trim_flap + 20.0)
    with pytest.raises(InputError, match="the trim needs flap_symmetric_deg"):
        ClosedLoop(system, trim.state, trim.inputs, ctrl,
                   limits=ActuatorLimits(deflection_deg={"flap_symmetric_deg": abs(trim_flap) / 2}))


def test_the_linearised_loop_has_the_servo_lag(models_dir, tmp_path):
    """A small gust never reaches the limits: the nonlinear loop with rate-limited servos
    follows the linearised loop with their first-order lags (two independent paths)."""
    import control

    from flexase.aero.gust import darpa_intensity
    from flexase.analyses.design import darpa_gust_loop

    limits = ActuatorLimits.uniform(["flap_symmetric", "flap_differential"], deflection_deg=LIMIT_DEG,
                                    rate_deg_s=RATE_DEG_S, bandwidth_rad_s=5.0)
    loop, _ = darpa_gust_loop(models_dir / "flying_wing.toml", limits=limits, n_modes=12, out=tmp_path)
    u_g, t_g = 0.01, 1.0
    sim = loop.simulate(4.0, 0.02, gust=lambda t: [darpa_intensity(t, t_g, u_g)])
    linear = loop.linearised()
    lin = control.forced_response(linear, sim.t, darpa_intensity(sim.t, t_g, u_g))
    names = list(linear.output_labels)
    k = loop.controller
    got = sim.commands - k.u0
    want = np.array([lin.outputs[names.index(n)] for n in k.output_names]).T
    peak = np.abs(want).max(axis=0)
    assert np.all(np.abs(got - want).max(axis=0) < 0.02 * peak)
    # the servo lag matters: without it the linear loop is further off
    free = darpa_gust_loop(models_dir / "flying_wing.toml", controller=tmp_path / "controller.npz", n_modes=12)[0]
    lag_free = control.forced_response(free.linearised(), sim.t, darpa_intensity(sim.t, t_g, u_g))
    want_free = np.array([lag_free.outputs[names.index(n)] for n in k.output_names]).T
    assert np.abs(got - want_free).max() > 3 * np.abs(got - want).max()
