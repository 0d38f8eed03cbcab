"""The model data: frozen dataclasses of a validated model file (:func:`flexase.model.load_model`).

Every quantity is SI; angles are stored in radians or as unit vectors.  The file format is
documented key by key in docs/model-files.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TABLE_KEYS", "AeroSurface", "Airfoil", "Beam", "ControlGroup", "Engine", "EngineGroup", "Flight",
           "Measurement", "Model", "NodeRef", "Payload", "PointMass", "QUANTITIES", "RigidElement",
           "Section", "Segment", "StaticLoad"]

QUANTITIES = ("v1", "v2", "v3", "w1", "w2", "w3", "f1", "f2", "f3",
              "M1", "M2", "M3", "Psi1", "Psi2", "Psi3")
"""The measurable quantities of a ``[[measurement]]``."""

TABLE_KEYS = {
    "": (("model", "section", "beam"),
         ("rigid", "mass", "node_sets", "aero_surface", "control_group", "engine", "engine_group", "flight",
          "payload", "load", "measurement")),
    "model": (("name", "boundary"), ("description", "clamped")),
    "section.NAME": (("EA", "GJ", "EI2", "EI3", "mass_per_length", "inertia_per_length"), ("GA2", "GA3", "cg_offset")),
    "beam": (("name", "segment"), ("start", "start_node", "forward")),
    "beam.segment": (("length", "elements", "section"),
                     ("direction", "span_direction", "dihedral_deg", "sweep_deg", "forward")),
    "rigid": (("name", "node", "offset"), ()),
    "mass": (("name", "node", "mass"), ("offset", "inertia")),
    "aero_surface": (("name", "chord", "elastic_axis"),
                     ("aero_centre", "airfoil", "beam", "segments", "rigid", "span")),
    "aero_surface.airfoil": ((), ("cl_alpha", "cl0", "cd0", "cm0", "cl_delta", "cm_delta")),
    "control_group": (("name", "parts"), ()),
    "control_group.parts": (("surface",), ("segment", "gain")),
    "engine": (("name", "node"), ("direction",)),
    "engine_group": (("name", "parts"), ()),
    "engine_group.parts": (("engine",), ("gain",)),
    "flight": ((), ("airspeed_m_s", "air_density_kg_m3", "gravity_m_s2")),
    "payload": (("node", "mass_kg", "max_mass_kg"), ("offset",)),
    "load": (("node",), ("force", "moment", "frame", "follower")),
    "measurement": (("name", "node_set", "quantity"), ()),
    "NODE": ((), ("beam", "index", "rigid")),
}
"""(required, optional) keys of every table of a model file, by table path (``NAME`` a
user-chosen name, ``NODE`` a node reference, ``""`` the top level); unknown keys are
errors (:mod:`flexase.model.loader`).  docs/model-files.md documents exactly these
(tests/test_model_docs.py)."""


@dataclass(frozen=True)
class NodeRef:
    """A reference to one structural node.

    Exactly one of the two forms is used:

    * ``beam`` and ``index``: node ``index`` of the named beam, counted from 0
      at the beam's start over all its segments (in the file a negative index
      counts from the end; the loader stores it as the equivalent index >= 0);
    * ``rigid``: the end node of the named rigid element.
    """

    beam: str | None = None
    index: int = 0
    rigid: str | None = None


@dataclass(frozen=True)
class Section:
    """Cross-section properties, constant along a segment.

    Stiffnesses in the local frame (b1 axial, b2 chordwise, b3 normal):
    ``EA`` [N], ``GA2``, ``GA3`` [N] (``inf`` = shear-rigid), ``GJ``, ``EI2``
    (bending about b2, out of plane), ``EI3`` (about b3, in plane) [N m^2].
    Inertia: ``mass_per_length`` [kg/m], ``inertia_per_length`` = (I11, I22,
    I33) [kg m] about the centre of gravity, ``cg_offset`` = (0, y2, y3) [m]
    of the centre of gravity from the reference axis in the local frame.
    """

    name: str
    EA: float
    GA2: float
    GA3: float
    GJ: float
    EI2: float
    EI3: float
    mass_per_length: float
    inertia_per_length: tuple[float, float, float]
    cg_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Segment:
    """A straight piece of a beam, resolved to global geometry.

    ``start`` [m] (3,), ``direction`` unit vector (3,), ``length`` [m],
    ``n_elements`` >= 1, ``section`` a key of :attr:`Model.sections`,
    ``forward`` (3,) the vector whose projection normal to ``direction`` gives
    the local b2 axis.
    """

    start: np.ndarray
    direction: np.ndarray
    length: float
    n_elements: int
    section: str
    forward: np.ndarray

    @property
    def end(self) -> np.ndarray:
        return self.start + self.length * self.direction


@dataclass(frozen=True)
class Beam:
    """A chain of straight segments; ``start_node`` set when it branches from
    an existing node (rigid junction), else it starts at ``segments[0].start``.
    Node count: ``sum(n_elements) + 1`` (the first shared with ``start_node``)."""

    name: str
    segments: tuple[Segment, ...]
    start_node: NodeRef | None = None

    @property
    def n_nodes(self) -> int:
        return sum(s.n_elements for s in self.segments) + 1

    @property
    def node_positions(self) -> np.ndarray:
        """Undeformed positions [m] of the beam's nodes, (n_nodes, 3), global."""
        points = [self.segments[0].start[None, :]]
        for seg in self.segments:
            t = np.arange(1, seg.n_elements + 1) / seg.n_elements
            points.append(seg.start + np.outer(t * seg.length, seg.direction))
        return np.vstack(points)


@dataclass(frozen=True)
class RigidElement:
    """A massless rigid link from node ``node`` to a new node at
    ``position(node) + offset`` (global, [m])."""

    name: str
    node: NodeRef
    offset: np.ndarray


@dataclass(frozen=True)
class PointMass:
    """A lumped mass [kg] at ``offset`` [m] (global axes) from ``node``, with
    ``inertia`` [kg m^2] (3, 3) about its own centre of gravity in global axes."""

    name: str
    node: NodeRef
    mass: float
    offset: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Airfoil:
    """Aerofoil coefficients (per radian): ``cl_alpha``, ``cl0``, ``cd0``,
    ``cm0``; control-surface effectiveness ``cl_delta``, ``cm_delta``."""

    cl_alpha: float = 2.0 * np.pi
    cl0: float = 0.0
    cd0: float = 0.0
    cm0: float = 0.0
    cl_delta: float = 0.0
    cm_delta: float = 0.0


@dataclass(frozen=True)
class AeroSurface:
    """A lifting surface on the elements of one beam (``beam``; the whole beam
    unless ``segments`` lists segment indices) or on the span of a rigid
    element (``rigid``; a single strip of width ``span`` [m] at its end node).

    ``chord`` [m] (constant), ``elastic_axis`` = distance of the reference axis
    aft of the leading edge as a fraction of the chord, ``aero_centre`` the same
    for the aerodynamic centre (default 0.25).
    """

    name: str
    chord: float
    elastic_axis: float
    airfoil: Airfoil
    beam: str | None = None
    segments: tuple[int, ...] | None = None
    rigid: str | None = None
    span: float = 0.0
    aero_centre: float = 0.25


@dataclass(frozen=True)
class ControlGroup:
    """An input deflecting control surfaces together: for each
    (surface, segment-or-None, gain) in ``parts`` the flap deflection on that
    surface (one segment of its beam, or all of it) is ``gain * u``.
    Positive deflection = trailing edge down (more lift)."""

    name: str
    parts: tuple[tuple[str, int | None, float], ...]


@dataclass(frozen=True)
class Engine:
    """A propeller: a follower force along ``direction`` (global axes in the
    undeformed configuration, unit) at ``node``."""

    name: str
    node: NodeRef
    direction: np.ndarray


@dataclass(frozen=True)
class EngineGroup:
    """An input driving engines together: thrust of engine ``e`` is
    ``gain * u`` [N] for each (engine name, gain) in ``parts``."""

    name: str
    parts: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class StaticLoad:
    """A static point load at ``node``: ``force`` [N] (3,), ``moment``
    [N m] (3,), in the ``frame`` ``"global"`` or ``"local"`` (the node's
    frame), ``follower`` True if it turns with the structure."""

    node: NodeRef
    force: np.ndarray
    moment: np.ndarray
    frame: str = "global"
    follower: bool = False


@dataclass(frozen=True)
class Flight:
    """Flight condition: ``airspeed`` [m/s], ``air_density`` [kg/m^3],
    ``gravity`` [m/s^2] (0 for none; acts along -z)."""

    airspeed: float = 0.0
    air_density: float = 0.0
    gravity: float = 0.0


@dataclass(frozen=True)
class Payload:
    """A variable point mass at ``node``: default ``mass`` [kg], admissible
    range 0..``max_mass`` [kg], ``offset`` [m] (global) from the node."""

    node: NodeRef
    mass: float = 0.0
    max_mass: float = 0.0
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Measurement:
    """A measured output ``quantity`` at node set ``node_set``; quantities:
    ``v1 v2 v3`` [m/s], ``w1 w2 w3`` [rad/s] (local frame), ``f1 f2 f3`` [N],
    ``M1 M2 M3`` [N m] (internal, local), ``Psi1 Psi2 Psi3`` [rad]
    (rotation from trim)."""

    name: str
    node_set: str
    quantity: str


@dataclass(frozen=True)
class Model:
    """A whole model file, validated.

    ``boundary`` is ``"clamped"`` (nodes in ``clamped`` fixed) or ``"free"``
    (free flight).  ``node_sets`` maps names to tuples of :class:`NodeRef`.
    """

    name: str
    path: str
    boundary: str
    sections: dict[str, Section]
    beams: tuple[Beam, ...]
    clamped: tuple[NodeRef, ...] = ()
    rigid_elements: tuple[RigidElement, ...] = ()
    point_masses: tuple[PointMass, ...] = ()
    node_sets: dict[str, tuple[NodeRef, ...]] = field(default_factory=dict)
    aero_surfaces: tuple[AeroSurface, ...] = ()
    control_groups: tuple[ControlGroup, ...] = ()
    engines: tuple[Engine, ...] = ()
    engine_groups: tuple[EngineGroup, ...] = ()
    flight: Flight = field(default_factory=Flight)
    payload: Payload | None = None
    static_loads: tuple[StaticLoad, ...] = ()
    measurements: tuple[Measurement, ...] = ()
    description: str = ""

    @property
    def n_nodes(self) -> int:
        """Number of structural nodes: beam nodes (a beam's first node is not
        counted again when it starts at ``start_node``) plus one end node per
        rigid element."""
        beam_nodes = sum(b.n_nodes - (b.start_node is not None) for b in self.beams)
        return beam_nodes + len(self.rigid_elements)

    def node_position(self, ref: NodeRef) -> np.ndarray:
        """Undeformed global position [m] (3,) of the node ``ref``."""
        if ref.rigid is not None:
            rigid = next(r for r in self.rigid_elements if r.name == ref.rigid)
            return self.node_position(rigid.node) + rigid.offset
        beam = next(b for b in self.beams if b.name == ref.beam)
        return beam.node_positions[ref.index]


