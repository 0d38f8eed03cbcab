"""Measurements (nonlinear vs linear output matrix) and the stepping AircraftPlant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flexase.aero.gust import darpa_intensity
from flexase.dynamics import kinematics as kin
from flexase.dynamics.system import AeroelasticSystem
from flexase.solvers.linear import linearise
from flexase.dynamics.measurements import (QUANTITY_UNITS, MeasurementError, MeasurementSet, alpha_deg,
                                  attitude_deg, measure, nodal_resultant_operator, output_matrix,
                                  reference_position, rotation_vector)
from flexase.model import Measurement, NodeRef
from flexase.params import Gust
from flexase.runtime.plant import AircraftPlant, PlantError, input_names
from flexase.modal.basis import default_n_modes
from flexase.solvers.trim import trim

ALL_QUANTITIES = tuple(QUANTITY_UNITS)


def _quat_mul(a, b):
    a0, av, b0, bv = a[..., 0], a[..., 1:], b[..., 0], b[..., 1:]
    return np.concatenate([(a0 * b0 - np.sum(av * bv, axis=-1))[..., None],
                           a0[..., None] * bv + b0[..., None] * av + np.cross(av, bv)], axis=-1)


def _perturbed(system, x_ref, dx):
    """Full state for the linear perturbation dx = [dq1, dq2, dqa, dPsi] about x_ref
    (dPsi: rotation of the reference node in its local frame)."""
    lay = system.layout
    nd = lay.qa.stop
    x = x_ref.copy()
    x[:nd] += dx[:nd]
    psi = dx[nd:nd + 3]
    angle = np.linalg.norm(psi)
    dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) / angle * psi])
    x[lay.quat] = _quat_mul(x_ref[lay.quat], dq)
    return x


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def wing_structure(flying_wing):
    """The flying wing with an extra two-node set (for averaging)."""
    model = flying_wing.model
    sets = dict(model.node_sets)
    sets["pair"] = (NodeRef(beam="wing", index=30), NodeRef(beam="wing", index=31))
    return dataclasses.replace(flying_wing, model=dataclasses.replace(model, node_sets=sets))


@pytest.fixture(scope="module")
def trimmed_wing(wing_structure):
    system = AeroelasticSystem(wing_structure, wing_structure.intrinsic(12, symmetric_only=True))
    result = trim(system)
    assert result.converged, result.message
    return system, result


# --------------------------------------------------------------------------- measurements
def test_rotation_vector_of_known_rotations():
    axis = np.array([0.3, -0.4, 0.5]) / np.linalg.norm([0.3, -0.4, 0.5])
    p_ref = np.array([0.9, 0.1, -0.3, 0.2])
    for angle in (0.0, 1e-9, 0.3, 3.0):
        dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
        p = _quat_mul(p_ref / np.linalg.norm(p_ref), dq) * 2.5  # any norm
        np.testing.assert_allclose(rotation_vector(p_ref, p), angle * axis, atol=1e-12)
        np.testing.assert_allclose(rotation_vector(p_ref, -p), angle * axis, atol=1e-12)


def test_resultants_equal_exact_statics_of_a_tip_load(goland):
    """All modes: q2 of a static tip force gives the exact FE resultants, f3 = F and
    M2 = -F (L - s) at every node (linear extrapolation from the Gauss points is exact)."""
    modes = goland.intrinsic(None)
    system = AeroelasticSystem(goland, modes, air_density=0.0)
    tip, force = 40, 1000.0
    q2 = modes.phi1[modes.elastic, tip, 2] * force / modes.omega[modes.elastic]  # Lambda1 q2 + eta = 0
    span = 6.096
    for node in (0, 7, 20, 39, 40):
        r = nodal_resultant_operator(system, node) @ q2
        d = span - np.linalg.norm(goland.mesh.positions[node])
        np.testing.assert_allclose(r, [0, 0, force, 0, -force * d, 0], atol=1e-6 * force * span)


def test_resultant_at_a_node_off_the_beams_is_an_error(flying_wing):
    system = AeroelasticSystem(flying_wing, flying_wing.intrinsic(8, symmetric_only=True))
    pod = flying_wing.mesh.rigid_nodes["pod_centre"]
    with pytest.raises(MeasurementError, match="no beam element"):
        nodal_resultant_operator(system, pod)


def test_measure_matches_output_matrix(trimmed_wing):
    """measure(x) - measure(x_ref) == C dx for a small perturbation, every quantity,
    at an interior node, a free tip and averaged over two nodes."""
    system, result = trimmed_wing
    x0 = result.state
    lin = linearise(system, x0, result.inputs, rotations=True)
    meas = [Measurement(f"{q}_{s}", s, q) for s in ("midspan", "tip", "pair") for q in ALL_QUANTITIES]
    ms = MeasurementSet(system, meas)
    c = ms.output_matrix(lin)
    assert c.shape == (len(meas), len(lin.state_names))
    rng = np.random.default_rng(1)
    dx = 1e-6 * rng.standard_normal(len(lin.state_names))
    y0 = ms.evaluate(x0, x0)
    y1 = ms.evaluate(_perturbed(system, x0, dx), x0)
    scale = np.abs(c).max(axis=1) * 1e-6
    for i, name in enumerate(ms.names):
        assert y1[name] - y0[name] == pytest.approx(c[i] @ dx, rel=1e-5, abs=1e-9 * scale[i]), name
    for name in ms.names:  # rotations are zero at the reference itself
        if "Psi" in name:
            assert y0[name] == 0.0
    # The model's own measurement set through the functional interface.
    c_model, names = output_matrix(system, lin)
    assert names == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    np.testing.assert_allclose(c_model, c[[ms.names.index(f"{n[:-4]}_midspan") for n in names]])
    assert measure(system, x0, x0)["v2_mid"] == pytest.approx(y0["v2_midspan"])


def test_psi_at_the_reference_node_from_the_quaternion_equals_the_shape(trimmed_wing):
    """A set measuring rotations at the reference node only reads them off the quaternion;
    with a tip rotation too it integrates the deformed shape: the same values."""
    system, result = trimmed_wing
    x0 = result.state
    x = _perturbed(system, x0, 1e-2 * np.random.default_rng(5).standard_normal(system.layout.qa.stop + 3))
    root = [Measurement(f"Psi{k}_midspan", "midspan", f"Psi{k}") for k in (1, 2, 3)]
    at_root = MeasurementSet(system, root)
    assert at_root._psi_at_root  # midspan is the reference node
    alone = at_root.evaluate(x, x0)
    with_tip = MeasurementSet(system, root + [Measurement("Psi1_tip", "tip", "Psi1")]).evaluate(x, x0)
    assert max(abs(alone[n]) for n in alone) > 1e-4  # the reference node has turned
    for name in alone:
        assert alone[name] == pytest.approx(with_tip[name], rel=1e-13, abs=1e-15), name


def test_psi_needs_rotation_states(trimmed_wing):
    system, result = trimmed_wing
    lin = linearise(system, result.state, result.inputs, rotations=False)
    with pytest.raises(MeasurementError, match="rotations=True"):
        output_matrix(system, lin)
    ms = MeasurementSet(system, [Measurement("v3", "midspan", "v3")])
    assert ms.output_matrix(lin).shape == (1, len(lin.state_names))


def test_rigid_body_outputs_at_trim_and_for_known_rotations(trimmed_wing):
    system, result = trimmed_wing
    x = result.state.copy()
    pitch, roll, yaw = attitude_deg(system, x)
    assert pitch == pytest.approx(result.pitch_deg, abs=1e-9)
    assert roll == pytest.approx(0.0, abs=1e-9) and yaw == pytest.approx(0.0, abs=1e-9)
    assert alpha_deg(system, x) == pytest.approx(result.alpha_deg, abs=1e-9)
    np.testing.assert_allclose(reference_position(system, x),
                               system.structure.mesh.positions[system.reference_node], atol=1e-9)
    # Turn the reference node by 10 deg about global +z (nose to port): yaw = -10 deg.
    lay = system.layout
    frame = system.structure.mesh.node_frames[system.reference_node]
    c, s = math.cos(math.radians(10)), math.sin(math.radians(10))
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    x[lay.quat] = kin.quat_from_matrix(rz @ frame)
    np.testing.assert_allclose(attitude_deg(system, x), (0.0, 0.0, -10.0), atol=1e-9)
    # ... and about global +x (port wing up = starboard wing down): roll = +10 deg.
    rx = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    x[lay.quat] = kin.quat_from_matrix(rx @ frame)
    np.testing.assert_allclose(attitude_deg(system, x), (0.0, 10.0, 0.0), atol=1e-9)


# ---------------------------------------------------------------------------------- plant
def test_plant_names_and_defaults(models_dir):
    plant = AircraftPlant(models_dir / "goland.toml")
    assert plant.parameters.n_modes == default_n_modes(plant.model, "plant") == 12
    assert plant.input_names == ["gust_velocity_m_s"]
    assert plant.output_names == ["x_ref_m", "y_ref_m", "z_ref_m", "pitch_deg", "roll_deg",
                                  "yaw_deg", "alpha_ref_deg"]
    from flexase.model import load_model
    wing = load_model(models_dir / "flying_wing.toml")
    assert default_n_modes(wing, "plant") == 150
    assert input_names(wing) == ["flap_symmetric_deg", "flap_differential_deg",
                                 "thrust_symmetric_N", "thrust_differential_N", "gust_velocity_m_s"]


@pytest.mark.parametrize("kwargs, match", [
    (dict(payload_kg=1000.0), "payload_kg"),
    (dict(payload_kg=float("nan")), "payload_kg"),
    (dict(n_modes=5), "n_modes"),
    (dict(n_modes=100000), "n_modes"),
    (dict(gust="cosine"), "gust"),
    (dict(n_modes="12"), "n_modes"),
    (dict(payload_kg="100"), "payload_kg"),
    (dict(modal_bound=0.0), "modal_bound"),
    (dict(limits={"flap_symmetric_deg": 5.0}), "limits"),
    (dict(envelope="strict"), "envelope"),
    (dict(max_step_s=-0.01), "max_step_s"),
    (dict(airspeed_m_s=0.0), "airspeed_m_s"),
])
def test_plant_parameter_errors_name_the_parameter(models_dir, kwargs, match):
    with pytest.raises(PlantError, match=match):
        AircraftPlant(models_dir / "flying_wing.toml", **kwargs)


@pytest.mark.parametrize("model", [None, 3, ["models/goland.toml"]])
def test_plant_needs_a_model_file_or_model(model):
    with pytest.raises(PlantError, match="model"):
        AircraftPlant(model)


def test_plant_goland_steps_without_trim(models_dir):
    plant = AircraftPlant(models_dir / "goland.toml", gust=Gust(u_g_m_s=4.0, t_g_s=0.1))
    with pytest.raises(PlantError, match="clamped"):
        plant.initialize(start_at_trim=True)
    plant.initialize(start_at_trim=False)
    y0 = plant.outputs()
    assert y0["alpha_ref_deg"] == pytest.approx(0.0, abs=1e-12)
    assert y0["diverged"] is False
    for k in range(5):
        assert plant.do_step(0.02 * k, 0.02), plant.message
    assert plant.time == pytest.approx(0.1)
    y = plant.outputs()
    assert all(math.isfinite(v) for k, v in y.items() if k != "diverged")
    # The reference node of a clamped wing is its root: it does not move ...
    assert y["z_ref_m"] == 0.0 and y["pitch_deg"] == pytest.approx(0.0, abs=1e-12)
    # ... but the gust bent the wing.
    assert np.abs(plant.x[plant.system.layout.q2]).max() > 1e-3
    assert plant.gust_intensity(0.05) == pytest.approx(float(darpa_intensity(0.05, 0.1, 4.0)))
    plant.set_input("gust_velocity_m_s", 1.5)
    assert plant.gust_intensity(0.5) == pytest.approx(1.5)


def test_plant_flying_wing_steps_without_trim(models_dir):
    plant = AircraftPlant(models_dir / "flying_wing.toml", n_modes=10, payload_kg=0.0)
    plant.set_inputs({"thrust_symmetric_N": 30.0, "flap_symmetric_deg": 2.0})
    plant.initialize(start_at_trim=False)
    y0 = plant.outputs()
    assert y0["v2_mid"] == pytest.approx(12.2)
    assert y0["v3_mid"] == pytest.approx(0.0, abs=1e-9)
    assert y0["Psi1_mid"] == 0.0 and y0["pitch_deg"] == pytest.approx(0.0, abs=1e-9)
    for k in range(3):
        assert plant.do_step(0.05 * k, 0.05), plant.message
    y = plant.outputs()
    assert set(y) == set(plant.output_names) | {"diverged"}
    assert y["x_ref_m"] == pytest.approx(12.2 * 0.15, rel=0.02)
    assert y["v3_mid"] < 0.0  # not trimmed: the aircraft sinks under its weight
    assert plant.inputs["flap_symmetric_deg"] == 2.0


def test_plant_state_get_and_set_reproduces_the_run(models_dir):
    plant = AircraftPlant(models_dir / "goland.toml", n_modes=6, gust=Gust(u_g_m_s=2.0, t_g_s=0.2))
    plant.initialize()
    assert plant.do_step(0.0, 0.05)
    saved = plant.get_state()
    assert plant.do_step(0.05, 0.05)
    first = plant.outputs()
    plant.set_input("gust_velocity_m_s", 3.0)
    assert plant.do_step(0.1, 0.05)
    plant.set_state(saved)
    assert plant.time == pytest.approx(0.05)
    assert plant.inputs["gust_velocity_m_s"] == 0.0
    assert plant.do_step(0.05, 0.05)
    assert plant.outputs() == first


@pytest.mark.parametrize("u_g", [0.0, 2.0])
def test_plant_steps_continue_one_run(models_dir, u_g):
    """do_step after do_step carries the integrator's Newton rate estimate and Jacobian: 40
    steps of 0.01 s after a flap step (and through a DARPA gust) equal one integrate() run
    over 0.4 s (the same right-hand side, gust and compiled step) to rounding, with the same
    rhs evaluations and solves.  Before the rate estimate was carried each do_step restarted
    it: after the flap step, one more Newton iteration in most steps; a step from another
    time than the plant's restarts it."""
    from flexase.dynamics.compiled import fast_step
    from flexase.dynamics.integrate import AEROELASTIC_ATOL, AEROELASTIC_RTOL, integrate

    plant = AircraftPlant(models_dir / "flying_wing.toml", n_modes=16, gust=Gust(u_g_m_s=u_g, t_g_s=1.0))
    plant.initialize(start_at_trim=True)
    plant.set_input("flap_symmetric_deg", plant.inputs["flap_symmetric_deg"] + 1.0)
    x0 = plant.x.copy()
    system, (u, _) = plant.system, plant.system_inputs()
    nu, h, n_steps = system.n_inputs, 0.01, 40
    for k in range(n_steps):
        assert plant.do_step(k * h, h), plant.message

    def gust(t):
        return np.array([plant.gust_intensity(t)])

    one = integrate(lambda t, x, uw: system.rhs(x, uw[:nu], uw[nu:]),
                    lambda t, x, uw: system.jacobian(x, uw[:nu], uw[nu:])[0], (0.0, n_steps * h), x0, h,
                    inputs=lambda t: np.concatenate([u, gust(t)]), condense=system.layout.qa,
                    fast_step=fast_step(system, u, gust=gust), rtol=AEROELASTIC_RTOL, atol=AEROELASTIC_ATOL)
    assert one.success and one.n_steps == plant.statistics["steps"] == n_steps
    np.testing.assert_allclose(plant.x, one.x[-1], rtol=1e-10, atol=1e-12)
    # the plant evaluates the rate at each step's end for the next doStep (held inputs): one
    # more, unused, at the last step, and one more where this loop's start time k h is not the
    # last step's end (k - 1) h + h to the bit and the gust there differs (a fresh evaluation)
    lost = sum(plant.gust_intensity(k * h) != plant.gust_intensity((k - 1) * h + h) for k in range(1, n_steps))
    assert u_g == 0.0 or lost > 0
    assert plant.statistics["rhs_evaluations"] == one.n_rhs_evals + 1 + lost
    assert plant.statistics["solves"] == one.n_solves
    assert plant.statistics["jacobians"] == one.n_jacobian_evals
    assert plant._jacobian_cache["eta"] < 1.0  # a rate measured, carried to the next step
    assert plant.do_step(1.0, h)  # not the plant's time (0.4 s): the estimate starts afresh
    assert plant.statistics["rhs_evaluations"] - one.n_rhs_evals >= 3  # the start's rate and 2 iterations


def test_a_carried_rate_estimate_survives_input_jumps(models_dir):
    """The Newton rate estimate carried across do_steps (co-simulation: the inputs jump at
    every communication point) gives the trajectory of steps that each measure it afresh,
    within the integrator's tolerance (weighted RMS of the difference, scale atol + rtol |x|,
    below 1), through 40 steps whose flap input alternates by 4 deg."""
    def run(carry):
        plant = AircraftPlant(models_dir / "flying_wing.toml", n_modes=16)
        plant.initialize(start_at_trim=True)
        trim = plant.inputs["flap_symmetric_deg"]
        for k in range(40):
            plant.set_input("flap_symmetric_deg", trim + (2.0 if k % 2 == 0 else -2.0))
            if not carry:
                plant._jacobian_cache.pop("eta", None)
            assert plant.do_step(k * 0.01, 0.01), plant.message
        return plant.x, plant.statistics["rhs_evaluations"]

    from flexase.dynamics.integrate import AEROELASTIC_ATOL, AEROELASTIC_RTOL

    carried, rhs_carried = run(True)
    fresh, rhs_fresh = run(False)
    scale = AEROELASTIC_ATOL + AEROELASTIC_RTOL * np.abs(fresh)
    assert np.sqrt(np.mean(((carried - fresh) / scale) ** 2)) < 1.0
    assert np.max(np.abs(fresh)) > 1.0  # a state that moved
    assert rhs_carried <= rhs_fresh


def test_plant_divergence_flag(models_dir):
    # A strong gust far above the flutter speed with a tight divergence bound.
    plant = AircraftPlant(models_dir / "goland.toml", airspeed_m_s=200.0, modal_bound=200.0,
                          gust=Gust(u_g_m_s=5.0, t_g_s=0.05), max_step_s=0.005)
    plant.initialize()
    steps = 0
    while steps < 30 and plant.do_step(0.02 * steps, 0.02):
        steps += 1
    assert steps < 30
    assert plant.diverged and plant.outputs()["diverged"] is True
    assert "diverged at t" in plant.message and "exceeds bound" in plant.message
    assert not plant.do_step(0.02 * steps, 0.02)  # refuses to go on
    plant.initialize()
    assert not plant.diverged and plant.do_step(0.0, 0.02)


def test_plant_non_finite_input_fails_the_step(models_dir):
    plant = AircraftPlant(models_dir / "goland.toml", n_modes=4)
    plant.initialize()
    x = plant.x.copy()
    plant.set_input("gust_velocity_m_s", float("nan"))
    assert not plant.do_step(0.0, 0.01)
    assert plant.diverged and "gust_velocity_m_s" in plant.message
    np.testing.assert_array_equal(plant.x, x)
    with pytest.raises(KeyError, match="gust_velocity_m_s"):
        plant.set_input("no_such_input", 1.0)
