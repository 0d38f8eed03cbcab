"""The ``[search]`` of a campaign: the worst-case gradient length of a tuned 1-cos family.

At every payload and airspeed of the grid, a bounded scalar search
(:func:`flexase.analyses.loads.tuned.worst_case_search`, Brent's method on [H_min, H_max])
finds the H whose gust gives the largest (``sense = "max"``) or smallest (``"min"``) value
of the chosen monitored load.  Each evaluation is a case of the campaign engine, run on the
cluster like the grid's and recorded in ``results.csv`` with ``role = "search"`` (its
``case_id`` is that of the same case in a grid: a recorded one is read back, not run).  A
rerun replays the search from the recorded rows (the values round-trip exactly), so a
resumed search runs only the evaluations it had not finished.

The summary (:func:`run_searches`) sets each search's optimum beside the best of the grid
cases of the same family at the same point.
"""

from __future__ import annotations

import math
from typing import Callable

from flexase.analyses.campaign.case_data import CaseParameters
from flexase.analyses.campaign.spec import CampaignSpec

__all__ = ["NeedsRun", "run_searches", "search_case", "search_value"]


class NeedsRun(Exception):
    """A replayed search reached an evaluation that is not recorded (the cluster must run it)."""


def search_value(row: dict, load: str, sense: str) -> float:
    """The searched value of a results row: ``<load>_max`` or ``<load>_min`` (NaN unless the
    run completed or diverged with loads)."""
    value = row.get(f"{load}_{sense}", math.nan)
    return float(value) if value is not None else math.nan


def search_case(spec: CampaignSpec, payload: float, airspeed: float, h: float) -> CaseParameters:
    """The case of the searched family at a point and gradient length H [m]."""
    gust = spec.gusts[spec.search.gust]
    return CaseParameters(payload, airspeed, gust.kind, gust.shape, gust.tuned_u_g_m_s(h), gradient_length_m=h)


def run_searches(spec: CampaignSpec, evaluate: Callable[[CaseParameters], dict], grid_rows: dict) -> list:
    """Run (or replay) the search at every payload and airspeed of ``spec``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(case) -> row``: the recorded row of the case, or the row of running it
        (raises :class:`NeedsRun` when it may not run).
    grid_rows : dict
        ``case_id``-less lookup: (payload, airspeed, H) -> row of the grid cases of the
        searched family.

    Returns
    -------
    list of dict
        Per point: ``payload_kg``, ``airspeed_m_s``, ``load``, ``sense``, ``range_m``,
        ``found`` and ``grid_best`` (``gradient_length_m``, ``value`` [N, N m]; grid_best
        None without a completed grid case), ``evaluations`` ([H, value] in order),
        ``converged``, ``search_beats_grid``.
    """
    from flexase.analyses.loads.tuned import worst_case_search

    s = spec.search
    sign = 1.0 if s.sense == "max" else -1.0
    out = []
    for payload in spec.payloads_kg:
        for airspeed in spec.airspeeds_m_s:
            def load_of_h(h, payload=payload, airspeed=airspeed):
                return search_value(evaluate(search_case(spec, payload, airspeed, h)), s.load, s.sense)

            found = worst_case_search(load_of_h, s.h_min_m, s.h_max_m, sense=s.sense,
                                      max_evaluations=s.max_evaluations)
            grid = [(h, search_value(row, s.load, s.sense)) for (p, v, h), row in grid_rows.items()
                    if (p, v) == (payload, airspeed)]
            grid = [g for g in grid if math.isfinite(g[1])]
            best = max(grid, key=lambda g: sign * g[1]) if grid else None
            out.append({"payload_kg": payload, "airspeed_m_s": airspeed, "load": s.load, "sense": s.sense,
                        "range_m": [s.h_min_m, s.h_max_m],
                        "found": {"gradient_length_m": found.gradient_length_m, "value": found.value},
                        "grid_best": None if best is None else {"gradient_length_m": best[0], "value": best[1]},
                        "evaluations": [list(e) for e in found.evaluations], "converged": found.converged,
                        "search_beats_grid": None if best is None else bool(sign * found.value >= sign * best[1])})
    return out
