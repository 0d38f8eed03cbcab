"""What an H-infinity design achieves, measured: the full-order linear closed loop (decay
and phugoid damping), the nonlinear closed loop through the design gust (peak commands),
and the linear closed loop at other payloads (robustness).  Used by
:func:`flexase.analyses.design.design_hinf`.
"""

from __future__ import annotations

import numpy as np

from flexase.errors import SolverError, TrimFailed
from flexase.synthesis.hinf import HinfDesign, closed_loop_matrix, design_model

__all__ = ["FLIGHT_BAND_RAD_S", "FORWARD_VELOCITY_STATE", "closed_loop_summary", "design_gust_peaks",
           "flap_correlation", "phugoid_pole", "robustness"]

FORWARD_VELOCITY_STATE = "q1_2"
"""The forward-translation rigid-body velocity (paper's mode 2): the phugoid's signature."""
FLIGHT_BAND_RAD_S = 2.0
"""The flight-dynamics band [rad/s] of :func:`closed_loop_summary`'s smallest damping ratio."""


def phugoid_pole(acl: np.ndarray, state_names) -> complex:
    """The phugoid of a closed loop: of the oscillatory eigenvectors of ``acl`` (plant
    states first, named ``state_names``, then controller states), the one in which the
    forward velocity carries the largest share of the modal amplitudes |q1|^2 + |q2|^2
    (the criterion of :func:`flexase.analyses.stability.find_phugoid`).

    Raises
    ------
    flexase.errors.SolverError
        If no oscillatory mode moves the modal amplitudes.
    """
    lam, vec = np.linalg.eig(acl)
    names = list(state_names)
    modal = [i for i, n in enumerate(names) if n.startswith(("q1_", "q2_"))]
    amp = np.abs(vec[modal]) ** 2
    share_modal = amp.sum(axis=0) / (np.abs(vec) ** 2).sum(axis=0)
    osc = np.flatnonzero((lam.imag > 1e-6 * np.maximum(1.0, np.abs(lam))) & (share_modal > 1e-3))
    if len(osc) == 0:
        raise SolverError("the closed loop has no oscillatory mode of the modal amplitudes")
    forward = modal.index(names.index(FORWARD_VELOCITY_STATE))
    share = amp[forward, osc] / amp[:, osc].sum(axis=0)
    return complex(lam[osc[int(np.argmax(share))]])


def _slowest_decay(poles: np.ndarray, band_rad_s: float) -> float:
    inside = poles[np.abs(poles) < band_rad_s]
    return float(-inside.real.max()) if len(inside) else float("inf")


def closed_loop_summary(design: HinfDesign) -> dict:
    """The full-order linear closed loop of ``design``.

    Returns
    -------
    dict
        ``stable``; ``slowest_decay_1_s`` = -max Re [1/s] of the closed-loop poles below
        the design band (``band_rad_s``, the design file's; above it are the open loop's
        structural modes, beyond the controller's reach); ``slowest_decay_all_1_s`` over
        every pole; ``phugoid`` [re, im] and ``phugoid_damping_ratio``; and
        ``min_damping_ratio_below_2_rad_s``, the smallest damping ratio of the oscillatory
        poles in the flight-dynamics band (whichever of them is called the phugoid).
    """
    model = design.full_model
    acl = closed_loop_matrix(model.a, model.b_u, model.c, design.controller)
    poles = design.poles_full
    phugoid = phugoid_pole(acl, model.state_names)
    band = design.spec.band_rad_s
    low = poles[(np.abs(poles) < FLIGHT_BAND_RAD_S) & (np.abs(poles.imag) > 1e-6 * np.maximum(1.0, np.abs(poles)))]
    return {"stable": design.stable, "slowest_decay_1_s": _slowest_decay(poles, band), "band_rad_s": band,
            "slowest_decay_all_1_s": float(-poles.real.max()), "phugoid": phugoid,
            "phugoid_damping_ratio": float(-phugoid.real / abs(phugoid)),
            "min_damping_ratio_below_2_rad_s": float((-low.real / np.abs(low)).min()) if len(low) else None}


def flap_correlation(t: np.ndarray, symmetric: np.ndarray, differential: np.ndarray,
                     until_s: float | None = None) -> float | None:
    """Pearson correlation of two command histories (m,) sampled at ``t`` (m,) [s], over
    ``t <= until_s`` (every sample if None): -1 when one is a positive multiple of the
    other's negative (opposite inputs); None when either is constant there."""
    keep = np.ones(len(t), bool) if until_s is None else np.asarray(t) <= until_s * (1.0 + 1e-12)
    a, b = np.asarray(symmetric)[keep], np.asarray(differential)[keep]
    a, b = a - a.mean(), b - b.mean()
    scale = np.sqrt((a @ a) * (b @ b))
    return float(a @ b / scale) if scale > 0.0 else None


def design_gust_peaks(structure, n_modes: int, controller, gust) -> dict:
    """The nonlinear closed loop (:class:`flexase.synthesis.closed_loop.ClosedLoop`, no
    actuator limits) through the DARPA gust ``gust`` (:class:`flexase.synthesis.spec.
    DesignGust`, eq. 45 shape), from the trim.

    Returns
    -------
    dict
        ``u_g_m_s``, ``t_g_s``, ``status``, ``t_end_s``; ``peak_commands`` {name: largest
        |command - trim command|} (deg, N); ``peak_flap_deg`` (the ``flap_symmetric_deg``
        command, else the first ``_deg`` one), ``peak_differential_flap_deg``
        (``flap_differential_deg``, None without it) and ``peak_thrust_change_N`` (largest
        over the ``_N`` commands, 0 without them); ``flap_correlation_gust`` and
        ``flap_correlation_run``: the Pearson correlation of the symmetric and differential
        flap command changes over the gust (0 <= t <= t_g) and over the whole run (-1:
        opposite inputs, the paper's Sec. IV.D; None without both flaps).
    """
    from flexase.aero.gust import darpa_intensity
    from flexase.synthesis.closed_loop import darpa_closed_loop

    loop = darpa_closed_loop(structure, controller, n_modes)
    sim = loop.simulate(gust.t_end_s, gust.step_s, gust=lambda t: [darpa_intensity(t, gust.t_g_s, gust.u_g_m_s)])
    peaks = dict(zip(sim.command_names, map(float, np.abs(sim.commands - controller.u0).max(axis=0))))
    flaps = [n for n in peaks if n.endswith("_deg")]
    flap = "flap_symmetric_deg" if "flap_symmetric_deg" in peaks else (flaps[0] if flaps else None)
    changes = sim.commands - controller.u0
    names = list(sim.command_names)
    corr = {"gust": None, "run": None}
    if {"flap_symmetric_deg", "flap_differential_deg"} <= set(names):
        sym, dif = changes[:, names.index("flap_symmetric_deg")], changes[:, names.index("flap_differential_deg")]
        corr = {"gust": flap_correlation(sim.t, sym, dif, gust.t_g_s), "run": flap_correlation(sim.t, sym, dif)}
    return {"u_g_m_s": gust.u_g_m_s, "t_g_s": gust.t_g_s, "status": sim.integration.status,
            "flap_correlation_gust": corr["gust"], "flap_correlation_run": corr["run"],
            "t_end_s": float(sim.t[-1]), "peak_commands": peaks,
            "peak_flap_deg": peaks.get(flap), "peak_differential_flap_deg": peaks.get("flap_differential_deg"),
            "peak_thrust_change_N": max([v for n, v in peaks.items() if n.endswith("_N")], default=0.0)}


def robustness(model, design: HinfDesign, n_modes: int, payloads_kg) -> list:
    """The linear full-order closed loop of ``design`` (made at the model's payload) with
    the aircraft trimmed at each of ``payloads_kg`` [kg] on the same basis.

    Returns
    -------
    list of dict
        Per payload: ``payload_kg``, ``stable``, ``slowest_decay_1_s`` (poles below the
        design band, as in :func:`closed_loop_summary`); with ``message`` (and ``stable``
        None) where the trim does not converge.

    Raises
    ------
    DesignSpecError
        A payload outside the model's range.
    """
    from flexase.aero.gust import GustShape
    from flexase.errors import ModelError
    from flexase.model import with_payload
    from flexase.solvers.trim import trimmed_aircraft
    from flexase.structure import build_structure

    spec = design.spec
    shapes = [getattr(GustShape, d.gust)() for d in spec.gusts]
    rows = []
    for i, mass in enumerate(payloads_kg):
        try:
            loaded = with_payload(model, mass)
        except ModelError as exc:
            raise spec.error(f"checks.robustness_payloads_kg[{i}]", exc.reason) from None
        try:
            system, trim = trimmed_aircraft(build_structure(loaded), n_modes, shapes)
        except TrimFailed as exc:
            rows.append({"payload_kg": float(mass), "stable": None, "slowest_decay_1_s": None, "message": str(exc)})
            continue
        m = design_model(system, trim, spec)
        poles = np.linalg.eigvals(closed_loop_matrix(m.a, m.b_u, m.c, design.controller))
        rows.append({"payload_kg": float(mass), "stable": bool(np.all(poles.real < 0.0)),
                     "slowest_decay_1_s": _slowest_decay(poles, spec.band_rad_s)})
    return rows
