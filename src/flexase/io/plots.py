"""Figures (matplotlib, Agg backend): trim vs payload (paper Fig. 5), trimmed
shapes (Fig. 6), phugoid root locus (Fig. 7), time responses (Fig. 9-10),
Hankel singular values, Bode plot and closed-loop poles of the control design
(Fig. 11-13), gust stability boundary (Fig. 19), flutter V-g (Fig. 3), co-simulation signals,
a campaign's loads envelope and gust map (Fig. 19 over payloads and airspeeds).


Every function returns its :class:`matplotlib.figure.Figure` (made without pyplot, so
nothing is kept open behind the caller's back; a notebook shows it) and writes it to a PNG
only when given ``path``.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import numpy as np

__all__ = ["DRAWN_MAGNITUDE", "drawable", "mesh_chains", "plot_bode", "plot_cosim_result", "plot_flight_snapshots",
           "plot_gust_boundary", "plot_gust_map", "plot_gust_responses", "plot_hankel", "plot_loads_envelope",
           "plot_poles", "plot_root_locus", "plot_time_series", "plot_trim_shapes", "plot_trim_vs_payload", "plot_vg"]


def _figure(**kwargs):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _colours(n: int):
    from matplotlib import colormaps

    return colormaps["viridis"](np.linspace(0, 0.9, n))


DRAWN_MAGNITUDE = 1e100
"""Values beyond this magnitude (and non-finite ones) are left out of the time plots: an axis
spanning +-1e308 overflows matplotlib's tick arithmetic ("arange: cannot compute length")."""


def drawable(values) -> np.ndarray:
    """``values`` as floats with the entries beyond :data:`DRAWN_MAGNITUDE` (or not finite) as NaN."""
    v = np.array(values, dtype=float)
    with np.errstate(invalid="ignore"):
        v[~(np.abs(v) <= DRAWN_MAGNITUDE)] = np.nan
    return v


def _finish(fig, path, dpi: int = 120):
    """Lay out ``fig`` and write it to ``path`` (PNG, at that very path: no ``.png`` added)
    if given; returns ``fig``.

    Raises
    ------
    OSError
        The file cannot be written (``filename`` is ``path``).
    """
    fig.tight_layout()
    if path is not None:
        try:
            fig.savefig(path, dpi=dpi, format="png")
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    return fig


def plot_trim_vs_payload(rigid, flexible, reference_flexible=None, reference_rigid=None,
                         reference_thrust=None, reference_curves=None, path=None):
    """Angle of attack, thrust per engine and flap vs payload (Fig. 5).

    ``reference_flexible`` / ``reference_rigid``: {payload [kg]: (alpha,
    flap) [deg]} points; ``reference_curves``: {``alpha_flexible`` |
    ``flap_flexible`` | ``alpha_rigid`` | ``flap_rigid``: (payload [kg],
    value [deg])} digitised curves."""
    fig = _figure(figsize=(6.5, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for points, style, label in ((rigid, "s--", "rigid"), (flexible, "o-", "flexible")):
        pay = [p.payload_kg for p in points]
        axes[0].plot(pay, [p.trim.alpha_deg for p in points], style, label=f"flexase {label}")
        axes[1].plot(pay, [p.trim.thrust_per_engine_N for p in points], style, label=f"flexase {label}")
        axes[2].plot(pay, [p.trim.flap_deg for p in points], style, label=f"flexase {label}")
    for ref, marker, label in ((reference_flexible, "kx", "Patil & Hodges flexible"),
                               (reference_rigid, "k+", "Patil & Hodges rigid")):
        if ref:
            pay = list(ref)
            axes[0].plot(pay, [ref[p][0] for p in pay], marker, ms=10, label=label)
            axes[2].plot(pay, [ref[p][1] for p in pay], marker, ms=10, label=label)
    for name, (pay, values) in (reference_curves or {}).items():
        quantity, kind = name.split("_")
        axes[0 if quantity == "alpha" else 2].plot(pay, values, "k." if kind == "flexible" else "k+", ms=5,
                                                   label=f"Patil & Hodges {kind} (digitised)")
    if reference_thrust:
        axes[1].axhline(reference_thrust, color="k", ls=":", label="Patil & Hodges")
    axes[0].set_ylabel("angle of attack [deg]")
    axes[1].set_ylabel("thrust per engine [N]")
    axes[1].set_ylim(bottom=0.0, top=1.5 * max(axes[1].get_ylim()[1], reference_thrust or 0.0))
    axes[2].set_ylabel("flap [deg]")
    axes[2].set_xlabel("payload [kg]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return _finish(fig, path)


def plot_trim_shapes(points, undeformed, chains, path=None):
    """Front view (y-z) of the trimmed shapes (Fig. 6), relative to the
    reference node; ``chains`` are node-index sequences to draw as lines
    (the beams; rigid elements are drawn from their master)."""
    fig = _figure(figsize=(10, 5))
    ax = fig.subplots()
    for k, chain in enumerate(chains):
        ax.plot(undeformed[chain, 1], undeformed[chain, 2], "k--", lw=1, label="undeformed" if k == 0 else None)
    colours = _colours(len(points))
    for p, colour in zip(points, colours):
        pos = p.positions
        for k, chain in enumerate(chains):
            ax.plot(pos[chain, 1], pos[chain, 2], "-", color=colour,
                    label=f"{p.payload_kg:.0f} kg, tip {p.trim.tip_deflection_m:.2f} m" if k == 0 else None)
    ax.set_xlabel("y [m] (port positive)")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper center", ncol=3)
    ax.grid(alpha=0.3)
    return _finish(fig, path)


def plot_root_locus(rigid, flexible, boundary_kg=None, path=None):
    """Phugoid eigenvalue vs payload, flexible (left) and rigid (right) (Fig. 7)."""
    fig = _figure(figsize=(10, 4.5))
    axes = fig.subplots(1, 2)
    for ax, points, title in ((axes[0], flexible, "flexible"), (axes[1], rigid, "rigid")):
        lam = np.array([p.stability.phugoid.eigenvalue for p in points if p.stability])
        pay = np.array([p.payload_kg for p in points if p.stability])
        sc = ax.scatter(lam.real, lam.imag, c=pay, cmap="viridis")
        ax.plot(lam.real, lam.imag, "-", color="0.6", lw=0.8)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("real [1/s]")
        ax.set_ylabel("imag [rad/s]")
        ax.set_title(f"phugoid, {title}" + (f" (unstable above {boundary_kg:.0f} kg)"
                                             if boundary_kg is not None and title == "flexible" else ""))
        ax.grid(alpha=0.3)
        fig.colorbar(sc, ax=ax, label="payload [kg]")
    return _finish(fig, path)


def plot_time_series(t, series: dict, title: str = "", path=None):
    """Stacked time histories: ``series`` maps a label (with unit) to (values,)
    or to {curve label: values}."""
    fig = _figure(figsize=(7, 1.9 * len(series) + 0.6))
    axes = fig.subplots(len(series), 1, sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (label, values) in zip(axes, series.items()):
        if isinstance(values, dict):
            for name, v in values.items():
                ax.plot(t[:len(v)], drawable(v), label=name)
            ax.legend(fontsize=7)
        else:
            ax.plot(t[:len(values)], drawable(values))
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    return _finish(fig, path)


def plot_flight_snapshots(snapshots, times, chains, path=None):
    """Side (x-z) and front (y-z) views of the flying shape at several times
    (Fig. 10); ``chains`` are node-index sequences drawn as lines."""
    fig = _figure(figsize=(11, 4.5))
    ax1, ax2 = fig.subplots(1, 2)
    colours = _colours(len(times))
    for pos, t, colour in zip(snapshots, times, colours):
        for k, chain in enumerate(chains):
            label = f"t = {t:.0f} s" if k == 0 else None
            ax1.plot(pos[chain, 0], pos[chain, 2], "-", color=colour, lw=1, label=label)
            ax2.plot(pos[chain, 1], pos[chain, 2] - pos[:, 2].mean(), "-", color=colour, lw=1, label=label)
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("z [m]")
    ax1.set_title("side view (trajectory)")
    ax2.set_xlabel("y [m]")
    ax2.set_ylabel("z - mean z [m]")
    ax2.set_title("front view (shape)")
    ax2.set_aspect("equal")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    return _finish(fig, path)


def mesh_chains(mesh) -> list:
    """Node sequences to draw a mesh: each beam, and each rigid element."""
    return ([list(nodes) for nodes in mesh.beam_nodes.values()]
            + [[link.master, link.slave] for link in mesh.rigid_links])


def plot_gust_boundary(cases, title: str = "", path=None):
    """Outcome of closed-loop DARPA gust cases over duration and strength
    (Fig. 19): circles returned to trim, crosses diverged, triangles
    undecided.  ``cases``: :class:`flexase.analyses.gust_boundary.GustCase` list."""
    fig = _figure(figsize=(6, 4.5))
    ax = fig.subplots()
    for outcome, marker, colour in (("returned", "o", "tab:green"), ("diverged", "x", "tab:red"),
                                    ("undecided", "^", "tab:orange")):
        picked = [c for c in cases if c.outcome == outcome]
        if picked:
            ax.scatter([c.t_g_s for c in picked], [c.u_g_m_s for c in picked], marker=marker, s=70,
                       color=colour, facecolors="none" if marker != "x" else None, label=outcome)
    ax.set_xlabel("gust duration t_g [s]")
    ax.set_ylabel("gust strength u_g [m/s]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return _finish(fig, path)


OUTCOME_MARKERS = (("returned", "o", "tab:green"), ("diverged", "x", "tab:red"), ("undecided", "^", "tab:orange"),
                   ("", "s", "tab:gray"))
"""(outcome, marker, colour) of the gust maps; ``""`` is a case that failed (status error)."""


def _flight_points(rows) -> list:
    return sorted({(r["payload_kg"], r["airspeed_m_s"]) for r in rows})


def plot_loads_envelope(rows, title: str = "", path=None):
    """A campaign's loads envelope: peak |root bending moment change| and peak attitude
    change against gust length, one line per gust strength (and kind, shape, payload,
    airspeed where the campaign has several); diverged cases marked x, failed cases left
    out.  ``rows``: dicts with the columns of a campaign's ``results.csv``."""
    rows = [r for r in rows if r["status"] != "error"]
    fig = _figure(figsize=(7, 6))
    moment, attitude = fig.subplots(2, 1, sharex=True)
    varying = [k for k in ("gust_kind", "gust_shape", "payload_kg", "airspeed_m_s") if len({r[k] for r in rows}) > 1]
    groups = sorted({(r["u_g_m_s"], *(r[k] for k in varying)) for r in rows}, key=str)
    for group, colour in zip(groups, _colours(len(groups))):
        picked = sorted((r for r in rows if (r["u_g_m_s"], *(r[k] for k in varying)) == group),
                        key=lambda r: r["gust_length_m"])
        length = [r["gust_length_m"] for r in picked]
        label = ", ".join([f"u_g {group[0]:g} m/s"] + [f"{k} {v}" if isinstance(v, str) else f"{k} {v:g}"
                                                        for k, v in zip(varying, group[1:])])
        for ax, key in ((moment, "peak_M2_change_N_m"), (attitude, "peak_attitude_change_deg")):
            value = np.abs([r[key] for r in picked])
            ax.plot(length, value, "o-", color=colour, label=label if ax is moment else None)
            gone = [i for i, r in enumerate(picked) if r["status"] == "diverged"]
            if gone:
                ax.plot(np.take(length, gone), value[gone], "x", color="tab:red", ms=10)
    moment.set_ylabel("peak |root M2 change| [N m]")
    attitude.set_ylabel("peak attitude change [deg]")
    attitude.set_xlabel("gust length [m]")
    moment.set_title(title)
    for ax in (moment, attitude):
        ax.grid(True, alpha=0.3)
    if groups:
        moment.legend(loc="best", fontsize="small")
    return _finish(fig, path)


def plot_gust_map(rows, title: str = "", path=None):
    """Fig. 19 of a campaign: the outcome of every case over gust duration and strength,
    one panel per (payload, airspeed): circles returned to trim, crosses diverged,
    triangles undecided, grey squares failed.  ``rows`` as for :func:`plot_loads_envelope`."""
    points = _flight_points(rows)
    columns = min(3, max(1, len(points)))
    lines = -(-max(1, len(points)) // columns)
    fig = _figure(figsize=(5 * columns, 4 * lines))
    axes = np.atleast_1d(fig.subplots(lines, columns, squeeze=False)).ravel()
    for ax, (payload, airspeed) in zip(axes, points):
        here = [r for r in rows if (r["payload_kg"], r["airspeed_m_s"]) == (payload, airspeed)]
        for outcome, marker, colour in OUTCOME_MARKERS:
            picked = [r for r in here if r["outcome"] == outcome]
            if picked:
                ax.scatter([r["gust_duration_s"] for r in picked], [r["u_g_m_s"] for r in picked], marker=marker,
                           s=70, color=colour, facecolors="none" if marker != "x" else None,
                           label=outcome or "error")
        ax.set_title(f"{title}\npayload {payload:g} kg, {airspeed:g} m/s" if title else
                     f"payload {payload:g} kg, {airspeed:g} m/s")
        ax.set_xlabel("gust duration [s]")
        ax.set_ylabel("gust strength u_g [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    for ax in axes[len(points):]:
        ax.set_visible(False)
    return _finish(fig, path)


def plot_hankel(hsv, count: int = 40, title: str = "", path=None):
    """Largest Hankel singular values of the stable part (Fig. 11)."""
    hsv = np.asarray(hsv)[:count]
    fig = _figure(figsize=(6.5, 3.8))
    ax = fig.subplots()
    ax.semilogy(np.arange(1, len(hsv) + 1), hsv, "o")
    ax.set_xlabel("state (balanced, descending)")
    ax.set_ylabel("Hankel singular value")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    return _finish(fig, path)


def plot_bode(omega, responses: dict, title: str = "", unit: str = "", path=None):
    """Magnitude and phase of complex frequency responses (Fig. 12):
    ``responses`` maps a label to an array (m,) at ``omega`` (m,) [rad/s]."""
    fig = _figure(figsize=(6.5, 6))
    mag, phase = fig.subplots(2, 1, sharex=True)
    for (label, values), style in zip(responses.items(), ("-", "--", ":", "-.")):
        values = np.asarray(values)
        mag.loglog(omega, np.abs(values), style, label=label)
        phase.semilogx(omega, np.degrees(np.unwrap(np.angle(values))), style, label=label)
    mag.set_ylabel(f"magnitude{f' [{unit}]' if unit else ''}")
    phase.set_ylabel("phase [deg]")
    phase.set_xlabel("frequency [rad/s]")
    mag.set_title(title)
    for ax in (mag, phase):
        ax.grid(True, which="both", alpha=0.3)
    mag.legend(fontsize=8)
    return _finish(fig, path)


def plot_poles(open_loop, closed_loop, radius: float = 2.0, title: str = "", path=None):
    """Open- and closed-loop poles with |s| < ``radius`` [rad/s] (Fig. 13)."""
    fig = _figure(figsize=(6, 4.5))
    ax = fig.subplots()
    for poles, marker, label in ((open_loop, "x", "open loop"), (closed_loop, "o", "closed loop")):
        poles = np.asarray(poles)
        near = poles[np.abs(poles) < radius]
        ax.plot(near.real, near.imag, marker, mfc="none", ms=8, label=label)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("real [1/s]")
    ax.set_ylabel("imaginary [rad/s]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _finish(fig, path)


def plot_gust_responses(names, units, responses, title: str = "", path=None):
    """Responses per unit gust strength, one panel per channel, one curve per
    strength and the linearised loop dashed (Fig. 14-17, 20)."""
    fig = _figure(figsize=(7, 1.7 * len(names) + 0.8))
    axes = fig.subplots(len(names), 1, sharex=True)
    axes = np.atleast_1d(axes)
    for r in responses:
        for i, ax in enumerate(axes):
            ax.plot(r.t, r.per_unit[:, i], lw=1.2, label=f"u_g = {r.u_g_m_s:g} m/s")
    longest = max(responses, key=lambda r: r.t[-1])
    for i, (ax, name, unit) in enumerate(zip(axes, names, units)):
        ax.plot(longest.t, longest.linear[:, i], "k--", lw=1.0, label="linear")
        ax.set_ylabel(f"{name}\n[{unit}/(m/s)]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    return _finish(fig, path)


def plot_vg(result, max_frequency: float | None = None, path=None):
    """V-g / V-f plot of a flutter sweep (:class:`flexase.analyses.flutter.FlutterResult`):
    damping ratio and frequency [rad/s] of each branch against airspeed [m/s]; branches
    whose lowest frequency is above ``max_frequency`` [rad/s] are left out."""
    lam = result.branches
    zeta = -lam.real / np.abs(lam)
    freq = lam.imag
    keep = np.nanmin(freq, axis=0) < (max_frequency if max_frequency else np.inf)
    fig = _figure(figsize=(7, 7))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for k in np.flatnonzero(keep):
        ax1.plot(result.speeds, zeta[:, k], ".-", ms=3)
        ax2.plot(result.speeds, freq[:, k], ".-", ms=3)
    ax1.axhline(0.0, color="k", lw=0.8)
    ax1.set_ylabel("damping ratio  -Re/|lambda|")
    ax2.set_ylabel("frequency [rad/s]")
    ax2.set_xlabel("airspeed [m/s]")
    if result.flutter_speed is not None:
        for ax in (ax1, ax2):
            ax.axvline(result.flutter_speed, color="r", ls="--", lw=0.8)
        ax1.set_title(f"flutter: {result.flutter_speed:.1f} m/s, {result.flutter_frequency:.1f} rad/s "
                      f"({result.n_modes} modes, rho = {result.air_density} kg/m^3)")
    return _finish(fig, path)


_COSIM_GROUPS = (("plant output", "plant_outputs"), ("controller output", "controller_outputs"),
                 ("exogenous input", "exogenous_inputs"), ("flag", "flags"))


def plot_cosim_result(result, out_dir: str | PathLike | None = None, *, prefix: str = "cosim",
                      per_figure: int = 6) -> dict:
    """Every signal of a co-simulation (:class:`flexase.fmi.cosim.CosimResult`) against time.

    One figure per group (plant outputs, controller outputs, exogenous inputs, flags) and
    per ``per_figure`` signals, named ``<prefix>_<group>[_<k>].png``; the run status is in
    the title.

    Returns
    -------
    dict of str to Figure
        File name -> figure; the files are written into ``out_dir`` when it is given.
    """
    figures = {}
    t = result.time
    for origin, tag in _COSIM_GROUPS:
        names = [n for n in result.names if result.origin.get(n) == origin]
        chunks = [names[i:i + per_figure] for i in range(0, len(names), per_figure)]
        for k, chunk in enumerate(chunks):
            fig = _figure(figsize=(8.0, 1.9 * len(chunk) + 1.0))
            axes = fig.subplots(len(chunk), 1, sharex=True, squeeze=False)[:, 0]
            for ax, name in zip(axes, chunk):
                ax.plot(t, drawable(result[name]), marker="." if len(t) < 3 else None)
                unit = result.units.get(name, "")
                ax.set_ylabel(f"{name} [{unit}]" if unit else name)
                ax.ticklabel_format(axis="y", useOffset=False)  # 37.34547, not 1e-5 + 3.7345e1
                ax.grid(True, alpha=0.3)
            axes[-1].set_xlabel("time [s]")
            fig.suptitle(f"{origin}s -- {result.status}", fontsize=10)
            suffix = f"_{k + 1}" if len(chunks) > 1 else ""
            name = f"{prefix}_{tag}{suffix}.png"
            figures[name] = _finish(fig, None if out_dir is None else Path(out_dir) / name, dpi=100)
    return figures
