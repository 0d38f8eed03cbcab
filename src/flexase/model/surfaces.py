"""Model files: the aerodynamic surfaces (``[[aero_surface]]`` with their airfoils) and
the control-surface groups (``[[control_group]]``), as the loader
(:mod:`flexase.model.loader`) reads them.

Each reader raises :class:`flexase.model.values.Invalid` (the table path and the
reason), which the loader turns into a :class:`flexase.errors.ModelError`.
"""

from __future__ import annotations

from flexase.model import values as val
from flexase.model.schema import TABLE_KEYS, AeroSurface, Airfoil, ControlGroup
from flexase.model.values import Invalid

__all__ = ["read_control_groups", "read_surfaces"]


def _read_airfoil(value, w: str) -> Airfoil:
    keys = TABLE_KEYS["aero_surface.airfoil"][1]
    t = val.table(value, w, *TABLE_KEYS["aero_surface.airfoil"])
    values = {k: val.number(t[k], val.at(w, k)) for k in keys if k in t}
    for k in ("cl_alpha", "cd0"):
        if k in values:
            val.number(values[k], val.at(w, k), minimum=0.0)
    return Airfoil(**values)


def read_surfaces(value, beams, rigid_raw) -> tuple[AeroSurface, ...]:
    """The ``[[aero_surface]]`` tables ``value`` on the model's ``beams`` and rigid
    elements ``rigid_raw`` (name -> :class:`flexase.model.nodes.RawRigid`).

    Raises
    ------
    Invalid
        A malformed table, an unknown beam, segment or rigid element, or two surfaces
        on one segment.
    """
    out, seen, covered = [], {}, {}
    beam_by_name = {b.name: b for b in beams}
    for i, item in enumerate(val.tables(value, "aero_surface")):
        w = f"aero_surface[{i}]"
        t = val.table(item, w, *TABLE_KEYS["aero_surface"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "aero surface")
        common = dict(
            name=name,
            chord=val.number(t["chord"], val.at(w, "chord"), minimum=0.0, exclusive=True),
            elastic_axis=val.number(t["elastic_axis"], val.at(w, "elastic_axis"),
                                 minimum=0.0, maximum=1.0),
            aero_centre=val.number(t.get("aero_centre", 0.25), val.at(w, "aero_centre"),
                                minimum=0.0, maximum=1.0),
            airfoil=_read_airfoil(t.get("airfoil", {}), val.at(w, "airfoil")),
        )
        if ("beam" in t) == ("rigid" in t):
            raise Invalid(w, "give exactly one of beam (with optional segments) "
                              "or rigid (with span)")
        if "beam" in t:
            surface = _beam_surface(t, w, common, beam_by_name)
            n = len(beam_by_name[surface.beam].segments)
            parts = [f"beam '{surface.beam}' segment {k}"
                     for k in (surface.segments or range(n))]
        else:
            surface = _rigid_surface(t, w, common, rigid_raw)
            parts = [f"rigid element '{surface.rigid}'"]
        for part in parts:
            if part in covered:
                raise Invalid(w, f"overlaps aero surface '{covered[part]}' on {part}")
            covered[part] = name
        out.append(surface)
    return tuple(out)


def _beam_surface(t: dict, w: str, common: dict, beam_by_name) -> AeroSurface:
    if "span" in t:
        raise Invalid(val.at(w, "span"), "span is only for a surface on a rigid element; "
                                       "a beam surface spans its segments")
    beam = val.lookup(t["beam"], val.at(w, "beam"), beam_by_name, "beam")
    segments = None
    if "segments" in t:
        raw = t["segments"]
        if not isinstance(raw, list) or not raw:
            raise Invalid(val.at(w, "segments"), "expected a non-empty array of segment indices")
        n = len(beam_by_name[beam].segments)
        segments = []
        for j, s in enumerate(raw):
            sw = f"{w}.segments[{j}]"
            s = val.integer(s, sw)
            if not 0 <= s < n:
                raise Invalid(sw, f"segment {s} out of range: beam '{beam}' has {n} "
                                   f"segments (0..{n - 1})")
            if s in segments:
                raise Invalid(sw, f"segment {s} is listed twice")
            segments.append(s)
        segments = tuple(segments)
    return AeroSurface(beam=beam, segments=segments, **common)


def _rigid_surface(t: dict, w: str, common: dict, rigid_raw) -> AeroSurface:
    if "segments" in t:
        raise Invalid(val.at(w, "segments"), "segments are only for a surface on a beam")
    rigid = val.lookup(t["rigid"], val.at(w, "rigid"), rigid_raw, "rigid element")
    if "span" not in t:
        raise Invalid(val.at(w, "span"), "missing required key 'span' (for a surface on a "
                                       "rigid element)")
    span = val.number(t["span"], val.at(w, "span"), minimum=0.0, exclusive=True)
    return AeroSurface(rigid=rigid, span=span, **common)


def read_control_groups(value, surfaces, beams) -> tuple[ControlGroup, ...]:
    """The ``[[control_group]]`` tables ``value``: parts (surface name, segment or None,
    gain) of the model's ``surfaces``.

    Raises
    ------
    Invalid
        A malformed table, an unknown surface or segment, or a part listed twice.
    """
    out, seen = [], {}
    by_name = {s.name: s for s in surfaces}
    n_segments = {b.name: len(b.segments) for b in beams}
    for i, item in enumerate(val.tables(value, "control_group")):
        w = f"control_group[{i}]"
        t = val.table(item, w, *TABLE_KEYS["control_group"])
        name = val.name(t["name"], val.at(w, "name"))
        val.check_unique(seen, name, val.at(w, "name"), "control group")
        parts = []
        for j, p in enumerate(val.tables(t["parts"], val.at(w, "parts"), nonempty=True)):
            pw = f"{w}.parts[{j}]"
            pt = val.table(p, pw, *TABLE_KEYS["control_group.parts"])
            surface = by_name[val.lookup(pt["surface"], val.at(pw, "surface"), by_name, "aero surface")]
            segment = None
            if "segment" in pt:
                segment = val.integer(pt["segment"], val.at(pw, "segment"))
                _check_part_segment(surface, segment, val.at(pw, "segment"), n_segments)
            gain = val.number(pt.get("gain", 1.0), val.at(pw, "gain"))
            for other, other_segment, _ in parts:
                if other == surface.name and (segment is None or other_segment is None
                                              or segment == other_segment):
                    raise Invalid(pw, f"surface '{surface.name}' (or part of it) is "
                                       "listed twice in this group")
            parts.append((surface.name, segment, gain))
        out.append(ControlGroup(name=name, parts=tuple(parts)))
    return tuple(out)


def _check_part_segment(surface: AeroSurface, segment: int, where: str, n_segments) -> None:
    if surface.beam is None:
        raise Invalid(where, f"surface '{surface.name}' is on a rigid element and has "
                              "no segments")
    covered = surface.segments or tuple(range(n_segments[surface.beam]))
    if segment not in covered:
        raise Invalid(where, f"segment {segment} is not part of surface '{surface.name}' "
                              f"(segments {', '.join(map(str, covered))})")
