"""Linear stability about a trim and identification of the phugoid.

The phugoid is picked by its mode shape: of all oscillatory eigenvectors of
the linear model (eq. 36), the one in which the forward-velocity rigid-body
mode carries the largest share of the modal amplitudes |q1|^2 + |q2|^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.errors import SolverError, TrimFailed
from flexase.dynamics.system import AeroelasticSystem
from flexase.solvers.linear import LinearModel, linearise
from flexase.solvers.trim import TrimResult

UNSTABLE = 1e-6
"""Real parts above this [1/s] count as unstable (the integrator-like zero
eigenvalues of the rotation states sit at round-off)."""

FORWARD_MODE = 1
"""Index of the forward-translation rigid-body mode (paper's mode 2)."""


@dataclass(frozen=True)
class Phugoid:
    """The phugoid eigenvalue and its shape measure."""

    eigenvalue: complex
    participation: float

    @property
    def frequency_rad_s(self) -> float:
        return float(abs(self.eigenvalue))

    @property
    def damping_ratio(self) -> float:
        return float(-self.eigenvalue.real / abs(self.eigenvalue))

    def as_dict(self) -> dict:
        return {"real": float(self.eigenvalue.real), "imag": float(self.eigenvalue.imag),
                "frequency_rad_s": self.frequency_rad_s, "damping_ratio": self.damping_ratio,
                "forward_velocity_participation": float(self.participation)}


@dataclass(frozen=True)
class StabilityResult:
    """Eigen-analysis of a linear model about a trim."""

    eigenvalues: np.ndarray
    phugoid: Phugoid
    unstable: bool
    linear: LinearModel
    trim: TrimResult


def find_phugoid(system: AeroelasticSystem, linear: LinearModel, eigenvalues=None, vectors=None) -> Phugoid:
    """The oscillatory mode with the largest forward-velocity participation."""
    if eigenvalues is None:
        eigenvalues, vectors = np.linalg.eig(linear.a)
    lay = system.layout
    nq = lay.n_modes + lay.n_elastic
    # Oscillatory, and not a repeated lag pole split by round-off (those have
    # imaginary parts ~1e-7 and eigenvectors of pure lag states).
    amp_all = np.abs(vectors) ** 2
    q_share = amp_all[:nq].sum(axis=0) / amp_all.sum(axis=0)
    osc = np.flatnonzero((eigenvalues.imag > 1e-6 * np.maximum(1.0, np.abs(eigenvalues)))
                         & (q_share > 1e-3))
    if len(osc) == 0:
        raise SolverError("the linear model has no oscillatory mode")
    amp = amp_all[:nq, osc]
    share = amp[FORWARD_MODE] / amp.sum(axis=0)
    best = osc[int(np.argmax(share))]
    return Phugoid(complex(eigenvalues[best]), float(share.max()))


def stability(system: AeroelasticSystem, trim_result: TrimResult) -> StabilityResult:
    """Linearise ``system`` about ``trim_result`` and analyse its eigenvalues.

    Raises
    ------
    flexase.errors.TrimFailed
        If the trim did not converge.
    flexase.errors.SolverError
        If the linear model has no oscillatory mode (no phugoid).
    """
    if not trim_result.converged:
        raise TrimFailed(f"stability: the trim did not converge ({trim_result.message})")
    linear = linearise(system, trim_result.state, trim_result.inputs)
    lam, vec = np.linalg.eig(linear.a)
    phugoid = find_phugoid(system, linear, lam, vec)
    order = np.lexsort((lam.imag, lam.real))
    return StabilityResult(lam[order], phugoid, bool(np.any(lam.real > UNSTABLE)), linear, trim_result)
