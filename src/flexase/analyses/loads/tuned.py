"""Tuned discrete gusts: the 1-cos family over gradient lengths H, and the worst case.

The design gust velocity scales with the gradient length as in CS-25.341 / FAR 25.341,

    U(H) = U_ref (H / H_ref)^(1/6),

and a gust of gradient length H met at airspeed V is the 1-cos profile of duration
``2 H / V`` (:func:`flexase.aero.gust.one_minus_cosine_intensity`), spanwise uniform and
vertical: intensity ``w(t) = s U/2 (1 - cos(pi V (t - t0) / H))`` on ``t0 < t < t0 + 2H/V``,
``s = +1`` for an up-gust, ``-1`` for a down-gust.  "Tuning" a load over H means finding
the H that gives its largest value: :func:`worst_case_search` runs a bounded scalar search
(``scipy.optimize.minimize_scalar``, method ``"bounded"``) over [H_min, H_max] and sets it
beside the best of a grid of the same family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from flexase.errors import InputError

__all__ = ["OneMinusCosine", "TunedGustFamily", "worst_case_search"]

DIRECTIONS = {"up": 1.0, "down": -1.0}


@dataclass(frozen=True)
class OneMinusCosine:
    """One discrete gust as an intensity of time (picklable): ``w(t)`` [m/s], positive up.

    Attributes
    ----------
    gradient_length_m, u_m_s, airspeed_m_s, gust_start_s : float
        H [m], design velocity U [m/s] (signed: > 0 up), V [m/s], onset [s].
    """

    gradient_length_m: float
    u_m_s: float
    airspeed_m_s: float
    gust_start_s: float = 0.0

    @property
    def duration_s(self) -> float:
        """``2 H / V`` [s]."""
        return 2.0 * self.gradient_length_m / self.airspeed_m_s

    def __call__(self, t: float) -> float:
        from flexase.aero.gust import one_minus_cosine_intensity

        # one_minus_cosine_intensity blows down for u_g > 0: pass -U for an up-gust of U
        return float(one_minus_cosine_intensity(t - self.gust_start_s, self.gradient_length_m,
                                                self.airspeed_m_s, -self.u_m_s))


@dataclass(frozen=True)
class TunedGustFamily:
    """The family ``U(H) = U_ref (H / H_ref)^(1/6)`` on [H_min, H_max].

    Attributes
    ----------
    u_ref_m_s : float
        Reference velocity U_ref [m/s], > 0.
    h_ref_m : float
        Reference gradient length H_ref [m], > 0.
    h_min_m, h_max_m : float
        Range of H [m], 0 < H_min <= H_max.
    airspeed_m_s : float
        V [m/s], > 0.
    direction : {"up", "down"}
    gust_start_s : float
        Onset [s], >= 0.

    Raises
    ------
    InputError
        A field out of range (named).
    """

    u_ref_m_s: float
    h_ref_m: float
    h_min_m: float
    h_max_m: float
    airspeed_m_s: float
    direction: str = "up"
    gust_start_s: float = 0.0

    def __post_init__(self):
        for name in ("u_ref_m_s", "h_ref_m", "h_min_m", "h_max_m", "airspeed_m_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value)
                                                                                       and value > 0):
                raise InputError(f"{name} = {value!r} out of range: must be a number > 0")
        if self.h_min_m > self.h_max_m:
            raise InputError(f"h_min_m = {self.h_min_m:g} > h_max_m = {self.h_max_m:g}")
        if self.direction not in DIRECTIONS:
            raise InputError(f"direction = {self.direction!r}: one of {sorted(DIRECTIONS)}")
        if not (math.isfinite(self.gust_start_s) and self.gust_start_s >= 0):
            raise InputError(f"gust_start_s = {self.gust_start_s!r} out of range: must be >= 0")

    def velocity_m_s(self, gradient_length_m: float) -> float:
        """``U(H)`` [m/s] (unsigned)."""
        return self.u_ref_m_s * (gradient_length_m / self.h_ref_m) ** (1.0 / 6.0)

    def gust(self, gradient_length_m: float) -> OneMinusCosine:
        """The gust of gradient length H [m] (inside [H_min, H_max]).

        Raises
        ------
        InputError
            H outside the family's range.
        """
        h = float(gradient_length_m)
        if not (self.h_min_m * (1 - 1e-12) <= h <= self.h_max_m * (1 + 1e-12)):
            raise InputError(f"gradient_length_m = {h:g} outside [{self.h_min_m:g}, {self.h_max_m:g}] m")
        return OneMinusCosine(h, DIRECTIONS[self.direction] * self.velocity_m_s(h), self.airspeed_m_s,
                              self.gust_start_s)

    def grid(self, count: int) -> np.ndarray:
        """``count`` gradient lengths [m] spaced evenly in log H over [H_min, H_max]."""
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(f"count = {count!r}: expected an integer >= 1")
        if count == 1:
            return np.array([self.h_min_m])
        return np.geomspace(self.h_min_m, self.h_max_m, count)

    def end_s(self) -> float:
        """When the longest gust of the family ends [s]."""
        return self.gust_start_s + 2.0 * self.h_max_m / self.airspeed_m_s


@dataclass(frozen=True)
class SearchResult:
    """A worst-case search.

    Attributes
    ----------
    gradient_length_m : float
        The H found [m].
    value : float
        The load there [N, N m] (the objective's sign undone).
    evaluations : list of (float, float)
        Every (H, load) the search ran, in order.
    converged : bool
        The optimiser's success flag.
    """

    gradient_length_m: float
    value: float
    evaluations: list
    converged: bool


def worst_case_search(load_of_h: Callable[[float], float], h_min_m: float, h_max_m: float, *,
                      sense: str = "max", xatol_m: float | None = None, max_evaluations: int = 20) -> SearchResult:
    """The H in [H_min, H_max] that maximises (``sense="max"``) or minimises (``"min"``)
    ``load_of_h(H)``: ``scipy.optimize.minimize_scalar(method="bounded")`` (Brent's method
    on the bounded interval: a local optimum; compare with a grid).

    Parameters
    ----------
    load_of_h : callable
        H [m] -> load [N, N m] (NaN for a failed run: treated as no load).
    xatol_m : float, optional
        Absolute tolerance on H [m]; default 1% of H_min.
    max_evaluations : int
        Most evaluations of ``load_of_h``.

    Raises
    ------
    InputError
        A bad range or sense.
    """
    from scipy.optimize import minimize_scalar

    if sense not in ("max", "min"):
        raise InputError(f"sense = {sense!r}: one of 'max', 'min'")
    if not (0 < h_min_m < h_max_m):
        raise InputError(f"search range [{h_min_m}, {h_max_m}] m: need 0 < H_min < H_max")
    sign = -1.0 if sense == "max" else 1.0
    evaluations = []

    def objective(h):
        value = float(load_of_h(float(h)))
        evaluations.append((float(h), value))
        return sign * value if math.isfinite(value) else math.inf

    tol = 0.01 * h_min_m if xatol_m is None else float(xatol_m)
    result = minimize_scalar(objective, bounds=(h_min_m, h_max_m), method="bounded",
                             options={"xatol": tol, "maxiter": max_evaluations})
    best = min(evaluations, key=lambda e: sign * e[1] if math.isfinite(e[1]) else math.inf)
    return SearchResult(best[0], best[1], evaluations, bool(result.success))
