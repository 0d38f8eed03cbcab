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


@pytest.mark.parametrize("bug", [KeyError("frequencies"), ValueError("operands could not be broadcast"),
                                 TypeError("unsupported operand"), AttributeError("no attribute 'omega'")])
def test_a_bug_is_an_internal_error_with_its_traceback(capsys, monkeypatch, models_dir, tmp_path, bug):
    from flexase.cli import structure

    def broken(args):
        raise bug

    monkeypatch.setattr(structure, "cmd_modes", broken)
    status, out, err = run(capsys, "modes", str(models_dir / "goland.toml"), "--json")
    assert status == 3 and out == ""
    assert err.startswith("flexase: internal error (a bug in flexase, please report it):\nTraceback")
    assert "in broken" in err and f"{type(bug).__name__}: " in err.splitlines()[-1]
    assert "flexase: error:" not in err  # not reported as bad input


def test_a_bug_removes_the_output_folder_it_created(capsys, monkeypatch, models_dir, tmp_path):
    from flexase.cli import flight

    monkeypatch.setattr(flight, "cmd_response", lambda args: {}["missing"])
    out = tmp_path / "new" / "response"
    status, _, err = run(capsys, "response", str(models_dir / "flying_wing.toml"), "--out", str(out))
    assert status == 3 and "KeyError: 'missing'" in err and not (tmp_path / "new").exists()


def test_bad_input_exits_2_with_one_line(capsys, models_dir, tmp_path):
    for argv, text in ((["modes", str(tmp_path / "missing.toml")], "missing.toml: cannot read the file"),
                       (["trim", str(models_dir / "goland.toml")], "free-flying"),
                       (["modes", str(models_dir / "flying_wing.toml"), "--payload-kg", "-1"], "payload")):
        status, out, err = run(capsys, *argv)
        assert status == 2, err
        assert err.startswith("flexase: error: ") and text in err and len(err.strip().splitlines()) == 1
        assert "Traceback" not in err


def test_a_failed_trim_exits_1(capsys, models_dir, tmp_path):
    slow = tmp_path / "slow.toml"
    text = (models_dir / "flying_wing.toml").read_text()
    assert "airspeed_m_s = 12.2" in text
    slow.write_text(text.replace("airspeed_m_s = 12.2", "airspeed_m_s = 3.0"))  # too slow to fly
    status, out, err = run(capsys, "trim", str(slow), "--rigid", "--json")
    assert status == 1 and json.loads(out)["converged"] is False
    status, out, err = run(capsys, "stability", str(slow), "--rigid")
    assert status == 1 and err.startswith("flexase: error: trim did not converge") and "Traceback" not in err
