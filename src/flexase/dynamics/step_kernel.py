"""Compiled TR-BDF2 step of the aeroelastic system (optional numba accelerator).

A fixed step of :func:`flexase.dynamics.integrate.integrate` (its ``fast_step``)
of a plant, or of a plant closed by a linear controller: right-hand side by
:func:`flexase.dynamics.kernels.rhs_gust_kernel` (the gust intensities at the two
stage times given; no servo states) and :func:`loop_rhs` (the controller's
states and measurements), iteration matrix solved by the condensed solver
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
def _unit_quaternion(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """Unit quaternion (scalar first, >= 0) of a rotation matrix, as
    ``measurements._unit_quaternion``."""
    tr = m00 + m11 + m22
    q = np.zeros(4)
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (m21 - m12) / s
        q[2] = (m02 - m20) / s
        q[3] = (m10 - m01) / s
    else:
        m = np.array([[m00, m01, m02], [m10, m11, m12], [m20, m21, m22]])
        k = 0
        if m11 > m[k, k]:
            k = 1
        if m22 > m[k, k]:
            k = 2
        i1, i2 = (k + 1) % 3, (k + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[k, k] - m[i1, i1] - m[i2, i2])
        q[0] = (m[i2, i1] - m[i1, i2]) / s
        q[1 + k] = 0.25 * s
        q[1 + i1] = (m[i1, k] + m[k, i1]) / s
        q[1 + i2] = (m[i2, k] + m[k, i2]) / s
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) * (1.0 if q[0] >= 0 else -1.0)
    return q / norm


@jit()
def root_rotation_vector(quat, a):
    """Rotation vector (3,) [rad] of the reference node's frame (of ``quat``) from the
    reference unit quaternion ``a`` (as ``measurements._node_rotation_vector``)."""
    norm = math.sqrt(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3])
    q0, v0, v1, v2 = quat[0] / norm, quat[1] / norm, quat[2] / norm, quat[3] / norm
    d = q0 * q0 - (v0 * v0 + v1 * v1 + v2 * v2)
    b = _unit_quaternion(d + 2.0 * v0 * v0, 2.0 * v0 * v1 - 2.0 * q0 * v2, 2.0 * v0 * v2 + 2.0 * q0 * v1,
                         2.0 * v1 * v0 + 2.0 * q0 * v2, d + 2.0 * v1 * v1, 2.0 * v1 * v2 - 2.0 * q0 * v0,
                         2.0 * v2 * v0 - 2.0 * q0 * v1, 2.0 * v2 * v1 + 2.0 * q0 * v0, d + 2.0 * v2 * v2)
    a0, a1, a2, a3 = a[0], -a[1], -a[2], -a[3]
    r0 = a0 * b[0] - (a1 * b[1] + a2 * b[2] + a3 * b[3])
    r1 = a0 * b[1] + b[0] * a1 + (a2 * b[3] - a3 * b[2])
    r2 = a0 * b[2] + b[0] * a2 + (a3 * b[1] - a1 * b[3])
    r3 = a0 * b[3] + b[0] * a3 + (a1 * b[2] - a2 * b[1])
    if r0 < 0.0:
        r0, r1, r2, r3 = -r0, -r1, -r2, -r3
    sine = math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
    scale = 2.0 * math.atan2(sine, r0) / sine if sine > 1e-12 else 2.0
    out = np.empty(3)
    out[0] = scale * r1
    out[1] = scale * r2
    out[2] = scale * r3
    return out


@jit()
def state_gust_amplitudes(x, w, phi2, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset,
                          ref, n_nodes, i_q2, i_quat, s_nodes, strip_rotation, gust_fit, gust_code, gust_y0,
                          gust_length):
    """(q1g w (N,), shape) at the deformed shape of the state ``x``: :func:`kernels.shape_kernel`
    then :func:`kernels.gust_amplitudes` in one call (the envelope's gust term; the
    arguments those of the two kernels, ``n_nodes`` the number of nodes); ``shape`` is
    (x2g, strain, pos, rot) of :func:`kernels.shape_kernel`, for a rate at ``x`` to reuse
    (:func:`trbdf2_step`'s ``shape``, with q1g w)."""
    n_el = compliance.shape[0]
    x2g = np.empty((n_el, 2, 6))
    strain = np.empty((n_el, 2, 6))
    pos = np.empty((n_nodes, 3))
    rot = np.empty((n_nodes, 3, 3))
    kernels.shape_kernel(x[i_q2:i_q2 + phi2.shape[0]], phi2, compliance, lengths, nodes, parents, element,
                         reverse, rel_a, rel_b, offset, ref, x[i_quat:i_quat + 4], x[i_quat + 4:i_quat + 7], x2g,
                         strain, pos, rot)
    return (kernels.gust_amplitudes(w, pos, rot, ref, s_nodes, strip_rotation, gust_fit, gust_code, gust_y0,
                                    gust_length), (x2g, strain, pos, rot))


@jit()
def measurements_of(x, rows_q1, offsets, rows_q2, psi_comp, psi_ref, i_q2, i_quat):
    """The measurements (m,) at the plant state ``x`` in the linear form of
    :meth:`flexase.dynamics.measurements.MeasurementSet.linear_form`:
    ``rows_q1 q1 + offsets + rows_q2 q2 + Psi_root[psi_comp]``."""
    y = np.dot(rows_q1, x[:rows_q1.shape[1]]) + offsets
    ne = rows_q2.shape[1]
    if ne:
        y += np.dot(rows_q2, x[i_q2:i_q2 + ne])
    psi = root_rotation_vector(x[i_quat:i_quat + 4], psi_ref)
    for j in range(y.shape[0]):
        if psi_comp[j] >= 0:
            y[j] += psi[psi_comp[j]]
    return y


@jit()
def loop_rhs(s, u, w, rhs_args, loop, amplitudes):
    """d/dt of the state ``s``: the plant's (:func:`kernels.rhs_gust_kernel` with the inputs
    ``u`` and gust intensities ``w``) when ``loop`` has no controller, else the plant and
    a linear controller closing the loop on the measurements (``ClosedLoop.rhs``):

        y = rows_q1 q1 + offsets + rows_q2 q2 + Psi_root[psi_comp],   dy = y - y0,
        u = clip(held + map (u0 + C z + D dy), lower, upper),   z' = A z + B dy.

    ``loop`` = (n_plant, rows_q1, offsets, rows_q2, psi_comp, psi_ref, y0, A, B, C, D, u0,
    held, command_map, lower, upper, i_q2, i_quat): see
    :func:`flexase.dynamics.compiled.loop_arguments`.  ``amplitudes``: as the plant
    kernel's ((0,): not asked for)."""
    (n_plant, rows_q1, offsets, rows_q2, psi_comp, psi_ref, y0, a, b, c, d, u0, held, command_map, lower, upper,
     i_q2, i_quat) = loop
    nk = a.shape[0]
    if nk == 0 and y0.shape[0] == 0:
        return kernels.rhs_gust_kernel(s, u, w, amplitudes, *rhs_args)
    x = s[:n_plant]
    zc = s[n_plant:]
    dy = measurements_of(x, rows_q1, offsets, rows_q2, psi_comp, psi_ref, i_q2, i_quat) - y0
    inner = u0 + np.dot(c, zc) if nk else u0.copy()
    inner = inner + np.dot(d, dy)
    command = held + np.dot(command_map, inner)
    applied = np.minimum(np.maximum(command, lower), upper)
    out = np.empty(s.shape[0])
    out[:n_plant] = kernels.rhs_gust_kernel(x, applied, w, amplitudes, *rhs_args)
    if nk:
        out[n_plant:] = np.dot(a, zc) + np.dot(b, dy)
    return out


@jit()
def _newton(c, dh, z, ref, eta_in, kappa, max_iter, rtol, atol, u, w, rhs_args, loop, solver, counts):
    """Solve z - dh f(z) = c (integrate's ``_Solver.newton``); (status, z, theta_max, eta)."""
    eta = max(eta_in, 1e-16) ** 0.8
    dnorm_old = 0.0
    have_old = False
    theta_max = 0.0
    abs_ref = np.abs(ref)
    for it in range(1, max_iter + 1):
        counts[1] += 1
        counts[0] += 1
        f = loop_rhs(z, u, w, rhs_args, loop, np.empty(0))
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
def _stage(predictor, base, c, dh, eta, kappa, max_iter, rtol, atol, u, w, rhs_args, loop, solver, counts):
    """One stage: the predictor base + solve(predictor), then Newton on z - dh f(z) = c
    with the norm's reference ``base``; (status, z, theta_max, eta)."""
    counts[2] += 1
    s = condensed_solve(predictor, *solver)
    if not _all_finite(s):
        return _NON_FINITE, base, 0.0, eta
    return _newton(c, dh, base + s, base, eta, kappa, max_iter, rtol, atol, u, w, rhs_args, loop, solver, counts)


@jit()
def trbdf2_step(x, fx, h, eta, kappa, max_iter, rtol, atol, u, w_start, w_gamma, w_end, rhs_args, loop, solver,
                want_rate, p1, p2, amplitudes, shape):
    """One TR-BDF2 step of dx/dt = loop_rhs(x, u, w, rhs_args, loop) from (x, fx), with the
    gust intensities ``w_gamma`` (n_gust,) [m/s] at ``t + GAMMA h`` (the trapezoidal stage)
    and ``w_end`` at ``t + h`` (the BDF2 stage).

    Parameters
    ----------
    x, fx : (n,)
        State and its rate at the start of the step; ``fx`` (0,): evaluated here, with the
        gust intensities ``w_start`` at ``t`` (one more rhs evaluation counted), on the
        deformed shape of ``x`` and the gust's q1g w there when ``shape`` (x2g, strain, pos,
        rot, q1g_w) gives them (:func:`state_gust_amplitudes`'s; arrays of size 0: computed;
        ``q1g_w`` only when ``w_start`` is the intensity it was evaluated with) and a gust
        acts on the plant alone.
    h : float [s]
    eta : float
        Newton rate estimate carried from step to step.
    kappa, max_iter, rtol, atol :
        Newton tolerance, iteration limit and norm scale (as ``integrate``'s).
    u : (n_inputs,)
        Inputs held over the step (control deflections [rad], thrusts [N]).
    rhs_args : tuple
        The arguments of :func:`flexase.dynamics.kernels.rhs_gust_kernel` after (x, u, w).
    loop : tuple
        The controller of a closed loop (:func:`loop_rhs`; without one, empty arrays).
    solver : tuple
        The arrays of the :class:`CondensedSolver` of ``I - d h J`` (its ``arrays``).

    want_rate : bool
        Also evaluate the rate at the new state (with ``w_end``), which the next step starts
        from (an integration of many steps; one more rhs evaluation counted).
    p1, p2 : (n,)
        Added to the predictors of the two stages: the residual change the gust causes
        over each (``integrate``'s ``input_predictors``; zeros when the inputs are held).
    amplitudes : (N,) or (0,)
        With ``want_rate`` and a gust acting at ``t + h``, receives the gust's modal
        velocity at the new state (:func:`kernels.rhs_gust_kernel`); (0,): not asked for.

    Returns
    -------
    (status, x_new (n,), theta_max, eta_new, counts (3,) of rhs evaluations,
    Newton iterations and solves, f_new (n,) or (0,) without ``want_rate``); ``status`` is
    :data:`OK` or the reason it declined.
    """
    counts = np.zeros(3, np.int64)
    if fx.shape[0] == 0:
        counts[0] += 1
        gusting = False
        for g in range(w_start.shape[0]):
            gusting = gusting or w_start[g] != 0.0
        # a shape is given only for a system with strips and compiled gust shapes (gust_amplitudes)
        if shape[0].shape[0] and gusting and loop[7].shape[0] == 0 and loop[6].shape[0] == 0:
            fx = kernels.rhs_gust_of_shape(x, u, w_start, amplitudes[:0], shape[0], shape[1], shape[2], shape[3],
                                           shape[4], *rhs_args)
        else:
            fx = loop_rhs(x, u, w_start, rhs_args, loop, amplitudes[:0])
        if not _all_finite(fx):
            return _NON_FINITE, x, 0.0, eta, counts, np.zeros(0)
    dh = STAGE * h
    c1 = x + dh * fx  # trapezoidal stage to t + gamma h
    status, zg, th1, eta = _stage(GAMMA * h * fx + p1, x, c1, dh, eta, kappa, max_iter, rtol, atol, u, w_gamma,
                                  rhs_args, loop, solver, counts)
    if status != OK:
        return status, x, 0.0, eta, counts, np.zeros(0)
    fg = (zg - c1) / dh
    c2 = W1 * zg - W0 * x  # BDF2 stage to t + h
    status, x1, th2, eta = _stage(c2 + dh * fg - zg + p2, zg, c2, dh, eta, kappa, max_iter, rtol, atol, u, w_end,
                                  rhs_args, loop, solver, counts)
    if status != OK:
        return status, x, 0.0, eta, counts, np.zeros(0)
    if not _all_finite(x1):
        return _NON_FINITE, x, 0.0, eta, counts, np.zeros(0)
    if want_rate:
        counts[0] += 1
        f1 = loop_rhs(x1, u, w_end, rhs_args, loop, amplitudes)
        if not _all_finite(f1):
            return _NON_FINITE, x, 0.0, eta, counts, np.zeros(0)
        return OK, x1, max(th1, th2), eta, counts, f1
    return OK, x1, max(th1, th2), eta, counts, np.zeros(0)

