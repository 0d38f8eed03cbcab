"""H-infinity design of a model file at its trim, with the reduction checks of the paper's
Fig. 11-13 (``flexase design``), and the controller file the controller FMU bundles.

:func:`design_hinf` trims the aircraft on the plant's basis (:mod:`flexase.modal.basis`,
``plant``) with the gust shapes of a design file (:mod:`flexase.synthesis.spec`; by default
the model's own, ``<model>_hinf.toml`` beside it), synthesises the controller
(:func:`flexase.synthesis.hinf.design`) and reports gamma, the closed-loop checks
(:mod:`flexase.analyses.design_checks`: decay, phugoid damping, the nonlinear design gust,
other payloads), the Hankel singular values of the stable part and how well balanced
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
from flexase.model import values as val
from flexase.solvers.trim import TrimResult
from flexase.structure import build_structure
from flexase.synthesis.hinf import HinfDesign, design_for_structure, reduce_model
from flexase.synthesis.reduction import stable_hankel_singular_values
from flexase.synthesis.spec import DesignSpec, default_spec_path, load_design_spec

__all__ = ["DESIGN_FILES", "DesignReport", "closed_loop_controller", "controller_data", "darpa_gust_loop",
           "design_controller_file", "design_hinf", "design_spec", "write_controller_file"]

DESIGN_FILES = ("controller.npz", "hankel.png", "bode.png", "poles.png")
UNITS = {"v": "m/s", "w": "rad/s", "f": "N", "M": "N.m", "P": "rad"}
"""Controller-file units of the measured quantities (by their first letter)."""


def design_spec(model, spec=None) -> DesignSpec:
    """The design file of a design: ``spec`` (a path or a loaded :class:`DesignSpec`), or
    when None the model's own, ``<model stem>_hinf.toml`` beside its model file
    (:func:`flexase.synthesis.spec.default_spec_path`).

    Raises
    ------
    InputError
        No design file given and none beside the model file, ``spec`` neither a file name
        nor a DesignSpec.
    DesignSpecError
        A malformed design file.
    """
    if isinstance(spec, DesignSpec):
        return spec
    if spec is None:
        path = default_spec_path(model.path)
        if not path.is_file():
            raise InputError(f"{model.path}: no design file for this model (looked for {path}); "
                             "give one (--spec FILE)")
        spec = path
    return load_design_spec(val.argument(spec, "spec", val.file_name))


def controller_data(design: HinfDesign, system: AeroelasticSystem, trim: TrimResult):
    """The controller file's content (:class:`flexase.fmi.controller_file.ControllerData`):
    absolute measurements in, absolute commands out (flaps in degrees, thrust in newtons),
    about the operating point of the trim."""
    from flexase.fmi.controller_file import validate_controller
    from flexase.synthesis.hinf import signal_to_si

    y0 = measure(system, trim.state, trim.state)
    inputs = [f"{n}_deg" for n in system.control_names] + [f"{n}_N" for n in system.engine_names]
    to_signal = np.array([1.0 / signal_to_si(n) for n in design.output_names])  # rad -> deg on the flaps
    u0 = np.array([trim.inputs[inputs.index(n)] for n in design.output_names]) * to_signal
    by_name = {m.name: m.quantity for m in system.structure.model.measurements}
    quantities = [by_name.get(n, n) for n in design.input_names]
    return validate_controller(
        design.a, design.b, to_signal[:, None] * design.c, to_signal[:, None] * design.d, u0,
        np.array([y0[n] for n in design.input_names]), design.input_names, [UNITS[q[0]] for q in quantities],
        design.output_names, ["deg" if n.endswith("_deg") else "N" for n in design.output_names],
        description=(f"H-infinity controller of {system.structure.model.name} ({design.spec.name}): gamma "
                     f"{design.gamma:.4g} (optimum {design.gamma_opt:.4g}), {design.order}-state design model"))


def write_controller_file(path, design: HinfDesign, system: AeroelasticSystem, trim: TrimResult) -> None:
    """Write the controller file of the controller FMU (:mod:`flexase.fmi.controller_file`)
    of :func:`controller_data`."""
    from flexase.fmi.controller_file import save_controller

    k = controller_data(design, system, trim)
    save_controller(path, k.A, k.B, k.C, k.D, k.u0, k.y0, k.input_names, k.input_units, k.output_names,
                    k.output_units, description=k.description)


def _response(sys, omega, output: int, inp: int) -> np.ndarray:
    """Complex frequency response (m,) of one channel of a StateSpace."""
    return np.asarray(sys[output, inp](1j * np.asarray(omega)), complex).ravel()


@dataclass
class DesignReport(Report):
    """An H-infinity design at the trim and its checks (:func:`design_hinf`).

    Attributes
    ----------
    spec : str
        The design file.
    n_modes, n_states_full, order : int
        Modal basis, states of the full-order symmetric model, states of the design model.
    controller_states : int
        States of the controller: the design model's and the weights'.
    gamma, gamma_opt : float
        Synthesis level and its optimum (of the problem shifted by the design file's
        decay rate).
    stable : bool
        The full-order closed loop is stable.
    slowest_decay_1_s : float
        -max Re of every full-order closed-loop pole [1/s].
    closed_loop : dict
        :func:`flexase.analyses.design_checks.closed_loop_summary`: ``stable``,
        ``slowest_decay_1_s`` (poles below ``band_rad_s``), ``slowest_decay_all_1_s``,
        ``phugoid`` [re, im], ``phugoid_damping_ratio``.
    design_gust : dict or None
        :func:`flexase.analyses.design_checks.design_gust_peaks` of the design file's
        design gust: ``peak_flap_deg``, ``peak_differential_flap_deg``,
        ``peak_thrust_change_N``, ``peak_commands``, ``status``... (None without checks).
    robustness : list of dict
        :func:`flexase.analyses.design_checks.robustness` at the design file's payloads:
        ``payload_kg``, ``stable``, ``slowest_decay_1_s`` (empty without checks).
    open_loop_unstable : ndarray, complex
        Open-loop poles with Re > 1e-9 [1/s] (JSON ``[[re, im], ...]``).
    hinf_norm, hinf_norm_full : float
        Weighted closed-loop norm (unshifted) with the reduced and with the full-order model.
    hankel_singular_values : list of float
        The 20 largest of the stable part.
    bode_error, bode_error_below_1_rad_s : dict
        ``truncate`` / ``matchdc``: max error of the reduced flap-to-angle-of-attack
        response (the design file's reduction: band limitation, scaling, balancing) against
        the full model up to 10 rad/s / 1 rad/s, relative to its peak.
    dc_gain_error : dict
        ``truncate`` / ``matchdc``: relative DC-gain error.
    files : list of str
        Written into ``out`` (empty without it).
    design : HinfDesign
        The controller and its models (not a JSON key).
    system : AeroelasticSystem
    trim : TrimResult
    """

    spec: str
    n_modes: int
    n_states_full: int
    order: int
    controller_states: int
    gamma: float
    gamma_opt: float
    stable: bool
    slowest_decay_1_s: float
    closed_loop: dict
    design_gust: dict | None
    robustness: list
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
        omega, curves, unit, what, source = self.bode
        plots.plot_hankel(self.hsv, title=f"{name}: stable part, {self.n_states_full} states",
                          path=out / "hankel.png")
        plots.plot_bode(omega, curves, unit=unit, title=f"{source} to {what}", path=out / "bode.png")
        plots.plot_poles(self.design.open_loop_poles_full, self.design.poles_full,
                         title=f"{name}: full-order poles, |s| < 2 rad/s", path=out / "poles.png")
        return ["hankel.png", "bode.png", "poles.png"]


def _free_structure(model, payload_kg):
    loaded = as_model(model, payload_kg=payload_kg)
    structure = build_structure(loaded)
    if not structure.fe.free:
        raise InputError(f"{loaded.path}: controller design needs a free-flying model (boundary = \"free\")")
    return loaded, structure


def _reduction_report(design: HinfDesign, system: AeroelasticSystem, model):
    """Fig. 12: the flap-to-angle-of-attack response of the full model against its
    truncated and residualised reductions (the design file's reduction)."""
    full = design.full_model
    full_ss = full.statespace()
    reduced = {"truncate": design.reduced_model, "matchdc": reduce_model(full, design.spec, method="matchdc")}
    controls = list(full.control_names)
    inp = controls.index("flap_symmetric_deg") if "flap_symmetric_deg" in controls else 0
    quantities = {m.name: m.quantity for m in model.measurements}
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
        curves[f"{labels[method]}, {design.order} states"] = g
        errors[method] = float(np.abs(g - ref)[band].max() / np.abs(ref[band]).max())
        low_errors[method] = float(np.abs(g - ref)[low].max() / np.abs(ref[low]).max())
        dc = np.asarray(reduced_ss[output, inp].dcgain()).item()
        dc_errors[method] = float(abs(dc - dc_full) / abs(dc_full))
    unit = "deg/deg" if v3 else ""
    what = "angle of attack (-v3/V)" if v3 else names[output]
    return errors, low_errors, dc_errors, (omega, curves, unit, what, controls[inp].removesuffix("_deg"))


def design_hinf(model, spec=None, *, payload_kg: float | None = None, n_modes: int | None = None,
                checks: bool = True, out: str | PathLike | None = None) -> DesignReport:
    """H-infinity design of a free-flying model at its trim (paper Sec. III.B, IV.C).

    Parameters
    ----------
    model : str, path-like or flexase.model.Model
    spec : str, path-like or DesignSpec, optional
        The design file (default: the model's, :func:`design_spec`).
    payload_kg : float, optional
    n_modes : int, optional
        Modal basis (default: the plant's, so the controller fits the plant FMU).
    checks : bool
        Also simulate the design gust (nonlinear) and evaluate the other payloads of the
        design file's ``[checks]``; without, ``design_gust`` is None and ``robustness`` empty.
    out : folder, optional
        Write ``controller.npz`` and the figures ``hankel.png``, ``bode.png``, ``poles.png``.

    Raises
    ------
    InputError
        An argument of the wrong type, a clamped model, ``n_modes`` out of range, no or a
        bad design file (:class:`flexase.errors.DesignSpecError`).
    TrimFailed, DesignFailed
        The trim does not converge; the synthesis fails or the controller does not
        stabilise the full-order model.

    Examples
    --------
    >>> import flexase
    >>> design = flexase.design_hinf("models/flying_wing.toml", n_modes=16, checks=False)
    >>> design.stable, design.n_modes
    (True, 16)
    """
    from flexase.analyses import design_checks

    val.argument(checks, "checks", val.boolean)
    val.argument(out, "out", val.file_name, optional=True)
    val.argument(n_modes, "n_modes", val.integer, minimum=1, optional=True)
    loaded, structure = _free_structure(model, payload_kg)
    spec = design_spec(loaded, spec)
    n = choose_n_modes(structure, n_modes, "plant", min_elastic=1)
    system, result, design = design_for_structure(structure, n, spec)
    full = design.full_model
    hsv = stable_hankel_singular_values(full.statespace())
    errors, low_errors, dc_errors, bode = _reduction_report(design, system, loaded)
    opened = design.open_loop_poles_full
    report = DesignReport(
        spec=spec.path, n_modes=n, n_states_full=len(full.a), order=design.order,
        controller_states=len(design.a), gamma=design.gamma,
        gamma_opt=design.gamma_opt, stable=design.stable, slowest_decay_1_s=float(-design.poles_full.real.max()),
        closed_loop=design_checks.closed_loop_summary(design), design_gust=None, robustness=[],
        open_loop_unstable=opened[opened.real > 1e-9], hinf_norm=design.hinf_norm,
        hinf_norm_full=design.hinf_norm_full, hankel_singular_values=[float(h) for h in hsv[:20]],
        bode_error=errors, bode_error_below_1_rad_s=low_errors, dc_gain_error=dc_errors, files=[],
        design=design, system=system, trim=result, hsv=hsv, bode=bode)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        report.write_controller(out / "controller.npz")
        report.files = ["controller.npz"] + report.plot(out)
    if checks:
        report.robustness = design_checks.robustness(loaded, design, n, spec.checks.robustness_payloads_kg)
        report.design_gust = design_checks.design_gust_peaks(structure, n, controller_data(design, system, result),
                                                             spec.checks.design_gust)
    return report


def design_controller_file(model, out_path, spec=None, *, payload_kg: float | None = None,
                           n_modes: int | None = None) -> HinfDesign:
    """Design the H-infinity controller of a model at its trim with a design file (the
    model's unless ``spec`` is given; on the plant's basis unless ``n_modes`` is given)
    and write its controller file to ``out_path``; no figures, no checks."""
    loaded, structure = _free_structure(model, payload_kg)
    spec = design_spec(loaded, spec)
    n = choose_n_modes(structure, n_modes, "plant", min_elastic=1)
    system, result, design = design_for_structure(structure, n, spec)
    write_controller_file(out_path, design, system, result)
    return design


def closed_loop_controller(model, controller=None, *, spec=None, payload_kg: float | None = None,
                           n_modes: int | None = None, out: str | PathLike | None = None):
    """The controller of a closed-loop analysis: the controller file ``controller`` (path),
    a loaded one (:class:`flexase.fmi.controller_file.ControllerData`), or, when None, one
    designed now (:func:`design_controller_file` with the design file ``spec``, default
    the model's) into ``out``/controller.npz (``out`` required then).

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
    design_controller_file(model, path, spec, payload_kg=payload_kg, n_modes=n_modes)
    return path, load_controller(path)


def darpa_gust_loop(model, controller=None, *, spec=None, limits=None, payload_kg: float | None = None,
                    n_modes: int | None = None, out: str | PathLike | None = None):
    """The trimmed free-flying aircraft with the DARPA spanwise gust shape (eq. 45) closed
    by a controller (:func:`closed_loop_controller`; designed with ``spec`` if none is
    given), with actuator ``limits`` (:class:`flexase.dynamics.actuators.ActuatorLimits`,
    None: none), on the plant's basis unless told: the start of every closed-loop gust
    analysis.

    Returns
    -------
    (ClosedLoop, controller path or None)

    Raises
    ------
    InputError
        A clamped model, ``n_modes`` out of range, a bad controller or design file.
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
    path, data = closed_loop_controller(loaded, controller, spec=spec, n_modes=n, out=out)
    return darpa_closed_loop(structure, data, n, limits=limits), path
