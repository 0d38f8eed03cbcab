"""The fast evaluation of eq. 34 against independent paths: the vectorised
strain integration against the node-by-node loop it replaced
(tests/reference_loops.py), the nodal couplings and strip loads against the
coupling tensors and the matrix route of strip theory, and whole trajectories
(a flap response and a DARPA gust, TR-BDF2) of the nodal system against the
tensor system (flexase.dynamics.tensor_form), to 1e-10 relative."""

import numpy as np
import pytest
from reference_loops import integrate_strains_loop

from flexase.aero import strip as aero
from flexase.aero.gust import GustShape, darpa_intensity
from flexase.aero.pointwise import StripKernel
from flexase.dynamics.integrate import integrate
from flexase.dynamics.system import AeroelasticSystem
from flexase.dynamics.tensor_form import TensorSystem
from flexase.modal.couplings import NodalCouplings, coupling_tensors
from flexase.solvers.trim import trim
from flexase.structure.recovery import integrate_strains, so3_exp, traversal


def _relative(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("name, root, n", [("flying_wing", 60, 40), ("flying_wing", 0, 40), ("goland", 0, 12)])
def test_strain_integration_matches_the_node_by_node_loop(request, name, root, n):
    """Positions, orientations and their q2-derivatives over a tree with rigid
    links and elements run both ways, from a turned and moved root."""
    structure = request.getfixturevalue(name)
    modes = structure.intrinsic(n, symmetric_only=name == "flying_wing")
    unit = np.einsum("eab,jegb->jega", modes.compliance, modes.phi2)
    rng = np.random.default_rng(7)
    strain = np.tensordot(2.0 * rng.normal(size=modes.n_elastic), unit, axes=(0, 0))
    mesh = structure.mesh
    rotation = so3_exp(rng.normal(size=3)) @ mesh.node_frames[root]
    position = rng.normal(size=3)
    fast = integrate_strains(mesh, strain, root, position, rotation, dstrain_dq2=unit, steps=traversal(mesh, root))
    loop = integrate_strains_loop(mesh, strain, root, position, rotation, dstrain_dq2=unit)
    assert np.abs(loop.positions - mesh.positions).max() > 0.1  # a large deformation
    for field in ("positions", "rotations", "dpsi_dq2", "dpos_dq2"):
        assert _relative(getattr(fast, field), getattr(loop, field)) <= 1e-12, field


@pytest.mark.parametrize("name, n", [("flying_wing", 30), ("goland", 12)])
def test_nodal_couplings_match_the_tensors(request, name, n):
    """Gamma1 + Gamma2 and Gamma3 and their derivatives from the nodal kernel
    (Gauss values interpolated from the nodes) against the coupling tensors."""
    modes = request.getfixturevalue(name).intrinsic(n, symmetric_only=name == "flying_wing")
    tensors = coupling_tensors(modes)
    kernel = NodalCouplings(modes)
    rng = np.random.default_rng(2)
    q1, q2 = rng.normal(size=modes.n_modes), rng.normal(size=modes.n_elastic)
    field = kernel.field(q1, q2)
    load, gamma3 = kernel.loads(field.x1_nodes, field.x2_gauss, field.strain_gauss)
    dq1, dq2 = tensors.rates(q1, q2)
    assert _relative(-(kernel.phi1 @ load.ravel()), dq1 - tensors.lambda1 @ q2) <= 1e-10
    assert _relative(gamma3, dq2 - tensors.lambda2 @ q1) <= 1e-10
    j11, j12, j21, j22 = kernel.jacobian_blocks(field, modes.n_modes)
    g1, g2, g3 = tensors.gamma1, tensors.gamma2, tensors.gamma3
    assert _relative(j11, g1 @ q1 + np.einsum("jkl,k->jl", g1, q1)) <= 1e-10
    assert _relative(j12, g2 @ q2 + np.einsum("jkl,k->jl", g2, q2)) <= 1e-10
    assert _relative(j21, g3 @ q2) <= 1e-10
    assert _relative(j22, np.einsum("jkl,k->jl", g3, q1)) <= 1e-10


def test_strip_kernel_matches_strip_theory(flying_wing):
    """Loads and derivatives of the three-component kernel against the matrix
    route of eq. 16 (aero.loads, aero.loads_jacobians) in six components."""
    system = AeroelasticSystem(flying_wing, flying_wing.intrinsic(12, symmetric_only=True))
    layout = system.layout_strips
    strips = layout.strips
    kernel = StripKernel(layout, system.airspeed, flying_wing.mesh.n_nodes)
    rng = np.random.default_rng(5)
    x1_nodes = rng.normal(size=(flying_wing.mesh.n_nodes, 6)) + np.array([0.0, 12.0, 0.0, 0.0, 0.0, 0.0])
    lam = rng.normal(size=(layout.n, strips.n_lag))
    delta = 0.1 * rng.normal(size=layout.n)
    rot6 = np.zeros((layout.n, 6, 6))
    rot6[:, :3, :3] = rot6[:, 3:, 3:] = layout.rotation
    x_strip = np.einsum("sab,sb->sa", rot6, x1_nodes[layout.nodes])
    reference = aero.loads(x_strip, lam, delta, system.airspeed, strips) * strips.width[:, None]
    x = kernel.velocities(x1_nodes)
    np.testing.assert_array_equal(x, x_strip[:, 1:4])
    f = kernel.loads(x, lam, delta)
    assert _relative(f, reference[:, 1:4]) <= 1e-13
    assert np.all(reference[:, [0, 4, 5]] == 0.0)
    expected_nodal = np.zeros_like(x1_nodes)
    np.add.at(expected_nodal, layout.nodes, np.einsum("sab,sa->sb", rot6, reference))
    assert _relative(kernel.nodal(f), expected_nodal) <= 1e-13
    d_x, d_lam, d_delta = kernel.jacobians(x, lam, delta)
    r_x, r_lam, r_delta = aero.loads_jacobians(x_strip, lam, delta, system.airspeed, strips)
    width = strips.width
    assert _relative(d_x, r_x[:, 1:4, 1:4] * width[:, None, None]) <= 1e-13
    assert _relative(d_lam, r_lam[:, 1:4] * width[:, None, None]) <= 1e-13
    assert _relative(d_delta, r_delta[:, 1:4] * width[:, None]) <= 1e-13


@pytest.fixture(scope="module")
def trimmed_pair(flying_wing):
    """The trimmed flying wing (24 modes, DARPA gust shape), nodal and tensor."""
    modes = flying_wing.intrinsic(24, symmetric_only=True)
    shapes = [GustShape.cosine()]
    nodal = AeroelasticSystem(flying_wing, modes, gust_shapes=shapes)
    tensor = TensorSystem(flying_wing, modes, gust_shapes=shapes)
    return nodal, tensor, trim(nodal)


@pytest.mark.parametrize("case", ["flap", "gust"])
def test_nodal_and_tensor_trajectories_agree(trimmed_pair, case):
    """1.5 s of TR-BDF2 from the trim, through a flap pulse or a DARPA gust,
    with the nodal system (compiled when numba is installed) and with the tensor
    system (never compiled): the same trajectory to 1e-10, not bit for bit."""
    nodal, tensor, result = trimmed_pair
    u0 = result.inputs

    def inputs(t):
        u = u0.copy()
        if case == "flap":
            u[0] += np.radians(2.0) * 0.5 * (1.0 - np.cos(2.0 * np.pi * min(t, 1.0)))
        w = [darpa_intensity(t, 1.0, 2.0)] if case == "gust" else [0.0]
        return np.concatenate([u, w])

    runs = []
    for system in (nodal, tensor):
        nu = system.n_inputs
        runs.append(integrate(lambda t, x, uw: system.rhs(x, uw[:nu], uw[nu:]),
                              lambda t, x, uw: system.jacobian(x, uw[:nu], uw[nu:])[0],
                              (0.0, 1.5), result.state, 0.02, inputs=inputs, condense=system.layout.qa))
    fast, reference = runs
    assert fast.success and reference.success
    assert not tensor.compiled and not np.array_equal(fast.x, reference.x)  # two paths, not one under two names
    moved = np.abs(fast.x - result.state).max(axis=0)
    assert moved[nodal.layout.q2].max() > 1e-3  # the wing responds
    assert np.abs(fast.x - reference.x).max(axis=0).max() <= 1e-10 * np.abs(reference.x).max()
    assert fast.n_newton_iters == reference.n_newton_iters


def test_condensed_solve_and_right_hand_side_count(trimmed_pair):
    """Eliminating the lag states from the iteration matrix gives the full LU's
    trajectory, and a fixed-step run evaluates the right-hand side once per
    Newton iteration plus once at the start of each step (none after the last)."""
    nodal, _, result = trimmed_pair
    u = result.inputs.copy()
    u[0] += np.radians(1.0)
    args = (lambda t, x: nodal.rhs(x, u), lambda t, x: nodal.jacobian(x, u)[0], (0.0, 0.3), result.state, 0.01)
    full, condensed = integrate(*args), integrate(*args, condense=nodal.layout.qa)
    assert np.abs(full.x - condensed.x).max() <= 1e-12 * np.abs(full.x).max()
    assert condensed.n_newton_iters == full.n_newton_iters
    for run in (full, condensed):
        assert run.n_rhs_evals == run.n_steps + run.n_newton_iters
