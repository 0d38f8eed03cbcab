"""The assembled nonlinear modal aeroelastic system (paper eq. 34).

States ``x = [q1 (N), q2 (Ne), qa (n_lag * Na), p (4), r (3)]``: modal
velocities, modal internal forces, modal aerodynamic lag states (eq. 21-22),
and the orientation quaternion and position of the reference node.  Inputs
``u = [control-group deflections (rad), engine-group thrusts (N)]`` and gust
intensities ``w`` [m/s] (one per gust shape).

    q1' = Lambda1 q2 - Gamma1(q1, q1) - Gamma2(q2, q2)
          + eta_aero(q1*, qa, delta) + eta_gravity(T) + eta_thrust(f_T)
    q2' = Lambda2 q1 + Gamma3(q1, q2)
    qa_j' = q1* - V (b_j / b) qa_j
    p' = 1/2 p (x) [0, omega_ref],   r' = T_ref v_ref

The orientation and position of every other node follow from the strains
(eq. 5, :func:`flexase.structure.recovery.integrate_strains`) from the
reference node: the paper allows either recovery; integrating every node's
orientation in time (eq. 4) is not consistent with a truncated basis at a
trim (the modal velocity field of a deformed aircraft in steady flight has
small spurious rotation rates), whereas the strain path makes gravity,
gust geometry and the trim use one and the same deformed shape.

For a clamped model in an airstream the velocity basis is augmented with one
prescribed "freestream" mode, a forward rigid-body translation whose
amplitude is held at V (the paper's treatment of the Goland wing): the wing
moves forward through still air.  It enters every quadratic term (Gamma1 and
Gamma3 carry the rotation of the freestream with the deforming sections,
which is where the aerodynamic stiffness of twist comes from) and the
aerodynamics, but has no equation of its own, and it does not move the nodes.  q1* = q1 + Q1g(T, r) w is the modal
velocity relative to the air: the local gust field -T^T v_g of each shape,
fitted on the aerodynamic strips in the least-squares sense (eq. 31-32).

V in the lag terms is the constant reference airspeed of the flight
condition (the paper's V_inf).

This module is the nodal path: every quadratic term is a quadrature over
nodes, Gauss points or strips.  :mod:`flexase.dynamics.tensor_form` gives the
same right-hand side and Jacobian from the coupling tensors.  With numba
installed the right-hand side (without Jacobian) and the deformed shape
(without derivatives) run on the compiled loops of
:mod:`flexase.dynamics.kernels` (``compiled=False`` or ``FLEXASE_NUMBA=0``:
numpy); both give the same numbers to round-off.  The kernels read the system
through one public structure, :attr:`AeroelasticSystem.kernel_arrays`
(:class:`flexase.dynamics.kernel_arrays.KernelArrays`).
"""

from __future__ import annotations

from collections import OrderedDict
from functools import cached_property

import numpy as np

from flexase.aero import strip as aero
from flexase.aero.gust import GustShape
from flexase.aero.pointwise import StripKernel
from flexase.aero.surfaces import StripLayout, build_strips
from flexase.dynamics import kinematics as kin
from flexase.dynamics.compiled import CompiledRates
from flexase.dynamics.freestream import with_freestream
from flexase.dynamics.kernel_arrays import KernelArrays, kernel_arrays_of
from flexase.dynamics.layout import StateLayout
from flexase.errors import InputError, ModelError
from flexase.modal.couplings import NodalCouplings
from flexase.structure import Structure
from flexase.structure.fem import skew
from flexase.structure.modes import IntrinsicModes
from flexase.structure.recovery import DeformedShape, integrate_strains, traversal


class AeroelasticSystem:
    """Right-hand side f(x, u, w) of eq. 34 and its analytic Jacobian.

    Parameters
    ----------
    structure : Structure
    modes : IntrinsicModes
        The modal basis (rigid-body modes first for a free-flying model).
    airspeed, air_density, gravity : float, optional
        Override the model's flight condition [m/s, kg/m^3, m/s^2].
    gust_shapes : sequence of GustShape
        Fixed spatial gust distributions; ``w`` gives their intensities.
    aerodynamics : bool
        False drops the aerodynamic forces and lag states.
    reference_node : int, optional
        Node about which gust shapes are centred (default: the first node of
        node set ``midspan`` if the model has one, else node 0).
    compiled : bool, optional
        Evaluate the right-hand side (without Jacobian) and the deformed
        shape (without derivatives) with the numba kernels of
        :mod:`flexase.dynamics.kernels`; default: when numba is installed and
        not disabled by ``FLEXASE_NUMBA=0``.  False: the numpy path.
        The same numbers either way (to round-off).

    Raises
    ------
    flexase.errors.InputError
        ``compiled=True`` without numba (or with ``FLEXASE_NUMBA=0``); an airspeed
        argument that is not positive with aerodynamics (a model's own:
        :class:`~flexase.errors.ModelError`).

    Notes
    -----
    :meth:`shape` keeps the last :attr:`shape_cache_size` deformed shapes
    (keyed by q2, attitude and position; their arrays are read-only), since
    the right-hand side, the measurements and the gust field of one state all
    need the same shape.
    """

    shape_cache_size = 4

    def __init__(self, structure: Structure, modes: IntrinsicModes, *, airspeed=None,
                 air_density=None, gravity=None, gust_shapes=(), aerodynamics=True,
                 reference_node=None, compiled: bool | None = None):
        model = structure.model
        flight = model.flight
        self.structure = structure
        self.modes = modes
        self.airspeed = float(flight.airspeed if airspeed is None else airspeed)
        self.air_density = float(flight.air_density if air_density is None else air_density)
        self.gravity = float(flight.gravity if gravity is None else gravity)
        self.gust_shapes = tuple(gust_shapes)
        self._shapes = OrderedDict()
        mesh = structure.mesh
        n, ne, nn = modes.n_modes, modes.n_elastic, mesh.n_nodes
        if reference_node is None:
            if model.boundary == "clamped":
                reference_node = mesh.node(model.clamped[0])
            elif "midspan" in model.node_sets:
                reference_node = mesh.node(model.node_sets["midspan"][0])
            else:
                reference_node = 0
        self.reference_node = int(reference_node)
        self._path = traversal(mesh, self.reference_node)
        self._unit_strain_mean = np.einsum("eab,jegb->jea", modes.compliance, modes.phi2) / 2.0  # (Ne, E, 6)

        self.layout_strips: StripLayout | None = None
        if aerodynamics and self.air_density > 0.0:
            self.layout_strips = build_strips(model, mesh, self.air_density)
        self.freestream = self.layout_strips is not None and not structure.fe.free and self.airspeed > 0.0
        if self.layout_strips is not None and self.airspeed <= 0.0:
            reason = "aerodynamics needs a positive airspeed (or air_density_kg_m3 = 0)"
            if airspeed is None:
                raise ModelError(model.path, "flight.airspeed_m_s", reason)
            raise InputError(f"airspeed = {airspeed!r}: {reason}")
        s = self.layout_strips
        n_lag = s.strips.n_lag if s is not None else 0
        n_aero = (n + int(self.freestream)) if s is not None else 0
        self.layout = StateLayout(n, ne, n_lag, n_aero, nn)

        self.omega_e = modes.omega[modes.elastic]
        self.control_names = tuple(g.name for g in model.control_groups)
        self.engine_names = tuple(g.name for g in model.engine_groups)
        self.n_inputs = len(self.control_names) + len(self.engine_names)

        # Gravity: eta_g = sum_n (phi1_n^T M_n[:, :3]) T_n^T g0.
        self._phi_mass = np.einsum("jna,nab->jnb", modes.phi1, modes.nodal_mass[:, :, :3])
        self.g0 = np.array([0.0, 0.0, -self.gravity])
        # Thrust: follower forces, modal load per unit group input.
        thrust = np.zeros((n, len(self.engine_names)))
        engines = {e.name: e for e in model.engines}
        for c, group in enumerate(model.engine_groups):
            for name, gain in group.parts:
                node = mesh.node(engines[name].node)
                local = mesh.node_frames[node].T @ np.asarray(engines[name].direction, float)
                thrust[:, c] += gain * modes.phi1[:, node, :3] @ local
        self.thrust_matrix = thrust

        self.structural_modes = with_freestream(structure, modes) if self.freestream else modes
        self._couplings = NodalCouplings(self.structural_modes)
        self._mass_translation = np.ascontiguousarray(modes.nodal_mass[:, :, :3])  # (nodes, 6, 3)
        if s is not None:
            st = s.strips
            rot6 = np.zeros((s.n, 6, 6))
            rot6[:, :3, :3] = rot6[:, 3:, 3:] = s.rotation
            self.phi1_strips = np.ascontiguousarray(
                np.einsum("sab,jsb->jsa", rot6, modes.phi1[:, s.nodes]))  # (N, S, 6) strip axes
            basis = self.phi1_strips
            # Strip axes in global components (undeformed): node frame @ rotation^T.
            self.strip_frames = np.einsum("sij,skj->sik", mesh.node_frames[s.nodes], s.rotation)
            if self.freestream:
                frames = self.strip_frames
                unit = np.zeros((s.n, 6))
                unit[:, :3] = np.einsum("sia,i->sa", frames, np.array([1.0, 0.0, 0.0]))
                basis = np.concatenate([basis, unit[None]], axis=0)
            self.phi1_aero = np.ascontiguousarray(basis)  # (Na, S, 6)
            self._phi1_strips_flat = self.phi1_strips.reshape(n, -1)
            self._phi1_aero_flat = self.phi1_aero.reshape(len(basis), -1)
            self.kappa_phi = np.einsum("sk,msk->ms", aero.kappa(st), basis)  # (Na, S)
            self.lag_rates = np.asarray(st.lag_b) * self.airspeed / s.semi_chord  # (n_lag,)
            # Least-squares fit on the components the strip theory uses (v2, v3, w1),
            # weighted by the strip widths; the other components are left free.
            used = [1, 2, 3]
            weights = np.sqrt(st.width)
            fit = (self.phi1_strips[:, :, used] * weights[None, :, None]).reshape(n, -1).T  # (3S, N)
            pinv = (np.linalg.pinv(fit, rcond=1e-10) * np.repeat(weights, len(used))[None, :]).reshape(
                n, s.n, len(used))
            full = np.zeros((n, s.n, 6))
            full[:, :, used] = pinv
            self._gust_fit = full.reshape(n, -1)
            self._gust_fit_v = np.ascontiguousarray(full[:, :, :3].reshape(n, -1))  # on -T^T v_g
            self._strip_kernel = StripKernel(s, self.airspeed, nn)
            # strip components v2, v3, w1 of the modes, point by point (S, 3, N), (S, 3, Na)
            self._strip_modes = np.ascontiguousarray(self.phi1_strips[:, :, 1:4].transpose(1, 2, 0))
            self._strip_aero_modes = np.ascontiguousarray(self.phi1_aero[:, :, 1:4].transpose(1, 2, 0))
        self._compiled = None
        if compiled is None or compiled:
            self._compiled = CompiledRates.of(self)
            if compiled and self._compiled is None:
                raise InputError("compiled=True needs numba (and FLEXASE_NUMBA not 0)")

    @property
    def compiled(self) -> bool:
        """True when the right-hand side runs on the numba kernels."""
        return self._compiled is not None

    @cached_property
    def kernel_arrays(self) -> KernelArrays:
        """The arrays the compiled kernels read (:class:`~flexase.dynamics.kernel_arrays.KernelArrays`)."""
        return kernel_arrays_of(self, self._path, self._mass_translation, getattr(self, "_strip_kernel", None),
                                getattr(self, "_gust_fit_v", None))

    # ------------------------------------------------------------------ helpers
    @property
    def strips(self):
        return None if self.layout_strips is None else self.layout_strips.strips

    def split(self, x: np.ndarray):
        """(q1, q2, qa (n_lag, Na), quat (4,), pos (3,)) views of x."""
        lay = self.layout
        return (x[lay.q1], x[lay.q2], x[lay.qa].reshape(lay.n_lag, lay.n_aero),
                x[lay.quat], x[lay.pos])

    def state_index(self, name: str) -> int:
        """Index in the state vector of a modal amplitude named as the linear
        model names it (:func:`flexase.solvers.linear.linearise`): ``"q1_j"`` or
        ``"q2_j"``, j the 1-based mode number (rigid-body modes first).

        Raises
        ------
        flexase.errors.InputError
            If the name is not of that form, j is out of range, or a ``q2``
            is asked of a rigid-body mode.
        """
        lay = self.layout
        kind, _, number = str(name).partition("_")
        if kind not in ("q1", "q2") or not number.isdigit() or not 1 <= int(number) <= lay.n_modes:
            raise InputError(f"{name!r}: expected q1_<j> or q2_<j> with 1 <= j <= {lay.n_modes}")
        j = int(number) - 1
        if kind == "q1":
            return lay.q1.start + j
        elastic = [int(e) for e in self.modes.elastic]
        if j not in elastic:
            raise InputError(f"{name!r}: mode {j + 1} is a rigid-body mode and has no q2")
        return lay.q2.start + elastic.index(j)

    def shape(self, x: np.ndarray, derivatives: bool = False, strain=None, store: bool = True) -> DeformedShape:
        """Deformed positions and orientations of all nodes for state ``x``
        (eq. 5 from the reference node's pose), optionally with their
        derivatives with respect to q2.  ``strain`` (n_elements, 2, 6): the
        Gauss-point strains of the state's q2, if already at hand.  ``store``
        False: a shape not in the cache is not added to it (a reader that must
        not change what the right-hand side finds there)."""
        _, q2, _, quat, pos = self.split(np.asarray(x, float))
        key = (q2.tobytes(), quat.tobytes(), pos.tobytes())
        cached = self._shapes.get(key) if self.shape_cache_size > 0 else None
        if cached is not None and (cached.dpsi_dq2 is not None or not derivatives or not self.layout.n_elastic):
            if store:
                self._shapes.move_to_end(key)
            return cached
        mesh = self.structure.mesh
        if self._compiled is not None and not derivatives:
            shape = DeformedShape(*self._compiled.shape(q2, quat, pos)[:2])
        elif not self.layout.n_elastic:
            mean = np.zeros((mesh.n_elements, 6))
        elif strain is not None:
            mean = 0.5 * (strain[:, 0] + strain[:, 1])
        else:
            mean = np.tensordot(q2, self._unit_strain_mean, axes=(0, 0))
        if self._compiled is None or derivatives:
            shape = integrate_strains(mesh, None, self.reference_node, root_position=pos,
                                      root_rotation=kin.matrix_from_quat(quat), steps=self._path, strain_mean=mean,
                                      dstrain_mean=self._unit_strain_mean if derivatives and self.layout.n_elastic
                                      else None)
        for array in (shape.positions, shape.rotations, shape.dpsi_dq2, shape.dpos_dq2):
            if array is not None:
                array.setflags(write=False)
        if self.shape_cache_size > 0 and store:
            self._shapes[key] = shape
            self._shapes.move_to_end(key)
            while len(self._shapes) > self.shape_cache_size:
                self._shapes.popitem(last=False)
        return shape

    def initial_state(self, q1=None, q2=None) -> np.ndarray:
        """Undeformed reference pose (or the shape of ``q2``); for a free-flying
        model flying forward at the airspeed (forward rigid-body mode); lag
        states at their steady values."""
        lay = self.layout
        x = np.zeros(lay.size)
        mesh = self.structure.mesh
        if q1 is None:
            q1 = np.zeros(lay.n_modes)
            if self.structure.fe.free:
                q1[1] = self.airspeed * np.sqrt(self.structure.fe.total_mass)
        x[lay.q1] = q1
        if q2 is not None:
            x[lay.q2] = q2
        ref = self.reference_node
        x[lay.quat] = kin.quat_from_matrix(mesh.node_frames[ref])
        x[lay.pos] = mesh.positions[ref]
        if lay.n_lag:
            x[lay.qa] = self.steady_lag(x[lay.q1]).ravel()
        return x

    def steady_lag(self, q1: np.ndarray, q1g: np.ndarray | None = None) -> np.ndarray:
        """Lag states (n_lag, Na) stationary for constant q1 (and gust q1g)."""
        qa = self.aero_amplitudes(q1, q1g)
        return qa[None, :] / self.lag_rates[:, None]

    def aero_amplitudes(self, q1: np.ndarray, q1g: np.ndarray | None = None) -> np.ndarray:
        """Amplitudes (Na,) of the aerodynamic basis: the modal velocities q1 (N,)
        relative to the air (plus the gust's modal velocity q1g (N,), if given),
        followed by the freestream mode's amplitude (the airspeed [m/s]) when the
        model has one."""
        qs = q1 if q1g is None else q1 + q1g
        if self.freestream:
            qs = np.concatenate([qs, [self.airspeed]])
        return qs

    def control_deflections(self, u: np.ndarray) -> np.ndarray:
        """Flap deflection of every strip (S,) [rad] for inputs u."""
        nc = len(self.control_names)
        if self.layout_strips is None or nc == 0:
            return np.zeros(0 if self.layout_strips is None else self.layout_strips.n)
        return self.layout_strips.control_map.T @ u[:nc]

    def gust_matrix(self, shape: DeformedShape, quat: np.ndarray, derivatives: bool = False):
        """Q1g (N, n_gust): modal velocity per unit gust intensity (eq. 32).

        The gust shapes are evaluated at the strip positions relative to the
        reference node.  With ``derivatives``, also dQ1g/dq2 (N, n_gust, Ne)
        and dQ1g/dquat (N, n_gust, 4) (quaternion of the reference node)."""
        s = self.layout_strips
        n = self.layout.n_modes
        ng = len(self.gust_shapes)
        if s is None or ng == 0:
            return np.zeros((n, ng)), None, None
        nodes = s.nodes
        ref = self.reference_node
        rel = shape.positions[nodes] - shape.positions[ref]
        t = shape.rotations[nodes] @ np.swapaxes(s.rotation, -1, -2)  # strip axes -> global
        fields = np.stack([shape_i.field(rel) for shape_i in self.gust_shapes])  # (n_gust, S, 3) global
        local = -np.einsum("sai,gsa->gsi", t, fields)  # -T^T v_g per shape
        q = (local.reshape(ng, -1) @ self._gust_fit_v.T).T
        if not derivatives:
            return q, None, None
        ne = self.layout.n_elastic
        d_q2 = np.zeros((n, ng, ne))
        d_quat = np.zeros((n, ng, 4))
        fit = self._gust_fit_v.reshape(n, s.n, 3)
        t_ref = shape.rotations[ref]
        dt_ref = kin.matrix_quat_derivative(quat)  # (3, 3, 4)
        rel_local = rel @ t_ref  # positions in the reference frame
        # T_s = T_ref (T_ref^T T_s): dT_s/dq = dT_ref/dq (T_ref^T T_s)
        dt_s = np.einsum("abk,sbc->sack", dt_ref, np.einsum("ba,sbc->sac", t_ref, t))
        drel = np.einsum("abk,sb->sak", dt_ref, rel_local)  # (S, 3, 4)
        if ne:
            dpsi = s.rotation @ shape.dpsi_dq2[nodes]  # rotation of the strip (node psi -> strip axes)
            dpos = shape.dpos_dq2[nodes] - shape.dpos_dq2[ref][None]
        for i, shape_i in enumerate(self.gust_shapes):
            grad = _shape_gradient(shape_i, rel)  # (S, 3 vg, 3 r)
            dlocal_drel = -np.einsum("sai,sab->sib", t, grad)
            if ne:
                dloc = skew(local[i]) @ dpsi + dlocal_drel @ dpos
                d_q2[:, i] = fit.reshape(n, -1) @ dloc.reshape(-1, ne)
            dloc_q = -np.einsum("saik,sa->sik", dt_s, fields[i]) + dlocal_drel @ drel
            d_quat[:, i] = fit.reshape(n, -1) @ dloc_q.reshape(-1, 4)
        return q, d_q2, d_quat

    # ------------------------------------------------------------- rhs (nodal)
    def rhs(self, x: np.ndarray, u: np.ndarray | None = None, w: np.ndarray | None = None) -> np.ndarray:
        """dx/dt (size,) of eq. 34 by the nodal path.

        Parameters
        ----------
        x : ndarray, shape (layout.size,)
        u : ndarray, shape (n_inputs,), optional
            Control deflections [rad] then engine-group thrusts [N].
        w : ndarray, shape (n_gust,), optional
            Gust intensities [m/s].
        """
        if self._compiled is not None:
            return self._compiled.rhs(x, u, w)
        return self._evaluate(x, u, w, jacobian=False)[0]

    def jacobian(self, x, u=None, w=None):
        """(df/dx (size, size), df/du (size, n_inputs), df/dw (size, n_gust))."""
        return self._evaluate(x, u, w, jacobian=True)[1:]

    def rhs_and_jacobian(self, x, u=None, w=None):
        """(dx/dt, df/dx, df/du, df/dw) of one evaluation (see :meth:`rhs`, :meth:`jacobian`)."""
        return self._evaluate(x, u, w, jacobian=True)

    # ------------------------------------------------------ modal load terms
    def gravity_terms(self, shape: DeformedShape, quat: np.ndarray, jacobian: bool = False):
        """Modal gravity load (eq. 28) of a deformed shape.

        Parameters
        ----------
        shape : DeformedShape
            From :meth:`shape` (with ``derivatives`` if ``jacobian``).
        quat : ndarray (4,)
            Attitude quaternion of the reference node (the state's).
        jacobian : bool

        Returns
        -------
        eta_g (N,) [modal force], and with ``jacobian`` d eta_g / dx
        (N, state size), non-zero in the q2 and quaternion columns (else None).
        """
        lay = self.layout
        n, ne = lay.n_modes, lay.n_elastic
        rot = shape.rotations
        local_g = np.einsum("nai,a->ni", rot, self.g0)
        phi_mass = self._phi_mass.reshape(n, -1)
        eta = phi_mass @ local_g.ravel()
        if not jacobian:
            return eta, None
        jac = np.zeros((n, lay.size))
        # d(T_n^T g0) = skew(T_n^T g0) dpsi_n; T_n = T_ref (T_ref^T T_n).
        if ne:
            dlocal = np.einsum("nik,nke->nie", skew(local_g), shape.dpsi_dq2)
            jac[:, lay.q2] = phi_mass @ dlocal.reshape(-1, ne)
        dg_ref = np.einsum("abk,a->bk", kin.matrix_quat_derivative(quat), self.g0)  # d(T_ref^T g)/dq (3, 4)
        rel_t = np.einsum("nab,ac->nbc", rot, rot[self.reference_node])  # T_n^T T_ref
        jac[:, lay.quat] = phi_mass @ np.einsum("nbc,ck->nbk", rel_t, dg_ref).reshape(-1, 4)
        return eta, jac

    def _modal_terms(self, q1, q2, qstar, qa, u, shape, quat, jacobian, gauss=None):
        """q1' and q2' of the structure, gravity and aerodynamics (nodal path:
        every load is gathered at the nodes and projected on phi1 once);
        ``qstar`` (Na,) the aerodynamic amplitudes, None when they are the
        structure's own (no gust); ``gauss`` the (x2, strain) Gauss-point
        values of q2 if already at hand.

        Returns
        -------
        dq1 (N,), dq2 (Ne,) and, with ``jacobian``, a dict of blocks: ``q1_q1``
        (N, N), ``q1_q2`` (N, Ne), ``q2_q1`` (Ne, N), ``q2_q2`` (Ne, Ne) of the
        structure, ``gravity`` (N, size), ``eta_qstar`` (N, Na), ``eta_qa``
        (N, n_lag Na), ``eta_u`` (N, n_controls) of the loads (else None).
        """
        modes = self.structural_modes
        couplings = self._couplings
        n = self.layout.n_modes
        q1a = self.aero_amplitudes(q1) if self.freestream else q1
        x2g, strain = couplings.strains(q2) if gauss is None else gauss
        s = self.layout_strips
        if s is not None and qstar is not None:
            both = couplings.velocities(np.stack([q1a, qstar]))
            x1n, x1n_air = both[0], both[1]
        else:
            x1n = x1n_air = couplings.velocities(q1a)
        load, gamma3 = couplings.loads(x1n, x2g, strain)
        load = self._gravity_nodal(shape) - load
        if s is not None:
            kernel = self._strip_kernel
            x_strip = kernel.velocities(x1n_air)
            lam = (qa @ self.kappa_phi).T  # (S, n_lag)
            delta = self.control_deflections(u)
            load += kernel.nodal(kernel.loads(x_strip, lam, delta))
        dq1 = couplings.phi1[:n] @ load.ravel()
        dq1[modes.elastic] -= self.omega_e * q2
        dq2 = self.omega_e * q1a[modes.elastic] + gamma3
        if not jacobian:
            return dq1, dq2, None
        field = couplings.field(q1a, q2)
        j11, j12, j21, j22 = couplings.jacobian_blocks(field, n)
        j12 = -j12
        j12[modes.elastic, np.arange(len(q2))] -= self.omega_e
        j21 = j21.copy()
        j21[np.arange(len(q2)), modes.elastic] += self.omega_e
        blocks = {"q1_q1": -j11, "q1_q2": j12, "q2_q1": j21, "q2_q2": j22,
                  "gravity": self.gravity_terms(shape, quat, jacobian=True)[1]}
        if s is not None:
            d_x, d_lam, d_delta = kernel.jacobians(x_strip, lam, delta)
            ps = self._strip_modes.reshape(-1, n).T  # (N, 3S)
            blocks["eta_qstar"] = ps @ (d_x @ self._strip_aero_modes).reshape(ps.shape[1], -1)
            blocks["eta_qa"] = np.concatenate([
                ps @ (d_lam[:, :, lag, None] * self.kappa_phi.T[:, None, :]).reshape(ps.shape[1], -1)
                for lag in range(d_lam.shape[2])], axis=1)
            blocks["eta_u"] = ps @ (d_delta[:, :, None] * s.control_map.T[:, None, :]).reshape(ps.shape[1], -1)
        return dq1, dq2, blocks

    def _gravity_nodal(self, shape: DeformedShape) -> np.ndarray:
        """Nodal loads (n_nodes, 6) of gravity: M_n [T_n^T g0; 0] (eq. 28)."""
        local_g = self.g0 @ shape.rotations  # (nodes, 3) = T_n^T g0
        return np.einsum("nab,nb->na", self._mass_translation, local_g)

    # --------------------------------------------------------------- assembly
    def _evaluate(self, x, u, w, jacobian):
        lay = self.layout
        modes = self.modes
        n, ne = lay.n_modes, lay.n_elastic
        ref = self.reference_node
        u = np.zeros(self.n_inputs) if u is None else np.asarray(u, float)
        w = np.zeros(len(self.gust_shapes)) if w is None else np.asarray(w, float)
        x = np.asarray(x, float)
        q1, q2, qa, quat, pos = self.split(x)
        gauss = self._couplings.strains(q2)  # x2 and strains at the Gauss points
        shape = self.shape(x, derivatives=jacobian, strain=gauss[1] if ne else None)
        rot = shape.rotations
        dx = np.empty(lay.size)
        s = self.layout_strips
        qstar = q1g = None
        if s is not None:
            gusting = jacobian or np.any(w != 0.0)
            q1g, dq1g_dq2, dq1g_dquat = (self.gust_matrix(shape, quat, derivatives=jacobian) if gusting
                                         else (None, None, None))
            qstar = self.aero_amplitudes(q1, None if q1g is None else q1g @ w)
            dx[lay.qa] = (qstar[None, :] - self.lag_rates[:, None] * qa).ravel()
        gust_moves_air = q1g is not None and np.any(w != 0.0)
        dq1, dq2, blocks = self._modal_terms(q1, q2, qstar if gust_moves_air else None, qa, u, shape, quat,
                                             jacobian, gauss)
        nc = len(self.control_names)
        dx[lay.q1] = dq1 + self.thrust_matrix @ u[nc:]
        dx[lay.q2] = dq2
        v_ref = modes.phi1[:, ref, :3].T @ q1  # the structure's own motion
        w_ref = modes.phi1[:, ref, 3:].T @ q1
        t_ref = rot[ref]
        dx[lay.quat] = kin.quat_rate(quat, w_ref)
        dx[lay.pos] = t_ref @ v_ref
        if not jacobian:
            return dx, None, None, None

        # ---------------------------------------------------------- Jacobian
        size = lay.size
        jx = np.zeros((size, size))
        ju = np.zeros((size, self.n_inputs))
        jw = np.zeros((size, len(w)))
        i1, i2, ia, iq, ir = lay.q1, lay.q2, lay.qa, lay.quat, lay.pos
        jx[i1, i1], jx[i1, i2], jx[i2, i1], jx[i2, i2] = (blocks["q1_q1"], blocks["q1_q2"],
                                                          blocks["q2_q1"], blocks["q2_q2"])
        deta_g = blocks["gravity"]
        jx[i1, i2] += deta_g[:, i2]
        jx[i1, iq] = deta_g[:, iq]
        dt_ref = kin.matrix_quat_derivative(quat)  # (3, 3, 4)
        ju[i1, nc:] = self.thrust_matrix
        # Kinematics of the reference node.
        d_p, d_w = kin.quat_rate_jacobians(quat, w_ref)
        jx[iq, iq] = d_p
        jx[iq, i1] = d_w @ modes.phi1[:, ref, 3:].T
        jx[ir, i1] = t_ref @ modes.phi1[:, ref, :3].T
        jx[ir, iq] = np.einsum("abk,b->ak", dt_ref, v_ref)
        if s is None:
            return dx, jx, ju, jw
        na = lay.n_aero
        deta_dqs = blocks["eta_qstar"]
        jx[i1, i1] += deta_dqs[:, :n]
        jx[i1, ia] = blocks["eta_qa"]
        ju[i1, :nc] = blocks["eta_u"]
        lag_block = np.zeros((lay.n_lag, na, n))
        lag_block[:, np.arange(n), np.arange(n)] = 1.0
        jx[ia, i1] = lag_block.reshape(-1, n)
        jx[ia, ia] = np.diag(np.repeat(-self.lag_rates, na))
        if len(w):
            # q1* = q1 + Q1g(shape, T_ref) w: through the instantaneous and lag terms.
            lag_rows = lay.qa.start + (np.arange(lay.n_lag)[:, None] * na + np.arange(n)[None, :]).ravel()
            jw[i1] = deta_dqs[:, :n] @ q1g
            jw[lag_rows] = np.tile(q1g, (lay.n_lag, 1))
            for cols, g in ((i2, np.einsum("jie,i->je", dq1g_dq2, w) if ne else None),
                            (iq, np.einsum("jik,i->jk", dq1g_dquat, w))):
                if g is None:
                    continue
                jx[i1, cols] += deta_dqs[:, :n] @ g
                for lag in range(lay.n_lag):
                    jx[lay.qa.start + lag * na + np.arange(n), cols] += g
        return dx, jx, ju, jw


def _shape_gradient(shape: GustShape, rel: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """d v_g / d r (S, 3, 3) by central differences of the shape function."""
    grad = np.zeros(rel.shape + (3,))
    for b in range(3):
        step = np.zeros(3)
        step[b] = h
        grad[:, :, b] = (shape.field(rel + step) - shape.field(rel - step)) / (2 * h)
    return grad
