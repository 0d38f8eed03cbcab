"""Monitored loads of one case: per load its peak and minimum with their times and the
station's other loads at those instants (correlated loads).

Loads are totals (the trim's 1-g load plus the increment), in the local frame of the
station node (:mod:`flexase.analyses.loads.stations`); the trim load is kept beside them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CaseLoads", "case_loads", "column_names", "flat_columns"]


@dataclass(frozen=True)
class CaseLoads:
    """The load extremes of one case.

    Attributes
    ----------
    names : list of str
        Load names (:attr:`LoadOperator.names`).
    station_of : list of str
        Each load's station.
    trim : ndarray (n_loads,)
        The trim (1 g) loads [N, N m].
    peak, t_peak_s, minimum, t_min_s : ndarray (n_loads,)
        Largest and smallest total load [N, N m] and their times [s] (the first instant
        if several).
    at_peak, at_min : ndarray (n_loads, n_loads)
        Row i: every load at the instant of load i's peak (minimum); only the columns of
        load i's station are correlated loads, the others are kept for completeness.
    """

    names: list
    station_of: list
    trim: np.ndarray
    peak: np.ndarray
    t_peak_s: np.ndarray
    minimum: np.ndarray
    t_min_s: np.ndarray
    at_peak: np.ndarray
    at_min: np.ndarray

    def extreme(self, load: str, which: str) -> float:
        """``which`` in {"max", "min", "abs"}: the peak, the minimum, or the larger
        magnitude of the increments from the trim (signed) [N, N m]."""
        i = self.names.index(load)
        if which == "max":
            return float(self.peak[i])
        if which == "min":
            return float(self.minimum[i])
        up, down = self.peak[i] - self.trim[i], self.minimum[i] - self.trim[i]
        return float(up if abs(up) >= abs(down) else down)

    def correlated(self, load: str, which: str = "max") -> dict:
        """The loads of ``load``'s station at its peak (``"max"``) or minimum (``"min"``)."""
        i = self.names.index(load)
        row = (self.at_peak if which == "max" else self.at_min)[i]
        return {n: float(row[j]) for j, n in enumerate(self.names) if self.station_of[j] == self.station_of[i]}


def case_loads(t: np.ndarray, loads: np.ndarray, names, station_of, trim: np.ndarray) -> CaseLoads:
    """The extremes of a load history.

    Parameters
    ----------
    t : ndarray (m,)
        Times [s], m >= 1.
    loads : ndarray (m, n_loads)
        Total loads [N, N m].
    names, station_of : list of str (n_loads,)
    trim : ndarray (n_loads,)

    Returns
    -------
    CaseLoads
    """
    t = np.asarray(t, float)
    loads = np.asarray(loads, float).reshape(len(t), len(names))
    hi, lo = np.argmax(loads, axis=0), np.argmin(loads, axis=0)
    cols = np.arange(len(names))
    return CaseLoads(list(names), list(station_of), np.asarray(trim, float), loads[hi, cols], t[hi],
                     loads[lo, cols], t[lo], loads[hi], loads[lo])


def flat_columns(result: CaseLoads) -> dict:
    """One row of the results table: per load ``<load>_max``, ``<load>_t_max_s``,
    ``<load>_min``, ``<load>_t_min_s``, ``<load>_trim`` and, per other load of its station,
    ``<load>_max__<other>`` and ``<load>_min__<other>`` (its value at the instant)."""
    row = {}
    for i, name in enumerate(result.names):
        row[f"{name}_max"] = float(result.peak[i])
        row[f"{name}_t_max_s"] = float(result.t_peak_s[i])
        row[f"{name}_min"] = float(result.minimum[i])
        row[f"{name}_t_min_s"] = float(result.t_min_s[i])
        row[f"{name}_trim"] = float(result.trim[i])
        for which in ("max", "min"):
            for other, value in result.correlated(name, which).items():
                if other != name:
                    row[f"{name}_{which}__{other}"] = value
    return row


def column_names(names, station_of) -> list:
    """The keys of :func:`flat_columns` for loads ``names`` at stations ``station_of``, in
    its order (a results table's header, before any case has run)."""
    out = []
    for name, station in zip(names, station_of):
        out += [f"{name}_max", f"{name}_t_max_s", f"{name}_min", f"{name}_t_min_s", f"{name}_trim"]
        others = [o for o, s in zip(names, station_of) if s == station and o != name]
        out += [f"{name}_{which}__{o}" for which in ("max", "min") for o in others]
    return out
