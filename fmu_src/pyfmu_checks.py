"""FMI 2.0 call-sequence and argument checks for the flexase pythonfmu slaves (bundled).

:class:`CheckedSlave` is the base class of both slaves.  It follows the FMI 2.0
co-simulation state machine (instantiated -> initialisation mode -> stepping ->
terminated) and rejects, with a logged ``fmi2Error`` message, what a host may not do:

* ``fmi2DoStep`` before ``fmi2ExitInitializationMode`` (or after ``fmi2Terminate``);
* a step size that is not positive and finite;
* a current communication point that is not where the previous step ended (the start
  time of ``fmi2SetupExperiment`` for the first step; only ``fmi2SetFMUstate`` may move
  it);
* a state from ``fmi2DeSerializeFMUstate`` that is not one of this FMU's states;
* ``fmi2Get*``/``fmi2Set*`` with a value reference the FMU does not have, a variable of
  another type (``fmi2GetReal`` on a Boolean), a variable that cannot be set (an output),
  a value that does not convert, or a getter/setter that raises: the call logs one
  ``fmi2Error`` message per bad reference, a getter returns NaN / 0 / false / "" for it,
  a setter leaves it unchanged, and the other references of the call are served;
* mode changes out of order (``fmi2EnterInitializationMode`` twice, ...).

What the host sees (pythonfmu 0.7; see docs/fmus.md, "Using the FMUs from a non-Python
host"): a rejected ``fmi2DoStep`` returns ``fmi2Discard`` (the only non-OK status a slave
can give without killing the instance: a Python exception becomes ``fmi2Fatal`` and
pythonfmu releases the instance); any other rejected call returns ``fmi2OK`` and has no
effect, and its message is logged with status ``fmi2Error``.  A garbage state passed to
``fmi2DeSerializeFMUstate`` is kept as an invalid state; ``fmi2SetFMUstate`` with it logs
an error, and every ``fmi2DoStep`` is then refused until a valid state is set or the
instance is reset.  In every case the instance stays usable for valid calls.

Subclasses implement :meth:`CheckedSlave.step` instead of ``do_step`` and call
:meth:`CheckedSlave.sequence_state` / :meth:`CheckedSlave.restore_sequence_state` in their
FMU-state methods.  Standard library and pythonfmu only.
"""

import json
import math
import re
import weakref
from abc import abstractmethod

from pythonfmu import Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

INSTANTIATED = "instantiated"
INITIALISATION = "initialisation mode"
STEPPING = "stepping"
TERMINATED = "terminated"
INVALID_STATE_KEY = "invalid FMU state"
"""Key of the placeholder that :meth:`CheckedSlave._fmu_state_from_bytes` returns for bytes
that are not a serialised state."""


_ACCESS = {"Real": (Real, float, float("nan")), "Integer": (Integer, int, 0),
           "Boolean": (Boolean, bool, False), "String": (String, str, "")}
"""FMI type -> (pythonfmu variable class, conversion, value a getter returns for a bad reference)."""
_NOT_SETTABLE = ("output", "calculatedParameter", "independent", "local")


def _causality(var) -> str:
    """The FMI causality of a pythonfmu variable, by name ("local" without one)."""
    return var.causality.name if var.causality is not None else "local"


def all_finite(values) -> bool:
    """Every one of ``values`` (numbers) is finite; False also for a sum beyond 1e308 or a
    value that is not a number (the checked path then takes them one by one)."""
    try:
        return math.isfinite(sum(values))
    except TypeError:
        return False


def _time_tolerance(t: float) -> float:
    """How far a communication point may be from the expected one [s] (round-off of a
    host that sums its steps, or multiplies them)."""
    return 1e-9 * max(1.0, abs(t))


class CheckedSlave(Fmi2Slave):
    """pythonfmu slave base with FMI 2.0 call-sequence checks (see the module doc)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._phase = INSTANTIATED
        self._time = 0.0                 # where the next doStep must start [s]
        self._refusal: str | None = None  # set by an invalid fmi2SetFMUstate
        # FMI type -> ({vr: variable}, {vr: variable a host may set}), filled by register_variable
        self._typed = {kind: ({}, {}) for kind in _ACCESS}
        # the value references a host reads / writes together -> what they map to (planned)
        self._read_plans: dict[tuple, list] = {}
        self._write_plans: dict[tuple, list] = {}

    def register_variable(self, var, nested: bool = True):
        """pythonfmu's, with the default getter and setter (an attribute of the same name)
        holding the slave weakly.

        Every getter and setter of a slave refers to it through ``weakref.proxy(self)``, so
        that the slave is in no reference cycle: when pythonfmu drops it at
        ``fmi2FreeInstance`` it is freed at once, with the arrays it holds (in a cycle it
        waited for Python's cyclic collector: VmRSS +2 to +4 MB per instantiate/free cycle).
        """
        me = weakref.proxy(self)
        if var.getter is None and "." not in var.name:
            var.getter = lambda: getattr(me, var.local_name)
            if var.setter is None and hasattr(self, var.local_name) and var.variability != Fmi2Variability.constant:
                var.setter = lambda v: setattr(me, var.local_name, v)
        super().register_variable(var, nested)
        for kind, (cls, _, _) in _ACCESS.items():
            if isinstance(var, cls):
                self._typed[kind][0][var.value_reference] = var
                if var.setter is not None and _causality(var) not in _NOT_SETTABLE:
                    self._typed[kind][1][var.value_reference] = var

    # ---- helpers ----------------------------------------------------------------------
    def error(self, message: str) -> None:
        """Log ``message`` with status fmi2Error."""
        self.log(message, Fmi2Status.error)

    @property
    def initialised(self) -> bool:
        """Past ``fmi2ExitInitializationMode`` (stepping or terminated)."""
        return self._phase in (STEPPING, TERMINATED)

    def _wrong_mode(self, call: str, allowed: str) -> None:
        self.error(f"{call} ignored: not allowed in {self._phase} (only {allowed})")

    # ---- fmi2Get* / fmi2Set* (pythonfmu 0.7 makes any exception here fmi2Fatal) ----------
    @staticmethod
    def planned(plans: dict, vrs, table: dict) -> list | None:
        """``[table[vr] for vr in vrs]``, kept in ``plans`` per tuple of ``vrs`` (at most 64:
        the variables a host reads or writes together every step), or None if a value
        reference is not in ``table`` (then the checked path takes the call)."""
        key = tuple(vrs)
        plan = plans.get(key)
        if plan is None and len(plans) < 64 and table.keys() >= set(key):
            plan = plans[key] = [table[vr] for vr in key]
        return plan

    def _variable(self, call: str, kind: str, vr):
        """The variable of value reference ``vr`` if it has FMI type ``kind``, else None
        (logged)."""
        var = self.vars.get(vr) if isinstance(vr, int) else None
        if var is None:
            self.error(f"{call}: no variable has value reference {vr!r} (this FMU has 0 to "
                       f"{len(self.vars) - 1}); ignored")
        elif not isinstance(var, _ACCESS[kind][0]):
            self.error(f"{call}: value reference {vr} is '{var.name}', a {type(var).__name__}, "
                       f"not a {kind}; ignored")
            var = None
        return var

    def _get(self, kind: str, vrs) -> list:
        call, (_, convert, fallback) = f"fmi2Get{kind}", _ACCESS[kind]
        readable = self._typed[kind][0]
        values = []
        for vr in vrs:
            var = readable.get(vr) if type(vr) is int else None
            var, value = self._variable(call, kind, vr) if var is None else var, fallback
            if var is not None:
                try:
                    value = convert(var.getter())
                except Exception as exc:  # noqa: BLE001 - an exception would be fmi2Fatal
                    self.error(f"{call}: '{var.name}' could not be read ({type(exc).__name__}: {exc}); "
                               f"{fallback!r} returned")
            values.append(value)
        return values

    def _settable(self, call: str, kind: str, vr):
        """The variable of value reference ``vr`` if a host may set it as a ``kind``, else
        None (logged)."""
        var = self._variable(call, kind, vr)
        if var is None:
            return None
        causality = _causality(var)
        if var.setter is None or causality in _NOT_SETTABLE:
            self.error(f"{call}: '{var.name}' is {'an' if causality[0] in 'aeiou' else 'a'} "
                       f"{causality}, which a host cannot set; ignored")
            return None
        return var

    def _set(self, kind: str, vrs, values) -> None:
        call, convert = f"fmi2Set{kind}", _ACCESS[kind][1]
        writable = self._typed[kind][1]
        for vr, value in zip(vrs, values):
            var = writable.get(vr) if type(vr) is int else None
            var = self._settable(call, kind, vr) if var is None else var
            if var is None:
                continue
            try:
                var.setter(convert(value))
            except Exception as exc:  # noqa: BLE001 - an exception would be fmi2Fatal
                self.error(f"{call}: '{var.name}' = {value!r} was not set ({type(exc).__name__}: {exc})")

    def get_real(self, vrs):
        return self._get("Real", vrs)

    def get_integer(self, vrs):
        return self._get("Integer", vrs)

    def get_boolean(self, vrs):
        return self._get("Boolean", vrs)

    def get_string(self, vrs):
        return self._get("String", vrs)

    def set_real(self, vrs, values):
        self._set("Real", vrs, values)

    def set_integer(self, vrs, values):
        self._set("Integer", vrs, values)

    def set_boolean(self, vrs, values):
        self._set("Boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set("String", vrs, values)

    # ---- mode changes -----------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if self._phase != INSTANTIATED:
            return self._wrong_mode("fmi2SetupExperiment", "after fmi2Instantiate")
        start = float(start_time)
        if not math.isfinite(start):
            return self.error(f"fmi2SetupExperiment ignored: start time {start!r} is not finite")
        self._time = start

    def enter_initialization_mode(self):
        if self._phase != INSTANTIATED:
            return self._wrong_mode("fmi2EnterInitializationMode", "after fmi2Instantiate")
        self._phase = INITIALISATION

    def exit_initialization_mode(self):
        if self._phase != INITIALISATION:
            return self._wrong_mode("fmi2ExitInitializationMode", "in initialisation mode")
        self.initialise()
        self._phase = STEPPING

    def terminate(self):
        self._phase = TERMINATED

    def initialise(self) -> None:
        """Hook: leave initialisation mode (log problems; never raise)."""

    # ---- stepping ---------------------------------------------------------------------
    def do_step(self, current_time: float, step_size: float) -> bool:
        t, h = float(current_time), float(step_size)

        def rejected(reason: str) -> bool:  # the message is made only for a rejection
            self.error(f"doStep(t = {t!r} s, h = {h!r} s) rejected: {reason}")
            return False

        if self._phase != STEPPING:
            hint = ("call fmi2EnterInitializationMode and fmi2ExitInitializationMode first"
                    if self._phase != TERMINATED else "the instance is terminated")
            return rejected(f"the instance is in {self._phase} ({hint})")
        if not (math.isfinite(h) and h > 0.0):
            return rejected("the step size must be positive and finite")
        if not (math.isfinite(t) and abs(t - self._time) <= _time_tolerance(self._time)):
            return rejected(f"the current communication point must be where the previous step ended, "
                            f"t = {self._time!r} s (only fmi2SetFMUstate may move it)")
        if self._refusal is not None:
            return rejected(f"{self._refusal}; set a valid FMU state or reset the instance")
        ok = bool(self.step(t, h))
        if ok:
            self._time = t + h
        return ok

    @abstractmethod
    def step(self, current_time: float, step_size: float) -> bool:
        """Advance from ``current_time`` by ``step_size`` (both checked); log and return
        False on failure; never raise."""

    # ---- FMU state --------------------------------------------------------------------
    def sequence_state(self) -> dict:
        """The call-sequence part of an FMU state (JSON-serialisable)."""
        return {"phase": self._phase, "time": self._time}

    def restore_sequence_state(self, state: dict) -> None:
        self._phase = state["phase"]
        self._time = float(state["time"])
        self._refusal = None

    def invalid_state(self, state) -> str | None:
        """Why ``state`` (from getFMUstate or deserialisation) is not a state of this FMU,
        or None.  Subclasses extend the check with their own keys."""
        if not isinstance(state, dict):
            return f"not an FMU state of this model (a {type(state).__name__})"
        if INVALID_STATE_KEY in state:
            return str(state[INVALID_STATE_KEY])
        seq = state.get("sequence")
        if not (isinstance(seq, dict) and seq.get("phase") in (INSTANTIATED, INITIALISATION, STEPPING,
                                                                 TERMINATED)
                and isinstance(seq.get("time"), (int, float))):
            return "not an FMU state of this model (no call-sequence record)"
        return None

    def refuse_state(self, reason: str) -> None:
        """fmi2SetFMUstate with an invalid state: log it and refuse steps until a valid
        state is set (the state of the instance is left as it was)."""
        self._refusal = f"fmi2SetFMUstate was given an invalid state ({reason})"
        self.error(f"fmi2SetFMUstate ignored: {reason}; doStep is refused until a valid state is "
                   "set or the instance is reset")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        """Deserialise; bytes that are not a state give an invalid-state placeholder (an
        exception here would be fmi2Fatal and release the instance)."""
        try:
            return json.loads(bytes(state).decode("utf-8"))
        except (UnicodeDecodeError, ValueError, TypeError) as exc:
            return {INVALID_STATE_KEY: f"fmi2DeSerializeFMUstate was given {len(state)} bytes that "
                                       f"are not a serialised state of this FMU ({type(exc).__name__})"}


# ---- modelDescription.xml: units -----------------------------------------------------------
_BASE_NAMES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_BASE = {"1": ({}, 1.0), "kg": ({"kg": 1}, 1.0), "g": ({"kg": 1}, 1e-3), "m": ({"m": 1}, 1.0),
         "mm": ({"m": 1}, 1e-3), "km": ({"m": 1}, 1e3), "s": ({"s": 1}, 1.0), "A": ({"A": 1}, 1.0),
         "K": ({"K": 1}, 1.0), "mol": ({"mol": 1}, 1.0), "cd": ({"cd": 1}, 1.0), "rad": ({"rad": 1}, 1.0),
         "deg": ({"rad": 1}, math.pi / 180.0), "Hz": ({"s": -1}, 1.0),
         "N": ({"kg": 1, "m": 1, "s": -2}, 1.0), "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
         "J": ({"kg": 1, "m": 2, "s": -2}, 1.0), "W": ({"kg": 1, "m": 2, "s": -3}, 1.0)}
"""Unit symbol -> (SI base exponents, factor to SI)."""


def base_unit(unit: str):
    """FMI 2.0 ``BaseUnit`` attributes of a unit symbol such as ``"N.m"``, ``"kg/m3"``,
    ``"deg/s"`` (SI exponents and ``factor``), or None when the symbol is not understood."""
    num, _, den = unit.partition("/")
    exps, factor = dict.fromkeys(_BASE_NAMES, 0), 1.0
    for part, sign in ((num, 1), (den, -1)):
        if not part.strip() or (sign == 1 and part.strip() == "1"):
            continue
        for token in re.split(r"[.*]", part.strip()):
            t = re.fullmatch(r"([A-Za-z]+)\^?(-?\d+)?", token.strip())
            if not t or t.group(1) not in _BASE:
                return None
            power = sign * int(t.group(2) or 1)
            base, f = _BASE[t.group(1)]
            for n, c in base.items():
                exps[n] += power * c
            factor *= f ** power
    attrs = {n: str(e) for n, e in exps.items() if e}
    if factor != 1.0:
        attrs["factor"] = repr(factor)
    return attrs


def unit_definitions(units):
    """The ``UnitDefinitions`` element of ``units`` (sorted), each with its ``BaseUnit``
    when :func:`base_unit` understands the symbol."""
    from xml.etree.ElementTree import Element, SubElement

    defs = Element("UnitDefinitions")
    for u in sorted(set(units)):
        unit = SubElement(defs, "Unit", {"name": u})
        base = base_unit(u)
        if base is not None:
            SubElement(unit, "BaseUnit", base)
    return defs

