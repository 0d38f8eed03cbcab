"""Trim of a free-flying aircraft in steady level flight (paper Sec. IV.B.2).

Unknowns: the modal velocities q1 (the steady velocity field of the deformed
aircraft, rigid and elastic parts), the modal forces q2 (the deformation),
the pitch attitude alpha of the reference node, the thrust of the
``thrust_symmetric`` group and the deflection of the ``flap_symmetric`` group
(or the first engine/control groups).  The lag states are at their steady
values, qa_j = q1* / (b_j V / b), and the nodal orientations follow from the
deformation by integrating the strains (eq. 5) from the reference node.

Equations: q1' = 0 and q2' = 0 of eq. 34, and three flight conditions at the
reference node: inertial velocity (V, 0, 0) (level flight at the airspeed) and
no pitch rate.  Antisymmetric rigid-body modes are held at zero (their
equations vanish by symmetry).  Newton's method with the analytic Jacobian
(system Jacobian + the derivative of the nodal orientations through the
strain integration), a backtracking line search, and a continuation in
gravity when a direct solve fails.  A trim that does not converge is
reported as such, never returned as if it had; nor is a solution outside the model's range
of validity (:data:`flexase.dynamics.envelope.DEFAULT_ENVELOPE`: a strip's angle of attack
beyond 15 deg, a pitch or roll beyond 60 deg), which the equations admit but which means
nothing.  Angles are reported wrapped to (-180, 180] deg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexase.dynamics import kinematics as kin
from flexase.dynamics.envelope import DEFAULT_ENVELOPE, OUTSIDE, violation
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import InputError, TrimFailed
from flexase.solvers.newton import newton
from flexase.structure.recovery import integrate_strains, traversal

EY = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class TrimResult:
    """A trimmed state.

    Attributes
    ----------
    state : ndarray (system.layout.size,)
        Full nonlinear state (positions from the strain integration, the
        reference node at its undeformed position).
    inputs : ndarray (system.n_inputs,)
        Control inputs [rad] and engine-group thrusts [N] of the trim.
    unknowns : ndarray
        The trim unknowns (free q1, q2, pitch, thrust, flap): a start for
        :func:`trim` on a neighbouring condition with the same modes.
    converged : bool
    message : str
    iterations : int
    alpha_deg : float
        Local angle of attack at the reference node [deg].
    pitch_deg : float
        Pitch attitude of the reference node [deg].
    thrust_per_engine_N : float
        The trim value of the thrust group input (thrust of each engine with
        gain 1) [N].
    thrust_N : float
        Total thrust of all engines [N].
    flap_deg : float
    tip_deflection_m : float
        Vertical displacement of node set ``tip`` relative to the reference node [m].
    """

    state: np.ndarray
    inputs: np.ndarray
    unknowns: np.ndarray
    converged: bool
    message: str
    iterations: int
    alpha_deg: float
    pitch_deg: float
    thrust_per_engine_N: float
    thrust_N: float
    flap_deg: float
    tip_deflection_m: float


def _rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def body_alpha_deg(system: AeroelasticSystem, x: np.ndarray) -> float:
    """Angle of attack [deg] at the reference node: of its velocity in the
    aircraft's body axes (the global axes turned with the node), positive
    with the air coming from below."""
    lay = system.layout
    ref = system.reference_node
    t_ref = kin.matrix_from_quat(x[lay.quat])
    turn = t_ref @ system.structure.mesh.node_frames[ref].T  # undeformed -> current
    v_body = turn.T @ (t_ref @ (system.modes.phi1[:, ref, :3].T @ x[lay.q1]))
    return float(np.degrees(np.arctan2(-v_body[2], v_body[0])))


class TrimProblem:
    """Residual and Jacobian of the level-flight trim equations."""

    def __init__(self, system: AeroelasticSystem, thrust_group: str | None = None,
                 flap_group: str | None = None, gravity_scale: float = 1.0):
        structure = system.structure
        if not structure.fe.free:
            raise InputError("trim needs a free-flying model (boundary = \"free\")")
        if system.layout_strips is None:
            raise InputError("trim needs aerodynamic surfaces and a positive air density")
        if not system.engine_names or not system.control_names:
            raise InputError("trim needs at least one engine group and one control group")
        self.system = system
        self.thrust_index = len(system.control_names) + (
            system.engine_names.index(thrust_group) if thrust_group else
            (system.engine_names.index("thrust_symmetric") if "thrust_symmetric" in system.engine_names else 0))
        self.flap_index = (system.control_names.index(flap_group) if flap_group else
                           (system.control_names.index("flap_symmetric")
                            if "flap_symmetric" in system.control_names else 0))
        modes = system.modes
        lay = system.layout
        sym = modes.modes.symmetry
        rigid = modes.modes.rigid
        # Free velocity unknowns: every mode except antisymmetric rigid-body ones.
        if np.any(sym != 0):
            self.free_q1 = np.flatnonzero(~(rigid & (sym == -1)))
        else:
            self.free_q1 = np.arange(lay.n_modes)
        self.root = system.reference_node
        mesh = structure.mesh
        self.steps = traversal(mesh, self.root)
        self.unit_strain = np.einsum("eab,jegb->jega", modes.compliance, modes.phi2)
        self.gravity_scale = gravity_scale
        self.n_unknowns = len(self.free_q1) + lay.n_elastic + 3
        self.speed = system.airspeed

    def unpack(self, z):
        nq = len(self.free_q1)
        lay = self.system.layout
        q1 = np.zeros(lay.n_modes)
        q1[self.free_q1] = z[:nq]
        q2 = z[nq:nq + lay.n_elastic]
        alpha, thrust, flap = z[-3:]
        return q1, q2, alpha, thrust, flap

    def build(self, z, with_shape: bool = True):
        """Full state, inputs and (if asked, else None) the deformed shape for unknowns ``z``."""
        system = self.system
        lay = system.layout
        mesh = system.structure.mesh
        q1, q2, alpha, thrust, flap = self.unpack(z)
        t_ref = _rotation_y(-alpha) @ mesh.node_frames[self.root]
        shape = None
        if with_shape:
            strain = np.tensordot(q2, self.unit_strain, axes=(0, 0)) if lay.n_elastic else \
                np.zeros((mesh.n_elements, 2, 6))
            shape = integrate_strains(mesh, strain, self.root, root_rotation=t_ref, steps=self.steps)
        x = np.zeros(lay.size)
        x[lay.q1] = q1
        x[lay.q2] = q2
        x[lay.qa] = system.steady_lag(q1).ravel()
        x[lay.quat] = kin.quat_from_matrix(t_ref)
        x[lay.pos] = mesh.positions[self.root]
        u = np.zeros(system.n_inputs)
        u[self.thrust_index] = thrust
        u[self.flap_index] = flap
        return x, u, shape, t_ref

    def residual(self, z, jacobian=True):
        system = self.system
        lay = system.layout
        modes = system.modes
        x, u, _, t_ref = self.build(z, with_shape=False)
        scaled = self.gravity_scale != 1.0
        if scaled:
            g_saved = system.g0
            system.g0 = g_saved * self.gravity_scale
        try:
            if jacobian:
                f, *jac = system.rhs_and_jacobian(x, u)
            else:
                f, jac = system.rhs(x, u), None
        finally:
            if scaled:
                system.g0 = g_saved
        ref = self.root
        v_ref = modes.phi1[:, ref, :3].T @ x[lay.q1]
        w_ref = modes.phi1[:, ref, 3:].T @ x[lay.q1]
        velocity = t_ref @ v_ref
        res = np.concatenate([f[lay.q1][self.free_q1], f[lay.q2],
                              [velocity[0] - self.speed, velocity[2], EY @ (t_ref @ w_ref)]])
        if not jacobian:
            return res, None
        jx, ju, _ = jac
        nq = len(self.free_q1)
        ne = lay.n_elastic
        rows = np.concatenate([lay.q1.start + self.free_q1, np.arange(lay.q2.start, lay.q2.stop)])
        j = np.zeros((len(res), self.n_unknowns))
        # d/d q1 (with the steady lag states qa_j = q1a / rate_j)
        dq1 = jx[np.ix_(rows, lay.q1.start + self.free_q1)].copy()
        na = lay.n_aero
        for lag, rate in enumerate(system.lag_rates):
            cols = lay.qa.start + lag * na + self.free_q1
            dq1 += jx[np.ix_(rows, cols)] / rate
        j[:nq + ne, :nq] = dq1
        # d/d q2 (the system Jacobian includes the strain-integrated orientations)
        if ne:
            j[:nq + ne, nq:nq + ne] = jx[np.ix_(rows, np.arange(lay.q2.start, lay.q2.stop))]
        # d/d alpha: the reference node turns about global y by -d alpha.
        _, d_w = kin.quat_rate_jacobians(x[lay.quat], np.zeros(3))
        dpsi_alpha = -t_ref.T @ EY
        j[:nq + ne, -3] = jx[rows, lay.quat] @ (d_w @ dpsi_alpha)
        j[:nq + ne, -2] = ju[rows, self.thrust_index]
        j[:nq + ne, -1] = ju[rows, self.flap_index]
        # Flight conditions.
        j[nq + ne, :nq] = (t_ref @ modes.phi1[:, ref, :3].T)[0, self.free_q1]
        j[nq + ne + 1, :nq] = (t_ref @ modes.phi1[:, ref, :3].T)[2, self.free_q1]
        j[nq + ne + 2, :nq] = (EY @ t_ref @ modes.phi1[:, ref, 3:].T)[self.free_q1]
        dvel = np.cross(-EY, velocity)
        j[nq + ne, -3] = dvel[0]
        j[nq + ne + 1, -3] = dvel[2]
        return res, j

    def initial_guess(self):
        """Rigid-aircraft estimate: lift = weight, thrust = drag, flap from the
        pitching moment of the aerofoils about the aerodynamic centre."""
        system = self.system
        st = system.layout_strips.strips
        mass = system.structure.fe.total_mass
        q = 0.5 * st.rho * self.speed**2
        lifting = st.cl_alpha > 0
        cla_area = np.sum((st.cl_alpha * 2 * st.b * st.width)[lifting])
        weight = mass * system.gravity * self.gravity_scale
        flap_area = np.sum(st.cm_delta * (2 * st.b) ** 2 * st.width * system.layout_strips.control_map[self.flap_index])
        cm_area = np.sum(st.cm0 * (2 * st.b) ** 2 * st.width)
        flap = -cm_area / flap_area if flap_area else 0.0
        cld_area = np.sum(st.cl_delta * 2 * st.b * st.width * system.layout_strips.control_map[self.flap_index])
        alpha = (weight / q - cld_area * flap) / cla_area
        drag = q * np.sum(st.cd0 * 2 * st.b * st.width)
        thrust_gain = np.abs(system.thrust_matrix[1, self.thrust_index - len(system.control_names)])
        per_unit = thrust_gain * np.sqrt(mass)  # total thrust per unit input
        z = np.zeros(self.n_unknowns)
        nq = len(self.free_q1)
        q1 = np.zeros(system.layout.n_modes)
        q1[1] = self.speed * np.cos(alpha) * np.sqrt(mass)
        q1[2] = -self.speed * np.sin(alpha) * np.sqrt(mass)
        z[:nq] = q1[self.free_q1]
        z[-3:] = alpha, drag / per_unit, flap
        return z


def _newton(problem: TrimProblem, z, tol, max_iterations):
    return newton(problem.residual, z, tol, max_iterations)


def trim(system: AeroelasticSystem, *, tol: float = 1e-8, max_iterations: int = 40,
         thrust_group: str | None = None, flap_group: str | None = None,
         initial: np.ndarray | None = None) -> TrimResult:
    """Trim ``system`` in steady level flight at its airspeed.

    Parameters
    ----------
    system : AeroelasticSystem
        A free-flying aircraft with gravity, aerodynamics, engines and controls.
    tol : float
        Convergence: max |residual| (in the units of q1', q2' [sqrt(kg) m/s^2]
        and of the flight conditions [m/s, rad/s]).
    thrust_group, flap_group : str, optional
        Trim inputs (default ``thrust_symmetric`` and ``flap_symmetric``).
    initial : ndarray, optional
        Unknowns to start from (e.g. a neighbouring trim's ``TrimProblem``
        vector); default the rigid-aircraft estimate.

    Returns
    -------
    TrimResult
        ``converged`` False with a message when Newton fails, also after a
        continuation in gravity from 0 to 1.
    """
    problem = TrimProblem(system, thrust_group, flap_group)
    z0 = problem.initial_guess() if initial is None else np.array(initial, float)
    z, ok, its, norm = _newton(problem, z0, tol, max_iterations)
    total = its
    message = "converged"
    if not ok:
        # Continuation in gravity: from a lightly loaded aircraft up to full weight.
        z = z0.copy()
        done = 0.0
        increment = 0.25
        while done < 1.0 and increment > 1.0 / 256:
            target = min(1.0, done + increment)
            problem.gravity_scale = target
            z_try, ok_step, its, norm = _newton(problem, z if done else problem.initial_guess(), tol,
                                                max_iterations)
            total += its
            if ok_step:
                z, done = z_try, target
                increment = min(2 * increment, 1.0)
            else:
                increment *= 0.5
        problem.gravity_scale = 1.0
        ok = done >= 1.0
        message = "converged (gravity continuation)" if ok else \
            f"trim did not converge (residual {norm:.3g}; continuation reached {done:.3g} g)"
    if ok:
        # The antisymmetric rigid-body equations were left out by symmetry; an
        # asymmetric engine or control layout would leave them unbalanced.
        x, u, _, _ = problem.build(z, with_shape=False)
        rates = system.rhs(x, u)[system.layout.q1]
        dropped = np.setdiff1d(np.arange(system.layout.n_modes), problem.free_q1)
        if len(dropped):
            worst = float(np.abs(rates[dropped]).max())
            if worst > max(1e3 * tol, 1e-6 * np.abs(rates).max()):
                ok = False
                message = (f"trim did not converge: the aircraft is not symmetric (antisymmetric "
                           f"rigid-body rates up to {worst:.3g} at the symmetric trim: check the "
                           f"engine and control groups)")
    if ok:
        x, _, _, _ = problem.build(z, with_shape=False)
        outside = violation(system, x, None, DEFAULT_ENVELOPE)
        if outside is not None:
            ok = False
            message = f"trim failed: the solution is {OUTSIDE}: {outside}"
    return _result(problem, z, ok, message, total)


def wrap_deg(angle_deg: float) -> float:
    """``angle_deg`` [deg] wrapped to (-180, 180]."""
    wrapped = math.fmod(float(angle_deg), 360.0)
    if wrapped > 180.0:
        wrapped -= 360.0
    elif wrapped <= -180.0:
        wrapped += 360.0
    return wrapped


def _result(problem: TrimProblem, z, converged, message, iterations) -> TrimResult:
    system = problem.system
    x, u, shape, t_ref = problem.build(z)
    ref = problem.root
    alpha_local = body_alpha_deg(system, x)
    structure = system.structure
    model = structure.model
    tip = 0.0
    if "tip" in model.node_sets:
        node = structure.mesh.node(model.node_sets["tip"][0])
        undeformed = structure.mesh.positions[node] - structure.mesh.positions[ref]
        deformed = shape.positions[node] - shape.positions[ref]
        tip = float(deformed[2] - undeformed[2])
    thrust = u[problem.thrust_index]
    group = model.engine_groups[problem.thrust_index - len(system.control_names)]
    engine_gains = sum(gain for _, gain in group.parts)
    return TrimResult(state=x, inputs=u, unknowns=np.array(z), converged=bool(converged), message=message,
                      iterations=iterations, alpha_deg=alpha_local,
                      pitch_deg=wrap_deg(np.degrees(z[-3])), thrust_per_engine_N=float(thrust),
                      thrust_N=float(thrust * engine_gains), flap_deg=wrap_deg(np.degrees(u[problem.flap_index])),
                      tip_deflection_m=tip)


def trimmed_aircraft(structure, n_modes: int, gust_shapes=()) -> tuple[AeroelasticSystem, TrimResult]:
    """The free-flying aircraft of ``structure`` on its lowest ``n_modes``
    modes (6 rigid-body + symmetric elastic), with ``gust_shapes``, trimmed.

    Returns
    -------
    (AeroelasticSystem, TrimResult)

    Raises
    ------
    TrimFailed
        If the trim does not converge (the message names the model).
    """
    system = AeroelasticSystem(structure, structure.intrinsic(n_modes, symmetric_only=True),
                               gust_shapes=list(gust_shapes))
    result = trim(system)
    if not result.converged:
        raise TrimFailed(f"{structure.model.name}: trim did not converge ({result.message})")
    return system, result
