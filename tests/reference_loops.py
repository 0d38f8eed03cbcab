"""The strain integration of eq. 5 as it was first written: one Python step
per node along a breadth-first traversal, with the local rotation increments
propagated node by node.  Kept as an independent reference for the vectorised
:mod:`flexase.structure.recovery` (tests only)."""

from collections import deque

import numpy as np

from flexase.structure.fem import skew
from flexase.structure.recovery import DeformedShape, so3_exp, so3_exp_integral, so3_right_jacobian


def traversal_steps(mesh, root: int):
    """Breadth-first order of the assembly from ``root``.

    Returns a list of steps ``(kind, index, from_node, to_node, reverse,
    rel_a, rel_b, offset)`` with kind ``"element"`` or ``"rigid"`` and the
    constant geometry of the step: for an element, the rotations from the
    nodal frame of ``from_node`` to the element frame (``rel_a``) and from the
    element frame to the nodal frame of ``to_node`` (``rel_b``); for a rigid
    link, the nodal-frame rotation ``rel_a`` and the offset in the frame of
    ``from_node``.
    """
    adjacency: dict[int, list] = {}
    for e, (n0, n1) in enumerate(mesh.element_nodes):
        adjacency.setdefault(int(n0), []).append(("element", e, int(n1), False))
        adjacency.setdefault(int(n1), []).append(("element", e, int(n0), True))
    for r, link in enumerate(mesh.rigid_links):
        adjacency.setdefault(link.master, []).append(("rigid", r, link.slave, False))
        adjacency.setdefault(link.slave, []).append(("rigid", r, link.master, True))
    seen = {root}
    steps = []
    queue = deque([root])
    while queue:
        node = queue.popleft()
        for kind, index, other, reverse in adjacency.get(node, []):
            if other in seen:
                continue
            seen.add(other)
            frames = mesh.node_frames
            if kind == "rigid":
                rel_a, rel_b = frames[node].T @ frames[other], None
                offset = frames[node].T @ (mesh.positions[other] - mesh.positions[node])
            else:
                ef = mesh.element_frames[index]
                rel_a, rel_b, offset = frames[node].T @ ef, ef.T @ frames[other], None
            steps.append((kind, index, node, other, reverse, rel_a, rel_b, offset))
            queue.append(other)
    if len(seen) != mesh.n_nodes:
        raise ValueError(f"the assembly is not connected: {mesh.n_nodes - len(seen)} nodes unreachable")
    return steps


def integrate_strains_loop(mesh, strain_gauss: np.ndarray, root: int,
                      root_position=None, root_rotation=None,
                      dstrain_dq2: np.ndarray | None = None, steps=None) -> DeformedShape:
    """Positions and orientations of all nodes from element strains.

    Parameters
    ----------
    mesh : Mesh
    strain_gauss : ndarray, shape (n_elements, 2, 6)
        [gamma; kappa] at the Gauss points, element frames.
    root : int
        Node whose pose is given.
    root_position : ndarray (3,), optional
        Default: its undeformed position.
    root_rotation : ndarray (3, 3), optional
        Deformed nodal axes of the root; default its undeformed frame.
    dstrain_dq2 : ndarray, shape (Ne, n_elements, 2, 6), optional
        Strain per unit q2 (C phi2); if given, ``dpsi_dq2`` and ``dpos_dq2``
        are computed.
    steps : list, optional
        A precomputed :func:`traversal` from ``root``.

    Returns
    -------
    DeformedShape
    """
    n = mesh.n_nodes
    pos = np.zeros((n, 3))
    rot = np.zeros((n, 3, 3))
    pos[root] = mesh.positions[root] if root_position is None else root_position
    rot[root] = mesh.node_frames[root] if root_rotation is None else root_rotation
    mean = strain_gauss.mean(axis=1)
    lengths = mesh.element_lengths
    e1 = np.array([1.0, 0.0, 0.0])
    phi = lengths[:, None] * mean[:, 3:]
    expo = so3_exp(phi)
    integral = lengths[:, None, None] * so3_exp_integral(phi)
    chord = np.einsum("eab,eb->ea", integral, e1 + mean[:, :3])
    derivative = dstrain_dq2 is not None
    if derivative:
        dmean = dstrain_dq2.mean(axis=2)  # (Ne, ne, 6)
        ne = dmean.shape[0]
        dpsi = np.zeros((n, 3, ne))
        dpos = np.zeros((n, 3, ne))
        jac_fwd = so3_right_jacobian(phi)
        jac_rev = so3_right_jacobian(-phi)
        # d chord / d phi by complex steps of the closed form (exact to round-off).
        dchord_dphi = np.zeros((mesh.n_elements, 3, 3))
        w = e1 + mean[:, :3]
        for c in range(3):
            step = np.zeros(3, complex)
            step[c] = 1e-30j
            plus = np.einsum("eab,eb->ea", so3_exp_integral(phi + step), w)
            dchord_dphi[:, :, c] = lengths[:, None] * plus.imag / 1e-30
        # d chord / d q2 = dchord/dphi L dkappa + integral dgamma
        dchord = (np.einsum("eac,kec->eak", dchord_dphi, dmean[:, :, 3:] * lengths[None, :, None])
                  + np.einsum("eab,keb->eak", integral, dmean[:, :, :3]))
        dphi = np.moveaxis(dmean[:, :, 3:], 0, -1) * lengths[:, None, None]  # (ne_el, 3, Ne)
    for step in steps if steps is not None else traversal_steps(mesh, root):
        kind, index, a, b, reverse, rel_a, rel_b, offset_local = step
        if kind == "rigid":
            rot[b] = rot[a] @ rel_a
            pos[b] = pos[a] + rot[a] @ offset_local
            if derivative:
                dpsi[b] = rel_a.T @ dpsi[a]
                dpos[b] = dpos[a] - rot[a] @ (skew(offset_local) @ dpsi[a])
            continue
        t_a_elem = rot[a] @ rel_a  # element frame at the node we come from
        if not reverse:
            t_start = t_a_elem
            t_b_elem = t_start @ expo[index]
            pos[b] = pos[a] + t_start @ chord[index]
        else:
            t_start = t_a_elem @ expo[index].T
            t_b_elem = t_start
            pos[b] = pos[a] - t_start @ chord[index]
        rot[b] = t_b_elem @ rel_b
        if derivative:
            d_a_elem = rel_a.T @ dpsi[a]
            if not reverse:
                d_start = d_a_elem
                d_b_elem = expo[index].T @ d_a_elem + jac_fwd[index] @ dphi[index]
                sign = 1.0
            else:
                d_start = expo[index] @ d_a_elem - jac_rev[index] @ dphi[index]
                d_b_elem = d_start
                sign = -1.0
            dpsi[b] = rel_b.T @ d_b_elem
            dpos[b] = dpos[a] + sign * (t_start @ (dchord[index] - skew(chord[index]) @ d_start))
    if derivative:
        return DeformedShape(pos, rot, dpsi, dpos)
    return DeformedShape(pos, rot)
