"""Finite-element mesh of a beam assembly: nodes, elements and their frames.

A :class:`Mesh` is the discretised geometry of a :class:`flexase.model.Model`:
beam nodes in model order (beam by beam, segment by segment), then the end
nodes of the rigid elements in model order.  Frames are 3x3 rotation matrices
whose columns are the local axes (b1, b2, b3) in global components.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.model import Model, ModelError, NodeRef


@dataclass(frozen=True)
class RigidLink:
    """Node ``slave`` moves rigidly with node ``master``; ``offset`` (3,) [m]
    is the slave position minus the master position (global, undeformed)."""

    master: int
    slave: int
    offset: np.ndarray


@dataclass(frozen=True)
class Mesh:
    """Discretised beam assembly.

    Attributes
    ----------
    positions : ndarray, shape (n_nodes, 3)
        Undeformed nodal positions [m], global frame.
    node_frames : ndarray, shape (n_nodes, 3, 3)
        Nodal frames (columns b1, b2, b3 in global components).
    element_nodes : ndarray of int, shape (n_elements, 2)
        Start and end node of every beam element.
    element_frames : ndarray, shape (n_elements, 3, 3)
        Element frames (b1 along the element).
    element_lengths : ndarray, shape (n_elements,)
        [m].
    element_sections : tuple of str, length n_elements
        Section name of every element.
    element_beam, element_segment : ndarray of int, shape (n_elements,)
        Beam index (model order) and segment index within that beam.
    beam_nodes : dict of str to ndarray of int
        Node indices of every beam, from its start.
    rigid_nodes : dict of str to int
        End node of every rigid element.
    rigid_links : tuple of RigidLink
    """

    positions: np.ndarray
    node_frames: np.ndarray
    element_nodes: np.ndarray
    element_frames: np.ndarray
    element_lengths: np.ndarray
    element_sections: tuple[str, ...]
    element_beam: np.ndarray
    element_segment: np.ndarray
    beam_nodes: dict
    rigid_nodes: dict
    rigid_links: tuple[RigidLink, ...]

    @property
    def n_nodes(self) -> int:
        return len(self.positions)

    @property
    def n_elements(self) -> int:
        return len(self.element_nodes)

    def node(self, ref: NodeRef) -> int:
        """Global index of the node named by ``ref``."""
        if ref.rigid is not None:
            return self.rigid_nodes[ref.rigid]
        return int(self.beam_nodes[ref.beam][ref.index])

    def nodes(self, refs) -> np.ndarray:
        """Global indices of a sequence of :class:`NodeRef`."""
        return np.array([self.node(r) for r in refs], dtype=int)


def frame_from(direction: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Frame with b1 along ``direction`` and b2 the part of ``forward`` normal
    to it; returns (3, 3) with columns b1, b2, b3."""
    b1 = np.asarray(direction, float) / np.linalg.norm(direction)
    f = np.asarray(forward, float)
    b2 = f - (f @ b1) * b1
    norm = np.linalg.norm(b2)
    if norm < 1e-9:
        raise RuntimeError("forward vector parallel to the beam direction (the loader and the rigid-element "
                           "frames exclude it: a bug)")
    b2 /= norm
    return np.column_stack([b1, b2, np.cross(b1, b2)])


def build_mesh(model: Model) -> Mesh:
    """Discretise ``model`` into nodes and two-node beam elements.

    Parameters
    ----------
    model : Model

    Returns
    -------
    Mesh
    """
    positions: list[np.ndarray] = []
    frames: list[np.ndarray] = []
    elements, el_frames, el_lengths, el_sections, el_beam, el_segment = [], [], [], [], [], []
    beam_nodes: dict[str, np.ndarray] = {}
    rigid_nodes: dict[str, int] = {}

    def lookup(ref: NodeRef) -> int:
        if ref.rigid is not None:
            return rigid_nodes[ref.rigid]
        return int(beam_nodes[ref.beam][ref.index])

    for ib, beam in enumerate(model.beams):
        if beam.start_node is not None:
            first = lookup(beam.start_node)
            new_first = False
        else:
            positions.append(np.asarray(beam.segments[0].start, float))
            frames.append(None)
            first = len(positions) - 1
            new_first = True
        nodes = [first]
        for iseg, seg in enumerate(beam.segments):
            frame = frame_from(seg.direction, seg.forward)
            h = seg.length / seg.n_elements
            start = positions[nodes[-1]]
            for i in range(seg.n_elements):
                positions.append(start + (i + 1) * h * frame[:, 0])
                frames.append(frame)
                n0 = nodes[-1]
                n1 = len(positions) - 1
                if n0 != first or new_first:
                    frames[n0] = frame  # a node takes the frame of the element starting at it
                elements.append((n0, n1))
                el_frames.append(frame)
                el_lengths.append(h)
                el_sections.append(seg.section)
                el_beam.append(ib)
                el_segment.append(iseg)
                nodes.append(n1)
        beam_nodes[beam.name] = np.array(nodes, dtype=int)

    links = []
    for rigid in model.rigid_elements:
        master = lookup(rigid.node)
        offset = np.asarray(rigid.offset, float)
        positions.append(positions[master] + offset)
        forward = frames[master][:, 1]
        if np.linalg.norm(np.cross(offset, forward)) < 1e-9 * np.linalg.norm(offset):
            forward = frames[master][:, 2]
        frames.append(frame_from(offset, forward))
        slave = len(positions) - 1
        rigid_nodes[rigid.name] = slave
        links.append(RigidLink(master, slave, offset))

    if not elements:
        raise ModelError(model.path, "beam", "the model has no beam elements")
    return Mesh(
        positions=np.array(positions),
        node_frames=np.array(frames),
        element_nodes=np.array(elements, dtype=int),
        element_frames=np.array(el_frames),
        element_lengths=np.array(el_lengths),
        element_sections=tuple(el_sections),
        element_beam=np.array(el_beam, dtype=int),
        element_segment=np.array(el_segment, dtype=int),
        beam_nodes=beam_nodes,
        rigid_nodes=rigid_nodes,
        rigid_links=tuple(links),
    )
