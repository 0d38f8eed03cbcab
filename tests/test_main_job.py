"""The README's main job in small: build both FMUs (controller designed by the
build), then the closed-loop DARPA gust co-simulation through the CLI."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexase.cli import main

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def dist(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    run = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--out", str(out)],
                         capture_output=True, text=True, cwd=REPO, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "designed H-infinity controller" in run.stdout
    return out


def test_build_writes_both_fmus_and_the_ssp(dist):
    for name in ("FlexibleAircraft.fmu", "HinfController.fmu", "ClosedLoop.ssp", "controller.npz"):
        assert (dist / name).stat().st_size > 0


def test_cosim_cli_closed_loop_darpa_gust(dist, tmp_path, capsys):
    out = tmp_path / "cl"
    status = main(["cosim", "--plant", str(dist / "FlexibleAircraft.fmu"), "--controller",
                   str(dist / "HinfController.fmu"), "--u-g-m-s", "0.2", "--t-g-s", "0.5",
                   "--t-end", "2", "--step", "0.02", "-o", str(out), "--quiet", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert status == 0 and summary["status"] == "completed" and summary["rows"] == 101
    with open(out / "cosim.csv") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "time [s]" and "M2_mid [N.m]" in header and "flap_symmetric_deg [deg]" in header
    flap = [float(r[header.index("flap_symmetric_deg [deg]")]) for r in rows[1:]]
    assert max(flap) - min(flap) > 1e-3  # the controller acts on the gust
    assert any(p.suffix == ".png" for p in out.iterdir())


def test_cosim_cli_errors(tmp_path, capsys):
    assert main(["cosim", "--plant", str(tmp_path / "none.fmu"), "--controller", str(tmp_path / "x.fmu")]) == 2
    assert "no such FMU" in capsys.readouterr().err
