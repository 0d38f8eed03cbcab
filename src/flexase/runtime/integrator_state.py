"""What of the integrator's ``jacobian_cache`` (:func:`flexase.dynamics.integrate.integrate`)
a saved plant state carries, so that a restored run repeats the original bit for bit: the
Jacobian, the step coefficient of its factorisation, the Newton rate estimate, the refresh
flag and the predictors' input columns.  The rate at the last state is not saved: a
restored run evaluates it afresh, to the same numbers."""

from __future__ import annotations

import numpy as np

from flexase.dynamics.iteration_matrix import iteration_solver

__all__ = ["restored_cache", "saved_cache"]


def saved_cache(cache: dict | None) -> dict:
    """The ``extra`` entries of a :class:`flexase.runtime.plant.PlantState` for ``cache``:
    ``jacobian`` (n, n) or None, ``lu_dh`` [s] or None, ``integrator`` (``eta``, ``stale``,
    ``Fv``, ``Fv_known``; lists, for JSON)."""
    cache = cache or {}
    carried = {k: cache[k] for k in ("eta", "stale") if k in cache}
    if cache.get("Fv") is not None:
        carried.update(Fv=cache["Fv"].tolist(), Fv_known=cache["Fv_known"].tolist())
    return {"jacobian": cache.get("J"), "lu_dh": cache.get("lu_dh") if cache.get("lu") is not None else None,
            "integrator": carried}


def restored_cache(extra: dict, condense: slice) -> dict:
    """A ``jacobian_cache`` from the ``extra`` of :func:`saved_cache` (``condense``: the lag
    states of the system, as ``integrate``'s); empty without a Jacobian."""
    jac, lu_dh = extra.get("jacobian"), extra.get("lu_dh")
    if jac is None:
        return {}
    cache = {"J": np.array(jac, float)}
    if lu_dh is not None:
        cache.update(lu_dh=float(lu_dh), lu=iteration_solver(cache["J"], float(lu_dh), condense))
    carried = extra.get("integrator") or {}
    cache.update({k: (float if k == "eta" else bool)(carried[k]) for k in ("eta", "stale") if k in carried})
    if carried.get("Fv") is not None:
        cache.update(Fv=np.array(carried["Fv"], float), Fv_known=np.array(carried["Fv_known"], bool))
    return cache
