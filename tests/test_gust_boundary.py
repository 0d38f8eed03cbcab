"""Closed-loop gust stability boundary (paper Fig. 19)."""

import csv
import json

import numpy as np
import pytest

from flexase.cli import main
from flexase.analyses.gust_boundary import GustCaseRunner, attitude_change_deg, settle_ratio, sweep
from flexase.analyses.design import design_controller_file

MODES = 16


@pytest.fixture(scope="module")
def controller(models_dir, tmp_path_factory):
    path = tmp_path_factory.mktemp("gust") / "controller.npz"
    design_controller_file(models_dir / "flying_wing.toml", path, n_modes=MODES)
    return path


@pytest.fixture(scope="module")
def runner(models_dir, controller):
    return GustCaseRunner.from_files(models_dir / "flying_wing.toml", controller, MODES)


def test_attitude_change_of_a_known_rotation():
    angle = np.radians(30.0)
    axis = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    quat = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
    assert attitude_change_deg(quat, [1.0, 0.0, 0.0, 0.0]) == pytest.approx(30.0)
    assert attitude_change_deg(-quat, quat) == pytest.approx(0.0, abs=1e-6)  # same attitude


def test_settle_ratio_of_a_decay():
    t = np.linspace(0.0, 10.0, 1001)
    deviations = np.column_stack([np.exp(-t), np.zeros_like(t), 2 * np.exp(-0.5 * t)])
    # last 20% = [8, 10]: exp(-8) and exp(-4); the channel that never moves is ignored
    assert settle_ratio(t, deviations, 0.2) == pytest.approx(np.exp(-4.0), rel=1e-9)
    assert settle_ratio(t, np.zeros((len(t), 2)), 0.2) == 0.0


def test_a_dive_is_stopped_and_called_diverged(runner):
    case = runner.run(2.0, 1.0, t_end=20.0, step=0.05, attitude_limit_deg=0.5)
    assert case.outcome == "diverged" and case.status.startswith("stopped by on_step")
    assert case.t_end_s < 20.0 and case.max_attitude_change_deg > 0.5


def test_a_small_gust_returns_to_trim(models_dir, tmp_path):
    """With the plant FMU's 30-mode basis (the 16-mode design damps the
    phugoid too little to settle within a test's time)."""
    path = tmp_path / "controller30.npz"
    design_controller_file(models_dir / "flying_wing.toml", path, n_modes=30)
    case = GustCaseRunner.from_files(models_dir / "flying_wing.toml", path, 30).run(0.2, 1.0, t_end=30.0,
                                                                                    step=0.05)
    assert case.status == "completed"
    assert case.outcome == "returned" and case.settle_ratio < 0.2
    assert case.max_attitude_change_deg < 5.0


def test_sweep_writes_each_case_as_it_finishes(models_dir, controller, tmp_path):
    seen = []
    path = tmp_path / "cases.csv"
    cases = sweep(models_dir / "flying_wing.toml", controller, [0.2, 1.0], [1.0], n_modes=MODES, t_end=3.0,
                  step=0.05, csv_path=path, on_case=seen.append)
    assert [(c.u_g_m_s, c.t_g_s) for c in cases] == [(0.2, 1.0), (1.0, 1.0)] and len(seen) == 2
    rows = list(csv.DictReader(open(path)))
    assert [float(r["u_g_m_s"]) for r in rows] == [0.2, 1.0]
    assert all(r["outcome"] in ("returned", "diverged", "undecided") for r in rows)


def _strict(constant):
    raise ValueError(f"not JSON: {constant}")


def test_gust_boundary_cli_in_worker_processes(capsys, models_dir, controller, tmp_path):
    """Two cases in two worker processes; a tight attitude limit makes them
    dives, whose settle ratio is JSON null (not NaN)."""
    code = main(["gust-boundary", str(models_dir / "flying_wing.toml"), "--controller", str(controller),
                 "--n-modes", str(MODES), "--ug", "2", "--tg", "1", "2", "--t-end", "4", "--step", "0.05",
                 "--attitude-limit-deg", "0.05", "--workers", "2", "--out", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1], parse_constant=_strict)
    assert [c["t_g_s"] for c in out["cases"]] == [1.0, 2.0]
    assert [c["outcome"] for c in out["cases"]] == ["diverged", "diverged"]
    assert out["cases"][0]["settle_ratio"] is None
    assert (tmp_path / "gust_boundary.png").stat().st_size > 0


def test_gust_boundary_cli_errors(capsys, models_dir, tmp_path):
    model = str(models_dir / "flying_wing.toml")
    assert main(["gust-boundary", model, "--tg", "0", "--controller", "x"]) == 2
    assert "t_g must be positive" in capsys.readouterr().err
    assert main(["gust-boundary", model, "--settle-fraction", "2", "--controller", "x"]) == 2
    assert "settle_fraction" in capsys.readouterr().err
    assert main(["gust-boundary", model, "--tg", "10", "--t-end", "10", "--controller", "x"]) == 2
    assert "must come after the longest gust" in capsys.readouterr().err
    fmu = tmp_path / "HinfController.fmu"
    fmu.write_bytes(b"PK")
    assert main(["gust-boundary", model, "--controller", str(fmu)]) == 2
    assert "not the FMU" in capsys.readouterr().err
    assert main(["gust-boundary", str(models_dir / "goland.toml"), "--controller", "x"]) == 2
    assert "free-flying" in capsys.readouterr().err


def test_a_case_that_raises_is_recorded_and_the_sweep_goes_on(models_dir, controller, tmp_path):
    cases = sweep(models_dir / "flying_wing.toml", controller, [0.5, 1.0], [1.0], n_modes=MODES, t_end=-1.0,
                  step=0.05, csv_path=tmp_path / "cases.csv")
    assert [c.outcome for c in cases] == ["error", "error"]
    assert "must be positive" in cases[0].status
    assert len(list(csv.DictReader(open(tmp_path / "cases.csv")))) == 2


def test_a_bad_controller_file_is_named_before_any_worker_starts(capsys, models_dir, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a controller")
    code = main(["gust-boundary", str(models_dir / "flying_wing.toml"), "--controller", str(bad),
                 "--n-modes", str(MODES), "--workers", "2", "--out", str(tmp_path / "out")])
    assert code == 2
    assert str(bad) in capsys.readouterr().err
