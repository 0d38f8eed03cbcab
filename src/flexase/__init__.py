"""flexase: nonlinear modal aeroservoelastic analysis of very flexible aircraft.

Geometrically-nonlinear intrinsic beam equations projected on linear normal
modes, coupled with 2-D unsteady strip aerodynamics, gravity, thrust and gusts
(Wang, Wynn & Palacios).  SI units throughout; user-facing angles in degrees.
"""

from flexase.errors import ModelError
from flexase.model import load_model

__all__ = ["ModelError", "load_model"]
__version__ = "0.1.0"
