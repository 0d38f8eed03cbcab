"""H-infinity design (Sec. III.B) and the closed loop in one process (Sec. IV.D)."""

import numpy as np
import pytest

from flexase.aero.gust import GustShape, darpa_intensity
from flexase.synthesis.closed_loop import ClosedLoop
from flexase.dynamics.simulate import simulate
from flexase.dynamics.system import AeroelasticSystem
from flexase.fmi.controller_file import load_controller
from flexase.analyses.design import design_controller_file
from flexase.synthesis.reduction import stable_hankel_singular_values
from flexase.solvers.trim import trim

N_MODES = 30  # 6 rigid + 24 symmetric: quick; the FMU default (150) in tests/test_main_job.py
REQUIRED_DECAY_1_S = 0.2
REQUIRED_PHUGOID_DAMPING = 0.3


@pytest.fixture(scope="module")
def designed(tmp_path_factory, models_dir):
    path = tmp_path_factory.mktemp("ctrl") / "controller.npz"
    result = design_controller_file(models_dir / "flying_wing.toml", path, n_modes=N_MODES)
    return result, load_controller(path)


@pytest.fixture(scope="module")
def plant(flying_wing):
    system = AeroelasticSystem(flying_wing, flying_wing.intrinsic(N_MODES, symmetric_only=True),
                               gust_shapes=[GustShape.cosine()])
    return system, trim(system)


def test_design_stabilises_the_full_order_model(designed):
    result, _ = designed
    assert np.any(result.open_loop_poles_full.real > 0.05)  # the unstable phugoid
    assert result.stable and result.poles_full.real.max() < 0
    # alpha-stability: every pole of the reduced closed loop left of -decay_rate.
    assert result.poles_reduced.real.max() < -result.spec.decay_rate_1_s * (1 - 1e-6)
    # The weighted closed loop of the reduced model stays below gamma: the shifted problem
    # bounds it on Re s = -alpha, hence (maximum modulus) on the imaginary axis.
    assert result.hinf_norm <= result.gamma * (1 + 1e-6)
    assert np.abs(result.a).max() < 1e8  # not the ill-conditioned optimal controller


def test_the_shipped_spec_meets_the_closed_loop_requirements(designed):
    """Issue 12, on the full-order linear closed loop at 227 kg: stable, slowest decay
    >= 0.2 1/s, phugoid damping ratio >= 0.3 (and every flight-dynamics pair)."""
    from flexase.analyses.design_checks import closed_loop_summary

    result, _ = designed
    summary = closed_loop_summary(result)
    assert summary["stable"]
    assert summary["slowest_decay_1_s"] >= REQUIRED_DECAY_1_S
    assert summary["phugoid_damping_ratio"] >= REQUIRED_PHUGOID_DAMPING
    assert summary["min_damping_ratio_below_2_rad_s"] >= REQUIRED_PHUGOID_DAMPING


def test_the_227_kg_design_holds_at_150_kg(designed, models_dir):
    from flexase.analyses.design_checks import robustness
    from flexase.model import load_model

    result, _ = designed
    (row,) = robustness(load_model(models_dir / "flying_wing.toml"), result, N_MODES, [150.0])
    assert row["stable"] and row["slowest_decay_1_s"] > 0.0


def _check_eq_43(spec, reduced, gust_names):
    """python-control's interconnection against eq. 43 written out at a few frequencies:
    P = [[W_s G_d W_d, 0, W_s G_u], [0, 0, W_u], [0, 0, W_c K], [G_d W_d, W_m, G_u]], with
    the weights of the design file (per deg on the flaps) evaluated by their formula."""
    from flexase.synthesis.hinf import generalised_plant

    plant = generalised_plant(reduced, spec, gust_names)
    controls = [u.name for u in spec.controls]
    ny, nu = len(spec.measurements), len(controls)

    def weight(w, s):
        n = w.order
        if w.constant:
            return w.dc_gain
        return ((w.hf_gain ** (1 / n) * s / w.corner_rad_s + w.dc_gain ** (1 / n)) / (s / w.corner_rad_s + 1)) ** n

    rad_per_deg = np.radians(1.0)
    per_si = np.array([1.0 / rad_per_deg if u.endswith("_deg") else 1.0 for u in controls])
    sums = np.zeros((len(spec.combinations), nu))  # K, per rad / N of each control
    for i, combo in enumerate(spec.combinations):
        for name, k in zip(combo.controls, combo.coefficients):
            sums[i, controls.index(name)] = k * per_si[controls.index(name)]
    for omega in (0.05, 0.6, 3.0, 40.0):
        s = 1j * omega
        g = np.asarray(reduced(s))  # (ny, nu + n_gust)
        g_u = g[:, :nu]
        columns = []
        for d in spec.disturbances:
            if d.gust is not None:
                columns.append(g[:, nu + gust_names.index(d.gust)] * weight(d.weight, s))
            else:
                j = controls.index(d.control)
                columns.append(g_u[:, j] * weight(d.weight, s) / per_si[j])
        g_d = np.column_stack(columns)
        w_s = np.diag([weight(m.performance, s) for m in spec.measurements])
        w_m = np.diag([weight(m.noise, s) for m in spec.measurements])
        w_u = np.diag([weight(u.weight, s) for u in spec.controls] * per_si)
        w_c = np.diag([weight(c.weight, s) for c in spec.combinations]).reshape(len(sums), len(sums))
        nd, nc = g_d.shape[1], len(sums)
        expected = np.block([[w_s @ g_d, np.zeros((ny, ny)), w_s @ g_u],
                             [np.zeros((nu, nd + ny)), w_u],
                             [np.zeros((nc, nd + ny)), w_c @ sums],
                             [g_d, w_m, g_u]])
        got = np.asarray(plant(s))
        assert got.shape == expected.shape
        assert np.abs(got - expected).max() <= 1e-9 * np.abs(expected).max()


def test_the_generalised_plant_is_eq_43_with_the_weights(designed):
    result, _ = designed
    assert not result.spec.combinations
    _check_eq_43(result.spec, result.reduced_model, result.full_model.gust_names)


def test_a_combination_is_a_weighted_output_on_the_sum_of_controls(paper_design):
    """The paper design file's outboard flap: W_c (u_symmetric + u_differential), per deg."""
    design = paper_design.design
    assert [c.name for c in design.spec.combinations] == ["outboard_flap_deg"]
    _check_eq_43(design.spec, design.reduced_model, design.full_model.gust_names)


def test_controller_file_carries_the_operating_point(designed, plant):
    _, ctrl = designed
    system, result = plant
    assert list(ctrl.output_names) == ["flap_symmetric_deg", "flap_differential_deg",
                                       "thrust_symmetric_N", "thrust_differential_N"]
    assert list(ctrl.input_names) == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    assert ctrl.u0[0] == pytest.approx(result.flap_deg, abs=1e-6)
    assert ctrl.u0[2] == pytest.approx(result.thrust_per_engine_N, rel=1e-6)
    assert dict(zip(ctrl.output_names, ctrl.output_units))["flap_symmetric_deg"] == "deg"


def test_hankel_singular_values_of_the_stable_part(plant):
    import control

    from flexase.solvers.linear import linearise

    system, result = plant
    linear = linearise(system, result.state, result.inputs)
    sys = control.ss(linear.a, linear.b_u, np.eye(len(linear.a))[:4], np.zeros((4, linear.b_u.shape[1])))
    hsv = stable_hankel_singular_values(sys)
    # a rigid-body pole sits at 0 to round-off (about 1e-15): either side will do
    real = np.linalg.eigvals(linear.a).real
    tol = 1e-9 * np.abs(real).max()
    assert len(linear.a) - np.sum(real >= -tol) <= len(hsv) <= len(linear.a) - np.sum(real > tol)
    assert np.sum(real > tol) >= 1  # an unstable pair (about +0.14 1/s): there is an unstable part
    assert np.all(np.diff(hsv) <= 1e-12 * hsv[0])


def test_closed_loop_rejects_a_darpa_gust_the_open_loop_does_not(designed, plant):
    _, ctrl = designed
    system, result = plant
    gust = lambda t: [darpa_intensity(t, 1.0, 0.5)]  # noqa: E731
    closed = ClosedLoop(system, result.state, result.inputs, ctrl).simulate(25.0, 0.05, gust=gust)
    assert closed.integration.success
    dev = np.abs(closed.outputs - ctrl.y0)
    peak = dev[closed.t < 5].max(axis=0)
    assert np.all(dev[-1] < 0.2 * peak)  # back towards trim
    assert np.abs(closed.commands[:, :2] - ctrl.u0[:2]).max() < 10.0  # flaps within saturation
    open_loop = simulate(system, result.state, 25.0, 0.05, inputs=lambda t: result.inputs,
                         gust=gust)
    lay = system.layout
    drift = np.abs(open_loop.x[:, lay.q1][:, 1] - result.state[lay.q1][1])
    closed_drift = np.abs(closed.integration.x[:, lay.q1][:, 1] - result.state[lay.q1][1])
    assert drift[-1] > 5 * closed_drift[-1]


def test_design_writes_the_controller_and_fig_11_13(models_dir, tmp_path):
    """30 modes: the phugoid is the one unstable open-loop pair; residualisation keeps the
    DC gain of the band-limited model (to round-off: its error against the full model is
    the DC gain of the poles above the band, computed here from the other side of the
    spectral split), balanced truncation does not; the reduction reproduces the
    low-frequency response (paper Fig. 12)."""
    from flexase import design_hinf
    from flexase.synthesis.reduction import spectral_part

    report = design_hinf(models_dir / "flying_wing.toml", n_modes=N_MODES, checks=False, out=tmp_path)
    unstable = report.open_loop_unstable
    assert len(unstable) == 2 and unstable[0].imag != 0.0
    full = report.design.full_model.statespace()
    band = report.design.spec.band_rad_s
    fast = spectral_part(full, lambda re, im: np.hypot(re, im) >= band)
    inp = report.design.full_model.control_names.index("flap_symmetric_deg")
    out = report.design.full_model.measurement_names.index("v3_mid")
    dropped = np.asarray(fast[out, inp].dcgain()).item() / np.asarray(full[out, inp].dcgain()).item()
    assert report.design.full_model.a.shape[0] > report.design.reduced_model.nstates + 10  # poles dropped
    assert report.dc_gain_error["matchdc"] == pytest.approx(abs(dropped), rel=1e-6, abs=1e-12)
    assert report.dc_gain_error["matchdc"] < 1e-2 < report.dc_gain_error["truncate"]
    # Measured: 7.1% (truncation) and 5.1% (residualisation) of the peak below 1 rad/s; the
    # first design's unscaled truncation of the whole model: 13.8% and 5.3%.
    assert max(report.bode_error_below_1_rad_s.values()) < 0.08
    spec = report.design.spec
    weights = [w for m in spec.measurements for w in (m.performance, m.noise)] + [u.weight for u in spec.controls] \
        + [d.weight for d in spec.disturbances]
    assert report.controller_states == report.order + sum(w.order for w in weights if not w.constant)
    assert load_controller(tmp_path / "controller.npz").A.shape == (report.controller_states,) * 2
    assert report.files == ["controller.npz", "hankel.png", "bode.png", "poles.png"]
    for name in report.files:
        assert (tmp_path / name).stat().st_size > 0


def test_the_constant_spec_is_the_hand_written_eq_43(models_dir):
    """The first design's constant weights through the design file: its generalised plant
    is eq. 43 written out with constant matrices (SI, rad), and sb10ad finds the same
    optimum on both."""
    from slycot import sb10ad

    from flexase.model import load_model
    from flexase.structure import build_structure
    from flexase.synthesis.hinf import design_for_structure, generalised_plant
    from flexase.synthesis.spec import load_design_spec

    spec = load_design_spec(models_dir / "flying_wing_hinf_constant.toml")
    _, _, result = design_for_structure(build_structure(load_model(models_dir / "flying_wing.toml")), 16, spec)
    reduced = result.reduced_model
    a, b, c = np.asarray(reduced.A), np.asarray(reduced.B), np.asarray(reduced.C)
    nu = len(spec.controls)
    b_u, b_w = b[:, :nu], b[:, nu:]
    ny, nw, n = c.shape[0], b_w.shape[1], a.shape[0]
    to_si = np.array([np.radians(1.0) if u.name.endswith("_deg") else 1.0 for u in spec.controls])
    ws = np.diag([m.performance.dc_gain for m in spec.measurements])
    wm = np.diag([m.noise.dc_gain for m in spec.measurements])
    wu = np.diag([u.weight.dc_gain for u in spec.controls] / to_si)
    wd = np.diag([d.weight.dc_gain for d in spec.disturbances])
    bb = np.hstack([b_w @ wd, np.zeros((n, ny)), b_u])
    cc = np.vstack([ws @ c, np.zeros((nu, n)), c])
    dd = np.block([[np.zeros((ny, nw + ny + nu))],
                   [np.zeros((nu, nw + ny)), wu],
                   [np.zeros((ny, nw)), wm, np.zeros((ny, nu))]])
    plant = generalised_plant(reduced, spec, result.full_model.gust_names)
    assert plant.nstates == n
    for m_pc, m_hand in zip((plant.A, plant.B, plant.C, plant.D), (a, bb, cc, dd)):
        assert np.allclose(np.asarray(m_pc), m_hand, rtol=1e-12, atol=1e-14 * np.abs(m_hand).max())
    p, m = cc.shape[0], bb.shape[1]
    gamma_opt = sb10ad(n, m, p, nu, ny, 1e8, a, bb, cc, dd, job=1)[0]
    assert result.gamma_opt == pytest.approx(gamma_opt, rel=1e-6)


@pytest.mark.slow
def test_the_design_gust_takes_full_flap_authority(designed, flying_wing):
    """Issue 12, in the nonlinear closed loop at 227 kg through the 5 m/s, t_g = 1 s DARPA
    gust: peak flap commands between 5 and 10 deg (full authority, unsaturated), peak
    thrust change under 1 N.  The peaks come at 1.0 and 1.4 s (measured over 30 s); 8 s
    of the design file's 20 s suffice."""
    import dataclasses

    from flexase.analyses.design_checks import design_gust_peaks

    result, ctrl = designed
    gust = dataclasses.replace(result.spec.checks.design_gust, t_end_s=8.0)
    peaks = design_gust_peaks(flying_wing, N_MODES, ctrl, gust)
    assert peaks["status"] == "completed"
    assert 5.0 <= peaks["peak_flap_deg"] <= 10.0
    assert 5.0 <= peaks["peak_differential_flap_deg"] <= 10.0
    assert peaks["peak_thrust_change_N"] < 1.0


@pytest.fixture(scope="module")
def paper_design(models_dir):
    """The paper's design file (Sec. IV.C) designed on a 30-mode basis (its numbers in
    docs/paper.md are on the FMU's 150)."""
    from flexase.analyses.design import design_hinf

    return design_hinf(models_dir / "flying_wing.toml", models_dir / "flying_wing_hinf_paper.toml",
                       n_modes=N_MODES, checks=False)


def test_the_paper_design_stabilises_the_phugoid_at_227_kg(paper_design):
    report = paper_design
    assert report.order == 20 and report.design.reduced_model.nstates == 20
    assert np.any(report.open_loop_unstable.real > 0.05)  # the unstable phugoid, open loop
    cl = report.closed_loop
    assert cl["stable"] and cl["phugoid"].real < 0.0
    assert cl["phugoid_damping_ratio"] >= REQUIRED_PHUGOID_DAMPING
    assert report.gamma == pytest.approx(1.1 * report.gamma_opt, rel=1e-6)


@pytest.mark.slow
def test_the_paper_design_gust_flaps_opposite_and_no_thrust(paper_design, flying_wing):
    """Paper Sec. IV.D, on the nonlinear loop through the 5 m/s, t_g = 1 s design gust:
    flaps unsaturated (< 10 deg), symmetric and differential opposite while the gust acts
    (correlation < -0.9), thrust change < 2.5e-3 N (the paper's 1e-4 N at 0.2 m/s, linear)."""
    import dataclasses

    from flexase.analyses.design import controller_data
    from flexase.analyses.design_checks import design_gust_peaks

    r = paper_design
    gust = dataclasses.replace(r.design.spec.checks.design_gust, t_end_s=8.0)
    peaks = design_gust_peaks(flying_wing, N_MODES, controller_data(r.design, r.system, r.trim), gust)
    assert peaks["status"] == "completed"
    assert 5.0 <= peaks["peak_flap_deg"] <= 10.0 and 5.0 <= peaks["peak_differential_flap_deg"] <= 10.0
    assert peaks["flap_correlation_gust"] < -0.9
    assert peaks["peak_thrust_change_N"] < 2.5e-3


def _long_gust_flaps(report, structure):
    """Flap correlation over a 0.2 m/s, t_g = 5 s DARPA gust, and the largest thrust
    change [N], of the design ``report``'s nonlinear closed loop (10 s, step 0.02 s)."""
    from flexase.aero.gust import darpa_intensity
    from flexase.analyses.design import controller_data
    from flexase.analyses.design_checks import flap_correlation
    from flexase.synthesis.closed_loop import darpa_closed_loop

    ctrl = controller_data(report.design, report.system, report.trim)
    sim = darpa_closed_loop(structure, ctrl, N_MODES).simulate(
        10.0, 0.02, gust=lambda t: [darpa_intensity(t, 5.0, 0.2)])
    change, names = sim.commands - ctrl.u0, list(sim.command_names)
    thrust = max(np.abs(change[:, i]).max() for i, n in enumerate(names) if n.endswith("_N"))
    return flap_correlation(sim.t, change[:, names.index("flap_symmetric_deg")],
                            change[:, names.index("flap_differential_deg")], 5.0), thrust


@pytest.mark.slow
def test_the_paper_design_flaps_stay_opposite_over_a_long_gust(paper_design, flying_wing, models_dir):
    """Paper Sec. IV.D at u_g = 0.2 m/s, t_g = 5 s: symmetric and differential flap
    opposite over the gust (correlation < -0.9), thrust change < 1e-4 N.  The same file
    without its outboard-flap weight gives flaps of the same sign there (+0.6 on 30 modes):
    the weight is what keeps them opposite."""
    import dataclasses

    from flexase.analyses.design import design_hinf

    correlation, thrust = _long_gust_flaps(paper_design, flying_wing)
    assert correlation < -0.9 and thrust < 1e-4
    spec = dataclasses.replace(paper_design.design.spec, combinations=())
    without = design_hinf(models_dir / "flying_wing.toml", spec, n_modes=N_MODES, checks=False)
    assert _long_gust_flaps(without, flying_wing)[0] > 0.0


def test_flap_correlation_is_the_pearson_coefficient_over_the_window():
    from flexase.analyses.design_checks import flap_correlation

    t = np.linspace(0.0, 4.0, 401)
    a = np.sin(np.pi * t)  # one period over [0, 2], one more over [2, 4]
    b = np.where(t <= 2.0, -3.0 * a, 0.5 * a)  # opposite over the first, same sign after
    assert flap_correlation(t, a, b, until_s=2.0) == pytest.approx(-1.0, abs=1e-12)
    assert flap_correlation(t, a, a + 1.0) == pytest.approx(1.0, abs=1e-12)
    assert -1.0 < flap_correlation(t, a, b) < 0.0
    assert flap_correlation(t, a, np.ones_like(t)) is None


def test_an_unstable_pole_the_controller_left_is_the_plant_s():
    """The message of an unstable full-order closed loop: the controller's failure, unless
    the worst pole is an unstable open-loop pole left where it was (the 300-mode flying wing:
    +0.0011 +- 10869i 1/s in the open loop too)."""
    from flexase.synthesis.hinf import unstable_reason

    open_loop = np.array([0.147 + 0.587j, 0.00108 + 10869.512j, -0.3 + 1.0j])
    left = unstable_reason(np.array([-0.2 + 0.5j, 0.00108 + 10869.51201j]), open_loop, 300)
    assert "open loop on 300 modes has an unstable pole the controller cannot move" in left
    assert "10870 rad/s" in left
    moved = unstable_reason(np.array([-0.2 + 0.5j, 0.02 + 3.0j]), open_loop, 300)
    assert moved.startswith("design: the controller does not stabilise the full-order model (pole +0.0200+3.0000i")
