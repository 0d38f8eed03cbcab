"""Model reduction of the linear aeroelastic model (paper Sec. III.B, IV.C).

Balanced truncation or residualisation (python-control ``balred``, which
splits off the unstable part, e.g. the phugoid, and keeps it whole), with the
channels scaled to their nominal sizes; the band limitation before it (a
spectral projection on the poles below a frequency); and the Hankel singular
values of the stable part (``hankel_singular_values`` refuses unstable systems).
"""

from __future__ import annotations

import numpy as np

from flexase.errors import InputError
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
    flexase.errors.InputError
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
            raise InputError(f"reference-node axis b{i + 1} = {frame[:, i].round(3)} is oblique to the "
                             "pitch axis: its rotation is neither symmetric nor antisymmetric")
    return np.array([i for i, name in enumerate(linear.state_names) if name not in drop])


def spectral_part(sys, keep):
    """The part of ``sys`` (a ``control.StateSpace``) on the poles selected by
    ``keep(re, im) -> bool``: the real Schur form sorted so that the kept poles come
    first, the coupling to the others removed by a Sylvester equation, the rest
    dropped.  The kept part has exactly the kept poles and their residues.

    Returns
    -------
    control.StateSpace
        With the inputs, outputs and feed-through of ``sys``; no states if none is kept.
    """
    import control
    import scipy.linalg as la

    a, b, c = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    d = np.asarray(sys.D)
    if len(a) == 0:
        return sys
    _, z, k = la.schur(a, output="real", sort=keep)
    if k == 0:
        return control.ss([], [], [], d)
    a_t = z.T @ a @ z
    tr = np.eye(len(a))
    if k < len(a):
        # Decouple the kept block from the rest: solve A11 X - X A22 = -A12.
        tr[:k, k:] = la.solve_sylvester(a_t[:k, :k], -a_t[k:, k:], -a_t[:k, k:])
    tinv = 2.0 * np.eye(len(a)) - tr  # the inverse of [[I, X], [0, I]]
    a_d = tinv @ a_t @ tr
    return control.ss(a_d[:k, :k], (tinv @ z.T @ b)[:k], (c @ z @ tr)[:, :k], d)


def band_limited(sys, band_rad_s: float):
    """:func:`spectral_part` of ``sys`` on its poles of modulus below ``band_rad_s``
    [rad/s] (all of them for ``inf``): drops the structural modes far above the
    controller's bandwidth, whose light damping would otherwise give them Hankel
    singular values that balanced truncation keeps."""
    if not np.isfinite(band_rad_s):
        return sys
    return spectral_part(sys, lambda re, im: np.hypot(re, im) < band_rad_s)


MARGINAL_POLE = 1e-12
"""Poles with ``|Re| <= MARGINAL_POLE * ||A||_1`` sit on the imaginary axis to round-off
(the rigid-body poles at zero: their computed real part falls on either side)."""


def stable_hankel_singular_values(sys) -> np.ndarray:
    """Hankel singular values of the asymptotically stable part of ``sys`` (a
    ``control.StateSpace``), descending; the unstable poles and those on the
    imaginary axis to round-off (:data:`MARGINAL_POLE`: a rigid-body pole at
    -1e-15 would make the Gramian's Lyapunov equation singular) have none."""
    import control

    a = np.asarray(sys.A)
    tol = MARGINAL_POLE * (np.linalg.norm(a, 1) if a.size else 0.0)
    stable = spectral_part(sys, lambda re, im: re < -tol)
    if stable.nstates == 0:
        return np.zeros(0)
    stable = control.ss(stable.A, stable.B, stable.C, np.zeros_like(np.asarray(stable.D)))
    hsv = np.asarray(control.hankel_singular_values(stable))
    return np.sort(hsv.real)[::-1]  # real by definition; a complex dtype carries only round-off


def scaled_balanced_reduction(sys, order: int, input_scale, output_scale, method: str = "truncate"):
    """:func:`balanced_reduction` of ``sys`` with its inputs multiplied by
    ``input_scale`` (n_in,) and its outputs divided by ``output_scale`` (n_out,) while
    balancing, so that every channel counts by its nominal size, then scaled back: the
    result has the inputs and outputs (and units) of ``sys``."""
    import control

    si = np.asarray(input_scale, float)
    so = np.asarray(output_scale, float)
    scaled = control.ss(sys.A, np.asarray(sys.B) * si, np.asarray(sys.C) / so[:, None],
                        np.asarray(sys.D) * si / so[:, None])
    red = balanced_reduction(scaled, order, method)
    return control.ss(red.A, np.asarray(red.B) / si, np.asarray(red.C) * so[:, None],
                      np.asarray(red.D) / si * so[:, None])


def balanced_reduction(sys, order: int, method: str = "truncate"):
    """Balanced reduction of ``sys`` to ``order`` states (the unstable part is
    kept whole and counts towards ``order``); ``method`` ``"truncate"`` or
    ``"matchdc"`` (residualisation, DC gain kept)."""
    import control

    n_unstable = int(np.sum(np.asarray(sys.poles()).real >= 0.0))
    if order <= n_unstable:
        raise InputError(f"reduced order {order} must exceed the {n_unstable} unstable poles")
    if order >= sys.nstates:
        return sys
    return control.balred(sys, order, method=method)
