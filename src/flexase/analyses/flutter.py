"""Linear flutter by the p-method (paper Sec. IV.A).

At each airspeed the nonlinear system is linearised about its undeformed
equilibrium in the airstream (structural states zero, lag states steady) and
the eigenvalues are computed; flutter is the lowest airspeed at which an
oscillatory eigenvalue crosses into the right half-plane, refined by Brent's
method on the largest real part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from flexase import limits
from flexase.analyses.report import Report, detail
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError
from flexase.modal.basis import choose_n_modes, modal_basis
from flexase.model import as_model
from flexase.model import values as val
from flexase.solvers.linear import linearise
from flexase.structure import Structure, build_structure

__all__ = ["FlutterReport", "FlutterResult", "flutter", "flutter_sweep"]

NEUTRAL = 1e-8
"""Eigenvalues with Re <= NEUTRAL * |lambda| count as stable (modes that no
aerodynamic force reaches, e.g. in-plane bending without drag, sit at 0)."""


@dataclass(frozen=True)
class FlutterResult:
    """Result of :func:`flutter_sweep`.

    Attributes
    ----------
    speeds : ndarray (m,)
        Airspeeds of the sweep [m/s].
    branches : ndarray (m, k), complex
        Oscillatory eigenvalues (Im > 0) [1/s], tracked branch by branch.
    flutter_speed : float or None
        [m/s]; None if no crossing within the sweep.
    flutter_frequency : float or None
        Imaginary part of the critical eigenvalue at the flutter speed [rad/s].
    n_modes : int
    air_density : float
    """

    speeds: np.ndarray
    branches: np.ndarray
    flutter_speed: float | None
    flutter_frequency: float | None
    n_modes: int
    air_density: float


def _eigenvalues(structure, modes, speed, density):
    system = AeroelasticSystem(structure, modes, airspeed=speed, air_density=density, gravity=0.0)
    lam = linearise(system, system.initial_state(), rotations=False).eigenvalues()
    return lam[lam.imag > 1e-6 * np.abs(lam).max()]


def _growth(lam):
    if len(lam) == 0:
        return -np.inf
    return float(np.max(lam.real - NEUTRAL * np.abs(lam)))


def _track(previous, current, size):
    """Order ``current`` to follow ``previous`` (nearest eigenvalues)."""
    from scipy.optimize import linear_sum_assignment

    out = np.full(size, np.nan + 1j * np.nan)
    if previous is None:
        k = min(size, len(current))
        out[:k] = np.sort_complex(current)[:k][np.argsort(np.sort_complex(current)[:k].imag)]
        return out
    valid = np.flatnonzero(np.isfinite(previous))
    if len(valid) == 0 or len(current) == 0:
        return out
    cost = np.abs(previous[valid][:, None] - current[None, :])
    rows, cols = linear_sum_assignment(cost)
    out[valid[rows]] = current[cols]
    return out


def flutter_sweep(structure: Structure, n_modes: int, v_min: float, v_max: float, *,
                  n_points: int = 41, air_density: float | None = None) -> FlutterResult:
    """p-method sweep from ``v_min`` to ``v_max`` [m/s] with ``n_modes`` modes.

    Raises
    ------
    InputError
        On a model without aerodynamic surfaces, a non-positive speed range or air density.
    flexase.errors.ResourceError
        More ``n_points`` than :data:`flexase.limits.POINTS`.
    """
    if not structure.model.aero_surfaces:
        raise InputError(f"{structure.model.path}: flutter needs an [[aero_surface]]")
    if not 0.0 < v_min < v_max:
        raise InputError(f"flutter: need 0 < v_min < v_max, got {v_min}, {v_max}")
    limits.check_count(limits.POINTS, n_points, "a flutter sweep", "use fewer --points")
    density = structure.model.flight.air_density if air_density is None else float(air_density)
    if density <= 0.0:
        raise InputError("flutter: the air density must be positive")
    modes = modal_basis(structure, n_modes)
    speeds = np.linspace(v_min, v_max, n_points)
    eig = [_eigenvalues(structure, modes, v, density) for v in speeds]
    size = max(len(e) for e in eig)
    branches = np.empty((len(speeds), size), complex)
    prev = None
    for i, lam in enumerate(eig):
        branches[i] = _track(prev, lam, size)
        prev = branches[i]
    growth = np.array([_growth(lam) for lam in eig])
    speed = freq = None
    crossing = np.flatnonzero((growth[:-1] <= 0.0) & (growth[1:] > 0.0))
    if len(crossing):
        i = int(crossing[0])

        def g(v):
            return _growth(_eigenvalues(structure, modes, v, density))

        speed = float(optimize.brentq(g, speeds[i], speeds[i + 1], xtol=1e-4))
        above = eig[i + 1]
        critical = above[np.argmax(above.real - NEUTRAL * np.abs(above))]
        lam = _eigenvalues(structure, modes, speed, density)
        freq = float(lam[np.argmin(np.abs(lam - critical))].imag)
    return FlutterResult(speeds, branches, speed, freq, n_modes, density)


@dataclass
class FlutterReport(Report):
    """p-method flutter of a model (:func:`flutter`).

    Attributes
    ----------
    model : str
    flutter_speed_m_s, flutter_frequency_rad_s : float or None
        None if no eigenvalue crosses into the right half-plane within the sweep.
    n_modes : int
    air_density_kg_m3 : float
    v_min_m_s, v_max_m_s : float
        The swept airspeed range.
    sweep : FlutterResult
        Eigenvalue branches over the sweep (not a JSON key; :func:`flexase.io.plots.plot_vg`).
    """

    model: str
    flutter_speed_m_s: float | None
    flutter_frequency_rad_s: float | None
    n_modes: int
    air_density_kg_m3: float
    v_min_m_s: float
    v_max_m_s: float
    sweep: FlutterResult = detail()


def flutter(model, *, v_min: float = 50.0, v_max: float = 250.0, n_modes: int | None = None,
            points: int = 41, air_density: float | None = None) -> FlutterReport:
    """p-method flutter sweep of a model file (:func:`flutter_sweep`) from ``v_min`` to
    ``v_max`` [m/s] at ``points`` airspeeds, on the policy's ``flutter`` basis unless
    ``n_modes`` is given; ``air_density`` [kg/m^3] overrides the model's.

    Raises
    ------
    InputError
        Not ``0 < v_min < v_max``, no ``points``, a non-positive ``air_density``,
        ``n_modes`` out of range, a model without aerodynamic surfaces.
    flexase.errors.ResourceError
        More ``points`` than :data:`flexase.limits.POINTS`.

    Examples
    --------
    >>> import flexase
    >>> report = flexase.flutter("models/goland.toml", n_modes=8, v_min=100.0, v_max=180.0, points=17)
    >>> round(report.flutter_speed_m_s, 1), round(report.flutter_frequency_rad_s, 1)
    (139.5, 69.7)
    """
    v_min = val.argument(v_min, "v_min", val.number)
    v_max = val.argument(v_max, "v_max", val.number)
    if not 0.0 < v_min < v_max:
        raise InputError(f"need 0 < v_min < v_max, got {v_min}, {v_max}")
    points = val.argument(points, "points", val.integer, minimum=1)
    air_density = val.argument(air_density, "air_density", val.number, minimum=0.0, exclusive=True, optional=True)
    val.argument(n_modes, "n_modes", val.integer, minimum=1, optional=True)
    limits.check_count(limits.POINTS, points, "a flutter sweep", "use fewer --points")
    loaded = as_model(model)
    structure = build_structure(loaded)
    n = choose_n_modes(structure, n_modes, "flutter")
    sweep = flutter_sweep(structure, n, v_min, v_max, n_points=points, air_density=air_density)
    return FlutterReport(model=loaded.name, flutter_speed_m_s=sweep.flutter_speed,
                         flutter_frequency_rad_s=sweep.flutter_frequency, n_modes=sweep.n_modes,
                         air_density_kg_m3=sweep.air_density, v_min_m_s=v_min, v_max_m_s=v_max, sweep=sweep)
