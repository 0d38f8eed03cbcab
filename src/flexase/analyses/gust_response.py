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

from flexase import limits
from flexase.analyses.report import Report, detail
from flexase.errors import InputError
from flexase.io import interrupt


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


def gust_responses(loop, u_values, t_g: float, t_end: float, step: float, states: list[str] = (),
                   interrupted=None) -> tuple[list[str], list[str], list[GustResponse]]:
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
        raise InputError(f"gust strengths {u_values}: need finite, non-zero values")
    if not (t_g > 0 and t_end > 0 and step > 0):
        raise InputError(f"t_g = {t_g}, t_end = {t_end}, step = {step}: all must be positive")
    system, k = loop.system, loop.controller
    index = [system.state_index(name) for name in states]
    linear = loop.linearised(list(states))
    names = list(linear.output_labels)
    units = (list(k.input_units) + list(k.output_units) + ["-"] * len(states))
    out, linear_runs = [], {}  # the linear response per unit u_g depends on the time grid only
    for u_g in u_values:
        sim = loop.simulate(t_end, step, gust=lambda t: [darpa_intensity(t, t_g, u_g)], interrupted=interrupted)
        x = sim.integration.x[:, :loop.n_plant]
        dev = np.hstack([sim.outputs - k.y0, sim.commands - k.u0, x[:, index] - loop.x_trim[index]])
        t = sim.t
        key = t.tobytes()
        if key not in linear_runs:
            w = np.array([darpa_intensity(tt, t_g, 1.0) for tt in t])
            linear_runs[key] = (np.atleast_2d(control.forced_response(linear, T=t, U=w[None]).outputs).T
                                if len(t) > 1 else np.zeros((1, len(names))))
        out.append(GustResponse(u_g, t, dev / u_g, linear_runs[key], sim.integration.status))
        if interrupted is not None and interrupted():
            break  # the strengths not run yet are left out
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


GUST_RESPONSE_FILES = ("gust_response.csv", "gust_response.png")


@dataclass
class GustResponseReport(Report):
    """Closed-loop DARPA gust responses per unit strength against the linearised loop
    (:func:`closed_loop_gust_responses`; Fig. 14-17, 20).

    Attributes
    ----------
    n_modes : int
    t_g_s : float
        Gust duration [s].
    channels, units : list of str
        The controller's measurements, its commands and the modal amplitudes asked for.
    cases : list of dict
        Per strength: ``u_g_m_s``, ``status``, ``t_end_s``, ``peak_per_unit`` and
        ``nonlinearity`` (per channel: max departure from the linear loop / its peak).
    files : list of str
        Written into ``out`` (empty without it).
    responses : list of GustResponse
        The time histories (not a JSON key).
    """

    n_modes: int
    t_g_s: float
    channels: list
    units: list
    cases: list
    files: list
    responses: list = detail()

    @property
    def success(self) -> bool:
        return all(r.status == "completed" for r in self.responses)


def closed_loop_gust_responses(model, *, controller=None, u_g_m_s=(0.2, 1.0, 2.0), t_g_s: float = 1.0,
                               t_end: float = 20.0, step: float = 0.02, states: list[str] | None = None,
                               payload_kg: float | None = None, n_modes: int | None = None,
                               spec=None, out=None) -> GustResponseReport:
    """DARPA gusts of the strengths ``u_g_m_s`` [m/s] (non-zero) and duration ``t_g_s`` [s]
    through the closed loop (:func:`gust_responses`), over ``t_end`` [s] with the fixed
    ``step`` [s]; ``states`` the modal amplitudes to follow (default: the forward
    rigid-body mode and the first elastic mode's q2).  With ``out``: ``gust_response.csv``
    and ``gust_response.png``.  Without ``controller`` one is designed into ``out`` with the
    design file ``spec`` (default: the model's).

    Raises
    ------
    InputError
        Non-positive times, a zero strength, a bad model or controller.
    TrimFailed
        If the trim does not converge.
    """
    from flexase.analyses.design import darpa_gust_loop

    if not (t_end > 0 and step > 0 and t_g_s > 0):
        raise InputError("t_end, step and t_g_s must be positive")
    if any(u == 0.0 for u in u_g_m_s):
        raise InputError("u_g_m_s: every gust strength must be non-zero (responses are divided by it)")
    limits.check_run(t_end, step, what="a closed-loop run", advice="lengthen --step or shorten --t-end")
    limits.check_count(limits.STEPS, len(u_g_m_s) * limits.run_steps(t_end, step), f"{len(u_g_m_s)} closed-loop runs",
                       "run fewer strengths, lengthen --step or shorten --t-end")
    with interrupt.deferred() as interrupted:
        loop, _ = darpa_gust_loop(model, controller, spec=spec, payload_kg=payload_kg, n_modes=n_modes,
                                  out=out)
        n = loop.system.layout.n_modes
        if states is None:
            states = ["q1_2", f"q2_{int(loop.system.modes.elastic[0]) + 1}"]
        names, units, responses = gust_responses(loop, u_g_m_s, t_g_s, t_end, step, states, interrupted)
    files = []
    if out is not None:
        from flexase.io import plots

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / "gust_response.csv", names, units, responses)
        plots.plot_gust_responses(names, units, responses,
                                  title=f"{loop.system.structure.model.name}: closed loop, DARPA gust "
                                        f"t_g = {t_g_s:g} s, {n} modes", path=out / "gust_response.png")
        files = list(GUST_RESPONSE_FILES)
    cases = [{"u_g_m_s": r.u_g_m_s, "status": r.status, "t_end_s": float(r.t[-1]),
              "peak_per_unit": dict(zip(names, map(float, np.abs(r.per_unit).max(axis=0)))),
              "nonlinearity": dict(zip(names, map(float, r.nonlinearity)))} for r in responses]
    return GustResponseReport(n_modes=n, t_g_s=t_g_s, channels=names, units=units, cases=cases, files=files,
                              responses=responses)
