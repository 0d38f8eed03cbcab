"""What pythonfmu (0.7) does with a slave's return values, exceptions and log messages:
the facts behind the "Status codes" table of docs/fmus.md and the slaves' error handling.

Measured on tests/fixtures/StatusProbe.py through fmpy (the same binary a C host loads).
If pythonfmu changes any of this, these tests fail and docs/fmus.md needs updating.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2LastSuccessfulTime,
                       fmi2Terminated)

from flexase.fmi.build import build_pythonfmu

PROBE = Path(__file__).resolve().parent / "fixtures" / "StatusProbe.py"
OK, DISCARD, FATAL = 0, 2, 4


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    fmu = build_pythonfmu(PROBE, tmp_path_factory.mktemp("probe"))
    md = read_model_description(str(fmu))
    return md, extract(str(fmu))


class _Probe:
    def __init__(self, probe, logging: bool = True):
        md, folder = probe
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[tuple[int, str | None, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: self.messages.append(
            (status, cat.decode() if cat else None, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks = cb
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="StatusProbe",
                             instanceName="probe")
        self.fmu.instantiate(callbacks=cb, loggingOn=logging)
        self.fmu.setupExperiment(startTime=0.0)

    def mode(self, name: str, value: int) -> None:
        self.fmu.setInteger([self.vr[name]], [value])

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _status(call, *args) -> int:
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return OK


def test_do_step_false_is_discard_and_terminated_stays_true(probe):
    p = _Probe(probe)
    p.fmu.enterInitializationMode()
    p.fmu.exitInitializationMode()
    assert _status(p.fmu.doStep, 0.0, 0.1) == OK
    p.mode("step_mode", 1)
    assert _status(p.fmu.doStep, 0.1, 0.1) == DISCARD
    assert p.fmu.getBooleanStatus(fmi2Terminated)
    assert p.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.1)
    p.mode("step_mode", 0)
    assert _status(p.fmu.doStep, 0.1, 0.1) == OK
    assert p.fmu.getBooleanStatus(fmi2Terminated)  # never reset by pythonfmu
    assert p.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.2)
    assert [m[:2] for m in p.messages] == [(3, "logStatusError")] * 4  # the slave's own status
    p.close()


def test_return_values_other_than_do_steps_are_ignored(probe):
    p = _Probe(probe)
    p.fmu.enterInitializationMode()
    p.mode("init_mode", 1)  # exit_initialization_mode returns False
    assert _status(p.fmu.exitInitializationMode) == OK
    assert p.messages[-1] == (3, "logStatusError", "exit_initialization_mode")  # logged, status OK
    p.close()


@pytest.mark.parametrize("where", ["exit_initialization_mode", "do_step", "setter"])
def test_an_exception_is_fatal(probe, where):
    """Any exception gives fmi2Fatal, and pythonfmu releases the slave (a later call on the
    instance uses freed memory: measured, a segmentation fault for doStep), so the flexase
    slaves never raise after instantiation."""
    p = _Probe(probe)
    if where == "setter":
        p.mode("set_mode", 2)
        assert _status(p.fmu.setReal, [p.vr["x"]], [1.0]) == FATAL
    else:
        p.fmu.enterInitializationMode()
        if where == "exit_initialization_mode":
            p.mode("init_mode", 2)
            assert _status(p.fmu.exitInitializationMode) == FATAL
        else:
            p.fmu.exitInitializationMode()
            p.mode("step_mode", 2)
            assert _status(p.fmu.doStep, 0.0, 0.1) == FATAL
    status, category, text = p.messages[-1]
    assert status == FATAL and text.startswith("Fatal py exception encountered")
    # the instance is not used again, not even freed: that is what the standard allows


def test_garbage_state_is_fatal_in_a_plain_pythonfmu_slave(probe):
    p = _Probe(probe)
    assert _status(p.fmu.deSerializeFMUstate, b"\x00garbage") == FATAL
    assert "DeSerializeFMUstate" in p.messages[-1][2]


def test_logging_off_drops_every_message(probe):
    """Instantiated with loggingOn = false, or after fmi2SetDebugLogging(false), or with
    categories that do not include the message's, no message reaches the host; statuses
    are unaffected."""
    p = _Probe(probe, logging=False)
    p.fmu.enterInitializationMode()
    p.fmu.exitInitializationMode()
    p.mode("step_mode", 1)
    assert _status(p.fmu.doStep, 0.0, 0.1) == DISCARD
    assert p.messages == []
    p.fmu.setDebugLogging(True, ["logStatusWarning"])
    assert _status(p.fmu.doStep, 0.0, 0.1) == DISCARD
    assert p.messages == []
    p.fmu.setDebugLogging(True, [])
    assert _status(p.fmu.doStep, 0.0, 0.1) == DISCARD
    assert p.messages == [(3, "logStatusError", "do_step at t = 0.0")]
    p.fmu.setDebugLogging(False, [])
    assert _status(p.fmu.doStep, 0.0, 0.1) == DISCARD
    assert len(p.messages) == 1
    p.close()
