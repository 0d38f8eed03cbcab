"""The compiled right-hand side and TR-BDF2 step of an
:class:`~flexase.dynamics.system.AeroelasticSystem`: the calls of the kernels of
:mod:`flexase.dynamics.kernels` and :mod:`flexase.dynamics.step_kernel` (loaded by
:mod:`flexase.dynamics.kernel_cache`) with the system's
:class:`~flexase.dynamics.kernel_arrays.KernelArrays`.  The system's numpy path
(``AeroelasticSystem._evaluate``) computes the same; the Jacobian and the shape
derivatives stay there.  Of the system this reads only public names: its
``kernel_arrays``, ``layout``, ``split``, ``gust_matrix`` and ``aero_amplitudes`` (the
last two for gust shapes the kernels do not evaluate).
"""

from __future__ import annotations

import weakref

import numpy as np

from flexase.dynamics import kernel_cache
from flexase.dynamics.iteration_matrix import CondensedSolver
from flexase.dynamics.trbdf2 import GAMMA
from flexase.structure.recovery import DeformedShape

__all__ = ["CompiledRates", "fast_step", "gust_amplitudes", "loop_arguments", "measurement_values",
           "node_offsets"]

_ARGUMENTS = weakref.WeakKeyDictionary()  # system -> (rhs_gust_kernel arguments, loop of a plant alone)
_GUST_ARGUMENTS = weakref.WeakKeyDictionary()  # system -> the arguments of state_gust_amplitudes after (x, w)
_LAST_GUST = weakref.WeakKeyDictionary()  # system -> (x, w, q1g w) of the last step kernel's rate at its end
_NOT_ASKED = np.empty(0)  # the gust amplitudes a kernel call does not return
_LAST_SHAPE = weakref.WeakKeyDictionary()  # system -> (x, w, shape at x, q1g w) of the last gust_amplitudes
_NO_SHAPE = (np.empty((0, 2, 6)), np.empty((0, 2, 6)), np.empty((0, 3)), np.empty((0, 3, 3)), _NOT_ASKED)  # computed
_OUTPUT_FORMS = weakref.WeakKeyDictionary()  # MeasurementSet -> (key of its reference, measurements_of arguments)


class CompiledRates:
    """Right-hand side and deformed shape of ``system`` by the numba kernels."""

    def __init__(self, system):
        self.system = system
        self.data = system.kernel_arrays
        self.rhs_arguments = self.data.rhs_arguments()  # of rhs_kernel after (x, u), built once
        self.gust_arguments = self.data.gust_rhs_arguments() if self.data.gust_compiled else None

    @classmethod
    def of(cls, system) -> "CompiledRates | None":
        """The compiled rates of ``system``, or None without numba (or with ``FLEXASE_NUMBA=0``)."""
        return cls(system) if kernel_cache.load() is not None else None

    def shape(self, q2, quat, pos):
        """(positions (n_nodes, 3), rotations (n_nodes, 3, 3), x2 (E, 2, 6), strains
        (E, 2, 6)) by the compiled kernel."""
        d = self.data
        x2g = np.empty((d.n_elements, 2, 6))
        strain = np.empty((d.n_elements, 2, 6))
        positions = np.empty((d.n_nodes, 3))
        rotations = np.empty((d.n_nodes, 3, 3))
        kernel_cache.load().rhs.shape_kernel(q2, d.phi2, d.compliance, d.lengths, *d.path(), d.reference_node, quat,
                                             pos, x2g, strain, positions, rotations)
        return positions, rotations, x2g, strain

    def rhs(self, x, u, w):
        """dx/dt (see :meth:`AeroelasticSystem.rhs`)."""
        system = self.system
        d = self.data
        kernels = kernel_cache.load().rhs
        x = np.ascontiguousarray(x, dtype=float)
        u = d.no_inputs if u is None else np.ascontiguousarray(u, dtype=float)
        nc = d.n_controls
        if w is None or not d.gust or not np.asarray(w).any():
            return kernels.rhs_kernel(x, u, *self.rhs_arguments)
        if self.gust_arguments is not None and np.shape(w) == d.gust_code.shape:
            return kernels.rhs_gust_kernel(x, u, np.ascontiguousarray(w, dtype=float), _NOT_ASKED,
                                           *self.gust_arguments)
        q1, q2, qa, quat, pos = system.split(x)
        q1a = np.append(q1, d.airspeed) if d.freestream else q1
        dx = np.empty(d.size)
        positions, rotations, x2g, strain = self.shape(q2, quat, pos)
        q1g = system.gust_matrix(DeformedShape(positions, rotations), quat)[0]
        qstar = system.aero_amplitudes(q1, q1g @ np.asarray(w, dtype=float))
        kernels.rates_kernel(q1a, qstar, q2, qa, quat, u[:nc], u[nc:], *d.rates_arguments(), x2g, strain, rotations,
                             dx, d.i_q2, d.i_qa, d.i_quat)
        return dx


def _same_bits(kept: np.ndarray, a) -> bool:
    """``a`` has the shape and the very bits of the float array ``kept`` (what a reuse at a
    state needs; cheaper than ``np.array_equal``, and stricter: -0.0 is not 0.0)."""
    a = np.asarray(a, dtype=float)
    return a.shape == kept.shape and a.tobytes() == kept.tobytes()


def gust_amplitudes(system, x, w):
    """q1g w (N,): the modal velocity of the gust intensities ``w`` (n_gust,) [m/s] at the
    deformed shape of the state ``x`` (``system.gust_matrix(...)[0] @ w``) by the compiled
    kernel, or None when the system's gust shapes are not compiled ones (or no numba)."""
    loaded = kernel_cache.load()
    if loaded is None or not system.compiled:
        return None
    d = system.kernel_arrays
    if not d.gust_compiled or np.shape(w) != d.gust_code.shape:
        return None
    last = _LAST_GUST.get(system)  # a step that ended at x evaluated them with its rate there
    if last is not None and _same_bits(last[0], x) and _same_bits(last[1], w):
        return last[2].copy()
    arguments = _GUST_ARGUMENTS.get(system)
    if arguments is None:  # built once per system: the envelope asks after every step
        arguments = _GUST_ARGUMENTS[system] = (
            d.phi2, d.compliance, d.lengths, *d.path(), int(d.reference_node), int(d.n_nodes), int(d.i_q2),
            int(d.i_quat), d.strip_nodes, d.strip_rotation, d.gust_fit, d.gust_code, d.gust_y0, d.gust_length)
    x, w = np.array(x, dtype=float), np.array(w, dtype=float)
    q1g, shape = loaded.step.state_gust_amplitudes(x, w, *arguments)
    _LAST_SHAPE[system] = (x, w, shape, q1g.copy())  # the shape and gust term at x, for a step starting there
    return q1g


def measurement_values(measurements, x, x_ref=None) -> np.ndarray | None:
    """The values (m,) of ``measurements`` (a :class:`~flexase.dynamics.measurements.MeasurementSet`,
    in its order and units) at the state ``x`` with Psi from the reference state ``x_ref``
    (None: the undeformed frames), by the compiled kernel; None without numba, for a system
    on the numpy path or for measurements that are not of the kernel's linear form (then
    ``measurements.evaluate`` gives them)."""
    system = measurements.system
    loaded = kernel_cache.load()
    if loaded is None or not system.compiled:
        return None
    lay = system.layout
    # the linear form's Psi is of the reference node, whose frame is its quaternion's: that is
    # all it takes of the reference state
    key = None if x_ref is None else np.asarray(x_ref, float)[lay.quat].tobytes()
    form = _OUTPUT_FORMS.get(measurements)
    if form is None or form[0] != key:
        linear = measurements.linear_form(x_ref)
        arguments = None if linear is None else (
            *(np.ascontiguousarray(a, dtype=float) for a in (linear[0], linear[1], linear[2])),
            np.ascontiguousarray(linear[3], dtype=np.int64), np.ascontiguousarray(linear[4], dtype=float),
            int(lay.q2.start), int(lay.quat.start))
        form = _OUTPUT_FORMS[measurements] = (key, arguments)
    if form[1] is None:
        return None
    return loaded.step.measurements_of(np.ascontiguousarray(x, dtype=float), *form[1])


def loop_arguments(data, rows_q1=None, offsets=None, rows_q2=None, psi_comp=None, psi_ref=None, y0=None, a=None,
                   b=None, c=None, d=None, u0=None, held=None, command_map=None, lower=None,
                   upper=None) -> tuple:
    """The ``loop`` argument of :func:`flexase.dynamics.step_kernel.trbdf2_step`: a plant
    alone (no arguments but ``data``, the system's :class:`KernelArrays`), or closed by the
    linear controller ``z' = A z + B dy``, ``u = clip(held + command_map (u0 + C z + D dy),
    lower, upper)`` on the measurements of
    :meth:`flexase.dynamics.measurements.MeasurementSet.linear_form` (rows in the
    controller's order) minus ``y0``.  Shapes: rows (ny, N), (ny, Ne); A (nk, nk), B (nk, ny),
    C (nu, nk), D (nu, ny), u0 (nu,), held, lower, upper (n_inputs,), command_map
    (n_inputs, nu); SI units, commands as the controller gives them (``command_map`` turns
    them into the plant's [rad, N])."""
    c_ = np.ascontiguousarray
    if y0 is None:
        n, ne, nu = data.n_modes, data.omega_e.shape[0], data.no_inputs.shape[0]
        return (int(data.size), np.zeros((0, n)), np.zeros(0), np.zeros((0, ne)), np.zeros(0, np.int64),
                np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)),
                np.zeros((0, 0)), np.zeros(0), np.zeros(nu), np.zeros((nu, 0)), np.zeros(nu), np.zeros(nu),
                int(data.i_q2), int(data.i_quat))
    def f(v):
        return c_(v, dtype=float)
    return (int(data.size), f(rows_q1), f(offsets), f(rows_q2), c_(psi_comp, dtype=np.int64), f(psi_ref), f(y0),
            f(a), f(b), f(c), f(d), f(u0), f(held), f(command_map), f(lower), f(upper), int(data.i_q2),
            int(data.i_quat))


def fast_step(system, u, gust=None, loop=None, rate_at_end=False):
    """The ``fast_step`` of :func:`flexase.dynamics.integrate.integrate` for ``system``
    with the inputs ``u`` held, or None (no numba, ``FLEXASE_NUMBA=0``, or a system
    that does not run on the compiled kernels, e.g. the tensor path).

    Parameters
    ----------
    system : AeroelasticSystem
        Integrated alone (a state of its ``layout.size``, no servo states), or with the
        controller states of ``loop`` after it.
    u : ndarray (system.n_inputs,)
        Control deflections [rad] then engine thrusts [N] (unused with a ``loop``).
    gust : callable, optional
        ``w(t)`` (n_gust,) [m/s] of the run, evaluated at the two stage times of a step
        (t + gamma h, t + h) and passed to the kernel when every gust shape is a compiled
        one (``system.kernel_arrays.gust_compiled``); else the compiled step declines a
        step in which a gust acts at a stage time (the Python path takes it).
    loop : tuple, optional
        The controller of a closed loop (:func:`loop_arguments`).
    rate_at_end : bool
        Also return the rate at the new state, where the next step starts (a run of many
        steps, or a plant whose inputs stay as they are for its next ``do_step``).  With a
        gust acting there, the rate's gust amplitudes serve :func:`gust_amplitudes` at that
        state (the envelope's check) without a second evaluation.  A step called with ``fx``
        None evaluates the rate at its start itself (counted), on the deformed shape and the
        gust term that :func:`gust_amplitudes` left for that state, if it did.

    Returns
    -------
    callable or None
    """
    loaded = kernel_cache.load()
    if loaded is None or not system.compiled:
        return None
    data = system.kernel_arrays
    u = np.ascontiguousarray(u, dtype=float)
    arguments = _ARGUMENTS.get(system)
    if arguments is None:  # built once per system: a plant builds a step per do_step
        own = loop_arguments(data)
        arguments = _ARGUMENTS[system] = (data.gust_rhs_arguments(), own, np.zeros(data.size + own[7].shape[0]),
                                          np.zeros(len(data.gust_code) if data.gust_compiled else 0))
    rhs_args, calm = arguments[0], arguments[3]  # calm: no gust at any time (read only)
    loop, held = (arguments[1], arguments[2]) if loop is None else (loop, np.zeros(data.size + loop[7].shape[0]))
    size = held.shape[0]  # held: the predictors' input terms of a step with the inputs held (read only)
    acts = gust is not None and data.gust
    n_gust = calm.shape[0]
    n_modes = data.n_modes
    trbdf2_step, ok = loaded.step.trbdf2_step, loaded.step.OK

    def step(t, x, fx, h, solve, eta, kappa, max_iter, rtol, atol, p1=None, p2=None):
        if not isinstance(solve, CondensedSolver) or x.shape[0] != size:
            return None
        p1 = held if p1 is None else np.ascontiguousarray(p1, dtype=float)
        p2 = held if p2 is None else np.ascontiguousarray(p2, dtype=float)
        w_start = w_gamma = w_end = calm
        if acts:
            if fx is None:
                w_start = np.ascontiguousarray(gust(t), dtype=float).reshape(-1)
            w_gamma = np.ascontiguousarray(gust(t + GAMMA * h), dtype=float).reshape(-1)
            w_end = np.ascontiguousarray(gust(t + h), dtype=float).reshape(-1)
            if not data.gust_compiled:
                if w_start.any() or w_gamma.any() or w_end.any():
                    return None
                w_start = w_gamma = w_end = calm
            elif w_start.shape != (n_gust,) or w_gamma.shape != (n_gust,) or w_end.shape != (n_gust,):
                return None
        amplitudes = np.full(n_modes, np.nan) if rate_at_end and n_gust and w_end.any() else _NOT_ASKED
        shape = _NO_SHAPE
        if fx is None and acts and w_start.any():  # the envelope's gust term at x left its deformed shape
            last = _LAST_SHAPE.get(system)
            if last is not None and _same_bits(last[0], x[:data.size]):
                shape = (*last[2], last[3] if _same_bits(last[1], w_start) else _NOT_ASKED)
        status, x1, theta, eta_new, counts, f1 = trbdf2_step(x, _NOT_ASKED if fx is None else fx, float(h), float(eta),
                                                             float(kappa), int(max_iter), float(rtol), float(atol), u,
                                                             w_start, w_gamma, w_end, rhs_args, loop, solve.arrays,
                                                             rate_at_end, p1, p2, amplitudes, shape)
        if status != ok:
            return None
        if amplitudes.size and not np.isnan(amplitudes[0]):  # for the envelope's check at x1 (gust_amplitudes)
            _LAST_GUST[system] = (x1[:data.size].copy(), w_end.copy(), amplitudes)
        return (x1, float(theta), float(eta_new), (int(counts[0]), int(counts[1]), int(counts[2])),
                f1 if rate_at_end else None)

    return step


def node_offsets(system, states: np.ndarray, node: int, chunk: int = 512) -> np.ndarray | None:
    """Position of ``node`` relative to the system's reference node, in the reference node's
    deformed axes [m], for each row of ``states`` (n_states, n_x): (n_states, 3), by the
    compiled shape kernel ``chunk`` states at a time; None without the compiled kernels."""
    if not system.compiled:  # a compiled system has the kernels loaded
        return None
    kernels = kernel_cache.load()
    d = system.kernel_arrays
    q2s = np.asarray(states, float)[:, system.layout.q2]
    out = np.empty((len(q2s), 3))
    for start in range(0, len(q2s), chunk):
        kernels.rhs.node_offsets_kernel(np.ascontiguousarray(q2s[start:start + chunk]), d.phi2, d.compliance,
                                        d.lengths, *d.path(), d.reference_node, d.n_nodes, int(node),
                                        out[start:start + chunk])
    return out
