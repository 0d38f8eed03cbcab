"""Time simulation of the aeroelastic system with the stiff integrator.

A thin layer over :func:`flexase.dynamics.integrate.integrate`: it packs the
control inputs and gust intensities into the integrator's input callable,
supplies the analytic Jacobian, and sets divergence bounds on the modal
amplitudes.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from flexase.dynamics.envelope import Envelope, Watch
from flexase.dynamics.integrate import AEROELASTIC_ATOL, AEROELASTIC_RTOL, IntegrationResult, integrate
from flexase.dynamics.system import AeroelasticSystem


def simulate(system: AeroelasticSystem, x0: np.ndarray, t_end: float, step: float, *,
             inputs: Callable[[float], np.ndarray] | None = None,
             gust: Callable[[float], np.ndarray] | None = None,
             modal_bound: float | None = 1e6, position_bound: float | None = 1e5,
             scheme: str = "trbdf2", on_step=None, save_every: int = 1,
             envelope: Envelope | None = None, interrupted: Callable[[], bool] | None = None) -> IntegrationResult:
    """Integrate eq. 34 from ``x0`` over [0, ``t_end``] s with fixed ``step`` [s].

    Parameters
    ----------
    system : AeroelasticSystem
    x0 : ndarray (system.layout.size,)
    inputs : callable, optional
        ``u(t)`` (n_inputs,): control deflections [rad] and thrusts [N].
    gust : callable, optional
        ``w(t)`` (n_gust,) gust intensities [m/s].
    modal_bound : float, optional
        |q1|, |q2|, |qa| beyond this end the run as diverged.
    position_bound : float, optional
        |r| beyond this [m] ends the run as diverged.
    scheme : {"trbdf2", "trapezoidal"}
    on_step : callable, optional
        ``on_step(t, x)`` after every accepted step; True stops the run.
    envelope : Envelope, optional
        Range of validity (:mod:`flexase.dynamics.envelope`): leaving it ends the run as
        diverged.  None (default): none, the bare equations.
    interrupted : callable, optional
        ``interrupted() -> bool`` polled after every step: True ends the run with status
        ``"interrupted at t = ... s"``.

    Returns
    -------
    IntegrationResult
        ``status`` is ``"completed"``, ``"diverged at t = ... s: ..."`` or
        ``"interrupted at t = ... s"``, with every step computed before it kept.
    """
    lay = system.layout
    nu, ng = system.n_inputs, len(system.gust_shapes)

    def packed(t):
        u = np.zeros(nu) if inputs is None else np.asarray(inputs(t), float)
        w = np.zeros(ng) if gust is None else np.asarray(gust(t), float)
        return np.concatenate([u, w])

    def rhs(t, x, uw):
        return system.rhs(x, uw[:nu], uw[nu:])

    def jac(t, x, uw):
        return system.jacobian(x, uw[:nu], uw[nu:])[0]

    bound = np.full(lay.size, np.inf)
    if modal_bound is not None:
        bound[:lay.qa.stop] = modal_bound
    bound[lay.quat] = 10.0
    if position_bound is not None:
        bound[lay.pos] = position_bound
    watch = on_step
    if envelope is not None or interrupted is not None:
        watch = Watch(system, envelope, gust=gust, interrupted=interrupted, stop=on_step)
    result = integrate(rhs, jac, (0.0, float(t_end)), x0, step, inputs=packed, x_bound=bound,
                       scheme=scheme, on_step=watch, save_every=save_every, rtol=AEROELASTIC_RTOL,
                       atol=AEROELASTIC_ATOL)
    return watch.finish(result) if isinstance(watch, Watch) else result


def structural_energy(system: AeroelasticSystem, x: np.ndarray) -> np.ndarray:
    """1/2 |q1|^2 + 1/2 |q2|^2 [J] for a state (n,) or a history (m, n)."""
    lay = system.layout
    x = np.atleast_2d(x)
    return 0.5 * (np.sum(x[:, lay.q1] ** 2, axis=1) + np.sum(x[:, lay.q2] ** 2, axis=1))
