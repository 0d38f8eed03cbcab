"""A minimal fmpy host for the FMU tests: one extracted FMU, instances that log into
``messages``, and the FMI status of a call."""

from __future__ import annotations

from pathlib import Path

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

__all__ = ["Host", "fmi_status"]


class Host:
    """Minimal fmpy host: one extracted FMU, instances that log into ``messages``."""

    def __init__(self, fmu_path: Path):
        self.md = read_model_description(str(fmu_path))
        self.dir = extract(str(fmu_path))
        self.var = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, int, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: self.messages.append(
            (inst.decode(), status, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks = cb

    def vr(self, names):
        """Value references of ``names``."""
        return [self.var[n].valueReference for n in names]

    def ref(self, name: str) -> int:
        """Value reference of one variable."""
        return self.var[name].valueReference

    def new(self, name: str, params: dict | None = None, init: bool = True) -> FMU2Slave:
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                        modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        for key, value in (params or {}).items():
            v = self.var[key]
            if v.type == "Real":
                fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                fmu.setInteger([v.valueReference], [int(value)])
            else:
                fmu.setBoolean([v.valueReference], [bool(value)])
        if init:
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        return fmu

    def errors(self, instance: str) -> list[str]:
        return [m for i, s, m in self.messages if i == instance and s >= 3]


def fmi_status(call, *args) -> int:
    """The FMI status of an fmpy call (fmpy raises for discard, error and fatal)."""
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return 0
