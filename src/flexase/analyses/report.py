"""Result objects of the public API: dataclasses whose fields are the command-line
interface's JSON keys.

A field declared with :func:`detail` holds the objects behind the numbers (the
system, the state, the full sweep, ...) and stays out of :meth:`Report.to_dict`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Report", "detail", "jsonable"]


def detail(default=None):
    """A dataclass field kept out of :meth:`Report.to_dict` (not a JSON key)."""
    return field(default=default, repr=False, compare=False, metadata={"json": False})


def jsonable(value):
    """``value`` as plain JSON data: numpy scalars and arrays become floats and lists,
    complex numbers ``[re, im]``, tuples lists, nested reports dicts, and a non-finite
    float ``None`` (JSON has no NaN or infinity)."""
    if isinstance(value, Report):
        return value.to_dict()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (complex, np.complexfloating)):
        return [jsonable(float(value.real)), jsonable(float(value.imag))]
    return value


@dataclass
class Report:
    """Base of the API's result objects."""

    def to_dict(self) -> dict:
        """The JSON keys and values (what ``flexase <command> --json`` prints)."""
        return {f.name: jsonable(getattr(self, f.name)) for f in fields(self) if f.metadata.get("json", True)}
