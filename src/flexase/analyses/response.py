"""Open-loop nonlinear response of a trimmed aircraft to a flap input (paper
Fig. 8-10), and the flight quantities read off a state history."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from flexase.errors import TrimFailed
from flexase.dynamics import kinematics as kin
from flexase.dynamics.envelope import DEFAULT_ENVELOPE, Envelope, Watch
from flexase.dynamics.integrate import IntegrationResult
from flexase.dynamics.simulate import simulate
from flexase.dynamics.system import AeroelasticSystem
from flexase.io.rows import RowWriter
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

    COLUMNS = ("time [s]", "x [m]", "z [m]", "u [m/s]", "w [m/s]", "pitch [deg]", "alpha [deg]",
               "tip height [m]", "flap [deg]")
    """The CSV header (:meth:`write_csv`, :func:`flight_row`)."""

    def write_csv(self, path) -> Path:
        path = Path(path)
        columns = (self.t, self.x, self.z, self.u, self.w, self.pitch_deg, self.alpha_deg, self.tip_z, self.flap_deg)
        with csv_writer(path) as rows:
            for row in zip(*columns):
                rows.write(row)
        return path


def csv_writer(path) -> RowWriter:
    """A :class:`flexase.io.rows.RowWriter` of :attr:`FlightHistory.COLUMNS` rows (8 digits), streaming
    to ``path``."""
    return RowWriter(path, FlightHistory.COLUMNS, digits=8, newline="\r\n")


def flight_row(system: AeroelasticSystem, t: float, x: np.ndarray, flap_deg: float) -> tuple:
    """One row of :class:`FlightHistory` (the :attr:`FlightHistory.COLUMNS`) of the state ``x`` at ``t`` [s]."""
    lay = system.layout
    ref = system.reference_node
    mesh = system.structure.mesh
    model = system.structure.model
    t_ref = kin.matrix_from_quat(x[lay.quat])
    vel = t_ref @ (system.modes.phi1[:, ref, :3].T @ x[lay.q1])
    attitude = t_ref @ mesh.node_frames[ref].T  # rotation from the undeformed attitude
    pitch = np.degrees(np.arctan2(attitude[2, 0], attitude[0, 0]))  # R_y(-pitch)
    tip_z = np.nan
    if "tip" in model.node_sets:
        pos = system.shape(x).positions
        tip_z = pos[mesh.node(model.node_sets["tip"][0]), 2] - pos[ref, 2]
    return (t, x[lay.pos][0], x[lay.pos][2], vel[0], vel[2], pitch, body_alpha_deg(system, x), tip_z,
            float(flap_deg))


def flight_history(system: AeroelasticSystem, result: IntegrationResult, flap_deg) -> FlightHistory:
    """Read the flight quantities off a state history."""
    flap = np.broadcast_to(np.asarray(flap_deg, float), result.t.shape)
    rows = [flight_row(system, t, x, f) for t, x, f in zip(result.t, result.x, flap)]
    data = np.array(rows, float).reshape(-1, len(FlightHistory.COLUMNS))
    return FlightHistory(*data.T)


def open_loop_response(system: AeroelasticSystem, trim_result: TrimResult, pulse: FlapPulse,
                       t_end: float, step: float = 0.02, flap_group: str = "flap_symmetric", *,
                       envelope: Envelope | None = DEFAULT_ENVELOPE,
                       interrupted: Callable[[], bool] | None = None,
                       rows: RowWriter | None = None):
    """Nonlinear response from the trim to a flap pulse.

    A state outside ``envelope`` (the model's range of validity,
    :mod:`flexase.dynamics.envelope`; None: none) ends the run as diverged, ``interrupted()``
    returning True ends it as interrupted; every step computed is kept.  ``rows`` (see
    :func:`csv_writer`) receives each :func:`flight_row` as it is computed.

    Returns
    -------
    IntegrationResult, FlightHistory
    """
    if not trim_result.converged:
        raise TrimFailed(f"open-loop response: the trim did not converge ({trim_result.message})")
    index = system.control_names.index(flap_group)
    u0 = trim_result.inputs

    def inputs(t):
        u = u0.copy()
        u[index] += pulse.offset_rad(t)
        return u

    watch = Watch(system, envelope, interrupted=interrupted)

    def on_step(t, x):
        if rows is not None:
            rows.write(flight_row(system, t, x, np.degrees(inputs(t)[index])))
        return watch(t, x)

    result = watch.finish(simulate(system, trim_result.state, t_end, step, inputs=inputs, on_step=on_step))
    flap = np.degrees([inputs(t)[index] for t in result.t])
    history = flight_history(system, result, flap)
    if rows is not None:  # a step beyond the divergence bounds is stored without a call of on_step
        table = np.column_stack([getattr(history, f.name) for f in dataclasses.fields(history)])
        for row in table[rows.n_rows:]:
            rows.write(row)
    return result, history
