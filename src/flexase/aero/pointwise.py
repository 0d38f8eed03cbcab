"""Strip loads of eq. 16 evaluated from nodal velocities with coefficients
prepared once (the fast path of :class:`flexase.dynamics.system.AeroelasticSystem`).

Only three components of a strip's velocity and load enter strip theory:
``v2, v3, w1`` and ``F2, F3, M1`` (:mod:`flexase.aero.strip`).  With
``x = [v2, v3, w1]`` of a strip, its load per unit span times its width is

    f = C_x (x outer x) + delta C_d (x outer x) + (lam . 2 A_j b_j) C_l x,

where ``C_x`` and ``C_d`` (3, 9) hold ``rho b width`` times the coefficients of
A1 and A3 (eq. 17, 19) and ``C_l`` (3, 3) those of ``V_inf A2`` (eq. 18).  A
strip's velocity is its node's intrinsic velocity turned into the strip axes,
and its load goes back to the node by the transposed turn, so the modal
projections of the aerodynamics are the structure's own (one product with
phi1 for every nodal load).
"""

from __future__ import annotations

import numpy as np

from flexase.aero import strip as aero
from flexase.aero.surfaces import StripLayout

USED = slice(1, 4)
"""The strip components that strip theory uses: v2, v3, w1 (loads F2, F3, M1)."""


class StripKernel:
    """Strip loads and their derivatives from nodal velocities.

    Parameters
    ----------
    layout : StripLayout
    airspeed : float
        Reference airspeed V_inf of the lag terms [m/s].
    n_nodes : int
    """

    def __init__(self, layout: StripLayout, airspeed: float, n_nodes: int):
        st = layout.strips
        s = layout.n
        self.nodes = np.asarray(layout.nodes)
        self.n_strips = s
        # Node components (6) -> strip components v2, v3, w1 (3): rows 1..3 of diag(R, R).
        turn = np.zeros((s, 3, 6))
        turn[:, 0, :3] = layout.rotation[:, 1]
        turn[:, 1, :3] = layout.rotation[:, 2]
        turn[:, 2, 3:] = layout.rotation[:, 0]
        self.turn = turn
        scale = (st.rho * st.b * st.width)[:, None, None]
        used = [1, 2, 3]
        t1 = aero.A1_tensor(st)[:, used][:, :, used][:, :, :, used]  # (S, i, m, k)
        t3 = aero.A3_tensor(st)[:, used][:, :, used][:, :, :, used]
        self.quadratic = np.ascontiguousarray((t1 * scale[..., None]).reshape(s, 3, 9))
        self.control = np.ascontiguousarray((t3 * scale[..., None]).reshape(s, 3, 9))
        self.lag = airspeed * aero.A2_matrix(st)[:, used][:, :, used] * scale  # (S, 3, 3)
        self.lag_weights = aero.lag_weights(st)
        # Strips -> nodes (a node carries several half-strips at a kink).
        self.scatter = np.zeros((n_nodes, s))
        self.scatter[self.nodes, np.arange(s)] = 1.0

    def velocities(self, x1_nodes: np.ndarray) -> np.ndarray:
        """[v2, v3, w1] (S, 3) of every strip from nodal x1 (n_nodes, 6)."""
        return np.einsum("sab,sb->sa", self.turn, x1_nodes[self.nodes])

    def loads(self, x: np.ndarray, lam: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """Width-weighted loads [F2, F3, M1] (S, 3) [N, N m] for strip velocities
        x (S, 3), lag states lam (S, n_lag) and flap deflections delta (S,) [rad]."""
        outer = (x[:, :, None] * x[:, None, :]).reshape(self.n_strips, 9)
        coef = self.quadratic + delta[:, None, None] * self.control
        gain = lam @ self.lag_weights
        return (np.einsum("sij,sj->si", coef, outer)
                + np.einsum("sij,sj->si", self.lag, x) * gain[:, None])

    def nodal(self, f: np.ndarray) -> np.ndarray:
        """Nodal loads (n_nodes, 6) of strip loads (S, 3): the transposed turn."""
        return self.scatter @ np.einsum("sai,sa->si", self.turn, f)

    def jacobians(self, x: np.ndarray, lam: np.ndarray, delta: np.ndarray):
        """d f/d x (S, 3, 3), d f/d lam (S, 3, n_lag), d f/d delta (S, 3) of :meth:`loads`."""
        s = self.n_strips
        coef = (self.quadratic + delta[:, None, None] * self.control).reshape(s, 3, 3, 3)
        gain = lam @ self.lag_weights
        d_x = (np.einsum("simk,sk->sim", coef, x) + np.einsum("simk,sm->sik", coef, x)
               + self.lag * gain[:, None, None])
        d_lam = np.einsum("sij,sj->si", self.lag, x)[:, :, None] * self.lag_weights[None, None, :]
        outer = (x[:, :, None] * x[:, None, :]).reshape(s, 9)
        d_delta = np.einsum("sij,sj->si", self.control, outer)
        return d_x, d_lam, d_delta
