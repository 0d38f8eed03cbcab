"""Connections between a plant FMU and a controller FMU, matched by variable name.

Used by the co-simulation (:mod:`flexase.fmi.cosim`) and the SSP builder (:mod:`flexase.fmi.ssp`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from flexase.errors import InputError

__all__ = ["Link", "connect_by_name", "variable_unit"]


@dataclass(frozen=True)
class Link:
    """One connection between plant and controller.

    Attributes
    ----------
    name : str
        Variable name, identical on both sides.
    unit : str
        Unit (empty if neither side declares one).
    source : {"plant", "controller"}
        ``"plant"``: plant output -> controller input; ``"controller"``: controller
        output -> plant input.
    """

    name: str
    unit: str
    source: Literal["plant", "controller"]


def variable_unit(variable) -> str:
    """Unit of an fmpy model variable (its own or its declared type's), '' if none."""
    unit = getattr(variable, "unit", None)
    if unit is None and getattr(variable, "declaredType", None) is not None:
        unit = variable.declaredType.unit
    return unit or ""


def connect_by_name(plant_md, controller_md) -> list[Link]:
    """Match plant and controller variables by name.

    Parameters
    ----------
    plant_md, controller_md : fmpy.model_description.ModelDescription

    Returns
    -------
    list of Link
        Controller inputs (in controller order, ``source="plant"``), then controller
        outputs (``source="controller"``).

    Raises
    ------
    flexase.errors.InputError
        Listing every controller input without a plant output of that name, every
        controller output without a plant input of that name, and every pair whose types
        are not both Real or whose (declared) units differ.
    """
    pvars = {v.name: v for v in plant_md.modelVariables}
    problems: list[str] = []
    links: list[Link] = []
    for direction, want_c, want_p in (("plant", "input", "output"), ("controller", "output", "input")):
        unmatched = []
        for cv in controller_md.modelVariables:
            if cv.causality != want_c:
                continue
            pv = pvars.get(cv.name)
            if pv is None or pv.causality != want_p:
                unmatched.append(cv.name)
                continue
            if cv.type != "Real" or pv.type != "Real":
                problems.append(f"{cv.name}: plant {pv.type} / controller {cv.type}, both must be Real")
                continue
            pu, cu = variable_unit(pv), variable_unit(cv)
            if pu and cu and pu != cu:
                problems.append(f"{cv.name}: unit {pu!r} in the plant but {cu!r} in the controller")
                continue
            links.append(Link(cv.name, pu or cu, direction))  # type: ignore[arg-type]
        if unmatched:
            available = sorted(v.name for v in plant_md.modelVariables if v.causality == want_p)
            problems.append(
                f"controller {want_c}s without a plant {want_p} of the same name: {unmatched} "
                f"(plant {want_p}s: {available})"
            )
    if problems:
        raise InputError("plant and controller do not connect by name:\n  " + "\n  ".join(problems))
    return links
