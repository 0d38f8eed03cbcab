"""Stiff implicit time integrator for ``dx/dt = f(t, x[, u(t)])``.

Scheme
------
Default: **TR-BDF2** (Bank et al. 1985; Hosea & Shampine 1996), a one-step,
two-stage, second-order, L-stable method.  Each step of size ``h`` takes a
trapezoidal stage to ``t + gamma h`` and a BDF2 stage to ``t + h``; with
``gamma = 2 - sqrt(2)`` both stages have the same iteration matrix
``I - d h J``, ``d = gamma/2``, so a single LU factorisation serves both
stages and, with a simplified Newton iteration, many steps.

Why this choice for the aeroelastic system: the modal model mixes lightly
damped flight-dynamics and low structural modes with high structural modes
(up to ~300 modes) and aerodynamic lags far beyond the step's resolution.
L-stability (``R(z) -> 0`` as ``z -> -inf``; measured ``|R(-1e8)| = 5e-8``)
kills the unresolved high-frequency content instead of letting it ring, as
the trapezoidal rule (``R -> -1``) does.  The price is a small numerical
damping of resolved oscillations: per step ``1 - |R(i theta)| = 0.0036
theta^4`` (``theta = omega h``), i.e. a relative energy loss per period of
``4 pi * 0.0036 theta^3`` -- 1.4e-3 at 20 steps per period, 1.8e-4 at 40,
2.2e-5 at 80 (see tests/test_integrate.py).  The local truncation error is
``C h^3 x'''`` with ``C = (-3 gamma^2 + 4 gamma - 2)/(12 (2 - gamma))
= -0.0404``, which also gives the embedded error estimate used for optional
step control.  ``scheme="trapezoidal"`` (A-stable, no numerical damping,
energy-conserving on linear conservative systems) is available for fixed
steps when numerical damping must be zero.

Newton iteration
----------------
Simplified (modified) Newton: the LU factorisation of ``I - d h J`` is reused
across iterations, stages and steps.  The Jacobian is re-evaluated (and the
matrix refactorised) only when the contraction rate of an accepted step
exceeds ``theta_refresh`` or when a stage fails to converge; the matrix is
refactorised without a new Jacobian when the step size changes.  The stage
predictors are linearised Newton steps from the stage's start; when the inputs
(a gust, say) change over the step, they include the change of the residual
that the inputs cause, ``d rhs / d inputs`` by forward differences at the first
such step after each Jacobian (the converged result is unchanged, within the
Newton tolerance: it saves an iteration per stage through a gust).  Convergence
is declared when ``eta ||dz|| <= newton_kappa`` in the weighted RMS norm with
scale ``atol + rtol |x|`` (Hairer & Wanner's criterion, ``eta = theta /
(1 - theta)``).

Failure handling
----------------
The run never raises on numerical trouble.  Non-finite states or right-hand
sides, ``|x_i|`` beyond ``x_bound``, or a Newton iteration that cannot be
made to converge by halving the step (fixed mode) / reducing it below
``h_min`` (adaptive mode) end the run with ``success=False`` and status
``"diverged at t = <t> s: <reason>"``, where ``<t>`` is the last stored time.
Every accepted step before that is kept; a step whose finite state exceeds
``x_bound`` is kept too (it is the evidence).  Exceptions raised by ``rhs``,
``jac`` or the factorisation of the types ``ArithmeticError``,
``numpy.linalg.LinAlgError`` and ``RuntimeError`` (scipy's "singular
factor") count as non-finite evaluations; any other exception is a bug and
propagates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from flexase.dynamics.iteration_matrix import iteration_solver
from flexase.dynamics.trbdf2 import GAMMA, LTE_CONSTANT, STAGE, W0, W1
from flexase.errors import InputError

__all__ = ["AEROELASTIC_ATOL", "AEROELASTIC_RTOL", "IntegrationResult", "MAX_NEWTON_ITER", "NEWTON_KAPPA",
           "THETA_REFRESH", "carried_rate", "integrate"]

MAX_NEWTON_ITER, NEWTON_KAPPA, THETA_REFRESH = 8, 0.05, 0.3
"""The default Newton settings of :func:`integrate` (module notes)."""

AEROELASTIC_RTOL = 1e-6
AEROELASTIC_ATOL = 1e-5
"""Newton tolerances of the aeroelastic runs (the plant, ``simulate``, the closed loop):
relative to |x|, absolute in the states' own units; why these, in docs/method.md."""

_NUMERIC_ERRORS = (ArithmeticError, np.linalg.LinAlgError, RuntimeError)


@dataclass
class IntegrationResult:
    """Outcome of :func:`integrate`.

    Attributes
    ----------
    t : ndarray (m,)
        Stored times [s], starting with ``t0``.
    x : ndarray (m, n)
        States at ``t``.
    status : str
        ``"completed"``, ``"stopped by on_step at t = ... s"`` or ``"diverged at t = ... s: <reason>"``.
    success : bool
        False only for a diverged run.
    n_steps : int
        Accepted steps.
    n_jacobian_evals, n_factorisations, n_rhs_evals, n_newton_iters, n_rejected : int
        Jacobians, LU factorisations, right-hand sides, Newton iterations, rejected or failed steps.
    n_solves : int
        Solutions with the factorised iteration matrix.
    """

    t: np.ndarray
    x: np.ndarray
    status: str
    success: bool
    n_steps: int
    n_jacobian_evals: int
    n_factorisations: int
    n_rhs_evals: int = 0
    n_newton_iters: int = 0
    n_rejected: int = 0
    n_solves: int = 0


def _stop(ret) -> bool:
    """True when an ``on_step`` return value requests a stop."""
    return ret is True or (isinstance(ret, np.bool_) and bool(ret))


class _Failure(Exception):
    """Internal: a step attempt failed (never leaves this module)."""


class _Solver:
    """State shared by the steps of one run: counters, Jacobian, LU."""

    def __init__(self, rhs, jac, inputs, rtol, atol, kappa, max_iter, theta_refresh, condense=None,
                 fast_step=None):
        self.rhs, self.jac, self.inputs = rhs, jac, inputs
        self.condense = condense
        self.fast_step = fast_step
        self.rtol, self.atol = rtol, atol
        self.kappa, self.max_iter, self.theta_refresh = kappa, max_iter, theta_refresh
        self.J = None
        self.J_time = None       # time at which J was evaluated
        self.J_stale = True
        self.lu = None
        self.lu_dh = None
        self.eta = 1.0
        self.n_f = self.n_J = self.n_lu = self.n_newton = self.n_solve = 0
        self.Fv = None  # d rhs / d inputs, the columns of the inputs seen varying (predictor only)
        self.Fv_known = None

    # -- evaluations ---------------------------------------------------------
    def _args(self, t, x):
        return (t, x) if self.inputs is None else (t, x, self.inputs(t))

    def f(self, t, x):
        """rhs at (t, x) (called inside :func:`integrate`'s floating-point error state)."""
        self.n_f += 1
        try:
            out = np.asarray(self.rhs(*self._args(t, x)), float).reshape(x.shape)
        except _NUMERIC_ERRORS as exc:
            raise _Failure(f"right-hand side raised {type(exc).__name__}: {exc}")
        if not np.isfinite(out).all():
            raise _Failure("non-finite right-hand side")
        return out

    def refresh_jacobian(self, t, x):
        self.n_J += 1
        try:
            if self.jac is None:
                J = self._fd_jacobian(t, x)
            else:
                J = self.jac(*self._args(t, x))
        except _NUMERIC_ERRORS as exc:
            raise _Failure(f"Jacobian raised {type(exc).__name__}: {exc}")
        J = J.tocsc() if sp.issparse(J) else np.asarray(J, float)
        data = J.data if sp.issparse(J) else J
        if not np.all(np.isfinite(data)):
            raise _Failure("non-finite Jacobian")
        self.J, self.J_time, self.J_stale = J, t, False
        self.lu_dh = None
        self.Fv = self.Fv_known = None

    def input_predictors(self, t, x, fx, h):
        """The change of the stage residuals that the inputs' change over the step causes,
        to first order: ``dh F_v (v(t + gamma h) - v(t))`` and ``dh F_v (v(t + h) - v(t +
        gamma h))`` with ``F_v = d rhs / d v`` by forward differences at (t, x) (one column
        per input seen varying, kept until the next Jacobian), or (None, None) when the
        inputs are held over the step.  Only the Newton predictors use them."""
        if self.inputs is None:
            return None, None
        v0, vg, v1 = (np.asarray(self.inputs(s), float).ravel() for s in (t, t + GAMMA * h, t + h))
        d1, d2 = vg - v0, v1 - vg
        moving = (d1 != 0.0) | (d2 != 0.0)
        if not moving.any():
            return None, None
        if self.Fv is None or self.Fv.shape != (x.size, v0.size):
            self.Fv, self.Fv_known = np.zeros((x.size, v0.size)), np.zeros(v0.size, bool)
        for j in np.flatnonzero(moving & ~self.Fv_known):
            e = math.sqrt(np.finfo(float).eps) * max(1.0, abs(v0[j]))
            v = v0.copy()
            v[j] += e
            self.n_f += 1
            try:
                column = (np.asarray(self.rhs(t, x, v), float).reshape(x.shape) - fx) / e
            except _NUMERIC_ERRORS:
                return None, None
            if not np.isfinite(column).all():
                return None, None
            self.Fv[:, j], self.Fv_known[j] = column, True
        dh = STAGE * h
        return dh * (self.Fv @ d1), dh * (self.Fv @ d2)

    def _fd_jacobian(self, t, x):
        f0 = np.asarray(self.rhs(*self._args(t, x)), float)
        J = np.empty((x.size, x.size))
        for k in range(x.size):
            e = math.sqrt(np.finfo(float).eps) * max(1.0, abs(x[k]))
            xp = x.copy()
            xp[k] += e
            J[:, k] = (np.asarray(self.rhs(*self._args(t, xp)), float) - f0) / e
        self.n_f += x.size + 1
        return J

    def ensure_lu(self, dh):
        if self.lu_dh is not None and abs(dh - self.lu_dh) <= 1e-12 * abs(dh):
            return
        self.n_lu += 1
        try:
            self.lu = iteration_solver(self.J, dh, self.condense)
        except _NUMERIC_ERRORS as exc:
            self.lu_dh = None
            raise _Failure(f"factorisation failed: {exc}")
        self.lu_dh = dh

    def solve(self, r):
        self.n_solve += 1
        out = self.lu(r)
        if not np.isfinite(out).all():
            raise _Failure("non-finite linear solve (singular iteration matrix?)")
        return out

    # -- Newton --------------------------------------------------------------
    def wrms(self, v, ref):
        """Weighted RMS norm of ``v`` with scale ``atol + rtol |ref|``."""
        if not v.size:
            return 0.0
        scaled = v / (self.atol + self.rtol * np.abs(ref))
        return math.sqrt(scaled.dot(scaled) / v.size)

    def newton(self, t, c, dh, z, ref):
        """Solve ``z - dh f(t, z) = c``; returns (z, max contraction rate)."""
        eta = max(self.eta, 1e-16) ** 0.8
        dnorm_old = None
        theta_max = 0.0
        abs_ref = np.abs(ref)
        for it in range(1, self.max_iter + 1):
            self.n_newton += 1
            G = z - dh * self.f(t, z) - c
            dz = -self.solve(G)
            dnorm = self.wrms(dz, np.maximum(abs_ref, np.abs(z)))
            if not math.isfinite(dnorm):
                raise _Failure("non-finite Newton update")
            if dnorm_old is not None:
                theta = dnorm / dnorm_old if dnorm_old > 0 else 0.0
                theta_max = max(theta_max, theta)
                if theta >= 0.99:
                    raise _Failure(f"Newton iteration diverging (rate {theta:.2f})")
                eta = theta / (1.0 - theta)
                if theta ** (self.max_iter - it) / (1 - theta) * dnorm > self.kappa:
                    raise _Failure(f"Newton iteration too slow (rate {theta:.2f})")
            z = z + dz
            if eta * dnorm <= self.kappa or dnorm == 0.0:
                self.eta = eta
                return z, theta_max
            dnorm_old = dnorm
        raise _Failure(f"Newton iteration did not converge in {self.max_iter} iterations")

    # -- one step -----------------------------------------------------------
    def step(self, scheme, t, x, fx, h, want_error):
        """One step from (t, x) with fx = f(t, x); returns (x_new, f_new, error_norm):
        f_new and the error norm only with ``want_error`` (else None: the right-hand
        side at the new state is evaluated when a next step needs it)."""
        if self.J_stale:
            self.refresh_jacobian(t, x)
        p1, p2 = self.input_predictors(t, x, fx, h) if scheme == "trbdf2" else (None, None)
        if self.fast_step is not None and scheme == "trbdf2" and not want_error:
            self.ensure_lu(STAGE * h)
            done = self.fast_step(t, x, fx, h, self.lu, self.eta, self.kappa, self.max_iter, self.rtol, self.atol,
                                  p1, p2)
            if done is not None:
                x1, th, self.eta, (n_f, n_newton, n_solve) = done[:4]
                f1 = done[4] if len(done) > 4 else None
                self.n_f += n_f
                self.n_newton += n_newton
                self.n_solve += n_solve
                if th > self.theta_refresh:
                    self.J_stale = True
                return x1, f1, None
            # declined or failed: the steps below compute the same (and raise its failure)
        if scheme == "trapezoidal":
            dh = 0.5 * h
            self.ensure_lu(dh)
            c = x + dh * fx
            z0 = x + self.solve(h * fx)
            x1, th = self.newton(t + h, c, dh, z0, x)
            f1 = err = None
        else:
            dh = STAGE * h
            self.ensure_lu(dh)
            c1 = x + dh * fx
            z0 = x + self.solve(GAMMA * h * fx if p1 is None else GAMMA * h * fx + p1)
            zg, th1 = self.newton(t + GAMMA * h, c1, dh, z0, x)
            fg = (zg - c1) / dh
            c2 = W1 * zg - W0 * x
            y0 = zg + self.solve(c2 + dh * fg - zg if p2 is None else c2 + dh * fg - zg + p2)
            x1, th2 = self.newton(t + h, c2, dh, y0, zg)
            th = max(th1, th2)
            f1 = err = None
            if want_error:
                f1 = self.f(t + h, x1)
                raw = 2.0 * LTE_CONSTANT * h * ((f1 - fg) / (1.0 - GAMMA)
                                                - (fg - fx) / GAMMA)
                est = self.solve(raw)  # filtered estimate (Hosea & Shampine)
                err = self.wrms(est, np.maximum(np.abs(x), np.abs(x1)))
        if not np.all(np.isfinite(x1)):
            raise _Failure("non-finite state")
        if th > self.theta_refresh:
            self.J_stale = True
        return x1, f1, err

    def step_robust(self, scheme, t, x, fx, h, want_error):
        """:meth:`step`, retried once with a fresh Jacobian if J is old."""
        try:
            return self.step(scheme, t, x, fx, h, want_error)
        except _Failure:
            if self.J_time == t and not self.J_stale:
                raise
            self.eta = 1.0
            self.refresh_jacobian(t, x)
            return self.step(scheme, t, x, fx, h, want_error)


def carried_rate(cache: dict | None, t: float, x: np.ndarray, inputs_at: Callable) -> np.ndarray | None:
    """The rate (n,) a call of :func:`integrate` left in ``cache`` (``rate``) if it ended at the
    state ``x`` (bitwise) at the time ``t`` (to 1e-12 relative) with the inputs ``inputs_at()``
    (bitwise; None without inputs; asked only when the state matches), else None."""
    carried = cache.get("rate") if cache else None
    if carried is None or not abs(carried[0] - t) <= 1e-12 * max(1.0, abs(t)) or not np.array_equal(carried[1], x):
        return None
    v, w = inputs_at(), carried[2]
    same = (v is None and w is None) or (v is not None and w is not None and np.array_equal(w, v))
    return carried[3] if same else None


def integrate(
    rhs: Callable,
    jac: Callable | None,
    t_span: tuple[float, float],
    x0,
    h: float,
    *,
    inputs: Callable[[float], object] | None = None,
    on_step: Callable[[float, np.ndarray], object] | None = None,
    x_bound=None,
    scheme: str = "trbdf2",
    adaptive: bool = False,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    h_min: float | None = None,
    h_max: float | None = None,
    max_halvings: int = 8,
    max_newton_iter: int = MAX_NEWTON_ITER,
    newton_kappa: float = NEWTON_KAPPA,
    theta_refresh: float = THETA_REFRESH,
    save_every: int = 1,
    jacobian_cache: dict | None = None,
    condense: slice | None = None,
    fast_step: Callable | None = None,
    rate_at_end: bool = False,
) -> IntegrationResult:
    """Integrate ``dx/dt = f(t, x)`` with TR-BDF2 (or the trapezoidal rule).

    Parameters
    ----------
    rhs : callable
        ``rhs(t, x) -> (n,)``, or ``rhs(t, x, u)`` when ``inputs`` is given.
    jac : callable or None
        Jacobian ``d rhs / d x``, same call signature, returning a dense
        (n, n) array or a scipy.sparse matrix (then sparse LU is used).
        ``None`` uses forward differences (n extra evaluations per Jacobian;
        for tests and small systems only).
    t_span : (t0, tf)
        Time interval [s], ``tf > t0``.
    x0 : array_like (n,)
        Initial state.
    h : float
        Step [s] (fixed mode) or initial step (adaptive mode).
    inputs : callable, optional
        ``u = inputs(t)``, evaluated at every stage time and passed to ``rhs``
        and ``jac``.
    on_step : callable, optional
        ``on_step(t, x)`` called at ``t0`` and after every accepted step; returning ``True``
        stops the run (status ``"stopped by on_step ..."``, ``success=True``).
    x_bound : float or array_like (n,), optional
        Divergence bound: ``|x_i| > x_bound_i`` ends the run.
    scheme : {"trbdf2", "trapezoidal"}
        ``"trapezoidal"`` is fixed-step only.
    adaptive : bool
        Step-size control with the embedded error estimate.
    rtol, atol : float
        Newton convergence scale (both modes) and local error (adaptive mode).
    h_min, h_max : float, optional
        Step limits in adaptive mode.
    max_halvings : int
        Fixed mode: halvings of a failing step before the run is declared diverged.
    max_newton_iter, newton_kappa, theta_refresh : see module notes.
    save_every : int
        Store every ``save_every``-th accepted step (the last one is always stored).
    jacobian_cache : dict, optional
        Carries the Jacobian and its factorisation (``J``, ``lu``, ``lu_dh``), the Newton
        rate estimate (``eta``) and whether the Jacobian is due for a refresh (``stale``)
        from one call to the next, for a call that continues the previous one's run (drop
        ``eta`` and ``stale`` to start afresh); also the rate at the last state when the
        last step computed it (``rate``), used as :func:`carried_rate` says (so ``rhs``
        must depend on nothing else).
    condense : slice, optional
        States whose Jacobian block is diagonal (the lag states), eliminated in the solves.
    fast_step : callable, optional
        A compiled fixed TR-BDF2 step of this ``rhs`` (:mod:`flexase.dynamics.step_kernel`),
        or None.  These three are detailed in docs/method.md ("Time integration").
    rate_at_end : bool
        Evaluate the rate at the final state if the last step did not (with a
        ``jacobian_cache``: for a next call that starts there with the same inputs).

    Returns
    -------
    IntegrationResult

    Raises
    ------
    flexase.errors.InputError
        An unknown scheme, adaptive steps with the trapezoidal rule, ``tf <= t0`` or
        ``h <= 0`` (numerical trouble during the run never raises: see the module notes).
    """
    if scheme not in ("trbdf2", "trapezoidal"):
        raise InputError(f"unknown scheme {scheme!r}: expected 'trbdf2' or 'trapezoidal'")
    if adaptive and scheme != "trbdf2":
        raise InputError("adaptive step control needs scheme='trbdf2'")
    t0, tf = float(t_span[0]), float(t_span[1])
    if not tf > t0:
        raise InputError(f"t_span = {t_span!r}: must satisfy tf > t0")
    if not h > 0:
        raise InputError(f"step h = {h!r}: must be positive")
    x = np.array(x0, float).ravel()
    bound = None if x_bound is None else np.broadcast_to(np.asarray(x_bound, float), x.shape)
    span = tf - t0
    h_min = 1e-12 * span if h_min is None else h_min
    h_max = span if h_max is None else h_max

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _run(rhs, jac, inputs, on_step, bound, scheme, adaptive, rtol, atol, h_min, h_max, max_halvings,
                    max_newton_iter, newton_kappa, theta_refresh, save_every, jacobian_cache, condense, t0, tf,
                    x, h, span, fast_step, rate_at_end)


def _run(rhs, jac, inputs, on_step, bound, scheme, adaptive, rtol, atol, h_min, h_max, max_halvings,
         max_newton_iter, newton_kappa, theta_refresh, save_every, jacobian_cache, condense, t0, tf, x, h, span,
         fast_step=None, rate_at_end=False):
    """The stepping loop of :func:`integrate` (its arguments checked)."""
    S = _Solver(rhs, jac, inputs, rtol, atol, newton_kappa, max_newton_iter, theta_refresh, condense, fast_step)
    if jacobian_cache and jacobian_cache.get("J") is not None and jacobian_cache["J"].shape == (x.size, x.size):
        S.J, S.J_time, S.J_stale = jacobian_cache["J"], None, False
        S.lu, S.lu_dh = jacobian_cache.get("lu"), jacobian_cache.get("lu_dh")
        S.eta = float(jacobian_cache.get("eta", 1.0))  # the run continues the one that left them
        S.J_stale = bool(jacobian_cache.get("stale", False))
        S.Fv, S.Fv_known = jacobian_cache.get("Fv"), jacobian_cache.get("Fv_known")
    ts, xs = [t0], [x.copy()]
    n_steps = n_rejected = 0
    status, success = "completed", True
    fx = None

    def _inputs_at(time):
        return None if inputs is None else np.array(inputs(time), float).ravel()

    def result():
        if jacobian_cache is not None:
            jacobian_cache.update(J=S.J, lu=S.lu, lu_dh=S.lu_dh, eta=S.eta, stale=S.J_stale, Fv=S.Fv,
                                  Fv_known=S.Fv_known)
            # the rate at the last state, if a step computed it: the next call starts from it
            jacobian_cache["rate"] = None if fx is None or not success else (t, x.copy(), _inputs_at(t), fx)
        return IntegrationResult(
            t=np.array(ts), x=np.array(xs).reshape(len(ts), x.size), status=status,
            success=success, n_steps=n_steps, n_jacobian_evals=S.n_J,
            n_factorisations=S.n_lu, n_rhs_evals=S.n_f, n_newton_iters=S.n_newton,
            n_rejected=n_rejected, n_solves=S.n_solve)

    def diverged(t_last, reason):
        return f"diverged at t = {t_last:.6g} s: {reason}"

    if not np.all(np.isfinite(x)):
        return IntegrationResult(np.array(ts), np.array(xs), diverged(t0, "non-finite initial state"),
                                 False, 0, 0, 0)
    if on_step is not None and _stop(on_step(t0, x.copy())):
        status = f"stopped by on_step at t = {t0:.6g} s"
        return result()

    fx = carried_rate(jacobian_cache, t0, x, lambda: _inputs_at(t0))  # of the call that ended here, or None
    if fx is None:
        try:
            fx = S.f(t0, x)
        except _Failure as exc:
            status, success = diverged(t0, str(exc)), False
            return result()

    def advance_fixed(t, x, fx, H, depth):
        """Advance by H, halving on failure; returns (x, f or None) at t + H."""
        nonlocal n_rejected
        if fx is None:
            fx = S.f(t, x)  # a failure here is the accepted state's: not retried
        try:
            x1, f1, _ = S.step_robust(scheme, t, x, fx, H, False)
            return x1, f1
        except _Failure as exc:
            n_rejected += 1
            if depth >= max_halvings:
                raise _Failure(f"{exc} (step reduced to h = {H:.3g} s)")
            xa, fa = advance_fixed(t, x, fx, 0.5 * H, depth + 1)
            return advance_fixed(t + 0.5 * H, xa, fa, 0.5 * H, depth + 1)

    t = t0
    k = 0
    n_fixed = max(1, int(math.ceil(span / h - 1e-9)))
    while True:
        if adaptive:
            if t >= tf - 1e-12 * span:
                break
            H = min(h, h_max, tf - t)
            if tf - (t + H) < 0.05 * H:  # avoid a sliver of a last step
                H = tf - t
            try:
                x1, f1, err = S.step_robust(scheme, t, x, fx, H, True)
            except _Failure as exc:
                n_rejected += 1
                S.eta = 1.0
                h = 0.25 * H
                if h < h_min:
                    status, success = diverged(t, f"{exc} (step below h_min = {h_min:.3g} s)"), False
                    break
                continue
            fac = 0.9 * (max(err, 1e-10) ** (-1.0 / 3.0))
            if err > 1.0:
                n_rejected += 1
                h = H * max(0.2, fac)
                if h < h_min:
                    status, success = diverged(t, f"error test failed with h below h_min = {h_min:.3g} s"), False
                    break
                continue
            ratio = min(5.0, max(0.2, fac))
            h = H if 1.0 <= ratio <= 1.2 else H * ratio
            t_new = t + H
        else:
            if k >= n_fixed:
                break
            H = h if k < n_fixed - 1 else tf - (t0 + (n_fixed - 1) * h)
            try:
                x1, f1 = advance_fixed(t, x, fx, H, 0)
            except _Failure as exc:
                status, success = diverged(t, str(exc)), False
                break
            k += 1
            t_new = tf if k == n_fixed else t0 + k * h
        # accepted step
        n_steps += 1
        t, x, fx = t_new, x1, f1
        last = (not adaptive and k == n_fixed) or (adaptive and t >= tf - 1e-12 * span)
        out_of_bounds = bound is not None and np.any(np.abs(x) > bound)
        if n_steps % save_every == 0 or last or out_of_bounds:
            ts.append(t)
            xs.append(x.copy())
        if out_of_bounds:
            i = int(np.argmax(np.abs(x) - bound))
            status = diverged(t, f"|x[{i}]| = {abs(x[i]):.6g} exceeds bound {bound[i]:.6g}")
            success = False
            break
        if on_step is not None and _stop(on_step(t, x.copy())):
            status = f"stopped by on_step at t = {t:.6g} s"
            if ts[-1] != t:
                ts.append(t)
                xs.append(x.copy())
            break
    if rate_at_end and success and fx is None:
        try:
            fx = S.f(t, x)
        except _Failure:  # the next step finds out again
            fx = None
    if not success and ts[-1] != t and len(ts) > 0:
        # keep the last accepted step even when save_every skipped it
        ts.append(t)
        xs.append(x.copy())
    return result()
