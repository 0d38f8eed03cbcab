"""Modal energy and nonlinear-coupling contributions along a response
(paper Sec. IV.D, Tables 4 and 5).

In the intrinsic modal form the modal amplitudes are the primary variables
and every nonlinearity is a quadratic coupling between them, so a simulated
response can be taken apart mode by mode and coupling by coupling:

* :func:`energy_contributions` (Table 4): the r.m.s. over time of the change
  of each mode's energy from the trim, ``1/2 q1_j^2 - 1/2 q1_j(0)^2`` and
  ``1/2 q2_j^2 - 1/2 q2_j(0)^2`` (the modes are mass- and
  compliance-normalised, so these are kinetic and strain energies in J).
* :func:`nonlinear_contributions` (Table 5): the part of ``q1_j'`` (and
  ``q2_j'``) that the linearisation about the trim leaves out,
  ``f(x, u, w) - f0 - J dx - J_u du - J_w w``, split into the contribution
  of every pair of deviations from the trim.  The pair ``(k, l)`` of a
  quadratic coupling ``G`` contributes ``(G_jkl + G_jlk) d_k d_l``
  (``G_jkk d_k^2`` for ``k = l``).  The couplings are -Gamma1 and the
  aerodynamic H1 + sum_c u_c H3_c (pairs of velocity amplitudes,
  ``q1_k*q1_l``; the aerodynamic terms use the air-relative amplitudes q1*
  of eq. 32), -Gamma2 (``q2_k*q2_l``), Gamma3 (``q1_k*q2_l`` in ``q2'``),
  V H2 (``q1_k*qa_m``, all lag terms of amplitude m) and the control
  surfaces (``<control>*q1_l``, a deflection change times an amplitude
  change through H3).  Gravity through the deformed orientation is not
  quadratic; its whole nonlinear remainder is one column, ``gravity``.
  ``other`` is what the listed columns leave: the pairs not listed and the
  gust field's dependence on the deformed shape.  That is the ``deviation``
  reading; :data:`READINGS` also offers the terms of the full amplitudes,
  trim values included (``full``, the reading whose magnitudes are the
  paper's, docs/paper.md), and their change from the trim (``increment``).

Modes are numbered from 1 as in the paper: the six rigid-body modes first
(lateral, forward, vertical, pitch, roll, yaw), then the elastic ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexase import limits
from flexase.analyses.report import Report, detail
from flexase.dynamics.tensor_form import TensorSystem
from flexase.errors import InputError
from flexase.io import interrupt


READINGS = ("deviation", "full", "increment")
"""Readings of "the contribution of a nonlinear coupling" (Table 5): for the pair (k, l)
of a quadratic coupling G, ``(G_jkl + G_jlk) d_k d_l`` with d the deviations from the trim
(``deviation``), ``(G_jkl + G_jlk) q_k q_l`` with the full amplitudes (``full``), or
``(G_jkl + G_jlk) (q_k q_l - q0_k q0_l)`` (``increment``)."""


def _time_weights(t: np.ndarray) -> np.ndarray:
    """Trapezoidal weights (m,) that turn a sum over samples into a time
    average over [t[0], t[-1]] (equal weights for a single sample)."""
    t = np.asarray(t, float)
    if len(t) < 2 or t[-1] <= t[0]:
        return np.full(len(t), 1.0 / max(len(t), 1))
    dt = np.diff(t)
    w = np.zeros(len(t))
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w / (t[-1] - t[0])


def _time_rms(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """r.m.s. over time of ``values`` (m, ...) sampled at ``t`` (m,) [s]."""
    return np.sqrt(np.tensordot(_time_weights(t), np.asarray(values) ** 2, axes=1))


@dataclass(frozen=True)
class EnergyContributions:
    """Table 4: r.m.s. change of every mode's energy from the trim.

    Attributes
    ----------
    mode_numbers : ndarray of int, shape (N,)
        Paper numbering (1-based; rigid-body modes 1-6 first).
    mode_types : list of str, length N
    omega_rad_s : ndarray, shape (N,)
        Natural frequencies (0 for rigid-body modes).
    q1_rms_J : ndarray, shape (N,)
        r.m.s. of 1/2 q1_j^2 - 1/2 q1_j(0)^2 [J].
    q2_rms_J : ndarray, shape (N,)
        The same for q2_j [J]; NaN for rigid-body modes (no strain mode).
    """

    mode_numbers: np.ndarray
    mode_types: list
    omega_rad_s: np.ndarray
    q1_rms_J: np.ndarray
    q2_rms_J: np.ndarray

    def rows(self) -> list[dict]:
        """One dict per mode (for CSV or JSON)."""
        return [{"mode": int(n), "type": t, "omega_rad_s": float(w), "q1_rms_J": float(a),
                 "q2_rms_J": None if np.isnan(b) else float(b)}
                for n, t, w, a, b in zip(self.mode_numbers, self.mode_types, self.omega_rad_s,
                                         self.q1_rms_J, self.q2_rms_J)]


def energy_contributions(system, t: np.ndarray, states: np.ndarray,
                         x_trim: np.ndarray) -> EnergyContributions:
    """Table 4 of a response.

    Parameters
    ----------
    system : AeroelasticSystem
    t : ndarray, shape (m,)
        Sample times [s].
    states : ndarray, shape (m, n_states)
        Plant states along the response (extra trailing columns, e.g. a
        controller's, are ignored).
    x_trim : ndarray, shape (n_states,)
        The trim the energies are measured from.
    """
    lay = system.layout
    t, states = _checked_samples(system, t, states)
    q1, q2 = states[:, lay.q1], states[:, lay.q2]
    de1 = 0.5 * (q1 ** 2 - x_trim[lay.q1] ** 2)
    de2 = 0.5 * (q2 ** 2 - x_trim[lay.q2] ** 2)
    modes = system.modes
    q2_rms = np.full(lay.n_modes, np.nan)
    q2_rms[modes.elastic] = _time_rms(t, de2)
    return EnergyContributions(np.arange(1, lay.n_modes + 1), modes.modes.mode_types(),
                               np.asarray(modes.omega, float), _time_rms(t, de1), q2_rms)


@dataclass(frozen=True)
class NonlinearContributions:
    """Table 5: r.m.s. of the nonlinear contributions to chosen modal rates.

    Attributes
    ----------
    rows : list of str
        The rates analysed, e.g. ``"q1_7"`` (``q1_7'``) or ``"q2_7"``.
    pairs : list of str
        Column labels, e.g. ``"q1_2*q1_3"``, ``"q2_7*q2_7"``, ``"q1_7*qa_7"``
        (``qa_m``: the lag states of velocity amplitude m, all lag terms).
    rms : ndarray, shape (n_rows, n_pairs)
        r.m.s. over time of each pair's contribution to each rate [unit of
        the rate]; 0 where the pair does not enter that rate.
    other_rms : ndarray, shape (n_rows,)
        r.m.s. of what the listed pairs leave of the remainder: the pairs not
        listed and the non-quadratic nonlinearity (module docstring).
    total_rms : ndarray, shape (n_rows,)
        r.m.s. of the whole nonlinear remainder of each rate.
    """

    rows: list
    pairs: list
    rms: np.ndarray
    other_rms: np.ndarray
    total_rms: np.ndarray

    def as_rows(self) -> list[dict]:
        """One dict per rate: every pair, ``other`` and ``total`` (for CSV or JSON)."""
        return [{"rate": r, **{p: float(v) for p, v in zip(self.pairs, self.rms[i])},
                 "other": float(self.other_rms[i]), "total": float(self.total_rms[i])}
                for i, r in enumerate(self.rows)]


def _checked_samples(system, t, states, inputs=None, gusts=None):
    """Validate the sample arrays of a response: t (m,) increasing, states
    (m, >= state size), inputs (m, n_inputs), gusts (m, n_gust)."""
    lay = system.layout
    t = np.asarray(t, float).ravel()
    states = np.atleast_2d(np.asarray(states, float))
    m = len(t)
    if m == 0 or states.shape[0] != m or states.shape[1] < lay.size:
        raise InputError(f"states has shape {states.shape}, expected ({m}, >= {lay.size}) for {m} times")
    if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise InputError("sample times must be finite and strictly increasing")
    out = [t, states[:, :lay.size]]
    for name, values, width in (("inputs", inputs, system.n_inputs), ("gusts", gusts, len(system.gust_shapes))):
        if values is None:
            continue
        values = np.asarray(values, float)
        if values.shape != (m, width):
            raise InputError(f"{name} has shape {values.shape}, expected ({m}, {width})")
        out.append(values)
    return out


def _pair_terms(g: np.ndarray, a: np.ndarray, b: np.ndarray, symmetric: bool) -> np.ndarray:
    """Contributions of every pair to sum_kl g_jkl a_k b_l: (rows, K, L).

    With ``symmetric`` (a and b the same vector), the (k, l) and (l, k)
    entries are added into the upper triangle and the lower one is zeroed.
    """
    terms = g * a[None, :, None] * b[None, None, :]
    if symmetric:
        terms = np.triu(terms + np.swapaxes(np.tril(terms, -1), 1, 2))
    return terms


def _all_terms(family: dict, n1: int) -> np.ndarray:
    """Sum of every pair term of every family per row (n1 q1 rows, then the q2 rows)."""
    q1 = sum(v.sum(axis=(1, 2)) for f, v in family.items() if f != "q1q2")
    return np.concatenate([np.zeros(n1) + q1, family["q1q2"].sum(axis=(1, 2))])


def _kept_terms(family: dict, kept: dict, n1: int) -> np.ndarray:
    """Sum per row of the kept columns ``{family: (k indices, m indices)}``."""
    out = np.zeros(n1 + len(family["q1q2"]))
    for f, (ks, ms) in kept.items():
        part = family[f][:, ks, ms].sum(axis=1)
        if f == "q1q2":
            out[n1:] += part
        else:
            out[:n1] += part
    return out


def _parse_rows(system, rows):
    """(q1 rows, q2 rows, order): the mode indices of the ``q1_j`` and the
    elastic indices of the ``q2_j`` names in ``rows``, and for each name, in
    the order given, its position in [q1 rows..., q2 rows...]."""
    lay = system.layout
    q1_rows, q2_rows, kinds = [], [], []
    for name in rows:
        i = system.state_index(name)
        if i < lay.q1.stop:
            kinds.append((0, len(q1_rows)))
            q1_rows.append(i - lay.q1.start)
        else:
            kinds.append((1, len(q2_rows)))
            q2_rows.append(i - lay.q2.start)
    order = [k if kind == 0 else len(q1_rows) + k for kind, k in kinds]
    return q1_rows, q2_rows, order


class _PairModel:
    """The exact nonlinear remainder of the chosen rates at one sample and
    its split into pair terms (one array per family, rows x K x L); with
    another ``reading`` than ``"deviation"``, the quadratic terms of the full
    amplitudes (``"full"``) or their change from the trim (``"increment"``)."""

    def __init__(self, system: TensorSystem, exact, x0, u0, q1_rows, q2_rows, reading: str = "deviation"):
        lay = system.layout
        self.reading = reading
        self.system, self.exact, self.lay = system, exact, lay
        self.q1_rows, self.q2_rows = q1_rows, q2_rows
        self.x0, self.u0 = x0, u0
        self.w0 = np.zeros(len(system.gust_shapes))
        ct = system.tensors
        self.g1 = -ct.gamma1[q1_rows]  # (r1, Na, Na)
        self.g2 = -ct.gamma2[q1_rows]  # (r1, Ne, Ne)
        self.g3 = ct.gamma3[q2_rows]  # (r2, Na, Ne)
        self.aero = system.h1 is not None
        if self.aero:
            self.h1 = system.h1[q1_rows]
            self.h3 = [h[q1_rows] for h in system.h3]
            self.h2 = system.h2[q1_rows]  # (r1, Na, n_lag, Na)
        self.a0 = system.aero_amplitudes(x0[lay.q1])
        self.trim_family = self._products(x0, u0, self.w0) if reading == "increment" else None
        if reading == "deviation":  # the linearisation about the trim: only this reading subtracts it
            self.f0 = exact.rhs(x0, u0, self.w0)
            self.jx, self.ju, self.jw = exact.jacobian(x0, u0, self.w0)
            self.s0 = self._star(x0, self.w0)
            self.qa0 = x0[lay.qa].reshape(lay.n_lag, lay.n_aero)
            eta_g, deta_g = exact.gravity_terms(exact.shape(x0, derivatives=True), x0[lay.quat], jacobian=True)
            self.g_0, self.g_jac = eta_g[q1_rows], deta_g[q1_rows]

    # The shape-dependent terms are taken from `exact`, whose right-hand side
    # at the same state has just computed (and kept) the deformed shape.
    def _gravity(self, x):
        """Modal gravity load of the q1 rows at state x."""
        return self.exact.gravity_terms(self.exact.shape(x), x[self.lay.quat])[0][self.q1_rows]

    def _star(self, x, w):
        exact, lay = self.exact, self.lay
        if not self.aero or len(w) == 0:
            return exact.aero_amplitudes(x[lay.q1])
        q1g, _, _ = exact.gust_matrix(exact.shape(x), x[lay.quat])
        return exact.aero_amplitudes(x[lay.q1], q1g @ w)

    def _products(self, x, u, w):
        """{family: (rows, K, L)}: every quadratic term of the full amplitudes at
        (x, u, w), trim values included; gravity as the whole modal load; the
        control surfaces inside the aerodynamic pairs (h = H1 + sum_c u_c H3_c)."""
        lay, system = self.lay, self.system
        a, q2 = system.aero_amplitudes(x[lay.q1]), x[lay.q2]
        family = {"q1q1": _pair_terms(self.g1, a, a, True), "q2q2": _pair_terms(self.g2, q2, q2, True),
                  "q1q2": _pair_terms(self.g3, a, q2, False), "gravity": self._gravity(x)[:, None, None]}
        if self.aero:
            s = self._star(x, w)
            h = self.h1 + sum(uc * hc for uc, hc in zip(u, self.h3))
            family["q1q1"] = family["q1q1"] + _pair_terms(h, s, s, True)
            qa = x[lay.qa].reshape(lay.n_lag, lay.n_aero)
            family["q1qa"] = system.airspeed * np.einsum("jklm,k,lm->jkm", self.h2, s, qa)
        return family

    def sample(self, x, u, w):
        """(remainder (r1 + r2,), {family: (rows, K, L)}); in the ``"full"`` and
        ``"increment"`` readings the remainder is the sum of every term."""
        lay, system = self.lay, self.system
        if self.reading != "deviation":
            family = self._products(x, u, w)
            if self.trim_family is not None:
                family = {f: v - self.trim_family[f] for f, v in family.items()}
            return _all_terms(family, len(self.q1_rows)), family
        full = self.exact.rhs(x, u, w) - self.f0 - self.jx @ (x - self.x0) - self.ju @ (u - self.u0) \
            - self.jw @ w
        remainder = np.concatenate([full[lay.q1][self.q1_rows], full[lay.q2][self.q2_rows]])
        da = system.aero_amplitudes(x[lay.q1]) - self.a0
        dq2 = x[lay.q2] - self.x0[lay.q2]
        gravity = self._gravity(x) - self.g_0 - self.g_jac @ (x - self.x0)
        family = {"q1q1": _pair_terms(self.g1, da, da, True), "q2q2": _pair_terms(self.g2, dq2, dq2, True),
                  "q1q2": _pair_terms(self.g3, da, dq2, False), "gravity": gravity[:, None, None]}
        if self.aero:
            ds = self._star(x, w) - self.s0
            h = self.h1 + sum(uc * hc for uc, hc in zip(u, self.h3))
            family["q1q1"] = family["q1q1"] + _pair_terms(h, ds, ds, True)
            dqa = x[lay.qa].reshape(lay.n_lag, lay.n_aero) - self.qa0
            family["q1qa"] = system.airspeed * np.einsum("jklm,k,lm->jkm", self.h2, ds, dqa)
            if self.h3:
                du = (u - self.u0)[:len(self.h3)]
                family["uq1"] = np.stack([
                    duc * (np.einsum("jkl,k->jl", hc, self.s0) + np.einsum("jkl,l->jk", hc, self.s0)) * ds[None]
                    for duc, hc in zip(du, self.h3)], axis=1)  # (r1, n_c, Na)
        return remainder, family


def nonlinear_contributions(system: TensorSystem, t: np.ndarray, states: np.ndarray,
                            inputs: np.ndarray, gusts: np.ndarray, x_trim: np.ndarray,
                            u_trim: np.ndarray, rows: list[str], *, top: int | None = None,
                            remainder_system=None, reading: str = "deviation",
                            pairs: list[str] | None = None) -> NonlinearContributions:
    """Table 5 of a response.

    Parameters
    ----------
    system : TensorSystem
        The plant with its coupling tensors (the pair terms need them).
    t : ndarray, shape (m,)
        Sample times [s].
    states : ndarray, shape (m, n_states)
        Plant states (trailing controller columns are ignored).
    inputs : ndarray, shape (m, n_inputs)
        Plant inputs along the response [rad, N].
    gusts : ndarray, shape (m, n_gust)
        Gust intensities [m/s].
    x_trim, u_trim : ndarray
        The trim state and inputs the linearisation is made about.
    rows : list of str
        Rates to analyse: ``"q1_j"`` or ``"q2_j"`` with j the paper's 1-based
        mode number (a ``q2`` row needs an elastic mode).
    top : int, optional
        List only the pairs among the ``top`` largest of some row (the rest
        go into ``other``, computed exactly in a second pass).
    pairs : list of str, optional
        Pair labels (``"q2_7*q2_7"``, lower mode first) listed with the ``top`` ones
        whatever their size (where they occur).
    remainder_system : AeroelasticSystem, optional
        The system whose right-hand side and Jacobian give the exact nonlinear
        remainder; by default ``system`` itself.  Pass the nodal system of the
        same modes to take the remainder by the independent nodal path (the
        pairs then account for it to the tensor/nodal agreement, 1e-12).
    reading : {"deviation", "full", "increment"}
        What a pair's contribution is (:data:`READINGS`, docs/paper.md): the product of
        the deviations from the trim (the linearisation's remainder), the whole quadratic
        term of the full amplitudes (trim values included), or that term's change from
        its trim value (the remainder plus the linear cross terms).  Outside
        ``"deviation"`` the total is the sum of every term and ``other`` the unlisted ones.

    Returns
    -------
    NonlinearContributions

    Raises
    ------
    InputError
        Not a TensorSystem, a bad row, ``top`` or ``reading``, samples of the wrong shape,
        or a label in ``pairs`` that is no pair of the system.
    """
    if not isinstance(system, TensorSystem):
        raise InputError("nonlinear_contributions needs a TensorSystem (the pair terms come from its tensors)")
    lay = system.layout
    elastic = [int(e) for e in system.modes.elastic]
    q1_rows, q2_rows, order = _parse_rows(system, rows)
    n1 = len(q1_rows)
    if top is not None and top < 1:
        raise InputError(f"top = {top}: must be at least 1")
    if reading not in READINGS:
        raise InputError(f"reading = {reading!r}: must be one of {', '.join(READINGS)}")
    t, states, inputs, gusts = _checked_samples(system, t, states, inputs, gusts)
    if remainder_system is not None and (remainder_system.layout != lay
                                         or len(remainder_system.gust_shapes) != len(system.gust_shapes)):
        raise InputError("remainder_system has another state layout or gust count than system")
    model = _PairModel(system, system if remainder_system is None else remainder_system,
                       np.asarray(x_trim, float), np.asarray(u_trim, float), q1_rows, q2_rows, reading)
    na = len(model.a0)
    q1_labels = [f"q1_{k + 1}" for k in range(lay.n_modes)] + ["q1_freestream"] * (na - lay.n_modes)
    q2_labels = [f"q2_{e + 1}" for e in elastic]
    names = {"q1q1": (q1_labels, q1_labels), "q2q2": (q2_labels, q2_labels),
             "q1qa": (q1_labels, [f"qa_{m + 1}" for m in range(na)]), "q1q2": (q1_labels, q2_labels),
             "uq1": (list(system.control_names), q1_labels), "gravity": (["gravity"], [""])}
    for label in pairs or ():
        left, _, right = str(label).partition("*")
        if label != "gravity" and not any(left in xs and right in ys for xs, ys in names.values()):
            raise InputError(f"pairs: {label!r} is no pair of this system (e.g. 'q1_2*q1_3', 'q2_7*q2_7', "
                             f"'q1_2*qa_1', '<control>*q1_2', 'gravity')")
    weights = _time_weights(t)

    def each_sample():
        for weight, x, u, w in zip(weights, states, inputs, gusts):
            yield (weight, *model.sample(x, u, w))

    squares, total_sq, other_sq = {}, 0.0, 0.0
    for weight, remainder, family in each_sample():
        for f, v in family.items():
            squares[f] = squares.get(f, 0.0) + weight * v ** 2
        total_sq = total_sq + weight * remainder ** 2
        other_sq = other_sq + weight * (remainder - _all_terms(family, n1)) ** 2

    columns = []  # (label, family, k, m, column of rms over all rows)
    for f, sq in squares.items():
        if len(sq) == 0:
            continue
        rms = np.sqrt(sq)
        offset = n1 if f == "q1q2" else 0
        for k, m in zip(*np.nonzero(rms.max(axis=0))):
            col = np.zeros(n1 + len(q2_rows))
            col[offset:offset + len(rms)] = rms[:, k, m]
            label = "gravity" if f == "gravity" else f"{names[f][0][k]}*{names[f][1][m]}"
            columns.append((label, f, k, m, col))
    columns.sort(key=lambda c: -c[4].max())
    if top is not None and columns:
        table = np.array([c[4] for c in columns])
        chosen = {i for i, c in enumerate(columns) if c[0] in set(pairs or ())}
        for row in table.T:
            chosen.update(int(i) for i in np.argsort(-row, kind="stable")[:top] if row[i] > 0)
        if len(chosen) < len(columns):
            columns = [c for i, c in enumerate(columns) if i in chosen]
            # What the dropped pairs leave in `other` needs their time series: a second pass.
            kept = {}
            for _, f, k, m, _ in columns:
                kept.setdefault(f, []).append((k, m))
            kept = {f: tuple(np.array(entries).T) for f, entries in kept.items()}
            other_sq = 0.0
            for weight, remainder, family in each_sample():
                other_sq = other_sq + weight * (remainder - _kept_terms(family, kept, n1)) ** 2
    labels = [f"q1_{j + 1}" for j in q1_rows] + [f"q2_{elastic[i] + 1}" for i in q2_rows]
    table = np.column_stack([c[4] for c in columns]) if columns else np.zeros((len(labels), 0))
    return NonlinearContributions([labels[i] for i in order], [c[0] for c in columns], table[order],
                                  np.sqrt(other_sq)[order], np.sqrt(total_sq)[order])


CONTRIBUTION_FILES = ("energy_contributions.csv", "nonlinear_contributions.csv", "modal_amplitudes.png")


@dataclass
class ContributionsReport(Report):
    """Tables 4 and 5 of a closed-loop DARPA gust response (:func:`closed_loop_contributions`).

    Attributes
    ----------
    status : str
        The simulation's status.
    t_end_s : float
        Time reached [s].
    n_modes : int
    u_g_m_s, t_g_s : float
        DARPA gust strength [m/s] and duration [s].
    reading : str
        The reading of Table 5 (:data:`READINGS`).
    window_s : float
        The averaging window [0, window_s] [s].
    energy : list of dict
        Per mode: ``mode``, ``type``, ``omega_rad_s``, ``q1_rms_J``, ``q2_rms_J`` (Table 4).
    nonlinear : dict
        ``rows``, ``pairs``, ``rms``, ``other_rms``, ``total_rms`` (Table 5).
    files : list of str
        Written into ``out`` (empty without it).
    energy_table : EnergyContributions
    nonlinear_table : NonlinearContributions
    simulation : ClosedLoopResult
    """

    status: str
    t_end_s: float
    n_modes: int
    u_g_m_s: float
    t_g_s: float
    reading: str
    window_s: float
    energy: list
    nonlinear: dict
    files: list
    energy_table: EnergyContributions = detail()
    nonlinear_table: NonlinearContributions = detail()
    simulation: object = detail()

    @property
    def success(self) -> bool:
        return self.simulation.integration.success


def closed_loop_contributions(model, *, controller=None, u_g_m_s: float = 2.0, t_g_s: float = 1.0,
                              t_end: float = 20.0, step: float = 0.02, rows: list[str] | None = None,
                              top: int = 7, payload_kg: float | None = None, n_modes: int | None = None,
                              spec=None, out=None, reading: str = "deviation",
                              window_s: float | None = None, pairs: list[str] | None = None) -> ContributionsReport:
    """Modal energy (Table 4) and nonlinear-coupling (Table 5) contributions of the closed
    loop through a DARPA gust of strength ``u_g_m_s`` [m/s] and duration ``t_g_s`` [s],
    simulated over ``t_end`` [s] with the fixed ``step`` [s].

    ``controller``: a controller file or loaded controller (designed into ``out`` with
    the design file ``spec``, default the model's, if None).
    ``rows``: the rates of Table 5 (e.g. ``["q1_2", "q2_7"]``; default the 3 most
    energetic q1 and the most energetic q2); ``top``: list the pairs among the ``top``
    largest of each rate, and the ``pairs`` (labels) whatever their size; ``reading``: what a
    pair's contribution is (:data:`READINGS`);
    ``window_s``: average both tables over [0, window_s] [s] of the run (default: all of
    it).  With ``out`` the tables go to ``energy_contributions.csv``,
    ``nonlinear_contributions.csv`` and the two most energetic amplitudes to
    ``modal_amplitudes.png``.

    Raises
    ------
    InputError
        Non-positive times, an unknown row, a bad model or controller.
    TrimFailed
        If the trim does not converge.
    """
    from flexase.aero.gust import darpa_intensity
    from flexase.analyses.design import darpa_gust_loop

    if not (t_end > 0 and step > 0 and t_g_s > 0):
        raise InputError("t_end, step and t_g_s must be positive")
    if reading not in READINGS:
        raise InputError(f"reading = {reading!r}: must be one of {', '.join(READINGS)}")
    if window_s is not None and not (step <= window_s <= t_end):
        raise InputError(f"window_s = {window_s!r}: must lie in [step, t_end] = [{step:g}, {t_end:g}] s")
    limits.check_run(t_end, step, what="a closed-loop run", advice="lengthen --step or shorten --t-end")
    with interrupt.deferred() as interrupted:
        loop, _ = darpa_gust_loop(model, controller, spec=spec, payload_kg=payload_kg, n_modes=n_modes,
                                  out=out)
        system = loop.system
        n = system.layout.n_modes
        for name in rows or ():  # before the simulation
            system.state_index(name)
        sim = loop.simulate(t_end, step, gust=lambda t: [darpa_intensity(t, t_g_s, u_g_m_s)],
                            interrupted=interrupted)
    if interrupted() and len(sim.t) < 2:
        raise KeyboardInterrupt  # stopped before the first step: nothing to analyse
    t, states = sim.t, sim.integration.x
    keep = slice(None) if window_s is None else t <= window_s * (1.0 + 1e-12)
    t, states, plant_inputs, gusts = t[keep], states[keep], sim.plant_inputs[keep], sim.gusts[keep]
    energy = energy_contributions(system, t, states, loop.x_trim)
    top1 = int(np.argmax(energy.q1_rms_J))
    top2 = int(np.nanargmax(energy.q2_rms_J))
    rows = rows or ([f"q1_{j + 1}" for j in sorted(np.argsort(-energy.q1_rms_J)[:3])] + [f"q2_{top2 + 1}"])
    tensor = TensorSystem(system.structure, system.modes, gust_shapes=system.gust_shapes)
    table = nonlinear_contributions(tensor, t, states, plant_inputs, gusts, loop.x_trim, loop.u_trim,
                                    rows, top=top, remainder_system=system, reading=reading, pairs=pairs)
    files = []
    if out is not None:
        from flexase.io import plots
        from flexase.io.tables import write_rows

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_rows(out / "energy_contributions.csv", energy.rows())
        write_rows(out / "nonlinear_contributions.csv", table.as_rows())
        scale, per = (abs(u_g_m_s), " / |u_g|") if u_g_m_s else (1.0, "")
        plots.plot_time_series(t, {
            f"({name} - trim){per}": (states[:, i] - loop.x_trim[i]) / scale
            for name, i in ((name, system.state_index(name)) for name in (f"q1_{top1 + 1}", f"q2_{top2 + 1}"))},
            title=f"{system.structure.model.name}: DARPA gust u_g = {u_g_m_s:g} m/s, t_g = {t_g_s:g} s, "
                  f"{n} modes", path=out / "modal_amplitudes.png")
        files = list(CONTRIBUTION_FILES)
    return ContributionsReport(
        status=sim.integration.status, t_end_s=float(sim.t[-1]), n_modes=n, u_g_m_s=u_g_m_s, t_g_s=t_g_s,
        reading=reading, window_s=float(t[-1]),
        energy=energy.rows(),
        nonlinear={"rows": table.rows, "pairs": table.pairs, "rms": table.rms, "other_rms": table.other_rms,
                   "total_rms": table.total_rms},
        files=files, energy_table=energy, nonlinear_table=table, simulation=sim)
