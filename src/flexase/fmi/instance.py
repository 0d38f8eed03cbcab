"""One FMI 2.0 co-simulation FMU in a host (fmpy's low-level API): extracted, instantiated,
called by variable name; every call's failure becomes :class:`StepFailed` naming the call,
its status and the FMU's last logged message; cleanup follows the FMI state machine."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Sequence

import numpy as np

from flexase.errors import InputError

__all__ = ["Instance", "Port", "STATUS_LABELS", "StepFailed"]

STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
"""fmi2Status names by value."""


class StepFailed(Exception):
    """An FMI call returned discard/error/fatal (message says which and why)."""


class Instance:
    """One extracted, instantiated FMU with name-based get/set and safe cleanup."""

    def __init__(self, path: Path, role: str, messages: list[str]):
        from fmpy import extract, read_model_description

        self.role = role
        self.messages = messages
        self.path = path
        if not path.is_file():
            raise InputError(f"{role} FMU not found: {path}")
        try:
            self.md = read_model_description(str(path))
        except Exception as exc:  # noqa: BLE001 - zipfile, XML and fmpy's own errors alike
            raise InputError(f"{role} FMU {path}: not a readable FMU (a zip archive with a "
                             f"modelDescription.xml): {type(exc).__name__}: {exc}") from None
        if self.md.fmiVersion != "2.0" or self.md.coSimulation is None:
            raise InputError(f"{role} FMU {path.name} must be an FMI 2.0 co-simulation FMU")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.unzipdir = extract(str(path))
        self.fmu = None
        self.callbacks = None
        self.initialised = False
        self.worst_status = 0
        self.last_message = ""

    # -- lifecycle -------------------------------------------------------------------
    def instantiate(self) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)

        def logger(_env, instance, status, category, message):
            text = message.decode("utf-8", "replace") if message else ""
            label = STATUS_LABELS[status].upper() if 0 <= status < 6 else str(status)
            name = instance.decode("utf-8", "replace") if instance else self.role
            self.messages.append(f"[{name}] {label}: {text}")
            if status >= 2:
                self.last_message = text

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks = callbacks  # keep alive as long as the instance
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=self.role)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)

    def close(self) -> None:
        """Terminate and free (skipping what the FMI state machine forbids); remove files."""
        try:
            if self.fmu is not None and self.worst_status < 4:
                try:
                    if self.initialised and self.worst_status < 3:
                        self.fmu.terminate()
                except Exception as exc:  # noqa: BLE001 - cleanup must go on
                    self.messages.append(f"[{self.role}] terminate failed: {exc}")
                finally:
                    self.fmu.freeInstance()
            elif self.fmu is not None:
                self.messages.append(f"[{self.role}] returned fmi2Fatal: instance abandoned, not freed")
        finally:
            self.fmu = None
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    # -- calls -----------------------------------------------------------------------
    def call(self, what: str, func, *args):
        from fmpy.fmi1 import FMICallException

        try:
            return func(*args)
        except FMICallException as exc:
            self.failed(what, exc.status)

    def failed(self, what: str, status: int):
        """Raise :class:`StepFailed` for the call ``what`` that returned ``status`` (above
        fmi2Warning), with the FMU's last logged message."""
        self.worst_status = max(self.worst_status, status)
        label = STATUS_LABELS[status] if 0 <= status < 6 else str(status)
        detail = f" ({self.last_message})" if self.last_message else ""
        raise StepFailed(f"{self.role} {what} returned {label}{detail}") from None

    def c_function(self, name: str):
        """The instantiated FMU's C function ``name`` as fmpy declares it (ctypes), for a
        stepping loop: it returns the fmi2Status, which the caller checks (> 1:
        :meth:`failed`)."""
        return getattr(self.fmu.dll, name)

    def do_step(self, t: float, h: float) -> None:
        """``fmi2DoStep(t, h)`` (no FMU state set before ``t``); raises :class:`StepFailed`
        as :meth:`call` does."""
        status = self.c_function("fmi2DoStep")(self.fmu.component, t, h, 1)
        if status > 1:
            self.failed("fmi2DoStep", status)

    def vrs(self, names: Sequence[str]) -> list[int]:
        return [self.vars[n].valueReference for n in names]

    def set_real(self, names: Sequence[str], values) -> None:
        if len(names):
            self.call("fmi2SetReal", self.fmu.setReal, self.vrs(names), [float(v) for v in values])

    def get_real(self, names: Sequence[str]) -> np.ndarray:
        if not len(names):
            return np.zeros(0)
        return np.array(self.call("fmi2GetReal", self.fmu.getReal, self.vrs(names)), dtype=float)

    def port(self, names: Sequence[str], kind: str = "Real") -> "Port":
        """A :class:`Port` of the variables ``names`` of FMI type ``kind`` (for a stepping loop)."""
        return Port(self, names, kind)

    def set_value(self, name: str, value) -> None:
        v = self.vars[name]
        if v.type == "Real":
            self.set_real([name], [value])
        elif v.type == "Boolean":
            self.call("fmi2SetBoolean", self.fmu.setBoolean, [v.valueReference], [bool(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.call("fmi2SetInteger", self.fmu.setInteger, [v.valueReference], [int(value)])
        else:
            raise InputError(f"{self.role} variable {name!r} has unsupported type {v.type}")

    def get_boolean(self, name: str) -> bool:
        v = self.vars[name]
        return bool(self.call("fmi2GetBoolean", self.fmu.getBoolean, [v.valueReference])[0])

    def names(self, causality: str, vtype: str | None = "Real") -> list[str]:
        return [v.name for v in self.md.modelVariables
                if v.causality == causality and (vtype is None or v.type == vtype)]



class Port:
    """Variables of one FMI type (``"Real"`` or ``"Boolean"``) of an instantiated
    :class:`Instance` read or written together, their value references and value buffer
    built once: ``get()`` (n,) array (float, or bool), ``set(values)`` (n,); the calls raise
    :class:`StepFailed` as :meth:`Instance.call` does."""

    def __init__(self, instance: Instance, names: Sequence[str], kind: str = "Real"):
        from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2ValueReference

        if kind not in ("Real", "Boolean"):
            raise InputError(f"port of {kind!r} variables: expected 'Real' or 'Boolean'")
        self.instance = instance
        self.size = len(names)
        self._get, self._set = f"fmi2Get{kind}", f"fmi2Set{kind}"
        self._vrs = (fmi2ValueReference * self.size)(*instance.vrs(names))
        self._values = ((fmi2Real if kind == "Real" else fmi2Boolean) * self.size)()
        self._view = np.ctypeslib.as_array(self._values) if self.size else np.zeros(0)
        self._dtype = float if kind == "Real" else bool
        self._component = instance.fmu.component
        self._c_get, self._c_set = instance.c_function(self._get), instance.c_function(self._set)

    def get(self) -> np.ndarray:
        if self.size:
            status = self._c_get(self._component, self._vrs, self.size, self._values)
            if status > 1:
                self.instance.failed(self._get, status)
        return self._view.astype(self._dtype)

    def set(self, values) -> None:
        if self.size:
            self._view[:] = values
            status = self._c_set(self._component, self._vrs, self.size, self._values)
            if status > 1:
                self.instance.failed(self._set, status)
