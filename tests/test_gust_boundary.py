"""Closed-loop gust stability boundary (paper Fig. 19): the classification and the
``gust-boundary`` preset of the campaign engine."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from flexase.analyses.campaign.case import run_case
from flexase.analyses.campaign.case_data import CaseParameters, CaseSettings
from flexase.analyses.campaign.fmu_route import attitude_change_from_euler_deg
from flexase.analyses.gust_boundary import attitude_change_deg, settle_ratio
from flexase.cli import main

MODES = 16


def _settings(models_dir, controller, **kw):
    return CaseSettings(model_file=(models_dir / "flying_wing.toml").read_bytes(), model_name="flying_wing.toml",
                        controller_file=Path(controller).read_bytes(), **{"n_modes": MODES, **kw})


def _darpa(u_g, t_g):
    return CaseParameters(227.0, 12.2, "darpa", "cosine", u_g, t_g_s=t_g)


def test_attitude_change_of_a_known_rotation():
    angle = np.radians(30.0)
    axis = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    quat = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
    assert attitude_change_deg(quat, [1.0, 0.0, 0.0, 0.0]) == pytest.approx(30.0)
    assert attitude_change_deg(-quat, quat) == pytest.approx(0.0, abs=1e-6)  # same attitude


def test_attitude_change_from_euler_angles_is_the_rotation_angle():
    """Pitch 30 deg then pitch 30 deg + roll 40 deg: R1^T R2 = Rx(40 deg), a 40 deg turn; a
    pure yaw of 25 deg from level is 25 deg."""
    angles = attitude_change_from_euler_deg([30.0, 30.0, 30.0, 0.0], [0.0, 40.0, 0.0, 0.0], [0.0, 0.0, 0.0, 25.0])
    assert angles[:3] == pytest.approx([0.0, 40.0, 0.0], abs=1e-6)
    assert attitude_change_from_euler_deg([0.0, 0.0], [0.0, 0.0], [0.0, 25.0])[1] == pytest.approx(25.0)


def test_settle_ratio_of_a_decay():
    t = np.linspace(0.0, 10.0, 1001)
    deviations = np.column_stack([np.exp(-t), np.zeros_like(t), 2 * np.exp(-0.5 * t)])
    # last 20% = [8, 10]: exp(-8) and exp(-4); the channel that never moves is ignored
    assert settle_ratio(t, deviations, 0.2) == pytest.approx(np.exp(-4.0), rel=1e-9)
    assert settle_ratio(t, np.zeros((len(t), 2)), 0.2) == 0.0


def test_a_dive_is_stopped_and_called_diverged(models_dir, controller16):
    case = run_case(_darpa(2.0, 1.0), _settings(models_dir, controller16, step_s=0.05, t_end_s=20.0,
                                                attitude_limit_deg=0.5))
    assert case.status == "diverged" and case.outcome == "diverged", case.message
    assert case.message.startswith("stopped by on_step")
    assert case.t_end_s < 20.0 and case.peak_attitude_change_deg > 0.5


def test_a_small_gust_returns_to_trim(models_dir, tmp_path):
    """With a 30-mode basis (the 16-mode design damps the phugoid too little
    to settle within a test's time)."""
    from flexase.analyses.design import design_controller_file

    path = tmp_path / "controller30.npz"
    design_controller_file(models_dir / "flying_wing.toml", path, n_modes=30)
    case = run_case(_darpa(0.2, 1.0), _settings(models_dir, path, n_modes=30, step_s=0.05, t_end_s=30.0))
    assert case.status == "completed" and case.outcome == "returned", case.message
    assert case.settle_ratio < 0.2 and case.peak_attitude_change_deg < 5.0


def test_a_case_that_fails_is_an_error_result_not_an_exception(models_dir):
    case = run_case(_darpa(1.0, 1.0), CaseSettings(model_file=(models_dir / "flying_wing.toml").read_bytes(),
                                                   model_name="flying_wing.toml", controller_file=b"not npz",
                                                   n_modes=MODES, step_s=0.05, t_end_s=2.0))
    assert case.status == "error" and case.outcome == "" and "controller" in case.message.lower()
    assert np.isnan(case.peak_M2_change_N_m) and case.wall_s >= 0.0


def _strict(constant):
    raise ValueError(f"not JSON: {constant}")


def test_gust_boundary_cli_on_two_workers(capsys, models_dir, controller16, tmp_path):
    """Two cases on a 2-worker cluster; a tight attitude limit makes them dives, whose settle
    ratio is JSON null (not NaN); the CSV has the documented columns."""
    code = main(["gust-boundary", str(models_dir / "flying_wing.toml"), "--controller", str(controller16),
                 "--n-modes", str(MODES), "--u-g-m-s", "2", "--t-g-s", "1", "2", "--t-end", "4", "--step", "0.05",
                 "--attitude-limit-deg", "0.05", "--workers", "2", "--out", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1], parse_constant=_strict)
    assert set(out) == {"n_modes", "t_end_s", "actuator_limits", "cases", "files"} and out["n_modes"] == MODES
    assert out["actuator_limits"] is None
    assert [c["t_g_s"] for c in out["cases"]] == [1.0, 2.0]
    assert [c["outcome"] for c in out["cases"]] == ["diverged", "diverged"]
    assert out["cases"][0]["settle_ratio"] is None
    assert all(c["status"].startswith("stopped by on_step") for c in out["cases"])
    rows = list(csv.DictReader(open(tmp_path / "gust_boundary.csv")))
    assert list(rows[0]) == ["u_g_m_s", "t_g_s", "outcome", "status", "t_end_s", "max_attitude_change_deg",
                             "settle_ratio"]
    assert sorted(float(r["t_g_s"]) for r in rows) == [1.0, 2.0]
    assert (tmp_path / "gust_boundary.png").stat().st_size > 0


def test_gust_boundary_cli_errors(capsys, models_dir, tmp_path):
    model = str(models_dir / "flying_wing.toml")
    assert main(["gust-boundary", model, "--t-g-s", "0", "--controller", "x"]) == 2
    assert "t_g must be positive" in capsys.readouterr().err
    assert main(["gust-boundary", model, "--settle-fraction", "2", "--controller", "x"]) == 2
    assert "settle_fraction" in capsys.readouterr().err
    assert main(["gust-boundary", model, "--t-g-s", "10", "--t-end", "10", "--controller", "x"]) == 2
    assert "must come after the longest gust" in capsys.readouterr().err
    fmu = tmp_path / "HinfController.fmu"
    fmu.write_bytes(b"PK")
    assert main(["gust-boundary", model, "--controller", str(fmu)]) == 2
    assert "not the FMU" in capsys.readouterr().err
    assert main(["gust-boundary", str(models_dir / "goland.toml"), "--controller", "x"]) == 2
    assert "free-flying" in capsys.readouterr().err


def test_a_bad_controller_file_is_named_before_any_worker_starts(capsys, models_dir, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a controller")
    code = main(["gust-boundary", str(models_dir / "flying_wing.toml"), "--controller", str(bad),
                 "--n-modes", str(MODES), "--workers", "2", "--out", str(tmp_path / "out")])
    assert code == 2
    assert str(bad) in capsys.readouterr().err
    assert not (tmp_path / "out" / "results.csv").exists()
