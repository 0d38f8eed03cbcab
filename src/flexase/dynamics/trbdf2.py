"""Coefficients of the TR-BDF2 scheme (Bank et al. 1985; Hosea & Shampine 1996).

One step of size ``h`` takes a trapezoidal stage to ``t + GAMMA h`` and a BDF2
stage to ``t + h``; both solve ``z - STAGE h f(z) = c`` (same iteration matrix
``I - STAGE h J``), the BDF2 stage with ``c = W1 z_gamma - W0 x``.  Used by the
Python step of :mod:`flexase.dynamics.integrate` and compiled into the numba step of
:mod:`flexase.dynamics.step_kernel` (this file is part of the compiled-code cache key).
"""

from __future__ import annotations

import math

GAMMA = 2.0 - math.sqrt(2.0)
"""Intermediate-stage fraction of the step."""
STAGE = GAMMA / 2.0
"""Stage coefficient d: both stages solve with ``I - d h J``."""
W1 = 1.0 / (GAMMA * (2.0 - GAMMA))
"""Weight of the intermediate stage in the BDF2 stage's constant."""
W0 = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
"""Weight of the step's start in the BDF2 stage's constant."""
LTE_CONSTANT = (-3 * GAMMA**2 + 4 * GAMMA - 2) / (12 * (2 - GAMMA))
"""Local error constant: error = C h^3 x''' (about -0.0404)."""
