"""Normal modes of the beam assembly and their intrinsic (velocity/force) form.

:func:`normal_modes` solves the generalised eigenproblem K u = w^2 M u of the
constrained FE model.  For a free-flying model the six rigid-body modes are
built analytically about the centre of mass (translations along, rotations
about the principal axes) and every mode is mass-orthonormal.  For a model
symmetric about the global xz-plane every mode is labelled symmetric (+1) or
antisymmetric (-1); near-degenerate clusters are rotated to pure symmetry.

:func:`intrinsic_modes` turns displacement modes into the intrinsic modes of
the paper (eq. 2): phi1 = the mode shape as velocity [v; omega] in the local
frames (at nodes, and interpolated to the element Gauss points), and
phi2 = the internal resultants [f; m] of the mode divided by its frequency,
at the Gauss points.  With this scaling int phi1^T M phi1 = I and
int phi2^T C phi2 = I, and the linear modal equations are
q1' = -omega q2, q2' = omega q1 (for the elastic modes).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as la

from flexase.errors import BasisError, InputError
from flexase.structure.fem import GAUSS_POINTS, FEModel

MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
"""Reflection through the xz-plane of [u; theta] (rotations are pseudo-vectors)."""

RIGID_LABELS = ("lateral", "forward", "vertical", "pitch", "roll", "yaw")
"""Rigid-body modes in the order they are returned (paper's numbering:
mode 2 forward translation, 3 vertical, 4 pitch)."""


@dataclass(frozen=True)
class NormalModes:
    """Mass-orthonormal normal modes.

    Attributes
    ----------
    fe : FEModel
    omega : ndarray, shape (n,)
        Natural frequencies [rad/s], ascending; exactly 0 for rigid-body modes.
    shapes : ndarray, shape (6 n_nodes, n)
        Mode shapes in full global dofs, ``shapes.T @ M @ shapes = I``.
    rigid : ndarray of bool, shape (n,)
    symmetry : ndarray of int, shape (n,)
        +1 symmetric, -1 antisymmetric about the xz-plane, 0 if the model is
        not symmetric.
    centre_of_mass : ndarray, shape (3,)
        [m], global.
    """

    fe: FEModel
    omega: np.ndarray
    shapes: np.ndarray
    rigid: np.ndarray
    symmetry: np.ndarray
    centre_of_mass: np.ndarray

    @property
    def n_modes(self) -> int:
        return len(self.omega)

    def mode_types(self) -> list[str]:
        """One label per mode: ``rigid:<motion>``, ``symmetric``,
        ``antisymmetric`` or ``elastic`` (model without symmetry)."""
        labels = []
        rigid_count = 0
        for is_rigid, sym in zip(self.rigid, self.symmetry):
            if is_rigid:
                labels.append(f"rigid:{RIGID_LABELS[rigid_count]}")
                rigid_count += 1
            else:
                labels.append({1: "symmetric", -1: "antisymmetric"}.get(int(sym), "elastic"))
        return labels

    def select(self, n_elastic: int | None = None, symmetric_only: bool = False) -> "NormalModes":
        """All rigid-body modes plus the lowest ``n_elastic`` elastic modes
        (only symmetric ones if ``symmetric_only``).

        Raises
        ------
        flexase.errors.BasisError
            If fewer such modes exist than asked for, or no symmetry is known.
        """
        elastic = np.flatnonzero(~self.rigid)
        if symmetric_only:
            if not np.any(self.symmetry):
                raise BasisError("symmetric_only: the model is not symmetric about the xz-plane")
            elastic = elastic[self.symmetry[elastic] == 1]
        if n_elastic is None:
            n_elastic = len(elastic)
        if n_elastic > len(elastic):
            raise BasisError(f"asked for {n_elastic} elastic modes, only {len(elastic)} available")
        keep = np.concatenate([np.flatnonzero(self.rigid), elastic[:n_elastic]])
        return NormalModes(self.fe, self.omega[keep], self.shapes[:, keep], self.rigid[keep],
                           self.symmetry[keep], self.centre_of_mass)


def mirror_map(positions: np.ndarray, tol: float = 1e-6) -> np.ndarray | None:
    """Index of the mirror image (x, -y, z) of every node, or None if some
    node has no image."""
    scale = max(1.0, float(np.abs(positions).max()))
    target = positions * np.array([1.0, -1.0, 1.0])
    dist = np.linalg.norm(positions[None, :, :] - target[:, None, :], axis=2)
    image = dist.argmin(axis=1)
    if np.any(dist[np.arange(len(positions)), image] > tol * scale):
        return None
    return image


def _mirror(shapes: np.ndarray, image: np.ndarray) -> np.ndarray:
    n = len(image)
    u = shapes.reshape(n, 6, -1)
    return (u[image] * MIRROR[None, :, None]).reshape(shapes.shape)


def rigid_body_modes(fe: FEModel):
    """Six mass-orthonormal rigid-body modes about the centre of mass.

    Returns
    -------
    shapes : ndarray, shape (6 n_nodes, 6)
        In the order of :data:`RIGID_LABELS`.
    centre_of_mass : ndarray, shape (3,)
    """
    pos = fe.mesh.positions
    n = len(pos)

    def about(point):
        basis = np.zeros((n, 6, 6))
        for i in range(3):
            basis[:, i, i] = 1.0
            axis = np.eye(3)[i]
            basis[:, :3, 3 + i] = np.cross(axis, pos - point)
            basis[:, 3 + i, 3 + i] = 1.0
        return basis.reshape(6 * n, 6)

    origin = about(np.zeros(3))
    mrb = origin.T @ (fe.mass @ origin)
    total = mrb[0, 0]
    # M_rb[3:, :3] = m * skew(x_cm) for rotations about the origin.
    s = mrb[3:, :3] / total
    cm = np.array([s[2, 1], s[0, 2], s[1, 0]])
    basis = about(cm)
    mcm = basis.T @ (fe.mass @ basis)
    inertia, axes = la.eigh(mcm[3:, 3:])
    # Order principal axes as the global y (pitch), x (roll), z (yaw) axes.
    order = [int(np.argmax(np.abs(axes[k]))) for k in (1, 0, 2)]
    if len(set(order)) < 3:
        order = [1, 0, 2]
    rot = np.zeros((6 * n, 3))
    for col, k in enumerate(order):
        axis = axes[:, k] * np.sign(axes[np.argmax(np.abs(axes[:, k])), k])
        rot[:, col] = basis[:, 3:] @ axis / np.sqrt(inertia[k])
    trans = basis[:, [1, 0, 2]] / np.sqrt(total)
    return np.column_stack([trans, rot]), cm


class SingularStructure(InputError):
    """The normal modes of an FE model cannot be computed: a mechanism, a non-finite matrix
    (:func:`flexase.structure.build_structure` turns it into a ModelError naming the model)."""


class SingularMass(SingularStructure):
    """A free dof of the FE model has no mass or inertia (``dof``: its index among the free dofs)."""

    def __init__(self, dof: int):
        self.dof = dof
        super().__init__(f"mass matrix singular at free dof {dof}: every free translation needs mass and "
                         "every free rotation inertia")


def normal_modes(fe: FEModel, n_modes: int | None = None) -> NormalModes:
    """Lowest ``n_modes`` normal modes (all if None) of the FE model.

    Parameters
    ----------
    fe : FEModel
    n_modes : int, optional
        Number of modes, rigid-body modes included.

    Returns
    -------
    NormalModes

    Raises
    ------
    SingularMass
        If the mass matrix is singular (a free dof without inertia).
    SingularStructure
        If a free model does not have exactly six rigid-body modes (a mechanism), a clamped
        one has a zero-frequency mode, or the matrices are not finite.
    flexase.errors.BasisError
        More ``n_modes`` than the model has.
    """
    t = fe.reduction
    k = (t.T @ fe.stiffness @ t).toarray()
    m = (t.T @ fe.mass @ t).toarray()
    k = 0.5 * (k + k.T)
    m = 0.5 * (m + m.T)
    diag = np.diag(m)
    if np.any(diag <= 0.0):
        dof = int(np.flatnonzero(diag <= 0.0)[0])
        raise SingularMass(dof)
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(m))):
        raise SingularStructure("non-finite stiffness or mass matrix")
    lam, vec = la.eigh(k, m)
    shapes = t @ vec
    free = fe.free
    k_eig = la.eigvalsh(k)
    n_zero = int(np.sum(k_eig < 1e-12 * k_eig[-1]))
    image = mirror_map(fe.mesh.positions)
    cm = np.zeros(3)
    rigid = np.zeros(len(lam), bool)
    if free:
        if n_zero != 6:
            raise SingularStructure(f"free structure has {n_zero} zero-frequency modes, expected 6")
        rb, cm = rigid_body_modes(fe)
        elastic = shapes[:, 6:]
        elastic = elastic - rb @ (rb.T @ (fe.mass @ elastic))  # exact M-orthogonality
        elastic /= np.sqrt(np.einsum("ij,ij->j", elastic, fe.mass @ elastic))
        shapes = np.column_stack([rb, elastic])
        lam = np.concatenate([np.zeros(6), lam[6:]])
        rigid[:6] = True
    elif n_zero:
        raise SingularStructure(f"constrained structure has {n_zero} zero-frequency modes (a mechanism)")
    omega = np.sqrt(np.clip(lam, 0.0, None))
    symmetry = np.zeros(len(lam), int)
    if image is not None:
        shapes, symmetry = _symmetrise(fe, shapes, omega, rigid, image)
    if n_modes is not None:
        if n_modes > len(omega):
            raise BasisError(f"asked for {n_modes} modes, the model has {len(omega)}")
        sl = slice(0, n_modes)
        omega, shapes, rigid, symmetry = omega[sl], shapes[:, sl], rigid[sl], symmetry[sl]
    return NormalModes(fe, omega, shapes, rigid, symmetry, cm)


def _symmetrise(fe, shapes, omega, rigid, image, rel_gap=1e-5):
    """Rotate clusters of (nearly) equal frequency so that each mode is
    symmetric or antisymmetric; returns new shapes and symmetry labels.

    Degenerate pairs (e.g. equal bending stiffnesses) come out of the eigen-
    solver split by round-off, measured up to 1.3e-6 relative when the
    rotary inertia is tiny; ``rel_gap`` covers that with margin."""
    mirrored = _mirror(shapes, image)
    score_full = shapes.T @ (fe.mass @ mirrored)
    out = shapes.copy()
    symmetry = np.zeros(len(omega), int)
    i = 0
    while i < len(omega):
        j = i + 1
        while j < len(omega) and rigid[j] == rigid[i] and (
                rigid[i] or abs(omega[j] - omega[i]) <= rel_gap * max(omega[i], 1e-12)):
            j += 1
        block = score_full[i:j, i:j]
        if j - i == 1:
            s = block[0, 0]
            symmetry[i] = int(np.sign(s)) if abs(abs(s) - 1.0) < 1e-4 else 0
        elif not rigid[i]:
            vals, rot = la.eigh(0.5 * (block + block.T))
            order = np.argsort(-vals)
            out[:, i:j] = shapes[:, i:j] @ rot[:, order]
            symmetry[i:j] = [int(np.sign(v)) if abs(abs(v) - 1.0) < 1e-4 else 0 for v in vals[order]]
        else:
            symmetry[i:j] = [int(np.sign(s)) if abs(abs(s) - 1.0) < 1e-4 else 0
                             for s in np.diag(block)]
        i = j
    return out, symmetry


@dataclass(frozen=True)
class IntrinsicModes:
    """Intrinsic modes phi1 (velocities) and phi2 (resultants), paper eq. 2.

    Mode index j runs over all N modes (``q1``); the force modes exist for the
    elastic modes only (``q2`` has ``n_elastic`` entries, rigid-body modes carry
    no internal load).

    Attributes
    ----------
    omega : ndarray, shape (N,)
        [rad/s]; 0 for rigid-body modes.
    elastic : ndarray of int, shape (Ne,)
        Positions of the elastic modes among the N.
    phi1 : ndarray, shape (N, n_nodes, 6)
        [v; omega] per unit q1 at the nodes, nodal frames.
    phi1_gauss : ndarray, shape (N, n_elements, 2, 6)
        phi1 at the element Gauss points, element frames.
    phi2 : ndarray, shape (Ne, n_elements, 2, 6)
        [f; m] per unit q2 at the Gauss points, element frames [N, N m].
    gauss_weights : ndarray, shape (n_elements, 2)
        Quadrature weights [m].
    nodal_mass : ndarray, shape (n_nodes, 6, 6)
    compliance : ndarray, shape (n_elements, 6, 6)
    modes : NormalModes
    """

    omega: np.ndarray
    elastic: np.ndarray
    phi1: np.ndarray
    phi1_gauss: np.ndarray
    phi2: np.ndarray
    gauss_weights: np.ndarray
    nodal_mass: np.ndarray
    compliance: np.ndarray
    modes: NormalModes

    @property
    def n_modes(self) -> int:
        return len(self.omega)

    @property
    def n_elastic(self) -> int:
        return len(self.elastic)

    @cached_property
    def phi1_flat(self) -> np.ndarray:
        """phi1 as a matrix (N, 6 n_nodes)."""
        return np.ascontiguousarray(self.phi1).reshape(self.n_modes, -1)

    @cached_property
    def phi1_gauss_flat(self) -> np.ndarray:
        """phi1 at the Gauss points as a matrix (N, 12 n_elements)."""
        return np.ascontiguousarray(self.phi1_gauss).reshape(self.n_modes, -1)

    @cached_property
    def phi2_flat(self) -> np.ndarray:
        """phi2 as a matrix (Ne, 12 n_elements)."""
        return np.ascontiguousarray(self.phi2).reshape(self.n_elastic, self.phi1_gauss_flat.shape[1])

    def modal_mass(self) -> np.ndarray:
        """int phi1^T M phi1 ds (N, N), nodal quadrature."""
        p = np.einsum("nab,jnb->jna", self.nodal_mass, self.phi1)
        return np.einsum("jna,kna->jk", self.phi1, p)

    def modal_compliance(self) -> np.ndarray:
        """int phi2^T C phi2 ds (Ne, Ne), Gauss quadrature."""
        strain = np.einsum("eab,jegb->jega", self.compliance, self.phi2)
        return np.einsum("jega,kega,eg->jk", self.phi2, strain, self.gauss_weights)

    def linear_operators(self):
        """Lambda1 (N, Ne) and Lambda2 (Ne, N) of q1' = L1 q2, q2' = L2 q1."""
        lam2 = np.zeros((self.n_elastic, self.n_modes))
        lam2[np.arange(self.n_elastic), self.elastic] = self.omega[self.elastic]
        return -lam2.T, lam2


def intrinsic_modes(modes: NormalModes) -> IntrinsicModes:
    """Intrinsic velocity and force modes of a set of normal modes.

    Parameters
    ----------
    modes : NormalModes

    Returns
    -------
    IntrinsicModes
    """
    fe = modes.fe
    mesh = fe.mesh
    n_nodes = mesh.n_nodes
    u = modes.shapes.reshape(n_nodes, 2, 3, -1)  # node, (translation|rotation), xyz, mode
    phi1 = np.einsum("nia,nbim->mnba", mesh.node_frames, u).reshape(modes.n_modes, n_nodes, 6)
    u0 = u[mesh.element_nodes[:, 0]]
    u1 = u[mesh.element_nodes[:, 1]]
    gauss = np.stack([(1.0 - xi) * u0 + xi * u1 for xi in GAUSS_POINTS], axis=1)  # e, g, b, i, m
    phi1_gauss = np.einsum("eia,egbim->megba", mesh.element_frames, gauss)
    phi1_gauss = phi1_gauss.reshape(modes.n_modes, mesh.n_elements, 2, 6)
    elastic = np.flatnonzero(~modes.rigid)
    resultants = fe.element_resultants(modes.shapes[:, elastic])  # (ne, 2, 6, Ne)
    phi2 = np.moveaxis(resultants, -1, 0) / modes.omega[elastic][:, None, None, None]
    weights = 0.5 * np.repeat(mesh.element_lengths[:, None], 2, axis=1)
    phi1, phi1_gauss, phi2 = (np.ascontiguousarray(a) for a in (phi1, phi1_gauss, phi2))
    return IntrinsicModes(modes.omega.copy(), elastic, phi1, phi1_gauss, phi2, weights,
                          fe.nodal_mass, fe.element_compliance, modes)
