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

from flexase.dynamics.system import AeroelasticSystem
from flexase.solvers.linear import linearise
from flexase.structure import Structure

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
    ValueError
        On a model without aerodynamic surfaces, or a non-positive speed range.
    """
    if not structure.model.aero_surfaces:
        raise ValueError(f"{structure.model.path}: flutter needs an [[aero_surface]]")
    if not 0.0 < v_min < v_max:
        raise ValueError(f"flutter: need 0 < v_min < v_max, got {v_min}, {v_max}")
    density = structure.model.flight.air_density if air_density is None else float(air_density)
    if density <= 0.0:
        raise ValueError("flutter: the air density must be positive")
    modes = structure.intrinsic(n_modes)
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


def plot_vg(result: FlutterResult, path, max_frequency: float | None = None) -> None:
    """V-g / V-f plot: damping ratio and frequency of each branch vs airspeed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lam = result.branches
    zeta = -lam.real / np.abs(lam)
    freq = lam.imag
    keep = np.nanmin(freq, axis=0) < (max_frequency if max_frequency else np.inf)
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 7))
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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
