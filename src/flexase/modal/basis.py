"""The mode-basis policy: how many modes each kind of analysis uses unless told, which
modes they are, and the admissible range.  Every command, the API, the H-infinity design
and the plant FMU take their basis from here.

Which modes: all rigid-body modes plus the lowest elastic ones; for a free-flying model
that is symmetric about the xz-plane only the symmetric elastic modes (its symmetric
controls and gusts cannot excite the antisymmetric ones, and the trim is symmetric).

How many, unless told (rigid-body modes included):

==============  ====================================================================
purpose         default
==============  ====================================================================
``static``      :data:`STATIC_MODES` (or every mode): elastica within 0.1% at
                P L^2/EI = 1..10 (tests/test_statics.py)
``flutter``     :data:`FLUTTER_MODES`: the paper's 11 bending/torsion + 1 axial modes
``flight``      :data:`FLIGHT_MODES` (6 rigid + 144 symmetric, or every one): trim
                within 0.005 deg (alpha) and 0.05 deg (flap) of 300 modes (docs/paper.md)
``plant``       6 rigid + :data:`PLANT_ELASTIC_MODES_FREE` symmetric for a free model,
                :data:`PLANT_MODES_CLAMPED` for a clamped one: the plant FMU, the
                in-process closed loop and the H-infinity design (150 modes for the
                flying wing: trim within 0.05 deg of 300 modes, as ``flight``)
==============  ====================================================================
"""

from __future__ import annotations

import numpy as np

from flexase import limits
from flexase.errors import BasisError, InputError

__all__ = ["BasisError", "FLIGHT_MODES", "FLUTTER_MODES", "PLANT_ELASTIC_MODES_FREE", "PLANT_MODES_CLAMPED",
           "PURPOSES", "STATIC_MODES", "available_modes", "choose_n_modes", "default_n_modes", "modal_basis",
           "symmetric_basis"]

STATIC_MODES = 150
FLUTTER_MODES = 12
FLIGHT_MODES = 150
PLANT_ELASTIC_MODES_FREE = 144
PLANT_MODES_CLAMPED = 12
N_RIGID = 6
PURPOSES = ("static", "flutter", "flight", "plant")


def default_n_modes(model, purpose: str) -> int:
    """Modes (rigid-body modes included) for ``purpose`` unless told, before capping
    at the modes the structure has.

    Parameters
    ----------
    model : flexase.model.Model
    purpose : {"static", "flutter", "flight", "plant"}
    """
    if purpose == "static":
        return STATIC_MODES
    if purpose == "flutter":
        return FLUTTER_MODES
    if purpose == "flight":
        return FLIGHT_MODES
    if purpose == "plant":
        return N_RIGID + PLANT_ELASTIC_MODES_FREE if model.boundary == "free" else PLANT_MODES_CLAMPED
    raise InputError(f"purpose {purpose!r}: one of {PURPOSES}")


def symmetric_basis(structure) -> bool:
    """True if the basis keeps only symmetric elastic modes (a free-flying model
    symmetric about the xz-plane)."""
    return bool(structure.fe.free and np.any(structure.modes.symmetry != 0))


def available_modes(structure) -> int:
    """Largest basis: every rigid-body mode plus every admissible elastic mode."""
    modes = structure.modes
    if symmetric_basis(structure):
        return int(modes.rigid.sum() + np.sum((modes.symmetry == 1) & ~modes.rigid))
    return int(modes.n_modes)


def choose_n_modes(structure, n_modes: int | None = None, purpose: str = "flight", *,
                   rigid: bool = False, min_elastic: int = 0) -> int:
    """The number of modes to use, checked against the structure.

    Parameters
    ----------
    structure : flexase.structure.Structure
    n_modes : int, optional
        Asked for (rigid-body modes included); default :func:`default_n_modes`, capped at
        :func:`available_modes` for ``static`` and ``flight``.
    purpose : {"static", "flutter", "flight", "plant"}
    rigid : bool
        The rigid aircraft: the 6 rigid-body modes only (free-flying models).
    min_elastic : int
        Elastic modes needed at least (a closed loop needs 1).

    Returns
    -------
    int

    Raises
    ------
    BasisError
        Outside ``[n_rigid + min_elastic, available]``, or ``rigid`` with another count.
    """
    n_rigid = int(structure.modes.rigid.sum())
    available = available_modes(structure)
    if rigid:
        if not structure.fe.free:
            raise BasisError("rigid: only a free-flying model has a rigid-body basis")
        if n_modes not in (None, n_rigid):
            raise BasisError(f"rigid uses the {n_rigid} rigid-body modes; n_modes = {n_modes} contradicts it")
        return n_rigid
    if isinstance(n_modes, bool) or (n_modes is not None and not isinstance(n_modes, (int, np.integer))):
        raise BasisError(f"n_modes = {n_modes!r} is not an integer")
    n = default_n_modes(structure.model, purpose) if n_modes is None else int(n_modes)
    if n_modes is None and purpose in ("static", "flight"):
        n = min(n, available)
    low = max(n_rigid + min_elastic, 1)
    if not low <= n <= available:
        what = ("6 rigid + every symmetric mode" if symmetric_basis(structure) else "every mode")
        raise BasisError(f"n_modes = {n}: need {low}"
                         + (f" (the {n_rigid} rigid-body modes" + (" + 1 elastic" if min_elastic else "") + ")"
                            if n_rigid else "")
                         + f" to {available} ({what})")
    return n


def modal_basis(structure, n_modes: int):
    """The intrinsic modes of the basis of ``n_modes`` modes (the policy's choice of modes).

    Returns
    -------
    flexase.structure.modes.IntrinsicModes

    Raises
    ------
    flexase.errors.ResourceError
        If the basis and a simulation on it would need more memory than :data:`flexase.limits.MEMORY`.
    """
    n_nodes = structure.mesh.n_nodes
    limits.check_memory(limits.basis_bytes(int(n_modes), n_nodes),
                        f"a basis of {int(n_modes)} modes on {n_nodes} nodes", "use fewer modes")
    return structure.intrinsic(int(n_modes), symmetric_only=symmetric_basis(structure))
