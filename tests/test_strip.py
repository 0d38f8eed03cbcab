"""Tests of the 2-D unsteady strip aerodynamics (paper eqs. 6-19)."""

import numpy as np
import pytest

from flexase.aero import strip as st
from flexase.errors import InputError

RHO = 1.225
V = 30.0


def make_strips(n=5, cl0=0.0, cd0=0.01, cm0=-0.02, seed=0):
    rng = np.random.default_rng(seed)
    return st.StripSet(
        b=rng.uniform(0.5, 1.5, n),
        a=rng.uniform(-0.5, 0.6, n),
        cl_alpha=rng.uniform(5.5, 2 * np.pi, n),
        cd0=cd0,
        cm0=cm0,
        cl_delta=rng.uniform(0.5, 1.5, n),
        cm_delta=rng.uniform(-0.3, -0.1, n),
        width=1.0,
        rho=RHO,
        cl0=cl0,
    )


def steady_x1(n, alpha, V=V):
    x = np.zeros((n, 6))
    x[:, 1] = V * np.cos(alpha)
    x[:, 2] = -V * np.sin(alpha)
    return x


def random_state(strips, seed=1):
    rng = np.random.default_rng(seed)
    n = strips.n
    x = rng.normal(size=(n, 6)) * [1, 5, 3, 0.5, 0.5, 0.5]
    x[:, 1] += V
    lam = rng.normal(size=(n, strips.n_lag)) * 0.1
    delta = rng.normal(size=n) * 0.1
    return x, lam, delta


def test_jones_coefficients_sum_half():
    assert sum(st.JONES_A) == pytest.approx(0.5)
    assert st.theodorsen(0.0) == pytest.approx(1.0)
    assert st.theodorsen_rfa(0.0) == pytest.approx(1.0)
    assert st.theodorsen_rfa(1e6) == pytest.approx(0.5, abs=1e-5)


# (a) steady state -------------------------------------------------------------
@pytest.mark.parametrize("alpha_deg", [-3.0, 1.0, 4.0])
def test_steady_lift_and_half_from_instantaneous(alpha_deg):
    alpha = np.radians(alpha_deg)
    s = make_strips(cd0=0.0, cm0=0.0)
    x = steady_x1(s.n, alpha)
    lam = st.lag_steady(x, V, s)
    assert np.allclose(st.lag_rates(x, lam, V, s), 0.0, atol=1e-12)
    delta = np.zeros(s.n)
    f = st.loads(x, lam, delta, V, s)
    lift_ref = 0.5 * RHO * V**2 * 2 * s.b * s.cl_alpha * alpha
    # small-angle accuracy: F3 = rho b cla V^2 sin(a) cos(a)
    np.testing.assert_allclose(f[:, 2], lift_ref, rtol=2 * alpha**2)
    np.testing.assert_allclose(f[:, 2], RHO * s.b * s.cl_alpha * V**2
                               * np.sin(alpha) * np.cos(alpha), rtol=1e-12)
    # exactly one half from the instantaneous A1 term
    inst = st.bilinear_quasi_steady(x, x, s)
    lag = st.lag_load(x, lam, V, s)
    np.testing.assert_allclose(inst[:, 2], lag[:, 2], rtol=1e-12)
    np.testing.assert_allclose(inst[:, 2], 0.5 * f[:, 2], rtol=1e-12)
    # moment about the structural axis: lift acts at the a.c., a b ahead
    np.testing.assert_allclose(f[:, 3], s.a * s.b * f[:, 2], rtol=1e-12, atol=1e-12)
    # positive alpha -> positive lift
    assert np.all(np.sign(f[:, 2]) == np.sign(alpha))


def test_steady_lag_independent_of_reference_speed():
    s = make_strips()
    x = steady_x1(s.n, np.radians(3.0))
    f1 = st.loads(x, st.lag_steady(x, V, s), np.zeros(s.n), V, s)
    f2 = st.loads(x, st.lag_steady(x, 2 * V, s), np.zeros(s.n), 2 * V, s)
    np.testing.assert_allclose(f1, f2, rtol=1e-12, atol=1e-12)


def test_drag_and_cm0_at_zero_alpha():
    s = make_strips(cd0=0.02, cm0=-0.05)
    x = steady_x1(s.n, 0.0)
    f = st.loads(x, np.zeros((s.n, 2)), np.zeros(s.n), V, s)
    q = 0.5 * RHO * V**2
    np.testing.assert_allclose(f[:, 1], -q * 2 * s.b * s.cd0, rtol=1e-12)
    np.testing.assert_allclose(f[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(f[:, 3], q * (2 * s.b) ** 2 * s.cm0, rtol=1e-12)
    assert np.all(f[:, [0, 4, 5]] == 0)


# physical route (eqs. 12-14) vs matrix route (eqs. 16-19) ------------------------
def test_matrix_route_equals_eqs_12_14():
    s = make_strips(cl0=0.3, cd0=0.015, cm0=-0.04)
    x, lam, delta = random_state(s)
    f_mat = st.loads(x, lam, delta, V, s)
    f_phys = st.loads_eq12_14(x, lam, delta, V, s)  # U = v2 (eq. 13a)
    np.testing.assert_allclose(f_mat, f_phys, rtol=1e-12, atol=1e-10)
    # literal V_inf in eqs. 12/14 agrees when v2 = V_inf
    x[:, 1] = V
    np.testing.assert_allclose(st.loads(x, lam, delta, V, s),
                               st.loads_eq12_14(x, lam, delta, V, s, airspeed=V),
                               rtol=1e-12, atol=1e-10)


def test_batched_operators_match_per_mode():
    s = make_strips()
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(4, s.n, 6))
    A = st.A1_matrix(phi, s)
    assert A.shape == (4, s.n, 6, 6)
    for k in range(4):
        np.testing.assert_allclose(A[k], st.A1_matrix(phi[k], s))
    # bilinear form is linear in each argument
    B = st.bilinear_quasi_steady
    xa, xb = phi[0], phi[1]
    np.testing.assert_allclose(B(xa + 2 * phi[2], xb, s),
                               B(xa, xb, s) + 2 * B(phi[2], xb, s), atol=1e-12)


# (b) frequency response vs Theodorsen-RFA (eq. 7 with eq. 8) ----------------------
def test_frequency_response_heave_pitch():
    s = make_strips(n=4, cd0=0.0, cm0=0.0)
    nl = s.n_lag
    x0 = steady_x1(s.n, 0.0)
    lam0 = np.zeros((s.n, nl))
    Dx, Dl, _ = st.loads_jacobians(x0, lam0, np.zeros(s.n), V, s)
    Kx, Pd = st.lag_rate_jacobians(V, s)
    for k in [0.01, 0.1, 0.3, 1.0, 3.0]:
        w = k * V / s.b  # per strip angular frequency
        for H, Th in [(1.0, 0.0), (0.0, 1.0), (0.3, 0.7j)]:
            # phasors: h (up) of the structural axis, alpha (nose up) about it
            hdot, ad = 1j * w * H, 1j * w * Th
            X = np.zeros((s.n, 6), complex)
            X[:, 2] = hdot - V * Th  # v3 in the rotated section frame
            X[:, 3] = ad
            # lag phasors: (iw + P) Lam = K X
            KX = np.einsum("njk,nk->nj", Kx, X)
            Lam = KX / (1j * w[:, None] - Pd)
            F = np.einsum("nik,nk->ni", Dx, X) + np.einsum("nij,nj->ni", Dl, Lam)
            # eq. 7a at the a.c. (a b ahead of the axis), C from eq. 8
            C = st.theodorsen_rfa(k)
            hdot_ac = hdot + s.a * s.b * ad
            L = 0.5 * RHO * V * 2 * s.b * s.cl_alpha * C * (V * Th - hdot_ac + s.b * ad)
            M_ac = -0.25 * s.cl_alpha * RHO * V * s.b**3 * ad  # eq. 7b (cla = 2 pi)
            np.testing.assert_allclose(F[:, 2], L, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(F[:, 3], M_ac + s.a * s.b * L, rtol=1e-10,
                                       atol=1e-10)


# (c) RFA vs exact Theodorsen ------------------------------------------------------
def test_rfa_vs_exact_theodorsen():
    k = np.logspace(-3, 1, 400)
    err = np.abs(st.theodorsen_rfa(k) - st.theodorsen(k))
    assert err.max() < 0.02  # measured 0.0145 near k = 0.4
    assert (err / np.abs(st.theodorsen(k))).max() < 0.03
    # exact function: known values (Bisplinghoff): C(0.1) ~ 0.832 - 0.172 i
    c = st.theodorsen(0.1)
    assert c.real == pytest.approx(0.832, abs=2e-3)
    assert c.imag == pytest.approx(-0.172, abs=2e-3)


# (d) Jacobians vs finite differences ---------------------------------------------
def test_jacobians_vs_finite_differences():
    s = make_strips(cl0=0.2, cd0=0.02, cm0=-0.03)
    x, lam, delta = random_state(s, seed=7)
    Dx, Dl, Dd = st.loads_jacobians(x, lam, delta, V, s)

    def fd(fun, z, eps):
        cols = []
        for k in range(z.shape[1]):
            e = np.zeros_like(z)
            e[:, k] = eps
            cols.append((fun(z + e) - fun(z - e)) / (2 * eps))
        return np.stack(cols, axis=-1)

    Dx_fd = fd(lambda z: st.loads(z, lam, delta, V, s), x, 1e-4)
    Dl_fd = fd(lambda z: st.loads(x, z, delta, V, s), lam, 1e-6)
    Dd_fd = (st.loads(x, lam, delta + 1e-6, V, s)
             - st.loads(x, lam, delta - 1e-6, V, s)) / 2e-6
    for A, B in [(Dx, Dx_fd), (Dl, Dl_fd), (Dd, Dd_fd)]:
        scale = np.abs(B).max()
        assert np.abs(A - B).max() <= 1e-6 * scale
    # lag-rate Jacobians
    Kx, Pd = st.lag_rate_jacobians(V, s)
    Kx_fd = fd(lambda z: st.lag_rates(z, lam, V, s), x, 1e-5)
    np.testing.assert_allclose(Kx, Kx_fd, atol=1e-8)
    Pl_fd = fd(lambda z: st.lag_rates(x, z, V, s), lam, 1e-6)
    np.testing.assert_allclose(np.einsum("njj->nj", Pl_fd), Pd, rtol=1e-7)


# (e) control-surface effectiveness ----------------------------------------------
def test_control_surface_effectiveness():
    s = make_strips(cd0=0.0, cm0=0.0)
    x = steady_x1(s.n, 0.0)
    lam = np.zeros((s.n, 2))
    d = np.radians(2.0)
    f0 = st.loads(x, lam, np.zeros(s.n), V, s)
    f1 = st.loads(x, lam, np.full(s.n, d), V, s)
    q = 0.5 * RHO * V**2
    dL = q * 2 * s.b * s.cl_delta * d
    np.testing.assert_allclose(f1[:, 2] - f0[:, 2], dL, rtol=1e-12)
    np.testing.assert_allclose(f1[:, 3] - f0[:, 3],
                               q * (2 * s.b) ** 2 * s.cm_delta * d + s.a * s.b * dL,
                               rtol=1e-12)
    # no unsteady effect of delta: lag rates do not see it
    assert np.allclose(st.lag_rates(x, lam, V, s), 0.0)


def test_stripset_validation():
    with pytest.raises(InputError):
        st.StripSet(b=[1.0, -1.0], a=0, cl_alpha=6, cd0=0, cm0=0, cl_delta=0,
                    cm_delta=0, width=1, rho=1.2)
    with pytest.raises(InputError):
        st.StripSet(b=[1.0, 1.0], a=[0, 0, 0], cl_alpha=6, cd0=0, cm0=0,
                    cl_delta=0, cm_delta=0, width=1, rho=1.2)
