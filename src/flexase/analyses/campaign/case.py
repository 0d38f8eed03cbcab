"""One gust case of a campaign, as a worker runs it.

A case is a small dataclass of parameters (:class:`CaseParameters`: payload, airspeed,
gust kind, shape, strength and duration or gradient length) run under the campaign's
fixed :class:`CaseSettings` (model and controller files as bytes, basis, step, run length,
route, classification limits, and ``options``: a dict of plant and closed-loop options
handed through to the loop builder untouched).  :func:`run_case` never raises: a
case that fails is a :class:`CaseResult` with status ``"error"`` and the reason.

Routes
------
* ``"in-process"``: the nonlinear closed loop (:class:`flexase.synthesis.closed_loop.
  ClosedLoop`) integrated in the worker;
* ``"fmu"``: the built plant and controller FMUs co-simulated with fmpy
  (:mod:`flexase.analyses.campaign.fmu_route`), the communication step and the plant's
  internal step both ``step_s``.

Either way the loop starts at the trim of the case's payload and airspeed and the
controller acts about that trim: its measurement and command operating points (``y0``,
``u0``) are those of the case's trim, so a controller designed at one point holds the
others without an initial step.

Each worker process builds each distinct (model, payload, airspeed, basis, gust shape,
controller, options) plant once, trims it and keeps it (:data:`PLANT_CACHE_SIZE` most
recent), so a campaign pays one set-up per plant and worker, not per case.

Peaks (signed: the value of largest magnitude over the run, up to the attitude limit)
-------------------------------------------------------------------------------------
* ``peak_M2_change_N_m``: root bending moment change from the trim, the measurement
  ``bending_moment`` (default: the model's first ``M2`` measurement) [N m];
* ``peak_tip_deflection_change_m``: change from the trim of the height of node set
  ``tip`` over the reference node, in the reference node's axes (the elastic deflection,
  without the rigid-body rotation) [m];
* ``peak_attitude_change_deg``: rotation of the reference node from its trim attitude
  (>= 0) [deg];
* ``peak_flap_deg``: the controller's control-surface commands (absolute deflections)
  [deg];
* ``peak_alpha_deg``: local angle of attack of the reference node from its inertial
  velocity (the plant output ``alpha_ref_deg``) [deg].
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import math
import os
import shutil
import socket
import tempfile
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexase.params import GUST_KINDS

__all__ = ["CASE_STATUSES", "CaseParameters", "CaseResult", "CaseSettings", "FileRef", "GUST_KINDS", "OUTCOMES",
           "PLANT_CACHE_SIZE", "SETTLE_WINDOW", "attitude_change_deg", "run_case", "settle_ratio"]

CASE_STATUSES = ("completed", "diverged", "error")
OUTCOMES = ("returned", "diverged", "undecided")
SETTLE_WINDOW = 0.2
"""Fraction of the run, at its end, in which a case must have settled to count as returned."""
PLANT_CACHE_SIZE = 4
"""Trimmed plants a worker process keeps."""


@dataclass(frozen=True)
class CaseParameters:
    """The parameters of one case.

    Attributes
    ----------
    payload_kg : float
    airspeed_m_s : float
    gust_kind : {"darpa", "one_minus_cosine"}
    gust_shape : {"cosine", "one_minus_cos", "uniform"}
        Spanwise shape (:data:`flexase.params.GUST_SHAPES`), centred on the reference node.
    u_g_m_s : float
        Strength [m/s] (> 0 blows down, eq. 45).
    t_g_s : float or None
        DARPA gust duration [s] (``darpa`` only).
    gradient_length_m : float or None
        Gradient length H [m] of a 1-cos gust (``one_minus_cosine`` only; it lasts 2 H / V).
    """

    payload_kg: float
    airspeed_m_s: float
    gust_kind: str
    gust_shape: str
    u_g_m_s: float
    t_g_s: float | None = None
    gradient_length_m: float | None = None

    @property
    def duration_s(self) -> float:
        """How long the gust lasts [s]."""
        if self.gust_kind == "darpa":
            return float(self.t_g_s)
        return 2.0 * float(self.gradient_length_m) / self.airspeed_m_s

    @property
    def gust_length_m(self) -> float:
        """Distance flown through the gust [m] (V t_g, or 2 H)."""
        return self.airspeed_m_s * self.duration_s

    def intensity(self, t):
        """Gust intensity [m/s] at time(s) ``t`` [s] (:mod:`flexase.aero.gust`)."""
        from flexase.aero.gust import darpa_intensity, one_minus_cosine_intensity

        if self.gust_kind == "darpa":
            return darpa_intensity(t, self.t_g_s, self.u_g_m_s)
        return one_minus_cosine_intensity(t, self.gradient_length_m, self.airspeed_m_s, self.u_g_m_s)


@dataclass(frozen=True)
class CaseSettings:
    """What every case of a campaign shares.

    Attributes
    ----------
    model_file : bytes
        The model file's content; ``model_name`` its file name.
    controller_file : bytes
        The controller file's content (:mod:`flexase.fmi.controller_file`).
    n_modes : int or None
        Modal basis (None: the plant FMU's default).
    step_s, t_end_s : float
        Time step and run length [s].
    route : {"in-process", "fmu"}
    attitude_limit_deg, settle_fraction : float
        Classification (see :func:`run_case`).
    bending_moment : str or None
        Measurement of the root bending moment (None: the first ``M2`` measurement).
    plant_fmu, controller_fmu : FileRef or None
        The FMUs of the ``fmu`` route, stored in the worker process (:func:`materialise`;
        the campaign engine installs them on every worker with a worker plugin, so the
        tasks stay small).
    options : dict
        Plant and closed-loop options: ``actuator_limits`` (:func:`limits_option`; absent:
        none), on both routes.
    """

    model_file: bytes
    model_name: str
    controller_file: bytes
    n_modes: int | None
    step_s: float
    t_end_s: float
    route: str = "in-process"
    attitude_limit_deg: float = 45.0
    settle_fraction: float = 0.2
    bending_moment: str | None = None
    plant_fmu: "FileRef | None" = None
    controller_fmu: "FileRef | None" = None
    options: dict = field(default_factory=dict)


@dataclass
class CaseResult:
    """One row of ``results.csv`` (the parameters are added by the campaign).

    Attributes
    ----------
    status : {"completed", "diverged", "error"}
    outcome : {"returned", "diverged", "undecided"} or ""
        Empty for an error.
    message : str
        The integrator's status, or the error.
    t_end_s : float
        Time reached [s].
    peak_* : float
        See the module docstring (NaN for an error).
    settle_ratio : float
        Largest ratio, over the controller's measurements, of the deviation in the last
        :data:`SETTLE_WINDOW` of the run to the peak deviation (NaN unless completed).
    wall_s, cpu_s : float
        Wall-clock and CPU time of the case in its worker, plant set-up included [s].
    setup_s : float
        Of which building and trimming the plant (0 when the worker had it) [s].
    worker : str
        ``host:pid`` of the worker process.
    """

    status: str
    outcome: str
    message: str
    t_end_s: float = math.nan
    peak_M2_change_N_m: float = math.nan
    peak_tip_deflection_change_m: float = math.nan
    peak_attitude_change_deg: float = math.nan
    peak_flap_deg: float = math.nan
    peak_alpha_deg: float = math.nan
    settle_ratio: float = math.nan
    wall_s: float = math.nan
    cpu_s: float = math.nan
    setup_s: float = 0.0
    worker: str = ""


def attitude_change_deg(quat: np.ndarray, quat_trim: np.ndarray) -> np.ndarray:
    """Rotation angle [deg] between unit quaternions ``quat`` (..., 4) and ``quat_trim`` (4,)."""
    dot = np.abs(np.asarray(quat, float) @ np.asarray(quat_trim, float))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def settle_ratio(t: np.ndarray, deviations: np.ndarray, window: float) -> float:
    """max over channels of (max |deviation| over the last ``window`` fraction of [t0, t_end])
    / (max |deviation| over the whole run); ``deviations`` (m, n_channels), channels that
    never move are ignored."""
    dev = np.abs(np.asarray(deviations, float))
    peak = dev.max(axis=0)
    moving = peak > 1e-12 * max(peak.max(), 1e-300)
    if not np.any(moving):
        return 0.0
    late = t >= t[-1] - window * (t[-1] - t[0])
    return float((dev[late][:, moving].max(axis=0) / peak[moving]).max())


def peak(values) -> float:
    """The entry of largest magnitude, with its sign (NaN for no values)."""
    values = np.asarray(values, float).ravel()
    values = values[np.isfinite(values)]
    return float(values[np.argmax(np.abs(values))]) if values.size else math.nan


def classify(completed: bool, success: bool, attitude_deg: float, ratio: float,
             settings: CaseSettings) -> tuple[str, str]:
    """(status, outcome) of a run: diverged if the integration failed or the attitude passed
    the limit, returned if completed and settled, undecided otherwise."""
    if not success or attitude_deg > settings.attitude_limit_deg:
        return "diverged", "diverged"
    if completed and ratio <= settings.settle_fraction:
        return "completed", "returned"
    return ("completed" if completed else "diverged"), "undecided"


# --------------------------------------------------------------------------------------
# files and plants kept by a worker process
# --------------------------------------------------------------------------------------
_scratch: Path | None = None
_plants: OrderedDict = OrderedDict()
_pinned = False


def pin_blas_threads() -> None:
    """Limit this worker process's BLAS to :func:`flexase.threads.blas_threads` (one) threads,
    once: a worker of any cluster, not only of the ones the campaign starts."""
    global _pinned
    if not _pinned:
        from flexase.threads import limit_blas_threads

        limit_blas_threads()
        _pinned = True


def digest(data: bytes) -> str:
    """SHA-256 of ``data`` (hex)."""
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class FileRef:
    """A file stored in a worker process by :func:`materialise`: its content's digest and name."""

    digest: str
    name: str

    @classmethod
    def of(cls, data: bytes, name: str) -> "FileRef":
        return cls(digest(data), name)


def _stored_path(sha: str, name: str) -> Path:
    global _scratch
    if _scratch is None:
        _scratch = Path(tempfile.mkdtemp(prefix="flexase-campaign-"))
        atexit.register(shutil.rmtree, _scratch, True)
    return _scratch / sha[:20] / name


def stored(ref: FileRef) -> Path:
    """The path of a file :func:`materialise` stored in this process.

    Raises
    ------
    FileNotFoundError
        If this process has not stored it.
    """
    path = _stored_path(ref.digest, ref.name)
    if not path.is_file():
        raise FileNotFoundError(f"{ref.name} ({ref.digest[:12]}) is not stored in this worker process")
    return path


def materialise(data: bytes, name: str) -> Path:
    """``data`` as a file named ``name`` in this process's scratch folder (one per content)."""
    path = _stored_path(digest(data), name)
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".part")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return path


def cached(key, build):
    """The plant of ``key``, built by ``build()`` the first time in this process."""
    if key in _plants:
        _plants.move_to_end(key)
        return _plants[key], False
    value = build()
    _plants[key] = value
    while len(_plants) > PLANT_CACHE_SIZE:
        _plants.popitem(last=False)
    return value, True


def plant_key(case: CaseParameters, settings: CaseSettings) -> tuple:
    """What a worker's plant depends on."""
    return (settings.route, digest(settings.model_file), digest(settings.controller_file), settings.n_modes,
            case.payload_kg, case.airspeed_m_s, case.gust_shape, repr(sorted(settings.options.items())))


def case_model(case: CaseParameters, settings: CaseSettings):
    """The model file with the case's payload and airspeed."""
    from flexase.model import flight_override, load_model, with_payload

    model = load_model(materialise(settings.model_file, settings.model_name))
    model = flight_override(model, airspeed=case.airspeed_m_s)
    return with_payload(model, case.payload_kg) if model.payload is not None else model


def trim_commands(controller, system, u_trim: np.ndarray) -> np.ndarray:
    """The controller's commands (deg, N) at the plant inputs ``u_trim`` (rad, N)."""
    nc = len(system.control_names)
    index = {f"{n}_deg": i for i, n in enumerate(system.control_names)}
    index.update({f"{n}_N": nc + i for i, n in enumerate(system.engine_names)})
    return np.array([np.degrees(u_trim[index[n]]) if index[n] < nc else u_trim[index[n]]
                     for n in controller.output_names])


# --------------------------------------------------------------------------------------
# the in-process route
# --------------------------------------------------------------------------------------
@dataclass
class _Plant:
    """A worker's trimmed closed loop and what the peaks need."""

    loop: object
    bending_moment: object
    tip_node: int | None
    flap_columns: list


def limits_option(limits) -> dict | None:
    """The ``actuator_limits`` option of :class:`flexase.dynamics.actuators.ActuatorLimits`
    (JSON-able: it goes into the case ids), or None when ``limits`` is None or limits nothing."""
    if limits is None or not limits.active:
        return None
    return {"deflection_deg": dict(limits.deflection_deg), "rate_deg_s": dict(limits.rate_deg_s),
            "thrust_N": {k: [float(v) for v in pair] for k, pair in limits.thrust_N.items()},
            "bandwidth_rad_s": float(limits.bandwidth_rad_s)}


def actuator_limits(settings: CaseSettings):
    """The :class:`flexase.dynamics.actuators.ActuatorLimits` of ``settings.options`` (None: none)."""
    from flexase.dynamics.actuators import ActuatorLimits

    given = settings.options.get("actuator_limits")
    if given is None:
        return None
    return ActuatorLimits(dict(given["deflection_deg"]), dict(given["rate_deg_s"]),
                          {k: tuple(v) for k, v in given["thrust_N"].items()}, given["bandwidth_rad_s"])


def _build_loop(case: CaseParameters, settings: CaseSettings) -> _Plant:
    from flexase.aero.gust import GustShape
    from flexase.dynamics.measurements import MeasurementSet
    from flexase.errors import InputError
    from flexase.fmi.controller_file import load_controller
    from flexase.modal.basis import choose_n_modes
    from flexase.solvers.trim import trimmed_aircraft
    from flexase.structure import build_structure
    from flexase.synthesis.closed_loop import ClosedLoop

    model = case_model(case, settings)
    structure = build_structure(model)
    n = choose_n_modes(structure, settings.n_modes, "plant", min_elastic=1)
    system, trim = trimmed_aircraft(structure, n, [getattr(GustShape, case.gust_shape)()])
    controller = load_controller(materialise(settings.controller_file, "controller.npz"))
    controller = dataclasses.replace(controller, u0=trim_commands(controller, system, trim.inputs))
    loop = ClosedLoop(system, trim.state, trim.inputs, controller, limits=actuator_limits(settings))
    moment = bending_moment_name(model, settings.bending_moment)
    chosen = [m for m in model.measurements if m.name == moment]
    if moment is not None and not chosen:
        raise InputError(f"bending_moment = {moment!r}: not a measurement of {model.name}")
    tip = structure.mesh.node(model.node_sets["tip"][0]) if "tip" in model.node_sets else None
    flaps = [j for j, name in enumerate(controller.output_names) if name.endswith("_deg")]
    return _Plant(loop, MeasurementSet(system, chosen) if chosen else None, tip, flaps)


def bending_moment_name(model, asked: str | None) -> str | None:
    """The root bending moment measurement: ``asked``, else the model's first ``M2`` one
    (None if it has none: the peak is NaN)."""
    if asked is not None:
        return asked
    return next((m.name for m in model.measurements if m.quantity == "M2"), None)


def tip_height(system, x: np.ndarray, tip: int) -> float:
    """Height of node ``tip`` over the reference node in the reference node's axes [m]."""
    from flexase.dynamics import kinematics as kin

    ref = system.reference_node
    shape = system.shape(x)
    turn = kin.matrix_from_quat(x[system.layout.quat]) @ system.structure.mesh.node_frames[ref].T
    return float((turn.T @ (shape.positions[tip] - shape.positions[ref]))[2])


def _run_in_process(case: CaseParameters, settings: CaseSettings, plant: _Plant) -> CaseResult:
    from flexase.dynamics.measurements import alpha_deg

    loop = plant.loop
    system = loop.system
    lay = system.layout
    quat_trim = loop.x_trim[lay.quat]
    limit = settings.attitude_limit_deg

    def turned_away(t, x):
        return bool(attitude_change_deg(x[lay.quat], quat_trim) > limit)

    sim = loop.simulate(settings.t_end_s, settings.step_s, gust=lambda t: [case.intensity(t)], stop=turned_away)
    run = sim.integration
    states = run.x[:, :loop.n_plant]
    attitude = attitude_change_deg(states[:, lay.quat], quat_trim)
    moment = np.full(len(states), math.nan) if plant.bending_moment is None else \
        np.array([next(iter(plant.bending_moment.evaluate(x, loop.x_trim).values())) for x in states])
    tip = math.nan
    if plant.tip_node is not None:
        heights = np.array([tip_height(system, x, plant.tip_node) for x in states])
        tip = peak(heights - tip_height(system, loop.x_trim, plant.tip_node))
    completed = run.status == "completed"
    ratio = settle_ratio(run.t, sim.outputs - loop.controller.y0, SETTLE_WINDOW) if completed else math.nan
    status, outcome = classify(completed, run.success, float(attitude.max()), ratio, settings)
    return CaseResult(
        status=status, outcome=outcome, message=run.status, t_end_s=float(run.t[-1]),
        peak_M2_change_N_m=peak(moment - moment[0]), peak_tip_deflection_change_m=tip,
        peak_attitude_change_deg=float(attitude.max()), peak_flap_deg=peak(sim.commands[:, plant.flap_columns]),
        peak_alpha_deg=peak([alpha_deg(system, x) for x in states]), settle_ratio=ratio)


# --------------------------------------------------------------------------------------
# the case
# --------------------------------------------------------------------------------------
def run_case(case: CaseParameters, settings: CaseSettings) -> CaseResult:
    """Simulate and classify one case; never raises (a failure is an ``"error"`` result).

    Status and outcome: ``diverged`` if the integration failed (non-finite state, modal
    bound, Newton breakdown) or the reference node turned more than
    ``settings.attitude_limit_deg`` from its trim attitude (the run stops there);
    ``completed`` otherwise, with outcome ``returned`` if every controller measurement's
    deviation over the last :data:`SETTLE_WINDOW` of the run stays within
    ``settings.settle_fraction`` of its peak, else ``undecided``.
    """
    pin_blas_threads()
    wall, cpu = time.perf_counter(), time.process_time()
    setup = 0.0
    try:
        if settings.route == "fmu":
            from flexase.analyses.campaign.fmu_route import prepare_fmus, run_fmu_case

            start = time.perf_counter()
            fmus, built = cached(("fmu", settings.plant_fmu, settings.controller_fmu), lambda: prepare_fmus(settings))
            setup = time.perf_counter() - start if built else 0.0
            result = run_fmu_case(case, settings, fmus)
        else:
            start = time.perf_counter()
            plant, built = cached(plant_key(case, settings), lambda: _build_loop(case, settings))
            setup = time.perf_counter() - start if built else 0.0
            result = _run_in_process(case, settings, plant)
    except Exception as exc:  # noqa: BLE001 - recorded as the case's error, the campaign goes on
        result = CaseResult(status="error", outcome="", message=f"{type(exc).__name__}: {exc}")
    result.wall_s = time.perf_counter() - wall
    result.cpu_s = time.process_time() - cpu
    result.setup_s = setup
    result.worker = f"{socket.gethostname()}:{os.getpid()}"
    return result
