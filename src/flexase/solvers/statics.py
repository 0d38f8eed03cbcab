"""Nonlinear static solution of the modal equations (q1 = 0).

With q1 = 0 the force equation is satisfied identically and the velocity
equation reduces to

    R(q2) = Lambda1 q2 - Gamma2(q2, q2) + eta(q2) = 0,

where eta holds the static point loads projected on phi1.  Follower loads are
constant in the local frame; dead loads are turned into it through the
nodal orientation recovered by integrating the strains (eq. 5), so they make
eta depend on q2.  Newton's method with the analytic Jacobian (dead-load
derivative through :func:`flexase.structure.recovery.integrate_strains`),
a backtracking line search and load increments where needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.errors import InputError
from flexase.modal.couplings import evaluate_field, gamma2_nodal, l2_by_strain, l2_matrix
from flexase.solvers.newton import newton
from flexase.structure import Structure
from flexase.structure.fem import skew
from flexase.structure.modes import IntrinsicModes
from flexase.structure.recovery import DeformedShape, integrate_strains, traversal


@dataclass(frozen=True)
class NodalLoad:
    """A point load resolved to a node: ``force`` (3,) [N], ``moment`` (3,)
    [N m]; ``dead`` loads are fixed in global axes, the others fixed in the
    node's local axes (the vectors are given in those axes)."""

    node: int
    force: np.ndarray
    moment: np.ndarray
    dead: bool


def model_loads(structure: Structure, scale: float = 1.0) -> list[NodalLoad]:
    """The static loads of the model file, times ``scale``, resolved to nodes.

    A load given in the global frame but follower keeps its initial local
    components; a dead load given in the local frame keeps its initial global
    components.
    """
    out = []
    mesh = structure.mesh
    for load in structure.model.static_loads:
        node = mesh.node(load.node)
        frame = mesh.node_frames[node]
        f = scale * np.asarray(load.force, float)
        m = scale * np.asarray(load.moment, float)
        if load.follower and load.frame == "global":
            f, m = frame.T @ f, frame.T @ m
        elif not load.follower and load.frame == "local":
            f, m = frame @ f, frame @ m
        out.append(NodalLoad(node, f, m, dead=not load.follower))
    return out


@dataclass(frozen=True)
class StaticSolution:
    """Result of :func:`solve_static`.

    ``q2`` (Ne,) modal force amplitudes; ``shape`` the deformed geometry;
    ``residual`` the final max-norm of R relative to the load scale.
    """

    q2: np.ndarray
    shape: DeformedShape
    converged: bool
    iterations: int
    residual: float
    message: str


class StaticProblem:
    """R(q2) and its Jacobian for a clamped structure under point loads."""

    def __init__(self, structure: Structure, modes: IntrinsicModes, loads: list[NodalLoad]):
        if structure.fe.free:
            raise InputError("static solution needs a clamped model; a free-flying model is trimmed instead")
        if modes.n_elastic != modes.n_modes:
            raise InputError("static solution: every mode must be elastic")
        self.structure = structure
        self.modes = modes
        self.loads = loads
        mesh = structure.mesh
        self.root = int(structure.mesh.nodes(structure.model.clamped)[0])
        self.steps = traversal(mesh, self.root)
        self.unit_strain = np.einsum("eab,jegb->jega", modes.compliance, modes.phi2)
        self.omega = modes.omega[modes.elastic]

    def shape(self, q2: np.ndarray, with_derivative: bool = False) -> DeformedShape:
        strain = np.tensordot(q2, self.unit_strain, axes=(0, 0))
        return integrate_strains(self.structure.mesh, strain, self.root, steps=self.steps,
                                 dstrain_dq2=self.unit_strain if with_derivative else None)

    def residual(self, q2: np.ndarray, jacobian: bool = True):
        """R (N,) and, if asked, dR/dq2 (N, Ne)."""
        modes = self.modes
        n = modes.n_modes
        field = evaluate_field(modes, np.zeros(n), q2)
        res = -self.omega * q2 - gamma2_nodal(modes, field)
        dead = any(load.dead for load in self.loads)
        shape = self.shape(q2, with_derivative=jacobian and dead) if dead else None
        jac = None
        if jacobian:
            d = l2_by_strain(field.strain_gauss) + l2_matrix(field.x2_gauss) @ modes.compliance[:, None]
            d *= modes.gauss_weights[..., None, None]
            dphi2 = np.einsum("egab,kegb->kega", d, modes.phi2)
            jac = -modes.phi1_gauss.reshape(n, -1) @ dphi2.reshape(len(q2), -1).T
            jac[np.arange(n), np.arange(n)] -= self.omega
        for load in self.loads:
            phi = modes.phi1[:, load.node]  # (N, 6)
            if load.dead:
                t = shape.rotations[load.node]
                f_loc, m_loc = t.T @ load.force, t.T @ load.moment
                if jacobian:
                    dpsi = shape.dpsi_dq2[load.node]
                    jac += phi[:, :3] @ (skew(f_loc) @ dpsi) + phi[:, 3:] @ (skew(m_loc) @ dpsi)
            else:
                f_loc, m_loc = load.force, load.moment
            res = res + phi[:, :3] @ f_loc + phi[:, 3:] @ m_loc
        return res, jac


def solve_static(structure: Structure, modes: IntrinsicModes, loads: list[NodalLoad], *,
                 tol: float = 1e-10, max_iterations: int = 50, max_increments: int = 64,
                 q2_start: np.ndarray | None = None) -> StaticSolution:
    """Solve R(q2) = 0 under ``loads`` (Newton, line search, load increments).

    Parameters
    ----------
    structure : Structure
        A clamped structure.
    modes : IntrinsicModes
        The modal basis (all elastic).
    loads : list of NodalLoad
    tol : float
        Convergence: max |R| <= tol * (1 + max |R(0)|).

    Returns
    -------
    StaticSolution
        ``converged`` False (with a message) if Newton fails even with
        ``max_increments`` load increments; never a wrong answer silently.
    """
    q2 = np.zeros(modes.n_elastic) if q2_start is None else np.array(q2_start, float)
    total_iterations = 0
    scale_done, step = 0.0, 1.0
    problem = None
    ref = None
    while scale_done < 1.0 - 1e-12:
        target = min(1.0, scale_done + step)
        scaled = [NodalLoad(p.node, target * p.force, target * p.moment, p.dead) for p in loads]
        problem = StaticProblem(structure, modes, scaled)
        if ref is None:
            ref = 1.0 + np.abs(StaticProblem(structure, modes, loads).residual(np.zeros_like(q2), False)[0]).max()
        q_new, ok, its, _ = _newton(problem, q2, tol * ref, max_iterations)
        total_iterations += its
        if ok:
            q2, scale_done = q_new, target
            step = min(2.0 * step, 1.0)
        else:
            step *= 0.5
            if step < 1.0 / max_increments:
                shape = problem.shape(q2)
                return StaticSolution(q2, shape, False, total_iterations, np.nan,
                                      f"Newton failed at load factor {target:.4g} "
                                      f"(converged up to {scale_done:.4g})")
    res, _ = problem.residual(q2, jacobian=False)
    return StaticSolution(q2, problem.shape(q2), True, total_iterations,
                          float(np.abs(res).max() / ref), "converged")


def _newton(problem: StaticProblem, q2: np.ndarray, tol: float, max_iterations: int):
    return newton(problem.residual, q2, tol, max_iterations)
