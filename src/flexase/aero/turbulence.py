"""Von Karman vertical turbulence in the time domain, from seeded white noise.

The one-sided von Karman spectrum of the vertical gust velocity, met at airspeed V
(frozen turbulence, Taylor), in circular frequency omega [rad/s]:

    Phi_w(omega) = sigma^2 tau / pi * (1 + 8/3 (a tau omega)^2) / (1 + (a tau omega)^2)^(11/6),

with ``tau = L / V`` [s], L the scale length [m], sigma the r.m.s. velocity [m/s] and
``a = 1.339``; ``int_0^inf Phi_w d omega = sigma^2``.

Rational approximation (the shaping filter)
-------------------------------------------
``Phi_w = |H(i omega)|^2 / pi`` for unit white noise with

    H(s) = sigma sqrt(tau) (1 + sqrt(8/3) a tau s) / (1 + a tau s)^2 * F(tau s),
    F(p) = prod_k (1 + p / z_k) / (1 + p / p_k),   k = 1..8,

where F approximates the fractional factor ``(1 + a p)^(1/6)``: eight real zero/pole
pairs (:data:`ZEROS`, :data:`POLES`, in units of 1/tau) fitted here by least squares on
the logarithm of the spectrum over ``1e-3 <= tau omega <= 5e3``.  A 10-state, strictly
proper filter with real poles.  Measured (:func:`fit_error`): the filter's spectrum is
within 0.11% of von Karman for ``tau omega <= 5000`` (:data:`FIT_BAND_TAU_OMEGA`) and
its variance is 0.9994 sigma^2 (above the band it falls as omega^-2 instead of
omega^-5/3).  The familiar third-order approximation (Campbell) is 1-2% off up to
``tau omega = 3`` but 11% at 30 and keeps only 0.962 sigma^2.

Generation
----------
The filter's state equation ``dx = A x dt + B dW`` is sampled exactly at the interval
dt (``x_{k+1} = e^{A dt} x_k + w_k``, ``w_k`` Gaussian of the covariance of the
integral over one interval, Van Loan), starting from the stationary distribution, so
the samples have the continuous process's covariance at the sample times: their
variance is the filter's whatever dt.  Their spectrum is the continuous one aliased;
below a tenth of the Nyquist frequency the aliases add at most about 2.5% where the
spectrum falls as omega^-5/3.  :attr:`VonKarmanTurbulence.band_rad_s` is the band the
samples claim: ``omega <= min(5000 / tau, 0.1 pi / dt)``.  Between samples the
velocity is interpolated linearly.  The samples depend on (sigma, L, V, dt, duration,
seed) only: numpy's ``default_rng(seed)``, the same numbers on every platform.

The velocity is vertical and uniform along the span (one-dimensional turbulence): the
intensity of the ``"uniform"`` gust shape (:mod:`flexase.aero.gust`), positive up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from flexase.errors import InputError

__all__ = ["FIT_BAND_TAU_OMEGA", "POLES", "SAMPLE_INTERVAL_S", "VON_KARMAN_A", "ZEROS", "VonKarmanTurbulence",
           "filter_psd", "filter_state_space", "fit_error", "sample_interval_s", "turbulence_of", "von_karman_psd"]

VON_KARMAN_A = 1.339
"""The von Karman constant a of the spectrum's break, ``1.339 = Gamma(1/3)/(sqrt(pi) Gamma(5/6))``."""
ZEROS = np.array([9.79056e-01, 2.62916e+00, 8.50525e+00, 2.81409e+01, 9.33317e+01, 3.09944e+02,
                  1.04064e+03, 3.92862e+03])
"""Zeros z_k of the fractional factor F, in units of 1/tau."""
POLES = np.array([1.11677e+00, 3.18277e+00, 1.03774e+01, 3.43633e+01, 1.13984e+02, 3.78745e+02,
                  1.27895e+03, 5.16744e+03])
"""Poles p_k of the fractional factor F, in units of 1/tau."""
FIT_BAND_TAU_OMEGA = 5000.0
"""Upper end of the band in ``tau omega`` where the filter matches von Karman (0.11%)."""
ALIAS_FRACTION = 0.1
"""Fraction of the Nyquist frequency below which the sampled spectrum is claimed."""
SAMPLE_INTERVAL_S = 0.01
"""Longest sample interval of a record run through a plant [s] (:func:`sample_interval_s`)."""


def sample_interval_s(step_s: float) -> float:
    """The sample interval [s] of a record run at integration step ``step_s`` [s]: the step,
    at most :data:`SAMPLE_INTERVAL_S`."""
    return min(float(step_s), SAMPLE_INTERVAL_S)


def _positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r}: expected a number") from None
    if not (math.isfinite(x) and x > 0.0):
        raise InputError(f"{name} = {value!r} out of range: must be > 0")
    return x


def von_karman_psd(omega_rad_s, sigma_m_s: float, scale_length_m: float, airspeed_m_s: float) -> np.ndarray:
    """One-sided von Karman vertical-gust spectrum ``Phi_w(omega)`` [(m/s)^2 / (rad/s)].

    Parameters
    ----------
    omega_rad_s : array_like
        Circular frequencies [rad/s], >= 0.
    sigma_m_s, scale_length_m, airspeed_m_s : float
        r.m.s. gust velocity [m/s] (>= 0), scale length L [m] and airspeed V [m/s] (> 0).

    Returns
    -------
    ndarray, shape of ``omega_rad_s``
    """
    tau = _positive("scale_length_m", scale_length_m) / _positive("airspeed_m_s", airspeed_m_s)
    x = VON_KARMAN_A * tau * np.asarray(omega_rad_s, float)
    return float(sigma_m_s) ** 2 * tau / math.pi * (1.0 + 8.0 / 3.0 * x ** 2) / (1.0 + x ** 2) ** (11.0 / 6.0)


def filter_state_space(sigma_m_s: float, scale_length_m: float, airspeed_m_s: float):
    """The shaping filter H(s) as (A (10, 10), B (10, 1), C (1, 10)) [1/s, -, m/s per sqrt(s)].

    Driven by unit white noise (``dW``) its output is the gust velocity [m/s] with the
    spectrum :func:`filter_psd`.  A is lower triangular: a cascade of first-order stages.

    Raises
    ------
    InputError
        A non-positive scale length or airspeed, a negative sigma.
    """
    sigma = float(sigma_m_s)
    if not (math.isfinite(sigma) and sigma >= 0.0):
        raise InputError(f"sigma_m_s = {sigma_m_s!r} out of range: must be >= 0")
    tau = _positive("scale_length_m", scale_length_m) / _positive("airspeed_m_s", airspeed_m_s)
    # stages, each a state: two lags 1/(1 + a tau s), then (1 + s/z)/(1 + s/p) eight times,
    # then the output numerator (1 + sqrt(8/3) a tau s) (a lead on the last lag's state)
    lag = 1.0 / (VON_KARMAN_A * tau)
    poles = np.concatenate([[lag, lag], POLES / tau])
    zeros = np.concatenate([[np.inf, np.inf], ZEROS / tau])
    n = len(poles)
    a = np.zeros((n, n))
    b = np.zeros((n, 1))
    # stage k: x_k' = -p_k x_k + p_k u_k, output y_k = (p_k / z_k) u_k + (1 - p_k / z_k) x_k
    # (= (1 + s/z)/(1 + s/p) u); u_0 = noise, u_{k+1} = y_k.  Track y_k = c_k x + d_k noise.
    c_in, d_in = np.zeros(n), 1.0
    for k in range(n):
        p, ratio = poles[k], poles[k] / zeros[k]
        a[k] += p * c_in
        a[k, k] -= p
        b[k, 0] += p * d_in
        c_out = ratio * c_in
        c_out[k] += 1.0 - ratio
        c_in, d_in = c_out, ratio * d_in
    # numerator lead (1 + sqrt(8/3) a tau s) applied to the output of the chain: y + T y'
    lead = math.sqrt(8.0 / 3.0) * VON_KARMAN_A * tau
    c = c_in + lead * (c_in @ a)
    if abs(d_in) > 0 or abs(lead * (c_in @ b)[0]) > 1e-12 * max(1.0, abs(c_in @ c_in)):
        raise AssertionError("shaping filter is not strictly proper")  # a bug, not bad input
    gain = sigma * math.sqrt(tau)
    return a, b, gain * c[None, :]


def filter_psd(omega_rad_s, sigma_m_s: float, scale_length_m: float, airspeed_m_s: float) -> np.ndarray:
    """One-sided spectrum of the shaping filter's output, ``|H(i omega)|^2 / pi``
    [(m/s)^2 / (rad/s)], for circular frequencies ``omega_rad_s`` [rad/s]."""
    tau = _positive("scale_length_m", scale_length_m) / _positive("airspeed_m_s", airspeed_m_s)
    s = 1j * tau * np.asarray(omega_rad_s, float)
    h = (1.0 + math.sqrt(8.0 / 3.0) * VON_KARMAN_A * s) / (1.0 + VON_KARMAN_A * s) ** 2
    for z, p in zip(ZEROS, POLES):
        h = h * (1.0 + s / z) / (1.0 + s / p)
    return float(sigma_m_s) ** 2 * tau * np.abs(h) ** 2 / math.pi


def fit_error(tau_omega=None) -> float:
    """Largest relative error of :func:`filter_psd` against :func:`von_karman_psd` over
    ``tau omega`` in ``tau_omega`` (default: 2000 points log-spaced on 1e-4..5000)."""
    x = np.logspace(-4, math.log10(FIT_BAND_TAU_OMEGA), 2000) if tau_omega is None else np.asarray(tau_omega)
    return float(np.max(np.abs(filter_psd(x, 1.0, 1.0, 1.0) / von_karman_psd(x, 1.0, 1.0, 1.0) - 1.0)))


def _discrete(a, b, dt):
    """(e^{A dt}, covariance of one interval's noise) by Van Loan's method."""
    from scipy.linalg import expm

    n = len(a)
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = b @ b.T
    m[n:, n:] = a.T
    e = expm(m * dt)
    ad = e[n:, n:].T
    q = ad @ e[:n, n:]
    return ad, 0.5 * (q + q.T)


def _sqrt_psd(q):
    """A factor L with L L^T = q for a symmetric positive semi-definite q."""
    w, v = np.linalg.eigh(q)
    return v * np.sqrt(np.clip(w, 0.0, None))


@dataclass(frozen=True)
class VonKarmanTurbulence:
    """Von Karman vertical turbulence of one seed, as a gust intensity of time.

    Attributes
    ----------
    sigma_m_s : float
        r.m.s. vertical gust velocity sigma [m/s], >= 0.
    scale_length_m : float
        Scale length L [m], > 0.
    airspeed_m_s : float
        Airspeed V [m/s], > 0 (``tau = L / V``).
    seed : int
        Seed of the white noise (>= 0).
    duration_s : float
        Length of the record [s], > 0: zero velocity after it.
    sample_interval_s : float
        Interval dt of the samples [s], > 0.
    start_s : float
        Time of the first sample [s]; zero velocity before.
    fade_in_s : float
        Length of a half-cosine fade-in from zero [s], >= 0 (0: the record starts at a
        stationary, non-zero velocity).

    Raises
    ------
    InputError
        A field out of range (named).
    """

    sigma_m_s: float
    scale_length_m: float
    airspeed_m_s: float
    seed: int = 0
    duration_s: float = 60.0
    sample_interval_s: float = 0.01
    start_s: float = 0.0
    fade_in_s: float = 0.0

    def __post_init__(self):
        sigma = float(self.sigma_m_s) if isinstance(self.sigma_m_s, (int, float)) else math.nan
        if not (math.isfinite(sigma) and sigma >= 0.0) or isinstance(self.sigma_m_s, bool):
            raise InputError(f"sigma_m_s = {self.sigma_m_s!r} out of range: must be >= 0")
        for name in ("scale_length_m", "airspeed_m_s", "duration_s", "sample_interval_s"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"seed = {self.seed!r}: expected an integer >= 0")
        if not (math.isfinite(float(self.fade_in_s)) and self.fade_in_s >= 0.0):
            raise InputError(f"fade_in_s = {self.fade_in_s!r} out of range: must be >= 0")
        if not math.isfinite(float(self.start_s)):
            raise InputError(f"start_s = {self.start_s!r}: must be a finite number")
        if self.duration_s / self.sample_interval_s > 5e7:
            raise InputError(f"duration_s / sample_interval_s = {self.duration_s / self.sample_interval_s:.3g} "
                             "samples: at most 5e7")
        object.__setattr__(self, "sigma_m_s", sigma)
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def tau_s(self) -> float:
        """``L / V`` [s]."""
        return self.scale_length_m / self.airspeed_m_s

    @property
    def band_rad_s(self) -> tuple[float, float]:
        """(0, upper) [rad/s]: the band where the samples' spectrum is von Karman's
        (filter fit 0.11%, aliasing below about 2.5%)."""
        return 0.0, min(FIT_BAND_TAU_OMEGA / self.tau_s, ALIAS_FRACTION * math.pi / self.sample_interval_s)

    @property
    def variance_m2_s2(self) -> float:
        """Stationary variance of the generated velocity [(m/s)^2] (0.9994 sigma^2)."""
        from scipy.linalg import solve_continuous_lyapunov

        a, b, c = filter_state_space(self.sigma_m_s, self.scale_length_m, self.airspeed_m_s)
        p = solve_continuous_lyapunov(a, -b @ b.T)
        return float((c @ p @ c.T)[0, 0])

    @cached_property
    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """(t (n,) [s], w (n,) [m/s]): the record's samples, fade-in applied."""
        from scipy.linalg import solve_continuous_lyapunov
        from scipy.signal import lfilter

        dt = self.sample_interval_s
        n = int(math.floor(self.duration_s / dt + 1e-9)) + 1
        a, b, c = filter_state_space(1.0, self.scale_length_m, self.airspeed_m_s)
        ad, qd = _discrete(a, b, dt)
        p = solve_continuous_lyapunov(a, -b @ b.T)
        rng = np.random.default_rng(self.seed)
        x0 = _sqrt_psd(p) @ rng.standard_normal(len(a))
        noise = rng.standard_normal((n - 1, len(a))) @ _sqrt_psd(qd).T  # (n-1, 10)
        # A lower triangular -> e^{A dt} too: solve the states in order, each a
        # first-order recursion x_i[k+1] = ad_ii x_i[k] + (sum_{j<i} ad_ij x_j[k] + w_i[k])
        x = np.zeros((n, len(a)))
        x[0] = x0
        for i in range(len(a)):
            drive = noise[:, i] + x[:-1, :i] @ ad[i, :i]
            x[1:, i] = lfilter([1.0], [1.0, -ad[i, i]], drive, zi=[ad[i, i] * x0[i]])[0]
        w = self.sigma_m_s * (x @ c[0])
        t = self.start_s + dt * np.arange(n)
        if self.fade_in_s > 0.0:
            ramp = np.clip((t - self.start_s) / self.fade_in_s, 0.0, 1.0)
            w = w * 0.5 * (1.0 - np.cos(np.pi * ramp))
        return t, w

    def intensity(self, t) -> np.ndarray:
        """Gust velocity [m/s] at times ``t`` [s] (same shape), interpolated linearly; zero
        outside the record."""
        ts, ws = self.samples
        return np.interp(np.asarray(t, float), ts, ws, left=0.0, right=0.0)

    def __call__(self, t: float) -> np.ndarray:
        """The intensities (1,) [m/s] at time ``t`` [s]: a ``gust(t)`` of
        :meth:`flexase.synthesis.closed_loop.ClosedLoop.simulate` (uniform shape)."""
        return np.array([float(self.intensity(t))])


def turbulence_of(gust, airspeed_m_s: float, step_s: float) -> "VonKarmanTurbulence | None":
    """The record of a ``von_karman`` :class:`flexase.params.Gust` met at ``airspeed_m_s``
    [m/s] and run at step ``step_s`` [s] (samples every :func:`sample_interval_s`; from
    ``gust.gust_start_s`` for ``gust.t_g_s``), or None for any other gust (or None).  The
    plant's gust building and a campaign's in-process route both make the record here, so
    a seed gives the same velocities on every route.

    Raises
    ------
    InputError
        An airspeed or step out of range.
    """
    if gust is None or gust.kind != "von_karman":
        return None
    return VonKarmanTurbulence(gust.sigma_m_s, gust.scale_length_m, airspeed_m_s, seed=gust.seed,
                               duration_s=gust.t_g_s, sample_interval_s=sample_interval_s(step_s),
                               start_s=gust.gust_start_s, fade_in_s=gust.fade_in_s)
