"""Compiled TR-BDF2 step of the aeroelastic system (optional numba accelerator).

A fixed step of :func:`flexase.dynamics.integrate.integrate` (its ``fast_step``)
for the common case of a plant: right-hand side by
:func:`flexase.dynamics.kernels.rhs_kernel` (no gust acting during the step,
no servo states), iteration matrix solved by the condensed solver
(:class:`flexase.dynamics.iteration_matrix.CondensedSolver`).  It takes the same
stages, the same simplified Newton iterations with the same convergence and
divergence tests and the same solves, in the same floating-point operations,
as ``integrate``'s Python step; only the BLAS library doing the matrix-vector
products differs (scipy's here, numpy's there), so the two agree to rounding
and take the same iterations (tests/test_step_kernel.py).  What it saves is
the Python work around each right-hand side and solve, most of a step of a
small modal basis.

Any failure (non-finite value, Newton iteration diverging or too slow) makes it
decline: ``integrate`` then takes the step itself and reports the failure
with its message.  Without numba (or with ``FLEXASE_NUMBA=0``)
:func:`flexase.dynamics.compiled.fast_step` returns None and ``integrate`` does
every step.  The kernels here are compiled from the copy that
:mod:`flexase.dynamics.kernel_cache` loads (hence the relative imports).
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .kernels import jit
from .trbdf2 import GAMMA, STAGE, W0, W1

OK = 0
"""Status of a completed step; anything else: declined."""
_NON_FINITE, _DIVERGING, _TOO_SLOW, _NOT_CONVERGED = 1, 2, 3, 4


@jit()
def _all_finite(v):
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


@jit()
def condensed_solve(r, start, stop, inv_d, rows, m_kd, schur_inverse, sparse, values, gather, m_dk, cols):
    """The condensed solve of :class:`CondensedSolver` (its ``__call__``), same operations."""
    n = r.shape[0]
    nd = stop - start
    y = r[start:stop] * inv_d
    rk = np.empty(n - nd)
    rk[:start] = r[:start]
    rk[start:] = r[stop:]
    if rows.shape[0]:
        coupled = np.dot(m_kd, y)
        for i in range(rows.shape[0]):
            rk[rows[i]] -= coupled[i]
    zk = np.dot(schur_inverse, rk)
    out = np.empty(n)
    out[:start] = zk[:start]
    out[stop:] = zk[start:]
    if sparse:
        for i in range(nd):
            out[start + i] = y[i] - values[i] * zk[gather[i]] * inv_d[i]
    else:
        back = np.dot(m_dk, zk[cols])
        for i in range(nd):
            out[start + i] = y[i] - back[i] * inv_d[i]
    return out


@jit()
def _wrms(v, ref, rtol, atol):
    """Weighted RMS norm of v with scale atol + rtol |ref| (integrate's ``_Solver.wrms``)."""
    if v.shape[0] == 0:
        return 0.0
    scaled = v / (atol + rtol * np.abs(ref))
    return math.sqrt(np.dot(scaled, scaled) / v.shape[0])


@jit()
def _newton(c, dh, z, ref, eta_in, kappa, max_iter, rtol, atol, u, rhs_args, solver, counts):
    """Solve z - dh f(z) = c (integrate's ``_Solver.newton``); (status, z, theta_max, eta)."""
    eta = max(eta_in, 1e-16) ** 0.8
    dnorm_old = 0.0
    have_old = False
    theta_max = 0.0
    abs_ref = np.abs(ref)
    for it in range(1, max_iter + 1):
        counts[1] += 1
        counts[0] += 1
        f = kernels.rhs_kernel(z, u, *rhs_args)
        if not _all_finite(f):
            return _NON_FINITE, z, theta_max, eta
        g = z - dh * f - c
        counts[2] += 1
        dz = condensed_solve(g, *solver)
        if not _all_finite(dz):
            return _NON_FINITE, z, theta_max, eta
        dz = -dz
        dnorm = _wrms(dz, np.maximum(abs_ref, np.abs(z)), rtol, atol)
        if not math.isfinite(dnorm):
            return _NON_FINITE, z, theta_max, eta
        if have_old:
            theta = dnorm / dnorm_old if dnorm_old > 0 else 0.0
            theta_max = max(theta_max, theta)
            if theta >= 0.99:
                return _DIVERGING, z, theta_max, eta
            eta = theta / (1.0 - theta)
            if theta ** float(max_iter - it) / (1 - theta) * dnorm > kappa:
                return _TOO_SLOW, z, theta_max, eta
        z = z + dz
        if eta * dnorm <= kappa or dnorm == 0.0:
            return OK, z, theta_max, eta
        dnorm_old = dnorm
        have_old = True
    return _NOT_CONVERGED, z, theta_max, eta


@jit()
def _stage(predictor, base, c, dh, eta, kappa, max_iter, rtol, atol, u, rhs_args, solver, counts):
    """One stage: the predictor base + solve(predictor), then Newton on z - dh f(z) = c
    with the norm's reference ``base``; (status, z, theta_max, eta)."""
    counts[2] += 1
    s = condensed_solve(predictor, *solver)
    if not _all_finite(s):
        return _NON_FINITE, base, 0.0, eta
    return _newton(c, dh, base + s, base, eta, kappa, max_iter, rtol, atol, u, rhs_args, solver, counts)


@jit()
def trbdf2_step(x, fx, h, eta, kappa, max_iter, rtol, atol, u, rhs_args, solver):
    """One TR-BDF2 step of dx/dt = rhs_kernel(x, u, *rhs_args) from (x, fx).

    Parameters
    ----------
    x, fx : (n,)
        State and its rate at the start of the step.
    h : float [s]
    eta : float
        Newton rate estimate carried from step to step.
    kappa, max_iter, rtol, atol :
        Newton tolerance, iteration limit and norm scale (as ``integrate``'s).
    u : (n_inputs,)
        Inputs held over the step (control deflections [rad], thrusts [N]).
    rhs_args : tuple
        The arguments of :func:`flexase.dynamics.kernels.rhs_kernel` after (x, u).
    solver : tuple
        The arrays of the :class:`CondensedSolver` of ``I - d h J`` (its ``arrays``).

    Returns
    -------
    (status, x_new (n,), theta_max, eta_new, counts (3,) of rhs evaluations,
    Newton iterations and solves); ``status`` is :data:`OK` or the reason it declined.
    """
    counts = np.zeros(3, np.int64)
    dh = STAGE * h
    c1 = x + dh * fx  # trapezoidal stage to t + gamma h
    status, zg, th1, eta = _stage(GAMMA * h * fx, x, c1, dh, eta, kappa, max_iter, rtol, atol, u, rhs_args,
                                  solver, counts)
    if status != OK:
        return status, x, 0.0, eta, counts
    fg = (zg - c1) / dh
    c2 = W1 * zg - W0 * x  # BDF2 stage to t + h
    status, x1, th2, eta = _stage(c2 + dh * fg - zg, zg, c2, dh, eta, kappa, max_iter, rtol, atol, u, rhs_args,
                                  solver, counts)
    if status != OK:
        return status, x, 0.0, eta, counts
    if not _all_finite(x1):
        return _NON_FINITE, x, 0.0, eta, counts
    return OK, x1, max(th1, th2), eta, counts

