"""The arrays the compiled kernels read: :class:`KernelArrays`, a public, frozen
description of an :class:`~flexase.dynamics.system.AeroelasticSystem` laid out for
:mod:`flexase.dynamics.kernels` (right-hand side, deformed shape) and
:mod:`flexase.dynamics.step_kernel` (TR-BDF2 step).

The system builds it (``system.kernel_arrays``); :mod:`flexase.dynamics.compiled`
passes its fields to the kernels and reads nothing else of the system.  This file's
text is part of the key of the compiled-code cache (:mod:`flexase.dynamics.kernel_cache`).

Sizes: N modes with an equation, Na velocity modes (N plus the freestream mode, if
any), Ne elastic modes, E elements, S strips, n_lag lag terms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexase.dynamics import kinematics as kin
from flexase.structure.fem import GAUSS_POINTS

__all__ = ["KernelArrays", "kernel_arrays_of"]


@dataclass(frozen=True)
class KernelArrays:
    """Contiguous arrays of an aeroelastic system for the compiled kernels.

    Attributes (units SI; shapes as listed)
    ----------
    n_modes, n_controls, n_nodes, n_elements, reference_node : int
    airspeed : float
        Reference airspeed [m/s] (the freestream mode's amplitude).
    freestream : bool
        The last row of ``phi1`` is the freestream mode.
    gust : bool
        The system has strips and gust shapes: gust intensities act.
    gust_compiled : bool
        Every gust shape is one the kernels evaluate (:attr:`flexase.aero.gust.GustShape.spanwise`):
        the compiled step carries the gust (else it leaves gust steps to numpy).
    i_q2, i_qa, i_quat, size : int
        Start of the q2, lag-state and quaternion blocks of the state; its size.
    norm_gain : float
        Gain of the quaternion-norm correction [1/s] (:data:`kinematics.NORM_GAIN`).
    omega_e : (Ne,) elastic frequencies [rad/s]; ``elastic`` (Ne,) int their rows of phi1.
    thrust : (N, n_engines) modal thrust per unit input [1/sqrt(kg)].
    mass_translation : (n_nodes, 6, 3) nodal mass columns of the translations [kg, kg m].
    nodal_mass : (n_nodes, 6, 6).
    g0 : (3,) gravity [m/s^2] in global axes.
    phi1 : (Na, 6 n_nodes) velocity modes at the nodes; ``phi1_ref`` (N, 6) at the reference node.
    phi2 : (Ne, 12 E) force modes at the two Gauss points of each element.
    compliance : (E, 6, 6); ``lengths`` (E,) [m]; ``weights`` (E, 2) Gauss weights [m].
    ends : (E, 2) int end nodes; ``element_turn`` (E, 2, 3, 3) E^T N_k of the two nodes.
    gauss_shape : (2, 2) weight of node k at Gauss point g.
    path_nodes, path_parents, path_element, path_reverse, path_rel_a, path_rel_b, path_offset :
        The tree of :class:`flexase.structure.recovery.StrainPath` from the reference node.
    strip_nodes : (S,) int; ``turn`` (S, 3, 6), ``quadratic`` and ``control`` (S, 3, 9),
        ``lag`` (S, 3, 3), ``lag_weights`` (n_lag,): the strip kernel
        (:class:`flexase.aero.pointwise.StripKernel`); all empty without aerodynamics.
    lag_rates : (n_lag,) [1/s]; ``kappa_phi`` (Na, S); ``control_map`` (n_controls, S).
    no_inputs : (n_inputs,) zeros.
    strip_rotation : (S, 3, 3) strip axes in the nodal frame (``layout_strips.rotation``).
    gust_fit : (N, 2 S) least-squares fit of the strips' relative velocities (eq. 32) on q1, on
        their v2 and v3 (the fit's v1 columns are zero: the strips use v2, v3 and w1).
    gust_code, gust_y0, gust_length : (n_gust,) int, [m], [m]
        The spanwise shapes (:data:`flexase.params.GUST_SHAPE_CODES`, centre, length);
        empty without ``gust_compiled``.
    """

    n_modes: int
    n_controls: int
    n_nodes: int
    n_elements: int
    reference_node: int
    airspeed: float
    freestream: bool
    gust: bool
    i_q2: int
    i_qa: int
    i_quat: int
    size: int
    norm_gain: float
    omega_e: np.ndarray
    elastic: np.ndarray
    thrust: np.ndarray
    mass_translation: np.ndarray
    nodal_mass: np.ndarray
    g0: np.ndarray
    phi1: np.ndarray
    phi1_ref: np.ndarray
    phi2: np.ndarray
    compliance: np.ndarray
    lengths: np.ndarray
    weights: np.ndarray
    ends: np.ndarray
    element_turn: np.ndarray
    gauss_shape: np.ndarray
    path_nodes: np.ndarray
    path_parents: np.ndarray
    path_element: np.ndarray
    path_reverse: np.ndarray
    path_rel_a: np.ndarray
    path_rel_b: np.ndarray
    path_offset: np.ndarray
    strip_nodes: np.ndarray
    turn: np.ndarray
    quadratic: np.ndarray
    control: np.ndarray
    lag: np.ndarray
    lag_weights: np.ndarray
    lag_rates: np.ndarray
    kappa_phi: np.ndarray
    control_map: np.ndarray
    no_inputs: np.ndarray
    gust_compiled: bool = False
    strip_rotation: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    gust_fit: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    gust_code: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    gust_y0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gust_length: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def path(self) -> tuple:
        """(nodes, parents, element, reverse, rel_a, rel_b, offset) of the strain path."""
        return (self.path_nodes, self.path_parents, self.path_element, self.path_reverse, self.path_rel_a,
                self.path_rel_b, self.path_offset)

    def rates_arguments(self) -> tuple:
        """The arguments of ``kernels.rates_kernel`` from ``phi1`` to ``ref`` (shared by ``rhs_kernel``)."""
        return (self.phi1, self.phi2, self.n_modes, self.omega_e, self.elastic, self.phi1_ref, self.thrust,
                self.nodal_mass, self.mass_translation, self.g0, self.weights, self.ends, self.element_turn,
                self.gauss_shape, self.strip_nodes, self.turn, self.quadratic, self.control, self.lag,
                self.lag_weights, self.lag_rates, self.kappa_phi, self.control_map, self.norm_gain,
                self.reference_node)

    def rhs_arguments(self) -> tuple:
        """The arguments of ``kernels.rhs_kernel`` after (x, u)."""
        return (self.n_controls, self.airspeed, self.freestream, *self.rates_arguments(), self.compliance,
                self.lengths, *self.path(), self.i_q2, self.i_qa, self.i_quat)

    def gust_rhs_arguments(self) -> tuple:
        """The arguments of ``kernels.rhs_gust_kernel`` after (x, u, w): those of
        ``rhs_kernel`` and the gust's (``strip_rotation`` to ``gust_length``)."""
        return (*self.rhs_arguments(), self.strip_rotation, self.gust_fit, self.gust_code, self.gust_y0,
                self.gust_length)


def kernel_arrays_of(system, path, mass_translation: np.ndarray, strip_kernel, gust_fit=None) -> KernelArrays:
    """The :class:`KernelArrays` of ``system`` (an AeroelasticSystem), given its strain
    path (:func:`flexase.structure.recovery.traversal` from the reference node), its
    nodal translation masses (n_nodes, 6, 3), its strip kernel (None without
    aerodynamics) and its gust fit (N, 3 S) (None without strips); the rest from the
    system's public attributes."""
    modes, mesh = system.structural_modes, system.structure.mesh
    lay = system.layout
    c = np.ascontiguousarray
    ne = system.modes.n_elastic
    nc = len(system.control_names)
    if strip_kernel is not None:
        strips = (c(strip_kernel.nodes, dtype=np.int64), c(strip_kernel.turn), c(strip_kernel.quadratic),
                  c(strip_kernel.control), c(strip_kernel.lag), c(strip_kernel.lag_weights, dtype=float),
                  c(system.lag_rates, dtype=float), c(system.kappa_phi),
                  c(np.asarray(system.layout_strips.control_map, float).reshape(nc, strip_kernel.n_strips)))
    else:
        strips = (np.zeros(0, np.int64), np.zeros((0, 3, 6)), np.zeros((0, 3, 9)), np.zeros((0, 3, 9)),
                  np.zeros((0, 3, 3)), np.zeros(0), np.zeros(0), np.zeros((modes.n_modes, 0)), np.zeros((nc, 0)))
    # the interpolation of modal.couplings.gauss_interpolation, by blocks
    ends = np.asarray(mesh.element_nodes)
    turn = np.stack([np.einsum("eia,eib->eab", mesh.element_frames, mesh.node_frames[ends[:, k]])
                     for k in range(2)], axis=1)
    return KernelArrays(
        n_modes=lay.n_modes, n_controls=nc, n_nodes=mesh.n_nodes, n_elements=mesh.n_elements,
        reference_node=system.reference_node, airspeed=float(system.airspeed), freestream=bool(system.freestream),
        gust=bool(system.layout_strips is not None and len(system.gust_shapes)),
        i_q2=lay.q2.start, i_qa=lay.qa.start, i_quat=lay.quat.start, size=lay.size, norm_gain=kin.NORM_GAIN,
        omega_e=c(system.omega_e, dtype=float), elastic=c(modes.elastic, dtype=np.int64),
        thrust=c(system.thrust_matrix), mass_translation=c(mass_translation), nodal_mass=c(modes.nodal_mass),
        g0=c(system.g0), phi1=c(modes.phi1_flat), phi1_ref=c(system.modes.phi1[:, system.reference_node, :]),
        phi2=c(modes.phi2_flat) if ne else np.zeros((0, 12 * mesh.n_elements)),
        compliance=c(modes.compliance), lengths=c(mesh.element_lengths, dtype=float),
        weights=c(modes.gauss_weights), ends=c(mesh.element_nodes, dtype=np.int64), element_turn=c(turn),
        gauss_shape=c(np.array([[1.0 - xi, xi] for xi in GAUSS_POINTS])),
        path_nodes=path.nodes, path_parents=path.parents, path_element=path.element, path_reverse=path.reverse,
        path_rel_a=path.rel_a, path_rel_b=path.rel_b, path_offset=path.offset,
        strip_nodes=strips[0], turn=strips[1], quadratic=strips[2], control=strips[3], lag=strips[4],
        lag_weights=strips[5], lag_rates=strips[6], kappa_phi=strips[7], control_map=strips[8],
        no_inputs=np.zeros(system.n_inputs), **_gust_arrays(system, gust_fit))


def _gust_arrays(system, gust_fit) -> dict:
    """The gust fields of :class:`KernelArrays` (empty unless every shape is compiled)."""
    shapes = system.gust_shapes
    if system.layout_strips is None or gust_fit is None or not shapes or any(g.spanwise is None for g in shapes):
        return {}
    c = np.ascontiguousarray
    fit = np.asarray(gust_fit, float).reshape(len(gust_fit), -1, 3)  # (N, S, v1 v2 v3)
    if fit[:, :, 0].any():  # AeroelasticSystem fits v2, v3, w1 only: a bug if not
        raise RuntimeError("the gust fit has non-zero v1 columns, which the compiled gust term leaves out")
    return dict(gust_compiled=True, strip_rotation=c(system.layout_strips.rotation, dtype=float),
                gust_fit=c(fit[:, :, 1:].reshape(len(fit), -1)),
                gust_code=np.array([g.spanwise[0] for g in shapes], np.int64),
                gust_y0=np.array([g.spanwise[1] for g in shapes], float),
                gust_length=np.array([g.spanwise[2] for g in shapes], float))
