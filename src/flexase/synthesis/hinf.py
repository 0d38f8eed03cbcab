"""H-infinity controller design on the reduced linear model (paper Sec. III.B).

The generalised plant (eq. 43) with constant diagonal weights:

    inputs   [w_d (gust intensities), w_m (measurement noise), u (controls)]
    outputs  [W_s y (weighted measurements), W_u u (weighted controls), y + W_m w_m]

with W_s = 1/y_max, W_u = 1/u_max (the allowed excursions), W_d the design
gust and W_m the noise level.  The optimal gamma is found by slycot's
``sb10ad`` bisection; the central controller is then synthesised at
gamma = (1 + margin) gamma_opt (at the optimum the controller is
ill-conditioned: measured, ||A_K|| ~ 1e10), and checked: closed-loop poles with the reduced
and with the full-order model, and the H-infinity norm by a frequency sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import DesignFailed, InputError, TrimFailed
from flexase.solvers.linear import linearise
from flexase.dynamics.measurements import output_matrix
from flexase.synthesis.reduction import balanced_reduction, symmetric_states
from flexase.solvers.trim import TrimResult


@dataclass(frozen=True)
class Weights:
    """Constant weights (SI units, angles in rad).

    ``output_max`` (ny,) allowed measurement excursions; ``input_max`` (nu,)
    allowed control excursions; ``noise`` (ny,) measurement noise;
    ``gust`` (nw,) design gust intensities [m/s].
    """

    output_max: np.ndarray
    input_max: np.ndarray
    noise: np.ndarray
    gust: np.ndarray


@dataclass(frozen=True)
class HinfDesign:
    """A synthesised controller and its checks.

    ``a, b, c, d``: controller from measurement deviations y - y0 (SI) to
    control deviations u - u0 (rad, N); ``gamma`` the synthesis level,
    ``gamma_opt`` the optimum; ``poles_reduced`` / ``poles_full`` closed-loop
    poles with the reduced / full-order symmetric model; ``hinf_norm`` /
    ``hinf_norm_full`` the weighted closed-loop norm by frequency sweep with
    the reduced / the full-order model (the synthesis bounds only the first
    by gamma; inf if the full-order loop is unstable); ``order`` of the
    reduced model; ``input_names`` (measurements) and ``output_names``
    (controls); ``full_model`` the full-order symmetric model it was designed
    on (:class:`DesignModel`) and ``reduced_model`` its balanced truncation
    (``control.StateSpace``, inputs [u, w]).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    gamma: float
    gamma_opt: float
    poles_reduced: np.ndarray
    poles_full: np.ndarray
    open_loop_poles_full: np.ndarray
    hinf_norm: float
    hinf_norm_full: float
    order: int
    input_names: list
    output_names: list
    full_model: "DesignModel"
    reduced_model: object

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles_full.real < 0.0))


def default_weights(system: AeroelasticSystem, measurement_names, gust_count: int) -> Weights:
    """Weights of the paper's design intent: flaps within 10 deg, thrust
    within 20 N (symmetric) / 10 N (differential), a 5 m/s gust, outputs
    scaled to 1 m/s, 2 kN m and 5 deg, noise 1% of those."""
    scale = {"v": 1.0, "w": 0.1, "f": 500.0, "M": 2000.0, "P": np.radians(5.0)}
    y_max = np.array([scale[name.split("_")[0][0]] if name[0] != "P" else scale["P"]
                      for name in _quantities(system, measurement_names)])
    u_max = np.array([np.radians(10.0)] * len(system.control_names)
                     + [20.0 if "symmetric" in e and "differential" not in e else 10.0
                        for e in system.engine_names])
    return Weights(y_max, u_max, 0.01 * y_max, np.full(gust_count, 5.0))


def _quantities(system, names):
    by_name = {m.name: m.quantity for m in system.structure.model.measurements}
    return [by_name.get(n, n) for n in names]


def generalised_plant(a, b_u, b_w, c, weights: Weights):
    """(A, B, C, D) of eq. 43 with constant weights; B = [B1 | B2]."""
    ny, nu, nw = c.shape[0], b_u.shape[1], b_w.shape[1]
    n = a.shape[0]
    ws = np.diag(1.0 / weights.output_max)
    wu = np.diag(1.0 / weights.input_max)
    wm = np.diag(weights.noise)
    wd = np.diag(weights.gust)
    b1 = np.hstack([b_w @ wd, np.zeros((n, ny))])
    c1 = np.vstack([ws @ c, np.zeros((nu, n))])
    d11 = np.zeros((ny + nu, nw + ny))
    d12 = np.vstack([np.zeros((ny, nu)), wu])
    d21 = np.hstack([np.zeros((ny, nw)), wm])
    bb = np.hstack([b1, b_u])
    cc = np.vstack([c1, c])
    dd = np.block([[d11, d12], [d21, np.zeros((ny, nu))]])
    return a, bb, cc, dd


def synthesise(a, b, c, d, n_controls: int, n_measurements: int, margin: float = 0.1):
    """Central H-infinity controller at (1 + margin) gamma_opt (slycot sb10ad).

    Returns
    -------
    (ak, bk, ck, dk), gamma, gamma_opt
    """
    from slycot import sb10ad

    n, m = b.shape
    p = c.shape[0]
    gamma_opt = sb10ad(n, m, p, n_controls, n_measurements, 1e8, a, b, c, d, job=1)[0]
    gamma = (1.0 + margin) * gamma_opt
    out = sb10ad(n, m, p, n_controls, n_measurements, gamma, a, b, c, d, job=4)
    return tuple(out[1:5]), float(gamma), float(gamma_opt)


def closed_loop_matrix(a, b_u, c, controller) -> np.ndarray:
    """Closed-loop A of plant (a, b_u, c, D = 0) with u = controller(y)."""
    ak, bk, ck, dk = controller
    return np.block([[a + b_u @ dk @ c, b_u @ ck], [bk @ c, ak]])


def hinf_norm_sweep(a, b, c, d, controller, n_w: int, n_y: int, frequencies=None) -> float:
    """Peak over frequency of the largest singular value of the weighted
    closed loop w -> z (lower LFT of the generalised plant and the controller)."""
    ak, bk, ck, dk = controller
    nu = ck.shape[0]
    b1, b2 = b[:, :n_w], b[:, n_w:]
    nz = c.shape[0] - n_y
    c1, c2 = c[:nz], c[nz:]
    d11, d12, d21 = d[:nz, :n_w], d[:nz, n_w:], d[nz:, :n_w]
    acl = np.block([[a + b2 @ dk @ c2, b2 @ ck], [bk @ c2, ak]])
    bcl = np.vstack([b1 + b2 @ dk @ d21, bk @ d21])
    ccl = np.hstack([c1 + d12 @ dk @ c2, d12 @ ck])
    dcl = d11 + d12 @ dk @ d21
    del nu
    if frequencies is None:
        frequencies = np.logspace(-3, 3, 600)
    eye = np.eye(len(acl))
    peak = 0.0
    for w in frequencies:
        g = ccl @ np.linalg.solve(1j * w * eye - acl, bcl) + dcl
        peak = max(peak, float(np.linalg.svd(g, compute_uv=False)[0]))
    return peak


@dataclass(frozen=True)
class DesignModel:
    """The full-order linear model of the symmetric motion about a trim.

    ``a`` (n, n), ``b_u`` (n, nu) [per rad, per N], ``b_w`` (n, nw) [per m/s],
    ``c`` (ny, n) the measurements (SI, angles in rad), with their
    ``measurement_names``; ``state_names`` (n,).
    """

    a: np.ndarray
    b_u: np.ndarray
    b_w: np.ndarray
    c: np.ndarray
    measurement_names: list
    state_names: list

    def statespace(self):
        """``control.StateSpace`` with inputs [u, w] and the measurements."""
        import control

        ny, nu, nw = self.c.shape[0], self.b_u.shape[1], self.b_w.shape[1]
        return control.ss(self.a, np.hstack([self.b_u, self.b_w]), self.c, np.zeros((ny, nu + nw)))


def design_model(system: AeroelasticSystem, trim_result: TrimResult) -> DesignModel:
    """Linearise about the trim (with the reference-node rotations) and keep
    the states of the symmetric motion (:func:`flexase.synthesis.reduction.symmetric_states`)."""
    if not trim_result.converged:
        raise TrimFailed(f"design: the trim did not converge ({trim_result.message})")
    linear = linearise(system, trim_result.state, trim_result.inputs, rotations=True)
    c_meas, names = output_matrix(system, linear)
    keep = symmetric_states(system, linear)
    return DesignModel(linear.a[np.ix_(keep, keep)], linear.b_u[keep], linear.b_w[keep], c_meas[:, keep],
                       list(names), [linear.state_names[i] for i in keep])


def design(system: AeroelasticSystem, trim_result: TrimResult, *, order: int = 20,
           weights: Weights | None = None, margin: float = 0.1,
           decay_rate: float = 0.0) -> HinfDesign:
    """Linearise about the trim, keep the symmetric motion, reduce by balanced
    truncation to ``order`` states and synthesise the H-infinity controller.

    ``decay_rate`` [1/s]: the synthesis is made on the plant with A shifted by
    +decay_rate I, so the closed loop of the reduced model decays at least
    that fast.  Off by default: measured on the flying wing, 0.02 1/s raises
    the slowest full-order closed-loop decay from 0.081 to 0.098 1/s with 30
    modes but destabilises a 16-mode design, whose reduced model is too poor.

    Raises
    ------
    TrimFailed
        If the trim did not converge.
    DesignFailed
        If the controller does not stabilise the full-order model.
    """
    model = design_model(system, trim_result)
    a, b_u, b_w, c, names = model.a, model.b_u, model.b_w, model.c, model.measurement_names
    nu, nw, ny = b_u.shape[1], b_w.shape[1], c.shape[0]
    if nw == 0:
        raise InputError("design: the system needs gust shapes (disturbance inputs)")
    weights = default_weights(system, names, nw) if weights is None else weights
    reduced = balanced_reduction(model.statespace(), order)
    ar, br, cr = np.asarray(reduced.A), np.asarray(reduced.B), np.asarray(reduced.C)
    gp = generalised_plant(ar, br[:, :nu], br[:, nu:], cr, weights)
    shifted = (gp[0] + decay_rate * np.eye(len(ar)),) + gp[1:]
    controller, gamma, gamma_opt = synthesise(*shifted, nu, ny, margin)
    poles_reduced = np.linalg.eigvals(closed_loop_matrix(ar, br[:, :nu], cr, controller))
    poles_full = np.linalg.eigvals(closed_loop_matrix(a, b_u, c, controller))
    norm = hinf_norm_sweep(*gp, controller, nw + ny, ny)
    stable_full = bool(np.all(poles_full.real < 0.0))
    norm_full = (hinf_norm_sweep(*generalised_plant(a, b_u, b_w, c, weights), controller, nw + ny, ny)
                 if stable_full else np.inf)
    result = HinfDesign(*controller, gamma=gamma, gamma_opt=gamma_opt, poles_reduced=poles_reduced,
                        poles_full=poles_full, open_loop_poles_full=np.linalg.eigvals(a),
                        hinf_norm=norm, hinf_norm_full=norm_full, order=ar.shape[0], input_names=names,
                        output_names=[f"{n}_deg" for n in system.control_names]
                        + [f"{n}_N" for n in system.engine_names], full_model=model, reduced_model=reduced)
    if not result.stable:
        worst = poles_full[np.argmax(poles_full.real)]
        raise DesignFailed(f"design: the controller does not stabilise the full-order model "
                         f"(pole {worst.real:+.4f}{worst.imag:+.4f}i)")
    return result


def design_for_structure(structure, n_modes: int, order: int = 20):
    """Trim the free-flying aircraft of ``structure`` on ``n_modes`` modes
    with the paper's two design disturbances (spanwise 1-cos and uniform
    gusts) and design its H-infinity controller.

    Returns
    -------
    (system, trim_result, HinfDesign)
    """
    from flexase.aero.gust import GustShape
    from flexase.solvers.trim import trimmed_aircraft

    system, result = trimmed_aircraft(structure, n_modes, [GustShape.one_minus_cos(), GustShape.uniform()])
    return system, result, design(system, result, order=order)
