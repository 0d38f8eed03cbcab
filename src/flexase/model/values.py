"""Validation of values read from files and given as parameters: one set of readers
(numbers with ranges, integers, strings, names, choices, booleans, vectors, tables).

Each reader takes the value and ``where`` (the table path or parameter name used in
messages) and returns the checked value or raises :class:`Invalid`, which callers turn
into their own error (:class:`flexase.errors.ModelError` for model files,
:class:`flexase.errors.PlantError` for plant parameters).  :func:`argument` applies a reader
to an argument of an API function and raises :class:`flexase.errors.InputError` naming it.
"""

from __future__ import annotations

import math
import os

import numpy as np

from flexase.errors import InputError

__all__ = ["Invalid", "MAGNITUDE", "argument", "at", "boolean", "check_magnitudes", "check_unique", "choice",
           "file_name", "frozen", "integer", "kind", "lookup", "name", "number", "range_text", "string", "table",
           "tables", "unit", "vector"]


class Invalid(Exception):
    """One problem at a table path or parameter name."""

    def __init__(self, where: str, reason: str):
        super().__init__(where, reason)
        self.where = where
        self.reason = reason



MAGNITUDE = (1e-30, 1e30)
"""Smallest and largest magnitude of a non-zero number in a model file.  Every physical
quantity in SI units lies well inside (lengths, masses, stiffnesses of any structure);
products of ten such numbers stay inside double precision (1e-308 .. 1e308), so the
element matrices, frequencies and mode normalisations cannot underflow or overflow."""


def check_magnitudes(document, where: str = "") -> None:
    """Every finite non-zero number in a parsed model file (nested tables and arrays)
    has a magnitude within :data:`MAGNITUDE`; infinities and NaN are left to the readers.

    Raises
    ------
    Invalid
        At the first number outside, naming its table path.
    """
    low, high = MAGNITUDE
    if isinstance(document, dict):
        for key, value in document.items():
            check_magnitudes(value, at(where, str(key)))
    elif isinstance(document, list):
        for i, value in enumerate(document):
            check_magnitudes(value, f"{where}[{i}]")
    elif isinstance(document, (int, float)) and not isinstance(document, bool):
        size = abs(float(document))
        if math.isfinite(size) and size != 0.0 and not low <= size <= high:
            raise Invalid(where, f"{document:g} is outside the range of magnitudes a model file accepts "
                                 f"({low:g} to {high:g}, or 0): such a number makes the model numerically "
                                 "singular (give the quantity in SI units)")


def at(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def argument(value, name: str, reader, *args, optional: bool = False, **kwargs):
    """``reader(value, name, *args, **kwargs)`` (one of the readers here) for the argument
    ``name`` of an API function; ``None`` passes unchecked when ``optional``.

    Raises
    ------
    flexase.errors.InputError
        ``"<name> = <value>: <reason>"`` when the reader refuses the value.
    """
    if optional and value is None:
        return None
    try:
        return reader(value, name, *args, **kwargs)
    except Invalid as exc:
        shown = repr(value) if len(repr(value)) <= 60 else f"<{type(value).__name__}>"
        raise InputError(f"{name} = {shown}: {exc.reason}") from None


def kind(value) -> str:
    if value is None:
        return "None"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (np.integer, np.floating)):
        return "a number"
    if hasattr(value, "isoformat"):
        return "a date/time"
    return f"a {type(value).__name__}"


def table(value, where: str, required=(), optional=()) -> dict:
    """Check that ``value`` is a table with exactly the allowed keys."""
    if not isinstance(value, dict):
        raise Invalid(where, f"expected a table, got {kind(value)}")
    allowed = tuple(required) + tuple(optional)
    for key in value:
        if key not in allowed:
            raise Invalid(at(where, key),
                           f"unknown key '{key}' (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in value:
            raise Invalid(at(where, key), f"missing required key '{key}'")
    return value


def tables(value, where: str, nonempty: bool = False) -> list[dict]:
    """An array of tables (``[[name]]``); returns the list (items unchecked)."""
    if not isinstance(value, list):
        raise Invalid(where, f"expected an array of tables, got {kind(value)}")
    if nonempty and not value:
        raise Invalid(where, "must contain at least one entry")
    for i, item in enumerate(value):
        if not isinstance(item, dict):
            raise Invalid(f"{where}[{i}]", f"expected a table, got {kind(item)}")
    return value


def number(value, where: str, *, minimum=None, maximum=None, exclusive=False,
            allow_inf: bool = False) -> float:
    """A finite real number (``inf`` too if ``allow_inf``) within bounds.

    ``exclusive`` makes both bounds strict.
    """
    if isinstance(value, str) and allow_inf and value.strip().lower() in ("inf", "+inf"):
        value = math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise Invalid(where, f"expected a number, got {kind(value)}")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
        raise Invalid(where, f"must be a finite number (got {x})")
    low = minimum is not None and (x <= minimum if exclusive else x < minimum)
    high = maximum is not None and (x >= maximum if exclusive else x > maximum)
    if low or high:
        raise Invalid(where, range_text(minimum, maximum, exclusive) + f" (got {x:g})")
    return x


def range_text(minimum, maximum, exclusive) -> str:
    if maximum is None:
        if minimum == 0.0:
            return "must be positive" if exclusive else "must be non-negative"
        return f"must be {'>' if exclusive else '>='} {minimum:g}"
    if minimum is None:
        return f"must be {'<' if exclusive else '<='} {maximum:g}"
    brackets = "()" if exclusive else "[]"
    return f"must be in {brackets[0]}{minimum:g}, {maximum:g}{brackets[1]}"


def integer(value, where: str, minimum=None) -> int:
    """An integer (a NumPy integer too, returned as int), at least ``minimum``."""
    if isinstance(value, np.integer):
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise Invalid(where, f"expected an integer, got {kind(value)}")
    if minimum is not None and value < minimum:
        raise Invalid(where, f"must be >= {minimum} (got {value})")
    return value


def file_name(value, where: str):
    """A file name: a ``str`` or ``os.PathLike`` naming a path (not empty, no NUL character);
    returned unchanged."""
    if not isinstance(value, (str, os.PathLike)):
        raise Invalid(where, f"expected a file name (str or os.PathLike), got {kind(value)}")
    text = os.fspath(value)
    if not isinstance(text, str) or not text or "\0" in text:
        raise Invalid(where, f"not a usable file name: {text!r}")
    return value


def string(value, where: str) -> str:
    if not isinstance(value, str):
        raise Invalid(where, f"expected a string, got {kind(value)}")
    return value


def name(value, where: str) -> str:
    name = string(value, where)
    if not name.strip():
        raise Invalid(where, "must be a non-empty name")
    return name


def choice(value, where: str, choices) -> str:
    text = string(value, where)
    if text not in choices:
        raise Invalid(where, f"must be one of {', '.join(repr(c) for c in choices)} "
                              f"(got {text!r})")
    return text


def boolean(value, where: str) -> bool:
    if not isinstance(value, bool):
        raise Invalid(where, f"expected true or false, got {kind(value)}")
    return value


def vector(value, where: str, n: int = 3, nonzero: bool = False) -> np.ndarray:
    """A list of ``n`` finite numbers, as a read-only float array."""
    if not isinstance(value, list):
        raise Invalid(where, f"expected an array of {n} numbers, got {kind(value)}")
    if len(value) != n:
        raise Invalid(where, f"expected an array of {n} numbers, got {len(value)} entries")
    v = np.array([number(x, f"{where}[{i}]") for i, x in enumerate(value)])
    if nonzero and not np.any(v):
        raise Invalid(where, "must not be the zero vector")
    return frozen(v)


def frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float) + 0.0  # + 0.0 turns -0.0 into 0.0
    a.flags.writeable = False
    return a


def unit(v: np.ndarray) -> np.ndarray:
    return frozen(v / np.linalg.norm(v))


def check_unique(names: dict, name: str, where: str, kind: str) -> None:
    """Record ``name`` -> ``where`` in ``names``; fail if already present."""
    if name in names:
        raise Invalid(where, f"duplicate {kind} name '{name}' (also at {names[name]})")
    names[name] = where


def lookup(value, where: str, known, kind: str) -> str:
    """Check that ``value`` (a string) names one of ``known``; returns it."""
    text = name(value, where)
    if text not in known:
        listed = ", ".join(repr(k) for k in known) or "none"
        raise Invalid(where, f"no {kind} named '{text}' (defined: {listed})")
    return text


