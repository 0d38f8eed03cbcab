"""A stepping aircraft plant: the nonlinear aeroelastic system behind a simple
set-inputs / step / read-outputs interface, independent of FMI.

:class:`AircraftPlant` is what the ``FlexibleAircraft`` FMU (``fmu_src/FlexibleAircraft.py``)
wraps, and it can be used directly from Python the same way::

    plant = AircraftPlant("models/flying_wing.toml", n_modes=12)
    plant.initialize(start_at_trim=True)
    for k in range(100):
        plant.set_input("flap_symmetric_deg", plant.inputs["flap_symmetric_deg"] + 0.1)
        if not plant.do_step(k * 0.01, 0.01):
            break
        y = plant.outputs()

Inputs (absolute values, held constant over a ``do_step``):

* ``<control group>_deg`` [deg] for each ``[[control_group]]`` (e.g. ``flap_symmetric_deg``);
* ``<engine group>_N`` [N] for each ``[[engine_group]]`` (e.g. ``thrust_symmetric_N``, the
  thrust of each engine with gain 1);
* ``gust_velocity_m_s`` [m/s]: an external gust intensity of the chosen gust shape,
  added to the built-in DARPA gust ``gust`` (:class:`flexase.params.Gust`).  The gust
  velocity field is ``v_g(r, t) = shape(r) * (darpa(t) + gust_velocity_m_s)``, with
  ``darpa(t) = darpa_intensity(t - gust_start_s, t_g_s, u_g_m_s)`` (paper eq. 45;
  ``u_g_m_s > 0`` blows down, see :mod:`flexase.aero.gust`) and ``shape`` one of
  :data:`flexase.params.GUST_SHAPES` centred on the reference node; a positive
  ``gust_velocity_m_s`` blows up (the shapes are upward per unit intensity).  A
  ``von_karman`` gust replaces ``darpa(t)`` by its turbulence record
  (:func:`flexase.aero.turbulence.turbulence_of`, a plain function of time).

Outputs (:meth:`AircraftPlant.outputs`): the model's measurements
(:mod:`flexase.dynamics.measurements`, Psi relative to the initial state), the reference node's
position ``x_ref_m``, ``y_ref_m``, ``z_ref_m`` [m], attitude ``pitch_deg``, ``roll_deg``,
``yaw_deg`` [deg] relative to its undeformed frame, local angle of attack
``alpha_ref_deg`` [deg], and ``diverged`` (bool: the integration failed, an input was not
finite, or the state left the model's range of validity, :mod:`flexase.dynamics.envelope`).

Actuator limits (``limits``, :class:`flexase.dynamics.actuators.ActuatorLimits`; off by
default, as in the paper): deflection and rate limits of the control groups, a thrust range
of the engine groups.  The inputs are then commands: the plant clips them to the deflection
limits and thrust ranges, and a rate-limited surface follows its command through a servo
state (:mod:`flexase.dynamics.actuators`), integrated with the aircraft over each step;
:meth:`AircraftPlant.applied_inputs` gives what the aircraft sees.

Default modal basis (``n_modes=None``): the ``plant`` basis of :mod:`flexase.modal.basis`
(a free-flying model: its 6 rigid-body modes plus the lowest symmetric elastic modes, all
elastic modes if the model has no symmetry; a clamped model: its lowest modes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from os import PathLike

import numpy as np

from flexase.aero.gust import GustShape, darpa_intensity
from flexase.aero.turbulence import turbulence_of
from flexase.dynamics.actuators import ActuatorLimits, Actuators
from flexase.dynamics.carried_step import carried_step
from flexase.dynamics.envelope import DEFAULT_ENVELOPE, Envelope, Watch, violation
from flexase.dynamics.compiled import fast_step, measurement_values
from flexase.dynamics.integrate import AEROELASTIC_ATOL, AEROELASTIC_RTOL, integrate
from flexase.errors import InputError, PlantError, TrimFailed
from flexase.params import DEFAULT_MAX_STEP_S, GUST_SHAPES, MODAL_BOUND, Gust, PlantParameters
from flexase.modal.basis import BasisError, choose_n_modes, default_n_modes, modal_basis
from flexase.dynamics.system import AeroelasticSystem
from flexase.dynamics.measurements import MeasurementSet, alpha_deg, attitude_deg, reference_position
from flexase.model import Model, flight_override, load_model, with_payload
from flexase.runtime.integrator_state import restored_cache, saved_cache
from flexase.structure import build_structure

try:  # imported eagerly: inside an FMU the bundled package may vanish once the FMU is freed
    from flexase.solvers.trim import trim as _trim
    _TRIM_IMPORT_ERROR = None
except ImportError as _exc:  # pragma: no cover - trim ships with flexase
    _trim = None
    _TRIM_IMPORT_ERROR = _exc

__all__ = [
    "AircraftPlant",
    "DEFAULT_MAX_STEP_S",
    "PlantError",
    "PlantState",
    "RIGID_BODY_OUTPUTS",
    "input_names",
]

RIGID_BODY_OUTPUTS = {
    "x_ref_m": "m", "y_ref_m": "m", "z_ref_m": "m",
    "pitch_deg": "deg", "roll_deg": "deg", "yaw_deg": "deg",
    "alpha_ref_deg": "deg",
}
"""Rigid-body outputs of the reference node and their units (besides the measurements)."""
GUST_INPUT = "gust_velocity_m_s"
POSITION_BOUND = 1e5
"""Divergence bound on nodal positions [m]."""


@dataclass
class PlantState:
    """A snapshot of a plant (:meth:`AircraftPlant.get_state`).

    Attributes
    ----------
    x : ndarray
        Full nonlinear state (copy).
    time : float
        [s].
    inputs : dict of str to float
        Input values (deg, N, m/s).
    x_ref : ndarray
        Reference state of the Psi outputs.
    diverged : bool
    message : str
    """

    x: np.ndarray
    time: float
    inputs: dict
    x_ref: np.ndarray
    diverged: bool = False
    message: str = ""
    extra: dict = field(default_factory=dict)


def input_names(model: Model) -> list[str]:
    """The plant's input names for ``model``: ``<control>_deg``, ``<engine>_N``, gust."""
    return ([f"{g.name}_deg" for g in model.control_groups]
            + [f"{g.name}_N" for g in model.engine_groups] + [GUST_INPUT])


class AircraftPlant:
    """The nonlinear aeroelastic aircraft of a model file as a stepping plant.

    Parameters
    ----------
    model : str, path-like or Model
        Model file (or a loaded model).
    airspeed_m_s : float, optional
        Flight speed [m/s], > 0 when the model has aerodynamics (default: the file's).
    air_density_kg_m3 : float, optional
        [kg/m^3], >= 0 (default: the file's).
    payload_kg : float, optional
        Payload mass [kg] in ``[0, payload.max_mass]`` (default: the file's).
    n_modes : int, optional
        Total modes, rigid-body modes included (default: :func:`default_n_modes`).
    gust : flexase.params.Gust or None
        Spatial gust shape and built-in DARPA gust (eq. 45; ``u_g_m_s = 0``, the default
        ``Gust()``: none, the cosine shape still carries the gust input); None disables
        gusts (then the gust input must stay 0).
    max_step_s : float
        Largest internal integration step [s] (> 0); each ``do_step(t, h)`` takes
        ``ceil(h / max_step_s)`` equal TR-BDF2 steps.
    modal_bound : float
        ``|q1|``, ``|q2|``, ``|qa|`` beyond this mark the run as diverged.
    envelope : flexase.dynamics.envelope.Envelope or None
        The model's range of validity (angle of attack, attitude, rates): a state
        outside it marks the run as diverged (None: no envelope).
    limits : ActuatorLimits, optional
        Actuator limits by input name (module docstring); None: none.

    The parameters are validated as :class:`flexase.params.PlantParameters`
    (:attr:`parameters`).

    Raises
    ------
    PlantError
        A parameter of the wrong type or out of range (the message names it).
    flexase.model.ModelError
        A bad model file.

    Examples
    --------
    >>> import flexase
    >>> plant = flexase.AircraftPlant("models/flying_wing.toml", n_modes=12,
    ...                               gust=flexase.Gust(u_g_m_s=0.2, t_g_s=1.0))
    >>> plant.initialize(start_at_trim=True)
    >>> plant.do_step(0.0, 0.01)
    True
    >>> "alpha_ref_deg" in plant.outputs()
    True
    """

    def __init__(self, model: str | PathLike | Model, *, airspeed_m_s: float | None = None,
                 air_density_kg_m3: float | None = None, payload_kg: float | None = None,
                 n_modes: int | None = None, gust: Gust | None = Gust(),
                 max_step_s: float = DEFAULT_MAX_STEP_S, modal_bound: float = MODAL_BOUND,
                 envelope: Envelope | None = DEFAULT_ENVELOPE, limits=None):
        if isinstance(model, Model):
            base = model
        elif isinstance(model, (str, PathLike)):
            base = load_model(model)
        else:
            raise PlantError(f"model = {model!r}: expected a model file (str or path) or a flexase Model, "
                             f"got {type(model).__name__}")
        if not (envelope is None or isinstance(envelope, Envelope)):
            raise PlantError(f"envelope = {envelope!r}: expected a flexase.dynamics.envelope.Envelope or None")
        if not (limits is None or isinstance(limits, ActuatorLimits)):
            raise PlantError(f"limits = {limits!r}: expected a flexase.dynamics.actuators.ActuatorLimits or None")
        p = self.parameters = self._validated(base, airspeed_m_s, air_density_kg_m3, payload_kg, n_modes,
                                              gust, max_step_s, modal_bound)
        """The validated parameters (:class:`flexase.params.PlantParameters`)."""
        mod = flight_override(base, airspeed=p.airspeed_m_s, air_density=p.air_density_kg_m3)
        if mod.payload is not None:
            mod = with_payload(mod, p.payload_kg)
        self.model = mod
        self.envelope = envelope
        self.structure = build_structure(mod)
        try:
            choose_n_modes(self.structure, p.n_modes, "plant")
        except BasisError as exc:
            raise PlantError(str(exc)) from None
        modes = modal_basis(self.structure, p.n_modes)
        shapes = [] if p.gust is None else [getattr(GustShape, p.gust.shape)()]
        self.system = AeroelasticSystem(self.structure, modes, gust_shapes=shapes)
        self.turbulence = turbulence_of(p.gust, p.airspeed_m_s, p.max_step_s)  # von Karman record, or None
        self.measurements = MeasurementSet(self.system)
        self._output_index = {n: i for i, n in enumerate([*self.measurements.names, *RIGID_BODY_OUTPUTS])}
        clash = set(self.measurements.names) & (set(RIGID_BODY_OUTPUTS) | {"diverged"})
        if clash:
            raise PlantError(f"measurement names {sorted(clash)} clash with the plant's own outputs")
        self.input_names = input_names(mod)
        self._input_index = {n: i for i, n in enumerate(self.input_names)}
        self.output_units = {**self.measurements.units, **RIGID_BODY_OUTPUTS}
        self._nc = len(self.system.control_names)
        self._u = np.zeros(len(self.input_names))  # deg, N, then gust m/s
        try:
            self.actuators = Actuators(limits, self.input_names[:-1])
        except InputError as exc:
            raise PlantError(f"actuator limits: {exc}") from None
        self.servo = np.zeros(self.actuators.n_states)  # deflections of the rate-limited surfaces [rad]
        self.time = 0.0
        self.x = self.system.initial_state()
        self.x_ref = self.x.copy()
        self.diverged = False
        self.message = ""
        self.trim = None
        self.initialized = False
        self._outputs_cache = None
        self._last_inputs = None  # the inputs of the last doStep
        self.statistics = dict.fromkeys(("steps", "rhs_evaluations", "jacobians", "factorisations", "solves"), 0)
        """Integrator work since construction: internal steps, right-hand sides,
        Jacobians, LU factorisations and solutions."""

    # ------------------------------------------------------------------ parameters
    @staticmethod
    def _validated(model, airspeed, air_density, payload_kg, n_modes, gust, max_step, modal_bound
                   ) -> PlantParameters:
        """The parameters with the model's defaults, checked against the model; PlantError."""
        flight = model.flight
        if not (gust is None or isinstance(gust, Gust)):
            raise PlantError(f"gust = {gust!r}: expected a flexase.params.Gust or None "
                             f"(gust shapes: {', '.join(GUST_SHAPES)})")
        if model.payload is None and payload_kg not in (None, 0, 0.0):
            raise PlantError(f"payload_kg = {payload_kg!r}: the model has no [payload]")
        payload = (0.0 if model.payload is None else model.payload.mass) if payload_kg is None else payload_kg
        p = PlantParameters(
            airspeed_m_s=flight.airspeed if airspeed is None else airspeed,
            air_density_kg_m3=flight.air_density if air_density is None else air_density,
            payload_kg=payload,
            n_modes=default_n_modes(model, "plant") if n_modes is None else n_modes,  # range: the structure's
            gust=gust, max_step_s=max_step, modal_bound=modal_bound)
        if model.payload is not None and p.payload_kg > model.payload.max_mass:
            raise PlantError(f"payload_kg = {p.payload_kg:g} out of range: must be in [0, "
                             f"{model.payload.max_mass:g}] (the model's payload.max_mass)")
        if bool(model.aero_surfaces) and p.air_density_kg_m3 > 0.0 and p.airspeed_m_s <= 0.0:
            raise PlantError("airspeed_m_s = 0 out of range: must be > 0 for a model with "
                             "aerodynamic surfaces and air_density_kg_m3 > 0")
        return p

    # ---------------------------------------------------------------------- inputs
    @property
    def inputs(self) -> dict[str, float]:
        """Current input values by name (deg, N, m/s)."""
        return {n: float(v) for n, v in zip(self.input_names, self._u)}

    def set_input(self, name: str, value: float) -> None:
        """Set one input (absolute: deg for control groups, N for engine groups, m/s for
        the gust).  A non-finite value is stored; the next :meth:`do_step` fails.

        Raises
        ------
        KeyError
            Unknown name (the message lists the inputs).
        """
        i = self._input_index.get(name)
        if i is None:
            raise KeyError(f"no plant input {name!r}; inputs: {self.input_names}")
        self._u[i] = float(value)

    def set_inputs(self, values: dict) -> None:
        """Set several inputs by name (see :meth:`set_input`)."""
        for name, value in values.items():
            self.set_input(name, value)

    def system_inputs(self) -> tuple[np.ndarray, float]:
        """(u for the system [rad, N], external gust intensity [m/s])."""
        values, nc = self._u.tolist(), self._nc  # scalar degrees to radians: math.radians is np.radians
        return np.array([*map(math.radians, values[:nc]), *values[nc:-1]], dtype=float), values[-1]

    def gust_intensity(self, t: float) -> float:
        """Total gust intensity [m/s] at time ``t`` [s] (DARPA gust or von Karman turbulence,
        plus the external input)."""
        g = self.parameters.gust
        darpa = 0.0
        if g is not None and g.u_g_m_s != 0.0:
            darpa = float(darpa_intensity(t - g.gust_start_s, g.t_g_s, g.u_g_m_s))
        if self.turbulence is not None:
            darpa += float(self.turbulence.intensity(t))
        return darpa + float(self._u[-1])

    # -------------------------------------------------------------- initialisation
    def initialize(self, start_at_trim: bool = False, *, inputs_at_trim: bool = True) -> None:
        """Set the initial state (time 0).

        ``start_at_trim``: trim the aircraft (:func:`flexase.solvers.trim.trim`), start from the
        trimmed state and, with ``inputs_at_trim``, set the control/engine inputs to the trim
        values (inputs set later override them); with ``inputs_at_trim=False`` the inputs
        stay as they are set (the trim's values are :meth:`trim_inputs`).  Otherwise: the
        undeformed state, flying forward at the airspeed for a free-flying model, with the
        inputs as they are set.  The initial state is the reference of the Psi outputs.

        Raises
        ------
        PlantError
            If the trim is asked for a clamped model or cannot be set up.
        TrimFailed
            If the trim does not converge.
        """
        self.trim = None
        self._jacobian_cache = {}  # Jacobian and LU carried from one doStep to the next
        if start_at_trim:
            if not self.structure.fe.free:
                raise PlantError("start_at_trim: trim needs a free-flying model; "
                                 f"{self.model.name} is clamped")
            if _trim is None:
                raise PlantError(f"start_at_trim: flexase.solvers.trim is not available "
                                 f"({_TRIM_IMPORT_ERROR})")
            try:
                result = _trim(self.system)
            except InputError as exc:
                raise PlantError(f"start_at_trim: {exc}") from None
            if not result.converged:
                raise TrimFailed(f"start_at_trim: {result.message}")
            x0 = np.array(result.state, float)
            u = np.array(result.inputs, float)
            command = u.copy()  # rad, N: the surfaces and engines of the trimmed state
            if self.actuators.violations(command):
                raise PlantError(f"start_at_trim: the trim needs {'; '.join(self.actuators.violations(command))}, "
                                 "beyond the actuator limits")
            self.trim = result
            if inputs_at_trim:
                self._u[:self._nc] = np.degrees(u[:self._nc])
                self._u[self._nc:-1] = u[self._nc:]
        else:
            x0 = self.system.initial_state()
            command, _ = self.system_inputs()
        self.servo = self.actuators.initial_state(command)
        self.x = x0
        self.x_ref = x0.copy()
        self.time = 0.0
        self.diverged = False
        self.message = ""
        self.initialized = True
        self._outputs_cache = None

    def trim_inputs(self) -> dict[str, float]:
        """The control and engine inputs of the trim by input name (deg, N; the gust input
        is not among them: its trim value is 0), or the current inputs without a trim."""
        if self.trim is None:
            return {n: v for n, v in self.inputs.items() if n != GUST_INPUT}
        u = np.array(self.trim.inputs, float)
        u[:self._nc] = np.degrees(u[:self._nc])
        return {n: float(v) for n, v in zip(self.input_names[:-1], u)}

    def trim_values(self) -> dict[str, float]:
        """``alpha_deg``, ``thrust_per_engine_N``, ``flap_deg`` of the trim, or of the
        initial state and current inputs without trim (alpha at the reference node,
        inputs of the ``thrust_symmetric``/``flap_symmetric`` groups, else the first
        engine/control group, 0 without one)."""
        if self.trim is not None:
            return {"alpha_deg": float(self.trim.alpha_deg),
                    "thrust_per_engine_N": float(self.trim.thrust_per_engine_N),
                    "flap_deg": float(self.trim.flap_deg)}
        inputs = self.inputs
        controls = [f"{n}_deg" for n in self.system.control_names]
        engines = [f"{n}_N" for n in self.system.engine_names]
        flap = "flap_symmetric_deg" if "flap_symmetric_deg" in controls else (controls or [None])[0]
        thrust = "thrust_symmetric_N" if "thrust_symmetric_N" in engines else (engines or [None])[0]
        return {"alpha_deg": alpha_deg(self.system, self.x_ref),
                "thrust_per_engine_N": inputs[thrust] if thrust else 0.0,
                "flap_deg": inputs[flap] if flap else 0.0}

    # -------------------------------------------------------------------- stepping
    def do_step(self, t: float, h: float) -> bool:
        """Integrate eq. 34 over [t, t + h] with the inputs held.

        Returns
        -------
        bool
            True on success.  False (state kept at the last good step, ``diverged``
            set, reason in :attr:`message`) on non-finite inputs, a bad step size, an
            integration failure, a state beyond the divergence bounds or outside the
            model's range of validity (:attr:`envelope`; the state and time are then those
            of the first internal step outside it).  A diverged
            plant refuses further steps (False) until :meth:`initialize` or
            :meth:`set_state`.
        """
        if not self.initialized:
            self.initialize(False)
        if self.diverged:
            return False  # the reason of the divergence stays in self.message
        values = self._u.tolist()
        if not all(map(math.isfinite, values)):
            bad = [f"{n} = {v!r}" for n, v in zip(self.input_names, values) if not math.isfinite(v)]
            return self._fail(f"doStep at t = {t:g} s: non-finite input(s) {', '.join(bad)}")
        if not (math.isfinite(h) and h > 0.0 and math.isfinite(t)):
            return self._fail(f"doStep at t = {t!r} s: step size {h!r} must be positive and finite")
        if self.system.gust_shapes == () and self._u[-1] != 0.0:
            return self._fail(f"doStep at t = {t:g} s: {GUST_INPUT} = {self._u[-1]:g} but the "
                              "plant has no gust shape")
        command, _ = self.system_inputs()
        act = self.actuators
        u = act.clipped(command)
        n_gust = len(self.system.gust_shapes)
        system = self.system

        nu = system.n_inputs
        memo = {}  # time -> [u, w(time)] (read only): each stage time is asked several times

        def packed(time):
            if time not in memo:
                memo[time] = np.concatenate([u, [self.gust_intensity(time)] if n_gust else []])
            return memo[time]

        def gust(time):  # intensities (n_gust,) [m/s]
            return packed(time)[nu:]

        lay = system.layout
        n = lay.size
        if act.n_states:  # the servo states of the rate-limited surfaces ride along
            def rhs(time, s, uw):
                return np.concatenate([system.rhs(s[:n], act.applied(s[n:], command), uw[nu:]),
                                       act.state_rate(s[n:], command)])

            def jac(time, s, uw):
                jx, ju, _ = system.jacobian(s[:n], act.applied(s[n:], command), uw[nu:])
                d_state = act.derivatives(s[n:], command)[1]
                return np.block([[jx, ju[:, act.rated]], [np.zeros((act.n_states, n)), np.diag(d_state)]])
        else:
            def rhs(time, x, uw):
                return system.rhs(x, uw[:nu], uw[nu:])

            def jac(time, x, uw):
                return system.jacobian(x, uw[:nu], uw[nu:])[0]
        # the compiled TR-BDF2 step (numba) for the steps without servo states; inputs held since
        # the last doStep are bet to stay: then the rate at the end is left for the next doStep
        held = values == self._last_inputs  # lists of floats: equal values (NaN is not: refused above)
        self._last_inputs = values
        g = self.parameters.gust
        steady = not n_gust or ((g is None or g.u_g_m_s == 0.0) and self.turbulence is None)  # w(t) constant
        calm = steady and (not n_gust or self._u[-1] == 0.0)  # and zero: the compiled step needs no w(t)
        fast = None if act.n_states else fast_step(system, u, gust=None if calm else gust, rate_at_end=held)

        if getattr(self, "_bound", None) is None or self._bound.size != n + act.n_states:
            bound = np.full(n + act.n_states, np.inf)
            bound[:lay.qa.stop] = self.parameters.modal_bound
            bound[lay.quat] = 10.0
            bound[lay.pos] = POSITION_BOUND
            self._bound = bound
        bound = self._bound
        n_sub = max(1, int(math.ceil(h / self.parameters.max_step_s - 1e-9)))
        self._continue_run(t)
        if fast is not None and n_sub == 1:  # the common doStep: one compiled step continuing the last
            envelope = self.envelope

            def outside(time, s):  # Watch's check of the state at the step's end
                return (envelope is not None
                        and violation(system, s, np.asarray(gust(time), float), envelope) is not None)

            x1 = carried_step(t, t + h, self.x, packed, self._jacobian_cache, fast, bound, outside,
                              self.statistics, rtol=AEROELASTIC_RTOL, atol=AEROELASTIC_ATOL, inputs_held=steady)
            if x1 is not None:
                self._outputs_cache = None
                self.x, self.time = x1, t + h
                return True
        watch = Watch(system, self.envelope, gust=gust, check_start=False)
        res = watch.finish(integrate(rhs, jac, (t, t + h), np.concatenate([self.x, self.servo]), h / n_sub,
                                     inputs=packed, x_bound=bound, save_every=n_sub,
                                     jacobian_cache=self._jacobian_cache, condense=lay.qa, on_step=watch,
                                     fast_step=fast, rtol=AEROELASTIC_RTOL, atol=AEROELASTIC_ATOL,
                                     rate_at_end=held))
        stats = self.statistics
        for key, value in (("steps", res.n_steps), ("rhs_evaluations", res.n_rhs_evals),
                           ("jacobians", res.n_jacobian_evals), ("factorisations", res.n_factorisations),
                           ("solves", res.n_solves)):
            stats[key] += value
        self._outputs_cache = None
        last = np.array(res.x[-1], float)
        if not res.success:
            if np.all(np.isfinite(last)):
                self.x, self.servo = last[:n], last[n:]
            self.time = float(res.t[-1])
            return self._fail(res.status)
        self.x, self.servo = last[:n], last[n:]
        self.time = t + h
        return True

    def _continue_run(self, t: float) -> None:
        """Keep the integrator's Newton rate estimate and Jacobian-refresh flag of the last
        step for a step from ``t`` that continues it (``t`` the plant's time: no jump, no
        state set in between; :meth:`initialize` and :meth:`set_state` set them anew), else
        drop them.  Inputs set in between do not drop them: held inputs change from step to
        step the way a closed loop's commands do within one run, which carries them too."""
        if not abs(t - self.time) <= 1e-9 * max(1.0, abs(t)):
            self._jacobian_cache.pop("eta", None)
            self._jacobian_cache.pop("stale", None)

    def applied_inputs(self) -> dict[str, float]:
        """The control and engine inputs the aircraft sees now, after the actuator limits
        (deg, N): the clipped commands, the servo deflections of the rate-limited surfaces."""
        command, _ = self.system_inputs()
        applied = self.actuators.applied(self.servo, command)
        applied[:self._nc] = np.degrees(applied[:self._nc])
        return {n: float(v) for n, v in zip(self.input_names[:-1], applied)}

    def _fail(self, message: str) -> bool:
        self.diverged = True
        self.message = message
        self._outputs_cache = None
        return False

    # --------------------------------------------------------------------- outputs
    @property
    def output_names(self) -> list[str]:
        """Real output names: measurements, then :data:`RIGID_BODY_OUTPUTS`."""
        return list(self._output_index)

    def outputs(self) -> dict:
        """Outputs of the current state (see the module docstring), plus ``diverged``."""
        return dict(zip(self.output_names, self.output_values()), diverged=bool(self.diverged))

    def output_values(self) -> list[float]:
        """The values of :attr:`output_names` at the current state, in that order (kept
        until the state changes: read only)."""
        if self._outputs_cache is None:
            values = measurement_values(self.measurements, self.x, self.x_ref)  # compiled, or None
            out = (list(self.measurements.evaluate(self.x, self.x_ref).values()) if values is None
                   else values.tolist())
            out += reference_position(self.system, self.x).tolist()
            out += attitude_deg(self.system, self.x)
            out.append(alpha_deg(self.system, self.x))
            self._outputs_cache = out
        return self._outputs_cache

    def output(self, name: str) -> float:
        """One value of :meth:`outputs` (``diverged`` a bool), without building the dict
        (an FMU host reads the outputs one by one)."""
        if name == "diverged":
            return bool(self.diverged)
        return self.output_values()[self._output_index[name]]

    # ----------------------------------------------------------------------- state
    def get_state(self) -> PlantState:
        """A copy of the plant's state (state vector, time, inputs, flags)."""
        return PlantState(x=self.x.copy(), time=float(self.time), inputs=self.inputs,
                          x_ref=self.x_ref.copy(), diverged=bool(self.diverged),
                          message=self.message,
                          extra={"initialized": self.initialized, "trim": self.trim,
                                 "servo": self.servo.copy(), **saved_cache(self._jacobian_cache)})

    def set_state(self, state: PlantState) -> None:
        """Restore a state from :meth:`get_state` (of a plant with the same parameters).

        Raises
        ------
        PlantError
            If the state vector has the wrong size.
        """
        x = np.asarray(state.x, float)
        if x.shape != self.x.shape:
            raise PlantError(f"state vector has {x.size} entries, this plant has {self.x.size}")
        self.x = x.copy()
        self._jacobian_cache = restored_cache(state.extra, self.system.layout.qa)
        self.x_ref = np.asarray(state.x_ref, float).copy()
        self.time = float(state.time)
        self.set_inputs(state.inputs)
        self.diverged = bool(state.diverged)
        self.message = str(state.message)
        self.initialized = bool(state.extra.get("initialized", True))
        self.trim = state.extra.get("trim", self.trim)
        servo = state.extra.get("servo")
        self.servo = self.actuators.initial_state(self.system_inputs()[0]) if servo is None \
            else np.asarray(servo, float).copy()
        if self.servo.shape != (self.actuators.n_states,):
            raise PlantError(f"servo state has {self.servo.size} entries, this plant has "
                             f"{self.actuators.n_states} rate-limited surfaces")
        self._outputs_cache = None
