"""Model files: the schema (:mod:`flexase.model.schema`), the validating loader
(:mod:`flexase.model.loader`) and the value readers shared with the plant parameters
(:mod:`flexase.model.values`)."""

from flexase.errors import ModelError
from flexase.model.loader import as_model, flight_override, load_model, with_payload
from flexase.model.schema import (QUANTITIES, AeroSurface, Airfoil, Beam, ControlGroup, Engine, EngineGroup,
                                  Flight, Measurement, Model, NodeRef, Payload, PointMass, RigidElement, Section,
                                  Segment, StaticLoad)

__all__ = ["QUANTITIES", "AeroSurface", "Airfoil", "Beam", "ControlGroup", "Engine", "EngineGroup", "Flight",
           "Measurement", "Model", "ModelError", "NodeRef", "Payload", "PointMass", "RigidElement", "Section",
           "Segment", "StaticLoad", "as_model", "flight_override", "load_model", "with_payload"]
