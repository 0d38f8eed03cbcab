"""Trim, linear stability and open-loop response of the 72 m flying wing
(paper Sec. IV.B; published values: Patil & Hodges 2006, read off their trim figure)."""

import json

import numpy as np
import pytest
from scipy.signal import lsim

from flexase.analyses import payload as analysis
from flexase.cli import main
from flexase.dynamics.system import AeroelasticSystem
from flexase.solvers.linear import linearise
from flexase.model import load_model, with_payload
from flexase.analyses.response import FlapPulse, open_loop_response
from flexase.analyses.stability import stability
from flexase.structure import build_structure
from flexase.solvers.trim import TrimProblem, trim

FLEX_MODES = 150  # the CLI default: alpha within 0.005 deg of 300 modes


def _system(models_dir, payload, n_modes):
    model = with_payload(load_model(models_dir / "flying_wing.toml"), payload)
    structure = build_structure(model)
    return AeroelasticSystem(structure, structure.intrinsic(n_modes, symmetric_only=True))


@pytest.fixture(scope="module")
def trims(models_dir):
    out = {}
    for payload in (0.0, 227.0):
        for n in (6, FLEX_MODES):
            system = _system(models_dir, payload, n)
            out[payload, n] = (system, trim(system))
    return out


@pytest.mark.parametrize("payload,alpha", [(0.0, 3.07), (227.0, 4.92)])
def test_flexible_trim_angle_matches_published(trims, payload, alpha):
    result = trims[payload, FLEX_MODES][1]
    assert result.converged
    assert result.alpha_deg == pytest.approx(alpha, abs=0.2)
    assert result.thrust_per_engine_N == pytest.approx(37.0, rel=0.10)


@pytest.mark.parametrize("payload,alpha", [(0.0, 3.12), (227.0, 4.56)])
def test_rigid_trim_matches_published(trims, payload, alpha):
    result = trims[payload, 6][1]
    assert result.converged
    assert result.alpha_deg == pytest.approx(alpha, abs=0.2)
    assert result.thrust_per_engine_N == pytest.approx(37.0, rel=0.10)


def test_trim_flap(trims):
    """Flap within 0.5 deg of the published 5.96 deg at zero payload.  At full
    payload Patil & Hodges read 0.44 deg; we get -0.15 deg (150 modes; -0.05
    deg at their last digitised payload, 498 lb), an independent reproduction
    (AeroBeams.jl) -0.28 deg.  Our flap sits 0.27-0.36 deg below theirs at
    every payload, rigid model included: one payload-independent pitching
    moment of about 45 N m (dCm = 0.0011) that Table 3 does not give.  The
    curve is steep there (0.075 deg/kg), so the full-payload tolerance is
    0.7 deg; the trend is asserted too: the flexible flap falls far below the
    rigid one."""
    flexible0 = trims[0.0, FLEX_MODES][1].flap_deg
    flexible1 = trims[227.0, FLEX_MODES][1].flap_deg
    rigid1 = trims[227.0, 6][1].flap_deg
    assert flexible0 == pytest.approx(5.96, abs=0.5)
    assert abs(flexible1 - 0.44) < 0.7
    assert rigid1 - flexible1 > 3.5  # published: 4.54 - 0.44 = 4.1


@pytest.mark.parametrize("payload_lb", [100.0, 200.0, 300.0, 400.0])
def test_flexible_trim_follows_the_published_curve(models_dir, payload_lb):
    """Between the end points the trim follows Patil & Hodges' curve
    (digitised, :data:`flexase.analyses.payload.PATIL_CURVES`): angle of
    attack within 0.2 deg, flap within 0.5 deg (measured: alpha within 0.02 deg,
    flap 0.29-0.36 deg below, the same offset as at zero payload)."""
    payload = payload_lb * analysis.POUND_KG
    result = trim(_system(models_dir, payload, FLEX_MODES))
    assert result.converged
    assert result.alpha_deg == pytest.approx(np.interp(payload, *analysis.PATIL_CURVES["alpha_flexible"]), abs=0.2)
    assert result.flap_deg == pytest.approx(np.interp(payload, *analysis.PATIL_CURVES["flap_flexible"]), abs=0.5)


def test_trim_is_an_equilibrium_of_the_dynamics(trims):
    system, result = trims[227.0, FLEX_MODES]
    rates = system.rhs(result.state, result.inputs)
    lay = system.layout
    assert np.abs(rates[lay.q1]).max() < 1e-5 and np.abs(rates[lay.q2]).max() < 1e-6
    assert np.abs(rates[lay.quat]).max() < 1e-9
    np.testing.assert_allclose(rates[lay.pos], [12.2, 0.0, 0.0], atol=1e-8)
    # The wing bends up under the payload.
    assert result.tip_deflection_m > 5.0 > trims[0.0, FLEX_MODES][1].tip_deflection_m


def test_trim_jacobian_matches_finite_differences(models_dir):
    problem = TrimProblem(_system(models_dir, 227.0, 20))
    z = problem.initial_guess() + 0.01 * np.random.default_rng(0).normal(size=problem.n_unknowns)
    _, analytic = problem.residual(z)
    numeric = np.column_stack([(problem.residual(z + 1e-6 * e, False)[0] - problem.residual(z - 1e-6 * e, False)[0])
                               / 2e-6 for e in np.eye(problem.n_unknowns)])
    assert np.abs(analytic - numeric).max() < 1e-7 * np.abs(analytic).max()


def test_trim_failure_is_reported(models_dir):
    system = _system(models_dir, 227.0, 20)
    result = trim(system, max_iterations=1)
    assert not result.converged and "did not converge" in result.message


def test_phugoid_flexible_and_rigid(trims):
    """Flexible: stable at 0 kg, unstable at 227 kg; rigid: stable."""
    flex0 = stability(*trims[0.0, FLEX_MODES]).phugoid
    flex1 = stability(*trims[227.0, FLEX_MODES]).phugoid
    rigid1 = stability(*trims[227.0, 6]).phugoid
    assert flex0.eigenvalue.real < 0 < flex1.eigenvalue.real
    assert rigid1.eigenvalue.real < 0
    # Identified by shape: the forward-speed mode dominates it.
    assert min(flex0.participation, flex1.participation, rigid1.participation) > 0.9


def test_phugoid_boundary_near_published(models_dir):
    """The flexible phugoid turns unstable near 51% payload (Patil; Su: 61%).
    Measured: 47.8% (56 modes), rigid stable throughout."""
    model = load_model(models_dir / "flying_wing.toml")
    payloads = np.linspace(0.0, 227.0, 6)
    flexible = analysis.payload_sweep(model, payloads, 56)
    rigid = analysis.payload_sweep(model, payloads, 6)
    boundary = analysis.stability_boundary(flexible)
    assert boundary is not None and 0.40 < boundary / 227.0 < 0.61
    assert all(p.stability.phugoid.eigenvalue.real < 0 for p in rigid)


def test_open_loop_small_input_matches_linear(models_dir):
    """A tiny flap pulse: nonlinear and linear responses agree within 1%."""
    system = _system(models_dir, 227.0, 26)
    result = trim(system)
    linear = linearise(system, result.state, result.inputs)
    pulse = FlapPulse(0.01, 1.0)
    sim, _ = open_loop_response(system, result, pulse, 10.0, 0.02)
    du = np.array([pulse.offset_rad(t) for t in sim.t])
    _, y, _ = lsim((linear.a, linear.b_u[:, [0]], np.eye(len(linear.a)), np.zeros((len(linear.a), 1))),
                   du, sim.t)
    lay = system.layout
    nonlinear = sim.x[:, lay.q1] - result.state[lay.q1]
    linear_q1 = y[:, :lay.n_modes]
    assert np.abs(nonlinear - linear_q1).max() < 0.01 * np.abs(linear_q1).max()


def test_open_loop_paper_input_shows_growing_phugoid(models_dir):
    system = _system(models_dir, 227.0, 26)
    result = trim(system)
    sim, hist = open_loop_response(system, result, FlapPulse(2.0, 1.0), 25.0, 0.02)
    assert sim.success
    pitch = hist.pitch_deg - result.pitch_deg
    early, late = np.abs(pitch[hist.t < 10]).max(), np.abs(pitch[hist.t > 15]).max()
    assert late > 2.0 * early


def test_trim_and_stability_cli_json(capsys, models_dir):
    status = main(["trim", str(models_dir / "flying_wing.toml"), "--payload-kg", "0", "--n-modes", "56",
                   "--json"])
    data = json.loads(capsys.readouterr().out)
    assert status == 0 and data["converged"] and data["n_modes"] == 56
    for key in ("alpha_deg", "thrust_N", "thrust_per_engine_N", "flap_deg", "tip_deflection_m"):
        assert np.isfinite(data[key])
    assert data["thrust_N"] == pytest.approx(5 * data["thrust_per_engine_N"])
    status = main(["stability", str(models_dir / "flying_wing.toml"), "--rigid", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert status == 0 and data["n_modes"] == 6
    assert set(data["phugoid"]) >= {"real", "imag", "frequency_rad_s", "damping_ratio"}
    assert data["phugoid"]["real"] < 0 and isinstance(data["unstable"], bool)
    assert all(len(e) == 2 for e in data["eigenvalues"])


def test_trim_cli_errors(capsys, models_dir):
    assert main(["trim", str(models_dir / "goland.toml")]) == 2
    assert "free-flying" in capsys.readouterr().err
    assert main(["trim", str(models_dir / "flying_wing.toml"), "--n-modes", "3"]) == 2


def test_linear_model_as_named_statespace(trims):
    """Eq. 36 as a control.StateSpace: named inputs (flaps, thrusts, two gust
    channels) and outputs (v2, v3, M2, Psi1 at mid-span)."""
    import control

    from flexase.aero.gust import GustShape
    from flexase.solvers.linear import aircraft_statespace

    system, result = trims[227.0, 6]
    gusty = AeroelasticSystem(system.structure, system.modes,
                              gust_shapes=[GustShape.one_minus_cos(), GustShape.uniform()])
    sys = aircraft_statespace(gusty, result.state, result.inputs)
    assert isinstance(sys, control.StateSpace)
    assert sys.input_labels == ["flap_symmetric_rad", "flap_differential_rad", "thrust_symmetric_N",
                                "thrust_differential_N", "one_minus_cos", "uniform"]
    assert sys.output_labels == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    assert sys.state_labels[-3:] == ["Psi1", "Psi2", "Psi3"]
    # Its poles are the stability analysis' eigenvalues.
    st = stability(system, result)
    assert np.min(np.abs(sys.poles() - st.phugoid.eigenvalue)) < 1e-8
    # The gust channels reach the states.
    assert np.abs(np.asarray(sys.B)[:, 4]).max() > 0 and np.abs(np.asarray(sys.B)[:, 5]).max() > 0


def test_figures_cli_writes_the_sweep(capsys, models_dir, tmp_path):
    out = tmp_path / "fig"
    status = main(["figures", str(models_dir / "flying_wing.toml"), "--points", "3", "--n-modes", "16",
                   "--out", str(out), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert status == 0
    assert set(summary["files"]) == {"trim_sweep.csv", "trim_vs_payload.png", "trim_shapes.png",
                                     "root_locus.png"}
    rows = (out / "trim_sweep.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("payload [kg],rigid alpha [deg]")
    assert summary["flexible_boundary_kg"] is None or 0 < summary["flexible_boundary_kg"] < 227


def test_asymmetric_engines_are_not_trimmed_silently(models_dir):
    """The antisymmetric rigid-body equations are left out of the trim by
    symmetry; a port-heavy thrust group must fail the trim, not pass it."""
    import dataclasses

    model = load_model(models_dir / "flying_wing.toml")
    group = model.engine_groups[0]
    parts = tuple((name, 2.0 if "port" in name else gain) for name, gain in group.parts)
    model = dataclasses.replace(model, engine_groups=(dataclasses.replace(group, parts=parts),)
                                + model.engine_groups[1:])
    structure = build_structure(model)
    result = trim(AeroelasticSystem(structure, structure.intrinsic(16, symmetric_only=True)))
    assert not result.converged and "not symmetric" in result.message
    # The analyses that start from a trim stop with it, naming the model.
    from flexase.solvers.trim import TrimFailed, trimmed_aircraft

    with pytest.raises(TrimFailed, match="flying_wing: trim did not converge .*not symmetric"):
        trimmed_aircraft(structure, 16)
