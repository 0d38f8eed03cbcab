"""One fixed TR-BDF2 step on the compiled kernel, continuing the run whose Jacobian,
factorisation and rates a call of :func:`~flexase.dynamics.integrate.integrate` left in
its ``jacobian_cache``, without that call's set-up.

A plant's ``doStep`` is most often this one step (``h <= max_step_s``, the Jacobian carried
from the last ``doStep``).  :func:`carried_step` computes what ``integrate`` would for it,
bit for bit (the same compiled computations), and leaves the cache and counters as
``integrate`` would.  It declines (None) wherever ``integrate`` would do more than that step:
no Jacobian or a stale one, another step size, a derivative by the inputs not yet known, the
kernel declining or failing, a state beyond its bound or one that ``stop`` rejects.  The
caller then calls ``integrate`` for the step, from the start: the cache and the counters
are as they were.  The rate at the start, when no earlier step left it, is evaluated in
the compiled step's own call.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from flexase.dynamics.integrate import MAX_NEWTON_ITER, NEWTON_KAPPA, THETA_REFRESH, carried_rate
from flexase.dynamics.trbdf2 import GAMMA, STAGE

__all__ = ["carried_step"]


def carried_step(t0: float, tf: float, x: np.ndarray, inputs: Callable, cache: dict, fast_step: Callable,
                 bound: np.ndarray, stop: Callable, counts: dict, *, rtol: float, atol: float,
                 inputs_held: bool = False) -> np.ndarray | None:
    """The state at ``tf`` of ``integrate(rhs, jac, (t0, tf), x, tf - t0, inputs=inputs,
    x_bound=bound, on_step=..., jacobian_cache=cache, fast_step=fast_step, rtol=rtol,
    atol=atol)``, or None where that call would do more than one compiled step.

    Parameters
    ----------
    t0, tf : float
        The step's start and end [s].
    x : ndarray (n,)
        The state at ``t0`` (read only).
    inputs : callable
        ``v = inputs(t)`` (n_v,), as given to ``integrate``.
    cache : dict
        The ``jacobian_cache`` of the run; updated as ``integrate`` updates it.
    fast_step : callable
        The compiled step of ``integrate``'s ``rhs`` (:func:`flexase.dynamics.compiled.fast_step`).
    bound : ndarray (n,)
        Divergence bounds ``|x_i|`` (the step beyond them is declined).
    stop : callable
        ``stop(tf, x1) -> bool``: True declines the step (an envelope check).
    counts : dict
        ``rhs_evaluations``, ``steps`` and ``solves``, incremented by the step taken
        (unchanged by a declined one: ``integrate`` counts what it does again).
    rtol, atol : float
        Newton convergence scale.
    inputs_held : bool
        ``inputs(t)`` is the same at every ``t`` (then the inputs give no predictor terms,
        as ``integrate`` finds by comparing them at the stage times).

    Returns
    -------
    ndarray (n,) or None
        Numerical trouble never raises here: the step is declined, and ``integrate``
        reports it.
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # as integrate's run
        return _step(t0, tf, x, inputs, cache, fast_step, bound, stop, counts, rtol, atol, inputs_held)


def _step(t0, tf, x, inputs, cache, fast_step, bound, stop, counts, rtol, atol, inputs_held):
    J = cache.get("J")
    if J is None or J.shape != (x.size, x.size) or cache.get("stale", False):
        return None
    H = tf - t0  # integrate's one fixed step
    dh = STAGE * H
    lu_dh = cache.get("lu_dh")
    if lu_dh is None or not abs(dh - lu_dh) <= 1e-12 * abs(dh) or not np.isfinite(x).all():
        return None
    v0 = np.asarray(inputs(t0), float).ravel()
    fx = carried_rate(cache, t0, x, lambda: v0)  # None: the compiled step evaluates it
    p1 = p2 = None
    if not inputs_held:  # integrate's input predictors, from the derivatives it keeps in the cache
        vg = np.asarray(inputs(t0 + GAMMA * H), float).ravel()
        v1 = np.asarray(inputs(t0 + H), float).ravel()
        d1, d2 = vg - v0, v1 - vg
        moving = (d1 != 0.0) | (d2 != 0.0)
        if moving.any():
            Fv, known = cache.get("Fv"), cache.get("Fv_known")
            if Fv is None or Fv.shape != (x.size, v0.size) or not known[moving].all():
                return None
            p1, p2 = dh * (Fv @ d1), dh * (Fv @ d2)
    done = fast_step(t0, x, fx, H, cache["lu"], float(cache.get("eta", 1.0)), NEWTON_KAPPA, MAX_NEWTON_ITER,
                     rtol, atol, p1, p2)
    if done is None:
        return None
    x1, theta, eta, (n_f, _, n_solve) = done[:4]
    f1 = done[4] if len(done) > 4 else None
    if (np.abs(x1) > bound).any() or stop(tf, x1):
        return None
    counts["rhs_evaluations"] += n_f
    counts["solves"] += n_solve
    counts["steps"] += 1
    cache.update(eta=eta, stale=theta > THETA_REFRESH)
    cache["rate"] = None if f1 is None else (tf, x1.copy(), np.asarray(inputs(tf), float).ravel(), f1)
    return x1
