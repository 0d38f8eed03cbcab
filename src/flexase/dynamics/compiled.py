"""The compiled right-hand side of an :class:`~flexase.dynamics.system.AeroelasticSystem`:
its arrays laid out for :mod:`flexase.dynamics.kernels` and the calls of the two
kernels (the system's numpy path, ``AeroelasticSystem._evaluate``, computes the
same; the Jacobian and the shape derivatives stay there)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.dynamics import kernels
from flexase.dynamics import kinematics as kin
from flexase.structure.recovery import DeformedShape


class CompiledRates:
    """Right-hand side and deformed shape of ``system`` by the numba kernels."""

    def __init__(self, system):
        self.system = system
        self.data = d = kernel_data(system)
        lay, path = system.layout, system._path
        # the arguments of rhs_kernel after (x, u), looked up once
        self._rhs_constants = (d.n_controls, float(system.airspeed), bool(system.freestream), d.phi1, d.phi2,
                               lay.n_modes, d.omega_e, d.elastic, d.phi1_ref, d.thrust, d.nodal_mass,
                               d.mass_translation, d.g0, d.weights, d.ends, d.element_turn, d.gauss_shape,
                               d.strip_nodes, d.turn, d.quadratic, d.control, d.lag, d.lag_weights, d.lag_rates,
                               d.kappa_phi, d.control_map, kin.NORM_GAIN, d.reference_node, d.compliance,
                               d.lengths, path.nodes, path.parents, path.element, path.reverse, path.rel_a,
                               path.rel_b, path.offset, lay.q2.start, lay.qa.start, lay.quat.start)

    @classmethod
    def of(cls, system) -> "CompiledRates | None":
        """The compiled rates of ``system``, or None without numba (or with ``FLEXASE_NUMBA=0``)."""
        return cls(system) if kernels.compiled() is not None else None

    def shape(self, q2, quat, pos):
        """(positions (n_nodes, 3), rotations (n_nodes, 3, 3), x2 (E, 2, 6), strains
        (E, 2, 6)) by the compiled kernel."""
        d = self.data
        path = self.system._path
        x2g = np.empty((d.n_elements, 2, 6))
        strain = np.empty((d.n_elements, 2, 6))
        positions = np.empty((d.n_nodes, 3))
        rotations = np.empty((d.n_nodes, 3, 3))
        kernels.shape_kernel(q2, d.phi2, d.compliance, d.lengths, path.nodes, path.parents, path.element,
                             path.reverse, path.rel_a, path.rel_b, path.offset, d.reference_node, quat, pos, x2g,
                             strain, positions, rotations)
        return positions, rotations, x2g, strain

    def rhs(self, x, u, w):
        """dx/dt (see :meth:`AeroelasticSystem.rhs`)."""
        system = self.system
        lay = system.layout
        d = self.data
        x = np.ascontiguousarray(x, dtype=float)
        u = d.no_inputs if u is None else np.ascontiguousarray(u, dtype=float)
        nc = d.n_controls
        if w is None or not d.gust or not np.asarray(w).any():
            return kernels.rhs_kernel(x, u, *self._rhs_constants)
        q1, q2, qa, quat, pos = system.split(x)
        q1a = np.append(q1, system.airspeed) if system.freestream else q1
        dx = np.empty(lay.size)
        positions, rotations, x2g, strain = self.shape(q2, quat, pos)
        q1g = system.gust_matrix(DeformedShape(positions, rotations), quat)[0]
        qstar = system._aero_amplitudes(q1, q1g @ np.asarray(w, dtype=float))
        kernels.rates_kernel(q1a, qstar, q2, qa, quat, u[:nc], u[nc:], d.phi1, d.phi2, lay.n_modes,
                             d.omega_e, d.elastic, d.phi1_ref, d.thrust, d.nodal_mass,
                             d.mass_translation, d.g0, d.weights, d.ends, d.element_turn, d.gauss_shape,
                             d.strip_nodes, d.turn, d.quadratic, d.control, d.lag, d.lag_weights, d.lag_rates,
                             d.kappa_phi, d.control_map, kin.NORM_GAIN, d.reference_node, x2g, strain, rotations,
                             dx, lay.q2.start, lay.qa.start, lay.quat.start)
        return dx


@dataclass(frozen=True)
class KernelData:
    """Contiguous arrays of an :class:`AeroelasticSystem` for :mod:`flexase.dynamics.kernels`."""

    reference_node: int
    omega_e: np.ndarray       # (Ne,) elastic frequencies [rad/s]
    thrust: np.ndarray        # (N, n_engines) modal thrust per unit input
    mass_translation: np.ndarray  # (n_nodes, 6, 3)
    g0: np.ndarray            # (3,) gravity [m/s^2]
    phi1: np.ndarray          # (Na, 6 n_nodes) velocity modes (freestream included)
    phi1_ref: np.ndarray      # (N, 6) at the reference node
    phi2: np.ndarray          # (Ne, 12 E) force modes at the Gauss points
    elastic: np.ndarray       # (Ne,) int rows of phi1
    compliance: np.ndarray    # (E, 6, 6)
    lengths: np.ndarray       # (E,)
    nodal_mass: np.ndarray    # (n_nodes, 6, 6)
    weights: np.ndarray       # (E, 2)
    ends: np.ndarray          # (E, 2) int
    element_turn: np.ndarray  # (E, 2, 3, 3) E^T N_k of the element's two nodes
    gauss_shape: np.ndarray   # (2, 2) weight of node k at Gauss point g
    strip_nodes: np.ndarray   # (S,) int (empty without aerodynamics)
    turn: np.ndarray          # (S, 3, 6)
    quadratic: np.ndarray     # (S, 3, 9)
    control: np.ndarray       # (S, 3, 9)
    lag: np.ndarray           # (S, 3, 3)
    lag_weights: np.ndarray   # (n_lag,)
    lag_rates: np.ndarray     # (n_lag,)
    kappa_phi: np.ndarray     # (Na, S)
    control_map: np.ndarray   # (n_controls, S)
    n_controls: int
    gust: bool                # the model has strips and gust shapes: gust intensities act
    no_inputs: np.ndarray     # (n_inputs,) zeros
    n_nodes: int
    n_elements: int


def kernel_data(system) -> KernelData:
    """The :class:`KernelData` of an :class:`AeroelasticSystem`."""
    from flexase.structure.fem import GAUSS_POINTS

    modes, mesh = system.structural_modes, system.structure.mesh
    c = np.ascontiguousarray
    ne = system.modes.n_elastic
    nc = len(system.control_names)
    kernel = getattr(system, "_strip_kernel", None)
    if kernel is not None:
        strips = (c(kernel.nodes, dtype=np.int64), c(kernel.turn), c(kernel.quadratic), c(kernel.control),
                  c(kernel.lag), c(kernel.lag_weights, dtype=float), c(system.lag_rates, dtype=float),
                  c(system.kappa_phi),
                  c(np.asarray(system.layout_strips.control_map, float).reshape(nc, kernel.n_strips)))
    else:
        strips = (np.zeros(0, np.int64), np.zeros((0, 3, 6)), np.zeros((0, 3, 9)), np.zeros((0, 3, 9)),
                  np.zeros((0, 3, 3)), np.zeros(0), np.zeros(0), np.zeros((modes.n_modes, 0)), np.zeros((nc, 0)))
    # the interpolation of modal.couplings.gauss_interpolation, by blocks
    ends = np.asarray(mesh.element_nodes)
    turn = np.stack([np.einsum("eia,eib->eab", mesh.element_frames, mesh.node_frames[ends[:, k]])
                     for k in range(2)], axis=1)
    gauss_shape = np.array([[1.0 - xi, xi] for xi in GAUSS_POINTS])
    phi1 = c(modes.phi1_flat)
    elastic = c(modes.elastic, dtype=np.int64)
    return KernelData(system.reference_node, c(system.omega_e, dtype=float), c(system.thrust_matrix),
                      c(system._mass_translation), c(system.g0), phi1,
                      c(system.modes.phi1[:, system.reference_node, :]),
                      c(modes.phi2_flat) if ne else np.zeros((0, 12 * mesh.n_elements)), elastic,
                      c(modes.compliance), c(mesh.element_lengths, dtype=float), c(modes.nodal_mass),
                      c(modes.gauss_weights), c(mesh.element_nodes, dtype=np.int64), c(turn), c(gauss_shape),
                      *strips, nc,
                      bool(system.layout_strips is not None and len(system.gust_shapes)), np.zeros(system.n_inputs),
                      mesh.n_nodes, mesh.n_elements)

