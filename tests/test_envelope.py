"""The model's range of validity (issue 11): a state beyond the linear-lift angle of attack,
the attitude or the rates ends the plant's, the open-loop and the closed-loop runs as
diverged with a clear status, every step before it kept."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import default_signals
from flexase.analyses.flight import aircraft, simulate
from flexase.dynamics import kinematics as kin
from flexase.dynamics.envelope import OUTSIDE, Envelope, strip_velocities, violation
from flexase.dynamics.measurements import alpha_deg, attitude_deg
from flexase.errors import InputError
from flexase.params import Gust
from flexase.runtime.plant import AircraftPlant
from flexase.solvers.trim import trim

MODELS = Path(__file__).resolve().parents[1] / "models"
WING = MODELS / "flying_wing.toml"


@pytest.fixture(scope="module")
def trimmed():
    system = aircraft(WING, n_modes=12)
    result = trim(system)
    assert result.converged
    return system, result


def test_the_strip_angle_of_attack_at_the_reference_node_is_the_trim_angle(trimmed):
    """Two paths: the strip velocities (strip axes, the aerodynamic basis) and the nodal
    measurement alpha_ref_deg (node frame) give the same angle at the reference node."""
    system, result = trimmed
    strips = system.layout_strips
    at_reference = np.flatnonzero(strips.nodes == system.reference_node)
    v = strip_velocities(system, result.state)
    alpha = np.degrees(np.arctan2(-v[at_reference, 2], v[at_reference, 1]))
    assert len(at_reference) and np.allclose(alpha, alpha_deg(system, result.state), atol=1e-9)
    assert np.allclose(alpha, result.alpha_deg, atol=1e-6)
    assert violation(system, result.state) is None  # the trim (alpha 5 deg) is inside


def test_attitude_beyond_the_limit(trimmed):
    system, result = trimmed
    x = result.state.copy()
    frame = kin.matrix_from_quat(x[system.layout.quat])
    for angle, inside in ((55.0, True), (65.0, False)):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        nose_up = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # about +y, x forward towards +z
        x[system.layout.quat] = kin.quat_from_matrix(nose_up @ frame)
        pitch = attitude_deg(system, x)[0]
        assert pitch == pytest.approx(angle + result.pitch_deg, abs=1e-6)
        reason = violation(system, x)
        assert (reason is None) if inside else reason.startswith(f"pitch {pitch:.1f} deg, beyond 60 deg")


def test_a_yaw_rate_that_moves_the_tips_at_the_airspeed(trimmed):
    """Rates: the rotation of the reference node moves the tip strips at omega r; at
    1.05 V / r it is refused, at 0.95 V / r not (angle of attack left out: the retreating
    tip's flow turns first)."""
    system, result = trimmed
    lay, ref = system.layout, system.reference_node
    positions = system.structure.mesh.positions
    reach = np.linalg.norm(positions[system.layout_strips.nodes] - positions[ref], axis=1).max()
    yaw_mode = 5  # rigid-body modes: lateral, forward, vertical, pitch, roll, yaw
    per_unit = system.modes.phi1[yaw_mode, ref, 3:]
    assert np.linalg.norm(per_unit[[0, 1]]) < 1e-9 * np.linalg.norm(per_unit)  # about b3 only
    loose = Envelope(max_alpha_deg=179.0)
    for factor, inside in ((0.95, True), (1.05, False)):
        x = result.state.copy()
        x[lay.q1.start + yaw_mode] = factor * system.airspeed / reach / np.linalg.norm(per_unit)
        reason = violation(system, x, envelope=loose)
        assert (reason is None) if inside else ("beyond 1 x the airspeed" in reason and "angular rate" in reason)
    assert violation(system, x) is not None  # the default angle limit refuses it too


def test_envelope_parameters_are_checked():
    with pytest.raises(InputError, match="max_alpha_deg = -1"):
        Envelope(max_alpha_deg=-1)


def test_a_50_ms_darpa_gust_sets_diverged_in_the_plant():
    """Pitch reached 89.99 deg and alpha 27 deg while `diverged` stayed false; now the
    plant stops at the first internal step beyond 15 deg and reports why."""
    kwargs = dict(n_modes=12, gust=Gust(u_g_m_s=50.0, t_g_s=1.0))
    plant = AircraftPlant(WING, **kwargs)
    plant.initialize(start_at_trim=True)
    t, h = 0.0, 0.01
    while t < 1.0 and plant.do_step(t, h):
        t += h
    out = plant.outputs()
    assert out["diverged"] and t < 0.5
    assert plant.message.startswith(f"diverged at t = {plant.time:.6g} s: {OUTSIDE}: angle of attack -1")
    assert "beyond 15 deg (linear lift, no stall)" in plant.message
    assert not plant.do_step(t, h)  # refused until re-initialised
    # without the envelope the same run goes on, in a state the model cannot describe
    free = AircraftPlant(WING, envelope=None, **kwargs)
    free.initialize(start_at_trim=True)
    s = 0.0
    while s < t + 0.05 - 1e-9:
        assert free.do_step(s, h)
        s += h
    w = np.array([free.gust_intensity(s)])
    assert not free.outputs()["diverged"] and violation(free.system, free.x, w) is not None


def test_the_open_loop_response_stops_outside_and_keeps_every_row(tmp_path):
    """A -60 deg flap pulse: the response leaves the range of validity (a tip strip passes
    15 deg at 0.38 s); the CSV streamed during the run holds exactly the rows of the history."""
    report = simulate(WING, t_end=5.0, flap_pulse_deg=-60.0, n_modes=8, out=tmp_path)
    assert not report.success and report.status.startswith("diverged at t = ")
    assert OUTSIDE in report.status and "angle of attack" in report.status and report.t_end_s < 1.0
    rows = list(csv.reader(open(tmp_path / "response.csv", newline="")))
    assert rows[0][0] == "time [s]" and len(rows) == 1 + len(report.history.t)
    assert float(rows[-1][0]) == pytest.approx(report.t_end_s)
    assert (tmp_path / "response.png").stat().st_size > 0
    unlimited = simulate(WING, t_end=report.t_end_s + 0.2, flap_pulse_deg=-60.0, n_modes=8, envelope=None)
    assert unlimited.status == "completed"


def test_ctrl_c_ends_a_response_with_its_rows_and_exit_130(tmp_path):
    """SIGINT during `flexase response`: exit 130 and nothing written; now the run stops,
    the rows and figures are written and the summary printed."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "flexase", "response", str(WING), "--n-modes", "8",
                             "--t-end", "900", "--out", str(out), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}, preexec_fn=default_signals)
    csv_file = out / "response.csv"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_file.exists() and len(csv_file.read_text().splitlines()) > 20:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Ctrl-C again to abort" in stderr
    summary = json.loads(stdout)
    assert summary["status"].startswith("interrupted at t = ")
    rows = csv_file.read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(summary["t_end_s"]) and len(rows) > 21
    assert (out / "snapshots.png").stat().st_size > 0
