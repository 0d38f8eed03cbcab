"""Linear FE, normal modes, intrinsic modes and the modal couplings."""

import numpy as np
import pytest

from flexase.model import load_model, with_payload
from flexase.modal.couplings import coupling_tensors, structural_rates
from flexase.structure import build_structure

# Goland wing, classical coupled bending-torsion frequencies [Hz]
# (Goland 1945 properties; the values quoted in the Goland-wing literature).
GOLAND_BENDING_HZ = 7.66
GOLAND_TORSION_HZ = 15.24


def test_goland_bending_and_torsion_frequencies(goland):
    hz = goland.modes.omega / (2 * np.pi)
    assert hz[0] == pytest.approx(GOLAND_BENDING_HZ, rel=0.015)
    assert hz[1] == pytest.approx(GOLAND_TORSION_HZ, rel=0.015)


def test_cantilever_matches_euler_bernoulli(models_dir):
    """Uniform cantilever without rotary inertia in bending:
    omega_n = (beta_n L)^2 sqrt(EI / m L^4)."""
    import dataclasses

    model = load_model(models_dir / "elastica.toml")
    sections = {k: dataclasses.replace(v, inertia_per_length=(1e-3, 1e-9, 1e-9))
                for k, v in model.sections.items()}
    elastica = build_structure(dataclasses.replace(model, sections=sections))
    beta_l = np.array([1.875104, 4.694091, 7.854757])
    exact = beta_l**2 * np.sqrt(1e4 / 1.0)
    # Bending about b2 (displacement along z) is symmetric about the xz-plane.
    bending = np.flatnonzero(elastica.modes.symmetry == 1)[:3]
    got = elastica.modes.omega[bending]
    np.testing.assert_allclose(got, exact, rtol=0.01)


def test_flying_wing_rigid_body_modes(flying_wing):
    modes = flying_wing.modes
    assert modes.rigid[:6].all() and not modes.rigid[6:].any()
    assert np.all(modes.omega[:6] == 0.0)
    # The rigid modes lie in the null space of K and are mass-orthonormal.
    k = flying_wing.fe.stiffness
    rb = modes.shapes[:, :6]
    scale = abs(k).max() * np.abs(rb).max()
    assert np.abs(k @ rb).max() < 1e-9 * scale
    gram = modes.shapes.T @ (flying_wing.fe.mass @ modes.shapes)
    np.testing.assert_allclose(gram, np.eye(modes.n_modes), atol=1e-9)
    assert [t.split(":")[1] for t in modes.mode_types()[:6]] == [
        "lateral", "forward", "vertical", "pitch", "roll", "yaw"]
    # The centre of mass lies on the symmetry plane, below the wing (pods).
    assert abs(modes.centre_of_mass[1]) < 1e-9
    assert modes.centre_of_mass[2] != 0.0


def test_flying_wing_mesh(flying_wing):
    assert flying_wing.mesh.n_nodes == 124
    assert flying_wing.mesh.n_elements == 120


@pytest.mark.parametrize("payload", [0.0, 56.75, 113.5, 170.25, 227.0])
def test_symmetric_selection_at_every_payload(models_dir, payload):
    model = with_payload(load_model(models_dir / "flying_wing.toml"), payload)
    structure = build_structure(model)
    modes = structure.modes
    elastic = ~modes.rigid
    assert np.all(modes.symmetry[elastic] != 0), "every elastic mode is classified"
    assert np.sum(modes.symmetry[elastic] == 1) == np.sum(modes.symmetry[elastic] == -1)
    picked = modes.select(20, symmetric_only=True)
    assert picked.n_modes == 26 and np.all(picked.symmetry[6:] == 1)
    # A symmetric mode maps onto itself under the mirror, an antisymmetric onto minus itself.
    from flexase.structure.modes import _mirror, mirror_map
    image = mirror_map(structure.mesh.positions)
    mirrored = _mirror(modes.shapes, image)
    err = np.abs(mirrored - modes.symmetry[None, :] * modes.shapes)[:, elastic].max()
    assert err < 1e-6 * np.abs(modes.shapes).max()


@pytest.mark.parametrize("name,n", [("goland", 20), ("flying_wing", 40), ("elastica", 40)])
def test_intrinsic_normalisation(request, name, n):
    im = request.getfixturevalue(name).intrinsic(n)
    np.testing.assert_allclose(im.modal_mass(), np.eye(im.n_modes), atol=1e-9)
    # Off-diagonal round-off ~ eps * lambda_max / (omega_j omega_k): 1e-8 on the flying wing.
    np.testing.assert_allclose(im.modal_compliance(), np.eye(im.n_elastic), atol=1e-7)


def test_linear_static_response_matches_fe(elastica):
    """With every mode and a tiny load, the modal statics give K^-1 f (up to
    the O(h^2) error of integrating element-mean curvatures, eq. 5)."""
    import scipy.sparse.linalg as spla

    from flexase.solvers.statics import model_loads, solve_static

    im = elastica.intrinsic()
    load = 1e-6
    sol = solve_static(elastica, im, model_loads(elastica, load))
    fe = elastica.fe
    f = np.zeros(fe.stiffness.shape[0])
    tip = elastica.mesh.node(elastica.model.node_sets["tip"][0])
    f[6 * tip + 2] = -1e4 * load
    t = fe.reduction
    u = t @ spla.spsolve((t.T @ fe.stiffness @ t).tocsc(), t.T @ f)
    disp = sol.shape.positions - elastica.mesh.positions
    np.testing.assert_allclose(disp.ravel(), u.reshape(-1, 6)[:, :3].ravel(), atol=5e-4 * np.abs(u).max())


@pytest.mark.parametrize("name,n", [("goland", 24), ("flying_wing", 36), ("elastica", 30)])
def test_tensor_and_nodal_couplings_agree_and_conserve_energy(request, name, n):
    im = request.getfixturevalue(name).intrinsic(n, symmetric_only=(name == "flying_wing"))
    ct = coupling_tensors(im)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q1 = rng.normal(size=im.n_modes)
        q2 = rng.normal(size=im.n_elastic)
        tensor = ct.rates(q1, q2)
        nodal = structural_rates(im, q1, q2)
        for a, b in zip(tensor, nodal):
            assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()
        # Energy identity: the quadratic terms do no work.
        power = q1 @ nodal[0] + q2 @ nodal[1]
        assert abs(power) <= 1e-12 * (np.abs(q1) @ np.abs(nodal[0]) + np.abs(q2) @ np.abs(nodal[1]))
        cubic = np.einsum("jkl,j,k,l->", ct.gamma1, q1, q1, q1)
        assert abs(cubic) <= 1e-12 * np.einsum("jkl,j,k,l->", np.abs(ct.gamma1), *(np.abs(q1),) * 3)
        g2 = np.einsum("jkl,j,k,l->", ct.gamma2, q1, q2, q2)
        g3 = np.einsum("jkl,j,k,l->", ct.gamma3, q2, q1, q2)
        assert g2 == pytest.approx(g3, rel=1e-10)
    # The linear part: q1' = -omega q2, q2' = omega q1 for the elastic modes.
    lam1, lam2 = im.linear_operators()
    w = im.omega[im.elastic]
    np.testing.assert_allclose(lam2[np.arange(im.n_elastic), im.elastic], w)
    np.testing.assert_allclose(lam1, -lam2.T)
