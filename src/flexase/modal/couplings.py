"""Structural modal couplings of the intrinsic beam equations (paper eq. 3, 26).

Projecting the intrinsic equations (eq. 1) on the intrinsic modes gives

    q1' = Lambda1 q2 - Gamma1(q1, q1) - Gamma2(q2, q2) + eta
    q2' = Lambda2 q1 + Gamma3(q1, q2)

(A1 = A2 = I by the normalisation of :mod:`flexase.structure.modes`), with

    Gamma1_jkl = sum_nodes  phi1_j^T L1(phi1_k) M phi1_l
    Gamma2_jkl = sum_gauss  w phi1_j^T L2(phi2_k) C phi2_l
    Gamma3_jkl = Gamma2_kjl = sum_gauss w phi2_j^T L1(phi1_k)^T C phi2_l.

The same quadratures evaluated point by point (:func:`gamma1_nodal` and
friends) give the identical products in O(N n_points) operations instead of
O(N^3): the nodal path simulates, the tensors are the analysis objects.

Energy: x1^T L1(x1) M x1 = 0 and x1^T L2(x2) C x2 = x2^T L1(x1)^T C x2 hold
pointwise, so with no external load 1/2|q1|^2 + 1/2|q2|^2 is conserved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.structure.fem import GAUSS_POINTS, skew
from flexase.structure.modes import IntrinsicModes


def l1_apply(x1: np.ndarray, y: np.ndarray) -> np.ndarray:
    """L1(x1) y for x1 = [v; w], y = [a; b] (..., 6): [w x a; v x a + w x b]."""
    v, w = x1[..., :3], x1[..., 3:]
    a, b = y[..., :3], y[..., 3:]
    return np.concatenate([np.cross(w, a), np.cross(v, a) + np.cross(w, b)], axis=-1)


def l1t_apply(x1: np.ndarray, y: np.ndarray) -> np.ndarray:
    """L1(x1)^T y (..., 6): [a x w + b x v; b x w]."""
    v, w = x1[..., :3], x1[..., 3:]
    a, b = y[..., :3], y[..., 3:]
    return np.concatenate([np.cross(a, w) + np.cross(b, v), np.cross(b, w)], axis=-1)


def l2_apply(x2: np.ndarray, y: np.ndarray) -> np.ndarray:
    """L2(x2) y for x2 = [f; m], y = [a; b] (..., 6): [f x b; f x a + m x b]."""
    f, m = x2[..., :3], x2[..., 3:]
    a, b = y[..., :3], y[..., 3:]
    return np.concatenate([np.cross(f, b), np.cross(f, a) + np.cross(m, b)], axis=-1)


def l1_matrix(x1: np.ndarray) -> np.ndarray:
    """L1(x1) as matrices (..., 6, 6)."""
    out = np.zeros(x1.shape[:-1] + (6, 6))
    wx = skew(x1[..., 3:])
    out[..., :3, :3] = wx
    out[..., 3:, :3] = skew(x1[..., :3])
    out[..., 3:, 3:] = wx
    return out


def l2_matrix(x2: np.ndarray) -> np.ndarray:
    """L2(x2) as matrices (..., 6, 6)."""
    out = np.zeros(x2.shape[:-1] + (6, 6))
    fx = skew(x2[..., :3])
    out[..., :3, 3:] = fx
    out[..., 3:, :3] = fx
    out[..., 3:, 3:] = skew(x2[..., 3:])
    return out


def l2_by_strain(strain: np.ndarray) -> np.ndarray:
    """Matrix of a -> L2(a) strain (..., 6, 6): [[-kappa~, 0], [-gamma~, -kappa~]]
    for strain = [gamma; kappa] (the derivative of L2(x2) C x2 in its first x2)."""
    out = np.zeros(strain.shape[:-1] + (6, 6))
    kx = skew(strain[..., 3:])
    out[..., :3, :3] = -kx
    out[..., 3:, :3] = -skew(strain[..., :3])
    out[..., 3:, 3:] = -kx
    return out


@dataclass(frozen=True)
class StructuralField:
    """Point values of a modal state: x1 at nodes (n_nodes, 6), x1 and x2 and
    the strains C x2 at the Gauss points (n_elements, 2, 6)."""

    x1_nodes: np.ndarray
    x1_gauss: np.ndarray
    x2_gauss: np.ndarray
    strain_gauss: np.ndarray


def evaluate_field(modes: IntrinsicModes, q1: np.ndarray, q2: np.ndarray) -> StructuralField:
    """Intrinsic variables at the quadrature points for q1 (N,), q2 (Ne,)."""
    n_nodes, n_el = modes.phi1.shape[1], modes.phi1_gauss.shape[1]
    x1n = (q1 @ modes.phi1_flat).reshape(n_nodes, 6)
    x1g = (q1 @ modes.phi1_gauss_flat).reshape(n_el, 2, 6)
    x2g = (q2 @ modes.phi2_flat).reshape(n_el, 2, 6) if modes.n_elastic else np.zeros((n_el, 2, 6))
    strain = np.einsum("eab,egb->ega", modes.compliance, x2g)
    return StructuralField(x1n, x1g, x2g, strain)


def gamma1_nodal(modes: IntrinsicModes, field: StructuralField) -> np.ndarray:
    """Gamma1(q1, q1) (N,) by nodal quadrature."""
    momentum = np.einsum("nab,nb->na", modes.nodal_mass, field.x1_nodes)
    g = l1_apply(field.x1_nodes, momentum)
    return modes.phi1_flat @ g.ravel()


def gamma2_nodal(modes: IntrinsicModes, field: StructuralField) -> np.ndarray:
    """Gamma2(q2, q2) (N,) by Gauss quadrature."""
    h = l2_apply(field.x2_gauss, field.strain_gauss) * modes.gauss_weights[..., None]
    return modes.phi1_gauss_flat @ h.ravel()


def gamma3_nodal(modes: IntrinsicModes, field: StructuralField) -> np.ndarray:
    """Gamma3(q1, q2) (Ne,) by Gauss quadrature."""
    h = l1t_apply(field.x1_gauss, field.strain_gauss) * modes.gauss_weights[..., None]
    return modes.phi2_flat @ h.ravel()


@dataclass(frozen=True)
class CouplingTensors:
    """The structural coupling tensors.

    Attributes
    ----------
    gamma1 : ndarray, shape (N, N, N)
    gamma2 : ndarray, shape (N, Ne, Ne)
    lambda1 : ndarray, shape (N, Ne)
    lambda2 : ndarray, shape (Ne, N)
    a1, a2 : ndarray, shapes (N, N), (Ne, Ne)
        Modal mass and compliance (identities up to round-off).
    """

    gamma1: np.ndarray
    gamma2: np.ndarray
    lambda1: np.ndarray
    lambda2: np.ndarray
    a1: np.ndarray
    a2: np.ndarray

    @property
    def gamma3(self) -> np.ndarray:
        """Gamma3_jkl = Gamma2_kjl, shape (Ne, N, Ne) (a view)."""
        return self.gamma2.transpose(1, 0, 2)

    def rates(self, q1: np.ndarray, q2: np.ndarray, eta: np.ndarray | None = None):
        """Structural q1', q2' by the tensors (the reference path), with
        A1 = A2 = I as in :func:`structural_rates` (the normalisation makes
        them identities to round-off: see ``a1``, ``a2``)."""
        n = len(q1)
        dq1 = self.lambda1 @ q2 - self.gamma1.reshape(n, -1) @ np.outer(q1, q1).ravel() \
            - self.gamma2.reshape(n, -1) @ np.outer(q2, q2).ravel()
        if eta is not None:
            dq1 = dq1 + eta
        g3 = self.gamma3
        dq2 = self.lambda2 @ q1 + g3.reshape(len(q2), -1) @ np.outer(q1, q2).ravel()
        return dq1, dq2


def coupling_tensors(modes: IntrinsicModes) -> CouplingTensors:
    """Compute Gamma1, Gamma2, Lambda1, Lambda2, A1, A2 of ``modes``.

    Cost O(N^3 n_points): a one-off analysis computation (seconds for N = 100,
    minutes for N = 300).
    """
    n, ne = modes.n_modes, modes.n_elastic
    phi1 = modes.phi1.reshape(n, -1)
    momentum = np.einsum("nab,lnb->lna", modes.nodal_mass, modes.phi1)
    gamma1 = np.empty((n, n, n))
    for k in range(n):
        g = l1_apply(modes.phi1[k][None], momentum)  # (l, nodes, 6)
        gamma1[:, k, :] = phi1 @ g.reshape(n, -1).T
    phi1g = modes.phi1_gauss.reshape(n, -1)
    strain = np.einsum("eab,legb->lega", modes.compliance, modes.phi2) * modes.gauss_weights[None, ..., None]
    gamma2 = np.empty((n, ne, ne))
    for k in range(ne):
        h = l2_apply(modes.phi2[k][None], strain)
        gamma2[:, k, :] = phi1g @ h.reshape(ne, -1).T
    lambda1, lambda2 = modes.linear_operators()
    return CouplingTensors(gamma1, gamma2, lambda1, lambda2, modes.modal_mass(), modes.modal_compliance())


def structural_rates(modes: IntrinsicModes, q1: np.ndarray, q2: np.ndarray, eta=None):
    """Structural q1', q2' by the nodal path (A1 = A2 = I).

    Parameters
    ----------
    q1 : ndarray, shape (N,)
    q2 : ndarray, shape (Ne,)
    eta : ndarray, shape (N,), optional
        Modal external load.

    Returns
    -------
    dq1 : ndarray, shape (N,)
    dq2 : ndarray, shape (Ne,)
    """
    field = evaluate_field(modes, q1, q2)
    omega_e = modes.omega[modes.elastic]
    dq1 = -gamma1_nodal(modes, field) - gamma2_nodal(modes, field)
    dq1[modes.elastic] -= omega_e * q2
    if eta is not None:
        dq1 = dq1 + eta
    dq2 = omega_e * q1[modes.elastic] + gamma3_nodal(modes, field)
    return dq1, dq2


def _bilinear_tensor(apply, n_x: int) -> np.ndarray:
    """T (n_x * 6, n_out) with ``apply(x, y) = (x outer y).ravel() @ T`` for a
    bilinear ``apply`` of x (n_x,) and y (6,)."""
    eye_x, eye_y = np.eye(n_x), np.eye(6)
    return np.array([apply(eye_x[a], eye_y[b]) for a in range(n_x) for b in range(6)])


def _both_gauss_terms(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """[L2(x2) y, L1(x1)^T y] for x = [x2; x1] (12,)."""
    return np.concatenate([l2_apply(x[:6], y), l1t_apply(x[6:], y)])


L1_TENSOR = _bilinear_tensor(l1_apply, 6)
"""(36, 6): ``l1_apply(x1, y) = (x1 outer y).ravel() @ L1_TENSOR``."""
GAUSS_TENSOR = _bilinear_tensor(_both_gauss_terms, 12)
"""(72, 12): [L2(x2) y, L1(x1)^T y] = ([x2; x1] outer y).ravel() @ GAUSS_TENSOR."""


def bilinear(x: np.ndarray, y: np.ndarray, tensor: np.ndarray) -> np.ndarray:
    """Pointwise bilinear form (P, n_out) of x (P, n_x) and y (P, n_y):
    ``(x outer y).ravel() @ tensor`` per point (one product and one matrix
    product for all points, instead of cross products component by component)."""
    return (x[:, :, None] * y[:, None, :]).reshape(len(x), -1) @ tensor


def gauss_interpolation(modes: IntrinsicModes) -> np.ndarray:
    """A (n_elements, 12, 12): x1 at an element's two Gauss points (element
    frames) from x1 at its two nodes (nodal frames), ``x1_gauss[e] =
    A[e] @ [x1(node0); x1(node1)]`` (the linear interpolation of the global
    nodal motion that defines ``phi1_gauss``)."""
    mesh = modes.modes.fe.mesh
    ends = mesh.element_nodes
    a = np.zeros((mesh.n_elements, 2, 6, 2, 6))
    for k in range(2):
        rot = np.einsum("eia,eib->eab", mesh.element_frames, mesh.node_frames[ends[:, k]])  # E^T N_k
        for g, xi in enumerate(GAUSS_POINTS):
            weight = xi if k == 1 else 1.0 - xi
            a[:, g, :3, k, :3] = a[:, g, 3:, k, 3:] = weight * rot
    return a.reshape(mesh.n_elements, 12, 12)


class NodalCouplings:
    """The quadratic structural terms of eq. 34 and their derivatives by
    quadrature at nodes and Gauss points, with every map prepared once.

    x1 at the Gauss points is interpolated from the nodes (the definition of
    phi1_gauss, :func:`gauss_interpolation`), and Gauss-point loads go back to
    the nodes by the transposed interpolation, so an evaluation needs one
    product with phi1 each way (x1 at the nodes, and Gamma1 + Gamma2 together
    with any other nodal load) and one with phi2 each way (x2 at the Gauss
    points, Gamma3); the pointwise products are :func:`bilinear` forms.

    Parameters
    ----------
    modes : IntrinsicModes
        The basis (velocity modes may include a prescribed freestream mode).
    """

    def __init__(self, modes: IntrinsicModes):
        import scipy.sparse as sp

        self.modes = modes
        mesh = modes.modes.fe.mesh
        self.n_nodes, self.n_elements = mesh.n_nodes, mesh.n_elements
        self.phi1 = modes.phi1_flat  # (Na, 6 n_nodes)
        self.phi2 = modes.phi2_flat  # (Ne, 12 n_elements)
        self.nodal_mass = modes.nodal_mass
        self.compliance = np.ascontiguousarray(np.broadcast_to(
            modes.compliance[:, None], (self.n_elements, 2, 6, 6)))
        self.weights = modes.gauss_weights
        interpolation = gauss_interpolation(modes)
        ends = np.asarray(mesh.element_nodes)
        cols = np.repeat((ends[:, :, None] * 6 + np.arange(6)).reshape(-1, 1, 12), 12, axis=1)
        rows = np.repeat(np.arange(12 * self.n_elements).reshape(-1, 12, 1), 12, axis=2)
        self.to_gauss = sp.csr_matrix((interpolation.ravel(), (rows.ravel(), cols.ravel())),
                                      shape=(12 * self.n_elements, 6 * self.n_nodes))
        self.to_nodes = self.to_gauss.T.tocsr()
        # Mode shapes point by point, for the Jacobian blocks.
        self.phi1_by_node = np.ascontiguousarray(modes.phi1.transpose(1, 2, 0))  # (n_nodes, 6, Na)
        self.phi1_by_gauss = np.ascontiguousarray(modes.phi1_gauss.transpose(1, 2, 3, 0))  # (E, 2, 6, Na)
        self.phi2_by_gauss = np.ascontiguousarray(modes.phi2.transpose(1, 2, 3, 0))  # (E, 2, 6, Ne)

    def strains(self, q2: np.ndarray):
        """x2 [f; m] and the strains C x2 at the Gauss points (n_elements, 2, 6)."""
        e = self.n_elements
        x2g = (q2 @ self.phi2).reshape(e, 2, 6) if len(q2) else np.zeros((e, 2, 6))
        return x2g, np.einsum("egab,egb->ega", self.compliance, x2g)

    def velocities(self, q1: np.ndarray) -> np.ndarray:
        """x1 at the nodes (..., n_nodes, 6) of amplitudes q1 (..., Na)."""
        return (q1 @ self.phi1).reshape(q1.shape[:-1] + (self.n_nodes, 6))

    def field(self, q1: np.ndarray, q2: np.ndarray) -> StructuralField:
        """The :class:`StructuralField` of q1 (Na,), q2 (Ne,)."""
        x1n = self.velocities(q1)
        x2g, strain = self.strains(q2)
        return StructuralField(x1n, (self.to_gauss @ x1n.ravel()).reshape(x2g.shape), x2g, strain)

    def loads(self, x1_nodes: np.ndarray, x2_gauss: np.ndarray, strain: np.ndarray):
        """Nodal load (n_nodes, 6) whose projection ``phi1 @ load.ravel()`` is
        Gamma1(q1, q1) + Gamma2(q2, q2), and Gamma3(q1, q2) (Ne,)."""
        momentum = np.einsum("nab,nb->na", self.nodal_mass, x1_nodes)
        gamma1 = bilinear(x1_nodes, momentum, L1_TENSOR)
        x1g = (self.to_gauss @ x1_nodes.ravel()).reshape(x2_gauss.shape)
        weighted = (strain * self.weights[..., None]).reshape(-1, 6)
        both = bilinear(np.concatenate([x2_gauss, x1g], axis=-1).reshape(-1, 12), weighted, GAUSS_TENSOR)
        gamma2 = (self.to_nodes @ np.ascontiguousarray(both[:, :6]).ravel()).reshape(self.n_nodes, 6)
        gamma3 = self.phi2 @ both[:, 6:].ravel() if len(self.phi2) else np.zeros(0)
        return gamma1 + gamma2, gamma3

    def jacobian_blocks(self, field: StructuralField, n: int):
        """Derivatives of the quadratic terms, for the first ``n`` velocity modes:
        d(Gamma1 + Gamma2)/dq1 (n, n), /dq2 (n, Ne), dGamma3/dq1 (Ne, n), /dq2 (Ne, Ne)."""
        ne = self.phi2.shape[0]
        e = self.n_elements
        # Gamma1: d/dx1 of L1(x1) M x1 = L1(x1) M + [a -> L1(a) M x1].
        momentum = np.einsum("nab,nb->na", self.nodal_mass, field.x1_nodes)
        d1 = l1_matrix(field.x1_nodes) @ self.nodal_mass + _l1_by_vector(momentum)
        phi1 = self.phi1[:n]
        j11 = phi1 @ (d1 @ self.phi1_by_node[:, :, :n]).reshape(-1, n)
        phi1g = self.modes.phi1_gauss_flat[:n]
        wts = self.weights[..., None, None]
        # Gamma2: d/dx2 of L2(x2) C x2; Gamma3: L1(x1)^T C x2 in x1 and in x2.
        d2 = (l2_matrix(field.x2_gauss) @ self.compliance + l2_by_strain(field.strain_gauss)) * wts
        d3x = _l1t_by_vector(field.strain_gauss) * wts
        d3q = np.swapaxes(l1_matrix(field.x1_gauss), -1, -2) @ self.compliance * wts
        j12 = phi1g @ (d2 @ self.phi2_by_gauss).reshape(12 * e, ne)
        j21 = self.phi2 @ (d3x @ self.phi1_by_gauss[..., :n]).reshape(12 * e, n)
        j22 = self.phi2 @ (d3q @ self.phi2_by_gauss).reshape(12 * e, ne)
        return j11, j12, j21, j22


def _l1_by_vector(p: np.ndarray) -> np.ndarray:
    """Matrix of a -> L1(a) p, (..., 6, 6): [[0, -pv~], [-pv~, -pw~]]."""
    out = np.zeros(p.shape[:-1] + (6, 6))
    pv, pw = skew(p[..., :3]), skew(p[..., 3:])
    out[..., :3, 3:] = -pv
    out[..., 3:, :3] = -pv
    out[..., 3:, 3:] = -pw
    return out


def _l1t_by_vector(y: np.ndarray) -> np.ndarray:
    """Matrix of a -> L1(a)^T y, (..., 6, 6): [[yb~, ya~], [0, yb~]]."""
    out = np.zeros(y.shape[:-1] + (6, 6))
    ya, yb = skew(y[..., :3]), skew(y[..., 3:])
    out[..., :3, :3] = yb
    out[..., :3, 3:] = ya
    out[..., 3:, 3:] = yb
    return out
