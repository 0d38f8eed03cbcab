"""Gust fields: fixed spatial shapes times scalar intensities (paper eqs. 30-32, 45).

A gust is ``v_g(r, t) = sum_i v_gi(r) w_gi(t)`` (eq. 30): ``v_gi`` is a
:class:`GustShape`, a function of global positions returning the global gust
velocity per unit intensity, and ``w_gi`` its intensity [m/s].  Global frame:
x forward (flight direction), y spanwise, z up (paper Sec. IV.D).  The gust
enters the aerodynamics only, as the relative velocity ``v - T^T v_g``
(eq. 31); that subtraction is done by the caller.

The DARPA gust of eq. 45 is

    v_g3 = -1/2 (1 - cos(2 pi t / t_g)) * 1/2 cos(pi (y - y0) / L_y) * u_g,

for ``0 < t < t_g`` and zero otherwise.  It is split here as
``darpa_intensity(t) * spanwise_cosine(y)``: the time factor carries ``u_g``
and the minus sign, the shape carries ``1/2 cos``.  Consequences worth
knowing:

* with ``u_g > 0`` the gust blows *down* (``v_g3 < 0``, z up), i.e. it reduces
  the angle of attack; pass a negative ``u_g`` for an up-gust;
* the peak gust velocity is ``u_g / 2`` (at ``y = y0``, ``t = t_g / 2``).

Two spanwise shapes are provided and named apart:

* :func:`spanwise_cosine` -- eq. 45's ``1/2 cos(pi (y - y0)/L_y)``: a half
  cosine wave, 1/2 at ``y0`` and zero at ``y0 +- L_y/2`` (for the flying wing
  with ``L_y = 72 m`` that is about the tips, span 73.2 m).  Evaluated
  literally, it turns slightly negative beyond ``|y - y0| = L_y/2``.
* :func:`spanwise_one_minus_cos` -- the "1-cos" shape
  ``1/2 (1 + cos(2 pi (y - y0)/L_y))`` = ``1 - 1/2(1 - cos(...))``: one full
  1-cos period of length ``L_y`` centred at ``y0``, peak 1 at ``y0``, zero
  with zero slope at ``y0 +- L_y/2`` and zero outside.  With ``L_y = 72 m``
  and ``y0`` at mid-span it spans the wing and vanishes at the tips, which is
  the sensible reading of "spanwise 1-cos" in the design notes.
* :func:`spanwise_uniform` -- 1 everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from flexase.errors import InputError
from flexase.params import GUST_SHAPE_CODES

DARPA_LY = 72.0
"""Spanwise characteristic length of the paper's DARPA gust [m] (eq. 45)."""


# ----------------------------------------------------------------------------
# time and space factors
# ----------------------------------------------------------------------------
def darpa_intensity(t, t_g: float, u_g: float):
    """Time factor of eq. 45, ``-1/2 (1 - cos(2 pi t/t_g)) u_g`` on ``0 < t < t_g``.

    Parameters
    ----------
    t : float or array_like
        Time since the gust onset [s].
    t_g : float
        Gust duration [s], > 0.
    u_g : float
        Gust strength [m/s].

    Returns
    -------
    ndarray, same shape as ``t`` [m/s]
        Zero outside ``0 < t < t_g``; minimum ``-u_g`` at ``t = t_g/2``;
        continuous with continuous slope.
    """
    if t_g <= 0:
        raise InputError("gust duration t_g must be positive")
    if isinstance(t, (float, int)) and not isinstance(t, bool):  # one time (every stage of a run): no arrays
        return np.array(-0.5 * (1.0 - math.cos(2 * math.pi * t / t_g)) * u_g if 0 < t < t_g else 0.0)
    t = np.asarray(t, float)
    inside = (t > 0) & (t < t_g)
    return np.where(inside, -0.5 * (1.0 - np.cos(2 * np.pi * t / t_g)) * u_g, 0.0)


def one_minus_cosine_intensity(t, gradient_length_m: float, airspeed_m_s: float, u_g: float):
    """Time factor of a discrete "1-cos" gust of gradient length ``H`` met at airspeed ``V``:
    ``-1/2 (1 - cos(pi V t / H)) u_g`` on ``0 < t < 2 H / V``.

    The gust field is uniform along the flight direction (no penetration delay along the
    chord or the sweep), so the gust is the time profile of eq. 45 with the duration
    ``t_g = 2 H / V`` of its full length ``2 H``; the sign follows :func:`darpa_intensity`
    (``u_g > 0`` blows down, the intensity peaks at ``-u_g`` at ``t = H / V``).

    Parameters
    ----------
    t : float or array_like
        Time since the gust onset [s].
    gradient_length_m : float
        Gradient length H [m] (distance to the peak), > 0.
    airspeed_m_s : float
        Flight speed V [m/s], > 0.
    u_g : float
        Gust strength [m/s].

    Returns
    -------
    ndarray, same shape as ``t`` [m/s]
    """
    if gradient_length_m <= 0 or airspeed_m_s <= 0:
        raise InputError("gradient length and airspeed must be positive")
    t = np.asarray(t, float)
    inside = (t > 0) & (t < 2.0 * gradient_length_m / airspeed_m_s)
    return np.where(inside, -0.5 * (1.0 - np.cos(np.pi * airspeed_m_s * t / gradient_length_m)) * u_g, 0.0)


def _vertical(s: np.ndarray) -> np.ndarray:
    out = np.zeros(s.shape + (3,))
    out[..., 2] = s
    return out


def spanwise_cosine(y, y0: float = 0.0, L_y: float = DARPA_LY) -> np.ndarray:
    """Eq. 45 spanwise factor ``1/2 cos(pi (y - y0)/L_y)`` as vertical vectors.

    Parameters
    ----------
    y : array_like (n,)
        Global spanwise coordinates [m].
    y0 : float
        Centre of the gust [m].
    L_y : float
        Characteristic length [m]; the shape is zero at ``y0 +- L_y/2``.

    Returns
    -------
    ndarray (n, 3)
        ``[0, 0, 1/2 cos(pi (y - y0)/L_y)]`` per unit intensity [-].
    """
    y = np.asarray(y, float)
    return _vertical(0.5 * np.cos(np.pi * (y - y0) / L_y))


def spanwise_one_minus_cos(y, y0: float = 0.0, L_y: float = DARPA_LY) -> np.ndarray:
    """"1-cos" spanwise shape ``1/2 (1 + cos(2 pi (y - y0)/L_y))``, zero outside.

    Parameters
    ----------
    y : array_like (n,)
        Global spanwise coordinates [m].
    y0 : float
        Centre (peak) of the shape [m].
    L_y : float
        Full length of the 1-cos wave [m]; nonzero on ``|y - y0| < L_y/2``.

    Returns
    -------
    ndarray (n, 3)
        Vertical vectors ``[0, 0, s(y)]``, ``s(y0) = 1`` [-].
    """
    y = np.asarray(y, float)
    u = (y - y0) / L_y
    s = np.where(np.abs(u) < 0.5, 0.5 * (1.0 + np.cos(2 * np.pi * u)), 0.0)
    return _vertical(s)


def spanwise_uniform(y) -> np.ndarray:
    """Uniform vertical shape ``[0, 0, 1]``, shape (n, 3) [-]."""
    return _vertical(np.ones(np.asarray(y, float).shape))


# ----------------------------------------------------------------------------
# shapes and gusts
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class GustShape:
    """A fixed spatial gust distribution ``v_gi(r)`` (eq. 30).

    Attributes
    ----------
    name : str
        Label (used in tables and FMU variable names).
    field : callable
        ``field(positions (n, 3) [m]) -> (n, 3)``: global gust velocity per
        unit intensity [-].
    spanwise : tuple or None
        ``(code, y0_m, L_y_m)`` when ``field`` is one of this module's vertical
        spanwise shapes (code: :data:`flexase.params.GUST_SHAPE_CODES`), so that a compiled
        right-hand side can evaluate it (:mod:`flexase.dynamics.kernels`); None
        for any other field (the compiled step then leaves gusts to numpy).
    """

    name: str
    field: Callable[[np.ndarray], np.ndarray]
    spanwise: tuple | None = None

    def __call__(self, positions) -> np.ndarray:
        """Evaluate at global positions (n, 3) [m]; returns (n, 3)."""
        positions = np.atleast_2d(np.asarray(positions, float))
        return np.asarray(self.field(positions), float)

    @classmethod
    def cosine(cls, y0: float = 0.0, L_y: float = DARPA_LY) -> "GustShape":
        """Eq. 45 shape (:func:`spanwise_cosine`) about ``y = y0``."""
        return cls("cosine", lambda r: spanwise_cosine(r[:, 1], y0, L_y),
                   (GUST_SHAPE_CODES["cosine"], float(y0), float(L_y)))

    @classmethod
    def one_minus_cos(cls, y0: float = 0.0, L_y: float = DARPA_LY) -> "GustShape":
        """Spanwise 1-cos shape (:func:`spanwise_one_minus_cos`)."""
        return cls("one_minus_cos", lambda r: spanwise_one_minus_cos(r[:, 1], y0, L_y),
                   (GUST_SHAPE_CODES["one_minus_cos"], float(y0), float(L_y)))

    @classmethod
    def uniform(cls) -> "GustShape":
        """Spanwise-uniform vertical shape."""
        return cls("uniform", lambda r: spanwise_uniform(r[:, 1]), (GUST_SHAPE_CODES["uniform"], 0.0, 1.0))


@dataclass(frozen=True)
class DarpaGust:
    """DARPA gust of eq. 45: ``darpa_intensity(t - gust_start_s) * shape(r)`` (the fields
    spelled as :class:`flexase.params.Gust`'s).

    Attributes
    ----------
    u_g_m_s : float
        Strength u_g [m/s] (``u_g > 0`` blows down, see the module notes).
    t_g_s : float
        Duration t_g [s].
    gust_start_s : float
        Onset time [s].
    shape : GustShape
        Spatial factor (default: eq. 45's cosine, ``y0 = 0``, ``L_y = 72 m``).
    """

    u_g_m_s: float
    t_g_s: float
    gust_start_s: float = 0.0
    shape: GustShape = field(default_factory=GustShape.cosine)

    def intensity(self, t) -> np.ndarray:
        """Scalar intensity ``w_g(t)`` [m/s], same shape as ``t``."""
        return darpa_intensity(np.asarray(t, float) - self.gust_start_s, self.t_g_s, self.u_g_m_s)

    def velocity(self, t: float, positions) -> np.ndarray:
        """Global gust velocity at time ``t`` [s] and positions (n, 3) [m] -> (n, 3)."""
        return float(self.intensity(t)) * self.shape(positions)
