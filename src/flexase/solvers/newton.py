"""Newton's method with a backtracking line search, for the static problems
(nonlinear statics, trim) whose residuals come with analytic Jacobians."""

from __future__ import annotations

from typing import Callable

import numpy as np


def newton(residual: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], z0: np.ndarray,
           tol: float, max_iterations: int):
    """Solve residual(z) = 0.

    Parameters
    ----------
    residual : callable
        ``residual(z, jacobian=True) -> (r (n,), dr/dz (n, n) or None)``; line-search
        trials ask for the residual alone, the Jacobian is evaluated where a
        trial is accepted and another iteration follows.
    z0 : ndarray (n,)
        Start.
    tol : float
        Convergence when max |r| <= tol.
    max_iterations : int

    Returns
    -------
    z : ndarray
        The last iterate (the start if nothing improved it).
    converged : bool
    iterations : int
    norm : float
        max |r| at ``z``.
    """
    z = np.array(z0, float)
    res, jac = residual(z)
    norm = np.abs(res).max()
    for it in range(1, max_iterations + 1):
        if not np.isfinite(norm):
            return z, False, it, norm
        if norm <= tol:
            return z, True, it - 1, norm
        try:
            dz = np.linalg.solve(jac, -res)
        except np.linalg.LinAlgError:
            return z, False, it, norm
        step = 1.0
        while step > 1e-4:
            trial = z + step * dz
            res_t, _ = residual(trial, jacobian=False)
            norm_t = np.abs(res_t).max()
            if np.isfinite(norm_t) and norm_t < (1.0 - 1e-4 * step) * norm:
                break
            step *= 0.5
        else:
            return z, False, it, norm
        z, res, norm = trial, res_t, norm_t
        if norm > tol and it < max_iterations:
            jac = residual(z)[1]
    return z, norm <= tol, max_iterations, norm
