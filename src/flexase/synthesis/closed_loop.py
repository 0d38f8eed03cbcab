"""Closed-loop nonlinear simulation in one process (paper Sec. IV.D).

The nonlinear aeroelastic system and a linear controller (the controller
file of the controller FMU) integrated together:

    x' = f(x, u, w),   z' = A_K z + B_K (y(x) - y0),   u = u0 + C_K z + D_K (y(x) - y0)

with y(x) the nonlinear measurements (:mod:`flexase.dynamics.measurements`, rotations
from the trim) and the controller's commands converted from degrees to
radians.  The same loop as the co-simulation of the two FMUs, without the
communication step: the co-simulation converges to it as the step shrinks.

With actuator limits (:class:`flexase.dynamics.actuators.ActuatorLimits`) the plant
sees the commands clipped to the deflection limits and thrust ranges, and the
rate-limited surfaces through their servo states a (appended to the state):
``a' = clip(omega_a (clip(u) - a), -rate, rate)``, as in the plant FMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from flexase.dynamics.actuators import Actuators
from flexase.dynamics.envelope import DEFAULT_ENVELOPE, Envelope, Watch
from flexase.dynamics.integrate import AEROELASTIC_ATOL, AEROELASTIC_RTOL, IntegrationResult, integrate
from flexase.dynamics.measurements import MeasurementSet
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError


@dataclass(frozen=True)
class ClosedLoopResult:
    """``integration`` holds the augmented states [x, z, a] (a: actuator states, if
    any); ``outputs`` (m, ny) the measurements, ``commands`` (m, nu) the controller
    outputs (deg, N), with their names; ``plant_inputs`` (m, n_inputs) the inputs the
    plant sees, after the actuator limits [rad, N], and ``gusts`` (m, n_gust) the gust
    intensities [m/s]."""

    integration: IntegrationResult
    outputs: np.ndarray
    commands: np.ndarray
    output_names: list
    command_names: list
    plant_inputs: np.ndarray
    gusts: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.integration.t


class ClosedLoop:
    """The plant ``system`` trimmed at ``x_trim`` with a controller from a
    controller file (:func:`flexase.fmi.controller_file.load_controller`).

    ``u_trim`` (n_inputs,) are the plant inputs at the trim [rad, N]: the
    inputs the controller does not command stay there.  With
    ``align_operating_point`` (the co-simulation's ``start_at_trim``
    handshake) the controller's measurement operating point y0 is replaced by
    the measurements at ``x_trim``, so the loop starts with zero deviation even
    if the controller was designed on another model; its commands u0 are kept,
    as in the co-simulation (:attr:`command_mismatch` is the step they make at
    t = 0 against ``u_trim``).  ``limits``: actuator limits (None: none); the
    servo states start at rest at the trim deflections.

    Raises
    ------
    InputError
        Controller signals that are not the plant's, bad actuator limits, or a trim
        outside them.
    """

    def __init__(self, system: AeroelasticSystem, x_trim: np.ndarray, u_trim: np.ndarray, controller,
                 align_operating_point: bool = True, limits=None):
        import dataclasses

        self.system = system
        self.x_trim = np.asarray(x_trim, float)
        self.u_trim = np.asarray(u_trim, float)
        self.measurements = MeasurementSet(system)
        self.controller = controller
        names = list(self.measurements.names)
        missing = [n for n in controller.input_names if n not in names]
        if missing:
            raise InputError(f"controller inputs {missing} are not measurements of the model ({names})")
        self._rows = [names.index(n) for n in controller.input_names]
        nc = len(system.control_names)
        expected = [f"{n}_deg" for n in system.control_names] + [f"{n}_N" for n in system.engine_names]
        index = {n: i for i, n in enumerate(expected)}
        unknown = [n for n in controller.output_names if n not in index]
        if unknown:
            raise InputError(f"controller outputs {unknown} are not plant inputs ({expected})")
        # u_plant (rad, N) = u0 + map @ command (deg, N)
        self._map = np.zeros((system.n_inputs, len(controller.output_names)))
        for j, name in enumerate(controller.output_names):
            i = index[name]
            self._map[i, j] = np.radians(1.0) if i < nc else 1.0
        self.n_plant = system.layout.size
        self.n_ctrl = controller.A.shape[0]
        u_trim = self.u_trim
        if u_trim.shape != (system.n_inputs,):
            raise InputError(f"u_trim has shape {u_trim.shape}, expected ({system.n_inputs},)")
        commanded = np.any(self._map != 0.0, axis=1)
        self._held = np.where(commanded, 0.0, u_trim)  # inputs the controller leaves alone
        self.command_mismatch = self._map @ controller.u0 - np.where(commanded, u_trim, 0.0)
        if align_operating_point:
            self.controller = dataclasses.replace(controller, y0=self.measure(self.x_trim))
        try:
            self.actuators = Actuators(limits, expected)
        except InputError as exc:
            raise InputError(f"actuator limits: {exc}") from None
        outside = self.actuators.violations(self.u_trim)
        if outside:
            raise InputError(f"actuator limits: the trim needs {'; '.join(outside)}")
        self.n_act = self.actuators.n_states

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Controller inputs y(x) (ny,) in the controller's order."""
        values = self.measurements.evaluate(x, self.x_trim)
        names = self.measurements.names
        return np.array([values[names[i]] for i in self._rows])

    def commands(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Absolute controller outputs (deg, N)."""
        k = self.controller
        return k.u0 + k.C @ z + k.D @ (self.measure(x) - k.y0)

    def _split(self, state):
        n, m = self.n_plant, self.n_plant + self.n_ctrl
        return state[:n], state[n:m], state[m:]

    def rhs(self, state, w):
        x, z, a = self._split(state)
        k = self.controller
        dy = self.measure(x) - k.y0
        command = self._held + self._map @ (k.u0 + k.C @ z + k.D @ dy)
        u = self.actuators.applied(a, command)
        return np.concatenate([self.system.rhs(x, u, w), k.A @ z + k.B @ dy,
                               self.actuators.state_rate(a, command)])

    def jacobian(self, state, w):
        x, z, a = self._split(state)
        k = self.controller
        act = self.actuators
        dy = self.measure(x) - k.y0
        command = self._held + self._map @ (k.u0 + k.C @ z + k.D @ dy)
        jx, ju, _ = self.system.jacobian(x, act.applied(a, command), w)
        m = self._measurement_jacobian(x)
        d_applied, d_rate_state, d_rate_command = act.derivatives(a, command)
        dc_dx, dc_dz = self._map @ k.D @ m, self._map @ k.C  # d command / d (x, z)
        ju_c = ju * d_applied  # through the clipped commands
        ju_a = ju[:, act.rated]  # through the servo states
        top = np.hstack([jx + ju_c @ dc_dx, ju_c @ dc_dz, ju_a])
        middle = np.hstack([k.B @ m, k.A, np.zeros((self.n_ctrl, self.n_act))])
        rated = act.rated
        bottom = np.hstack([d_rate_command[:, None] * dc_dx[rated], d_rate_command[:, None] * dc_dz[rated],
                            np.diag(d_rate_state)])
        return np.vstack([top, middle, bottom])

    def _measurement_jacobian(self, x, h=1e-7):
        """d y / d x (ny, n_plant) by forward differences over the states the measurements
        read (q1, q2, attitude and position: not the lag states, whose columns are zero)."""
        base = self.measure(x)
        out = np.zeros((len(base), len(x)))
        lay = self.system.layout
        for i in (*range(lay.qa.start), *range(lay.qa.stop, len(x))):
            step = h * max(1.0, abs(x[i]))
            xp = x.copy()
            xp[i] += step
            out[:, i] = (self.measure(xp) - base) / step
        return out

    def fast_step(self, gust: Callable[[float], np.ndarray] | None = None):
        """The compiled TR-BDF2 step of this loop (:func:`flexase.dynamics.compiled.fast_step`
        with the controller in the kernel) for the gust intensities ``gust(t)`` (n_gust,)
        [m/s], or None: no numba, rate-limited surfaces (servo states), or a measurement the
        kernel does not evaluate (:meth:`MeasurementSet.linear_form`)."""
        from flexase.dynamics.compiled import fast_step, loop_arguments

        form = self.measurements.linear_form(self.x_trim)
        if self.n_act or form is None or not self.system.compiled:
            return None
        rows_q1, offsets, rows_q2, psi_comp, psi_ref = form
        rows = self._rows
        k = self.controller
        act = self.actuators
        bounds = [np.broadcast_to(b, self._held.shape) for b in (act.lower, act.upper)]
        loop = loop_arguments(self.system.kernel_arrays, rows_q1[rows], offsets[rows], rows_q2[rows],
                              psi_comp[rows], psi_ref, k.y0, k.A, k.B, k.C, k.D, k.u0, self._held, self._map, *bounds)
        return fast_step(self.system, self.system.kernel_arrays.no_inputs, gust=gust, loop=loop, rate_at_end=True)

    def linearised(self, states: list[str] = ()):
        """The loop linearised about the trim, as a ``control.StateSpace``.

        States [dx (linear plant states [q1, q2, qa, Psi]), z, a (servo states of
        the rate-limited surfaces)], inputs the gust intensities (n_gust,) [m/s],
        outputs the controller's measurement deviations y - y0 (SI, angles in rad),
        its command deviations (deg, N), named after the controller's signals, and
        the deviations of the plant states named in ``states`` (e.g. ``"q1_2"``,
        ``"q2_7"``).  Actuator limits are inactive in the linear loop (it stays at the
        trim); a rate-limited surface is its servo's first-order lag.
        """
        import control

        from flexase.solvers.linear import linearise
        from flexase.dynamics.measurements import output_matrix

        k = self.controller
        held_u = self._held + self._map @ k.u0
        linear = linearise(self.system, self.x_trim, held_u, rotations=True)
        c_all, names = output_matrix(self.system, linear)
        c = c_all[self._rows]
        free = np.ones(self.system.n_inputs)
        rated = self.actuators.rated
        free[rated] = 0.0
        b_u = (linear.b_u * free) @ self._map  # per unit command (deg, N), surfaces without a servo
        b_a = linear.b_u[:, rated]  # per rad of servo deflection
        omega = self.actuators.bandwidth
        na = self.n_act
        map_a = self._map[rated]
        a = np.block([[linear.a + b_u @ k.D @ c, b_u @ k.C, b_a],
                      [k.B @ c, k.A, np.zeros((self.n_ctrl, na))],
                      [omega * map_a @ k.D @ c, omega * map_a @ k.C, -omega * np.eye(na)]])
        b = np.vstack([linear.b_w, np.zeros((self.n_ctrl + na, linear.b_w.shape[1]))])
        unknown = [n for n in states if n not in linear.state_names]
        if unknown:
            raise InputError(f"states {unknown} are not linear states of the plant")
        picks = np.zeros((len(states), len(a)))
        for i, name in enumerate(states):
            picks[i, linear.state_names.index(name)] = 1.0
        outputs = np.vstack([np.hstack([c, np.zeros((len(c), self.n_ctrl + na))]),
                             np.hstack([k.D @ c, k.C, np.zeros((len(k.C), na))]), picks])
        gusts = [f"gust_{i + 1}" for i in range(b.shape[1])]
        return control.ss(a, b, outputs, np.zeros((outputs.shape[0], b.shape[1])), inputs=gusts,
                          outputs=list(k.input_names) + list(k.output_names) + list(states))

    def simulate(self, t_end: float, step: float, gust: Callable[[float], np.ndarray] | None = None,
                 modal_bound: float = 1e6,
                 stop: Callable[[float, np.ndarray], bool] | None = None,
                 envelope: Envelope | None = DEFAULT_ENVELOPE,
                 interrupted: Callable[[], bool] | None = None) -> ClosedLoopResult:
        """Integrate from the trim (controller at rest) over [0, t_end] s.

        ``gust(t)`` gives the gust intensities (n_gust,) [m/s]; a modal
        amplitude beyond ``modal_bound`` or a state outside ``envelope`` (the model's
        range of validity, :mod:`flexase.dynamics.envelope`; None: none) ends the run as
        diverged; ``stop(t, x)`` (plant state x) returning True ends it early (status
        ``stopped by on_step at t = ...``), ``interrupted()`` returning True with status
        ``interrupted at t = ...``, keeping every step computed.
        """
        ng = len(self.system.gust_shapes)

        def inputs(t):
            return np.zeros(ng) if gust is None else np.asarray(gust(t), float)

        lay = self.system.layout
        bound = np.full(self.n_plant + self.n_ctrl + self.n_act, np.inf)
        bound[:lay.qa.stop] = modal_bound
        state0 = np.concatenate([self.x_trim, np.zeros(self.n_ctrl), self.actuators.initial_state(self.u_trim)])
        watch = Watch(self.system, envelope, gust=inputs, interrupted=interrupted, stop=stop)
        result = watch.finish(integrate(lambda t, s, w: self.rhs(s, w), lambda t, s, w: self.jacobian(s, w),
                                        (0.0, float(t_end)), state0, step, inputs=inputs, x_bound=bound,
                                        on_step=watch, condense=lay.qa, fast_step=self.fast_step(inputs),
                                        rtol=AEROELASTIC_RTOL, atol=AEROELASTIC_ATOL))
        parts = [self._split(s) for s in result.x]
        outputs = np.array([self.measure(x) for x, _, _ in parts])
        k = self.controller  # the commands of the measurements just evaluated (as self.commands)
        commands = np.array([k.u0 + k.C @ z + k.D @ (y - k.y0) for (_, z, _), y in zip(parts, outputs)])
        plant_inputs = np.array([self.actuators.applied(a, self._held + self._map @ c)
                                 for (_, _, a), c in zip(parts, commands)])
        gusts = np.array([inputs(t) for t in result.t]).reshape(len(result.t), ng)
        return ClosedLoopResult(result, outputs, commands, list(self.controller.input_names),
                                list(self.controller.output_names), plant_inputs, gusts)


def darpa_closed_loop(structure, controller, n_modes: int, limits=None) -> ClosedLoop:
    """The trimmed free-flying aircraft of ``structure`` (``n_modes`` modes,
    :func:`flexase.solvers.trim.trimmed_aircraft`) with the DARPA spanwise gust shape
    (eq. 45), closed by ``controller`` (a loaded controller file), with actuator
    ``limits`` (None: none).

    Raises
    ------
    flexase.solvers.trim.TrimFailed
        If the trim does not converge.
    """
    from flexase.aero.gust import GustShape
    from flexase.solvers.trim import trimmed_aircraft

    system, result = trimmed_aircraft(structure, n_modes, [GustShape.cosine()])
    return ClosedLoop(system, result.state, result.inputs, controller, limits=limits)
