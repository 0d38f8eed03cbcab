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

N_MODES = 30  # the plant FMU's default basis (6 rigid + 24 symmetric)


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
    assert np.all(result.poles_reduced.real < 0)
    # The frequency sweep of the weighted closed loop stays below gamma.
    assert result.gamma_opt <= result.gamma and result.hinf_norm <= result.gamma * (1 + 1e-6)
    assert result.hinf_norm > 0.5 * result.gamma_opt
    assert np.abs(result.a).max() < 1e8  # not the ill-conditioned optimal controller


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
    """16 modes: the phugoid is the one unstable open-loop pair;
    residualisation keeps the DC gain (to round-off), balanced truncation
    does not; 20 states reproduce the low-frequency response (paper Fig. 12)."""
    from flexase import design_hinf

    report = design_hinf(models_dir / "flying_wing.toml", n_modes=16, out=tmp_path)
    unstable = report.open_loop_unstable
    assert len(unstable) == 2 and unstable[0].imag != 0.0
    assert report.dc_gain_error["matchdc"] < 1e-8 < 1e-3 < report.dc_gain_error["truncate"]
    assert report.bode_error_below_1_rad_s["matchdc"] < 0.05
    assert load_controller(tmp_path / "controller.npz").A.shape == (report.order, report.order)
    assert report.files == ["controller.npz", "hankel.png", "bode.png", "poles.png"]
    for name in report.files:
        assert (tmp_path / name).stat().st_size > 0
