"""Tests of the stiff implicit integrator (TR-BDF2 / trapezoidal)."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from flexase.dynamics.integrate import IntegrationResult, integrate

W = 2 * np.pi  # oscillator: period 1 s


def oscillator(t, x):
    return np.array([x[1], -W**2 * x[0]])


def oscillator_jac(t, x):
    return np.array([[0.0, 1.0], [-W**2, 0.0]])


def energy(x):
    return 0.5 * (x[..., 1] ** 2 + W**2 * x[..., 0] ** 2)


def run_oscillator(steps_per_period, scheme="trbdf2", periods=10):
    res = integrate(oscillator, oscillator_jac, (0.0, float(periods)), [1.0, 0.0],
                    1.0 / steps_per_period, scheme=scheme, rtol=1e-10, atol=1e-12)
    assert res.success and res.status == "completed"
    return res


def test_oscillator_order_and_energy_drift():
    errs, drifts = [], []
    for n in (20, 40, 80):
        res = run_oscillator(n)
        assert res.t[-1] == pytest.approx(10.0)
        assert res.n_steps == 10 * n
        exact = np.array([np.cos(W * res.t[-1]), -W * np.sin(W * res.t[-1])])
        errs.append(np.linalg.norm((res.x[-1] - exact) * [W, 1]))
        drifts.append(energy(res.x[-1]) / energy(res.x[0]) - 1.0)
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((order > 1.9) & (order < 2.1)), order
    # numerical damping: energy decays, relative loss per period
    # ~ 4 pi 0.0036 theta^3 (theta = 2 pi / n): 1.4e-3, 1.8e-4, 2.2e-5
    per_period = -np.array(drifts) / 10
    expected = 4 * np.pi * 0.0036 * (2 * np.pi / np.array([20, 40, 80])) ** 3
    np.testing.assert_allclose(per_period, expected, rtol=0.15)
    e_order = np.log2(per_period[:-1] / per_period[1:])
    assert np.all((e_order > 2.8) & (e_order < 3.2)), e_order


def test_trapezoidal_conserves_energy():
    errs = []
    for n in (20, 40):
        res = run_oscillator(n, scheme="trapezoidal")
        assert abs(energy(res.x[-1]) / energy(res.x[0]) - 1.0) < 1e-10
        exact = np.array([np.cos(W * res.t[-1]), -W * np.sin(W * res.t[-1])])
        errs.append(np.linalg.norm((res.x[-1] - exact) * [W, 1]))
    assert np.log2(errs[0] / errs[1]) == pytest.approx(2.0, abs=0.1)


def stiff_system(n=40, seed=0):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = np.logspace(-2, 5, n)
    A = -(Q * lam) @ Q.T
    x0 = rng.normal(size=n)
    return A, x0


def test_stiff_linear_vs_expm_dense_and_sparse():
    A, x0 = stiff_system()
    exact = expm(A * 2.0) @ x0
    errs = []
    for h in (2e-2, 1e-2):
        res = integrate(lambda t, x: A @ x, lambda t, x: A, (0.0, 2.0), x0, h,
                        rtol=1e-10, atol=1e-12)
        assert res.success
        errs.append(np.linalg.norm(res.x[-1] - exact) / np.linalg.norm(exact))
        # linear, constant J: one Jacobian, one factorisation for the whole run
        assert res.n_jacobian_evals == 1 and res.n_factorisations == 1
    assert errs[-1] < 2e-5
    assert np.log2(errs[0] / errs[1]) == pytest.approx(2.0, abs=0.15)
    # sparse Jacobian path gives the same answer
    As = sp.csr_matrix(A)
    res_s = integrate(lambda t, x: As @ x, lambda t, x: As, (0.0, 2.0), x0, 1e-2,
                      rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res_s.x[-1], res.x[-1], rtol=1e-9, atol=1e-12)


def test_forced_input_callable_and_on_step():
    # x' = -x + u(t), u = sin t: exact x = (sin t - cos t + e^{-t} (1 + x0 ... ))/2
    calls = []
    res = integrate(lambda t, x, u: -x + u, lambda t, x, u: -np.eye(1), (0.0, 5.0),
                    [0.0], 1e-2, inputs=lambda t: np.array([np.sin(t)]),
                    on_step=lambda t, x: calls.append(t))
    t = res.t
    exact = 0.5 * (np.sin(t) - np.cos(t) + np.exp(-t))
    assert np.abs(res.x[:, 0] - exact).max() < 1e-5
    assert len(calls) == res.n_steps + 1 == len(res.t)
    np.testing.assert_allclose(calls, res.t)
    # stop request
    res2 = integrate(lambda t, x: -x, None, (0.0, 1.0), [1.0], 0.1,
                     on_step=lambda t, x: t >= 0.5 - 1e-9)
    assert res2.success and res2.status.startswith("stopped by on_step")
    assert res2.t[-1] == pytest.approx(0.5)


def test_a_varying_input_enters_the_newton_predictors():
    """x' = A x + b u(t), u = sin 3t, stiff A: linear, so a predictor that carries the
    input's change over the stage is the stage's solution and every stage converges at its
    first iteration (without it, the change of u is left to a second); the result is the
    exact solution's to the truncation error (2e-5 of the peak here)."""
    a = np.array([[-1.0, 20.0], [-20.0, -1.0]])
    b = np.array([0.0, 1.0])
    res = integrate(lambda t, x, u: a @ x + b * u[0], lambda t, x, u: a, (0.0, 3.0), [0.0, 0.0], 1e-3,
                    inputs=lambda t: np.array([np.sin(3.0 * t)]), rtol=1e-8, atol=1e-10)
    assert res.success and res.n_newton_iters == 2 * res.n_steps
    assert res.n_rhs_evals == res.n_newton_iters + res.n_steps + 1  # each step's first rate, one column of d rhs / d u
    ref = solve_ivp(lambda t, x: a @ x + b * np.sin(3.0 * t), (0.0, 3.0), [0.0, 0.0], method="Radau",
                    rtol=1e-11, atol=1e-13, t_eval=res.t)
    assert np.abs(res.x - ref.y.T).max() < 5e-5 * np.abs(ref.y).max()


def robertson(t, y):
    return np.array([-0.04 * y[0] + 1e4 * y[1] * y[2],
                     0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
                     3e7 * y[1] ** 2])


def robertson_jac(t, y):
    return np.array([[-0.04, 1e4 * y[2], 1e4 * y[1]],
                     [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
                     [0.0, 6e7 * y[1], 0.0]])


def test_robertson_adaptive_vs_radau():
    tf = 40.0
    ref = solve_ivp(robertson, (0, tf), [1, 0, 0], method="Radau", rtol=1e-11,
                    atol=1e-15, jac=robertson_jac)
    res = integrate(robertson, robertson_jac, (0.0, tf), [1.0, 0.0, 0.0], 1e-6,
                    adaptive=True, rtol=1e-7, atol=1e-12)
    assert res.success, res.status
    assert res.t[-1] == pytest.approx(tf)
    np.testing.assert_allclose(res.x[-1], ref.y[:, -1], rtol=1e-4)
    assert res.n_steps < 2000
    assert res.n_factorisations < res.n_steps


def test_van_der_pol_stiff_vs_radau():
    mu = 1000.0

    def f(t, y):
        return np.array([y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]])

    def J(t, y):
        return np.array([[0.0, 1.0], [-2 * mu * y[0] * y[1] - 1, mu * (1 - y[0] ** 2)]])

    tf = 1000.0  # slow branch, one fast jump (t ~ 807), back on the slow branch
    ref = solve_ivp(f, (0, tf), [2.0, 0.0], method="Radau", rtol=1e-10, atol=1e-10, jac=J)
    res = integrate(f, J, (0.0, tf), [2.0, 0.0], 1e-3, adaptive=True, rtol=1e-6,
                    atol=1e-8)
    assert res.success, res.status
    np.testing.assert_allclose(res.x[-1], ref.y[:, -1], rtol=2e-4)  # measured 3e-5
    assert res.n_factorisations < res.n_steps


def test_blow_up_detected_and_data_kept():
    def f(t, x):
        return x**2

    def J(t, x):
        return np.array([[2 * x[0]]])

    res = integrate(f, J, (0.0, 2.0), [1.0], 1e-3)
    assert isinstance(res, IntegrationResult)
    assert not res.success
    assert res.status.startswith("diverged at t = ")
    assert 0.95 < res.t[-1] < 1.0
    assert len(res.t) == res.n_steps + 1 == res.x.shape[0]
    np.testing.assert_allclose(res.t[:11], np.arange(11) * 1e-3)
    early = res.t < 0.5
    np.testing.assert_allclose(res.x[early, 0], 1 / (1 - res.t[early]), rtol=1e-5)
    # with a bound, the exceeding (finite) step is kept and named
    res_b = integrate(f, J, (0.0, 2.0), [1.0], 1e-3, x_bound=100.0)
    assert not res_b.success and "exceeds bound 100" in res_b.status
    assert abs(res_b.x[-1, 0]) > 100 and np.all(np.abs(res_b.x[:-1, 0]) <= 100)
    assert res_b.status.startswith(f"diverged at t = {res_b.t[-1]:.6g} s")
    assert res_b.t[-1] == pytest.approx(0.99, abs=2e-3)
    # adaptive mode also ends cleanly
    # (adaptive steps follow the singularity closely: bound it)
    res_a = integrate(f, J, (0.0, 2.0), [1.0], 1e-3, adaptive=True, x_bound=1e6)
    assert not res_a.success and "exceeds bound" in res_a.status
    assert res_a.t[-1] < 1.0 and np.all(np.isfinite(res_a.x))
    small = res_a.x[:, 0] < 10  # further on, timing errors are amplified by x^2
    np.testing.assert_allclose(res_a.x[small, 0], 1 / (1 - res_a.t[small]), rtol=1e-3)


def test_non_finite_rhs_ends_run():
    def f(t, x):
        return np.array([np.nan]) if t > 0.35 else -x

    res = integrate(f, lambda t, x: -np.eye(1), (0.0, 1.0), [1.0], 0.1)
    assert not res.success and "non-finite" in res.status
    assert res.t[-1] == pytest.approx(0.3)
    assert res.status.startswith("diverged at t = 0.3 s")
    assert np.all(np.isfinite(res.x))


def test_factorisation_reuse_nonlinear():
    # pendulum with mild nonlinearity: J varies, LU reused across many steps
    def f(t, x):
        return np.array([x[1], -W**2 * np.sin(x[0])])

    def J(t, x):
        return np.array([[0.0, 1.0], [-W**2 * np.cos(x[0]), 0.0]])
    res = integrate(f, J, (0.0, 10.0), [0.5, 0.0], 1e-2)
    assert res.success and res.n_steps == 1000
    assert res.n_factorisations == res.n_jacobian_evals
    assert res.n_factorisations < res.n_steps / 5
    # reference
    ref = solve_ivp(f, (0, 10), [0.5, 0.0], method="DOP853", rtol=1e-12, atol=1e-12)
    assert abs(res.x[-1, 0] - ref.y[0, -1]) < 2e-2
    # stale Jacobian never refreshed: still converges (modified Newton), fewer LUs
    res2 = integrate(f, J, (0.0, 10.0), [0.5, 0.0], 1e-2, theta_refresh=1.0)
    assert res2.success and res2.n_factorisations <= res.n_factorisations
    np.testing.assert_allclose(res2.x[-1], res.x[-1], atol=1e-4)


def test_save_every_and_last_step():
    res = integrate(lambda t, x: -x, None, (0.0, 1.05), [1.0], 0.1, save_every=4)
    assert res.n_steps == 11
    np.testing.assert_allclose(res.t, [0.0, 0.4, 0.8, 1.05])
    assert res.x[-1, 0] == pytest.approx(np.exp(-1.05), rel=1e-3)


@pytest.mark.parametrize("options, match", [({"scheme": "euler"}, "unknown scheme"),
                                            ({"scheme": "trapezoidal", "adaptive": True}, "adaptive"),
                                            ({"t_span": (1.0, 1.0)}, "tf > t0"), ({"h": 0.0}, "positive")])
def test_bad_arguments_are_input_errors(options, match):
    """Bad arguments raise flexase's InputError (exit status 2 at the command line), not a bare ValueError."""
    from flexase.errors import InputError

    args = {"t_span": (0.0, 1.0), "h": 0.1, **options}
    with pytest.raises(InputError, match=match):
        integrate(lambda t, x: -x, None, args.pop("t_span"), np.ones(2), args.pop("h"), **args)

