"""Deformed shape from strains: integration of paper eq. 5 along the beams.

    T' = T (kappa~ + k0~),   r' = T (gamma + e)

Within an element the strains are replaced by their element mean (the mean of
the two Gauss-point values, which is the exact mean of the linear variation
in the exact beam element) and integrated in closed form with the SO(3)
exponential: exact for constant strain, O(h^2) otherwise (measured: modal
displacements from the strains agree with the FE shapes to about 1e-4).  The
integration runs over the tree of elements and rigid links from a root node
whose position and orientation are given.  Rigid links carry position and
orientation rigidly.

Optionally the derivative of every nodal orientation with respect to the
modal force amplitudes q2 is propagated along the same tree, as the local
rotation increment dpsi (T -> T exp(dpsi~)); dead loads need it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from flexase.errors import InputError
from flexase.structure.fem import skew
from flexase.structure.mesh import Mesh


def _so3_coefficients(theta):
    """sin(t)/t, (1-cos t)/t^2, (t-sin t)/t^3, with series near 0 (complex-step safe)."""
    small = np.real(theta) < 1e-4
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(t) / t)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (t - np.sin(t)) / t**3)
    return a, b, c


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation matrices exp(phi~) (..., 3, 3) of rotation vectors phi (..., 3)."""
    phi = np.asarray(phi, float)
    a, b, _ = _so3_coefficients(np.linalg.norm(phi, axis=-1))
    k = skew(phi)
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def so3_exp_integral(phi: np.ndarray) -> np.ndarray:
    """int_0^1 exp(t phi~) dt (..., 3, 3); analytic in phi (complex-step safe)."""
    phi = np.asarray(phi)
    _, b, c = _so3_coefficients(np.sqrt(np.einsum("...i,...i->...", phi, phi)))
    k = skew(phi)
    return np.eye(3) + b[..., None, None] * k + c[..., None, None] * (k @ k)


def so3_right_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_r(phi) (..., 3, 3): exp((phi + d)~) = exp(phi~) exp((J_r d)~) to first order."""
    phi = np.asarray(phi, float)
    _, b, c = _so3_coefficients(np.linalg.norm(phi, axis=-1))
    k = skew(phi)
    return np.eye(3) - b[..., None, None] * k + c[..., None, None] * (k @ k)


@dataclass(frozen=True)
class DeformedShape:
    """Positions (n_nodes, 3) [m] and orientations (n_nodes, 3, 3) (columns:
    deformed nodal axes in global components) of every node; when requested,
    ``dpsi_dq2`` (n_nodes, 3, Ne), the local rotation per unit q2
    (T -> T exp(dpsi~)), and ``dpos_dq2`` (n_nodes, 3, Ne) [m]."""

    positions: np.ndarray
    rotations: np.ndarray
    dpsi_dq2: np.ndarray | None = None
    dpos_dq2: np.ndarray | None = None


def traversal(mesh: Mesh, root: int) -> "StrainPath":
    """The assembly as a tree from ``root``: a :class:`StrainPath` (breadth-first
    order, the parent of every node and the constant geometry of each step)."""
    return StrainPath.from_mesh(mesh, root)


@dataclass(frozen=True)
class StrainPath:
    """The tree of elements and rigid links from a root node, prepared for
    integrating strains over all nodes at once.

    Every node ``b`` but the root is reached from its parent ``a`` by one step,
    whose pose update is ``T_b = T_a R``, ``r_b = r_a + T_a p``: for an element
    traversed forwards ``R = rel_a exp(phi~) rel_b``, ``p = rel_a chord``;
    backwards ``R = rel_a exp(phi~)^T rel_b``, ``p = -rel_a exp(phi~)^T chord``;
    for a rigid link ``R = rel_a``, ``p = offset``.  The poses of all nodes are
    the products of these updates along the paths from the root, formed by
    pointer jumping (each round composes every node's accumulated update with
    that of its current ancestor, doubling the covered path: ceil(log2 depth)
    rounds of batched 4x4 products instead of one Python step per node).

    Attributes
    ----------
    root : int
    n_nodes : int
    nodes : ndarray of int (n_nodes - 1,)
        Non-root nodes in breadth-first order.
    parents : ndarray of int (n_nodes - 1,)
        Parent of each of ``nodes``.
    element : ndarray of int (n_nodes - 1,)
        Element of each step (-1 for a rigid link).
    reverse : ndarray of bool (n_nodes - 1,)
        Element traversed from its end node to its start node.
    rel_a, rel_b : ndarray (n_nodes - 1, 3, 3)
        From the parent's nodal frame to the element frame, and from the
        element frame to the child's nodal frame (rigid link: ``rel_a`` the
        nodal-frame rotation, ``rel_b`` the identity).
    offset : ndarray (n_nodes - 1, 3)
        Rigid links: the child's offset in the parent's frame [m] (else 0).
    rounds : tuple of (ndarray, ndarray)
        Pointer-jumping schedule: per round, the nodes updated and their
        ancestors at that round.
    """

    root: int
    n_nodes: int
    nodes: np.ndarray
    parents: np.ndarray
    element: np.ndarray
    reverse: np.ndarray
    rel_a: np.ndarray
    rel_b: np.ndarray
    offset: np.ndarray
    rounds: tuple

    @classmethod
    def from_mesh(cls, mesh: Mesh, root: int) -> "StrainPath":
        """Breadth-first tree of ``mesh`` from ``root``.

        Raises
        ------
        flexase.errors.InputError
            If some node cannot be reached from ``root``.
        """
        adjacency: dict[int, list] = {}
        for e, (n0, n1) in enumerate(mesh.element_nodes):
            adjacency.setdefault(int(n0), []).append(("element", e, int(n1), False))
            adjacency.setdefault(int(n1), []).append(("element", e, int(n0), True))
        for r, link in enumerate(mesh.rigid_links):
            adjacency.setdefault(link.master, []).append(("rigid", r, link.slave, False))
            adjacency.setdefault(link.slave, []).append(("rigid", r, link.master, True))
        seen = {root}
        nodes, parents, element, reverse, rel_a, rel_b, offset = [], [], [], [], [], [], []
        frames = mesh.node_frames
        queue = deque([root])
        while queue:
            node = queue.popleft()
            for kind, index, other, backwards in adjacency.get(node, []):
                if other in seen:
                    continue
                seen.add(other)
                nodes.append(other)
                parents.append(node)
                if kind == "rigid":
                    element.append(-1)
                    reverse.append(False)
                    rel_a.append(frames[node].T @ frames[other])
                    rel_b.append(np.eye(3))
                    offset.append(frames[node].T @ (mesh.positions[other] - mesh.positions[node]))
                else:
                    ef = mesh.element_frames[index]
                    element.append(index)
                    reverse.append(backwards)
                    rel_a.append(frames[node].T @ ef)
                    rel_b.append(ef.T @ frames[other])
                    offset.append(np.zeros(3))
                queue.append(other)
        if len(seen) != mesh.n_nodes:
            raise InputError(f"the assembly is not connected: {mesh.n_nodes - len(seen)} nodes unreachable")
        n = mesh.n_nodes
        ancestor = np.arange(n)
        ancestor[nodes] = parents
        rounds = []
        while np.any(ancestor != root):
            active = np.flatnonzero(ancestor != root)
            rounds.append((active, ancestor[active].copy()))
            ancestor[active] = ancestor[ancestor[active]]
        as_array = np.array
        return cls(int(root), n, as_array(nodes, int), as_array(parents, int), as_array(element, int),
                   as_array(reverse, bool), np.array(rel_a).reshape(-1, 3, 3),
                   np.array(rel_b).reshape(-1, 3, 3), np.array(offset).reshape(-1, 3), tuple(rounds))

    def accumulate(self, values: np.ndarray, compose=None) -> np.ndarray:
        """Prefix products (``compose(ancestor_value, value)``) or, by default,
        prefix sums of per-node ``values`` (n_nodes, ...) along the tree
        from the root (whose entry must be the neutral element)."""
        out = np.array(values)
        for active, ancestor in self.rounds:
            out[active] = (out[ancestor] + out[active]) if compose is None else compose(out[ancestor], out[active])
        return out


def _element_updates(path: StrainPath, expo: np.ndarray, chord: np.ndarray):
    """Local pose updates (R (n, 4, 4) homogeneous, root = identity) of every node."""
    h = np.zeros((path.n_nodes, 4, 4))
    h[:, 3, 3] = 1.0
    h[path.root, :3, :3] = np.eye(3)
    elem = path.element >= 0
    nodes, el = path.nodes[elem], path.element[elem]
    rev = path.reverse[elem]
    e = expo[el]
    e = np.where(rev[:, None, None], np.swapaxes(e, -1, -2), e)
    rel_a = path.rel_a[elem]
    h[nodes, :3, :3] = rel_a @ e @ path.rel_b[elem]
    c = chord[el]
    c = np.where(rev[:, None], -np.einsum("eba,eb->ea", expo[el], c), c)
    h[nodes, :3, 3] = np.einsum("eab,eb->ea", rel_a, c)
    rigid = ~elem
    h[path.nodes[rigid], :3, :3] = path.rel_a[rigid]
    h[path.nodes[rigid], :3, 3] = path.offset[rigid]
    return h


def integrate_strains(mesh: Mesh, strain_gauss: np.ndarray, root: int,
                      root_position=None, root_rotation=None,
                      dstrain_dq2: np.ndarray | None = None, steps: StrainPath | None = None,
                      strain_mean: np.ndarray | None = None,
                      dstrain_mean: np.ndarray | None = None) -> DeformedShape:
    """Positions and orientations of all nodes from element strains.

    Parameters
    ----------
    mesh : Mesh
    strain_gauss : ndarray, shape (n_elements, 2, 6), or None with ``strain_mean``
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
    steps : StrainPath, optional
        A precomputed :func:`traversal` from ``root``.
    strain_mean, dstrain_mean : ndarray, optional
        The element means (n_elements, 6) and (Ne, n_elements, 6) of the
        Gauss-point strains, instead of ``strain_gauss`` / ``dstrain_dq2``.

    Returns
    -------
    DeformedShape
    """
    path = steps if steps is not None else traversal(mesh, root)
    if path.root != root:
        raise InputError(f"steps start at node {path.root}, not at the root {root}")
    mean = strain_gauss.mean(axis=1) if strain_mean is None else strain_mean
    lengths = mesh.element_lengths
    e1 = np.array([1.0, 0.0, 0.0])
    phi = lengths[:, None] * mean[:, 3:]
    expo, integral = _so3_exp_and_integral(phi)
    integral *= lengths[:, None, None]
    w = e1 + mean[:, :3]
    chord = np.einsum("eab,eb->ea", integral, w)
    h = path.accumulate(_element_updates(path, expo, chord), np.matmul)
    t_root = mesh.node_frames[root] if root_rotation is None else np.asarray(root_rotation, float)
    p_root = mesh.positions[root] if root_position is None else np.asarray(root_position, float)
    rot = t_root @ h[:, :3, :3]
    pos = p_root + h[:, :3, 3] @ t_root.T
    if dstrain_dq2 is None and dstrain_mean is None:
        return DeformedShape(pos, rot)
    dmean = dstrain_dq2.mean(axis=2) if dstrain_mean is None else dstrain_mean  # (Ne, n_el, 6)
    dpsi, dpos = _shape_derivatives(path, lengths, phi, w, integral, expo, chord, dmean, pos, rot)
    return DeformedShape(pos, rot, dpsi, dpos)


def _so3_exp_and_integral(phi: np.ndarray):
    """exp(phi~) and int_0^1 exp(t phi~) dt (..., 3, 3) of rotation vectors (..., 3)."""
    a, b, c = _so3_coefficients(np.linalg.norm(phi, axis=-1))
    k = skew(phi)
    k2 = k @ k
    eye = np.eye(3)
    return (eye + a[..., None, None] * k + b[..., None, None] * k2,
            eye + b[..., None, None] * k + c[..., None, None] * k2)


def _shape_derivatives(path, lengths, phi, w, integral, expo, chord, dmean, pos, rot):
    """dpsi/dq2 and dpos/dq2 (n_nodes, 3, Ne) of the strain-integrated shape.

    With global rotation increments d theta = T dpsi, each element adds its own
    rotation increment to the one it inherits, d theta_b = d theta_a + c_b
    (forwards: T_b,elem J_r(phi) dphi; backwards: -T_start J_r(-phi) dphi),
    and each step adds d r_b = d r_a + sign T_start dchord - (r_b - r_a) x
    d theta_start: both are prefix sums along the tree.
    """
    n_el = len(lengths)
    ne = dmean.shape[0]
    dphi = np.moveaxis(dmean[:, :, 3:], 0, -1) * lengths[:, None, None]  # (n_el, 3, Ne)
    # d chord / d phi by complex steps of the closed form (exact to round-off).
    dchord_dphi = np.zeros((n_el, 3, 3))
    for c in range(3):
        step = np.zeros(3, complex)
        step[c] = 1e-30j
        plus = np.einsum("eab,eb->ea", so3_exp_integral(phi + step), w)
        dchord_dphi[:, :, c] = lengths[:, None] * plus.imag / 1e-30
    dchord = dchord_dphi @ dphi + integral @ np.moveaxis(dmean[:, :, :3], 0, -1)  # (n_el, 3, Ne)
    nodes, parents = path.nodes, path.parents
    elem = path.element >= 0
    el = path.element[elem]
    rev = path.reverse[elem]
    t_a_elem = rot[parents[elem]] @ path.rel_a[elem]
    expo_e = expo[el]
    t_start = np.where(rev[:, None, None], t_a_elem @ np.swapaxes(expo_e, -1, -2), t_a_elem)
    jac = np.where(rev[:, None, None], -so3_right_jacobian(-phi[el]), so3_right_jacobian(phi[el]))
    t_turn = np.where(rev[:, None, None], t_start, t_a_elem @ expo_e)  # frame the increment is in
    dtheta = np.zeros((path.n_nodes, 3, ne))
    dtheta[nodes[elem]] = t_turn @ (jac @ dphi[el])
    dtheta = path.accumulate(dtheta)
    delta = np.zeros((path.n_nodes, 3))
    delta[nodes] = pos[nodes] - pos[parents]
    theta_start = dtheta[parents].copy()
    theta_start[elem] = np.where(rev[:, None, None], dtheta[nodes[elem]], dtheta[parents[elem]])
    dpos = np.zeros((path.n_nodes, 3, ne))
    dpos[nodes] = -np.cross(delta[nodes][:, :, None], theta_start, axis=1)
    sign = np.where(rev, -1.0, 1.0)
    dpos[nodes[elem]] += sign[:, None, None] * (t_start @ dchord[el])
    dpos = path.accumulate(dpos)
    dpsi = np.swapaxes(rot, -1, -2) @ dtheta
    return dpsi, dpos
