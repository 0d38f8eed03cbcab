"""Structural model: mesh, linear FE, normal and intrinsic modes, shape recovery."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase import limits
from flexase.errors import BasisError
from flexase.model import Model, ModelError
from flexase.structure.fem import FEModel, assemble
from flexase.structure.mesh import Mesh, build_mesh
from flexase.structure.modes import (IntrinsicModes, NormalModes, SingularMass, SingularStructure, intrinsic_modes,
                                     normal_modes)


@dataclass(frozen=True)
class Structure:
    """A model with its mesh, FE matrices and all its normal modes."""

    model: Model
    mesh: Mesh
    fe: FEModel
    modes: NormalModes

    def intrinsic(self, n_modes: int | None = None, symmetric_only: bool = False) -> IntrinsicModes:
        """Intrinsic modes of the rigid-body modes plus the lowest elastic ones.

        Parameters
        ----------
        n_modes : int, optional
            Total number of modes N (rigid-body modes included); all if None.
        symmetric_only : bool
            Keep only symmetric elastic modes (free-flying symmetric aircraft).
        """
        n_rigid = int(self.modes.rigid.sum())
        n_elastic = None if n_modes is None else n_modes - n_rigid
        if n_elastic is not None and n_elastic < 0:
            raise BasisError(f"n_modes = {n_modes} is fewer than the {n_rigid} rigid-body modes")
        return intrinsic_modes(self.modes.select(n_elastic, symmetric_only))


def build_structure(model: Model, payload_kg: float | None = None) -> Structure:
    """Mesh, assemble and solve the normal modes of ``model``.

    Parameters
    ----------
    model : Model
    payload_kg : float, optional
        Payload mass [kg] at the model's payload node (default: the model's
        own payload mass, if it has a payload).
    """
    mesh = build_mesh(model)
    extra = []
    if model.payload is not None:
        mass = model.payload.mass if payload_kg is None else float(payload_kg)
        if mass > 0.0:
            extra.append((mesh.node(model.payload.node), mass, model.payload.offset, np.zeros((3, 3))))
    elif payload_kg:
        raise ModelError(model.path, "", "the model defines no [payload]")
    limits.check_memory(limits.structure_bytes(mesh.n_nodes),
                        f"{model.path}: the normal modes of {mesh.n_nodes} nodes ({6 * mesh.n_nodes} dof)",
                        "use fewer elements")
    fe = assemble(model, mesh, extra)
    try:
        with np.errstate(all="ignore"):
            normal = normal_modes(fe)
    except SingularMass as exc:
        raise ModelError(model.path, _dof_table(model, fe, exc.dof), str(exc)) from None
    except (SingularStructure, np.linalg.LinAlgError) as exc:
        raise _singular(model, str(exc)) from None
    if not (np.all(np.isfinite(normal.omega)) and np.all(np.isfinite(normal.shapes))):
        raise _singular(model, "non-finite frequencies or mode shapes")
    return Structure(model, mesh, fe, normal)


def _singular(model: Model, reason: str) -> ModelError:
    """The error of a structure whose normal modes cannot be computed, naming its sections."""
    where = f"section.{next(iter(model.sections))}" if len(model.sections) == 1 else "section"
    return ModelError(model.path, where, f"the structure is numerically singular ({reason}): check the "
                                         "magnitudes of the section stiffnesses and masses and the element lengths")


def _dof_table(model: Model, fe: FEModel, dof: int) -> str:
    """The table path of the mass data of a free dof (reduced index) of ``fe``."""
    column = fe.reduction[:, dof].toarray().ravel()
    node, component = divmod(int(np.argmax(np.abs(column))), 6)
    key = "mass_per_length" if component < 3 else "inertia_per_length"
    mesh = fe.mesh
    touching = np.flatnonzero(np.any(mesh.element_nodes == node, axis=1))
    if len(touching):
        return f"section.{mesh.element_sections[touching[0]]}.{key}"
    rigid = [name for name, n in mesh.rigid_nodes.items() if n == node]
    if rigid:
        return f"rigid[{[r.name for r in model.rigid_elements].index(rigid[0])}]"
    return "mass"


__all__ = ["Structure", "build_structure"]
