"""The model's range of validity, and the integrator hook that ends a run outside it.

The equations are valid only where their physical assumptions hold; outside, a run goes
on producing numbers that mean nothing (a 50 m/s gust on the flying wing: pitch 90 deg,
angle of attack 27 deg, every status OK).  :class:`Envelope` states the range, each limit a
parameter with a default argued from the model:

* **angle of attack** of every strip (its velocity relative to the air in the strip axes,
  gusts included): |alpha| <= ``max_alpha_deg`` = 15 deg.  The strip lift is linear in
  alpha, without stall (eq. 12-16); aerofoils leave the linear range and stall at 12-16 deg.
* **attitude** of the reference node (pitch, roll from its undeformed frame, as the
  plant's outputs): within ``max_pitch_deg`` = ``max_roll_deg`` = 60 deg.  The trim, the
  linear models and the controllers are about level flight, and the pitch/roll/yaw
  outputs are singular at 90 deg of pitch.
* **rates**: the velocity the rotation of the reference node induces at any strip,
  |omega x r|, at most ``max_rotation_speed`` = 1 times the reference airspeed.  Beyond it
  the far strips meet the air from the side or from behind (a roll or yaw rate of V / r:
  19 deg/s for the flying wing's 36 m half span), not as the freestream along the chord
  that strip theory assumes.

Attitude and rates apply to free-flying models only (a clamped model's reference node is its
clamp); angle of attack and rates need aerodynamics.  A run that leaves the
envelope ends with ``"diverged at t = ... s: outside the model's range of validity: <what>"``
(:class:`Watch`), every step before it kept; the plant sets ``diverged``.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Callable

import numpy as np

from flexase.dynamics import compiled
from flexase.dynamics.measurements import attitude_deg
from flexase.errors import InputError

__all__ = ["DEFAULT_ENVELOPE", "Envelope", "OUTSIDE", "Watch", "violation"]

OUTSIDE = "outside the model's range of validity"
"""The words of the status of a run that left the envelope."""


@dataclass(frozen=True)
class Envelope:
    """The range of validity (see the module docstring for the physical argument of each limit).

    Attributes
    ----------
    max_alpha_deg : float
        Largest |angle of attack| of any strip [deg].
    max_pitch_deg, max_roll_deg : float
        Largest |pitch|, |roll| of the reference node [deg] (free-flying models).
    max_rotation_speed : float
        Largest velocity the angular velocity of the reference node induces at a strip
        (relative to the reference node), as a fraction of the reference airspeed
        (free-flying models with aerodynamics).
    """

    max_alpha_deg: float = 15.0
    max_pitch_deg: float = 60.0
    max_roll_deg: float = 60.0
    max_rotation_speed: float = 1.0

    def __post_init__(self):
        for name in ("max_alpha_deg", "max_pitch_deg", "max_roll_deg", "max_rotation_speed"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0):
                raise InputError(f"Envelope.{name} = {value!r}: must be a positive number")


DEFAULT_ENVELOPE = Envelope()
"""The default range of validity."""


def strip_velocities(system, x: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Velocity of every strip relative to the air, in the strip axes, (S, 6) [m/s, rad/s]
    (gust intensities ``w`` (n_gust,) [m/s] included, through the model's own gust
    projection, eq. 31-32)."""
    q = _air_amplitudes(system, x, w)
    return (q @ system.phi1_aero.reshape(len(q), -1)).reshape(-1, 6)


def _air_amplitudes(system, x, w):
    """Modal velocities relative to the air (Na,) (freestream mode's included)."""
    lay = system.layout
    q = np.array(x[lay.q1], float)
    if w is not None and len(system.gust_shapes) and np.asarray(w).any():
        w = np.asarray(w, float)
        gust = compiled.gust_amplitudes(system, x, w)
        if gust is None:
            gust = system.gust_matrix(system.shape(x, store=False), x[lay.quat])[0] @ w
        q = q + gust
    if system.freestream:
        q = np.append(q, system.airspeed)
    return q


class _Checker:
    """What :func:`violation` needs of a system, computed once."""

    def __init__(self, system):
        mesh = system.structure.mesh
        ref = system.reference_node
        self.aero = system.layout_strips is not None and system.airspeed > 0.0
        self.free = bool(system.structure.fe.free)
        self.rotation = system.modes.phi1[:, ref, 3:].T.copy()  # q1 -> angular velocity of the reference node
        if self.aero:
            nodes = system.layout_strips.nodes
            arms = (mesh.positions[nodes] - mesh.positions[ref]) @ mesh.node_frames[ref]
            self.arms, self.arms2 = arms, np.sum(arms * arms, axis=1)  # strips from the reference node, its frame
            self.max_arm = float(np.sqrt(self.arms2.max())) if len(arms) else 0.0
            self.y = mesh.positions[nodes, 1]
            # the in-plane velocity components of every strip per mode (Na, 2 S): all v2, then all v3
            self.n_strips = system.phi1_aero.shape[1]
            self.in_plane = np.ascontiguousarray(np.concatenate([system.phi1_aero[:, :, 1], system.phi1_aero[:, :, 2]],
                                                                axis=1))

    def __call__(self, system, x, w, envelope) -> str | None:
        if self.aero:
            v = _air_amplitudes(system, x, w) @ self.in_plane
            v2, v3 = v[:self.n_strips], v[self.n_strips:]
            # |alpha| = |atan2(-v3, v2)| <= max  <=>  |v3| <= tan(max) v2 (max < 90 deg): the
            # angles themselves only for the message
            inside = (envelope.max_alpha_deg < 90.0
                      and bool((np.abs(v3) <= math.tan(math.radians(envelope.max_alpha_deg)) * v2).all()))
            if not inside:
                alpha = np.degrees(np.arctan2(-v3, v2))
                i = int(np.argmax(np.abs(alpha)))
                if not abs(alpha[i]) <= envelope.max_alpha_deg:
                    return (f"angle of attack {alpha[i]:.1f} deg at the strip at y = {self.y[i]:.2f} m, beyond "
                            f"{envelope.max_alpha_deg:g} deg (linear lift, no stall)")
        if not self.free:
            return None
        pitch, roll, _ = attitude_deg(system, x)
        if not abs(pitch) <= envelope.max_pitch_deg:
            return f"pitch {pitch:.1f} deg, beyond {envelope.max_pitch_deg:g} deg"
        if not abs(roll) <= envelope.max_roll_deg:
            return f"roll {roll:.1f} deg, beyond {envelope.max_roll_deg:g} deg"
        if self.aero:
            omega = self.rotation @ x[system.layout.q1]
            rate2 = float(omega @ omega)
            limit = envelope.max_rotation_speed * system.airspeed
            if math.sqrt(rate2) * self.max_arm <= limit:  # |omega x r| <= |omega| |r|: inside
                return None
            along = self.arms @ omega
            induced = math.sqrt(max(float(np.max(rate2 * self.arms2 - along * along)), 0.0))
            if not induced <= limit:  # |omega x r|
                return (f"angular rate {math.degrees(np.linalg.norm(omega)):.3g} deg/s of the reference node: it "
                        f"moves a strip at {induced:.3g} m/s, beyond {envelope.max_rotation_speed:g} x the airspeed "
                        f"{system.airspeed:g} m/s")
        return None


_CHECKERS = weakref.WeakKeyDictionary()  # system -> _Checker


def violation(system, x: np.ndarray, w: np.ndarray | None = None,
              envelope: Envelope = DEFAULT_ENVELOPE) -> str | None:
    """What of ``envelope`` the state ``x`` of ``system`` (with gust intensities ``w``)
    violates first, in words, or None inside it."""
    checker = _CHECKERS.get(system)
    if checker is None:
        checker = _CHECKERS[system] = _Checker(system)
    return checker(system, np.asarray(x, float)[:system.layout.size], w, envelope)


class Watch:
    """An ``on_step`` hook for :func:`flexase.dynamics.integrate.integrate`: stops the run
    when the state leaves the envelope, when ``interrupted()`` is true, or when ``stop(t,
    x)`` is; :meth:`finish` then gives the result its status.

    Parameters
    ----------
    system : AeroelasticSystem
        The plant; the integrated state may carry more entries after its own (a
        controller's), which are ignored.
    envelope : Envelope or None
        None: no envelope.
    gust : callable, optional
        ``w(t)`` (n_gust,) [m/s], the gust intensities the run uses.
    interrupted : callable, optional
        ``interrupted() -> bool`` (:class:`flexase.io.interrupt.Interrupt`).
    stop : callable, optional
        ``stop(t, x) -> bool`` on the plant state, a caller's own criterion.
    check_start : bool
        Check the initial state too (False: it was checked as the end of a run before).
    """

    def __init__(self, system, envelope: Envelope | None = DEFAULT_ENVELOPE,
                 gust: Callable[[float], np.ndarray] | None = None,
                 interrupted: Callable[[], bool] | None = None,
                 stop: Callable[[float, np.ndarray], bool] | None = None, check_start: bool = True):
        self.system = system
        self._skip = not check_start
        self.envelope = envelope
        self.gust = gust
        self.interrupted = interrupted
        self.stop = stop
        self.reason: str | None = None
        self.was_interrupted = False
        self._size = system.layout.size

    def __call__(self, t: float, x: np.ndarray) -> bool:
        plant = x[:self._size]
        skip, self._skip = self._skip, False
        if self.envelope is not None and not skip:
            w = None if self.gust is None else np.asarray(self.gust(t), float)
            self.reason = violation(self.system, plant, w, self.envelope)
            if self.reason is not None:
                return True
        if self.interrupted is not None and self.interrupted():
            self.was_interrupted = True
            return True
        return bool(self.stop is not None and self.stop(t, plant))

    def finish(self, result):
        """Give an :class:`flexase.dynamics.integrate.IntegrationResult` stopped by this hook
        its status: ``diverged at t = ... s: outside the model's range of validity: ...``
        (``success`` False) or ``interrupted at t = ... s`` (``success`` False); a stop by
        ``stop`` keeps the integrator's ``stopped by on_step`` status.  Returns ``result``."""
        if not result.status.startswith("stopped by on_step"):
            return result
        t = float(result.t[-1])
        if self.reason is not None:
            result.status, result.success = f"diverged at t = {t:.6g} s: {OUTSIDE}: {self.reason}", False
        elif self.was_interrupted:
            result.status, result.success = f"interrupted at t = {t:.6g} s", False
        return result
