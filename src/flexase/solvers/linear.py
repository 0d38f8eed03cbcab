"""Linearisation of eq. 34 about an equilibrium (paper Sec. III.A, eq. 35-36).

The linear state is ``[q1, q2, qa, Psi]`` (eq. 35) with Psi the infinitesimal
rotation of the reference node in its local frame (dp = 1/2 p (x) [0, dPsi],
Psi' = omega_ref): the rotations of the other nodes follow from q2 through
the strains, so they are not states.  The reference position is left out (it
does not feed back).  Without gravity and gusts the rotation does not feed
back either and can be dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.dynamics import kinematics as kin
from flexase.dynamics.measurements import output_matrix
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError


@dataclass(frozen=True)
class LinearModel:
    """A linearised aeroelastic model.

    Attributes
    ----------
    a : ndarray (n, n)
    b_u : ndarray (n, n_inputs)
        Control inputs (rad for control groups, N for engine groups).
    b_w : ndarray (n, n_gust)
        Gust intensities [m/s].
    state_names : list of str
    input_names, gust_names : list of str
    x0 : ndarray
        The full nonlinear state of the equilibrium.
    rotations : bool
        True if the Psi states are included.
    """

    a: np.ndarray
    b_u: np.ndarray
    b_w: np.ndarray
    state_names: list
    input_names: list
    gust_names: list
    x0: np.ndarray
    rotations: bool

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``a`` [1/s], sorted by imaginary then real part."""
        lam = np.linalg.eigvals(self.a)
        return lam[np.lexsort((lam.real, lam.imag))]

    def to_statespace(self, c=None, d=None, output_names=None):
        """A ``control.StateSpace`` with inputs [u, w] and outputs ``c`` (default:
        every state)."""
        import control  # python-control (slow to import) only for a state-space model; the plant FMU never asks

        n = len(self.a)
        b = np.hstack([self.b_u, self.b_w])
        c = np.eye(n) if c is None else np.asarray(c)
        d = np.zeros((c.shape[0], b.shape[1])) if d is None else np.asarray(d)
        outputs = output_names or (self.state_names if c.shape[0] == n else None)
        return control.ss(self.a, b, c, d, states=self.state_names,
                          inputs=list(self.input_names) + list(self.gust_names),
                          outputs=outputs)


def linearise(system: AeroelasticSystem, x0: np.ndarray, u0=None, w0=None,
              rotations: bool | None = None) -> LinearModel:
    """Linear model of ``system`` about the equilibrium ``x0`` (inputs ``u0``,
    gusts ``w0``).

    Parameters
    ----------
    rotations : bool, optional
        Keep the nodal rotations Psi; default True when gravity or gusts
        make them feed back.

    Raises
    ------
    flexase.errors.InputError
        If ``x0`` is not an equilibrium (|f(x0)| large relative to its terms).
    """
    lay = system.layout
    if rotations is None:
        rotations = system.gravity > 0.0 or len(system.gust_shapes) > 0
    f0, jx, ju, jw = system.rhs_and_jacobian(x0, u0, w0)
    dyn = np.arange(lay.q1.start, lay.qa.stop)
    scale = max(1.0, np.abs(jx[dyn][:, dyn] @ x0[dyn]).max())
    residual = np.abs(f0[dyn]).max()
    if residual > 1e-6 * scale:
        raise InputError(f"linearise: x0 is not an equilibrium (max |dq/dt| = {residual:.3g})")
    names = ([f"q1_{j + 1}" for j in range(lay.n_modes)]
             + [f"q2_{system.modes.elastic[j] + 1}" for j in range(lay.n_elastic)]
             + [f"qa_{lag + 1}_{k + 1}" for lag in range(lay.n_lag) for k in range(lay.n_aero)])
    if not rotations:
        a = jx[np.ix_(dyn, dyn)]
        return LinearModel(a, ju[dyn], jw[dyn], names, _input_names(system),
                           [g.name for g in system.gust_shapes], x0, False)
    quat = x0[lay.quat]
    _, d_w = kin.quat_rate_jacobians(quat, np.zeros(3))  # dp = d_w dPsi
    nd = len(dyn)
    a = np.zeros((nd + 3, nd + 3))
    a[:nd, :nd] = jx[np.ix_(dyn, dyn)]
    a[:nd, nd:] = jx[dyn, lay.quat] @ d_w
    a[nd:, :lay.n_modes] = system.modes.phi1[:, system.reference_node, 3:].T  # Psi' = omega_ref
    b_u = np.vstack([ju[dyn], np.zeros((3, ju.shape[1]))])
    b_w = np.vstack([jw[dyn], np.zeros((3, jw.shape[1]))])
    names += ["Psi1", "Psi2", "Psi3"]
    return LinearModel(a, b_u, b_w, names, _input_names(system),
                       [g.name for g in system.gust_shapes], x0, True)


def _input_names(system):
    return [f"{c}_rad" for c in system.control_names] + [f"{e}_N" for e in system.engine_names]


def aircraft_statespace(system: AeroelasticSystem, x0: np.ndarray, u0=None):
    """The linear model of eq. 36 as a ``control.StateSpace`` with named signals.

    States [q1, q2, qa, Psi] (``LinearModel.state_names``); inputs the control
    groups [rad], the engine groups [N] and the gust intensities [m/s]
    (``<name>_rad``, ``<name>_N``, gust shape names); outputs the model's
    measurements (e.g. ``v2_mid, v3_mid, M2_mid, Psi1_mid``), deviations from
    the equilibrium in SI units.
    """
    linear = linearise(system, x0, u0, rotations=True)
    c, names = output_matrix(system, linear)
    return linear.to_statespace(c=c, output_names=names)
