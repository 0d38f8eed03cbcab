"""Eq. 34 from the coupling tensors Gamma1, Gamma2, H1, H2, H3 (eq. 25-27).

:class:`TensorSystem` is the reference path: the same system as
:class:`flexase.dynamics.system.AeroelasticSystem` with the structural and
aerodynamic quadratic terms contracted from precomputed tensors instead of
evaluated point by point.  It is O(N^3) per evaluation and exists to check
the nodal path and to expose the paper's analysis objects (Table 5).

It is computed apart from the nodal path, numba or not: its right-hand
side, Jacobian and trajectories never run the compiled kernels of
:mod:`flexase.dynamics.kernels` (a ``TensorSystem`` is always built with
``compiled=False``); it shares with the nodal path's numpy code only the
deformed shape, gravity, the gust field and the kinematics of the reference
node, and contracts the structural (Gamma1, Gamma2, Gamma3) and aerodynamic
(H1, H2, H3) quadratic terms from the tensors.

Tensors (Na = aerodynamic basis size, N plus the freestream mode if any):

    H1_jkl    = sum_s w_s phi1_j^T rho b A1(phi1a_k) phi1a_l            (N, Na, Na)
    H2_jklm   = sum_s w_s phi1_j^T rho b A2 phi1a_k 2A_l b_l kappa^T phi1a_m (N, Na, n_lag, Na)
    H3_c,jkl  = sum_s w_s delta_cs phi1_j^T rho b A3(phi1a_k) phi1a_l     (n_c, N, Na, Na)

so that eta_aero = H1 q* q* + V H2 q* qa + sum_c u_c H3_c q* q*.
"""

from __future__ import annotations

import numpy as np

from flexase.aero import strip as aero
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError
from flexase.modal.couplings import coupling_tensors


def _quadratic(t: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_kl t_jkl a_k b_l (the reshape-and-matvec form: fast)."""
    return t.reshape(t.shape[0], -1) @ np.outer(a, b).ravel()


class TensorSystem(AeroelasticSystem):
    """The aeroelastic system of eq. 34 evaluated from coupling tensors.

    Same parameters as :class:`AeroelasticSystem` but ``compiled``: the tensor
    path is numpy only (``compiled=True`` raises :class:`~flexase.errors.InputError`).
    Building the tensors costs O(N^3 n_points) time and O(N^3) memory (N = 300:
    about 1.5 GB).
    """

    def __init__(self, structure, modes, **kwargs):
        if kwargs.pop("compiled", None):
            raise InputError("TensorSystem is the numpy reference path: compiled=True does not apply")
        super().__init__(structure, modes, compiled=False, **kwargs)
        self.tensors = coupling_tensors(self.structural_modes)
        self.h1 = self.h2 = self.h3 = None
        if self.layout_strips is not None:
            self._build_aero_tensors()

    def _build_aero_tensors(self):
        s = self.layout_strips
        st = s.strips
        n = self.layout.n_modes
        basis = self.phi1_aero  # (Na, S, 6)
        na = len(basis)
        weighted = (self.phi1_strips * st.width[None, :, None]).reshape(n, -1)  # (N, 6S)
        rho_b = st.rho * st.b[:, None, None]
        h1 = np.empty((n, na, na))
        h3 = np.empty((len(self.control_names), n, na, na))
        for k in range(na):
            a1 = aero.A1_matrix(basis[k], st) * rho_b  # (S, 6, 6)
            a3 = aero.A3_matrix(basis[k], st) * rho_b
            f1 = np.einsum("sab,lsb->lsa", a1, basis)  # (Na, S, 6)
            h1[:, k, :] = weighted @ f1.reshape(na, -1).T
            f3 = np.einsum("sab,lsb->lsa", a3, basis)
            for c in range(len(self.control_names)):
                wc = (self.phi1_strips * (st.width * s.control_map[c])[None, :, None]).reshape(n, -1)
                h3[c, :, k, :] = wc @ f3.reshape(na, -1).T
        a2 = np.einsum("sab,ksb->ksa", aero.A2_matrix(st) * rho_b, basis)  # (Na, S, 6)
        per_strip = np.einsum("jsa,ksa->jks", self.phi1_strips * st.width[None, :, None], a2)  # (N, Na, S)
        lagw = aero.lag_weights(st)
        self.h1 = h1
        self.h2 = np.einsum("jks,l,ms->jklm", per_strip, lagw, self.kappa_phi)
        self.h3 = h3

    def rhs(self, x, u=None, w=None):
        """dx/dt (size,) of eq. 34 from the tensors (see :meth:`AeroelasticSystem.rhs`)."""
        return self._evaluate(x, u, w, jacobian=False)[0]

    def jacobian(self, x, u=None, w=None):
        """(df/dx, df/du, df/dw) from the tensors (see :meth:`AeroelasticSystem.jacobian`)."""
        return self._evaluate(x, u, w, jacobian=True)[1:]

    def rhs_and_jacobian(self, x, u=None, w=None):
        """(dx/dt, df/dx, df/du, df/dw) of one evaluation from the tensors."""
        return self._evaluate(x, u, w, jacobian=True)

    def _modal_terms(self, q1, q2, qstar, qa, u, shape, quat, jacobian, gauss=None):
        """The modal rates and Jacobian blocks of
        :meth:`AeroelasticSystem._modal_terms`, from the tensors."""
        dq1, dq2, j11, j12, j21, j22, _ = self.structural_terms(q1, q2, jacobian)
        eta_g, deta_g = self.gravity_terms(shape, quat, jacobian)
        dq1 = dq1 + eta_g
        blocks = {"q1_q1": j11, "q1_q2": j12, "q2_q1": j21, "q2_q2": j22, "gravity": deta_g} if jacobian else None
        if self.layout_strips is not None:
            qs = self.aero_amplitudes(q1) if qstar is None else qstar
            eta, deta_dqs, deta_dqa, deta_du = self.aero_terms(qs, qa, u, jacobian)
            dq1 = dq1 + eta
            if jacobian:
                blocks.update(eta_qstar=deta_dqs, eta_qa=deta_dqa, eta_u=deta_du)
        return dq1, dq2, blocks

    def structural_terms(self, q1, q2, jacobian):
        ct = self.tensors
        n = self.layout.n_modes
        q1a = self.aero_amplitudes(q1) if self.freestream else q1
        dq1, dq2 = ct.rates(q1a, q2)
        if not jacobian:
            return dq1[:n], dq2, None, None, None, None, None
        g1, g2, g3 = ct.gamma1[:n], ct.gamma2[:n], ct.gamma3
        j11 = -(g1 @ q1a + np.einsum("jkl,k->jl", g1, q1a))[:, :n]
        j12 = ct.lambda1[:n] - (g2 @ q2 + np.einsum("jkl,k->jl", g2, q2))
        j21 = (ct.lambda2 + g3 @ q2)[:, :n]
        j22 = np.einsum("jkl,k->jl", g3, q1a)
        return dq1[:n], dq2, j11, j12, j21, j22, None

    def aero_terms(self, qstar, qa, u, jacobian):
        nc = len(self.control_names)
        v = self.airspeed
        qa_flat = qa.ravel()
        h2 = self.h2.reshape(self.h2.shape[0], self.h2.shape[1], -1)  # (N, Na, n_lag*Na)
        eta = _quadratic(self.h1, qstar, qstar) + v * _quadratic(h2, qstar, qa_flat)
        for c in range(nc):
            eta += u[c] * _quadratic(self.h3[c], qstar, qstar)
        if not jacobian:
            return eta, None, None, None
        deta_dqs = self.h1 @ qstar + np.einsum("jkl,k->jl", self.h1, qstar) + v * (h2 @ qa_flat)
        for c in range(nc):
            deta_dqs += u[c] * (self.h3[c] @ qstar + np.einsum("jkl,k->jl", self.h3[c], qstar))
        deta_dqa = v * np.einsum("jkl,k->jl", h2, qstar)
        deta_du = np.column_stack([_quadratic(self.h3[c], qstar, qstar) for c in range(nc)]) \
            if nc else np.zeros((len(eta), 0))
        return eta, deta_dqs, deta_dqa, deta_du
