"""Resource limits: what flexase refuses before it allocates memory or starts a long loop,
and the estimates the refusals are based on.

Every limit has a documented default (docs/limits-and-errors.md) and an environment
variable that changes it:

=====================  ==============================  ===========================
limit                  default                         environment variable
=====================  ==============================  ===========================
model file size        4 MiB                           ``FLEXASE_MAX_FILE_MB``
nodes of a model       1000                            ``FLEXASE_MAX_NODES``
steps of one run       1 000 000                       ``FLEXASE_MAX_STEPS``
points of a sweep      1000                            ``FLEXASE_MAX_POINTS``
memory of one request  half the machine's memory       ``FLEXASE_MEMORY_LIMIT_MB``
=====================  ==============================  ===========================

Why these numbers:

* a model file is a few kB (the flying wing: 6 kB); 4 MiB holds any hand-written or
  generated beam model and keeps a hostile file (``/dev/zero``) from filling memory;
* the normal modes are a dense generalised eigen-solution of 6 dof per node: memory
  ``80 n_dof^2`` bytes (:func:`structure_bytes`, measured 73 n_dof^2 at 1464 and 2904 dof)
  and time ``~ n_dof^3`` (2904 dof: 30 s on one core); 1000 nodes (6000 dof, 2.9 GB,
  minutes) is eight times the paper's flying wing (124 nodes);
* one step of a run costs 1-20 ms (30-150 modes): 10^6 steps are hours of computing and
  10^4 s of flight at the 0.01 s communication step;
* a sweep point is a linearisation and an eigen-solution (flutter) or a trim (payload):
  1000 points resolve any curve;
* the memory estimate (:func:`structure_bytes`, :func:`basis_bytes`, :func:`history_bytes`)
  of one request may use half of the machine's (or the container's) memory.

A refusal raises :class:`flexase.errors.ResourceError` (an input error: the command-line
interface exits with status 2) naming the request, the estimate, the limit and its variable.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from flexase import settings
from flexase.errors import ResourceError

__all__ = ["FILE_SIZE", "MEMORY", "NODES", "POINTS", "STEPS", "MIN_TIME_S", "Limit", "basis_bytes", "check_count",
           "check_memory", "check_run", "history_bytes", "machine_memory_bytes", "run_steps", "structure_bytes"]

_MIB = 2 ** 20


def machine_memory_bytes() -> int:
    """Physical memory [bytes], or the container's (cgroup) limit if it is smaller."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        total = 8 * 2 ** 30
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                text = fh.read().strip()
        except OSError:
            continue
        if text.isdigit() and 0 < int(text) < total:
            total = int(text)
    return int(total)


@dataclass(frozen=True)
class Limit:
    """One limit: its default, the environment variable that overrides it, and the unit
    the variable is given in (``scale`` converts it to the limit's own unit).

    Attributes
    ----------
    what : str
        What is counted ("nodes", "steps", "bytes", ...).
    default : float or None
        None for the memory limit: half of :func:`machine_memory_bytes`.
    variable : str
    scale : float
        Limit = ``scale`` x the variable's value (MiB for sizes).
    """

    what: str
    default: float | None
    variable: str
    scale: float = 1.0

    def value(self) -> float:
        """The limit in force (the environment variable if set, else the default).

        Raises
        ------
        ResourceError
            If the variable is set to something else than a positive number.
        """
        text = settings.raw(self.variable)
        if text is None:
            return self.default if self.default is not None else machine_memory_bytes() / 2
        try:
            number = float(text)
        except ValueError:
            number = math.nan
        if not (math.isfinite(number) and number > 0):
            raise ResourceError(f"environment variable {self.variable} = {text!r}: must be a positive number")
        return number * self.scale

    def describe(self) -> str:
        """``"1,000,000 steps (FLEXASE_MAX_STEPS)"``-style text of the limit in force."""
        value = self.value()
        if self.scale == _MIB:
            return f"{value / _MIB:,.0f} MiB ({self.variable})"
        return f"{value:,.0f} {self.what} ({self.variable})"


FILE_SIZE = Limit("bytes", 4 * _MIB, "FLEXASE_MAX_FILE_MB", _MIB)
NODES = Limit("nodes", 1000, "FLEXASE_MAX_NODES")
STEPS = Limit("steps", 1_000_000, "FLEXASE_MAX_STEPS")
POINTS = Limit("points", 1000, "FLEXASE_MAX_POINTS")
MEMORY = Limit("bytes", None, "FLEXASE_MEMORY_LIMIT_MB", _MIB)


def _size(n_bytes: float) -> str:
    for unit, factor in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= factor:
            return f"{n_bytes / factor:.3g} {unit}"
    return f"{n_bytes:.0f} bytes"


def check_count(limit: Limit, count: float, what: str, advice: str) -> None:
    """Refuse ``count`` beyond ``limit``.

    Parameters
    ----------
    limit : Limit
    count : float
        The request (e.g. a number of steps).
    what : str
        The request in words, e.g. ``"a run of t_end = 1e9 s at step = 1e-6 s"``.
    advice : str
        What to change.

    Raises
    ------
    ResourceError
    """
    if not count <= limit.value():  # also refuses NaN
        shown = f"{count:,.0f}" if math.isfinite(count) and count < 1e15 else f"{count:.3g}"
        raise ResourceError(f"{what}: {shown} {limit.what} is beyond the limit of {limit.describe()}; {advice}")


def check_memory(n_bytes: float, what: str, advice: str) -> None:
    """Refuse a request whose memory estimate ``n_bytes`` exceeds :data:`MEMORY`.

    Raises
    ------
    ResourceError
    """
    limit = MEMORY.value()
    if not n_bytes <= limit:
        raise ResourceError(f"{what}: needs about {_size(n_bytes)} of memory, beyond the limit of "
                            f"{_size(limit)} ({MEMORY.variable}, default half the machine's memory); {advice}")


def structure_bytes(n_nodes: int) -> float:
    """Memory [bytes] of the normal modes of ``n_nodes`` nodes: the dense stiffness and mass
    matrices, eigenvectors and LAPACK workspace of 6 ``n_nodes`` dof (80 bytes per dof^2)."""
    n_dof = 6.0 * n_nodes
    return 80.0 * n_dof * n_dof


def basis_bytes(n_modes: int, n_nodes: int) -> float:
    """Memory [bytes] of a modal basis of ``n_modes`` modes on ``n_nodes`` nodes in a
    simulation: the nodal and Gauss-point mode shapes, couplings and shape derivatives
    (about 1000 bytes per mode and node, measured 780-1230) and the integrator's dense
    Jacobian, iteration matrix and LU of the ``4 n_modes + 7`` states."""
    n_states = 4.0 * n_modes + 7.0
    return 1000.0 * n_modes * n_nodes + 24.0 * n_states * n_states


def history_bytes(n_rows: float, n_values: int) -> float:
    """Memory [bytes] of ``n_rows`` stored rows of ``n_values`` floats (and their time)."""
    return n_rows * (8.0 * n_values + 150.0)


def run_steps(t_end: float, step: float) -> float:
    """Steps of a fixed-step run over [0, ``t_end``] (``inf`` when it cannot be counted)."""
    try:
        steps = math.ceil(float(t_end) / float(step) - 1e-9)
    except (OverflowError, ValueError, ZeroDivisionError):
        return math.inf
    return float(max(steps, 1))


MIN_TIME_S = 1e-6
"""Shortest step or run length [s] of any run.  Flight dynamics has no time scale below a
millisecond; below about 1e-16 t a step no longer advances the time t in floating point,
and a subnormal step (5e-324 s) makes the integrator's iteration matrix the identity."""


def check_run(t_end: float, step: float, n_values: int | None = None, *, what: str = "a run",
              advice: str = "lengthen the step or shorten the run") -> float:
    """Refuse a fixed-step run of ``t_end`` [s] at ``step`` [s] with more than :data:`STEPS`
    steps, or whose stored history of ``n_values`` floats per step exceeds :data:`MEMORY`,
    or a ``step`` or ``t_end`` below :data:`MIN_TIME_S`.

    Returns
    -------
    float
        The number of steps.

    Raises
    ------
    ResourceError
    """
    steps = run_steps(t_end, step)
    text = f"{what} of t_end = {t_end:g} s at step = {step:g} s"
    for name, value in (("step", step), ("t_end", t_end)):
        if not value >= MIN_TIME_S:
            raise ResourceError(f"{text}: {name} is below {MIN_TIME_S:g} s, the shortest time of a run; give a "
                                f"longer {name}")
    check_count(STEPS, steps, text, advice)
    if n_values is not None:
        check_memory(history_bytes(steps + 1, n_values), f"{text} ({n_values} values per step)", advice)
    return steps
