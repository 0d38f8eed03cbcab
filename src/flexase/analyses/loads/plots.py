"""The loads process's figures (matplotlib, Agg, no pyplot): envelopes against span,
correlated loads with their convex hull and critical cases, the tuned-gust curve.

Each takes a :class:`~flexase.analyses.loads.process.LoadsReport` (its runs, in memory)
and writes a PNG; each returns the figure.
"""

from __future__ import annotations

import numpy as np

__all__ = ["correlated", "envelope", "tuned_curve"]

UNITS = {"f": "N", "M": "N m"}


def _figure(**kwargs):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _finish(fig, path):
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def _quantity_table(report):
    """quantity -> [(station y, load index)] over the monitored loads."""
    plant = report.plant
    out = {}
    index = {n: i for i, n in enumerate(plant.operator.names)}
    for st in plant.stations:
        for load, q in zip(st.loads, st.quantities):
            out.setdefault(q, []).append((st.y_m, index[load], st.name))
    return out


def envelope(report, path=None):
    """Per load quantity: the largest and smallest total load over every completed case
    and the trim load, against the station's spanwise position y [m]."""
    table = _quantity_table(report)
    done = [r for r in report.runs if r.completed]
    fig = _figure(figsize=(5.0 * min(len(table), 2), 3.6 * ((len(table) + 1) // 2)))
    for k, (q, items) in enumerate(sorted(table.items())):
        ax = fig.add_subplot((len(table) + 1) // 2, min(len(table), 2), k + 1)
        items = sorted(items)
        y = [it[0] for it in items]
        cols = [it[1] for it in items]
        trim = report.plant.trim_loads[cols]
        if done:
            hi = np.max([r.extremes.peak[cols] for r in done], axis=0)
            lo = np.min([r.extremes.minimum[cols] for r in done], axis=0)
            ax.fill_between(y, lo, hi, color="tab:blue", alpha=0.2, label="envelope")
            ax.plot(y, hi, "o-", color="tab:red", label="max")
            ax.plot(y, lo, "o-", color="tab:blue", label="min")
        ax.plot(y, trim, "k--", label="trim (1 g)")
        ax.set_xlabel("station y [m]")
        ax.set_ylabel(f"{q} [{UNITS[q[0]]}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{report.model}: load envelope over {len(done)} cases, {report.n_modes} modes", fontsize=10)
    return _finish(fig, path)


def correlated(report, pair=("M1", "M2"), path=None):
    """For each station with both quantities of ``pair`` (x, y): every case's time history
    (y against x), the convex hull of all of them, and the critical cases (the instants of
    each of the two loads' largest and smallest values) marked and named."""
    from scipy.spatial import ConvexHull, QhullError

    plant = report.plant
    index = {n: i for i, n in enumerate(plant.operator.names)}
    stations = [st for st in plant.stations if pair[0] in st.quantities and pair[1] in st.quantities]
    n = max(len(stations), 1)
    cols = min(n, 3)
    fig = _figure(figsize=(4.2 * cols, 3.8 * ((n + cols - 1) // cols)))
    done = [r for r in report.runs if r.completed]
    if not stations:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, f"no station monitors both {pair[0]} and {pair[1]}", ha="center", va="center")
        ax.set_axis_off()
        return _finish(fig, path)
    for k, st in enumerate(stations):
        ax = fig.add_subplot((n + cols - 1) // cols, cols, k + 1)
        ix = index[st.loads[st.quantities.index(pair[0])]]
        iy = index[st.loads[st.quantities.index(pair[1])]]
        points = []
        for r in done:
            ax.plot(r.loads[:, ix], r.loads[:, iy], lw=0.6, alpha=0.6)
            points.append(r.loads[:, [ix, iy]])
        if points:
            cloud = np.vstack(points)
            try:
                hull = ConvexHull(cloud)
                ring = np.append(hull.vertices, hull.vertices[0])
                ax.plot(cloud[ring, 0], cloud[ring, 1], "k-", lw=1.2, label="convex hull")
            except QhullError:  # a degenerate cloud (a line): no hull to draw
                pass
            for i, mark in ((ix, "s"), (iy, "^")):
                for which, pick in (("max", np.argmax), ("min", np.argmin)):
                    values = [r.extremes.peak[i] if which == "max" else r.extremes.minimum[i] for r in done]
                    r = done[int(pick(values))]
                    j = int(np.argmax(r.loads[:, i]) if which == "max" else np.argmin(r.loads[:, i]))
                    ax.plot(r.loads[j, ix], r.loads[j, iy], mark, color="tab:red", ms=7)
                    ax.annotate(f"{plant.operator.quantities[i]} {which}\n{r.label}", (r.loads[j, ix], r.loads[j, iy]),
                                fontsize=6, xytext=(4, 4), textcoords="offset points")
        ax.plot(plant.trim_loads[ix], plant.trim_loads[iy], "k+", ms=10, label="trim")
        ax.set_xlabel(f"{pair[0]} [{UNITS[pair[0][0]]}]")
        ax.set_ylabel(f"{pair[1]} [{UNITS[pair[1][0]]}]")
        ax.set_title(f"{st.name} (y = {st.y_m:.1f} m)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6)
    return _finish(fig, path)


def tuned_curve(report, path=None):
    """The tuned-gust curve of the searched load (or the first load): its largest and
    smallest value against the gradient length H, the search's evaluations and its optimum."""
    tuned = report.tuned
    load = report.search["load"] if report.search else next(iter(tuned["loads"]))
    fig = _figure(figsize=(6.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    hs = tuned["gradient_lengths_m"]
    ax.plot(hs, tuned["loads"][load]["max"], "o-", color="tab:red", label="max over the run (grid)")
    ax.plot(hs, tuned["loads"][load]["min"], "o-", color="tab:blue", label="min over the run (grid)")
    if report.search:
        ev = np.array(report.search["evaluations"], float).reshape(-1, 2)
        ax.plot(ev[:, 0], ev[:, 1], "x", color="k", label=f"search evaluations ({report.search['sense']})")
        f = report.search["found"]
        ax.plot([f["gradient_length_m"]], [f["value"]], "*", ms=14, color="tab:orange",
                label=f"worst case: H = {f['gradient_length_m']:.3g} m")
    ax.axhline(report.plant.trim_loads[report.plant.operator.names.index(load)], color="k", ls="--", lw=0.8,
               label="trim (1 g)")
    ax.set_xscale("log")
    from matplotlib.ticker import NullFormatter

    ax.set_xticks(hs)
    ax.set_xticklabels([f"{h:.3g}" for h in hs])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("gradient length H [m]")
    ax.set_ylabel(f"{load}")
    ax.set_title(f"{report.model}: tuned 1-cos gusts, U = {tuned['U_ref_m_s']:g} (H/{tuned['H_ref_m']:g} m)^(1/6) m/s, "
                 f"{tuned['direction']}", fontsize=9)
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return _finish(fig, path)
