"""The ``fmu`` route of a campaign: each case co-simulates the built plant and controller
FMUs with fmpy (:func:`flexase.fmi.cosim.cosimulate`), so a campaign exercises the shipped
artefacts.

The case's payload, airspeed, basis, gust shape and gust go in as the plant FMU's
parameters; the discrete kinds use the FMU's built-in DARPA gust (a 1-cos gust of gradient
length H at airspeed V is the DARPA profile of duration 2 H / V, evaluated inside the
plant's steps rather than held over a communication step), and von Karman turbulence the
FMU's generator (parameters ``sigma_m_s``, ``scale_length_m``, ``seed``, ``fade_in_s``:
the same record as in process, :func:`flexase.aero.turbulence.turbulence_of`).  The
station loads come from the FMU's measurement outputs.  The communication step and
the plant's internal step are both ``step_s``.  The handshake starts the plant at its trim
and sets the controller's operating points (``y0`` and ``u0``) to it.

The plant FMU trims at its initialisation, once per case: the FMU route pays that set-up
for every case.  The FMU has no tip output, so ``peak_tip_deflection_change_m`` is NaN on
this route; the other peaks come from the FMU outputs of the same definitions as the
in-process route (the attitude change from ``pitch_deg``, ``roll_deg``, ``yaw_deg``).
"""

from __future__ import annotations

import math

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from flexase.analyses.campaign.case_data import (SETTLE_WINDOW, CaseParameters, CaseResult, CaseSettings,
                                                 bending_moment_name, case_model, classify, peak, settle_ratio,
                                                 station_loads)
from flexase.analyses.loads.stations import stations_of
from flexase.analyses.campaign.worker import WORKER
from flexase.fmi.controller_file import load_controller
from flexase.fmi.cosim import cosimulate

__all__ = ["FmuFiles", "attitude_change_from_euler_deg", "prepare_fmus", "run_fmu_case"]


class FmuFiles(WorkerPlugin):
    """A worker plugin storing the FMUs of a campaign in every worker process, those that
    join or restart later included (:meth:`flexase.analyses.campaign.worker.WorkerCache.materialise`)."""

    def __init__(self, files: list):
        self.files = files  # [(name, bytes)]

    def setup(self, worker=None):
        for name, data in self.files:
            WORKER.materialise(data, name)


def prepare_fmus(settings: CaseSettings) -> tuple:
    """The FMUs of ``settings`` as files of this worker process: (plant path, controller path)."""
    if settings.plant_fmu is None or settings.controller_fmu is None:
        raise RuntimeError("route = 'fmu' needs the plant and controller FMUs")
    return WORKER.stored(settings.plant_fmu), WORKER.stored(settings.controller_fmu)


def _rotation(pitch, roll, yaw) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (flight axes), angles in rad; shape (..., 3, 3)."""
    cp, sp, cr, sr, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll), np.cos(yaw), np.sin(yaw)
    return np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
        np.stack([-sp, cp * sr, cp * cr], -1)], -2)


def attitude_change_from_euler_deg(pitch_deg, roll_deg, yaw_deg) -> np.ndarray:
    """Rotation angle [deg] of each attitude (m,) from the first one, from the plant's
    pitch, roll and yaw outputs (:func:`flexase.dynamics.measurements.attitude_deg`)."""
    r = _rotation(*(np.radians(np.asarray(a, float)) for a in (pitch_deg, roll_deg, yaw_deg)))
    relative = np.einsum("ji,mjk->mik", r[0], r)
    cosine = (np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def limit_parameters(limits: dict | None) -> dict:
    """The plant FMU's parameters of an ``actuator_limits`` option
    (:func:`flexase.analyses.campaign.case_data.limits_option`; None: none)."""
    if limits is None:
        return {}
    out = {f"{name[:-len('_deg')]}_limit_deg": v for name, v in limits["deflection_deg"].items()}
    out.update({f"{name[:-len('_deg')]}_rate_limit_deg_s": v for name, v in limits["rate_deg_s"].items()})
    for name, (low, high) in limits["thrust_N"].items():
        out[f"{name[:-len('_N')]}_min_N"], out[f"{name[:-len('_N')]}_max_N"] = low, high
    out["actuator_bandwidth_rad_s"] = limits["bandwidth_rad_s"]
    return out


def run_fmu_case(case: CaseParameters, settings: CaseSettings, fmus: tuple) -> CaseResult:
    """Co-simulate one case (see the module docstring)."""
    plant_fmu, controller_fmu = fmus
    model = case_model(case, settings)
    moment = bending_moment_name(model, settings.bending_moment)
    parameters = {"payload_kg": case.payload_kg, "airspeed_m_s": case.airspeed_m_s,
                  **case.gust.fmu_parameters(),
                  "max_step_s": settings.step_s}
    if settings.n_modes is not None:
        parameters["n_modes"] = settings.n_modes
    parameters.update(limit_parameters(settings.options.get("actuator_limits")))
    result = cosimulate(plant_fmu, controller_fmu, step=settings.step_s, t_end=settings.t_end_s,
                        gust=parameters, start_at_trim=True, align_commands=True)
    if len(result) == 0:
        raise RuntimeError(f"the co-simulation produced no rows: {result.status}")
    attitude = attitude_change_from_euler_deg(result["pitch_deg"], result["roll_deg"], result["yaw_deg"])
    rows = len(result)
    message = result.status
    beyond = np.flatnonzero(attitude > settings.attitude_limit_deg)
    if beyond.size:
        rows = int(beyond[0]) + 1
        message = f"attitude limit passed at t = {result.time[rows - 1]:.6g} s"
    controller = load_controller(WORKER.materialise(settings.controller_file, "controller.npz"))
    measured = np.column_stack([result[n][:rows] for n in controller.input_names])
    flaps = [n for n in controller.output_names if n.endswith("_deg")]
    completed = result.completed and not beyond.size
    t = result.time[:rows]
    ratio = settle_ratio(t, measured - measured[0], SETTLE_WINDOW) if completed else math.nan
    status, outcome = classify(completed, result.completed or bool(beyond.size), float(attitude[:rows].max()),
                               ratio, settings)
    m2 = result[moment][:rows] if moment is not None else np.full(rows, math.nan)
    loads = {}
    if settings.stations:  # the plant FMU outputs every measurement of the model: the loads among them
        stations = stations_of(model, settings.stations)
        names = [n for st in stations for n in st.loads]
        history = np.column_stack([result[n][:rows] for n in names])
        loads = station_loads(t, history, names, [st.name for st in stations for _ in st.loads], history[0])
    return CaseResult(loads=loads,
        status=status, outcome=outcome, message=message, t_end_s=float(t[-1]),
        peak_M2_change_N_m=peak(m2 - m2[0]), peak_attitude_change_deg=float(attitude[:rows].max()),
        peak_flap_deg=peak(np.column_stack([result[n][:rows] for n in flaps])) if flaps else math.nan,
        peak_alpha_deg=peak(result["alpha_ref_deg"][:rows]), settle_ratio=ratio)
