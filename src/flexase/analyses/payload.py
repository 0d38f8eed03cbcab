"""Payload sweeps of trim and stability (paper Fig. 5-7), their CSV table and figures
(``flexase figures``)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexase import limits
from flexase.analyses.report import Report, detail
from flexase.analyses.stability import StabilityResult, stability
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError
from flexase.modal.basis import choose_n_modes, modal_basis
from flexase.model import Model, as_model, with_payload
from flexase.solvers.trim import TrimResult, trim
from flexase.structure import build_structure

# Patil & Hodges (2006), Table 3 test case, as read off their trim figure: payload [kg] ->
# (alpha [deg], flap [deg]); thrust about 37 N per propeller throughout.
PATIL_FLEXIBLE = {0.0: (3.07, 5.96), 227.0: (4.92, 0.44)}
PATIL_RIGID = {0.0: (3.12, 5.92), 227.0: (4.56, 4.54)}
PATIL_THRUST_PER_ENGINE = 37.0
PATIL_BOUNDARY_FRACTION = 0.51

POUND_KG = 0.45359237

# Patil & Hodges (2006), trim over payload, as digitised from their figure in
# the reference data of AeroBeams.jl (test/referenceData/Helios): payloads
# [lb], values [deg].
_PATIL_DIGITISED_LB = {
    "alpha_flexible": (
        [3.667, 45.84, 82.30, 116.6, 167.0, 224.2, 291.6, 335.3, 375.9, 414.7, 432.6, 450.4, 474.7, 498.0],
        [3.072, 3.178, 3.276, 3.382, 3.534, 3.701, 3.915, 4.073, 4.236, 4.408, 4.500, 4.597, 4.753, 4.917]),
    "flap_flexible": (
        [3.045, 16.93, 36.43, 53.68, 70.10, 85.38, 100.1, 117.9, 133.1, 149.4, 165.5, 184.0, 201.4, 213.9,
         227.5, 243.6, 260.3, 275.5, 290.0, 306.3, 319.5, 333.7, 347.8, 370.7, 398.9, 423.1, 448.9, 472.2,
         498.3],
        [5.965, 5.961, 5.947, 5.914, 5.885, 5.852, 5.816, 5.779, 5.735, 5.666, 5.604, 5.502, 5.411, 5.338,
         5.255, 5.153, 5.025, 4.901, 4.781, 4.602, 4.453, 4.271, 4.107, 3.742, 3.298, 2.744, 2.124, 1.329,
         0.436]),
    "alpha_rigid": (
        [4.723, 21.01, 36.61, 52.11, 67.80, 83.10, 98.90, 115.0, 130.6, 146.1, 161.8, 177.7, 193.7, 208.8,
         225.2, 240.3, 256.1, 271.7, 288.0, 303.0, 318.6, 335.0, 352.1, 366.7, 381.8, 397.3, 413.2, 429.1,
         444.4, 460.3, 476.1, 491.6],
        [3.119, 3.161, 3.208, 3.244, 3.292, 3.340, 3.387, 3.434, 3.482, 3.526, 3.573, 3.617, 3.655, 3.700,
         3.745, 3.795, 3.840, 3.884, 3.932, 3.974, 4.021, 4.075, 4.132, 4.181, 4.232, 4.277, 4.330, 4.375,
         4.420, 4.474, 4.520, 4.561]),
    "flap_rigid": (
        [4.965, 20.90, 36.21, 52.63, 69.84, 84.50, 101.2, 117.2, 133.3, 149.9, 166.0, 181.3, 197.2, 213.6,
         229.9, 245.3, 261.9, 277.9, 293.8, 309.7, 326.0, 341.8, 357.6, 374.1, 389.9, 406.2, 421.8, 437.7,
         454.2, 469.1, 485.1, 498.9],
        [5.922, 5.906, 5.864, 5.844, 5.811, 5.773, 5.724, 5.691, 5.653, 5.612, 5.571, 5.529, 5.500, 5.451,
         5.405, 5.360, 5.306, 5.264, 5.202, 5.165, 5.120, 5.062, 5.029, 4.971, 4.921, 4.871, 4.818, 4.751,
         4.702, 4.652, 4.586, 4.536]),
}
PATIL_CURVES = {name: (np.array(lb) * POUND_KG, np.array(deg)) for name, (lb, deg) in _PATIL_DIGITISED_LB.items()}
"""Patil & Hodges' trim curves: name -> (payload [kg] (m,), value [deg] (m,)),
names ``alpha_flexible``, ``flap_flexible``, ``alpha_rigid``, ``flap_rigid``."""


@dataclass(frozen=True)
class SweepPoint:
    """Trim and stability of one payload."""

    payload_kg: float
    trim: TrimResult
    stability: StabilityResult | None
    positions: np.ndarray  # deformed node positions [m] (n_nodes, 3)


def payload_sweep(model: Model, payloads, n_modes: int, *, with_stability: bool = True) -> list[SweepPoint]:
    """Trim (and linear stability) at each payload [kg], rigid if n_modes == 6.

    Each payload re-solves the modes (the payload is part of the structure);
    each trim starts from the previous one.
    """
    points = []
    start = None
    for payload in payloads:
        structure = build_structure(with_payload(model, float(payload)))
        system = AeroelasticSystem(structure, modal_basis(structure, n_modes))
        result = trim(system, initial=start)
        if not result.converged and start is not None:
            result = trim(system)
        start = result.unknowns if result.converged else None
        st = stability(system, result) if with_stability and result.converged else None
        points.append(SweepPoint(float(payload), result, st, system.shape(result.state).positions))
    return points


def stability_boundary(points: list[SweepPoint]) -> float | None:
    """Payload [kg] where the phugoid real part crosses zero (linear
    interpolation between sweep points), or None."""
    real = [(p.payload_kg, p.stability.phugoid.eigenvalue.real) for p in points if p.stability]
    for (p0, r0), (p1, r1) in zip(real[:-1], real[1:]):
        if r0 <= 0.0 < r1:
            return p0 + (p1 - p0) * (-r0) / (r1 - r0)
    return None


def write_sweep_csv(path, rigid: list[SweepPoint], flexible: list[SweepPoint]) -> Path:
    """One row per payload: rigid and flexible trim and phugoid."""
    path = Path(path)
    header = ["payload [kg]"]
    for tag in ("rigid", "flexible"):
        header += [f"{tag} alpha [deg]", f"{tag} thrust per engine [N]", f"{tag} flap [deg]",
                   f"{tag} tip deflection [m]", f"{tag} phugoid real [1/s]", f"{tag} phugoid imag [1/s]",
                   f"{tag} converged"]
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for r, f in zip(rigid, flexible):
            row = [f"{r.payload_kg:.3f}"]
            for p in (r, f):
                ph = p.stability.phugoid.eigenvalue if p.stability else complex(np.nan, np.nan)
                row += [f"{p.trim.alpha_deg:.6f}", f"{p.trim.thrust_per_engine_N:.6f}", f"{p.trim.flap_deg:.6f}",
                        f"{p.trim.tip_deflection_m:.6f}", f"{ph.real:.6f}", f"{ph.imag:.6f}",
                        str(p.trim.converged)]
            writer.writerow(row)
    return path


FIGURE_FILES = ("root_locus.png", "trim_shapes.png", "trim_sweep.csv", "trim_vs_payload.png")


@dataclass
class PayloadReport(Report):
    """Trim and phugoid over payload, rigid and flexible (:func:`payload_study`; Fig. 5-7).

    Attributes
    ----------
    n_modes : int
        Modes of the flexible aircraft.
    payloads_kg : list of float
    flexible_boundary_kg, rigid_boundary_kg : float or None
        Payload above which the phugoid is unstable (None: stable throughout).
    flexible_boundary_fraction : float or None
        The flexible boundary as a fraction of the maximum payload.
    files : list of str
        Written into ``out`` (empty without it).
    rigid, flexible : list of SweepPoint
        Trim and stability per payload (not JSON keys).
    """

    n_modes: int
    payloads_kg: list
    flexible_boundary_kg: float | None
    flexible_boundary_fraction: float | None
    rigid_boundary_kg: float | None
    files: list
    rigid: list = detail()
    flexible: list = detail()


def payload_study(model, *, points: int = 11, n_modes: int | None = None, out=None) -> PayloadReport:
    """Trim and linear stability at ``points`` payloads from 0 to the maximum, with the 6
    rigid-body modes and with ``n_modes`` modes (the policy's ``flight`` basis by default);
    with ``out`` (a folder) the table ``trim_sweep.csv`` and the figures
    ``trim_vs_payload.png`` (Fig. 5), ``trim_shapes.png`` (Fig. 6) and ``root_locus.png``
    (Fig. 7) are written there.

    Raises
    ------
    InputError
        A clamped model or one without a ``[payload]``; ``n_modes`` out of range.
    flexase.errors.ResourceError
        More ``points`` than :data:`flexase.limits.POINTS`.
    """
    loaded = as_model(model)
    if loaded.boundary != "free" or loaded.payload is None:
        raise InputError(f"{loaded.path}: 'figures' needs a free-flying model with a [payload]")
    if points < 1:
        raise InputError(f"points = {points}: must be >= 1")
    limits.check_count(limits.POINTS, points, "a payload sweep", "use fewer --points")
    structure = build_structure(loaded)
    n = choose_n_modes(structure, n_modes, "flight")
    payloads = np.linspace(0.0, loaded.payload.max_mass, points)
    rigid = payload_sweep(loaded, payloads, 6)
    flexible = payload_sweep(loaded, payloads, n)
    boundary = stability_boundary(flexible)
    files = []
    if out is not None:
        from flexase.io import plots

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_sweep_csv(out / "trim_sweep.csv", rigid, flexible)
        plots.plot_trim_vs_payload(rigid, flexible, reference_thrust=PATIL_THRUST_PER_ENGINE,
                                   reference_curves=PATIL_CURVES, path=out / "trim_vs_payload.png")
        plots.plot_trim_shapes(flexible, structure.mesh.positions, plots.mesh_chains(structure.mesh),
                               path=out / "trim_shapes.png")
        plots.plot_root_locus(rigid, flexible, boundary, path=out / "root_locus.png")
        files = list(FIGURE_FILES)
    return PayloadReport(n_modes=n, payloads_kg=payloads.tolist(), flexible_boundary_kg=boundary,
                         flexible_boundary_fraction=None if boundary is None else boundary / loaded.payload.max_mass,
                         rigid_boundary_kg=stability_boundary(rigid), files=files, rigid=rigid, flexible=flexible)
