"""Descriptions of the plant FMU's variables (``fmu_src/FlexibleAircraft.py``) that depend on
the model: its outputs, inputs and actuator-limit parameters (name, unit, description).
Bundled in the plant FMU with the runtime (:data:`flexase.fmi.build.PLANT_RUNTIME`)."""

from __future__ import annotations

__all__ = ["input_description", "limit_parameters", "output_description"]

_RIGID_BODY = {
    "x_ref_m": "reference node position x (global, forward)",
    "y_ref_m": "reference node position y (global, port)",
    "z_ref_m": "reference node position z (global, up)",
    "pitch_deg": "reference node pitch from its undeformed frame (nose up > 0)",
    "roll_deg": "reference node roll (starboard wing down > 0)",
    "yaw_deg": "reference node yaw (nose to starboard > 0)",
    "alpha_ref_deg": "local angle of attack at the reference node, atan2(-v3, v2)",
}


def output_description(model, name: str) -> str:
    """The description of the output ``name``: a rigid-body output of the reference node
    (:data:`flexase.runtime.plant.RIGID_BODY_OUTPUTS`) or one of ``model``'s measurements.

    Raises
    ------
    KeyError
        ``name`` is neither.
    """
    if name in _RIGID_BODY:
        return _RIGID_BODY[name]
    for m in model.measurements:
        if m.name == name:
            return f"measurement: {m.quantity} at node set '{m.node_set}'"
    raise KeyError(f"no plant output {name!r}")


def input_description(name: str) -> str:
    """The description of the input ``name`` (``gust_velocity_m_s``, ``<control group>_deg``
    or ``<engine group>_N``)."""
    if name == "gust_velocity_m_s":
        return "gust intensity added to the DARPA gust or the turbulence, times the gust shape (> 0 blows up)"
    if name.endswith("_deg"):
        return f"control group '{name[:-4]}' deflection (absolute, trailing edge down > 0)"
    return f"engine group '{name[:-2]}' thrust per unit gain (absolute)"


def limit_parameters(model) -> dict[str, tuple[str, str]]:
    """The actuator-limit parameters of ``model``: name -> (unit, description)."""
    out = {}
    for g in model.control_groups:
        out[f"{g.name}_limit_deg"] = ("deg", f"deflection limit of control group '{g.name}': |deflection| <= "
                                             "limit (absolute); 0 = none")
        out[f"{g.name}_rate_limit_deg_s"] = ("deg/s", f"rate limit of control group '{g.name}'; 0 = none")
    for g in model.engine_groups:
        out[f"{g.name}_min_N"] = ("N", f"thrust range of engine group '{g.name}': lower bound (applied when "
                                       "max > min)")
        out[f"{g.name}_max_N"] = ("N", f"thrust range of engine group '{g.name}': upper bound (applied when "
                                       "max > min)")
    out["actuator_bandwidth_rad_s"] = ("rad/s", "servo bandwidth of the rate-limited control surfaces, > 0")
    return out
