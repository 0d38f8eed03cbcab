"""Closed-loop responses to DARPA gusts of several strengths, per unit gust
strength (paper Fig. 14-17 and 20), against the linearised closed loop.

Each strength ``u_g`` is a nonlinear closed-loop simulation
(:class:`flexase.synthesis.closed_loop.ClosedLoop`) from the trim; its deviations from
the trim are divided by ``u_g``.  The linearised loop
(:meth:`~flexase.synthesis.closed_loop.ClosedLoop.linearised`) gives the limit of
vanishing strength, so the spread of the normalised curves and their distance
from the linear one show the nonlinearity; :attr:`GustResponse.nonlinearity`
measures it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class GustResponse:
    """One strength.

    Attributes
    ----------
    u_g_m_s : float
        Gust strength [m/s].
    t : ndarray, shape (m,)
        Times [s].
    per_unit : ndarray, shape (m, n_channels)
        Deviations from the trim divided by u_g [channel unit per m/s].
    linear : ndarray, shape (m, n_channels)
        The linearised loop's response per unit u_g at the same times.
    status : str
        The integrator's status (the rows stop where the run stopped).
    """

    u_g_m_s: float
    t: np.ndarray
    per_unit: np.ndarray
    linear: np.ndarray
    status: str

    @property
    def nonlinearity(self) -> np.ndarray:
        """Per channel (n_channels,): max |per_unit - linear| / max |linear|."""
        peak = np.abs(self.linear).max(axis=0)
        return np.abs(self.per_unit - self.linear).max(axis=0) / np.where(peak > 0, peak, 1.0)


def gust_responses(loop, u_values, t_g: float, t_end: float, step: float,
                   states: list[str] = ()) -> tuple[list[str], list[str], list[GustResponse]]:
    """Simulate every strength of ``u_values`` [m/s] (non-zero) for a DARPA gust
    of duration ``t_g`` [s] over [0, ``t_end``] s with time step ``step`` [s].

    Channels: the controller's measurements (SI, angles in rad), its commands
    (deg, N) and the modal amplitudes named in ``states``.

    Returns
    -------
    (channel names, channel units, one :class:`GustResponse` per strength)
    """
    import control

    from flexase.aero.gust import darpa_intensity

    u_values = [float(u) for u in u_values]
    if not u_values or any(u == 0.0 or not np.isfinite(u) for u in u_values):
        raise ValueError(f"gust strengths {u_values}: need finite, non-zero values")
    if not (t_g > 0 and t_end > 0 and step > 0):
        raise ValueError(f"t_g = {t_g}, t_end = {t_end}, step = {step}: all must be positive")
    system, k = loop.system, loop.controller
    index = [system.state_index(name) for name in states]
    linear = loop.linearised(list(states))
    names = list(linear.output_labels)
    units = (list(k.input_units) + list(k.output_units) + ["-"] * len(states))
    out, linear_runs = [], {}  # the linear response per unit u_g depends on the time grid only
    for u_g in u_values:
        sim = loop.simulate(t_end, step, gust=lambda t: [darpa_intensity(t, t_g, u_g)])
        x = sim.integration.x[:, :loop.n_plant]
        dev = np.hstack([sim.outputs - k.y0, sim.commands - k.u0, x[:, index] - loop.x_trim[index]])
        t = sim.t
        key = t.tobytes()
        if key not in linear_runs:
            w = np.array([darpa_intensity(tt, t_g, 1.0) for tt in t])
            linear_runs[key] = (np.atleast_2d(control.forced_response(linear, T=t, U=w[None]).outputs).T
                                if len(t) > 1 else np.zeros((1, len(names))))
        out.append(GustResponse(u_g, t, dev / u_g, linear_runs[key], sim.integration.status))
    return names, units, out


def write_csv(path, names, units, responses) -> Path:
    """Long table: u_g, t and every channel per unit u_g, then the linear loop."""
    path = Path(path)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["u_g_m_s", "t_s"] + [f"{n}_per_u_g [{u}/(m/s)]" for n, u in zip(names, units)]
                        + [f"{n}_linear_per_u_g [{u}/(m/s)]" for n, u in zip(names, units)])
        for r in responses:
            for i, t in enumerate(r.t):
                writer.writerow([r.u_g_m_s, t, *r.per_unit[i], *r.linear[i]])
    return path
