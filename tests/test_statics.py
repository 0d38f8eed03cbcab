"""Nonlinear statics against analytical large-deflection solutions."""

import dataclasses

import numpy as np
import pytest
from scipy import optimize, special

from flexase.model import StaticLoad, load_model
from flexase.solvers.statics import model_loads, solve_static
from flexase.structure import build_structure

# Mattiasson (1981), Table 1: cantilever under a dead tip load P normal to the
# undeformed beam; u = tip shortening, w = tip deflection, over L.
MATTIASSON = {1: (0.05643, 0.30172), 2: (0.16064, 0.49346), 5: (0.38763, 0.71379), 10: (0.55500, 0.81061)}

STUDY_MODES = 150  # the convergence study below picks it (and the CLI default)


def elastica_exact(alpha: float):
    """Tip (u/L, w/L) of the inextensible elastica under a dead tip load,
    alpha = P L^2 / EI, by elliptic integrals (Bisshopp & Drucker 1945)."""

    def mismatch(theta):
        m = (1.0 + np.sin(theta)) / 2.0  # parameter k^2
        phi1 = np.arcsin(1.0 / np.sqrt(2.0 * m))
        return special.ellipk(m) - special.ellipkinc(phi1, m) - np.sqrt(alpha)

    theta = optimize.brentq(mismatch, 1e-9, np.pi / 2 - 1e-12, xtol=1e-14)
    m = (1.0 + np.sin(theta)) / 2.0
    phi1 = np.arcsin(1.0 / np.sqrt(2.0 * m))
    u = 1.0 - np.sqrt(2.0 * np.sin(theta) / alpha)
    w = 1.0 - 2.0 / np.sqrt(alpha) * (special.ellipe(m) - special.ellipeinc(phi1, m))
    return u, w


@pytest.mark.parametrize("alpha", sorted(MATTIASSON))
def test_elliptic_reference_reproduces_mattiasson(alpha):
    u, w = elastica_exact(alpha)
    assert u == pytest.approx(MATTIASSON[alpha][0], abs=2e-5)
    assert w == pytest.approx(MATTIASSON[alpha][1], abs=2e-5)


def _tip(structure, n_modes, alpha):
    sol = solve_static(structure, structure.intrinsic(n_modes), model_loads(structure, alpha))
    assert sol.converged, sol.message
    tip = structure.mesh.node(structure.model.node_sets["tip"][0])
    p = sol.shape.positions[tip]
    return 1.0 - p[0], -p[2]


@pytest.mark.parametrize("alpha", range(1, 11))
def test_elastica_dead_tip_load(elastica, alpha):
    """Tip deflection within 1% of the analytical elastica, P L^2/EI = 1..10."""
    u_ref, w_ref = elastica_exact(alpha)
    u, w = _tip(elastica, STUDY_MODES, alpha)
    assert w == pytest.approx(w_ref, rel=0.01)
    assert u == pytest.approx(u_ref, rel=0.01)


def test_elastica_converges_with_modes(elastica):
    """The error at P L^2/EI = 10 falls as modes are added (the axial modes,
    needed for the axial force of the bent beam, enter above ~25 modes)."""
    u_ref, w_ref = elastica_exact(10.0)
    errors = {}
    for n in (10, 20, 50, 150, 300):
        u, w = _tip(elastica, n, 10.0)
        errors[n] = abs(w - w_ref) / w_ref
    assert errors[10] > 0.05 and errors[20] > 0.05  # bending modes alone are not enough
    assert errors[50] < 0.01 and errors[150] < 0.002 and errors[300] < 0.001


def _moment_model(models_dir, fraction):
    """The elastica cantilever with a follower tip moment bending it into
    ``fraction`` of a full circle."""
    model = load_model(models_dir / "elastica.toml")
    moment = fraction * 2.0 * np.pi * 1e4 / 1.0  # M = 2 pi EI / L for a full circle
    load = StaticLoad(model.static_loads[0].node, np.zeros(3), np.array([0.0, moment, 0.0]),
                      frame="local", follower=True)
    return dataclasses.replace(model, static_loads=(load,)), moment / 1e4


@pytest.mark.parametrize("fraction", [0.25, 0.5, 1.0])
def test_follower_moment_circle(models_dir, fraction):
    """A follower tip moment M bends the beam into an arc of curvature M/EI."""
    model, kappa = _moment_model(models_dir, fraction)
    structure = build_structure(model)
    tip = structure.mesh.node(model.node_sets["tip"][0])
    exact = np.array([np.sin(kappa) / kappa, 0.0, -(1.0 - np.cos(kappa)) / kappa])
    # Bending modes only (the 20 lowest): the arc to 1% of L.
    sol = solve_static(structure, structure.intrinsic(20), model_loads(structure))
    assert sol.converged
    assert np.linalg.norm(sol.shape.positions[tip] - exact) < 0.01
    # The complete basis: the exact arc (discretisation-exact for constant curvature).
    sol = solve_static(structure, structure.intrinsic(), model_loads(structure))
    assert np.linalg.norm(sol.shape.positions[tip] - exact) < 1e-6
    # Every node lies on the circle of radius 1/kappa centred at (0, 0, -1/kappa).
    centre = np.array([0.0, 0.0, -1.0 / kappa])
    radii = np.linalg.norm(sol.shape.positions - centre, axis=1)
    np.testing.assert_allclose(radii, 1.0 / kappa, rtol=1e-6)
