"""Goland wing flutter (paper Table 2): p-method, mode convergence, time domain."""

import json

import pytest

from flexase.cli import main
from flexase.errors import InputError
from flexase.dynamics.simulate import simulate, structural_energy
from flexase.dynamics.system import AeroelasticSystem
from flexase.analyses.flutter import flutter_sweep

PAPER_SPEED = 139.0  # m/s, rho = 1.02 kg/m^3, 11 bending/torsion + 1 more mode
PAPER_FREQUENCY = 70.0  # rad/s


@pytest.fixture(scope="module")
def goland_flutter(goland):
    return flutter_sweep(goland, 12, 100.0, 180.0, n_points=17)


def test_goland_flutter_matches_paper(goland_flutter):
    assert goland_flutter.flutter_speed == pytest.approx(PAPER_SPEED, rel=0.03)
    assert goland_flutter.flutter_frequency == pytest.approx(PAPER_FREQUENCY, rel=0.03)


def test_goland_flutter_mode_convergence(goland):
    """Convergence table (measured: 4 modes 132.7 m/s; 8: 139.49; 12: 139.46;
    24: 139.74; 40: 139.76): from 8 modes on within 0.3 m/s of each other."""
    speeds = {n: flutter_sweep(goland, n, 100.0, 180.0, n_points=9).flutter_speed for n in (4, 8, 12, 24)}
    assert abs(speeds[4] - speeds[24]) > 3.0  # too few modes: bending + torsion + 2 others
    assert abs(speeds[8] - speeds[24]) < 0.5 and abs(speeds[12] - speeds[24]) < 0.5


def test_flutter_cli_json(capsys, models_dir, tmp_path):
    plot = tmp_path / "vg.png"
    status = main(["flutter", str(models_dir / "goland.toml"), "--v-min", "120", "--v-max", "160",
                   "--points", "9", "--json", "--plot", str(plot)])
    out = json.loads(capsys.readouterr().out)
    assert status == 0 and plot.stat().st_size > 10_000
    assert out["n_modes"] == 12
    assert out["flutter_speed_m_s"] == pytest.approx(PAPER_SPEED, rel=0.03)
    assert out["flutter_frequency_rad_s"] == pytest.approx(PAPER_FREQUENCY, rel=0.03)


@pytest.mark.parametrize("factor,grows", [(0.95, False), (1.05, True)])
def test_time_domain_agrees_with_linear_flutter(goland, goland_flutter, factor, grows):
    """A small perturbation of the nonlinear model decays at 0.95 V_f and grows
    at 1.05 V_f (trapezoidal rule: no numerical damping)."""
    system = AeroelasticSystem(goland, goland.intrinsic(12), airspeed=factor * goland_flutter.flutter_speed)
    x0 = system.initial_state()
    x0[0] = x0[1] = 1e-3
    result = simulate(system, x0, 2.0, 0.002, scheme="trapezoidal")
    assert result.success
    energy = structural_energy(system, result.x)
    k = len(energy) // 8
    ratio = energy[-k:].max() / energy[:k].max()
    assert (ratio > 10.0) if grows else (ratio < 0.1)


def test_flutter_errors(goland, elastica):
    with pytest.raises(InputError, match="aero_surface"):
        flutter_sweep(elastica, 6, 10.0, 20.0)
    with pytest.raises(InputError, match="v_min"):
        flutter_sweep(goland, 6, 20.0, 10.0)
