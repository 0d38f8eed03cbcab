"""Model reduction of the linear aeroelastic model (paper Sec. III.B, IV.C).

Balanced truncation or residualisation (python-control ``balred``, which
splits off the unstable part, e.g. the phugoid, and keeps it whole), and the
Hankel singular values of the stable part (``hankel_singular_values``
refuses unstable systems).
"""

from __future__ import annotations

import numpy as np

from flexase.dynamics.system import AeroelasticSystem
from flexase.solvers.linear import LinearModel


def symmetric_states(system: AeroelasticSystem, linear: LinearModel) -> np.ndarray:
    """Indices of the linear states of the symmetric motion: every state but
    those of antisymmetric modes (velocities, forces, lag states) and the
    reference-node rotations about axes other than the pitch axis (global
    y); symmetric controls cannot reach them, so they are left out of a
    symmetric design model.

    Raises
    ------
    ValueError
        If a reference-node axis is oblique to global y (neither pitch nor
        roll/yaw), so its rotation has no symmetry.
    """
    modes = system.modes
    symmetry = modes.modes.symmetry
    anti = np.flatnonzero(symmetry == -1)
    if len(anti) == 0:
        return np.arange(len(linear.a))
    drop = {f"q1_{j + 1}" for j in anti}
    drop |= {f"q2_{j + 1}" for j in anti}
    drop |= {f"qa_{lag + 1}_{j + 1}" for lag in range(system.layout.n_lag) for j in anti}
    frame = system.structure.mesh.node_frames[system.reference_node]
    for i in range(3):
        along_y = abs(frame[1, i])
        if along_y < 1e-6:
            drop.add(f"Psi{i + 1}")  # roll or yaw axis
        elif along_y < 1.0 - 1e-6:
            raise ValueError(f"reference-node axis b{i + 1} = {frame[:, i].round(3)} is oblique to the "
                             "pitch axis: its rotation is neither symmetric nor antisymmetric")
    return np.array([i for i, name in enumerate(linear.state_names) if name not in drop])


def stable_hankel_singular_values(sys) -> np.ndarray:
    """Hankel singular values of the stable part of ``sys`` (a
    ``control.StateSpace``), descending; the unstable poles (count them with
    ``np.sum(sys.poles().real >= 0)``) have none."""
    import control
    import scipy.linalg as la

    a, b, c = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    t, z, sdim = la.schur(a, output="real", sort="lhp")
    k = sdim
    if k == 0:
        return np.zeros(0)
    a_t = z.T @ a @ z
    # Decouple the stable block from the unstable one: solve A11 X - X A22 = -A12.
    if k < len(a):
        x = la.solve_sylvester(a_t[:k, :k], -a_t[k:, k:], -a_t[:k, k:])
        tr = np.eye(len(a))
        tr[:k, k:] = x
        tinv = np.eye(len(a))
        tinv[:k, k:] = -x
    else:
        tr = tinv = np.eye(len(a))
    a_d = tinv @ a_t @ tr
    b_d = tinv @ z.T @ b
    c_d = c @ z @ tr
    stable = control.ss(a_d[:k, :k], b_d[:k], c_d[:, :k], np.zeros((c.shape[0], b.shape[1])))
    hsv = np.asarray(control.hankel_singular_values(stable))
    return np.sort(hsv.real)[::-1]  # real by definition; a complex dtype carries only round-off


def balanced_reduction(sys, order: int, method: str = "truncate"):
    """Balanced reduction of ``sys`` to ``order`` states (the unstable part is
    kept whole and counts towards ``order``); ``method`` ``"truncate"`` or
    ``"matchdc"`` (residualisation, DC gain kept)."""
    import control

    n_unstable = int(np.sum(np.asarray(sys.poles()).real >= 0.0))
    if order <= n_unstable:
        raise ValueError(f"reduced order {order} must exceed the {n_unstable} unstable poles")
    if order >= sys.nstates:
        return sys
    return control.balred(sys, order, method=method)
