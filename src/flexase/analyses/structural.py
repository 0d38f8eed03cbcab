"""Structural analyses of a model file: its normal modes and its nonlinear static
deflection under the model's loads (``flexase modes``, ``flexase static``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.analyses.report import Report, detail
from flexase.errors import InputError
from flexase.modal.basis import choose_n_modes, modal_basis
from flexase.model import as_model
from flexase.model import values as val
from flexase.solvers.statics import StaticSolution, model_loads, solve_static
from flexase.structure import Structure, build_structure

__all__ = ["ModesReport", "StaticReport", "modes", "static"]


@dataclass
class ModesReport(Report):
    """Natural frequencies of a model (:func:`modes`).

    Attributes
    ----------
    model : str
        The model's name.
    n_modes : int
    frequencies_rad_s, frequencies_hz : list of float (n_modes,)
        Ascending; rigid-body modes exactly 0.
    mode_types : list of str (n_modes,)
        ``rigid:<motion>``, ``symmetric``, ``antisymmetric`` or ``elastic``.
    total_mass_kg : float
    structure : Structure
        Mesh, FE matrices and every normal mode (not a JSON key).
    """

    model: str
    n_modes: int
    frequencies_rad_s: list
    frequencies_hz: list
    mode_types: list
    total_mass_kg: float
    structure: Structure = detail()


def modes(model, *, n_modes: int | None = None, payload_kg: float | None = None) -> ModesReport:
    """Natural frequencies and mode types of the lowest ``n_modes`` modes (all by default).

    Parameters
    ----------
    model : str, path-like or flexase.model.Model
    n_modes : int, optional
    payload_kg : float, optional
        Payload mass [kg] (models with a ``[payload]``).

    Raises
    ------
    InputError
        ``n_modes`` not an integer or beyond the modes of the model (or a bad model file).

    Examples
    --------
    >>> import flexase
    >>> report = flexase.modes("models/goland.toml", n_modes=2)
    >>> [round(f, 2) for f in report.frequencies_hz]  # 1st bending, 1st torsion [Hz]
    [7.66, 15.25]
    """
    val.argument(n_modes, "n_modes", val.integer, minimum=1, optional=True)
    loaded = as_model(model, payload_kg=payload_kg)
    structure = build_structure(loaded)
    normal = structure.modes
    n = normal.n_modes if n_modes is None else int(n_modes)
    if not 1 <= n <= normal.n_modes:
        raise InputError(f"n_modes = {n}: the model has only {normal.n_modes} modes")
    omega = normal.omega[:n]
    return ModesReport(model=loaded.name, n_modes=n, frequencies_rad_s=[float(w) for w in omega],
                       frequencies_hz=[float(w / (2 * np.pi)) for w in omega],
                       mode_types=normal.mode_types()[:n], total_mass_kg=structure.fe.total_mass,
                       structure=structure)


@dataclass
class StaticReport(Report):
    """Nonlinear static deflection of a clamped model (:func:`static`).

    Attributes
    ----------
    model : str
    converged : bool
    message : str
    n_modes : int
    load_scale : float
        Factor on every static load of the model.
    iterations : int
        Newton iterations.
    tip_position_m : list of float (3,)
        Deformed global position of the first node of node set ``tip`` [m].
    node_positions_m : list (n_nodes, 3)
        Deformed global position of every node, in model order [m].
    solution : StaticSolution
        Modal forces and the deformed shape (not a JSON key).
    """

    model: str
    converged: bool
    message: str
    n_modes: int
    load_scale: float
    iterations: int
    tip_position_m: list
    node_positions_m: list
    solution: StaticSolution = detail()


def static(model, *, n_modes: int | None = None, load_scale: float = 1.0) -> StaticReport:
    """Nonlinear static solution (q1 = 0) of a clamped model under its ``[[load]]`` entries
    times ``load_scale``, on the policy's basis (:mod:`flexase.modal.basis`, ``static``).

    Raises
    ------
    InputError
        A free-flying model, no node set ``tip``, ``n_modes`` out of range, ``load_scale``
        not a finite number.

    Examples
    --------
    >>> import flexase
    >>> report = flexase.static("models/elastica.toml", n_modes=20)
    >>> report.converged, [round(x, 3) for x in report.tip_position_m]  # [m]
    (True, [0.947, 0.0, -0.293])
    """
    load_scale = val.argument(load_scale, "load_scale", val.number)
    loaded = as_model(model)
    structure = build_structure(loaded)
    if structure.fe.free:
        raise InputError(f"{loaded.path}: 'static' needs a clamped model (boundary = \"clamped\"); "
                         "a free-flying model is trimmed instead")
    if "tip" not in loaded.node_sets:
        raise InputError(f"{loaded.path}: the model has no node set 'tip'")
    n = choose_n_modes(structure, n_modes, "static")
    sol = solve_static(structure, modal_basis(structure, n), model_loads(structure, load_scale))
    tip = structure.mesh.node(loaded.node_sets["tip"][0])
    return StaticReport(model=loaded.name, converged=bool(sol.converged), message=sol.message, n_modes=n,
                        load_scale=load_scale, iterations=sol.iterations,
                        tip_position_m=[float(x) for x in sol.shape.positions[tip]],
                        node_positions_m=sol.shape.positions.tolist(), solution=sol)
