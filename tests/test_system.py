"""The assembled aeroelastic system (eq. 34): Jacobian, tensor vs nodal forms,
physical cross-checks of gravity, thrust and steady aerodynamics, kinematics,
energy conservation and divergence handling."""

import numpy as np
import pytest

from flexase.aero.gust import GustShape
from flexase.dynamics.simulate import simulate, structural_energy
from flexase.dynamics.system import AeroelasticSystem
from flexase.dynamics.tensor_form import TensorSystem
from flexase.errors import InputError


def _perturbed(system, rng, scale=1.0):
    x = system.initial_state()
    lay = system.layout
    x[lay.q1] += 0.1 * scale * rng.normal(size=lay.n_modes)
    x[lay.q2] += scale * rng.normal(size=lay.n_elastic)
    x[lay.qa] += scale * rng.normal(size=x[lay.qa].size)
    x[lay.quat] += 0.05 * rng.normal(size=4)
    x[lay.pos] += 0.1 * rng.normal(size=3)
    return x


@pytest.fixture(scope="module")
def wing_systems(flying_wing):
    modes = flying_wing.intrinsic(26, symmetric_only=True)
    shapes = [GustShape.cosine(), GustShape.uniform()]
    return (AeroelasticSystem(flying_wing, modes, gust_shapes=shapes),
            TensorSystem(flying_wing, modes, gust_shapes=shapes))


@pytest.fixture(scope="module")
def goland_systems(goland):
    modes = goland.intrinsic(12)
    return AeroelasticSystem(goland, modes, airspeed=120.0), TensorSystem(goland, modes, airspeed=120.0)


def _finite_difference(system, x, u, w):
    jx = np.empty((len(x), len(x)))
    for i in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        jx[:, i] = (system.rhs(xp, u, w) - system.rhs(xm, u, w)) / (2 * h)
    ju = np.column_stack([(system.rhs(x, u + 1e-6 * e, w) - system.rhs(x, u - 1e-6 * e, w)) / 2e-6
                          for e in np.eye(len(u))]) if len(u) else np.zeros((len(x), 0))
    jw = np.column_stack([(system.rhs(x, u, w + 1e-6 * e) - system.rhs(x, u, w - 1e-6 * e)) / 2e-6
                          for e in np.eye(len(w))]) if len(w) else np.zeros((len(x), 0))
    return jx, ju, jw


@pytest.mark.parametrize("which", ["goland", "wing"])
def test_jacobian_matches_finite_differences(request, which):
    system = request.getfixturevalue(f"{which}_systems")[0]
    rng = np.random.default_rng(3)
    x = _perturbed(system, rng)
    u = rng.normal(size=system.n_inputs) * 0.05
    w = rng.normal(size=len(system.gust_shapes))
    analytic = system.jacobian(x, u, w)
    numeric = _finite_difference(system, x, u, w)
    for a, b in zip(analytic, numeric):
        if a.size:
            assert np.abs(a - b).max() <= 1e-7 * np.abs(a).max()


def _numba_or_skip():
    try:
        import numba  # noqa: F401
    except ImportError:
        pytest.skip("numba is not installed")


@pytest.mark.parametrize("which", ["goland", "wing"])
@pytest.mark.parametrize("compiled", [False, True])
def test_tensor_and_nodal_forms_agree(request, which, compiled):
    """The tensor path against the nodal path (its numpy form, and its compiled
    kernels when numba is installed): right-hand sides to 1e-12 and Jacobians to
    1e-12 relative on random states."""
    nodal, tensor = request.getfixturevalue(f"{which}_systems")
    if compiled:
        _numba_or_skip()
    nodal = AeroelasticSystem(nodal.structure, nodal.modes, airspeed=nodal.airspeed, gust_shapes=nodal.gust_shapes,
                              compiled=compiled)
    assert nodal.compiled == compiled and not tensor.compiled
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = _perturbed(nodal, rng)
        u = rng.normal(size=nodal.n_inputs)
        w = rng.normal(size=len(nodal.gust_shapes))
        a, b = nodal.rhs(x, u, w), tensor.rhs(x, u, w)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    for ja, jb in zip(nodal.jacobian(x, u, w), tensor.jacobian(x, u, w)):
        if ja.size:
            assert np.abs(ja - jb).max() <= 1e-12 * np.abs(ja).max()


def test_tensor_path_is_computed_apart(wing_systems, monkeypatch):
    """The tensor path is not the nodal path under another name: on a random
    state the two differ in the last bits, and spoiling a tensor (Gamma1, H1)
    spoils the tensor path's right-hand side, Jacobian and a trajectory step and
    leaves the nodal path's (numpy and compiled) as they were."""
    import dataclasses

    from flexase.dynamics.integrate import integrate

    nodal, tensor = wing_systems
    rng = np.random.default_rng(8)
    x = _perturbed(nodal, rng)
    u = rng.normal(size=nodal.n_inputs)
    w = rng.normal(size=len(nodal.gust_shapes))
    numpy_nodal = AeroelasticSystem(nodal.structure, nodal.modes, gust_shapes=nodal.gust_shapes, compiled=False)
    before = [system.rhs(x, u, w) for system in (nodal, numpy_nodal, tensor)]
    assert not np.array_equal(before[2], before[0]) and not np.array_equal(before[2], before[1])

    def run(system):
        return integrate(lambda t, s: system.rhs(s, u, w), lambda t, s: system.jacobian(s, u, w)[0], (0.0, 0.01),
                         x, 0.01)

    for name, spoiled in (("tensors", dataclasses.replace(tensor.tensors,
                                                         gamma1=np.full_like(tensor.tensors.gamma1, np.nan))),
                          ("h1", np.full_like(tensor.h1, np.nan))):
        with monkeypatch.context() as patch:
            patch.setattr(tensor, name, spoiled)
            assert np.isnan(tensor.rhs(x, u, w)).any(), name
            assert np.isnan(tensor.jacobian(x, u, w)[0]).any(), name
            result = run(tensor)
            assert not result.success and "non-finite" in result.status, name
            for system, reference in zip((nodal, numpy_nodal), before):
                np.testing.assert_array_equal(system.rhs(x, u, w), reference)
    np.testing.assert_array_equal(tensor.rhs(x, u, w), before[2])
    with pytest.raises(InputError):
        TensorSystem(nodal.structure, nodal.modes, compiled=True)


def test_gravity_thrust_and_lift_on_the_rigid_modes(flying_wing, wing_systems):
    """Projected on the rigid-body modes, the loads are the resultants: weight
    m g, total thrust, and the strip-theory lift of the undeformed wing."""
    system = wing_systems[0]
    lay = system.layout
    mass = flying_wing.fe.total_mass
    x = system.initial_state()
    base = system.rhs(x)[lay.q1]
    no_gravity = AeroelasticSystem(flying_wing, system.modes, gravity=0.0)
    # Mode 3 (index 2) is the unit vertical translation / sqrt(m).
    assert base[2] - no_gravity.rhs(x)[lay.q1][2] == pytest.approx(-9.80665 * np.sqrt(mass), rel=1e-10)
    thrust = np.zeros(system.n_inputs)
    thrust[len(system.control_names)] = 40.0  # thrust_symmetric: 40 N per engine
    gain = system.rhs(x, thrust)[lay.q1][1] - base[1]
    assert gain == pytest.approx(5 * 40.0 / np.sqrt(mass), rel=1e-10)
    # Flying at angle of attack alpha: rigid translation V (cos a, 0, -sin a),
    # lag states steady.  Per strip (eq. 12-14 with U = v2, steady lag = the
    # other half of the lift): L = 1/2 rho U 2b cl_alpha (-v3), D = 1/2 rho U^2
    # 2b cd0, F2 = -(v3 L + v2 D)/U, F3 = (v2 L - v3 D)/U in the strip axes.
    alpha, v = np.radians(2.0), 12.2
    q1 = np.zeros(lay.n_modes)
    q1[1] = v * np.cos(alpha) * np.sqrt(mass)
    q1[2] = -v * np.sin(alpha) * np.sqrt(mass)
    vertical = no_gravity.rhs(no_gravity.initial_state(q1=q1))[lay.q1][2] * np.sqrt(mass)
    st = system.layout_strips.strips
    frames = system.strip_frames  # strip axes in global components
    velocity = v * np.array([np.cos(alpha), 0.0, -np.sin(alpha)])
    v2, v3 = frames[:, :, 1] @ velocity, frames[:, :, 2] @ velocity
    lift = 0.5 * 1.225 * v2 * 2 * st.b * st.cl_alpha * (-v3) * st.width
    drag = 0.5 * 1.225 * v2**2 * 2 * st.b * st.cd0 * st.width
    f2, f3 = -(v3 * lift + v2 * drag) / v2, (v2 * lift - v3 * drag) / v2
    expected = np.sum(f2 * frames[:, 2, 1] + f3 * frames[:, 2, 2])
    assert vertical == pytest.approx(expected, rel=1e-9)


def test_orientation_follows_a_rigid_rotation(flying_wing):
    """A constant pitch rate rotates every nodal frame as exp(omega t)."""
    modes = flying_wing.intrinsic(6)
    system = AeroelasticSystem(flying_wing, modes, aerodynamics=False, gravity=0.0)
    lay = system.layout
    rate = 0.3  # rad/s about the pitch axis (global y)
    q1 = np.zeros(lay.n_modes)
    q1[3] = rate / flying_wing.modes.shapes[:, 3].reshape(-1, 6)[0, 4]  # theta_y per unit q1
    x0 = system.initial_state(q1=q1)
    result = simulate(system, x0, 2.0, 0.01, scheme="trapezoidal")
    assert result.success
    rot = system.shape(result.x[-1]).rotations
    angle = rate * 2.0
    ry = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    expected = ry @ flying_wing.mesh.node_frames
    assert np.abs(rot - expected).max() < 1e-4
    assert np.linalg.norm(result.x[-1, lay.quat]) == pytest.approx(1.0, abs=1e-8)


def test_structural_energy_is_conserved(elastica):
    """Large-amplitude free vibration (released from the P L^2/EI = 5 static
    shape), no aerodynamics, no gravity: 1/2|q1|^2 + 1/2|q2|^2 over 10 periods.
    Measured drift: 1e-14 (trapezoidal), 0.17% (TR-BDF2, numerical damping of
    the highest modes at 400 steps per period)."""
    from flexase.solvers.statics import model_loads, solve_static

    modes = elastica.intrinsic(20)
    system = AeroelasticSystem(elastica, modes, aerodynamics=False, gravity=0.0)
    sol = solve_static(elastica, modes, model_loads(elastica, 5.0))
    x0 = system.initial_state(q2=sol.q2)
    period = 2 * np.pi / modes.omega[0]
    result = simulate(system, x0, 10 * period, period / 200, scheme="trapezoidal")
    energy = structural_energy(system, result.x)
    assert result.success and len(energy) == 2001
    assert np.ptp(energy) / energy[0] < 1e-10
    # The motion is large: released at w/L ~ 0.64 (20 modes), the tip swings to the other side.
    tip = elastica.mesh.node(elastica.model.node_sets["tip"][0])
    z = np.array([system.shape(x).positions[tip, 2] for x in result.x[::10]])
    assert z[0] < -0.6 and z.max() > 0.4


def test_divergence_keeps_computed_steps(goland):
    """Above the flutter speed a perturbation grows until the bound stops the
    run with a 'diverged at t = ...' status and the history kept."""
    modes = goland.intrinsic(12)
    system = AeroelasticSystem(goland, modes, airspeed=170.0)
    x0 = system.initial_state()
    x0[0] = 0.1
    result = simulate(system, x0, 20.0, 0.002, modal_bound=1e3)
    assert not result.success
    assert result.status.startswith("diverged at t = ")
    assert len(result.t) > 10 and result.t[-1] < 20.0
    assert np.all(np.isfinite(result.x[:-1]))


def test_a_wing_built_towards_port_lifts_like_its_mirror(models_dir):
    """Camber (cl0), moment (cm0) and their lift do not depend on which way
    the beam runs: a port wing built root to tip (b1 = +y, beam b3 down) gets
    strip axes with b3 up."""
    import dataclasses

    from flexase.aero import strip as aero
    from flexase.model import load_model
    from flexase.structure import build_structure

    base = load_model(models_dir / "goland.toml")
    surface = dataclasses.replace(base.aero_surfaces[0], airfoil=dataclasses.replace(
        base.aero_surfaces[0].airfoil, cl0=0.2, cm0=0.05))
    lifts = []
    for direction in ([0.0, -1.0, 0.0], [0.0, 1.0, 0.0]):
        beam = base.beams[0]
        seg = dataclasses.replace(beam.segments[0], direction=np.array(direction))
        model = dataclasses.replace(base, beams=(dataclasses.replace(beam, segments=(seg,)),),
                                    aero_surfaces=(surface,))
        structure = build_structure(model)
        system = AeroelasticSystem(structure, structure.intrinsic(8), airspeed=50.0)
        x = system.initial_state()
        q1, _, qa, _, _ = system.split(x)
        strips = system.layout_strips
        x1 = (system.aero_amplitudes(q1) @ system._phi1_aero_flat).reshape(strips.n, 6)
        f = aero.loads(x1, (qa @ system.kappa_phi).T, np.zeros(strips.n), 50.0, strips.strips)
        force = np.einsum("sij,sj->si", system.strip_frames, f[:, :3]) * strips.strips.width[:, None]
        pitch = np.einsum("si,s->i", system.strip_frames[:, :, 0], f[:, 3] * strips.strips.width)
        lifts.append((force.sum(axis=0), pitch))
    (f_star, m_star), (f_port, m_port) = lifts
    assert f_star[2] > 0 and f_port[2] == pytest.approx(f_star[2], rel=1e-12)
    # The nose-up moment is about -y on both wings (b1 of the strip points to starboard).
    assert m_star[1] < 0 and m_port[1] == pytest.approx(m_star[1], rel=1e-12)


def test_bad_input_raises_flexase_errors(wing_systems):
    """A modal state name that does not exist, and a measurement that cannot be
    evaluated, are bad input (InputError; MeasurementError is one)."""
    from flexase.dynamics.measurements import MeasurementError, MeasurementSet

    system = wing_systems[0]
    for name in ("q3_1", "q1_999", "q2_1"):  # q2_1: a rigid-body mode
        with pytest.raises(InputError):
            system.state_index(name)
    assert issubclass(MeasurementError, InputError)
    with pytest.raises(MeasurementError, match="expected flexase.model.Measurement"):
        MeasurementSet(system, ["not a measurement"])

