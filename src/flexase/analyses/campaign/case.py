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
recent, in :data:`flexase.analyses.campaign.worker.WORKER`), so a campaign pays one set-up
per plant and worker, not per case.  The parameters, settings, result and measures both
routes share are in :mod:`flexase.analyses.campaign.case_data`.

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

import dataclasses
import math
import os
import socket
import time
from dataclasses import dataclass

import numpy as np

from flexase.aero.gust import GustShape
from flexase.analyses.campaign.case_data import (SETTLE_WINDOW, CaseParameters, CaseResult, CaseSettings,
                                                 actuator_limits, attitude_change_deg, bending_moment_name,
                                                 case_model, classify, peak, settle_ratio, station_loads)
from flexase.analyses.loads.stations import LoadOperator, stations_of
from flexase.analyses.campaign.worker import WORKER, digest
from flexase.dynamics import kinematics as kin
from flexase.dynamics.compiled import node_offsets
from flexase.dynamics.measurements import MeasurementSet, alpha_deg
from flexase.errors import InputError
from flexase.fmi.controller_file import load_controller
from flexase.modal.basis import choose_n_modes
from flexase.solvers.trim import trimmed_aircraft
from flexase.structure import build_structure
from flexase.synthesis.closed_loop import ClosedLoop

__all__ = ["plant_key", "run_case", "tip_height", "tip_heights", "trim_commands"]


# -- the in-process route -----------------------------------------------------------------
def plant_key(case: CaseParameters, settings: CaseSettings) -> tuple:
    """What a worker's plant depends on."""
    return (settings.route, digest(settings.model_file), digest(settings.controller_file), settings.n_modes,
            case.payload_kg, case.airspeed_m_s, case.gust_shape, repr(sorted(settings.options.items())),
            settings.stations)


def trim_commands(controller, system, u_trim: np.ndarray) -> np.ndarray:
    """The controller's commands (deg, N) at the plant inputs ``u_trim`` (rad, N)."""
    nc = len(system.control_names)
    index = {f"{n}_deg": i for i, n in enumerate(system.control_names)}
    index.update({f"{n}_N": nc + i for i, n in enumerate(system.engine_names)})
    return np.array([np.degrees(u_trim[index[n]]) if index[n] < nc else u_trim[index[n]]
                     for n in controller.output_names])


@dataclass
class _Plant:
    """A worker's trimmed closed loop and what the peaks need."""

    loop: object
    bending_moment: object
    tip_node: int | None
    flap_columns: list
    loads: object = None  # LoadOperator of the monitored stations, or None
    trim_loads: object = None


def _build_loop(case: CaseParameters, settings: CaseSettings) -> _Plant:
    model = case_model(case, settings)
    structure = build_structure(model)
    n = choose_n_modes(structure, settings.n_modes, "plant", min_elastic=1)
    system, trim = trimmed_aircraft(structure, n, [getattr(GustShape, case.gust_shape)()])
    controller = load_controller(WORKER.materialise(settings.controller_file, "controller.npz"))
    controller = dataclasses.replace(controller, u0=trim_commands(controller, system, trim.inputs))
    loop = ClosedLoop(system, trim.state, trim.inputs, controller, limits=actuator_limits(settings))
    moment = bending_moment_name(model, settings.bending_moment)
    chosen = [m for m in model.measurements if m.name == moment]
    if moment is not None and not chosen:
        raise InputError(f"bending_moment = {moment!r}: not a measurement of {model.name}")
    tip = structure.mesh.node(model.node_sets["tip"][0]) if "tip" in model.node_sets else None
    flaps = [j for j, name in enumerate(controller.output_names) if name.endswith("_deg")]
    operator = trim_loads = None
    if settings.stations:
        operator = LoadOperator(system, stations_of(model, settings.stations))
        trim_loads = operator.history(trim.state[None])[0]
    return _Plant(loop, MeasurementSet(system, chosen) if chosen else None, tip, flaps, operator, trim_loads)


def tip_height(system, x: np.ndarray, tip: int) -> float:
    """Height of node ``tip`` over the reference node in the reference node's axes [m]."""
    ref = system.reference_node
    shape = system.shape(x)
    turn = kin.matrix_from_quat(x[system.layout.quat]) @ system.structure.mesh.node_frames[ref].T
    return float((turn.T @ (shape.positions[tip] - shape.positions[ref]))[2])


def tip_heights(system, states: np.ndarray, tip: int) -> np.ndarray:
    """:func:`tip_height` of each row of ``states`` (n_states, n_x) [m]: (n_states,), by one
    compiled call for all (:func:`flexase.dynamics.compiled.node_offsets`) when it can."""
    offsets = node_offsets(system, states, tip)
    if offsets is None:
        return np.array([tip_height(system, x, tip) for x in states])
    return offsets @ system.structure.mesh.node_frames[system.reference_node][2]


def _run_in_process(case: CaseParameters, settings: CaseSettings, plant: _Plant) -> CaseResult:
    loop = plant.loop
    system = loop.system
    lay = system.layout
    quat_trim = loop.x_trim[lay.quat]
    limit = settings.attitude_limit_deg

    def turned_away(t, x):
        return bool(attitude_change_deg(x[lay.quat], quat_trim) > limit)

    intensity = case.gust_function(settings.step_s)  # a plain function of time (turbulence too)
    sim = loop.simulate(settings.t_end_s, settings.step_s, gust=lambda t: [float(intensity(t))], stop=turned_away)
    run = sim.integration
    states = run.x[:, :loop.n_plant]
    attitude = attitude_change_deg(states[:, lay.quat], quat_trim)
    moment = np.full(len(states), math.nan) if plant.bending_moment is None else \
        np.array([next(iter(plant.bending_moment.evaluate(x, loop.x_trim).values())) for x in states])
    tip = math.nan
    if plant.tip_node is not None:
        heights = tip_heights(system, np.vstack([loop.x_trim[:loop.n_plant], states]), plant.tip_node)
        tip = peak(heights[1:] - heights[0])
    completed = run.status == "completed"
    ratio = settle_ratio(run.t, sim.outputs - loop.controller.y0, SETTLE_WINDOW) if completed else math.nan
    status, outcome = classify(completed, run.success, float(attitude.max()), ratio, settings)
    loads = {} if plant.loads is None else station_loads(
        run.t, plant.loads.history(states), plant.loads.names, plant.loads.station_of, plant.trim_loads)
    return CaseResult(loads=loads,
        status=status, outcome=outcome, message=run.status, t_end_s=float(run.t[-1]),
        peak_M2_change_N_m=peak(moment - moment[0]), peak_tip_deflection_change_m=tip,
        peak_attitude_change_deg=float(attitude.max()), peak_flap_deg=peak(sim.commands[:, plant.flap_columns]),
        peak_alpha_deg=peak([alpha_deg(system, x) for x in states]), settle_ratio=ratio)


# -- the case: either route ---------------------------------------------------------------
def run_case(case: CaseParameters, settings: CaseSettings) -> CaseResult:
    """Simulate and classify one case; never raises (a failure is an ``"error"`` result).

    Status and outcome: ``diverged`` if the integration failed (non-finite state, modal
    bound, Newton breakdown) or the reference node turned more than
    ``settings.attitude_limit_deg`` from its trim attitude (the run stops there);
    ``completed`` otherwise, with outcome ``returned`` if every controller measurement's
    deviation over the last :data:`SETTLE_WINDOW` of the run stays within
    ``settings.settle_fraction`` of its peak, else ``undecided``.
    """
    WORKER.pin_blas_threads()
    wall, cpu = time.perf_counter(), time.process_time()
    setup = 0.0
    try:
        if settings.route == "fmu":
            # imported here: fmu_route loads distributed (its worker plugin), which only a campaign run needs
            from flexase.analyses.campaign.fmu_route import prepare_fmus, run_fmu_case

            start = time.perf_counter()
            fmus, built = WORKER.cached(("fmu", settings.plant_fmu, settings.controller_fmu),
                                        lambda: prepare_fmus(settings))
            setup = time.perf_counter() - start if built else 0.0
            result = run_fmu_case(case, settings, fmus)
        else:
            start = time.perf_counter()
            plant, built = WORKER.cached(plant_key(case, settings), lambda: _build_loop(case, settings))
            setup = time.perf_counter() - start if built else 0.0
            result = _run_in_process(case, settings, plant)
    except Exception as exc:  # noqa: BLE001 - recorded as the case's error, the campaign goes on
        result = CaseResult(status="error", outcome="", message=f"{type(exc).__name__}: {exc}")
    result.wall_s = time.perf_counter() - wall
    result.cpu_s = time.process_time() - cpu
    result.setup_s = setup
    result.worker = f"{socket.gethostname()}:{os.getpid()}"
    return result
