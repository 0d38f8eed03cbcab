"""Model files: the validating loader of ``models/*.toml``.

A model file describes a beam assembly (beams as chains of straight segments),
its cross-sections, rigid elements, point masses, boundary conditions, named
node sets, aerodynamic surfaces with control-surface groups, engines, the
flight condition, a variable payload, static loads and measurements.  All
quantities are SI; angles in the file are in degrees with ``_deg`` in the key.

Global frame: x forward (flight direction), y to port (left), z up.  Every beam
element carries a local frame B: b1 along the beam, b2 the projection of the
segment's ``forward`` vector (default global x) normal to b1 (for a lifting
surface: towards the leading edge, the zero-lift direction), b3 = b1 x b2.

Loading gives a :class:`flexase.model.schema.Model` of frozen dataclasses; any
problem raises one :class:`flexase.errors.ModelError` naming the file, the table
path and the reason.

The file format is documented key by key in docs/model-files.md.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from flexase import limits
from flexase.errors import ModelError
from flexase.model import values as val
from flexase.model.nodes import Nodes, RawRigid, node_ref
from flexase.model.schema import (QUANTITIES, TABLE_KEYS, Beam, Engine, EngineGroup, Flight, Measurement, Model,
                                  NodeRef, Payload, PointMass, RigidElement, Section, Segment, StaticLoad)
from flexase.model.source import TOO_DEEP, read_document
from flexase.model.surfaces import read_control_groups, read_surfaces
from flexase.model.values import Invalid

__all__ = ["as_model", "flight_override", "load_model", "with_payload"]

_SIDES = {"port": 1.0, "starboard": -1.0}
_PARALLEL_TOL = 1e-6  # sin of the smallest admissible forward/direction angle


def load_model(path) -> Model:
    """Read and validate a model file.

    Parameters
    ----------
    path : str or os.PathLike
        A TOML model file.

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        On any malformed, missing, mistyped, unknown or non-physical entry, or a
        reference to a node, beam, segment, section, surface, rigid element,
        engine or node set that does not exist.

    Examples
    --------
    >>> import flexase
    >>> wing = flexase.load_model("models/goland.toml")
    >>> wing.name, wing.boundary
    ('goland', 'clamped')
    """
    path_str = str(path)
    raw = read_document(path)
    try:
        val.check_magnitudes(raw)
        return _build_model(raw, path_str)
    except Invalid as exc:
        raise ModelError(path_str, exc.where, exc.reason) from None
    except RecursionError:
        raise ModelError(path_str, "", TOO_DEEP) from None


def with_payload(model: Model, mass_kg: float) -> Model:
    """The same model with payload mass ``mass_kg`` [kg].

    Raises
    ------
    ModelError
        If the model has no ``[payload]`` or ``mass_kg`` is outside
        ``[0, payload.max_mass]``.
    """
    if model.payload is None:
        raise ModelError(model.path, "payload", "the model has no [payload]")
    try:
        mass = val.number(mass_kg, "payload.mass_kg", minimum=0.0,
                       maximum=model.payload.max_mass)
    except Invalid as exc:
        raise ModelError(model.path, exc.where, exc.reason) from None
    return dataclasses.replace(model, payload=dataclasses.replace(model.payload, mass=mass))


def flight_override(model: Model, airspeed: float | None = None,
                    air_density: float | None = None) -> Model:
    """The same model with a different airspeed [m/s] and/or air density
    [kg/m^3]; ``None`` keeps the file's value.

    Raises
    ------
    ModelError
        If a value is not a finite number >= 0.
    """
    changes = {}
    try:
        if airspeed is not None:
            changes["airspeed"] = val.number(airspeed, "flight.airspeed_m_s", minimum=0.0)
        if air_density is not None:
            changes["air_density"] = val.number(air_density, "flight.air_density_kg_m3",
                                             minimum=0.0)
    except Invalid as exc:
        raise ModelError(model.path, exc.where, exc.reason) from None
    return dataclasses.replace(model, flight=dataclasses.replace(model.flight, **changes))


# -- model pieces ------------------------------------------------------------

def _build_model(raw: dict, path: str) -> Model:
    doc = val.table(raw, "", *TABLE_KEYS[""])
    name, description, boundary, clamped_raw = _read_header(doc["model"])
    sections = _read_sections(doc["section"])
    rigid_raw = _read_rigid_raw(doc.get("rigid", []))
    beam_tables = val.tables(doc["beam"], "beam", nonempty=True)
    nodes = Nodes([b.get("name") for b in beam_tables if isinstance(b.get("name"), str)],
                   rigid_raw)
    beams = _read_beams(beam_tables, sections, nodes)
    rigid = tuple(RigidElement(r.name, nodes.rigid_node(r.name), r.offset)
                  for r in rigid_raw.values())
    clamped = tuple(nodes.resolve(node_ref(c, f"model.clamped[{i}]"), f"model.clamped[{i}]")
                    for i, c in enumerate(clamped_raw))
    _check_boundary(boundary, clamped, beams, nodes)
    surfaces = read_surfaces(doc.get("aero_surface", []), beams, rigid_raw)
    engines = _read_engines(doc.get("engine", []), nodes)
    node_sets = _read_node_sets(doc.get("node_sets", {}), nodes)
    control_groups = read_control_groups(doc.get("control_group", []), surfaces, beams)
    return Model(
        name=name, path=path, boundary=boundary, sections=sections, beams=beams,
        clamped=clamped, rigid_elements=rigid,
        point_masses=_read_masses(doc.get("mass", []), nodes),
        node_sets=node_sets, aero_surfaces=surfaces, control_groups=control_groups,
        engines=engines,
        engine_groups=_read_engine_groups(doc.get("engine_group", []), engines,
                                          control_groups),
        flight=_read_flight(doc.get("flight", {})),
        payload=_read_payload(doc["payload"], nodes) if "payload" in doc else None,
        static_loads=_read_loads(doc.get("load", []), nodes),
        measurements=_read_measurements(doc.get("measurement", []), node_sets),
        description=description,
    )


def _read_header(value):
    t = val.table(value, "model", *TABLE_KEYS["model"])
    name = val.name(t["name"], "model.name")
    description = val.string(t.get("description", ""), "model.description")
    boundary = val.choice(t["boundary"], "model.boundary", ("clamped", "free"))
    clamped = val.tables(t.get("clamped", []), "model.clamped")
    if boundary == "clamped" and not clamped:
        raise Invalid("model.clamped", 'boundary = "clamped" needs at least one clamped node')
    if boundary == "free" and clamped:
        raise Invalid("model.clamped", 'boundary = "free" must not list clamped nodes')
    return name, description, boundary, clamped


def _read_sections(value) -> dict[str, Section]:
    if not isinstance(value, dict):
        raise Invalid("section", f"expected a table of sections ([section.NAME]), "
                                  f"got {val.kind(value)}")
    if not value:
        raise Invalid("section", "must define at least one section ([section.NAME])")
    return {name: _read_section(name, v) for name, v in value.items()}


def _read_section(name: str, value) -> Section:
    w = f"section.{name}"
    t = val.table(value, w, *TABLE_KEYS["section.NAME"])
    stiff = {k: val.number(t[k], val.at(w, k), minimum=0.0, exclusive=True)
             for k in ("EA", "GJ", "EI2", "EI3")}
    shear = {k: val.number(t.get(k, math.inf), val.at(w, k), minimum=0.0, exclusive=True,
                        allow_inf=True) for k in ("GA2", "GA3")}
    mass = val.number(t["mass_per_length"], val.at(w, "mass_per_length"), minimum=0.0,
                   exclusive=True)
    inertia = val.vector(t["inertia_per_length"], val.at(w, "inertia_per_length"))
    for i, x in enumerate(inertia):
        val.number(x, f"{w}.inertia_per_length[{i}]", minimum=0.0)
    cg = val.vector(t.get("cg_offset", [0.0, 0.0, 0.0]), val.at(w, "cg_offset"))
    if cg[0] != 0.0:
        raise Invalid(f"{w}.cg_offset[0]", "the c.g. offset along the beam axis (b1) must be 0")
    return Section(name=name, mass_per_length=mass,
                   inertia_per_length=tuple(float(x) for x in inertia),
                   cg_offset=tuple(float(x) for x in cg), **stiff, **shear)


def _read_rigid_raw(value) -> dict[str, RawRigid]:
    out: dict[str, RawRigid] = {}
    seen: dict[str, str] = {}
    for i, item in enumerate(val.tables(value, "rigid")):
        w = f"rigid[{i}]"
        t = val.table(item, w, *TABLE_KEYS["rigid"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "rigid element")
        node = node_ref(t["node"], val.at(w, "node"))
        offset = val.vector(t["offset"], val.at(w, "offset"), nonzero=True)
        out[name] = RawRigid(name, node, offset, w)
    return out


def _read_beams(tables: list[dict], sections, nodes: Nodes) -> tuple[Beam, ...]:
    seen: dict[str, str] = {}
    count = len(nodes.rigid)
    for i, item in enumerate(tables):
        beam = _read_beam(item, f"beam[{i}]", sections, nodes, seen)
        nodes.beams[beam.name] = beam
        count += beam.start_node is None
        for j, segment in enumerate(beam.segments):
            count += segment.n_elements
            _check_node_count(count, f"beam[{i}].segment[{j}].elements")
    return tuple(nodes.beams.values())


def _check_node_count(count: int, where: str) -> None:
    """Refuse a model beyond :data:`flexase.limits.NODES` nodes (before any array is made)."""
    if count > limits.NODES.value():
        raise Invalid(where, f"the model has {count:,} nodes or more, beyond the limit of "
                             f"{limits.NODES.describe()}: its dense eigen-solution would need "
                             f"{limits.structure_bytes(count) / 1e9:.3g} GB; use fewer elements")


def _read_beam(value, w: str, sections, nodes: Nodes, seen: dict) -> Beam:
    t = val.table(value, w, *TABLE_KEYS["beam"])
    name = val.name(t["name"], val.at(w, "name"))
    val.check_unique(seen, name, val.at(w, "name"), "beam")
    if "start" in t and "start_node" in t:
        raise Invalid(w, "give either start or start_node, not both")
    start_node = None
    if "start_node" in t:
        start_node = nodes.resolve(node_ref(t["start_node"], val.at(w, "start_node")),
                                   val.at(w, "start_node"))
        start = nodes.position(start_node)
    elif "start" in t:
        start = val.vector(t["start"], val.at(w, "start"))
    else:
        raise Invalid(val.at(w, "start"), "missing: give start = [x, y, z] or start_node = {...}")
    forward, forward_where = np.array([1.0, 0.0, 0.0]), None
    if "forward" in t:
        forward_where = val.at(w, "forward")
        forward = val.vector(t["forward"], forward_where, nonzero=True)
    segments = []
    position = val.frozen(start)
    for j, item in enumerate(val.tables(t["segment"], val.at(w, "segment"), nonempty=True)):
        seg = _read_segment(item, f"{w}.segment[{j}]", position, sections,
                            forward, forward_where)
        segments.append(seg)
        position = val.frozen(seg.end)
    return Beam(name=name, segments=tuple(segments), start_node=start_node)


def _read_segment(value, w: str, start, sections, forward, forward_where) -> Segment:
    t = val.table(value, w, *TABLE_KEYS["beam.segment"])
    length = val.number(t["length"], val.at(w, "length"), minimum=0.0, exclusive=True)
    n_elements = val.integer(t["elements"], val.at(w, "elements"), minimum=1)
    section = val.lookup(t["section"], val.at(w, "section"), sections, "section")
    direction = _segment_direction(t, w, start, length)
    if "forward" in t:
        forward_where = val.at(w, "forward")
        forward = val.vector(t["forward"], forward_where, nonzero=True)
    forward = val.unit(np.asarray(forward))
    if np.linalg.norm(np.cross(forward, direction)) < _PARALLEL_TOL:
        where = forward_where or val.at(w, "forward")
        what = "forward" if forward_where else "the default forward [1, 0, 0]"
        raise Invalid(where, f"{what} is parallel to the segment direction "
                              f"{np.round(direction, 6).tolist()}; the local b2 axis "
                              "is undefined (give another forward)")
    return Segment(start=val.frozen(start), direction=direction, length=length,
                   n_elements=n_elements, section=section, forward=forward)


def _segment_direction(t: dict, w: str, start, length: float) -> np.ndarray:
    """The unit direction of a segment from ``direction`` or from
    ``span_direction`` / ``dihedral_deg`` / ``sweep_deg``.

    The angles refer to the segment's outboard end (the one farther from the
    plane y = 0): dihedral is its elevation above the horizontal, sweep the
    angle by which its plan-view projection points aft of the y axis.  A
    segment running towards the plane y = 0 (inboard) is the mirror case.
    """
    angle_keys = ("span_direction", "dihedral_deg", "sweep_deg")
    has_angles = any(k in t for k in angle_keys)
    if "direction" in t:
        if has_angles:
            raise Invalid(val.at(w, "direction"), "give either direction or span_direction "
                                                "(with dihedral_deg, sweep_deg), not both")
        return val.unit(val.vector(t["direction"], val.at(w, "direction"), nonzero=True))
    if not has_angles:
        raise Invalid(val.at(w, "direction"), "missing: give direction = [dx, dy, dz] or "
                                            "span_direction = \"port\" | \"starboard\"")
    if "span_direction" not in t:
        raise Invalid(val.at(w, "span_direction"), "missing: dihedral_deg and sweep_deg "
                                                 "need span_direction")
    sigma = _SIDES[val.choice(t["span_direction"], val.at(w, "span_direction"), tuple(_SIDES))]
    gamma = math.radians(val.number(t.get("dihedral_deg", 0.0), val.at(w, "dihedral_deg"),
                                 minimum=-90.0, maximum=90.0, exclusive=True))
    sweep = math.radians(val.number(t.get("sweep_deg", 0.0), val.at(w, "sweep_deg"),
                                 minimum=-90.0, maximum=90.0, exclusive=True))
    y0 = float(start[1])
    tol = 1e-9 * max(1.0, length, abs(y0))
    outboard = sigma * y0 >= -tol
    side = sigma if outboard else -sigma  # sign of y on the segment's side
    u = np.array([-math.sin(sweep) * math.cos(gamma),
                  side * math.cos(sweep) * math.cos(gamma),
                  math.sin(gamma)])
    d = u if outboard else -u
    if not outboard and (gamma or sweep) and sigma * (y0 + length * d[1]) > tol:
        raise Invalid(w, "the segment crosses the plane y = 0, so the outboard end that "
                          "dihedral_deg/sweep_deg refer to is ambiguous: split it at "
                          "y = 0 or give direction")
    return val.frozen(d)


def _check_boundary(boundary: str, clamped, beams, nodes: Nodes) -> None:
    """Every separate structure is clamped (clamped model) or there is one
    structure (free model)."""
    roots = [b.name for b in beams if b.start_node is None]
    if boundary == "free":
        if len(roots) > 1:
            i = next(k for k, b in enumerate(beams) if b.name == roots[1])
            raise Invalid(f"beam[{i}].start", f"beam '{roots[1]}' is not connected to "
                                               f"beam '{roots[0]}': a free model must be "
                                               "one structure (give start_node)")
        return
    held = {nodes.component(ref) for ref in clamped}
    for root in roots:
        if root not in held:
            raise Invalid("model.clamped", f"the structure starting with beam '{root}' "
                                            "has no clamped node")


def _read_masses(value, nodes: Nodes) -> tuple[PointMass, ...]:
    out, seen = [], {}
    for i, item in enumerate(val.tables(value, "mass")):
        w = f"mass[{i}]"
        t = val.table(item, w, *TABLE_KEYS["mass"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "mass")
        out.append(PointMass(
            name=name,
            node=nodes.resolve(node_ref(t["node"], val.at(w, "node")), val.at(w, "node")),
            mass=val.number(t["mass"], val.at(w, "mass"), minimum=0.0),
            offset=val.vector(t.get("offset", [0.0, 0.0, 0.0]), val.at(w, "offset")),
            inertia=_inertia(t.get("inertia", [0.0, 0.0, 0.0]), val.at(w, "inertia")),
        ))
    return tuple(out)


def _inertia(value, w: str) -> np.ndarray:
    """[Ixx, Iyy, Izz] or a symmetric positive semi-definite 3x3 matrix."""
    if isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
        inertia = np.array([val.vector(r, f"{w}[{i}]") for i, r in enumerate(value)])
    elif isinstance(value, list) and len(value) == 3:
        inertia = np.diag(val.vector(value, w))
    else:
        raise Invalid(w, "expected [Ixx, Iyy, Izz] or a 3x3 array of numbers")
    scale = max(1.0, float(np.abs(inertia).max()))
    if np.abs(inertia - inertia.T).max() > 1e-9 * scale:
        raise Invalid(w, "the inertia matrix must be symmetric")
    if np.diag(inertia).min() < 0 or np.linalg.eigvalsh(inertia).min() < -1e-12 * scale:
        raise Invalid(w, "inertia must not be negative (the matrix must be positive "
                          "semi-definite)")
    return val.frozen(inertia)


def _read_node_sets(value, nodes: Nodes) -> dict[str, tuple[NodeRef, ...]]:
    if not isinstance(value, dict):
        raise Invalid("node_sets", f"expected a table of node lists, got {val.kind(value)}")
    out = {}
    for name, refs in value.items():
        w = f"node_sets.{name}"
        if not isinstance(refs, list) or not refs:
            raise Invalid(w, "expected a non-empty array of nodes, e.g. "
                              "[{beam = \"wing\", index = -1}]")
        out[name] = tuple(nodes.resolve(node_ref(r, f"{w}[{i}]"), f"{w}[{i}]")
                          for i, r in enumerate(refs))
    return out


def _read_engines(value, nodes: Nodes) -> tuple[Engine, ...]:
    out, seen = [], {}
    for i, item in enumerate(val.tables(value, "engine")):
        w = f"engine[{i}]"
        t = val.table(item, w, *TABLE_KEYS["engine"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "engine")
        out.append(Engine(
            name=name,
            node=nodes.resolve(node_ref(t["node"], val.at(w, "node")), val.at(w, "node")),
            direction=val.unit(val.vector(t.get("direction", [1.0, 0.0, 0.0]),
                                    val.at(w, "direction"), nonzero=True)),
        ))
    return tuple(out)


def _read_engine_groups(value, engines, control_groups) -> tuple[EngineGroup, ...]:
    out = []
    seen = {g.name: f"control_group[{k}].name" for k, g in enumerate(control_groups)}
    by_name = {e.name: e for e in engines}
    for i, item in enumerate(val.tables(value, "engine_group")):
        w = f"engine_group[{i}]"
        t = val.table(item, w, *TABLE_KEYS["engine_group"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "input group")
        parts, used = [], set()
        for j, p in enumerate(val.tables(t["parts"], val.at(w, "parts"), nonempty=True)):
            pw = f"{w}.parts[{j}]"
            pt = val.table(p, pw, *TABLE_KEYS["engine_group.parts"])
            engine = val.lookup(pt["engine"], val.at(pw, "engine"), by_name, "engine")
            if engine in used:
                raise Invalid(val.at(pw, "engine"), f"engine '{engine}' is listed twice")
            used.add(engine)
            parts.append((engine, val.number(pt.get("gain", 1.0), val.at(pw, "gain"))))
        out.append(EngineGroup(name=name, parts=tuple(parts)))
    return tuple(out)


def _read_flight(value) -> Flight:
    keys = {"airspeed_m_s": "airspeed", "air_density_kg_m3": "air_density",
            "gravity_m_s2": "gravity"}
    t = val.table(value, "flight", *TABLE_KEYS["flight"])
    return Flight(**{field_: val.number(t[k], val.at("flight", k), minimum=0.0)
                     for k, field_ in keys.items() if k in t})


def _read_payload(value, nodes: Nodes) -> Payload:
    t = val.table(value, "payload", *TABLE_KEYS["payload"])
    max_mass = val.number(t["max_mass_kg"], "payload.max_mass_kg", minimum=0.0)
    return Payload(
        node=nodes.resolve(node_ref(t["node"], "payload.node"), "payload.node"),
        mass=val.number(t["mass_kg"], "payload.mass_kg", minimum=0.0, maximum=max_mass),
        max_mass=max_mass,
        offset=val.vector(t.get("offset", [0.0, 0.0, 0.0]), "payload.offset"),
    )


def _read_loads(value, nodes: Nodes) -> tuple[StaticLoad, ...]:
    out = []
    for i, item in enumerate(val.tables(value, "load")):
        w = f"load[{i}]"
        t = val.table(item, w, *TABLE_KEYS["load"])
        out.append(StaticLoad(
            node=nodes.resolve(node_ref(t["node"], val.at(w, "node")), val.at(w, "node")),
            force=val.vector(t.get("force", [0.0, 0.0, 0.0]), val.at(w, "force")),
            moment=val.vector(t.get("moment", [0.0, 0.0, 0.0]), val.at(w, "moment")),
            frame=val.choice(t.get("frame", "global"), val.at(w, "frame"), ("global", "local")),
            follower=val.boolean(t.get("follower", False), val.at(w, "follower")),
        ))
    return tuple(out)


def _read_measurements(value, node_sets) -> tuple[Measurement, ...]:
    out, seen = [], {}
    for i, item in enumerate(val.tables(value, "measurement")):
        w = f"measurement[{i}]"
        t = val.table(item, w, *TABLE_KEYS["measurement"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "measurement")
        out.append(Measurement(
            name=name,
            node_set=val.lookup(t["node_set"], val.at(w, "node_set"), node_sets, "node set"),
            quantity=val.choice(t["quantity"], val.at(w, "quantity"), QUANTITIES),
        ))
    return tuple(out)


def as_model(model, *, payload_kg: float | None = None) -> Model:
    """A loaded model: ``model`` itself if it is a :class:`Model`, else the file it names,
    with the payload mass ``payload_kg`` [kg] if given (:func:`with_payload`).

    Raises
    ------
    ModelError
        A bad file, no ``[payload]``, or a payload out of range.
    flexase.errors.InputError
        ``model`` is neither a Model nor a file name, ``payload_kg`` not a number.
    """
    val.argument(payload_kg, "payload_kg", val.number, optional=True)
    loaded = model if isinstance(model, Model) else load_model(val.argument(model, "model", val.file_name))
    return loaded if payload_kg is None else with_payload(loaded, payload_kg)
