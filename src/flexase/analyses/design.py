"""H-infinity design of a model file at its trim, with the reduction checks of the paper's
Fig. 11-13 (``flexase design``), and the controller file the controller FMU bundles.

:func:`design_hinf` trims the aircraft on the plant's basis (:mod:`flexase.modal.basis`,
``plant``) with the paper's two design disturbances (spanwise 1-cos and uniform gusts),
synthesises the controller (:func:`flexase.synthesis.hinf.design`) and reports gamma, the
closed-loop checks, the Hankel singular values of the stable part and how well balanced
truncation and residualisation reproduce the flap-to-angle-of-attack response.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from flexase.analyses.report import Report, detail
from flexase.dynamics.measurements import measure
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError
from flexase.modal.basis import choose_n_modes
from flexase.model import as_model
from flexase.solvers.trim import TrimResult
from flexase.structure import build_structure
from flexase.synthesis.hinf import HinfDesign, design_for_structure
from flexase.synthesis.reduction import balanced_reduction, stable_hankel_singular_values

__all__ = ["DESIGN_FILES", "DesignReport", "closed_loop_controller", "darpa_gust_loop", "design_controller_file",
           "design_hinf", "write_controller_file"]

DESIGN_FILES = ("controller.npz", "hankel.png", "bode.png", "poles.png")
UNITS = {"v": "m/s", "w": "rad/s", "f": "N", "M": "N.m", "P": "rad"}
"""Controller-file units of the measured quantities (by their first letter)."""


def write_controller_file(path, design: HinfDesign, system: AeroelasticSystem, trim: TrimResult) -> None:
    """Write the controller file of the controller FMU (:mod:`flexase.fmi.controller_file`):
    absolute measurements in, absolute commands out (flaps in degrees, thrust in newtons),
    about the operating point of the trim."""
    from flexase.fmi.controller_file import save_controller

    y0 = measure(system, trim.state, trim.state)
    nc = len(system.control_names)
    scale = np.ones(len(design.output_names))
    scale[:nc] = np.degrees(1.0)  # rad -> deg on the flap commands
    u0 = np.concatenate([np.degrees(trim.inputs[:nc]), trim.inputs[nc:]])
    by_name = {m.name: m.quantity for m in system.structure.model.measurements}
    quantities = [by_name.get(n, n) for n in design.input_names]
    save_controller(
        path, design.a, design.b, scale[:, None] * design.c, scale[:, None] * design.d, u0,
        np.array([y0[n] for n in design.input_names]), design.input_names, [UNITS[q[0]] for q in quantities],
        design.output_names, ["deg" if n.endswith("_deg") else "N" for n in design.output_names],
        description=(f"H-infinity controller of {system.structure.model.name}: gamma {design.gamma:.4g} "
                     f"(optimum {design.gamma_opt:.4g}), {design.order}-state design model"))


def _response(sys, omega, output: int, inp: int) -> np.ndarray:
    """Complex frequency response (m,) of one channel of a StateSpace."""
    return np.asarray(sys[output, inp](1j * np.asarray(omega)), complex).ravel()


@dataclass
class DesignReport(Report):
    """An H-infinity design at the trim and its checks (:func:`design_hinf`).

    Attributes
    ----------
    n_modes, n_states_full, order : int
        Modal basis, states of the full-order symmetric model, states of the design model.
    gamma, gamma_opt : float
        Synthesis level and its optimum.
    stable : bool
        The full-order closed loop is stable.
    slowest_decay_1_s : float
        -max Re of the full-order closed-loop poles [1/s].
    open_loop_unstable : ndarray, complex
        Open-loop poles with Re > 1e-9 [1/s] (JSON ``[[re, im], ...]``).
    hinf_norm, hinf_norm_full : float
        Weighted closed-loop norm with the reduced and with the full-order model.
    hankel_singular_values : list of float
        The 20 largest of the stable part.
    bode_error, bode_error_below_1_rad_s : dict
        ``truncate`` / ``matchdc``: max error of the reduced flap-to-angle-of-attack
        response against the full model up to 10 rad/s / 1 rad/s, relative to its peak.
    dc_gain_error : dict
        ``truncate`` / ``matchdc``: relative DC-gain error.
    files : list of str
        Written into ``out`` (empty without it).
    design : HinfDesign
        The controller and its models (not a JSON key).
    system : AeroelasticSystem
    trim : TrimResult
    """

    n_modes: int
    n_states_full: int
    order: int
    gamma: float
    gamma_opt: float
    stable: bool
    slowest_decay_1_s: float
    open_loop_unstable: np.ndarray
    hinf_norm: float
    hinf_norm_full: float
    hankel_singular_values: list
    bode_error: dict
    bode_error_below_1_rad_s: dict
    dc_gain_error: dict
    files: list
    design: HinfDesign = detail()
    system: AeroelasticSystem = detail()
    trim: TrimResult = detail()
    hsv: np.ndarray = detail()
    bode: tuple = detail()

    def write_controller(self, path) -> None:
        """Write the controller file (:func:`write_controller_file`)."""
        write_controller_file(path, self.design, self.system, self.trim)

    def plot(self, out: str | PathLike) -> list[str]:
        """Write ``hankel.png`` (Fig. 11), ``bode.png`` (Fig. 12), ``poles.png`` (Fig. 13)."""
        from flexase.io import plots

        out = Path(out)
        name = self.system.structure.model.name
        omega, curves, unit, what = self.bode
        plots.plot_hankel(self.hsv, title=f"{name}: stable part, {self.n_states_full} states",
                          path=out / "hankel.png")
        controls = list(self.system.control_names)
        inp = controls.index("flap_symmetric") if "flap_symmetric" in controls else 0
        plots.plot_bode(omega, curves, unit=unit, title=f"{controls[inp] if controls else 'input 0'} to {what}",
                        path=out / "bode.png")
        plots.plot_poles(self.design.open_loop_poles_full, self.design.poles_full,
                         title=f"{name}: full-order poles, |s| < 2 rad/s", path=out / "poles.png")
        return ["hankel.png", "bode.png", "poles.png"]


def design_hinf(model, *, payload_kg: float | None = None, n_modes: int | None = None, order: int = 20,
                out: str | PathLike | None = None) -> DesignReport:
    """H-infinity design of a free-flying model at its trim (paper Sec. III.B, IV.C).

    Parameters
    ----------
    model : str, path-like or flexase.model.Model
    payload_kg : float, optional
    n_modes : int, optional
        Modal basis (default: the plant's, so the controller fits the plant FMU).
    order : int
        States of the balanced-truncation design model (>= 2).
    out : folder, optional
        Write ``controller.npz`` and the figures ``hankel.png``, ``bode.png``, ``poles.png``.

    Raises
    ------
    InputError
        A clamped model, ``order`` < 2, ``n_modes`` out of range.
    TrimFailed, DesignFailed
        The trim does not converge; the controller does not stabilise the full-order model.
    """
    if order < 2:
        raise InputError(f"order = {order}: must be at least 2")
    loaded = as_model(model, payload_kg=payload_kg)
    structure = build_structure(loaded)
    if not structure.fe.free:
        raise InputError(f"{loaded.path}: controller design needs a free-flying model (boundary = \"free\")")
    n = choose_n_modes(structure, n_modes, "plant", min_elastic=1)
    system, result, design = design_for_structure(structure, n, order)
    full = design.full_model
    full_ss = full.statespace()
    hsv = stable_hankel_singular_values(full_ss)
    reduced = {"truncate": design.reduced_model, "matchdc": balanced_reduction(full_ss, order, "matchdc")}
    controls = list(system.control_names)
    inp = controls.index("flap_symmetric") if "flap_symmetric" in controls else 0
    quantities = {m.name: m.quantity for m in loaded.measurements}
    names = full.measurement_names
    v3 = [i for i, name in enumerate(names) if quantities.get(name) == "v3"]
    output = v3[0] if v3 else 0
    to_alpha = -np.degrees(1.0) / system.airspeed if v3 else 1.0  # d alpha = -d v3 / V
    omega = np.logspace(-2, 2, 300)
    curves = {"full order": _response(full_ss, omega, output, inp) * to_alpha}
    labels = {"truncate": "balanced truncation", "matchdc": "residualisation"}
    errors, low_errors, dc_errors = {}, {}, {}
    band, low = omega <= 10.0, omega <= 1.0
    dc_full = np.asarray(full_ss[output, inp].dcgain()).item()
    ref = curves["full order"]
    for method, reduced_ss in reduced.items():
        g = _response(reduced_ss, omega, output, inp) * to_alpha
        curves[f"{labels[method]}, {order} states"] = g
        errors[method] = float(np.abs(g - ref)[band].max() / np.abs(ref[band]).max())
        low_errors[method] = float(np.abs(g - ref)[low].max() / np.abs(ref[low]).max())
        dc = np.asarray(reduced_ss[output, inp].dcgain()).item()
        dc_errors[method] = float(abs(dc - dc_full) / abs(dc_full))
    unit = "deg/deg" if v3 else ""
    what = "angle of attack (-v3/V)" if v3 else names[output]
    opened = design.open_loop_poles_full
    report = DesignReport(
        n_modes=n, n_states_full=len(full.a), order=design.order, gamma=design.gamma, gamma_opt=design.gamma_opt,
        stable=design.stable, slowest_decay_1_s=float(-design.poles_full.real.max()),
        open_loop_unstable=opened[opened.real > 1e-9], hinf_norm=design.hinf_norm,
        hinf_norm_full=design.hinf_norm_full, hankel_singular_values=[float(h) for h in hsv[:20]],
        bode_error=errors, bode_error_below_1_rad_s=low_errors, dc_gain_error=dc_errors, files=[],
        design=design, system=system, trim=result, hsv=hsv, bode=(omega, curves, unit, what))
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        report.write_controller(out / "controller.npz")
        report.files = ["controller.npz"] + report.plot(out)
    return report


def design_controller_file(model, out_path, *, payload_kg: float | None = None, n_modes: int | None = None,
                           order: int = 20) -> HinfDesign:
    """Design the H-infinity controller of a model at its trim (on the plant's basis unless
    ``n_modes`` is given) and write its controller file to ``out_path``; no figures."""
    loaded = as_model(model, payload_kg=payload_kg)
    structure = build_structure(loaded)
    if not structure.fe.free:
        raise InputError(f"{loaded.path}: controller design needs a free-flying model (boundary = \"free\")")
    n = choose_n_modes(structure, n_modes, "plant", min_elastic=1)
    system, result, design = design_for_structure(structure, n, order)
    write_controller_file(out_path, design, system, result)
    return design


def closed_loop_controller(model, controller=None, *, payload_kg: float | None = None,
                           n_modes: int | None = None, out: str | PathLike | None = None):
    """The controller of a closed-loop analysis: the controller file ``controller`` (path),
    a loaded one (:class:`flexase.fmi.controller_file.ControllerData`), or, when None, one
    designed now (:func:`design_controller_file`) into ``out``/controller.npz (``out``
    required then).

    Returns
    -------
    (path or None, ControllerData)

    Raises
    ------
    InputError
        No such file, an FMU instead of its controller file, a malformed file.
    """
    from flexase.fmi.controller_file import ControllerData, load_controller

    if isinstance(controller, ControllerData):
        return None, controller
    if controller is not None:
        path = Path(controller)
        if not path.is_file():
            raise InputError(f"controller {path}: no such controller file")
        if path.suffix.lower() == ".fmu":
            raise InputError(f"controller {path}: give the controller file (.npz) the FMU was built from "
                             "(it is inside the FMU as resources/controller.npz), not the FMU")
        return path, load_controller(path)
    if out is None:
        raise InputError("no controller given: pass a controller file, or an output folder to design one into")
    path = Path(out) / "controller.npz"
    Path(out).mkdir(parents=True, exist_ok=True)
    design_controller_file(model, path, payload_kg=payload_kg, n_modes=n_modes)
    return path, load_controller(path)


def darpa_gust_loop(model, controller=None, *, payload_kg: float | None = None, n_modes: int | None = None,
                    out: str | PathLike | None = None):
    """The trimmed free-flying aircraft with the DARPA spanwise gust shape (eq. 45) closed
    by a controller (:func:`closed_loop_controller`), on the plant's basis unless told:
    the start of every closed-loop gust analysis.

    Returns
    -------
    (ClosedLoop, controller path or None)

    Raises
    ------
    InputError
        A clamped model, ``n_modes`` out of range, a bad controller file.
    TrimFailed
        If the trim does not converge.
    """
    from flexase.synthesis.closed_loop import darpa_closed_loop

    loaded = as_model(model, payload_kg=payload_kg)
    structure = build_structure(loaded)
    if not structure.fe.free:
        raise InputError(f"{loaded.path}: a closed-loop gust analysis needs a free-flying model "
                         "(boundary = \"free\")")
    n = choose_n_modes(structure, n_modes, "plant", min_elastic=1)
    path, data = closed_loop_controller(loaded, controller, n_modes=n, out=out)
    return darpa_closed_loop(structure, data, n), path
