"""Open-loop nonlinear response of a trimmed aircraft to a flap input (paper
Fig. 8-10), and the flight quantities read off a state history."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexase.dynamics import kinematics as kin
from flexase.dynamics.integrate import IntegrationResult
from flexase.dynamics.simulate import simulate
from flexase.dynamics.system import AeroelasticSystem
from flexase.solvers.trim import TrimResult, body_alpha_deg


@dataclass(frozen=True)
class FlapPulse:
    """Symmetric-flap input: trim + ``amplitude_deg`` (1 - cos(2 pi t/T))/2
    for 0 <= t - start <= T = ``duration_s``."""

    amplitude_deg: float = 2.0
    duration_s: float = 1.0
    start_s: float = 0.0

    def offset_rad(self, t: float) -> float:
        tau = (t - self.start_s) / self.duration_s
        if 0.0 <= tau <= 1.0:
            return np.radians(self.amplitude_deg) * 0.5 * (1.0 - np.cos(2.0 * np.pi * tau))
        return 0.0


@dataclass(frozen=True)
class FlightHistory:
    """Flight quantities of a simulation [SI; angles in deg].

    ``t`` (m,); ``x``, ``z`` reference-node position; ``u``, ``w`` inertial
    forward and vertical velocity of the reference node; ``pitch_deg``
    (nose up), ``alpha_deg`` (local angle of attack at the reference node),
    ``tip_z`` (height of node set ``tip`` above the reference node),
    ``flap_deg`` (the symmetric flap input).
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    w: np.ndarray
    pitch_deg: np.ndarray
    alpha_deg: np.ndarray
    tip_z: np.ndarray
    flap_deg: np.ndarray

    def write_csv(self, path) -> Path:
        path = Path(path)
        columns = [("time [s]", self.t), ("x [m]", self.x), ("z [m]", self.z), ("u [m/s]", self.u),
                   ("w [m/s]", self.w), ("pitch [deg]", self.pitch_deg), ("alpha [deg]", self.alpha_deg),
                   ("tip height [m]", self.tip_z), ("flap [deg]", self.flap_deg)]
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow([c[0] for c in columns])
            for row in zip(*(c[1] for c in columns)):
                writer.writerow([f"{v:.8g}" for v in row])
        return path


def flight_history(system: AeroelasticSystem, result: IntegrationResult, flap_deg) -> FlightHistory:
    """Read the flight quantities off a state history."""
    lay = system.layout
    modes = system.modes
    ref = system.reference_node
    frame0 = system.structure.mesh.node_frames[ref]
    model = system.structure.model
    tip = system.structure.mesh.node(model.node_sets["tip"][0]) if "tip" in model.node_sets else None
    rows = []
    for x in result.x:
        t_ref = kin.matrix_from_quat(x[lay.quat])
        v_local = modes.phi1[:, ref, :3].T @ x[lay.q1]
        vel = t_ref @ v_local
        attitude = t_ref @ frame0.T  # rotation from the undeformed attitude
        pitch = np.degrees(np.arctan2(attitude[2, 0], attitude[0, 0]))  # R_y(-pitch)
        alpha = body_alpha_deg(system, x)
        tip_z = np.nan
        if tip is not None:
            pos = system.shape(x).positions
            tip_z = pos[tip, 2] - pos[ref, 2]
        rows.append((x[lay.pos][0], x[lay.pos][2], vel[0], vel[2], pitch, alpha, tip_z))
    data = np.array(rows).reshape(-1, 7)
    return FlightHistory(result.t, *data.T, np.asarray(flap_deg, float))


def open_loop_response(system: AeroelasticSystem, trim_result: TrimResult, pulse: FlapPulse,
                       t_end: float, step: float = 0.02, flap_group: str = "flap_symmetric"):
    """Nonlinear response from the trim to a flap pulse.

    Returns
    -------
    IntegrationResult, FlightHistory
    """
    if not trim_result.converged:
        raise ValueError(f"open-loop response: the trim did not converge ({trim_result.message})")
    index = system.control_names.index(flap_group)
    u0 = trim_result.inputs

    def inputs(t):
        u = u0.copy()
        u[index] += pulse.offset_rad(t)
        return u

    result = simulate(system, trim_result.state, t_end, step, inputs=inputs)
    flap = np.degrees([inputs(t)[index] for t in result.t])
    return result, flight_history(system, result, flap)
