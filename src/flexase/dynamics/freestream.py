"""The freestream mode of a clamped model in an airstream (the paper's treatment of
the Goland wing): a prescribed forward rigid-body translation, amplitude held at the
airspeed, appended to the velocity basis.  It enters the quadratic terms and the
aerodynamics but has no equation of its own (see :mod:`flexase.dynamics.system`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from flexase.structure import Structure
from flexase.structure.modes import IntrinsicModes

__all__ = ["with_freestream"]


def with_freestream(structure: Structure, modes: IntrinsicModes) -> IntrinsicModes:
    """``modes`` with a unit forward-translation velocity field (1 m/s along
    global x) appended as a last, non-elastic velocity mode."""
    mesh = structure.mesh
    ex = np.array([1.0, 0.0, 0.0])
    nodes = np.zeros((1, mesh.n_nodes, 6))
    nodes[0, :, :3] = np.einsum("nia,i->na", mesh.node_frames, ex)
    gauss = np.zeros((1, mesh.n_elements, 2, 6))
    gauss[0, :, :, :3] = np.einsum("eia,i->ea", mesh.element_frames, ex)[:, None, :]
    return dataclasses.replace(modes, omega=np.append(modes.omega, 0.0),
                               phi1=np.concatenate([modes.phi1, nodes]),
                               phi1_gauss=np.concatenate([modes.phi1_gauss, gauss]))
