"""The command-line interface: JSON keys, exit codes and error messages."""

import json
import subprocess
import sys

import pytest

from flexase.cli import main


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_modes_json(capsys, models_dir):
    status, out, _ = run(capsys, "modes", str(models_dir / "flying_wing.toml"), "--n-modes", "12",
                         "--payload-kg", "0", "--json")
    assert status == 0
    data = json.loads(out)
    assert len(data["frequencies_rad_s"]) == 12 and len(data["mode_types"]) == 12
    assert data["frequencies_rad_s"][:6] == [0.0] * 6
    assert data["frequencies_rad_s"] == sorted(data["frequencies_rad_s"])
    assert data["mode_types"][6] == "symmetric"


def test_static_json(capsys, models_dir):
    status, out, _ = run(capsys, "static", str(models_dir / "elastica.toml"), "--n-modes", "60",
                         "--load-scale", "2", "--json")
    assert status == 0
    data = json.loads(out)
    assert data["converged"] is True and data["n_modes"] == 60
    assert len(data["node_positions_m"]) == 51
    # P L^2/EI = 2: w/L = 0.49346 (Mattiasson 1981)
    assert -data["tip_position_m"][2] == pytest.approx(0.49346, rel=0.01)


def test_bad_model_exits_2_without_traceback(tmp_path, models_dir):
    bad = tmp_path / "bad.toml"
    text = (models_dir / "elastica.toml").read_text()
    assert "EA = 1.0e9" in text
    bad.write_text(text.replace("EA = 1.0e9", "EA = -1.0e9"))
    proc = subprocess.run([sys.executable, "-m", "flexase.cli", "modes", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr and "section.uniform.EA" in proc.stderr


def test_static_on_free_model_is_a_clear_error(capsys, models_dir):
    status, _, err = run(capsys, "static", str(models_dir / "flying_wing.toml"))
    assert status == 2 and "clamped" in err


def test_too_many_modes_is_a_clear_error(capsys, models_dir):
    status, _, err = run(capsys, "modes", str(models_dir / "goland.toml"), "--n-modes", "100000")
    assert status == 2 and "n_modes = 100000" in err


def test_payload_out_of_range(capsys, models_dir):
    status, _, err = run(capsys, "modes", str(models_dir / "flying_wing.toml"), "--payload-kg", "500")
    assert status == 2 and "payload" in err.lower()
