"""What both routes of a campaign case share: its parameters (:class:`CaseParameters`),
the settings every case of the campaign shares (:class:`CaseSettings`), its result row
(:class:`CaseResult`), the model it flies (:func:`case_model`) and the measures and
classification of its run (:func:`settle_ratio`, :func:`peak`, :func:`classify`).

The routes themselves are :mod:`flexase.analyses.campaign.case` (in-process, and the
dispatch :func:`~flexase.analyses.campaign.case.run_case`) and
:mod:`flexase.analyses.campaign.fmu_route`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexase.aero.gust import darpa_intensity, one_minus_cosine_intensity
from flexase.analyses.campaign.worker import WORKER, FileRef
from flexase.dynamics.actuators import ActuatorLimits
from flexase.model import flight_override, load_model, with_payload
from flexase.params import GUST_KINDS, Gust

__all__ = ["CAMPAIGN_GUST_KINDS", "CASE_STATUSES", "CaseParameters", "CaseResult", "CaseSettings", "GUST_KINDS",
           "OUTCOMES", "SETTLE_WINDOW", "TURBULENCE_FIELDS", "actuator_limits", "attitude_change_deg",
           "bending_moment_name", "case_model",
           "classify", "limits_option", "peak", "settle_ratio", "station_loads"]

CASE_STATUSES = ("completed", "diverged", "error")
OUTCOMES = ("returned", "diverged", "undecided")
SETTLE_WINDOW = 0.2
"""Fraction of the run, at its end, in which a case must have settled to count as returned."""
CAMPAIGN_GUST_KINDS = (*GUST_KINDS, "tuned_one_minus_cosine")
"""The gust kinds of a campaign: the plant's (:data:`flexase.params.GUST_KINDS`) and the
tuned 1-cos family (a ``one_minus_cosine`` gust of ``U = U_ref (H / H_ref)^(1/6)``)."""
TURBULENCE_FIELDS = ("sigma_m_s", "scale_length_m", "seed", "fade_in_s")
"""The :class:`CaseParameters` fields of a ``von_karman`` case only (left out of the other
kinds' case ids, where they are None)."""


@dataclass(frozen=True)
class CaseParameters:
    """The parameters of one case.

    Attributes
    ----------
    payload_kg : float
    airspeed_m_s : float
    gust_kind : {"darpa", "one_minus_cosine", "von_karman", "tuned_one_minus_cosine"}
        :data:`CAMPAIGN_GUST_KINDS`.
    gust_shape : {"cosine", "one_minus_cos", "uniform"}
        Spanwise shape (:data:`flexase.params.GUST_SHAPES`), centred on the reference node.
    u_g_m_s : float
        Strength [m/s] (> 0 blows down, eq. 45; a tuned gust's U(H), signed; 0 for turbulence).
    t_g_s : float or None
        DARPA gust duration [s] (``darpa``), or the turbulence record's length (``von_karman``).
    gradient_length_m : float or None
        Gradient length H [m] of a 1-cos gust (the 1-cos kinds only; it lasts 2 H / V).
    sigma_m_s, scale_length_m, seed, fade_in_s : float, float, int, float or None
        Von Karman turbulence (``von_karman`` only): r.m.s. vertical velocity [m/s], scale
        length [m], white-noise seed, half-cosine fade-in [s].
    """

    payload_kg: float
    airspeed_m_s: float
    gust_kind: str
    gust_shape: str
    u_g_m_s: float
    t_g_s: float | None = None
    gradient_length_m: float | None = None
    sigma_m_s: float | None = None
    scale_length_m: float | None = None
    seed: int | None = None
    fade_in_s: float | None = None

    @property
    def gust(self) -> Gust:
        """The case's gust as a :class:`flexase.params.Gust` (starting at t = 0)."""
        if self.gust_kind == "darpa":
            return Gust(u_g_m_s=self.u_g_m_s, t_g_s=self.t_g_s, shape=self.gust_shape)
        if self.gust_kind == "von_karman":
            return Gust.von_karman(self.sigma_m_s, self.scale_length_m, self.seed, self.t_g_s,
                                   fade_in_s=self.fade_in_s, shape=self.gust_shape)
        return Gust.one_minus_cosine(self.u_g_m_s, self.gradient_length_m, self.airspeed_m_s, shape=self.gust_shape)

    def gust_function(self, step_s: float):
        """The gust intensity [m/s] as a plain function of time ``w(t)`` (positive up per unit
        shape) of a run at step ``step_s`` [s]: the turbulence record is sampled at
        :func:`flexase.aero.turbulence.sample_interval_s` of the step, as in the plant."""
        from flexase.aero.turbulence import turbulence_of

        record = turbulence_of(self.gust, self.airspeed_m_s, step_s)
        if record is None:
            return self.intensity
        return record.intensity

    @property
    def duration_s(self) -> float:
        """How long the gust lasts [s]."""
        return self.gust.t_g_s

    @property
    def gust_length_m(self) -> float:
        """Distance flown through the gust [m] (V t_g, or 2 H)."""
        return self.airspeed_m_s * self.duration_s

    def intensity(self, t):
        """Gust intensity [m/s] at time(s) ``t`` [s] (:mod:`flexase.aero.gust`) of a discrete
        gust (turbulence: :meth:`gust_function`)."""
        if self.gust_kind == "von_karman":
            raise ValueError("a von_karman case's intensity depends on the step: use gust_function(step_s)")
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
        Classification (see :func:`flexase.analyses.campaign.case.run_case`).
    bending_moment : str or None
        Measurement of the root bending moment (None: the first ``M2`` measurement).
    stations : tuple of str
        The load stations monitored (:mod:`flexase.analyses.loads.stations`; empty: none).
    plant_fmu, controller_fmu : FileRef or None
        The FMUs of the ``fmu`` route, stored in the worker process
        (:meth:`flexase.analyses.campaign.worker.WorkerCache.materialise`;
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
    stations: tuple = ()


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
    loads : dict
        The station columns (:func:`flexase.analyses.loads.monitor.flat_columns`: each
        monitored load's peak and minimum [N, N m] with their times [s], its trim value and
        the station's other loads at those instants); empty for an error.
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
    loads: dict = field(default_factory=dict)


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


def case_model(case: CaseParameters, settings: CaseSettings):
    """The model file with the case's payload and airspeed (stored in this worker process)."""
    model = load_model(WORKER.materialise(settings.model_file, settings.model_name))
    model = flight_override(model, airspeed=case.airspeed_m_s)
    return with_payload(model, case.payload_kg) if model.payload is not None else model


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
    given = settings.options.get("actuator_limits")
    if given is None:
        return None
    return ActuatorLimits(dict(given["deflection_deg"]), dict(given["rate_deg_s"]),
                          {k: tuple(v) for k, v in given["thrust_N"].items()}, given["bandwidth_rad_s"])


def bending_moment_name(model, asked: str | None) -> str | None:
    """The root bending moment measurement: ``asked``, else the model's first ``M2`` one
    (None if it has none: the peak is NaN)."""
    if asked is not None:
        return asked
    return next((m.name for m in model.measurements if m.quantity == "M2"), None)




def station_loads(t, loads, names, station_of, trim) -> dict:
    """The station columns of a case (:func:`flexase.analyses.loads.monitor.flat_columns`) of
    the total loads ``loads`` (m, n_loads) [N, N m] at times ``t`` (m,) [s] and the trim
    loads ``trim`` (n_loads,); {} without loads."""
    from flexase.analyses.loads.monitor import case_loads, flat_columns

    if not len(names):
        return {}
    return flat_columns(case_loads(t, loads, names, station_of, trim))
