"""The linear frequency-domain answer to continuous turbulence (the PSD method).

The closed loop linearised about the trim (:meth:`flexase.synthesis.closed_loop.ClosedLoop.
linearised`, input the uniform vertical gust intensity [m/s]) gives each monitored load's
frequency response ``H_y(i omega)`` [N or N m per m/s] (the loads are linear in q2, so the
load rows of :class:`~flexase.analyses.loads.stations.LoadOperator` on the linear states
are exact).  With the von Karman spectrum ``Phi_w`` (:mod:`flexase.aero.turbulence`):

* PSD of the load ``Phi_y(omega) = |H_y|^2 Phi_w(omega)`` (one-sided, per rad/s);
* ``A-bar = sigma_y / sigma_w = sqrt(int Phi_y d omega) / sigma_w`` (r.m.s. load per unit
  r.m.s. gust velocity);
* ``N0 = 1/(2 pi) sqrt(int omega^2 Phi_y d omega / int Phi_y d omega)`` [1/s], the rate of
  zero crossings with positive slope (Rice).

Two routes, checked against each other in the tests: :func:`spectral_loads` integrates
over frequency (a log grid, the loop's response by its eigen-decomposition), and
:func:`covariance_loads` solves a Lyapunov equation of the loop in series with the
turbulence shaping filter (the filter's spectrum is 0.11% of von Karman's in its band).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexase.errors import InputError

__all__ = ["SpectralLoads", "covariance_loads", "linear_load_system", "spectral_loads"]


@dataclass(frozen=True)
class SpectralLoads:
    """Per load: A-bar [N or N m per m/s] and N0 [1/s]; ``omega_rad_s`` (k,) and ``psd``
    (n_loads, k) the load PSDs per unit sigma^2 [(N or N m)^2 / (rad/s) per (m/s)^2]."""

    names: list
    a_bar: np.ndarray
    n0_hz: np.ndarray
    omega_rad_s: np.ndarray
    psd: np.ndarray

    def rms(self, sigma_m_s: float) -> np.ndarray:
        """Predicted r.m.s. loads (n_loads,) at gust intensity ``sigma_m_s`` [m/s]."""
        return self.a_bar * float(sigma_m_s)


def linear_load_system(plant):
    """(A, B (n, 1), C (n_loads, n)) of the linearised closed loop of ``plant``
    (:class:`~flexase.analyses.loads.runner.LoadsPlant`): states [plant, controller,
    servos], input the gust intensity [m/s], outputs the load deviations from the trim.

    A neutral mode the gust cannot excite (the heading of a free-flying aircraft: a zero
    eigenvalue) is removed: the state is restricted to the invariant subspace orthogonal
    to its left eigenvector, which holds every response to the gust.

    Raises
    ------
    InputError
        A growing or neutral mode that the gust excites (no stationary response).
    """
    from scipy.linalg import eig, null_space

    ss = plant.loop.linearised()
    a, b = np.asarray(ss.A), np.asarray(ss.B)[:, :1]
    c = plant.operator.linear_rows(len(a))
    for _ in range(len(a)):
        lam, left = eig(a, left=True, right=False)
        k = int(np.argmax(lam.real))
        if lam[k].real < -1e-8:
            return a, b, c
        w = left[:, k]
        excited = abs(w.conj() @ b[:, 0]) > 1e-8 * np.linalg.norm(w) * np.linalg.norm(b)
        if excited or abs(lam[k].imag) > 1e-8:
            raise InputError(f"the linearised closed loop has a mode at {lam[k]:.3g} 1/s that the gust excites: "
                             "no stationary turbulence response")
        u = null_space(w.real[None, :])
        a, b, c = u.T @ a @ u, u.T @ b, c @ u
    raise AssertionError("unreachable")


def spectral_loads(plant, scale_length_m: float, omega_rad_s=None, system=None) -> SpectralLoads:
    """A-bar, N0 and PSDs of the monitored loads by integration over frequency.

    Parameters
    ----------
    plant : LoadsPlant
    scale_length_m : float
        Von Karman scale length L [m].
    omega_rad_s : array_like, optional
        The frequency grid [rad/s], increasing; default 8000 points log-spaced from
        1e-4 / tau to 1e4 rad/s (and the last point's tail dropped: the load PSDs fall
        at least as omega^-11/3 there).
    system : (A, B, C), optional
        :func:`linear_load_system` of ``plant``, if already built.
    """
    from flexase.aero.turbulence import von_karman_psd

    a, b, c = linear_load_system(plant) if system is None else system
    v = plant.airspeed_m_s
    tau = scale_length_m / v
    omega = (np.geomspace(1e-4 / tau, 1e4, 8000) if omega_rad_s is None else np.asarray(omega_rad_s, float))
    lam, vec = np.linalg.eig(a)
    left = np.linalg.solve(vec, b)[:, 0]  # V^-1 B
    cv = c @ vec
    h = (cv * left) @ (1.0 / (1j * omega[None, :] - lam[:, None]))  # (n_loads, k)
    psd = np.abs(h) ** 2 * von_karman_psd(omega, 1.0, scale_length_m, v)
    var = np.trapezoid(psd, omega, axis=1)
    var_rate = np.trapezoid(psd * omega ** 2, omega, axis=1)
    a_bar = np.sqrt(var)
    n0 = np.sqrt(var_rate / np.where(var > 0, var, 1.0)) / (2 * math.pi)
    return SpectralLoads(list(plant.operator.names), a_bar, n0, omega, psd)


def covariance_loads(plant, scale_length_m: float, system=None) -> tuple[np.ndarray, np.ndarray]:
    """(A-bar (n_loads,), N0 (n_loads,) [1/s]) from the stationary covariance of the loop
    driven by the shaping filter (:func:`flexase.aero.turbulence.filter_state_space`,
    sigma = 1): ``A P + P A^T + B B^T = 0``, ``sigma_y^2 = C P C^T``, and the load rates
    ``C A`` (no direct feed of the gust into the loads)."""
    from scipy.linalg import solve_continuous_lyapunov

    from flexase.aero.turbulence import filter_state_space

    a, b, c = linear_load_system(plant) if system is None else system
    af, bf, cf = filter_state_space(1.0, scale_length_m, plant.airspeed_m_s)
    n, nf = len(a), len(af)
    big = np.block([[a, b @ cf], [np.zeros((nf, n)), af]])
    drive = np.vstack([np.zeros((n, 1)), bf])
    out = np.hstack([c, np.zeros((len(c), nf))])
    p = solve_continuous_lyapunov(big, -drive @ drive.T)
    var = np.einsum("ij,jk,ik->i", out, p, out)
    rate = out @ big
    var_rate = np.einsum("ij,jk,ik->i", rate, p, rate)
    var = np.clip(var, 0.0, None)
    return np.sqrt(var), np.sqrt(np.clip(var_rate, 0.0, None) / np.where(var > 0, var, 1.0)) / (2 * math.pi)
