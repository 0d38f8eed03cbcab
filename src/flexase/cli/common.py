"""What the command modules share: argument types, shared options, printing."""

from __future__ import annotations

import argparse
import json
import sys

from flexase.errors import InputError
from flexase.model import values

__all__ = ["INTERRUPTED", "UsageError", "aircraft_arguments", "closed_loop_arguments", "exit_status", "finite_float",
           "positive_float", "positive_int", "print_report", "spec_argument"]


class UsageError(InputError):
    """A command-line value out of range (exit status 2)."""


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        return values.integer(int(text), "value", minimum=1)
    except (ValueError, values.Invalid):
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}") from None


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        return values.number(float(text), "value")
    except (ValueError, values.Invalid):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}") from None


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        return values.number(float(text), "value", minimum=0.0, exclusive=True)
    except (ValueError, values.Invalid):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}") from None


def print_report(report, as_json: bool, summary: str) -> None:
    """Print ``report.to_dict()`` as one JSON object (strict JSON: no NaN or infinity), or
    the human ``summary``."""
    print(json.dumps(report.to_dict(), allow_nan=False) if as_json else summary)


INTERRUPTED = 130
"""Exit status of a run stopped by Ctrl-C (128 + SIGINT, the shell's convention)."""


def exit_status(status: str, success: bool | None = None) -> int:
    """Exit status of a run with ``status``: 130 if interrupted (``"interrupted at t = ..."``),
    else 0 if it succeeded (``success``, default: ``status == "completed"``), else 1."""
    if status.startswith("interrupted at t = "):
        return INTERRUPTED
    return 0 if (status == "completed" if success is None else success) else 1


def note(text: str) -> None:
    """A progress remark on stderr (keeps stdout clean for ``--json``)."""
    print(f"flexase: {text}", file=sys.stderr, flush=True)


def aircraft_arguments(p, out: str) -> None:
    """Options shared by the free-flying controller commands."""
    p.add_argument("model", help="model file (TOML), free-flying")
    p.add_argument("--payload-kg", type=finite_float, default=None)
    p.add_argument("--n-modes", type=positive_int, default=None, help="default: the plant FMU's basis")
    p.add_argument("--out", default=out)
    p.add_argument("--json", action="store_true")


def spec_argument(p, when: str = "") -> None:
    """``--spec FILE``: the H-infinity design file."""
    p.add_argument("--spec", default=None,
                   help=f"H-infinity design file (TOML){when}; default: <model>_hinf.toml beside the model file")


def closed_loop_arguments(p, t_end: float, out: str) -> None:
    """Options shared by the in-process closed-loop commands."""
    aircraft_arguments(p, out)
    p.add_argument("--controller", default=None, help="controller file (.npz); designed if omitted")
    spec_argument(p, " to design the controller with when --controller is omitted")
    p.add_argument("--t-end", type=finite_float, default=t_end, help="[s]")
    p.add_argument("--step", type=finite_float, default=0.02, help="time step [s]")
