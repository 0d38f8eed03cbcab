"""The compiled right-hand side and TR-BDF2 step of an
:class:`~flexase.dynamics.system.AeroelasticSystem`: the calls of the kernels of
:mod:`flexase.dynamics.kernels` and :mod:`flexase.dynamics.step_kernel` (loaded by
:mod:`flexase.dynamics.kernel_cache`) with the system's
:class:`~flexase.dynamics.kernel_arrays.KernelArrays`.  The system's numpy path
(``AeroelasticSystem._evaluate``) computes the same; the Jacobian and the shape
derivatives stay there.  Of the system this reads only public names: its
``kernel_arrays``, ``layout``, ``split``, ``gust_matrix`` and ``aero_amplitudes``.
"""

from __future__ import annotations

import numpy as np

from flexase.dynamics import kernel_cache
from flexase.dynamics.iteration_matrix import CondensedSolver
from flexase.dynamics.trbdf2 import GAMMA
from flexase.structure.recovery import DeformedShape

__all__ = ["CompiledRates", "fast_step"]


class CompiledRates:
    """Right-hand side and deformed shape of ``system`` by the numba kernels."""

    def __init__(self, system):
        self.system = system
        self.data = system.kernel_arrays
        self.rhs_arguments = self.data.rhs_arguments()  # of rhs_kernel after (x, u), built once

    @classmethod
    def of(cls, system) -> "CompiledRates | None":
        """The compiled rates of ``system``, or None without numba (or with ``FLEXASE_NUMBA=0``)."""
        return cls(system) if kernel_cache.load() is not None else None

    def shape(self, q2, quat, pos):
        """(positions (n_nodes, 3), rotations (n_nodes, 3, 3), x2 (E, 2, 6), strains
        (E, 2, 6)) by the compiled kernel."""
        d = self.data
        x2g = np.empty((d.n_elements, 2, 6))
        strain = np.empty((d.n_elements, 2, 6))
        positions = np.empty((d.n_nodes, 3))
        rotations = np.empty((d.n_nodes, 3, 3))
        kernel_cache.load().rhs.shape_kernel(q2, d.phi2, d.compliance, d.lengths, *d.path(), d.reference_node, quat,
                                             pos, x2g, strain, positions, rotations)
        return positions, rotations, x2g, strain

    def rhs(self, x, u, w):
        """dx/dt (see :meth:`AeroelasticSystem.rhs`)."""
        system = self.system
        d = self.data
        kernels = kernel_cache.load().rhs
        x = np.ascontiguousarray(x, dtype=float)
        u = d.no_inputs if u is None else np.ascontiguousarray(u, dtype=float)
        nc = d.n_controls
        if w is None or not d.gust or not np.asarray(w).any():
            return kernels.rhs_kernel(x, u, *self.rhs_arguments)
        q1, q2, qa, quat, pos = system.split(x)
        q1a = np.append(q1, d.airspeed) if d.freestream else q1
        dx = np.empty(d.size)
        positions, rotations, x2g, strain = self.shape(q2, quat, pos)
        q1g = system.gust_matrix(DeformedShape(positions, rotations), quat)[0]
        qstar = system.aero_amplitudes(q1, q1g @ np.asarray(w, dtype=float))
        kernels.rates_kernel(q1a, qstar, q2, qa, quat, u[:nc], u[nc:], *d.rates_arguments(), x2g, strain, rotations,
                             dx, d.i_q2, d.i_qa, d.i_quat)
        return dx


def fast_step(system, u, gust=None):
    """The ``fast_step`` of :func:`flexase.dynamics.integrate.integrate` for ``system``
    with the inputs ``u`` held, or None (no numba, ``FLEXASE_NUMBA=0``, or a system
    that does not run on the compiled kernels, e.g. the tensor path).

    Parameters
    ----------
    system : AeroelasticSystem
        Integrated alone (a state of its ``layout.size``, no servo or controller states).
    u : ndarray (system.n_inputs,)
        Control deflections [rad] then engine thrusts [N].
    gust : callable, optional
        ``w(t)`` (n_gust,) [m/s] of the run: the compiled step declines a step in
        which a gust acts at a stage time (t + gamma h or t + h); those take the
        Python path, whose right-hand side includes the gust.

    Returns
    -------
    callable or None
    """
    loaded = kernel_cache.load()
    if loaded is None or not system.compiled:
        return None
    data = system.kernel_arrays
    u = np.ascontiguousarray(u, dtype=float)
    rhs_args = data.rhs_arguments()
    size = data.size
    acts = gust is not None and data.gust
    trbdf2_step, ok = loaded.step.trbdf2_step, loaded.step.OK

    def step(t, x, fx, h, solve, eta, kappa, max_iter, rtol, atol):
        if not isinstance(solve, CondensedSolver) or x.shape[0] != size:
            return None
        if acts and (np.any(gust(t + GAMMA * h)) or np.any(gust(t + h))):
            return None
        status, x1, theta, eta_new, counts = trbdf2_step(x, fx, float(h), float(eta), float(kappa), int(max_iter),
                                                         float(rtol), float(atol), u, rhs_args, solve.arrays)
        if status != ok:
            return None
        return x1, float(theta), float(eta_new), (int(counts[0]), int(counts[1]), int(counts[2]))

    return step
