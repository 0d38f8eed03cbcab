"""Measured outputs of the aeroelastic system: the model's ``[[measurement]]`` entries
and rigid-body outputs of the reference node.

Quantity definitions (``Measurement.quantity``), all at a structural node, local
(deformed) nodal frame B (b1 along the beam, b2 forward, b3 = b1 x b2):

* ``v1 v2 v3`` [m/s], ``w1 w2 w3`` [rad/s]: the intrinsic velocities x1 = [v; omega]
  of the node, ``x1 = Phi1(node) q1``.  They are *inertial* velocities (the air, and so
  the gust, plays no part).  For a clamped wing in an airstream the prescribed
  freestream mode of :class:`~flexase.dynamics.system.AeroelasticSystem` (the wing
  moving forward at V through still air) is included, so that ``v2`` is about V there
  as it is on a free-flying aircraft.
* ``f1 f2 f3`` [N], ``M1 M2 M3`` [N m]: the internal force and moment resultants
  x2 = [f; m] at the node, ``x2 = Phi2 q2``.  Phi2 lives at the two Gauss points of
  each element (element frame); inside an element the resultants of the exact beam
  element are linear, so each adjacent element's two Gauss values are *linearly
  extrapolated* to the node (exact for the FE resultants), rotated into the nodal
  frame (the constant relative orientation of element and nodal frames), and the
  adjacent elements are *averaged*.  Where a point load acts on the node (an engine,
  a pod) the resultants jump there and the average is the mean of the two sides; at a
  free beam end the single element's extrapolated value is used.  A node that is on
  no beam element (the end node of a rigid element) has no internal resultant: an
  error.
* ``Psi1 Psi2 Psi3`` [rad]: the rotation of the node from a reference orientation
  (normally the trim), the rotation vector of ``T_ref^T T`` (local components),
  where T is the node's frame -> global rotation, from the state's deformed shape
  (:meth:`AeroelasticSystem.shape`: the reference node's pose and the strains of q2).
  Linearised, ``Psi_n = S_n^T dPsi + dpsi_n/dq2 dq2`` with ``S_n = T_ref^T T_n`` at the
  linearisation point and dPsi the rotation states of the linear model
  (:mod:`flexase.solvers.linear`, ``dp = 1/2 p (x) [0, dPsi]`` at the reference node).

A measurement on a node set of several nodes is the *average* of the quantity over
the set's nodes.

:func:`measure` evaluates the nonlinear outputs of a full state;
:func:`output_matrix` gives the matrix C of the same outputs for the linear model
(states ``[q1, q2, qa, Psi]``), so that ``measure(x) - measure(x_ref) = C dx`` to first
order (exactly for velocities and resultants, which are linear in q1 and q2).
The rotations need the linear model's rotation states (``linearise(...,
rotations=True)``).

Rigid-body outputs of the system's reference node (``system.reference_node``):
:func:`reference_position` [m], :func:`attitude_deg` (pitch, roll, yaw) [deg] and
:func:`alpha_deg` (local angle of attack) [deg].
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from flexase.dynamics import kinematics as kin
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError
from flexase.model import Measurement
from flexase.structure.fem import GAUSS_POINTS

__all__ = [
    "QUANTITY_UNITS",
    "MeasurementError",
    "MeasurementSet",
    "alpha_deg",
    "attitude_deg",
    "measure",
    "output_matrix",
    "reference_position",
    "rotation_vector",
]

QUANTITY_UNITS = {
    **{f"v{i}": "m/s" for i in (1, 2, 3)},
    **{f"w{i}": "rad/s" for i in (1, 2, 3)},
    **{f"f{i}": "N" for i in (1, 2, 3)},
    **{f"M{i}": "N.m" for i in (1, 2, 3)},
    **{f"Psi{i}": "rad" for i in (1, 2, 3)},
}
"""Unit of every measurable quantity (FMI-style unit strings)."""

_EX = np.array([1.0, 0.0, 0.0])
_FRAME_ROWS = weakref.WeakKeyDictionary()  # system -> rows of the reference node's undeformed frame
_LAST_ATTITUDE = weakref.WeakKeyDictionary()  # system -> (quaternion, attitude_deg) of the last call
_ALPHA_ROWS = weakref.WeakKeyDictionary()  # system -> what alpha_deg needs of it


class MeasurementError(InputError):
    """A measurement cannot be evaluated (bad node, missing linear states, a state of the
    wrong size, an object that is not a measurement...): bad input."""


# --------------------------------------------------------------------------------------
# quaternions and rotation vectors
# --------------------------------------------------------------------------------------
def _quat_conj_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """conj(a) (x) b for scalar-first quaternions (..., 4)."""
    a0, av = a[..., 0], -a[..., 1:]
    b0, bv = b[..., 0], b[..., 1:]
    scalar = a0 * b0 - np.einsum("...i,...i->...", av, bv)
    vector = a0[..., None] * bv + b0[..., None] * av + np.cross(av, bv)
    return np.concatenate([scalar[..., None], vector], axis=-1)


def _unit_quaternion(m: list) -> list:
    """Unit quaternion (4 floats, scalar first and >= 0) of one rotation matrix (nested
    lists), as :func:`flexase.dynamics.kinematics.quat_from_matrix`, in scalar arithmetic."""
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    else:
        diagonal = [m[0][0], m[1][1], m[2][2]]
        k = diagonal.index(max(diagonal))
        i1, i2 = (k + 1) % 3, (k + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[k][k] - m[i1][i1] - m[i2][i2])
        q = [0.0] * 4
        q[0] = (m[i2][i1] - m[i1][i2]) / s
        q[1 + k] = 0.25 * s
        q[1 + i1] = (m[i1][k] + m[k][i1]) / s
        q[1 + i2] = (m[i2][k] + m[k][i2]) / s
    norm = math.sqrt(sum(c * c for c in q)) * (1.0 if q[0] >= 0 else -1.0)
    return [c / norm for c in q]


def _node_rotation_vector(a: list, m: list) -> list:
    """:func:`rotation_vector` of one reference unit quaternion ``a`` (4 floats, from
    :func:`_unit_quaternion`) and one rotation matrix ``m`` (nested lists), in scalar
    arithmetic; exactly zero when ``m`` is the reference's own matrix."""
    b0, b1, b2, b3 = _unit_quaternion(m)
    a0, a1, a2, a3 = a[0], -a[1], -a[2], -a[3]
    r0 = a0 * b0 - (a1 * b1 + a2 * b2 + a3 * b3)
    r1 = a0 * b1 + b0 * a1 + (a2 * b3 - a3 * b2)
    r2 = a0 * b2 + b0 * a2 + (a3 * b1 - a1 * b3)
    r3 = a0 * b3 + b0 * a3 + (a1 * b2 - a2 * b1)
    if r0 < 0.0:
        r0, r1, r2, r3 = -r0, -r1, -r2, -r3
    sine = math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
    scale = 2.0 * math.atan2(sine, r0) / sine if sine > 1e-12 else 2.0
    return [scale * r1, scale * r2, scale * r3]


def rotation_vector(p_ref: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Rotation vector of ``T_ref^T T`` in the local (reference) frame.

    Parameters
    ----------
    p_ref, p : ndarray, shape (..., 4)
        Scalar-first quaternions (any norm) of the reference and current node frames.

    Returns
    -------
    ndarray, shape (..., 3)
        Rotation vector [rad] (angle in [0, pi] times the unit axis).
    """
    p_ref = np.asarray(p_ref, float)
    p = np.asarray(p, float)
    p_ref = p_ref / np.linalg.norm(p_ref, axis=-1, keepdims=True)
    p = p / np.linalg.norm(p, axis=-1, keepdims=True)
    rel = _quat_conj_mul(p_ref, p)
    rel = np.where(rel[..., :1] < 0.0, -rel, rel)  # the shorter of the two rotations
    s = np.linalg.norm(rel[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, rel[..., 0])
    # angle / s -> 2 as s -> 0 (series of 2 atan2(s, c) / s with c ~ 1).
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return scale[..., None] * rel[..., 1:]


# --------------------------------------------------------------------------------------
# the measurement set of a system
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Output:
    name: str
    quantity: str
    kind: str            # "x1", "x2" or "psi"
    component: int       # 0..5 for x1/x2 ([v; w] or [f; m]), 0..2 for psi
    nodes: np.ndarray    # structural nodes (averaged)
    row: np.ndarray      # x1: (N,) on q1; x2: (Ne,) on q2; psi: unused (empty)
    offset: float        # constant part (freestream velocity), x1 only


class MeasurementSet:
    """The model's measurements of one :class:`AeroelasticSystem`, precomputed.

    Parameters
    ----------
    system : AeroelasticSystem
    measurements : sequence of Measurement, optional
        Default: the model's ``[[measurement]]`` entries.

    Raises
    ------
    MeasurementError
        An entry that is not a :class:`flexase.model.Measurement`, a node set that does
        not exist, or a force/moment measurement at a node on no beam element.

    Attributes
    ----------
    names : tuple of str
        Output names, in model order.
    units : dict of str to str
        Unit of every output.
    """

    def __init__(self, system: AeroelasticSystem, measurements=None):
        self.system = system
        model = system.structure.model
        mesh = system.structure.mesh
        modes = system.modes
        meas = tuple(model.measurements if measurements is None else measurements)
        freestream = _freestream_nodal(system)
        outputs = []
        for m in meas:
            if not isinstance(m, Measurement):
                raise MeasurementError(f"expected flexase.model.Measurement, got {type(m).__name__}")
            if m.node_set not in model.node_sets:
                raise MeasurementError(f"measurement {m.name!r}: no node set {m.node_set!r} "
                                       f"(node sets: {sorted(model.node_sets)})")
            nodes = mesh.nodes(model.node_sets[m.node_set])
            q, comp = m.quantity[:-1], int(m.quantity[-1]) - 1
            if q in ("v", "w"):
                c = comp + (3 if q == "w" else 0)
                row = modes.phi1[:, nodes, c].mean(axis=1)
                offset = float(freestream[nodes, c].mean()) if freestream is not None else 0.0
                outputs.append(_Output(m.name, m.quantity, "x1", c, nodes, row, offset))
            elif q in ("f", "M"):
                c = comp + (3 if q == "M" else 0)
                ops = [nodal_resultant_operator(system, int(n), what=f"measurement {m.name!r}")
                       for n in nodes]
                row = np.mean([op[c] for op in ops], axis=0)
                outputs.append(_Output(m.name, m.quantity, "x2", c, nodes, row, 0.0))
            elif q == "Psi":
                outputs.append(_Output(m.name, m.quantity, "psi", comp, nodes, np.zeros(0), 0.0))
            else:  # the loader only admits QUANTITIES
                raise MeasurementError(f"measurement {m.name!r}: unknown quantity {m.quantity!r}")
        self._outputs = tuple(outputs)
        self._reference = None  # (key of the reference state, its nodal quaternions)
        # all outputs of a kind at once: rows on q1 (with offsets), rows on q2, and the
        # rotation-vector components of the Psi nodes averaged by a matrix
        kinds = np.array([o.kind for o in outputs], dtype=object)
        self._x1 = np.flatnonzero(kinds == "x1")
        self._x2 = np.flatnonzero(kinds == "x2")
        self._psi = np.flatnonzero(kinds == "psi")
        self._x1_rows = np.array([outputs[i].row for i in self._x1]).reshape(len(self._x1), modes.n_modes)
        self._x1_offsets = np.array([outputs[i].offset for i in self._x1])
        self._x2_rows = np.array([outputs[i].row for i in self._x2]).reshape(len(self._x2), modes.n_elastic)
        self._psi_nodes = np.unique(np.concatenate([outputs[i].nodes for i in self._psi] or [np.zeros(0, int)]))
        self._psi_node_list = [int(n) for n in self._psi_nodes]
        self._psi_average = np.zeros((len(self._psi), 3 * len(self._psi_nodes)))
        # rotations of the reference node only: its frame is the quaternion's, no shape needed
        self._psi_at_root = bool(len(self._psi_nodes)) and bool(np.all(self._psi_nodes == system.reference_node))
        for row, i in enumerate(self._psi):
            o = outputs[i]
            for node in o.nodes:
                col = 3 * int(np.searchsorted(self._psi_nodes, node)) + o.component
                self._psi_average[row, col] += 1.0 / len(o.nodes)
        self.names = tuple(o.name for o in outputs)
        self.units = {o.name: QUANTITY_UNITS[o.quantity] for o in outputs}
        self.quantities = {o.name: o.quantity for o in outputs}

    def __len__(self) -> int:
        return len(self._outputs)

    def evaluate(self, x: np.ndarray, x_ref: np.ndarray | None = None) -> dict[str, float]:
        """Nonlinear measurements of the full state ``x``.

        Parameters
        ----------
        x : ndarray, shape (system.layout.size,)
        x_ref : ndarray, shape (system.layout.size,), optional
            Reference state for the rotations Psi (its nodal orientations); default the
            undeformed node frames.

        Returns
        -------
        dict of str to float
            Output name -> value in :attr:`units`.
        """
        system = self.system
        lay = system.layout
        x = np.asarray(x, float)
        if x.shape != (lay.size,):
            raise MeasurementError(f"state has shape {x.shape}, expected ({lay.size},)")
        values = np.zeros(len(self._outputs))
        if len(self._x1):
            values[self._x1] = self._x1_rows @ x[lay.q1] + self._x1_offsets
        if len(self._x2) and lay.n_elastic:
            values[self._x2] = self._x2_rows @ x[lay.q2]
        if len(self._psi):
            ref = self._reference_quaternions(x_ref)
            if self._psi_at_root:  # the shape's root frame is this same matrix of the quaternion
                root = kin.matrix_rows_from_quat(*x[lay.quat].tolist())
                psi = [_node_rotation_vector(ref[n], root) for n in self._psi_node_list]
            else:
                rot = system.shape(x).rotations
                psi = [_node_rotation_vector(ref[n], rot[n].tolist()) for n in self._psi_node_list]
            values[self._psi] = self._psi_average @ np.ravel(psi)
        return dict(zip(self.names, values.tolist()))

    def linear_form(self, x_ref: np.ndarray | None = None):
        """The measurements as a compiled kernel evaluates them
        (:func:`flexase.dynamics.step_kernel.loop_rhs`), or None when one is not of that form
        (a rotation Psi of a node other than the reference node, or of several nodes).

        Returns
        -------
        (rows_q1 (m, N), offsets (m,), rows_q2 (m, Ne), psi_comp (m,) int, psi_ref (4,)) or None
            In model order: output ``i`` is ``rows_q1[i] @ q1 + offsets[i] + rows_q2[i] @ q2``,
            plus component ``psi_comp[i]`` (-1: none) of the rotation vector of the reference
            node's frame from the unit quaternion ``psi_ref`` of its frame in ``x_ref``.
        """
        system = self.system
        lay = system.layout
        m = len(self._outputs)
        if any(len(self._outputs[i].nodes) != 1 for i in self._psi) or (len(self._psi) and not self._psi_at_root):
            return None
        rows_q1, offsets = np.zeros((m, lay.n_modes)), np.zeros(m)
        rows_q2, psi_comp = np.zeros((m, lay.n_elastic)), np.full(m, -1, np.int64)
        rows_q1[self._x1], offsets[self._x1] = self._x1_rows, self._x1_offsets
        if lay.n_elastic:
            rows_q2[self._x2] = self._x2_rows
        for i in self._psi:
            psi_comp[i] = self._outputs[i].component
        psi_ref = (np.asarray(self._reference_quaternions(x_ref)[system.reference_node], float) if len(self._psi)
                   else np.array([1.0, 0.0, 0.0, 0.0]))
        return rows_q1, offsets, rows_q2, psi_comp, psi_ref

    def _reference_quaternions(self, x_ref) -> np.ndarray:
        """Unit quaternions (n_nodes lists of 4) of the reference state's node frames, kept for
        the last reference state asked (a plant's outputs refer to one state)."""
        lay = self.system.layout
        x_ref = None if x_ref is None else np.asarray(x_ref, float)
        # what the reference shape depends on (q2, quaternion, position): the state's other
        # entries need not be compared at every evaluation
        key = None if x_ref is None else (x_ref.shape, x_ref[lay.q2].tobytes() + x_ref[lay.quat.start:].tobytes())
        cached = self._reference
        if cached is None or cached[0] != key:
            cached = (key, [_unit_quaternion(m) for m in _reference_rotations(self.system, x_ref).tolist()])
            self._reference = cached
        return cached[1]

    def output_matrix(self, linear_model) -> np.ndarray:
        """C (n_outputs, n_linear_states) of the linear model's states [q1, q2, qa, Psi].

        Raises
        ------
        MeasurementError
            If the linear model's state count does not match the system, or a Psi
            measurement is asked of a linear model without rotation states.
        """
        system = self.system
        lay = system.layout
        nd = lay.qa.stop
        n_lin = nd + (3 if linear_model.rotations else 0)
        names = list(linear_model.state_names)
        if len(names) != n_lin or np.shape(linear_model.a) != (n_lin, n_lin):
            raise MeasurementError(
                f"the linear model has {len(names)} states, expected {n_lin} for this system "
                f"({lay.n_modes} q1, {lay.n_elastic} q2, {lay.n_lag * lay.n_aero} qa"
                + (", 3 Psi" if linear_model.rotations else "") + ")")
        c = np.zeros((len(self._outputs), n_lin))
        shape = None
        for i, o in enumerate(self._outputs):
            if o.kind == "x1":
                c[i, lay.q1] = o.row
            elif o.kind == "x2":
                c[i, lay.q2] = o.row
            else:
                if not linear_model.rotations:
                    raise MeasurementError(
                        f"measurement {o.name!r} ({o.quantity}) needs the rotation states Psi: "
                        "linearise with rotations=True")
                if shape is None:
                    shape = system.shape(np.asarray(linear_model.x0, float), derivatives=True)
                    t_ref = shape.rotations[system.reference_node]
                for n in o.nodes:
                    s_n = t_ref.T @ shape.rotations[n]  # node frame -> reference frame
                    c[i, nd:nd + 3] += s_n.T[o.component] / len(o.nodes)
                    if lay.n_elastic:
                        c[i, lay.q2] += shape.dpsi_dq2[n][o.component] / len(o.nodes)
        return c


def _freestream_nodal(system: AeroelasticSystem) -> np.ndarray | None:
    """Constant nodal velocity (n_nodes, 6) of the prescribed freestream, or None."""
    if not system.freestream:
        return None
    mesh = system.structure.mesh
    out = np.zeros((mesh.n_nodes, 6))
    out[:, :3] = system.airspeed * np.einsum("nia,i->na", mesh.node_frames, _EX)
    return out


def _reference_rotations(system: AeroelasticSystem, x_ref) -> np.ndarray:
    """Node frames (n_nodes, 3, 3) of the reference state (default: undeformed)."""
    lay = system.layout
    if x_ref is None:
        return system.structure.mesh.node_frames
    x_ref = np.asarray(x_ref, float)
    if x_ref.shape != (lay.size,):
        raise MeasurementError(f"reference state has shape {x_ref.shape}, expected ({lay.size},)")
    return system.shape(x_ref).rotations


def nodal_resultant_operator(system: AeroelasticSystem, node: int, what: str = "") -> np.ndarray:
    """Internal resultants [f; m] at ``node`` (nodal frame) per unit q2: (6, Ne).

    Each adjacent element's Gauss-point values are linearly extrapolated to the node,
    rotated from the element frame into the nodal frame and averaged over the adjacent
    elements (see the module docstring).

    Raises
    ------
    MeasurementError
        If no beam element ends at ``node``.
    """
    mesh = system.structure.mesh
    modes = system.modes
    ends = mesh.element_nodes
    adjacent = [(e, 0.0) for e in np.flatnonzero(ends[:, 0] == node)] + \
               [(e, 1.0) for e in np.flatnonzero(ends[:, 1] == node)]
    if not adjacent:
        prefix = f"{what}: " if what else ""
        raise MeasurementError(f"{prefix}node {node} is on no beam element (e.g. the end of a "
                               "rigid element): internal resultants are undefined there")
    xi0, xi1 = GAUSS_POINTS
    total = np.zeros((modes.n_elastic, 6))
    for e, xi in adjacent:
        g0, g1 = modes.phi2[:, e, 0, :], modes.phi2[:, e, 1, :]  # (Ne, 6), element frame
        value = g0 + (xi - xi0) / (xi1 - xi0) * (g1 - g0)
        rot = mesh.node_frames[node].T @ mesh.element_frames[e]  # element -> nodal components
        total[:, :3] += value[:, :3] @ rot.T
        total[:, 3:] += value[:, 3:] @ rot.T
    return (total / len(adjacent)).T


# --------------------------------------------------------------------------------------
# functional interface
# --------------------------------------------------------------------------------------
def measure(system: AeroelasticSystem, x: np.ndarray, x_ref: np.ndarray | None = None) -> dict[str, float]:
    """The model's measurements of the full state ``x`` (see the module docstring).

    Parameters
    ----------
    system : AeroelasticSystem
    x : ndarray, shape (system.layout.size,)
    x_ref : ndarray, optional
        Reference (trim) state for the rotations Psi; default the undeformed frames.

    Returns
    -------
    dict of str to float
        Measurement name -> value [m/s, rad/s, N, N m or rad].
    """
    return MeasurementSet(system).evaluate(x, x_ref)


def output_matrix(system: AeroelasticSystem, linear_model) -> tuple[np.ndarray, list[str]]:
    """The measurements as outputs of the linear model (:class:`flexase.solvers.linear.LinearModel`).

    Returns
    -------
    C : ndarray, shape (n_measurements, n_linear_states)
        ``y - y_ref = C dx`` for the linear states ``[q1, q2, qa, Psi]``.
    names : list of str
        Measurement names (rows of C).
    """
    ms = MeasurementSet(system)
    return ms.output_matrix(linear_model), list(ms.names)


# --------------------------------------------------------------------------------------
# rigid-body outputs of the reference node
# --------------------------------------------------------------------------------------
def reference_position(system: AeroelasticSystem, x: np.ndarray) -> np.ndarray:
    """Global position [m] (3,) of the reference node ``system.reference_node``."""
    return np.array(x[system.layout.pos], float)


def _reference_frame_rows(system) -> list:
    """The rows of the undeformed frame of the reference node (nested lists), kept per system."""
    rows = _FRAME_ROWS.get(system)
    if rows is None:
        rows = _FRAME_ROWS[system] = system.structure.mesh.node_frames[system.reference_node].tolist()
    return rows


def attitude_deg(system: AeroelasticSystem, x: np.ndarray) -> tuple[float, float, float]:
    """(pitch, roll, yaw) [deg] of the reference node frame relative to its undeformed frame.

    The rotation ``R = T T0^T`` (global components) taking the undeformed frame T0 to the
    current one T is written in flight-mechanics axes (x forward, y starboard, z down)
    and decomposed as yaw-pitch-roll (``R = Rz(yaw) Ry(pitch) Rx(roll)``): pitch positive
    nose up, roll positive starboard wing down, yaw positive nose to starboard.
    For a trimmed flying wing the pitch equals the trim's ``pitch_deg``.
    """
    # scalar arithmetic on the five entries of R needed; global (x forward, y port, z up) to
    # flight-mechanics axes (x forward, y starboard, z down) is diag(1, -1, -1) on both sides
    quat = tuple(np.asarray(x, float)[system.layout.quat].tolist())
    last = _LAST_ATTITUDE.get(system)
    if last is not None and last[0] == quat:  # the envelope's check and the outputs ask at one state
        return last[1]
    t_0, t_1, t_2 = kin.matrix_rows_from_quat(*quat)  # rows of T
    f0, f1, f2 = _reference_frame_rows(system)  # rows of T0

    def entry(row, frame):  # (T T0^T)_ij = T_i . T0_j
        return row[0] * frame[0] + row[1] * frame[1] + row[2] * frame[2]

    pitch = math.asin(min(1.0, max(-1.0, entry(t_2, f0))))  # -R_20, R_20 = -(T T0^T)_20
    roll = math.atan2(entry(t_2, f1), entry(t_2, f2))
    yaw = math.atan2(-entry(t_1, f0), entry(t_0, f0))
    angles = math.degrees(pitch), math.degrees(roll), math.degrees(yaw)
    _LAST_ATTITUDE[system] = (quat, angles)
    return angles


def alpha_deg(system: AeroelasticSystem, x: np.ndarray) -> float:
    """Local angle of attack [deg] at the reference node, ``atan2(-v3, v2)``.

    v is the node's inertial velocity in its local frame (as for the ``v`` measurements:
    including the freestream of a clamped wing, excluding the gust); b2 points forward
    and b3 up, so a section sinking relative to its forward motion has alpha > 0.
    """
    rows = _ALPHA_ROWS.get(system)
    if rows is None:  # (v2, v3) of the reference node per q1, and the freestream's: kept per system
        node = system.reference_node
        rows = _ALPHA_ROWS[system] = (np.ascontiguousarray(system.modes.phi1[:, node, 1:3].T),
                                      _freestream_nodal(system)[node, 1:3].copy() if system.freestream else None)
    v = rows[0] @ np.asarray(x, float)[system.layout.q1]
    if rows[1] is not None:
        v = v + rows[1]
    return math.degrees(math.atan2(-float(v[1]), float(v[0])))
