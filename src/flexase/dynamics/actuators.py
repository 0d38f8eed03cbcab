"""Actuator limits of the plant's inputs: deflection and rate limits of the control groups,
a thrust range of the engine groups.  Off unless given (the paper has none).

Model.  A position limit clips the commanded deflection to ``[-limit, +limit]`` (absolute,
about zero deflection) and a thrust range clips the commanded thrust to ``[min, max]``;
neither has dynamics.  A rate-limited surface is a servo with a state, its deflection
delta, following the clipped command c at a bounded rate::

    d delta / dt = clip(omega_a (clip(c, -limit, limit) - delta), -rate, +rate)

with bandwidth ``omega_a`` (:attr:`ActuatorLimits.bandwidth_rad_s`, default 50 rad/s, above
anything the controller asks for).  A large step of the command thus gives the analytic
answer of a rate limiter, a ramp at the rate limit, until the deflection is within
``rate / omega_a`` of its target, then an exponential approach with time constant
``1 / omega_a``; a slow command is followed with a lag of ``1 / omega_a``.  The state makes
the rate limit exact under any integrator (the right-hand side is Lipschitz), in the
in-process closed loop (:class:`flexase.synthesis.closed_loop.ClosedLoop`) and in the
plant (:class:`flexase.runtime.plant.AircraftPlant`, which holds the command over a
communication step) alike, so the co-simulation converges to the in-process loop.

Inputs are named as the plant's: ``<control group>_deg`` and ``<engine group>_N``; the
vectors below are the system's inputs in SI (rad, N), in the system's order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexase.errors import InputError

__all__ = ["DEFAULT_BANDWIDTH_RAD_S", "ActuatorLimits", "Actuators"]

DEFAULT_BANDWIDTH_RAD_S = 50.0
"""Servo bandwidth of a rate-limited control surface [rad/s]."""


@dataclass(frozen=True)
class ActuatorLimits:
    """Limits by plant input name.

    Attributes
    ----------
    deflection_deg : dict of str to float
        ``{"<control group>_deg": limit}``: |deflection| <= limit [deg], > 0.
    rate_deg_s : dict of str to float
        ``{"<control group>_deg": limit}``: |deflection rate| <= limit [deg/s], > 0.
    thrust_N : dict of str to (float, float)
        ``{"<engine group>_N": (min, max)}``: min <= thrust input <= max [N], min < max.
    bandwidth_rad_s : float
        Servo bandwidth of the rate-limited surfaces [rad/s], > 0.
    """

    deflection_deg: dict = field(default_factory=dict)
    rate_deg_s: dict = field(default_factory=dict)
    thrust_N: dict = field(default_factory=dict)
    bandwidth_rad_s: float = DEFAULT_BANDWIDTH_RAD_S

    @property
    def active(self) -> bool:
        return bool(self.deflection_deg or self.rate_deg_s or self.thrust_N)

    @classmethod
    def uniform(cls, control_names, *, deflection_deg: float | None = None, rate_deg_s: float | None = None,
                bandwidth_rad_s: float = DEFAULT_BANDWIDTH_RAD_S) -> "ActuatorLimits":
        """The same deflection and rate limits on every control group of ``control_names``
        (group names, without ``_deg``); None leaves that limit off."""
        names = [f"{n}_deg" for n in control_names]
        return cls({n: deflection_deg for n in names} if deflection_deg is not None else {},
                   {n: rate_deg_s for n in names} if rate_deg_s is not None else {}, {}, bandwidth_rad_s)


def _positive(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} = {value!r} is not a number") from None
    if not (math.isfinite(v) and v > 0.0):
        raise InputError(f"{what} = {v!r}: must be positive and finite")
    return v


class Actuators:
    """:class:`ActuatorLimits` applied to a system's inputs.

    Parameters
    ----------
    limits : ActuatorLimits or None
    input_names : list of str
        The system's inputs, ``<control group>_deg`` then ``<engine group>_N``, in order.

    Raises
    ------
    flexase.errors.InputError
        A limit on an input the system does not have (a thrust range on a control group,
        a deflection limit on an engine group), or a value that is not positive and
        finite, or a thrust range with min >= max (the message names it).
    """

    def __init__(self, limits: ActuatorLimits | None, input_names):
        limits = ActuatorLimits() if limits is None else limits
        names = list(input_names)
        n = len(names)
        self.lower = np.full(n, -np.inf)
        self.upper = np.full(n, np.inf)
        rate = np.full(n, np.inf)
        controls = [i for i, s in enumerate(names) if s.endswith("_deg")]
        engines = [i for i, s in enumerate(names) if s.endswith("_N")]
        for kind, table, allowed in (("deflection limit", limits.deflection_deg, controls),
                                     ("rate limit", limits.rate_deg_s, controls),
                                     ("thrust range", limits.thrust_N, engines)):
            for name in table:
                if name not in names or names.index(name) not in allowed:
                    listed = ", ".join(names[i] for i in allowed) or "none"
                    raise InputError(f"{kind} on '{name}': not a plant input of that kind (inputs: {listed})")
        for name, value in limits.deflection_deg.items():
            i = names.index(name)
            self.upper[i] = np.radians(_positive(value, f"deflection limit of {name} [deg]"))
            self.lower[i] = -self.upper[i]
        for name, value in limits.rate_deg_s.items():
            rate[names.index(name)] = np.radians(_positive(value, f"rate limit of {name} [deg/s]"))
        for name, bounds in limits.thrust_N.items():
            i = names.index(name)
            try:
                lo, hi = (float(b) for b in bounds)
            except (TypeError, ValueError):
                raise InputError(f"thrust range of {name} = {bounds!r}: expected (min, max) in N") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputError(f"thrust range of {name} = ({lo!r}, {hi!r}) N: needs finite min < max")
            self.lower[i], self.upper[i] = lo, hi
        self.limits = limits
        self.names = names
        self._bounded = bool(np.isfinite(self.lower).any() or np.isfinite(self.upper).any())
        self.rated = np.flatnonzero(np.isfinite(rate))
        """Indices of the rate-limited inputs: those with an actuator state."""
        self.rate = rate[self.rated]
        self.bandwidth = _positive(limits.bandwidth_rad_s, "actuator bandwidth [rad/s]") if len(self.rated) \
            else limits.bandwidth_rad_s

    @property
    def n_states(self) -> int:
        return len(self.rated)

    @property
    def active(self) -> bool:
        return bool(np.isfinite(self.lower).any() or np.isfinite(self.upper).any() or self.n_states)

    def clipped(self, command: np.ndarray) -> np.ndarray:
        """``command`` (n_inputs,) [rad, N] within the position limits and thrust ranges."""
        return np.clip(command, self.lower, self.upper) if self._bounded else np.array(command, float)

    def initial_state(self, command: np.ndarray) -> np.ndarray:
        """Actuator states at rest at ``command``: its clipped rate-limited entries."""
        return self.clipped(command)[self.rated]

    def applied(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The inputs the plant sees: the clipped command, the actuator states on the
        rate-limited entries."""
        u = self.clipped(command)
        u[self.rated] = state
        return u

    def state_rate(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """d(state)/dt (n_states,) [rad/s]."""
        target = self.clipped(command)[self.rated]
        return np.clip(self.bandwidth * (target - state), -self.rate, self.rate)

    def derivatives(self, state: np.ndarray, command: np.ndarray):
        """Jacobians of the servo equations: (d applied / d command (n_inputs,) diagonal,
        d state_rate / d state (n_states,) diagonal, d state_rate / d command (n_states,)
        diagonal on the rate-limited entries).  Zero where a limit is active."""
        inside = ((command > self.lower) & (command < self.upper)).astype(float)
        d_applied = inside.copy()
        d_applied[self.rated] = 0.0
        target = self.clipped(command)[self.rated]
        free = (np.abs(self.bandwidth * (target - state)) < self.rate).astype(float)
        return d_applied, -self.bandwidth * free, self.bandwidth * free * inside[self.rated]

    def violations(self, command: np.ndarray) -> list[str]:
        """Texts naming the entries of ``command`` outside their limits (deg, N)."""
        out = []
        for i in np.flatnonzero((command < self.lower) | (command > self.upper)):
            deg = self.names[i].endswith("_deg")
            f = np.degrees(1.0) if deg else 1.0
            unit = "deg" if deg else "N"
            out.append(f"{self.names[i]} = {command[i] * f:.4g} {unit} outside [{self.lower[i] * f:.4g}, "
                       f"{self.upper[i] * f:.4g}] {unit}")
        return out
