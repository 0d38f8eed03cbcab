"""Flight analyses of a free-flying model file: trim, linear stability (phugoid),
linearisation and the open-loop nonlinear response to a flap pulse (``flexase trim``,
``flexase stability``, ``flexase response``; paper Sec. IV.B).

Each takes the model (file or :class:`flexase.model.Model`), the payload and the basis
(:mod:`flexase.modal.basis`, ``flight``: 6 rigid + 144 symmetric modes unless told;
``rigid=True`` for the 6 rigid-body modes) and returns a result object.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from flexase import limits
from flexase.analyses.report import Report, detail
from flexase.analyses.response import FlapPulse, FlightHistory, csv_writer, open_loop_response
from flexase.analyses.stability import StabilityResult
from flexase.analyses.stability import stability as _stability
from flexase.dynamics.envelope import DEFAULT_ENVELOPE, Envelope
from flexase.dynamics.integrate import IntegrationResult
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError, TrimFailed
from flexase.io import interrupt
from flexase.io.outputs import output_folder
from flexase.modal.basis import choose_n_modes, modal_basis
from flexase.aero.gust import GustShape
from flexase.model import as_model
from flexase.model import values as val
from flexase.solvers.linear import LinearModel
from flexase.solvers.linear import linearise as _linearise
from flexase.solvers.trim import TrimResult
from flexase.solvers.trim import trim as _trim
from flexase.structure import build_structure

__all__ = ["Linearisation", "SimulationReport", "StabilityReport", "TrimReport", "aircraft", "linearise",
           "simulate", "stability", "trim"]


def aircraft(model, *, payload_kg: float | None = None, n_modes: int | None = None, rigid: bool = False,
             purpose: str = "flight", gust_shapes=()) -> AeroelasticSystem:
    """The aeroelastic system of a free-flying model on the policy's basis.

    Raises
    ------
    InputError
        A clamped model, ``n_modes`` out of range, ``rigid`` not a boolean, ``gust_shapes``
        not a sequence of :class:`flexase.aero.gust.GustShape`.
    """
    val.argument(rigid, "rigid", val.boolean)
    val.argument(n_modes, "n_modes", val.integer, minimum=1, optional=True)  # the range: choose_n_modes
    gust_shapes = _gust_shapes(gust_shapes)
    loaded = as_model(model, payload_kg=payload_kg)
    structure = build_structure(loaded)
    if not structure.fe.free:
        raise InputError(f"{loaded.path}: needs a free-flying model (boundary = \"free\")")
    n = choose_n_modes(structure, n_modes, purpose, rigid=rigid)
    return AeroelasticSystem(structure, modal_basis(structure, n), gust_shapes=gust_shapes)


def _gust_shapes(gust_shapes) -> list:
    """``gust_shapes`` as a list of GustShape; InputError naming the argument otherwise."""
    if isinstance(gust_shapes, (str, bytes, dict)) or not hasattr(gust_shapes, "__iter__"):
        raise InputError(f"gust_shapes = {gust_shapes!r}: expected a sequence of flexase.aero.gust.GustShape")
    shapes = list(gust_shapes)
    wrong = [s for s in shapes if not isinstance(s, GustShape)]
    if wrong:
        raise InputError(f"gust_shapes: {wrong[0]!r} is not a flexase.aero.gust.GustShape")
    return shapes


def _payload(system: AeroelasticSystem) -> float:
    payload = system.structure.model.payload
    return payload.mass if payload is not None else 0.0


@dataclass
class TrimReport(Report):
    """Level-flight trim (:func:`trim`): angles in degrees, thrust in newtons.

    Attributes
    ----------
    model : str
    converged : bool
    message : str
    n_modes : int
    payload_kg : float
    alpha_deg : float
        Local angle of attack at the reference node.
    pitch_deg : float
    thrust_N : float
        Total thrust.
    thrust_per_engine_N : float
        The trim value of the thrust group input.
    flap_deg : float
    tip_deflection_m : float
        Height of node set ``tip`` over the reference node, minus its undeformed value.
    iterations : int
    result : TrimResult
        State and inputs of the trim (not a JSON key).
    system : AeroelasticSystem
        The system that was trimmed (not a JSON key).
    """

    model: str
    converged: bool
    message: str
    n_modes: int
    payload_kg: float
    alpha_deg: float
    pitch_deg: float
    thrust_N: float
    thrust_per_engine_N: float
    flap_deg: float
    tip_deflection_m: float
    iterations: int
    result: TrimResult = detail()
    system: AeroelasticSystem = detail()

    @classmethod
    def of(cls, system: AeroelasticSystem, result: TrimResult) -> "TrimReport":
        """The report of a trim ``result`` of ``system``."""
        return cls(model=system.structure.model.name, converged=result.converged, message=result.message,
                   n_modes=system.layout.n_modes, payload_kg=_payload(system), alpha_deg=result.alpha_deg,
                   pitch_deg=result.pitch_deg, thrust_N=result.thrust_N,
                   thrust_per_engine_N=result.thrust_per_engine_N, flap_deg=result.flap_deg,
                   tip_deflection_m=result.tip_deflection_m, iterations=result.iterations, result=result,
                   system=system)


def trim(model, *, payload_kg: float | None = None, n_modes: int | None = None,
         rigid: bool = False) -> TrimReport:
    """Trim a free-flying model in steady level flight at its airspeed
    (:func:`flexase.solvers.trim.trim`).  A trim that does not converge is returned with
    ``converged`` False and the reason in ``message``.

    Examples
    --------
    >>> import flexase
    >>> report = flexase.trim("models/flying_wing.toml", payload_kg=0.0, rigid=True)
    >>> report.converged, round(report.alpha_deg, 2), round(report.flap_deg, 2)
    (True, 3.12, 5.66)
    """
    system = aircraft(model, payload_kg=payload_kg, n_modes=n_modes, rigid=rigid)
    return TrimReport.of(system, _trim(system))


def _trimmed(model, payload_kg, n_modes, rigid) -> TrimReport:
    report = trim(model, payload_kg=payload_kg, n_modes=n_modes, rigid=rigid)
    if not report.converged:
        message = report.message
        raise TrimFailed(message if message.startswith("trim") else f"trim did not converge: {message}")
    return report


@dataclass
class StabilityReport(Report):
    """Linear stability about the trim (:func:`stability`).

    Attributes
    ----------
    model : str
    n_modes : int
    payload_kg : float
    eigenvalues : ndarray (n,), complex
        [1/s], sorted by real then imaginary part (JSON: ``[[re, im], ...]``).
    phugoid : dict
        ``real``, ``imag`` [1/s], ``frequency_rad_s``, ``damping_ratio``,
        ``forward_velocity_participation``.
    unstable : bool
        Any eigenvalue with a real part above 1e-6 1/s.
    trim : TrimReport
    result : StabilityResult
        With the linear model (not a JSON key).
    """

    model: str
    n_modes: int
    payload_kg: float
    eigenvalues: np.ndarray
    phugoid: dict
    unstable: bool
    trim: TrimReport
    result: StabilityResult = detail()


def stability(model, *, payload_kg: float | None = None, n_modes: int | None = None,
              rigid: bool = False) -> StabilityReport:
    """Trim, linearise (eq. 36) and find the phugoid.

    Raises
    ------
    TrimFailed
        If the trim does not converge.

    Examples
    --------
    >>> import flexase
    >>> report = flexase.stability("models/flying_wing.toml", payload_kg=0.0, rigid=True)
    >>> report.unstable, round(report.phugoid["damping_ratio"], 2)
    (False, 0.42)
    """
    trimmed = _trimmed(model, payload_kg, n_modes, rigid)
    system = trimmed.system
    st = _stability(system, trimmed.result)
    return StabilityReport(model=trimmed.model, n_modes=trimmed.n_modes, payload_kg=trimmed.payload_kg,
                           eigenvalues=st.eigenvalues, phugoid=st.phugoid.as_dict(), unstable=st.unstable,
                           trim=trimmed, result=st)


@dataclass
class Linearisation(Report):
    """The model linearised about its trim (:func:`linearise`; eq. 35-36).

    Attributes
    ----------
    model : str
    n_modes : int
    payload_kg : float
    state_names, input_names, gust_names : list of str
        States ``[q1, q2, qa, Psi]``; inputs in rad (control groups) and N (engine groups);
        gust intensities in m/s.
    trim : TrimReport
    linear : LinearModel
        ``a``, ``b_u``, ``b_w`` (not a JSON key; :meth:`statespace`).
    """

    model: str
    n_modes: int
    payload_kg: float
    state_names: list
    input_names: list
    gust_names: list
    trim: TrimReport
    linear: LinearModel = detail()

    def statespace(self):
        """``control.StateSpace`` with inputs [u, w] and every state as output."""
        return self.linear.to_statespace()


def linearise(model, *, payload_kg: float | None = None, n_modes: int | None = None, rigid: bool = False,
              gust_shapes=(), rotations: bool = True) -> Linearisation:
    """Trim a free-flying model and linearise it there, with the reference-node rotations
    (``rotations``) and the gust shapes given (:class:`flexase.aero.gust.GustShape`).

    Raises
    ------
    TrimFailed
        If the trim does not converge.
    InputError
        Bad arguments (:func:`aircraft`), ``rotations`` not a boolean.

    Examples
    --------
    >>> import flexase
    >>> lin = flexase.linearise("models/flying_wing.toml", rigid=True)
    >>> lin.statespace().nstates, lin.input_names[:2]
    (21, ['flap_symmetric_rad', 'flap_differential_rad'])
    """
    val.argument(rotations, "rotations", val.boolean)
    system = aircraft(model, payload_kg=payload_kg, n_modes=n_modes, rigid=rigid, gust_shapes=gust_shapes)
    result = _trim(system)
    if not result.converged:
        raise TrimFailed(f"trim did not converge: {result.message}")
    linear = _linearise(system, result.state, result.inputs, rotations=rotations)
    report = TrimReport.of(system, result)
    return Linearisation(model=report.model, n_modes=report.n_modes, payload_kg=report.payload_kg,
                         state_names=list(linear.state_names), input_names=list(linear.input_names),
                         gust_names=list(linear.gust_names), trim=report, linear=linear)


RESPONSE_FILES = ("response.csv", "response.png", "snapshots.png")


@dataclass
class SimulationReport(Report):
    """Open-loop nonlinear response from the trim to a symmetric-flap pulse (:func:`simulate`).

    Attributes
    ----------
    status : str
        ``completed`` or ``diverged at t = ... s: ...``.
    t_end_s : float
        Time reached [s].
    n_modes : int
    max_pitch_deg : float
        Largest |pitch| [deg].
    files : list of str
        Written into ``out`` (empty without it).
    integration : IntegrationResult
        Time and states (not a JSON key).
    history : FlightHistory
        Flight quantities over time (not a JSON key).
    trim : TrimReport
        The start (not a JSON key).
    """

    status: str
    t_end_s: float
    n_modes: int
    max_pitch_deg: float
    files: list
    integration: IntegrationResult = detail()
    history: FlightHistory = detail()
    trim: TrimReport = detail()

    @property
    def success(self) -> bool:
        return self.integration.success


def simulate(model, *, t_end: float = 25.0, step: float = 0.02, flap_pulse_deg: float = 2.0,
             pulse_duration_s: float = 1.0, payload_kg: float | None = None, n_modes: int | None = None,
             rigid: bool = False, out: str | PathLike | None = None,
             envelope: Envelope | None = DEFAULT_ENVELOPE) -> SimulationReport:
    """Nonlinear response of the trimmed aircraft to a symmetric-flap pulse of
    ``flap_pulse_deg`` [deg] over ``pulse_duration_s`` [s] (1 - cos shape), integrated over
    ``t_end`` [s] with the fixed ``step`` [s] (paper Fig. 8-10).

    With ``out`` (a folder, checked before anything is computed) the history is written to
    ``response.csv`` row by row as it is computed, then plotted in ``response.png`` (time
    series) and ``snapshots.png`` (shapes).  A state outside ``envelope`` (the model's range
    of validity, :mod:`flexase.dynamics.envelope`; None: none) ends the run as diverged;
    a first Ctrl-C ends it as ``interrupted at t = ... s`` (:mod:`flexase.io.interrupt`); both
    keep and write every step computed.

    Raises
    ------
    InputError
        A non-positive ``t_end``, ``step`` or ``pulse_duration_s``, a non-finite
        ``flap_pulse_deg``, an ``envelope`` that is not an Envelope or None, an output
        folder that cannot be written.
    flexase.errors.ResourceError
        More steps than :data:`flexase.limits.STEPS`, or a history beyond :data:`flexase.limits.MEMORY`.
    TrimFailed
        If the trim does not converge.

    Examples
    --------
    >>> import flexase
    >>> run = flexase.simulate("models/flying_wing.toml", rigid=True, t_end=2.0)
    >>> run.status, round(run.max_pitch_deg, 1)
    ('completed', 4.6)
    """
    t_end = val.argument(t_end, "t_end", val.number, minimum=0.0, exclusive=True)
    step = val.argument(step, "step", val.number, minimum=0.0, exclusive=True)
    flap_pulse_deg = val.argument(flap_pulse_deg, "flap_pulse_deg", val.number)
    pulse_duration_s = val.argument(pulse_duration_s, "pulse_duration_s", val.number, minimum=0.0, exclusive=True)
    if envelope is not None and not isinstance(envelope, Envelope):
        raise InputError(f"envelope = {envelope!r}: expected a flexase.dynamics.envelope.Envelope or None")
    val.argument(out, "out", val.file_name, optional=True)
    advice = "lengthen --step or shorten --t-end"
    limits.check_run(t_end, step, what="a response", advice=advice)
    folder = None if out is None else output_folder(out, "out")
    with interrupt.deferred() as interrupted:
        trimmed = _trimmed(model, payload_kg, n_modes, rigid)
        system = trimmed.system
        limits.check_run(t_end, step, system.layout.size, what="a response", advice=advice)
        with csv_writer(None if folder is None else folder / "response.csv") as rows:
            sim, hist = open_loop_response(system, trimmed.result, FlapPulse(flap_pulse_deg, pulse_duration_s),
                                           t_end, step, envelope=envelope, interrupted=interrupted, rows=rows)
    files = []
    if folder is not None:
        files = list(RESPONSE_FILES)
        write_response_files(folder, system, sim, hist, csv=False,
                             title=f"{trimmed.model}: {trimmed.payload_kg:.0f} kg payload, {trimmed.n_modes} modes")
    return SimulationReport(status=sim.status, t_end_s=float(sim.t[-1]), n_modes=trimmed.n_modes,
                            max_pitch_deg=float(np.nanmax(np.abs(hist.pitch_deg))), files=files,
                            integration=sim, history=hist, trim=trimmed)


def write_response_files(out: Path, system: AeroelasticSystem, sim: IntegrationResult, hist: FlightHistory,
                         title: str = "", csv: bool = True) -> None:
    """``response.csv`` (unless ``csv`` is False: already written), ``response.png`` and
    ``snapshots.png`` of a response in ``out``."""
    from flexase.io import plots

    out.mkdir(parents=True, exist_ok=True)
    if csv:
        hist.write_csv(out / "response.csv")
    plots.plot_time_series(hist.t, {
        "flap [deg]": hist.flap_deg, "forward speed u [m/s]": hist.u, "vertical speed w [m/s]": hist.w,
        "pitch [deg]": hist.pitch_deg, "altitude [m]": hist.z, "tip height [m]": hist.tip_z},
        title=title, path=out / "response.png")
    picks = np.unique(np.searchsorted(sim.t, np.linspace(0.0, sim.t[-1], 6)).clip(0, len(sim.t) - 1))
    plots.plot_flight_snapshots([system.shape(sim.x[i]).positions for i in picks], sim.t[picks],
                                plots.mesh_chains(system.structure.mesh), path=out / "snapshots.png")
