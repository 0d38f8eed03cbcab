"""Node references of a model file: parsing ``{ beam, index }`` / ``{ rigid }`` tables and
resolving them against the beams and rigid elements read so far (:class:`Nodes`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.model import values as val
from flexase.model.schema import TABLE_KEYS, Beam, NodeRef
from flexase.model.values import Invalid

__all__ = ["Nodes", "RawRigid", "node_ref"]


def node_ref(value, where: str) -> NodeRef:
    """Parse a node-reference table (existence is checked by :class:`Nodes`)."""
    t = val.table(value, where, *TABLE_KEYS["NODE"])
    if "rigid" in t:
        if "beam" in t or "index" in t:
            raise Invalid(where, "give either beam and index, or rigid, not both")
        return NodeRef(rigid=val.name(t["rigid"], val.at(where, "rigid")))
    if "beam" not in t:
        raise Invalid(val.at(where, "beam"), "missing required key 'beam' (or give rigid)")
    if "index" not in t:
        raise Invalid(val.at(where, "index"), "missing required key 'index'")
    return NodeRef(beam=val.name(t["beam"], val.at(where, "beam")),
                   index=val.integer(t["index"], val.at(where, "index")))


@dataclass
class RawRigid:
    name: str
    node: NodeRef
    offset: np.ndarray
    where: str


class Nodes:
    """Beams built so far and the rigid elements: validates node references
    and gives node positions and connected components."""

    def __init__(self, beam_names, rigid: dict[str, RawRigid]):
        self.declared = set(beam_names)
        self.beams: dict[str, Beam] = {}
        self.rigid = rigid
        self._rigid_done: dict[str, NodeRef] = {}

    def resolve(self, ref: NodeRef, where: str) -> NodeRef:
        """Check that ``ref`` exists; return it with a non-negative index."""
        if ref.rigid is not None:
            val.lookup(ref.rigid, val.at(where, "rigid"), self.rigid, "rigid element")
            self.rigid_node(ref.rigid)
            return ref
        if ref.beam not in self.beams:
            if ref.beam in self.declared:
                raise Invalid(val.at(where, "beam"),
                               f"beam '{ref.beam}' is not defined before this point; a "
                               "beam can start only at a node of an earlier beam")
            val.lookup(ref.beam, val.at(where, "beam"), self.beams, "beam")
        n = self.beams[ref.beam].n_nodes
        if not -n <= ref.index < n:
            raise Invalid(val.at(where, "index"),
                           f"index {ref.index} out of range for beam '{ref.beam}' "
                           f"({n} nodes: 0..{n - 1}, or -{n}..-1 from the end)")
        return NodeRef(beam=ref.beam, index=ref.index % n)

    def rigid_node(self, name: str, chain: tuple = ()) -> NodeRef:
        """The validated node the rigid element ``name`` hangs from."""
        if name in self._rigid_done:
            return self._rigid_done[name]
        raw = self.rigid[name]
        if name in chain:
            raise Invalid(val.at(raw.where, "node"),
                           "rigid elements form a loop: " + " -> ".join(chain + (name,)))
        where = val.at(raw.where, "node")
        if raw.node.rigid is not None:
            val.lookup(raw.node.rigid, val.at(where, "rigid"), self.rigid, "rigid element")
            self.rigid_node(raw.node.rigid, chain + (name,))
            node = raw.node
        else:
            node = self.resolve(raw.node, where)
        self._rigid_done[name] = node
        return node

    def position(self, ref: NodeRef) -> np.ndarray:
        if ref.rigid is not None:
            return self.position(self.rigid_node(ref.rigid)) + self.rigid[ref.rigid].offset
        return self.beams[ref.beam].node_positions[ref.index]

    def component(self, ref: NodeRef) -> str:
        """The first beam (one without start_node) of the structure holding ``ref``."""
        if ref.rigid is not None:
            return self.component(self.rigid_node(ref.rigid))
        beam = self.beams[ref.beam]
        return beam.name if beam.start_node is None else self.component(beam.start_node)
