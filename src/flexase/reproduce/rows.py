"""One result row of ``flexase reproduce`` and its verdict against the paper."""

from __future__ import annotations

import math

from flexase.analyses.report import jsonable
from flexase.reproduce.paper import CAPTIONS, NO_NUMBER, PAPER, WHY, WHY_MISSING, PaperValue

__all__ = ["ROW_KEYS", "VERDICTS", "rejudged", "result_row", "verdict"]

VERDICTS = ("matches", "close", "off", "no paper number")
ROW_KEYS = ("id", "result", "figure_ref", "caption", "figure", "paper_value", "paper_where", "flexase_value",
            "unit", "tolerance", "verdict", "why")
"""The keys of every row of ``results.json``."""


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def verdict(paper: PaperValue, value) -> str:
    """``matches``, ``close`` or ``off``: ``value`` judged against ``paper``
    (:class:`flexase.reproduce.paper.PaperValue` says how); ``off`` for a missing value.

    Examples
    --------
    >>> from flexase.reproduce.paper import PaperValue
    >>> from flexase.reproduce.rows import verdict
    >>> verdict(PaperValue(139.0, "Table 2", "rel", 0.01), 139.46)
    'matches'
    >>> verdict(PaperValue(2.83e4, "Table 4", "factor", 2.0), 5271.0)
    'off'
    """
    kind, tol, ref = paper.kind, paper.tolerance, paper.value
    if kind == "equal":
        if value is None:
            return "off"
        if isinstance(ref, tuple):
            value = tuple(value)
            if value == ref:
                return "matches"
            agree = sum(a == b for a, b in zip(value, ref))
            return "close" if len(value) == len(ref) and agree >= 0.75 * len(ref) else "off"
        return "matches" if value == ref else "off"
    x = _number(value)
    if x is None:
        return "off"
    if kind == "factor":
        if x <= 0 or ref <= 0:
            return "off"
        ratio = max(x / ref, ref / x)
        return "matches" if ratio <= tol else "close" if ratio <= tol * tol else "off"
    if kind == "max":
        return "matches" if x <= ref else "close" if x <= 3 * ref else "off"
    if kind == "min":
        return "matches" if x >= ref else "close" if x >= ref / 3 else "off"
    error = abs(x - ref) / abs(ref) if kind == "rel" else abs(x - ref)
    return "matches" if error <= tol else "close" if error <= 3 * tol else "off"


def _tolerance_text(paper: PaperValue) -> str:
    return {"rel": f"{paper.tolerance:.0%} relative" if paper.tolerance else "exact",
            "abs": f"+-{paper.tolerance:g}",
            "factor": f"within a factor {paper.tolerance:g}",
            "max": "at most the paper's bound",
            "min": "at least the paper's value",
            "equal": "equal"}[paper.kind]


def result_row(row_id: str, result: str, figure_ref: str, value, unit: str = "", figure: str | None = None) -> dict:
    """The row of result ``row_id`` (a key of :data:`flexase.reproduce.paper.PAPER`) with
    flexase's ``value`` [``unit``], described as ``result``, belonging to the paper's
    ``figure_ref`` (a key of :data:`flexase.reproduce.paper.CAPTIONS`), and flexase's
    ``figure`` file (a PNG in the output folder, or None).

    Raises
    ------
    KeyError
        An unknown ``row_id`` or ``figure_ref`` (a bug in the caller).
    """
    paper = PAPER[row_id]
    value = jsonable(value)
    if paper == NO_NUMBER:
        given, where, tolerance, judged = NO_NUMBER, None, None, "no paper number"
    else:
        given = list(paper.value) if isinstance(paper.value, tuple) else paper.value
        where, tolerance, judged = paper.where, _tolerance_text(paper), verdict(paper, value)
    why = None
    if judged == "off":
        missing = max((k for k in WHY_MISSING if row_id.startswith(k)), key=len)
        why = WHY_MISSING[missing] if value is None else WHY.get(row_id, "Not known.")
    return {"id": row_id, "result": result, "figure_ref": figure_ref, "caption": CAPTIONS[figure_ref],
            "figure": figure, "paper_value": given, "paper_where": where, "flexase_value": value, "unit": unit,
            "tolerance": tolerance, "verdict": judged, "why": why}


def rejudged(row: dict) -> dict:
    """A stored row judged again against the current paper table (its flexase value kept)."""
    return result_row(row["id"], row["result"], row["figure_ref"], row["flexase_value"], row["unit"], row["figure"])
