"""Two-dimensional unsteady strip aerodynamics in the local section frame (paper Sec.
II.B, eqs. 6-19): Theodorsen's circulatory lift with R. T. Jones' two-lag rational
approximation, no apparent mass, vectorised over strips (leading batch dimensions
``...`` wherever an ``x1`` array is taken).

``x1 = [v1, v2, v3, w1, w2, w3]`` is the section's velocity and angular velocity
relative to the air in the local frame [m/s, rad/s]: ``b1`` spanwise (starboard),
``b2`` forward along the zero-lift line, ``b3`` up; steady flight is ``v2 = V cos(alpha)``,
``v3 = -V sin(alpha)``.  The loads per unit span at the structural axis are
``f_a = [0, F2, F3, M1, 0, 0]`` [N/m, N m/m].  ``a`` is the structural axis' distance aft
of the aerodynamic centre over the semi-chord ``b`` (the paper's ``a``).  The model,
eq. 16, and its bilinear coefficient tensors ``A1_tensor``/``A3_tensor``
(``A(x)_{im} = T_{imk} x_k``) are derived in docs/method.md ("Strip aerodynamics"),
with the paper's missing ``C_La/2`` in ``A2`` restored.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexase.errors import InputError
from scipy.special import hankel2

JONES_A: tuple[float, float] = (0.165, 0.335)
"""R. T. Jones two-lag RFA numerator coefficients A_j [-] (sum = 1/2)."""
JONES_B: tuple[float, float] = (0.0455, 0.3)
"""R. T. Jones two-lag RFA poles b_j [-], in reduced frequency k = omega b / V."""

# component indices in x1 / f_a
_V2, _V3, _W1 = 1, 2, 3
_F2, _F3, _M1 = 1, 2, 3


# ----------------------------------------------------------------------------
# Theodorsen's function
# ----------------------------------------------------------------------------
def theodorsen(k):
    """Exact Theodorsen lift-deficiency function C(k).

    Parameters
    ----------
    k : float or array_like
        Reduced frequency ``k = omega b / V`` [-], ``k >= 0``.

    Returns
    -------
    complex ndarray, same shape as ``k``
        ``C(k) = H1(k) / (H1(k) + i H0(k))`` with Hankel functions of the
        second kind; ``C(0) = 1``.
    """
    k = np.asarray(k, float)
    out = np.ones(k.shape, complex)
    pos = k > 0
    h1 = hankel2(1, k[pos])
    h0 = hankel2(0, k[pos])
    out[pos] = h1 / (h1 + 1j * h0)
    return out


def theodorsen_rfa(k, A=JONES_A, B=JONES_B):
    """Rational-function approximation of C(k), paper eq. 8.

    ``C(ik) = 1 - sum_j A_j ik / (ik + b_j)``.

    Parameters
    ----------
    k : float or array_like
        Reduced frequency [-].
    A, B : sequence of float, shape (n_lag,)
        Coefficients ``A_j`` and poles ``b_j`` (default R. T. Jones).

    Returns
    -------
    complex ndarray, same shape as ``k``
    """
    ik = 1j * np.asarray(k, float)[..., None]
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    return 1.0 - np.sum(A * ik / (ik + B), axis=-1)


# ----------------------------------------------------------------------------
# Strip data
# ----------------------------------------------------------------------------
@dataclass(eq=False)
class StripSet:
    """Aerodynamic strips (one per aerodynamic station), arrays of shape (n,).

    Scalars given for any per-strip field are broadcast to (n,), with ``n``
    taken from ``b``.

    Attributes
    ----------
    b : ndarray (n,)
        Semi-chord [m].
    a : ndarray (n,)
        Structural axis aft of the aerodynamic centre, over ``b`` [-].
    cl_alpha : ndarray (n,)
        Lift-curve slope [1/rad].
    cd0 : ndarray (n,)
        Drag coefficient [-].
    cm0 : ndarray (n,)
        Moment coefficient about the a.c., nose up, on ``(2b)^2`` [-].
    cl_delta, cm_delta : ndarray (n,)
        Control-surface lift and a.c.-moment derivatives [1/rad]; zero on
        strips without a control surface.
    width : ndarray (n,)
        Spanwise quadrature weight of the strip [m] (``int ds ~ sum width``).
    rho : float
        Air density [kg/m^3].
    cl0 : ndarray (n,)
        Lift coefficient at zero angle [-]; zero when ``b2`` lies along the
        zero-lift line, as the paper requires (Sec. II.C).
    lag_A, lag_b : tuple of float, shape (n_lag,)
        RFA coefficients (default R. T. Jones).
    """

    b: np.ndarray
    a: np.ndarray
    cl_alpha: np.ndarray
    cd0: np.ndarray
    cm0: np.ndarray
    cl_delta: np.ndarray
    cm_delta: np.ndarray
    width: np.ndarray
    rho: float
    cl0: np.ndarray = 0.0
    lag_A: tuple = field(default=JONES_A)
    lag_b: tuple = field(default=JONES_B)

    def __post_init__(self):
        b = np.atleast_1d(np.asarray(self.b, float))
        if b.ndim != 1:
            raise InputError(f"StripSet.b must be 1-D, got shape {b.shape}")
        if np.any(b <= 0):
            raise InputError("StripSet.b (semi-chord) must be positive")
        n = b.size
        self.b = b
        for name in ("a", "cl_alpha", "cd0", "cm0", "cl_delta", "cm_delta",
                     "width", "cl0"):
            val = np.asarray(getattr(self, name), float)
            try:
                val = np.broadcast_to(val, (n,)).copy()
            except ValueError:
                raise InputError(
                    f"StripSet.{name} has shape {val.shape}, expected ({n},)"
                ) from None
            setattr(self, name, val)
        self.rho = float(self.rho)
        self.lag_A = tuple(float(x) for x in self.lag_A)
        self.lag_b = tuple(float(x) for x in self.lag_b)
        if len(self.lag_A) != len(self.lag_b):
            raise InputError("lag_A and lag_b must have the same length")
        if any(x <= 0 for x in self.lag_b):
            raise InputError("lag_b (RFA poles) must be positive")

    @property
    def n(self) -> int:
        """Number of strips."""
        return self.b.size

    @property
    def n_lag(self) -> int:
        """Number of aerodynamic lag states per strip."""
        return len(self.lag_A)


def lag_weights(strips: StripSet) -> np.ndarray:
    """Weights ``2 A_j b_j`` of the lag states in the load, shape (n_lag,)."""
    return 2.0 * np.asarray(strips.lag_A) * np.asarray(strips.lag_b)


# ----------------------------------------------------------------------------
# Operators of eqs. 16-19
# ----------------------------------------------------------------------------
def kappa(strips: StripSet) -> np.ndarray:
    """Lag-state input vector of eq. 16b, ``[0, 0, -1/b, 1-a, 0, 0]``.

    Returns
    -------
    ndarray (n, 6)
        Units [1/m] on v3 and [-] on w1, so ``kappa . x1`` is in [rad/s].
    """
    k = np.zeros((strips.n, 6))
    k[:, _V3] = -1.0 / strips.b
    k[:, _W1] = 1.0 - strips.a
    return k


def A1_tensor(strips: StripSet) -> np.ndarray:
    """Coefficients of the instantaneous operator A1 of eq. 17.

    Returns
    -------
    ndarray (n, 6, 6, 6)
        ``T`` with ``A1(x)_{im} = sum_k T_{imk} x_k`` (i: load row, m: column
        multiplying x1, k: component of the argument of A1).
    """
    b, a = strips.b, strips.a
    h = 0.5 * strips.cl_alpha
    cd0, cl0, cm0 = strips.cd0, strips.cl0, strips.cm0
    T = np.zeros((strips.n, 6, 6, 6))
    # row F2
    T[:, _F2, _V2, _V2] = -cd0
    T[:, _F2, _V3, _V3] = h
    T[:, _F2, _V3, _V2] = -cl0
    T[:, _F2, _W1, _V3] = -b * (1 - a) * h
    # row F3
    T[:, _F3, _V2, _V2] = cl0
    T[:, _F3, _V2, _V3] = -(h + cd0)
    T[:, _F3, _W1, _V2] = b * (1 - a) * h
    # row M1
    T[:, _M1, _V2, _V2] = b * (2 * cm0 + a * cl0)
    T[:, _M1, _V2, _V3] = -a * b * h
    T[:, _M1, _W1, _V2] = b**2 * (a - a**2 - 0.5) * h
    return T


def A3_tensor(strips: StripSet) -> np.ndarray:
    """Coefficients of the control operator A3 of eq. 19, shape (n, 6, 6, 6).

    Same index convention as :func:`A1_tensor`; multiplies ``delta`` [rad].
    """
    b, a = strips.b, strips.a
    cld, cmd = strips.cl_delta, strips.cm_delta
    S = np.zeros((strips.n, 6, 6, 6))
    S[:, _F2, _V3, _V2] = -cld
    S[:, _F3, _V2, _V2] = cld
    S[:, _M1, _V2, _V2] = a * b * cld + 2 * b * cmd
    return S


def _apply(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A(x)_{...,n,i,m} = T_{n,i,m,k} x_{...,n,k}``."""
    return np.einsum("nimk,...nk->...nim", T, np.asarray(x, float))


def A1_matrix(x1, strips: StripSet) -> np.ndarray:
    """Instantaneous operator A1(x1) of eq. 17.

    Parameters
    ----------
    x1 : array_like (..., n, 6)
        Argument of the operator (velocities [m/s, rad/s] or a mode shape).

    Returns
    -------
    ndarray (..., n, 6, 6)
        ``f_inst = rho b A1(x1) x1`` [N/m, N m/m]; A1 entries in [m/s] (force
        rows) and [m^2/s] (moment row).
    """
    return _apply(A1_tensor(strips), x1)


def A2_matrix(strips: StripSet) -> np.ndarray:
    """Lag operator A2 of eq. 18, *including* the factor ``C_La/2``.

    Returns
    -------
    ndarray (n, 6, 6)
        Rows F2: ``-C_La/2`` on v3; F3: ``+C_La/2`` on v2; M1: ``a b C_La/2``
        on v2.  The paper prints A2 without ``C_La/2``; see the module notes.
    """
    h = 0.5 * strips.cl_alpha
    A2 = np.zeros((strips.n, 6, 6))
    A2[:, _F2, _V3] = -h
    A2[:, _F3, _V2] = h
    A2[:, _M1, _V2] = strips.a * strips.b * h
    return A2


def A3_matrix(x1, strips: StripSet) -> np.ndarray:
    """Control operator A3(x1) of eq. 19, shape (..., n, 6, 6)."""
    return _apply(A3_tensor(strips), x1)


# ----------------------------------------------------------------------------
# Loads
# ----------------------------------------------------------------------------
def _rho_b(strips):
    return strips.rho * strips.b[:, None]


def bilinear_quasi_steady(xa, xb, strips: StripSet) -> np.ndarray:
    """Instantaneous bilinear form ``rho b A1(xa) xb``, shape (..., n, 6).

    ``bilinear_quasi_steady(x1, x1)`` is the instantaneous part of ``f_a``;
    with mode shapes it gives the integrand of H1 (eq. 25a).
    """
    return _rho_b(strips) * np.einsum("...nim,...nm->...ni", A1_matrix(xa, strips),
                                      np.asarray(xb, float))


def bilinear_control(xa, xb, strips: StripSet) -> np.ndarray:
    """Control bilinear form ``rho b A3(xa) xb`` per unit ``delta``, (..., n, 6)."""
    return _rho_b(strips) * np.einsum("...nim,...nm->...ni", A3_matrix(xa, strips),
                                      np.asarray(xb, float))


def lag_gain(lam, strips: StripSet) -> np.ndarray:
    """``sum_j 2 A_j b_j lam_j``, shape (..., n) [rad], from lam (..., n, n_lag)."""
    return np.asarray(lam, float) @ lag_weights(strips)


def lag_load(x1, lam, V_inf: float, strips: StripSet) -> np.ndarray:
    """Unsteady (lag) part ``rho b V_inf A2 x1 sum_j 2 A_j b_j lam_j``, (..., n, 6)."""
    A2x = np.einsum("nim,...nm->...ni", A2_matrix(strips), np.asarray(x1, float))
    return _rho_b(strips) * V_inf * A2x * lag_gain(lam, strips)[..., None]


def loads(x1, lam, delta, V_inf: float, strips: StripSet) -> np.ndarray:
    """Aerodynamic loads per unit span, eq. 16a (matrix route).

    Parameters
    ----------
    x1 : array_like (n, 6)
        Section velocity relative to the air, local frame [m/s, rad/s].
    lam : array_like (n, n_lag)
        Aerodynamic lag states of eq. 16b [rad].
    delta : array_like (n,)
        Control-surface deflection on each strip [rad].
    V_inf : float
        Reference airspeed [m/s].
    strips : StripSet

    Returns
    -------
    ndarray (n, 6)
        ``[0, F2, F3, M1, 0, 0]`` [N/m, N/m, N/m, N m/m].
    """
    x1 = np.asarray(x1, float)
    delta = np.asarray(delta, float)
    return (bilinear_quasi_steady(x1, x1, strips)
            + lag_load(x1, lam, V_inf, strips)
            + bilinear_control(x1, x1, strips) * delta[..., None])


def loads_eq12_14(x1, lam, delta, V_inf: float, strips: StripSet,
                  airspeed=None) -> np.ndarray:
    """Aerodynamic loads assembled literally from eqs. 12-14 (physical route).

    Lift, drag and a.c. moment (eq. 12) from the a.c. velocities (eq. 13b,
    ``V3 = v3 + a b w1``), rotated to the structural axis frame (eq. 14).

    Parameters
    ----------
    x1, lam, delta, V_inf, strips
        As in :func:`loads`.
    airspeed : None, float or array_like (n,)
        Speed ``U`` used for the dynamic pressure in eq. 12 and the
        denominators of eq. 14.  ``None`` (default) uses the local ``v2``
        (eq. 13a), which reproduces eq. 16 exactly; passing ``V_inf`` is the
        literal reading of eqs. 12/14 and agrees with eq. 16 when
        ``v2 = V_inf``.  The lag term always uses ``V_inf``.

    Returns
    -------
    ndarray (n, 6)
    """
    x1 = np.asarray(x1, float)
    delta = np.asarray(delta, float)
    s = strips
    v2, v3, w1 = x1[..., _V2], x1[..., _V3], x1[..., _W1]
    U = v2 if airspeed is None else np.asarray(airspeed, float)
    V3 = v3 + s.a * s.b * w1
    lag = lag_gain(lam, s)
    half = 0.5 * s.rho
    L = half * U * 2 * s.b * (s.cl_alpha * (0.5 * (-V3 + s.b * w1) + 0.5 * V_inf * lag)
                              + U * (s.cl0 + s.cl_delta * delta))
    D = half * U**2 * 2 * s.b * s.cd0
    M_ac = (-half * U * 2 * s.b * 2 * s.b * s.cl_alpha * s.b / 8 * w1
            + half * U**2 * 2 * s.b * 2 * s.b * (s.cm0 + s.cm_delta * delta))
    f = np.zeros(np.broadcast_shapes(x1.shape, lag.shape + (6,)))
    f[..., _F2] = -(v3 * L + v2 * D) / U
    f[..., _F3] = (v2 * L - v3 * D) / U
    f[..., _M1] = M_ac + s.a * s.b * L
    return f


# ----------------------------------------------------------------------------
# Lag states
# ----------------------------------------------------------------------------
def lag_rates(x1, lam, V_inf: float, strips: StripSet) -> np.ndarray:
    """Lag-state rates, eq. 16b: ``kappa^T x1 - (b_j V_inf / b) lam_j``.

    Parameters
    ----------
    x1 : array_like (..., n, 6)
    lam : array_like (..., n, n_lag) [rad]
    V_inf : float [m/s]

    Returns
    -------
    ndarray (..., n, n_lag) [rad/s]
    """
    kx = np.einsum("nk,...nk->...n", kappa(strips), np.asarray(x1, float))
    return kx[..., None] - lag_poles(V_inf, strips) * np.asarray(lam, float)


def lag_poles(V_inf: float, strips: StripSet) -> np.ndarray:
    """Lag decay rates ``b_j V_inf / b``, shape (n, n_lag) [1/s]."""
    return np.asarray(strips.lag_b)[None, :] * V_inf / strips.b[:, None]


def lag_steady(x1, V_inf: float, strips: StripSet) -> np.ndarray:
    """Lag states at which eq. 16b is stationary for constant x1, (..., n, n_lag)."""
    kx = np.einsum("nk,...nk->...n", kappa(strips), np.asarray(x1, float))
    return kx[..., None] / lag_poles(V_inf, strips)


# ----------------------------------------------------------------------------
# Exact partial derivatives
# ----------------------------------------------------------------------------
def loads_jacobians(x1, lam, delta, V_inf: float, strips: StripSet):
    """Analytic partial derivatives of :func:`loads`.

    Parameters
    ----------
    x1 (n, 6), lam (n, n_lag), delta (n,), V_inf, strips
        As in :func:`loads`.

    Returns
    -------
    df_dx1 : ndarray (n, 6, 6)
        ``d f_i / d x1_k`` [kg/m^2 ...]: ``rho b (A(x) + A'(x))`` with
        ``A'(x)_{ik} = T_{imk} x_m``.
    df_dlam : ndarray (n, 6, n_lag)
        ``rho b V_inf (A2 x1) 2 A_j b_j``.
    df_ddelta : ndarray (n, 6)
        ``rho b A3(x1) x1`` [N/m/rad].
    """
    x1 = np.asarray(x1, float)
    delta = np.asarray(delta, float)
    rb = strips.rho * strips.b[:, None, None]
    T1 = A1_tensor(strips)
    T3 = A3_tensor(strips)
    lag = lag_gain(lam, strips)
    A2 = A2_matrix(strips)

    def both(T):
        return np.einsum("nimk,nk->nim", T, x1) + np.einsum("nimk,nm->nik", T, x1)

    df_dx = rb * (both(T1) + V_inf * A2 * lag[:, None, None]
                  + both(T3) * delta[:, None, None])
    A2x = np.einsum("nim,nm->ni", A2, x1)
    df_dlam = rb * V_inf * A2x[:, :, None] * lag_weights(strips)[None, None, :]
    df_ddelta = bilinear_control(x1, x1, strips)
    return df_dx, df_dlam, df_ddelta


def lag_rate_jacobians(V_inf: float, strips: StripSet):
    """Partial derivatives of :func:`lag_rates` (constant).

    Returns
    -------
    dlamdot_dx1 : ndarray (n, n_lag, 6)
        ``kappa`` repeated for every lag.
    dlamdot_dlam : ndarray (n, n_lag)
        Diagonal entries ``-b_j V_inf / b`` [1/s] (the Jacobian block is
        diagonal per strip).
    """
    k = kappa(strips)
    return (np.repeat(k[:, None, :], strips.n_lag, axis=1),
            -lag_poles(V_inf, strips))
