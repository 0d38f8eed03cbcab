"""The one reader of flexase's ``FLEXASE_*`` environment variables.

Every variable flexase reads is listed in :data:`VARIABLES` (name, default, meaning) and
read here, nowhere else in :mod:`flexase`.  The FMU slaves (``fmu_src/``) read the three
marked ``fmu=True`` themselves: the controller FMU must run without flexase, so they
cannot import this module; ``tests/test_settings.py`` checks both rules.

The variables are read at each call, not cached, so a test (or a host) that sets one
sees its effect at the next use.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["Variable", "VARIABLES", "raw", "numba_enabled", "numba_cache_dir", "blas_threads", "fmu_src_dir",
           "table"]


@dataclass(frozen=True)
class Variable:
    """One environment variable.

    Attributes
    ----------
    name : str
        ``FLEXASE_...``.
    default : str
        What applies when it is unset or empty, in words.
    meaning : str
        What it sets (one line).
    fmu : bool
        Read by an FMU slave at run time (not by :mod:`flexase`).
    """

    name: str
    default: str
    meaning: str
    fmu: bool = False


VARIABLES: tuple[Variable, ...] = (
    Variable("FLEXASE_NUMBA", "compiled kernels when numba is installed",
             "`0` forces the numpy path of the right-hand side and the TR-BDF2 step"),
    Variable("FLEXASE_NUMBA_CACHE", "`$XDG_CACHE_HOME/flexase/numba` (or `~/.cache/flexase/numba`)",
             "folder of numba's compiled-code cache (`NUMBA_CACHE_DIR`, if set, wins)"),
    Variable("FLEXASE_BLAS_THREADS", "1", "BLAS threads of every command (`0` leaves the BLAS libraries alone)"),
    Variable("FLEXASE_MAX_FILE_MB", "4", "largest model, design or campaign file read [MiB]"),
    Variable("FLEXASE_MAX_NODES", "1000", "most nodes of a model"),
    Variable("FLEXASE_MAX_STEPS", "1000000", "most time steps of one run"),
    Variable("FLEXASE_MAX_POINTS", "1000", "most points of a sweep (airspeeds, payloads)"),
    Variable("FLEXASE_MEMORY_LIMIT_MB", "half the machine's memory", "largest memory estimate of one request [MiB]"),
    Variable("FLEXASE_FMU_SRC", "the installed package's `flexase.fmi.slaves` (the repository's `fmu_src/`)",
             "folder of the pythonfmu slave scripts the FMU build uses"),
    Variable("FLEXASE_PLANT_MODEL", "the model file inside the FMU's resources",
             "model file of a plant slave run outside an FMU (development)", fmu=True),
    Variable("FLEXASE_CONTROLLER_NPZ", "the controller file inside the FMU's resources",
             "controller file of a controller slave run outside an FMU (development)", fmu=True),
    Variable("FLEXASE_FMU_PYTHON_ENV", "the embedded interpreter's own site-packages",
             "Python environment (a venv) whose site-packages an FMU in a C/C++ host uses", fmu=True),
)
"""Every ``FLEXASE_*`` variable, in the order of the README's table."""

_NAMES = frozenset(v.name for v in VARIABLES)


def raw(name: str) -> str | None:
    """The value of the variable ``name`` with surrounding blanks stripped, or None when
    it is unset or blank.

    Raises
    ------
    KeyError
        ``name`` is not one of :data:`VARIABLES` (a bug in the caller).
    """
    if name not in _NAMES:
        raise KeyError(f"{name} is not a flexase setting")
    value = os.environ.get(name, "").strip()
    return value or None


def numba_enabled() -> bool:
    """False when ``FLEXASE_NUMBA=0``, else True (numba is then used if installed)."""
    return raw("FLEXASE_NUMBA") != "0"


def numba_cache_dir() -> str:
    """Base folder of the compiled-code cache: ``FLEXASE_NUMBA_CACHE``, else the user cache
    folder's ``flexase/numba``."""
    base = raw("FLEXASE_NUMBA_CACHE")
    if base:
        return base
    root = os.environ.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "flexase", "numba")


def blas_threads(default: int) -> int:
    """``FLEXASE_BLAS_THREADS`` if set to an integer >= 0, else ``default``."""
    value = raw("FLEXASE_BLAS_THREADS") or ""
    return int(value) if value.isdigit() else default


def fmu_src_dir() -> str | None:
    """``FLEXASE_FMU_SRC`` (folder of the slave scripts), or None when unset."""
    return raw("FLEXASE_FMU_SRC")


def child_environment(without: tuple[str, ...] = ()) -> dict[str, str]:
    """A copy of this process's environment for a child process, less the names ``without``."""
    return {k: v for k, v in os.environ.items() if k not in without}


def table() -> str:
    """The variables as a Markdown table (the README's)."""
    rows = ["| variable | default | what it sets |", "|---|---|---|"]
    for v in VARIABLES:
        where = " (read by the FMU)" if v.fmu else ""
        rows.append(f"| `{v.name}` | {v.default} | {v.meaning}{where} |")
    return "\n".join(rows)
