"""FlexibleAircraft -- pythonfmu co-simulation slave of the nonlinear flexible aircraft.

A thin FMI wrapper of :class:`flexase.runtime.plant.AircraftPlant` (geometrically-nonlinear modal
aeroelastic model, paper eq. 34, integrated with TR-BDF2 at an internal step of at most
``max_step_s``).  The FMU bundles the ``flexase`` package and the aircraft model file.

Where the model file is found
-----------------------------
1. ``<resources>/model.toml``: at run time ``resources`` is the FMU's unpacked
   ``resources`` folder.  At build time pythonfmu 0.7 instantiates the class once to write
   modelDescription.xml with ``resources`` = its staging folder, which already holds the
   project files -- so building with the model file passed as a project file named
   ``model.toml`` (``flexase.fmi.build.build_plant_fmu`` does this) gives the variable
   names of that model.
2. Otherwise the file named by the environment variable ``FLEXASE_PLANT_MODEL`` (a
   fallback for instantiating the class directly; a bundled file always wins).

Variables (value references in this order)
------------------------------------------
* parameters (fixed, set before ``fmi2ExitInitializationMode``), as listed (name, type,
  unit, range, description) in :data:`flexase.params.FMU_PARAMETERS`: ``airspeed_m_s``,
  ``air_density_kg_m3``, ``payload_kg`` (Real; defaults from the model file),
  ``n_modes`` (Integer, total modes incl. rigid-body ones), ``start_at_trim`` (Boolean;
  default true for a free-flying model, false for a clamped one), ``gust_shape``
  (Integer, :data:`flexase.params.GUST_SHAPE_CODES`: 0 none, 1 cosine (eq. 45), 2
  one-minus-cosine, 3 uniform), ``u_g_m_s``, ``t_g_s``, ``gust_start_s`` (built-in DARPA
  gust), ``max_step_s`` (internal integration step), ``sigma_m_s``, ``scale_length_m``,
  ``seed``, ``fade_in_s`` (von Karman turbulence generated inside, when ``sigma_m_s > 0``);
* calculated parameters ``trim.alpha_deg`` and ``trim.<input>`` for every control and
  engine input (e.g. ``trim.flap_symmetric_deg``, ``trim.thrust_symmetric_N``): the trim's
  angle of attack and input values (with ``start_at_trim``), else the initial state's
  angle of attack and the inputs set before initialisation; readable in initialisation
  mode (reading one builds the plant), so that a host can feed the trim to the inputs;
* inputs (Real, continuous, absolute): ``<control group>_deg``, ``<engine group>_N``,
  ``gust_velocity_m_s``; their ``start`` (what they hold until a host sets them) is the
  trim of the default parameters, from the build (``resources/input_starts.json``);
* outputs (Real, continuous, ``initial="calculated"``): the model's measurements (e.g.
  ``v2_mid v3_mid M2_mid Psi1_mid``; Psi from the initial state), then ``x_ref_m``,
  ``y_ref_m``, ``z_ref_m``, ``pitch_deg``, ``roll_deg``, ``yaw_deg``, ``alpha_ref_deg``
  of the reference node; Boolean output ``diverged`` (discrete, exact);
* actuator-limit parameters (Real, fixed; all off by default, as in the paper):
  ``<control group>_limit_deg`` (|deflection| limit, 0 = none) and
  ``<control group>_rate_limit_deg_s`` (0 = none) per control group,
  ``<engine group>_min_N`` and ``<engine group>_max_N`` per engine group (a thrust range,
  applied when max > min), ``actuator_bandwidth_rad_s`` (servo bandwidth of the
  rate-limited surfaces); see :mod:`flexase.dynamics.actuators`.  The inputs are then
  commands the plant clips and rate-limits.
The plant never overwrites an input: it runs what the host set (or the start values).  With
``start_at_trim`` the state starts at the trim of the parameters; if the inputs at
``fmi2ExitInitializationMode`` differ from that trim (a host at another payload that fed
nothing), one fmi2Warning names them and the ``trim.*`` parameters to feed.

The plant is built (structure, modes, trim) lazily: at ``fmi2ExitInitializationMode``
or at the first read of an output or calculated parameter in initialisation mode.

Errors
------
pythonfmu 0.7 turns a Python exception into ``fmi2Fatal`` (and releases the instance),
``do_step`` returning ``False`` into ``fmi2Discard``; every other call returns ``fmi2OK``
whatever the slave does.  So this slave never raises after instantiation: a parameter
out of range, a non-finite value, a failed trim or a diverged integration is logged with
status ``fmi2Error`` naming the variable (or the reason), and ``doStep`` returns ``False``
(host sees ``fmi2Discard``); ``diverged`` turns true when the integration fails or an
input is not finite.  Calls in the wrong FMI state, a bad step size or communication point
and invalid FMU states are rejected by :class:`pyfmu_checks.CheckedSlave` (logged,
no effect, the instance stays usable).  A ``doStep`` that would take more than
:data:`MAX_INTERNAL_STEPS` internal steps of ``max_step_s`` is rejected before any work.

All pythonfmu FMUs of a process share ``sys.modules``: this slave keeps no module-level
state, so two FlexibleAircraft FMUs of different models run side by side.
"""

from __future__ import annotations

try:  # first: makes libpython's symbols global before any extension module loads
    import pyfmu_host
except ModuleNotFoundError:  # imported from its file, not from an FMU: the helper is beside it
    import os
    import sys

    sys.path.append(os.path.dirname(os.path.abspath(__file__)))
    import pyfmu_host

import os  # noqa: E402
from pathlib import Path  # noqa: E402

pyfmu_host.require(Path(__file__).resolve().parent, ("numpy", "scipy"), "FlexibleAircraft FMU")

import math  # noqa: E402
import weakref  # noqa: E402

from pyfmu_checks import CheckedSlave, all_finite, unit_definitions  # noqa: E402
from pythonfmu import Fmi2Causality, Fmi2Variability  # noqa: E402
from pythonfmu.default_experiment import DefaultExperiment  # noqa: E402
from pythonfmu.enums import Fmi2Initial, Fmi2Status  # noqa: E402
from pythonfmu.variables import Boolean, Integer, Real  # noqa: E402

from flexase.dynamics.actuators import DEFAULT_BANDWIDTH_RAD_S, ActuatorLimits  # noqa: E402
from flexase.dynamics.measurements import QUANTITY_UNITS  # noqa: E402
from flexase.errors import FlexaseError  # noqa: E402
from flexase.runtime.fmu_variables import input_description, limit_parameters, output_description  # noqa: E402
from flexase.model import load_model  # noqa: E402
from flexase.params import (DEFAULT_MAX_STEP_S, FMU_PARAMETERS, GUST_SHAPE_CODES, NO_GUST_CODE,  # noqa: E402
                            Gust, gust_from_parameters)
from flexase.runtime.plant import RIGID_BODY_OUTPUTS, AircraftPlant, PlantError, PlantState, input_names  # noqa: E402
from flexase.modal.basis import default_n_modes  # noqa: E402
from flexase.threads import limit_blas_threads  # noqa: E402

MODEL_FILE_NAME = "model.toml"
SHIPPED_KERNELS_DIR = "numba_kernels"
"""Folder of ``resources/`` with the numba cache files of the kernels compiled for the
generic x86-64 CPU at build time (``flexase.fmi.build.SHIPPED_KERNELS_DIR``)."""
MODEL_FILE_ENV = "FLEXASE_PLANT_MODEL"
GUST_CODES = (NO_GUST_CODE, *GUST_SHAPE_CODES.values())
"""The ``gust_shape`` parameter's values (:data:`flexase.params.GUST_SHAPE_CODES`, 0 none)."""
TRIM_PREFIX = "trim."
"""Prefix of the calculated parameters of the trim: ``trim.alpha_deg``, ``trim.<input>``."""
TRIM_ALPHA = TRIM_PREFIX + "alpha_deg"
INPUT_STARTS_FILE = "input_starts.json"
"""File of ``resources/`` with the inputs' start values, the trim of the default
parameters (``flexase.fmi.input_starts``)."""
TRIM_TOLERANCE = 1e-6
"""Relative difference between an input and its trim above which the end of
initialisation warns (as ``flexase.fmi.cosim``'s handshake)."""
MAX_INTERNAL_STEPS = 10_000
"""Most internal integration steps one ``doStep`` may take (``ceil(h / max_step_s)``): a
larger request is rejected at once instead of running for hours."""
STATE_KEYS = ("params", "inputs", "calc", "plant", "sequence")

_REAL_PARAMETERS = tuple(f.name for f in FMU_PARAMETERS if f.fmu_type == "Real")
"""The Real parameters of :data:`flexase.params.FMU_PARAMETERS` (checked finite)."""


def compute_path(resources: str | None, *, prepare: bool) -> tuple[str, str | None]:
    """Which right-hand side and step the plant will run, and why; with ``prepare``
    (an FMU loaded by its binary) the shipped compiled kernels are made ready
    (:func:`flexase.dynamics.kernel_cache.use_shipped`).  Returns (text, warning or None);
    the warning (an unwritable kernel cache folder) once per process."""
    import importlib.util

    from flexase import settings
    from flexase.dynamics import kernel_cache

    if not settings.numba_enabled():
        return "numpy (FLEXASE_NUMBA=0)", None
    if importlib.util.find_spec("numba") is None:
        return "numpy (numba is not installed in this Python: about 4x slower steps)", None
    if not prepare or not resources:
        return "compiled kernels (numba; compiled or loaded from the user cache at first use)", None
    first = not kernel_cache.prepared()
    shipped = kernel_cache.use_shipped(Path(resources) / SHIPPED_KERNELS_DIR, Path(resources) / "kernel_cache")
    where = f"cache folder {shipped.folder}"
    if shipped.portable and (shipped.seeded or any((shipped.folder / "__pycache__").glob("*.nbi"))):
        text = f"compiled kernels (numba, generic x86-64 code shipped in the FMU; {where})"
    elif shipped.portable:
        text = (f"compiled kernels (numba; this FMU ships none: compiled at first use, about 30 s, "
                f"then cached; {where})")
    else:
        text = (f"compiled kernels (numba, set up by the host before the FMU, so compiled for this CPU "
                f"at first use, about 30 s, then cached; {where})")
    return text, (shipped.warning if first else None)


def locate_model_file(resources: str | None) -> Path:
    """The model file to use (see the module docstring for the search order).

    Raises
    ------
    FileNotFoundError
        Listing the places searched.
    """
    searched = []
    if resources:
        bundled = Path(resources) / MODEL_FILE_NAME
        if bundled.is_file():
            return bundled
        searched.append(str(bundled))
    env = os.environ.get(MODEL_FILE_ENV)
    if env:
        if Path(env).is_file():
            return Path(env)
        searched.append(f"{env} (from ${MODEL_FILE_ENV})")
    else:
        searched.append(f"${MODEL_FILE_ENV} (not set)")
    raise FileNotFoundError(
        f"FlexibleAircraft: no model file; searched {', '.join(searched)}. Build the FMU with "
        f"the model bundled as '{MODEL_FILE_NAME}' (flexase.fmi.build.build_plant_fmu) or set "
        f"${MODEL_FILE_ENV}.")


class FlexibleAircraft(CheckedSlave):
    """The nonlinear flexible aircraft of the bundled model file (see the module doc)."""

    author = "flexase"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        me = weakref.proxy(self)  # the variables' getters and setters: no cycle (CheckedSlave)
        in_binary = pyfmu_host.register_clean_exit(self.resources, type(self).__name__)
        if in_binary:  # not at build time, where pythonfmu takes its own entry off sys.path
            pyfmu_host.leave_host_path(self.resources)
        limit_blas_threads()  # one BLAS thread measures fastest (flexase.threads)
        path, warning = compute_path(self.resources, prepare=in_binary)
        if warning:
            self.log(f"FlexibleAircraft: {warning}", Fmi2Status.warning)
        self.log(f"FlexibleAircraft: {pyfmu_host.versions_line(('numpy', 'scipy', 'numba'))}; "
                 f"compute path: {path}", Fmi2Status.ok)
        model = load_model(locate_model_file(self.resources))
        self._model = model
        self.description = (f"Nonlinear modal aeroelastic aircraft '{model.name}' "
                            f"({model.description or model.boundary}); flexase plant")
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0,
                                                    step_size=DEFAULT_MAX_STEP_S)
        free = model.boundary == "free"
        defaults = {
            "airspeed_m_s": float(model.flight.airspeed),
            "air_density_kg_m3": float(model.flight.air_density),
            "payload_kg": float(model.payload.mass) if model.payload is not None else 0.0,
            "n_modes": default_n_modes(model, "plant"),
            "start_at_trim": free,
            **Gust().fmu_parameters(),
            "max_step_s": DEFAULT_MAX_STEP_S,
        }
        self._params = {f.name: defaults[f.name] for f in FMU_PARAMETERS}  # the table's order
        self._input_names = input_names(model)
        self._limit_info = limit_parameters(model)
        self._params.update({n: (DEFAULT_BANDWIDTH_RAD_S if n == "actuator_bandwidth_rad_s" else 0.0)
                             for n in self._limit_info})
        starts = _input_starts(self.resources)
        self._inputs = {n: float(starts.get(n, 0.0)) for n in self._input_names}
        self._trim_names = [TRIM_ALPHA] + [TRIM_PREFIX + n for n in self._input_names if n != "gust_velocity_m_s"]
        self._meas_names = [m.name for m in model.measurements]
        self._output_names = self._meas_names + list(RIGID_BODY_OUTPUTS)
        reserved = set(self._params) | set(self._trim_names) | set(self._input_names) | {"diverged"}
        clash = sorted((set(self._output_names) & reserved) | (set(self._limit_info) & set(self._input_names)))
        if clash or len(set(self._output_names)) != len(self._output_names):
            raise PlantError(f"FlexibleAircraft: {model.path}: measurement names {clash or self._output_names} "
                             "clash with the FMU's own variables")
        self._units = {n: QUANTITY_UNITS[m.quantity] for n, m in
                       zip(self._meas_names, model.measurements)}
        self._units.update(RIGID_BODY_OUTPUTS)
        self._units[TRIM_ALPHA] = "deg"
        self._units.update({n: "deg" if n.endswith("_deg") else ("N" if n.endswith("_N") else "m/s")
                            for n in self._input_names})
        self._units.update({TRIM_PREFIX + n: self._units[n] for n in self._input_names})
        self._units.update({f.name: f.unit for f in FMU_PARAMETERS if f.unit})
        self._units.update({n: u for n, (u, _) in self._limit_info.items()})
        self._plant: AircraftPlant | None = None
        self._dirty = True           # parameters changed since the plant was built
        self._problem: str | None = None
        self._calc = {n: float("nan") for n in self._trim_names}

        self._register_parameters(model)
        for name in self._trim_names:
            self.register_variable(Real(
                name, causality=Fmi2Causality.calculatedParameter,
                variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated,
                description=("trim angle of attack at the reference node (without start_at_trim: of the "
                             "initial state)" if name == TRIM_ALPHA else
                             f"trim value of input {name[len(TRIM_PREFIX):]}: feed it to fly trimmed "
                             "(without start_at_trim: the input at initialisation)"),
                getter=lambda n=name: me._calculated(n)))
        for name in self._input_names:
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=input_description(name),
                getter=lambda n=name: me._inputs[n],
                setter=lambda v, n=name: me._set_input(n, v)))
        for name in self._output_names:
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated, description=output_description(model, name),
                getter=lambda n=name: me._output(n)))
        self.register_variable(Boolean(
            "diverged", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
            initial=Fmi2Initial.exact,
            description=("true once the integration failed, an input was not finite, or the state "
                         "left the model's range of validity (flexase.dynamics.envelope: strip angle "
                         "of attack within 15 deg, pitch and roll within 60 deg, rotation-induced "
                         "speed at most the airspeed); every later doStep is then refused"),
            getter=lambda: bool(me._plant is not None and me._plant.diverged)))
        # value reference -> position in the plant's output values, or input name (the tables
        # of CheckedSlave.planned)
        self._output_vrs = {v.value_reference: self._output_names.index(v.name) for v in self.vars.values()
                            if v.name in self._output_names}
        self._input_vrs = {v.value_reference: v.name for v in self.vars.values() if v.name in self._inputs}
        for name, (_, description) in self._limit_info.items():
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, description=description,
                getter=lambda n=name: me._params[n], setter=lambda v, n=name: me._set_parameter(n, v)))

    # ---- variables ------------------------------------------------------------------
    def _register_parameters(self, model) -> None:
        """The parameters of :data:`flexase.params.FMU_PARAMETERS`, in its order."""
        me = weakref.proxy(self)
        kinds = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
        for f in FMU_PARAMETERS:
            self.register_variable(kinds[f.fmu_type](
                f.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, description=f.description,
                getter=lambda n=f.name: me._params[n],
                setter=lambda v, n=f.name: me._set_parameter(n, v)))

    # ---- setters --------------------------------------------------------------------
    def _set_parameter(self, name: str, value) -> None:
        if self.initialised:
            self.error(f"parameter '{name}' is fixed: the value {value!r} set after "
                       "initialisation is ignored")
            return
        problem = None
        if name == "start_at_trim":
            value = bool(value)
        elif name in ("n_modes", "gust_shape", "seed"):
            value = int(value)
            if name == "gust_shape" and value not in GUST_CODES:
                problem = f"must be one of {sorted(GUST_CODES)}"
        else:
            value = float(value)
            if not math.isfinite(value):
                problem = "non-finite values are rejected"
        self._params[name] = value
        self._dirty = True
        if problem:
            self.log(f"parameter '{name}' was set to {value!r}: {problem}; initialisation and "
                     "doStep will fail", Fmi2Status.error)

    def _set_input(self, name: str, value) -> None:
        value = float(value)
        self._inputs[name] = value
        if not math.isfinite(value):
            self.log(f"input '{name}' was set to {value!r}: non-finite values are rejected; "
                     "the next doStep fails", Fmi2Status.error)

    def set_real(self, vrs, values):
        """fmi2SetReal; a host's write of finite inputs only (before each doStep) goes at
        once, any other write is checked one by one (CheckedSlave, which logs it)."""
        names = self.planned(self._write_plans, vrs, self._input_vrs)
        if names is not None and len(values) == len(names) and all_finite(values):
            self._inputs.update(zip(names, map(float, values)))
            return
        super().set_real(vrs, values)

    # ---- the plant ------------------------------------------------------------------
    def _ensure_plant(self) -> bool:
        """Build and initialise the plant if the parameters changed; False on failure."""
        if not self._dirty:
            return self._problem is None
        self._dirty = False
        self._plant = None
        self._problem = None
        p = self._params
        try:
            bad = [f"{n} = {p[n]!r}" for n in (*_REAL_PARAMETERS, *self._limit_info) if not math.isfinite(p[n])]
            if bad:
                raise PlantError(f"non-finite parameter(s) {', '.join(bad)}")
            gust = gust_from_parameters(p, error=PlantError)  # DARPA gust or von Karman turbulence
            plant = AircraftPlant(
                self._model, airspeed_m_s=p["airspeed_m_s"], air_density_kg_m3=p["air_density_kg_m3"],
                payload_kg=p["payload_kg"] if self._model.payload is not None else None,
                n_modes=p["n_modes"], gust=gust, max_step_s=p["max_step_s"], limits=self._limits())
            if plant.output_names != self._output_names:  # the positions in get_real's plans
                raise RuntimeError(f"the plant's outputs {plant.output_names} are not the FMU's")
            plant.set_inputs({n: v for n, v in self._inputs.items() if math.isfinite(v)})
            plant.initialize(bool(p["start_at_trim"]), inputs_at_trim=False)  # the host's inputs stay
        except FlexaseError as exc:  # bad parameters, a model that fails, a trim that fails
            self._problem = str(exc)
        except Exception as exc:  # noqa: BLE001 - an exception would be fmi2Fatal
            self._problem = f"internal error {type(exc).__name__}: {exc}"
        if self._problem is not None:
            self._calc = {n: float("nan") for n in self._trim_names}
            self.log(f"initialisation failed: {self._problem}", Fmi2Status.error)
            return False
        self._calc = {TRIM_ALPHA: float(plant.trim_values()["alpha_deg"]),
                      **{TRIM_PREFIX + n: v for n, v in plant.trim_inputs().items()}}
        self._plant = plant
        return True

    def _warn_off_trim(self) -> None:
        """One fmi2Warning if, with ``start_at_trim``, an input differs from its trim."""
        if not (self._params["start_at_trim"] and self._plant is not None and self._plant.trim is not None):
            return
        off = []
        for name in self._trim_names[1:]:
            value, trim = self._inputs[name[len(TRIM_PREFIX):]], self._calc[name]
            if abs(value - trim) > TRIM_TOLERANCE * (1.0 + abs(trim)):
                off.append(f"{name[len(TRIM_PREFIX):]} = {value:.9g} (trim {trim:.9g})")
        if off:
            self.log("FlexibleAircraft: the state starts at the trim, but the inputs at the end of "
                     f"initialisation differ from it: {', '.join(off)}; the plant runs the inputs as set. "
                     "To fly trimmed, set each input to its calculated parameter trim.<input> (readable "
                     "in initialisation mode) before fmi2ExitInitializationMode", Fmi2Status.warning)

    def _limits(self) -> ActuatorLimits:
        """The actuator limits of the limit parameters (0: off; a thrust range when max > min)."""
        p = self._params
        negative = [f"{n} = {p[n]!r}" for n in self._limit_info if not n.endswith(("_min_N", "_max_N")) and p[n] < 0]
        if negative:
            raise PlantError(f"actuator limit parameter(s) {', '.join(negative)}: must be >= 0 (0 = no limit)")
        controls = [n[:-4] for n in self._input_names if n.endswith("_deg")]
        engines = [n[:-2] for n in self._input_names if n.endswith("_N")]
        return ActuatorLimits(
            deflection_deg={f"{g}_deg": p[f"{g}_limit_deg"] for g in controls if p[f"{g}_limit_deg"] > 0},
            rate_deg_s={f"{g}_deg": p[f"{g}_rate_limit_deg_s"] for g in controls if p[f"{g}_rate_limit_deg_s"] > 0},
            thrust_N={f"{g}_N": (p[f"{g}_min_N"], p[f"{g}_max_N"]) for g in engines
                      if p[f"{g}_max_N"] > p[f"{g}_min_N"]},
            bandwidth_rad_s=p["actuator_bandwidth_rad_s"])

    def _calculated(self, name: str) -> float:
        self._ensure_plant()
        return self._calc[name]

    def _output(self, name: str) -> float:
        if not self._ensure_plant():
            return float("nan")
        try:
            return float(self._plant.output(name))
        except Exception as exc:  # noqa: BLE001
            self.log(f"output '{name}' could not be evaluated: {type(exc).__name__}: {exc}",
                     Fmi2Status.error)
            return float("nan")

    def get_real(self, vrs):
        """fmi2GetReal; a host's read of outputs only (after each doStep) takes them from the
        plant's output values at once, any other read is checked one by one (CheckedSlave)."""
        plan = None if self._plant is None or self._dirty else self.planned(self._read_plans, vrs, self._output_vrs)
        if plan is not None:
            try:
                values = self._plant.output_values()
                return [values[i] for i in plan]
            except Exception:  # noqa: BLE001 - the checked path logs what it cannot read
                pass
        return super().get_real(vrs)

    # ---- FMI ------------------------------------------------------------------------
    def initialise(self) -> None:
        if self._ensure_plant():
            self._warn_off_trim()

    def step(self, current_time: float, step_size: float) -> bool:
        max_step = self._params["max_step_s"]
        n_sub = step_size / max_step if math.isfinite(max_step) and max_step > 0 else 1.0
        if not n_sub - 1e-9 <= MAX_INTERNAL_STEPS:
            self.error(f"doStep(t = {current_time:g} s, h = {step_size:g} s) rejected: it would take "
                       f"{n_sub:.3g} internal steps of max_step_s = {max_step:g} s, "
                       f"more than the {MAX_INTERNAL_STEPS} allowed per doStep; use a smaller "
                       "communication step or a larger max_step_s")
            return False
        if not self._ensure_plant():
            self.error(f"doStep at t = {current_time:g} s rejected: initialisation failed: "
                       f"{self._problem}")
            return False
        plant = self._plant
        if plant.diverged:
            self.error(f"doStep at t = {current_time:g} s rejected: the plant has diverged "
                       f"({plant.message})")
            return False
        try:
            plant.set_inputs(self._inputs)
            ok = plant.do_step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - an exception would be fmi2Fatal
            plant.diverged = True
            plant.message = f"internal error {type(exc).__name__}: {exc}"
            ok = False
        if not ok:
            self.error(f"doStep at t = {current_time:g} s failed: {plant.message}")
        return ok

    def _get_fmu_state(self) -> dict:
        state = {"params": dict(self._params), "inputs": dict(self._inputs),
                 "calc": dict(self._calc), "plant": None, "sequence": self.sequence_state()}
        if self._plant is not None and not self._dirty:
            s = self._plant.get_state()
            jac = s.extra.get("jacobian")
            state["plant"] = {"x": s.x.tolist(), "x_ref": s.x_ref.tolist(), "time": s.time,
                              "diverged": s.diverged, "message": s.message,
                              "jacobian": None if jac is None else jac.tolist(),
                              "lu_dh": s.extra.get("lu_dh"), "servo": s.extra["servo"].tolist(),
                              "integrator": s.extra.get("integrator")}
        return state

    def invalid_state(self, state) -> str | None:
        problem = super().invalid_state(state)
        if problem is None and not all(k in state for k in STATE_KEYS):
            problem = "not an FMU state of FlexibleAircraft (keys " + ", ".join(sorted(state)) + ")"
        if problem is None and (set(state["params"]) != set(self._params)
                                or set(state["inputs"]) != set(self._inputs)):
            problem = "an FMU state of a FlexibleAircraft with other variables"
        if problem is None and state["plant"] is not None and self._plant is not None \
                and len(state["plant"].get("x", ())) != self._plant.x.size \
                and state["params"] == self._params:
            problem = "the state vector does not match this plant"
        return problem

    def _set_fmu_state(self, state: dict) -> None:
        problem = self.invalid_state(state)
        if problem is not None:
            return self.refuse_state(problem)
        kept = {k: getattr(self, k) for k in ("_params", "_inputs", "_calc", "_plant", "_dirty",
                                              "_problem")}
        kept_sequence = self.sequence_state()
        try:
            problem = self._restore(state)
        except Exception as exc:  # noqa: BLE001 - an exception would be fmi2Fatal
            problem = f"it could not be restored: {type(exc).__name__}: {exc}"
        if problem is not None:
            for k, v in kept.items():
                setattr(self, k, v)
            self.restore_sequence_state(kept_sequence)
            self.refuse_state(problem)

    def _restore(self, state: dict) -> str | None:
        """Restore a validated state; returns why it failed, or None."""
        same = self._plant is not None and not self._dirty and state["params"] == self._params
        self._params = dict(state["params"])
        self._inputs = dict(state["inputs"])
        saved = state.get("plant")
        if saved is not None:
            if not same:
                # Rebuild for these parameters; the initial state is replaced below, so skip the trim.
                start = self._params["start_at_trim"]
                self._params["start_at_trim"] = False
                self._dirty = True
                ok = self._ensure_plant()
                self._params["start_at_trim"] = start
                if not ok:
                    return f"its parameters do not build a plant: {self._problem}"
            self._plant.set_state(PlantState(
                x=saved["x"], time=saved["time"], inputs=self._inputs, x_ref=saved["x_ref"],
                diverged=saved["diverged"], message=saved["message"],
                extra={"jacobian": saved.get("jacobian"), "lu_dh": saved.get("lu_dh"),
                       "servo": saved.get("servo"), "integrator": saved.get("integrator")}))
            self._dirty = False
        else:
            self._plant = None
            self._dirty = True
        self._calc = dict(state["calc"])
        self.restore_sequence_state(state["sequence"])
        return None

    # ---- modelDescription.xml -------------------------------------------------------
    def to_xml(self, model_options=dict()):
        """pythonfmu's XML plus units, ranges, output dependencies, InitialUnknowns."""
        from xml.etree.ElementTree import SubElement

        root = super().to_xml(model_options)
        cosim = root.find("CoSimulation")
        cosim.set("canGetAndSetFMUstate", "true")
        cosim.set("canSerializeFMUstate", "true")
        root.insert(list(root).index(cosim) + 1, unit_definitions(u for u in self._units.values() if u))

        # the inclusive ranges of flexase.params.FMU_PARAMETERS, the model's where it sets them
        ranges = {f.name: (f.minimum, f.maximum) for f in FMU_PARAMETERS
                  if not f.exclusive and (f.minimum, f.maximum) != (None, None)}
        ranges.update({"n_modes": (6 if self._model.boundary == "free" else 1, None),
                       "payload_kg": (0.0, self._model.payload.max_mass if self._model.payload else 0.0)})
        ranges.update({
                       **{n: (0.0, None) for n in self._limit_info if not n.endswith(("_min_N", "_max_N"))}})
        index = {}
        for k, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
            name = sv.get("name")
            index[name] = k
            typed = sv[0]
            if typed.tag == "Real" and self._units.get(name):
                typed.set("unit", self._units[name])
            if typed.tag == "Real" and typed.get("start") is not None:  # exact (pythonfmu: 16 digits)
                typed.set("start", repr(float(self.vars[int(sv.get("valueReference"))].getter())))
            if name in ranges:
                lo, hi = ranges[name]
                if lo is not None:
                    typed.set("min", str(lo))
                if hi is not None:
                    typed.set("max", str(hi))
        structure = root.find("ModelStructure")
        for unknown in structure.find("Outputs").findall("Unknown"):
            unknown.set("dependencies", "")  # outputs depend on the state only (no feed-through)
        initial = SubElement(structure, "InitialUnknowns")
        for name in self._output_names + self._trim_names:
            SubElement(initial, "Unknown", {"index": str(index[name])})
        initial[:] = sorted(initial, key=lambda e: int(e.get("index")))
        return root


def _input_starts(resources: str | None) -> dict:
    """The inputs' start values shipped in ``resources/input_starts.json`` (name -> value);
    {} without the file (all inputs start at 0)."""
    import json

    path = Path(resources) / INPUT_STARTS_FILE if resources else None
    if path is None or not path.is_file():
        return {}
    return {str(k): float(v) for k, v in json.loads(path.read_text())["inputs"].items()}
