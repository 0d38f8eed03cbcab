"""flexase: nonlinear modal aeroservoelastic analysis of very flexible aircraft.

Geometrically-nonlinear intrinsic beam equations projected on linear normal modes,
coupled with 2-D unsteady strip aerodynamics, gravity, thrust and gusts (Wang, Wynn &
Palacios).  SI units throughout; user-facing angles in degrees with ``_deg`` in the name.

The API for scripts and notebooks (each analysis returns a result object whose fields
are the keys of ``flexase <command> --json``; ``.to_dict()`` gives them)::

    import flexase
    wing = flexase.load_model("models/flying_wing.toml")
    trim = flexase.trim(wing, payload_kg=227.0)           # TrimReport: alpha_deg, flap_deg, ...
    st = flexase.stability(wing, payload_kg=227.0)        # StabilityReport: phugoid, eigenvalues
    design = flexase.design_hinf(wing, out="out/design")  # DesignReport + controller.npz

========================  ===========================================================
``load_model``            read and validate a model file (:mod:`flexase.model`)
``modes``                 natural frequencies (:mod:`flexase.analyses.structural`)
``static``                nonlinear static deflection of a clamped model
``flutter``               p-method flutter sweep (:mod:`flexase.analyses.flutter`)
``trim``                  level-flight trim (:mod:`flexase.analyses.flight`)
``stability``             linear stability about the trim, the phugoid
``linearise``             the linear model about the trim (eq. 36)
``simulate``              open-loop nonlinear response to a flap pulse
``design_hinf``           H-infinity design and reduction checks (:mod:`flexase.analyses.design`)
``AircraftPlant``         the stepping plant behind the plant FMU (:mod:`flexase.runtime.plant`)
``Gust``                  a gust: shape, u_g_m_s, t_g_s, gust_start_s (:mod:`flexase.params`)
``PlantParameters``       the plant's parameters, names, units, ranges (:mod:`flexase.params`)
``cosimulate``            closed-loop co-simulation of the two FMUs (:mod:`flexase.fmi.cosim`)
========================  ===========================================================

Errors derive from :class:`flexase.errors.FlexaseError` (bad input: ``InputError``,
e.g. ``ModelError``; solver failures: ``SolverError``, e.g. ``TrimFailed``).

Names are imported on first use, so importing :mod:`flexase` (or only its runtime
part, as the plant FMU does) does not pull in the analyses, fmpy or matplotlib.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    "load_model": "flexase.model",
    "ModelError": "flexase.errors",
    "FlexaseError": "flexase.errors",
    "InputError": "flexase.errors",
    "SolverError": "flexase.errors",
    "TrimFailed": "flexase.errors",
    "modes": "flexase.analyses.structural",
    "static": "flexase.analyses.structural",
    "flutter": "flexase.analyses.flutter",
    "trim": "flexase.analyses.flight",
    "stability": "flexase.analyses.flight",
    "linearise": "flexase.analyses.flight",
    "simulate": "flexase.analyses.flight",
    "design_hinf": "flexase.analyses.design",
    "AircraftPlant": "flexase.runtime.plant",
    "Gust": "flexase.params",
    "PlantParameters": "flexase.params",
    "cosimulate": "flexase.fmi.cosim",
}

__all__ = sorted(_API)


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'flexase' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
