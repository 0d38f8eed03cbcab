"""H-infinity controller design on the reduced linear model (paper Sec. III.B, eq. 43-44).

The problem comes from a design file (:mod:`flexase.synthesis.spec`): the measurements y the
controller reads, the controls u it drives, the disturbance channels d, and the weights of
each.  The generalised plant of eq. 43 with frequency-dependent weights (eq. 44):

    inputs   [w_d (disturbances), w_m (measurement noise), u (controls)]
    outputs  [W_s y, W_u u, W_c K u, y + W_m w_m],      d = W_d w_d,

where a gust channel d enters through the gust's input matrix and a control-input channel
through that control's (an actuator error), and K u are the design file's combinations
(weighted sums of controls, e.g. the outboard flap; none by default).  The plant is the symmetric linear model about
the trim, limited to the poles below the design band (:func:`flexase.synthesis.reduction.
band_limited`) and reduced by balanced truncation with every channel scaled by its weight
(outputs by the peak of ``W_s``, controls by the allowed excursion ``1 / W_u(0)``, gusts
by the peak of ``W_d``).  The weights and the interconnection are python-control systems
(``control.tf``/``ss``, ``append`` and series products; ``augw`` forms the sensitivity
problem of a tracking loop, not eq. 43, so it is not used).  The synthesis is slycot's
``sb10ad``: its bisection finds gamma_opt and the central controller is synthesised at
``(1 + margin) gamma_opt`` (at the optimum the controller is ill-conditioned, ||A_K|| ~
1e10).  With a decay rate alpha the synthesis is made on the plant shifted by alpha
(A + alpha I, weights included) and the controller is shifted back (A_K - alpha I): the
reduced closed loop then has every pole left of -alpha (alpha-stability).  Checks: the
closed-loop poles with the reduced and with the full-order model, and the weighted
closed-loop norm of both (slycot ``ab13dd``, unshifted).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexase.dynamics.measurements import output_matrix
from flexase.dynamics.system import AeroelasticSystem
from flexase.errors import DesignFailed, TrimFailed
from flexase.solvers.linear import linearise
from flexase.solvers.trim import TrimResult
from flexase.synthesis.reduction import band_limited, scaled_balanced_reduction, symmetric_states
from flexase.synthesis.spec import DesignSpec

__all__ = ["DesignModel", "HinfDesign", "closed_loop_matrix", "design", "design_for_structure", "design_model",
           "generalised_plant", "reduce_model", "signal_to_si", "synthesise", "unstable_reason", "weighted_norm"]


@dataclass(frozen=True)
class DesignModel:
    """The full-order linear model of the symmetric motion about a trim, with the
    channels of a design file.

    ``a`` (n, n); ``b_u`` (n, nu) per control [per rad, per N]; ``b_w`` (n, ng) per gust
    shape [per m/s]; ``c`` (ny, n) the measurements (SI, angles in rad); their names
    ``measurement_names``, ``control_names`` (``<group>_deg`` / ``<group>_N``),
    ``gust_names`` and the ``state_names`` (n,).
    """

    a: np.ndarray
    b_u: np.ndarray
    b_w: np.ndarray
    c: np.ndarray
    measurement_names: list
    control_names: list
    gust_names: list
    state_names: list

    def statespace(self):
        """``control.StateSpace`` with inputs [u, gusts] and the measurements."""
        import control

        ny, nu, nw = self.c.shape[0], self.b_u.shape[1], self.b_w.shape[1]
        return control.ss(self.a, np.hstack([self.b_u, self.b_w]), self.c, np.zeros((ny, nu + nw)))


@dataclass(frozen=True)
class HinfDesign:
    """A synthesised controller and its checks.

    ``a, b, c, d``: controller from measurement deviations y - y0 (SI) to control
    deviations u - u0 (rad, N); ``gamma`` the synthesis level and ``gamma_opt`` its optimum
    (of the shifted problem when ``decay_rate_1_s`` > 0); ``poles_reduced`` /
    ``poles_full`` closed-loop poles with the reduced / full-order symmetric model;
    ``hinf_norm`` / ``hinf_norm_full`` the (unshifted) weighted closed-loop norm with the
    reduced / full-order model (inf if that loop is unstable); ``order`` of the reduced
    model; ``input_names`` (measurements) and ``output_names`` (controls); ``full_model``
    (:class:`DesignModel`) and ``reduced_model`` (``control.StateSpace``, inputs [u,
    gusts]); ``spec`` the design file.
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
    full_model: DesignModel
    reduced_model: object
    spec: DesignSpec

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles_full.real < 0.0))

    @property
    def controller(self) -> tuple:
        """(A_K, B_K, C_K, D_K)."""
        return self.a, self.b, self.c, self.d


def signal_to_si(name: str) -> float:
    """SI units per unit of a control signal: rad per deg for ``*_deg``, 1 for ``*_N``."""
    return np.radians(1.0) if name.endswith("_deg") else 1.0


def _position(spec, key: str, name: str, available: list, what: str, model: str) -> int:
    """Index of ``name`` in ``available``; a DesignSpecError at ``key`` naming what the model has."""
    if name not in available:
        raise spec.error(key, f"no {what} in model {model} (available: {', '.join(available)})")
    return available.index(name)


def design_model(system: AeroelasticSystem, trim_result: TrimResult, spec: DesignSpec) -> DesignModel:
    """Linearise about the trim (with the reference-node rotations), keep the states of
    the symmetric motion (:func:`flexase.synthesis.reduction.symmetric_states`) and the
    measurements and controls of ``spec``; the gust inputs are the system's gust shapes
    (built from ``spec``'s gusts, in that order).

    Raises
    ------
    TrimFailed
        If the trim did not converge.
    DesignSpecError
        A measurement or control of ``spec`` the model does not have.
    """
    if not trim_result.converged:
        raise TrimFailed(f"design: the trim did not converge ({trim_result.message})")
    linear = linearise(system, trim_result.state, trim_result.inputs, rotations=True)
    c_meas, names = output_matrix(system, linear)
    names = list(names)
    model = system.structure.model.name
    rows = [_position(spec, f"measurement[{i}].name", m.name, names, f"measurement '{m.name}'", model)
            for i, m in enumerate(spec.measurements)]
    inputs = [f"{n}_deg" for n in system.control_names] + [f"{n}_N" for n in system.engine_names]
    columns = [_position(spec, f"control[{j}].name", u.name, inputs, f"control input '{u.name}'", model)
               for j, u in enumerate(spec.controls)]
    keep = symmetric_states(system, linear)
    return DesignModel(linear.a[np.ix_(keep, keep)], linear.b_u[np.ix_(keep, columns)], linear.b_w[keep],
                       c_meas[np.ix_(rows, keep)], [names[i] for i in rows], [u.name for u in spec.controls],
                       [g.name for g in system.gust_shapes], [linear.state_names[i] for i in keep])


def reduce_model(model: DesignModel, spec: DesignSpec, method: str = "truncate"):
    """The design model of the synthesis: ``model`` limited to ``spec.band_rad_s`` and
    reduced to ``spec.order`` states by balanced truncation with every channel scaled by
    its weight (module docstring; unscaled if ``spec.reduction_scaling`` is ``"none"``);
    a ``control.StateSpace`` with inputs [u, gusts].  ``method``: ``"truncate"`` (the
    synthesis's) or ``"matchdc"`` (residualisation, for comparison)."""
    gust_weight = {d.gust: d.weight for d in spec.gusts}
    input_scale = [signal_to_si(u.name) / u.weight.dc_gain for u in spec.controls]
    input_scale += [gust_weight[name].peak for name in model.gust_names]
    output_scale = [1.0 / m.performance.peak for m in spec.measurements]
    if spec.reduction_scaling == "none":
        input_scale, output_scale = np.ones(len(input_scale)), np.ones(len(output_scale))
    limited = band_limited(model.statespace(), spec.band_rad_s)
    return scaled_balanced_reduction(limited, spec.order, input_scale, output_scale, method)


def _identity(n: int):
    import control

    return control.ss([], [], [], np.eye(n))


def generalised_plant(reduced, spec: DesignSpec, gust_names):
    """Eq. 43 with the weights of ``spec`` as a ``control.StateSpace``.

    ``reduced``: the plant (``control.StateSpace``, inputs [u (spec's controls, rad, N),
    gusts (``gust_names``)], outputs the spec's measurements, SI, no feed-through).
    Returns P with inputs [w_d (spec's disturbances), w_m (ny), u (nu)] and outputs
    [W_s y (ny), W_u u (nu), W_c K u (the spec's combinations), y + W_m w_m (ny)].
    """
    import control

    a, b, c = np.asarray(reduced.A), np.asarray(reduced.B), np.asarray(reduced.C)
    ny, nu, n = c.shape[0], len(spec.controls), a.shape[0]
    b_u = b[:, :nu]
    controls = [u.name for u in spec.controls]
    b_d = np.column_stack([b[:, nu + list(gust_names).index(d.gust)] if d.gust is not None
                           else b_u[:, controls.index(d.control)] for d in spec.disturbances])
    nd, nc = b_d.shape[1], len(spec.combinations)
    sums = np.zeros((nc, nu))  # K: per unit of the combination -> per rad or N of each control
    for i, combo in enumerate(spec.combinations):
        for name, k in zip(combo.controls, combo.coefficients):
            sums[i, controls.index(name)] = k / signal_to_si(name)
    d = np.zeros((2 * ny + nu + nc, nd + ny + nu))
    d[ny:ny + nu, nd + ny:] = np.eye(nu)
    d[ny + nu:ny + nu + nc, nd + ny:] = sums
    d[ny + nu + nc:, nd:nd + ny] = np.eye(ny)
    plant = control.ss(a, np.hstack([b_d, np.zeros((n, ny)), b_u]), np.vstack([c, np.zeros((nu + nc, n)), c]), d)
    w_s = [m.performance.statespace() for m in spec.measurements]
    w_u = [u.weight.statespace(1.0 / signal_to_si(u.name)) for u in spec.controls]  # per deg -> per rad
    w_c = [combo.weight.statespace() for combo in spec.combinations]  # per unit of the sum
    w_d = [dist.weight.statespace(1.0 if dist.gust is not None else signal_to_si(dist.control))
           for dist in spec.disturbances]
    w_m = [m.noise.statespace() for m in spec.measurements]
    left = control.append(*w_s, *w_u, *w_c, _identity(ny))
    right = control.append(*w_d, *w_m, _identity(nu))
    return left * plant * right


def synthesise(plant, n_controls: int, n_measurements: int, margin: float = 0.1, decay_rate: float = 0.0):
    """Central H-infinity controller of the generalised plant ``plant``
    (``control.StateSpace``, the last ``n_controls`` inputs and ``n_measurements`` outputs
    are u and y) at ``(1 + margin) gamma_opt`` (slycot ``sb10ad``), synthesised on the plant
    shifted by ``decay_rate`` [1/s] and shifted back.

    Returns
    -------
    (ak, bk, ck, dk), gamma, gamma_opt

    Raises
    ------
    DesignFailed
        If sb10ad finds no stabilising controller (the message is slycot's).
    """
    from slycot import sb10ad
    from slycot.exceptions import SlycotError

    a, b, c, d = (np.asarray(m, float) for m in (plant.A, plant.B, plant.C, plant.D))
    shifted = a + decay_rate * np.eye(len(a))
    n, m = b.shape
    p = c.shape[0]
    try:
        gamma_opt = float(sb10ad(n, m, p, n_controls, n_measurements, 1e8, shifted, b, c, d, job=1)[0])
        gamma = (1.0 + margin) * gamma_opt
        ak, bk, ck, dk = sb10ad(n, m, p, n_controls, n_measurements, gamma, shifted, b, c, d, job=4)[1:5]
    except SlycotError as exc:
        raise DesignFailed(f"design: H-infinity synthesis failed: {' '.join(str(exc).split())}") from None
    return (ak - decay_rate * np.eye(len(ak)), bk, ck, dk), float(gamma), gamma_opt


def closed_loop_matrix(a, b_u, c, controller) -> np.ndarray:
    """Closed-loop A of plant (a, b_u, c, D = 0) with u = controller(y)."""
    ak, bk, ck, dk = controller
    return np.block([[a + b_u @ dk @ c, b_u @ ck], [bk @ c, ak]])


def weighted_norm(plant, controller, n_controls: int, n_measurements: int) -> float:
    """H-infinity norm of the lower LFT of the generalised plant ``plant`` and the
    controller (A_K, B_K, C_K, D_K): w -> z (slycot ``ab13dd``); inf if unstable."""
    import control

    loop = plant.lft(control.ss(*controller), n_controls, n_measurements)
    if loop.nstates and np.max(np.linalg.eigvals(np.asarray(loop.A)).real) >= 0.0:
        return float("inf")
    return float(control.linfnorm(loop, tol=1e-6)[0])


def design(system: AeroelasticSystem, trim_result: TrimResult, spec: DesignSpec) -> HinfDesign:
    """The H-infinity controller of ``spec`` for ``system`` at ``trim_result``: design
    model, band limitation and scaled balanced truncation, generalised plant, synthesis
    and checks (module docstring).

    Raises
    ------
    TrimFailed
        If the trim did not converge.
    DesignSpecError
        A channel of ``spec`` the model does not have.
    DesignFailed
        If the synthesis fails or the controller does not stabilise the full-order model.
    """
    model = design_model(system, trim_result, spec)
    nu, ny = model.b_u.shape[1], model.c.shape[0]
    reduced = reduce_model(model, spec)
    plant = generalised_plant(reduced, spec, model.gust_names)
    controller, gamma, gamma_opt = synthesise(plant, nu, ny, spec.gamma_margin, spec.decay_rate_1_s)
    ar, br, cr = np.asarray(reduced.A), np.asarray(reduced.B), np.asarray(reduced.C)
    poles_reduced = np.linalg.eigvals(closed_loop_matrix(ar, br[:, :nu], cr, controller))
    poles_full = np.linalg.eigvals(closed_loop_matrix(model.a, model.b_u, model.c, controller))
    stable_full = bool(np.all(poles_full.real < 0.0))
    norm_full = (weighted_norm(generalised_plant(model.statespace(), spec, model.gust_names), controller, nu, ny)
                 if stable_full else np.inf)
    result = HinfDesign(*controller, gamma=gamma, gamma_opt=gamma_opt, poles_reduced=poles_reduced,
                        poles_full=poles_full, open_loop_poles_full=np.linalg.eigvals(model.a),
                        hinf_norm=weighted_norm(plant, controller, nu, ny), hinf_norm_full=norm_full,
                        order=ar.shape[0], input_names=model.measurement_names, output_names=model.control_names,
                        full_model=model, reduced_model=reduced, spec=spec)
    if not result.stable:
        raise DesignFailed(unstable_reason(poles_full, result.open_loop_poles_full, system.layout.n_modes))
    return result


def unstable_reason(closed_loop, open_loop, n_modes: int) -> str:
    """The message of a design whose full-order closed loop has the unstable poles among
    ``closed_loop`` [1/s]: the controller's failure, or, when the worst pole is an unstable
    pole of the open loop ``open_loop`` the controller left in place (within 1e-6 of its
    modulus), the plant's."""
    worst = closed_loop[np.argmax(closed_loop.real)]
    text = f"{worst.real:+.4f}{worst.imag:+.4f}i 1/s"
    left = open_loop[np.argmin(np.abs(open_loop - worst))] if len(open_loop) else None
    if left is not None and left.real > 0.0 and abs(left - worst) <= 1e-6 * max(1.0, abs(worst)):
        return (f"design: the open loop on {n_modes} modes has an unstable pole the controller cannot move "
                f"({text}, {abs(worst.imag):.0f} rad/s); use fewer modes")
    return f"design: the controller does not stabilise the full-order model (pole {text})"


def design_for_structure(structure, n_modes: int, spec: DesignSpec):
    """Trim the free-flying aircraft of ``structure`` on ``n_modes`` modes with the gust
    shapes of ``spec`` and design its H-infinity controller.

    Returns
    -------
    (system, trim_result, HinfDesign)
    """
    from flexase.aero.gust import GustShape
    from flexase.solvers.trim import trimmed_aircraft

    shapes = [getattr(GustShape, d.gust)() for d in spec.gusts]
    system, result = trimmed_aircraft(structure, n_modes, shapes)
    return system, result, design(system, result, spec)
