"""Compiled right-hand side of eq. 34 (optional numba accelerator).

The numpy path of :class:`~flexase.dynamics.system.AeroelasticSystem` (``system.py``,
``structure/recovery.py``, ``modal/couplings.py``, ``aero/pointwise.py``) as loops that
numba compiles once and caches on disk:

* :func:`shape_kernel`: x2 and the Gauss-point strains of q2, and the deformed shape
  (eq. 5 along the tree from the reference node, closed-form SO(3) exponential per
  element); :func:`node_offsets_kernel`: one node's offset for many states;
* :func:`rates_kernel`: the nodal loads (gravity, Gamma1, Gamma2, strip loads of eq. 16),
  the Gauss-point integrand of Gamma3, their modal projections and the rates of q1, q2,
  the lag states, the quaternion and the position;
* :func:`rhs_kernel`: both for a state without gust, from the state vector;
* :func:`rhs_gust_kernel`: the same with the gust intensities of the spanwise shapes of
  :mod:`flexase.aero.gust` (:func:`gust_amplitudes`: eq. 31-32 at the deformed strips).

What a right-hand side reads of the modes, and why x2 is not rebuilt from phi1:
docs/performance.md ("Memory traffic of a right-hand side").

They compute the same quantities as the numpy path with the same formulas
point by point; only the order of the floating-point sums differs
(tests/test_kernels.py compares the two paths to 1e-12).  The Jacobian and the
shape derivatives stay in numpy, as does a gust field of any other shape.

Switch: ``FLEXASE_NUMBA=0`` (:func:`flexase.settings.numba_enabled`) forces the numpy
path.  Compiled code is loaded and cached by :mod:`flexase.dynamics.kernel_cache` (a copy
of this file, :mod:`~flexase.dynamics.step_kernel` and :mod:`~flexase.dynamics.trbdf2`,
keyed by their content: they import nothing else of flexase but its settings).
"""

from __future__ import annotations

import math

import numpy as np

from flexase import settings


def _load_numba():
    """numba, or None (not installed, or ``FLEXASE_NUMBA=0``)."""
    if not settings.numba_enabled():
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


LOADED = __name__ != "flexase.dynamics.kernels"
"""True in the copy :func:`flexase.dynamics.kernel_cache.load` imports, whose kernels numba
compiles; the package's own module keeps them plain Python and costs no numba set-up."""
_numba = _load_numba() if LOADED else None


def available() -> bool:
    """True when this module's kernels are compiled by numba (a loaded copy, numba
    installed, and ``FLEXASE_NUMBA`` not 0 when it was imported)."""
    return _numba is not None


def jit(**options):
    """numba.njit (cached on disk, no GIL, numpy error model) when numba is used,
    else the plain function (the decorator of every kernel)."""
    if _numba is None:
        return lambda function: function
    return _numba.njit(cache=True, nogil=True, error_model="numpy", **options)


# ----------------------------------------------------------------------------
# Kernels: plain loops (numba nopython mode); see the module notes.
# ----------------------------------------------------------------------------
@jit()
def _structure_and_air(q1a, qstar, phi1, x1n, x1s):
    """x1n = q1a @ phi1 and x1s = qstar @ phi1 in one pass over phi1, four rows at a time (at
    150 modes about one BLAS product's time; row by row 1.5x it, a two-row BLAS gemm 4-5x)."""
    n, m = phi1.shape
    x1n[:], x1s[:] = 0.0, 0.0
    for i in range(0, n - 3, 4):
        a0, a1, a2, a3 = q1a[i], q1a[i + 1], q1a[i + 2], q1a[i + 3]
        b0, b1, b2, b3 = qstar[i], qstar[i + 1], qstar[i + 2], qstar[i + 3]
        for j in range(m):
            v0, v1, v2, v3 = phi1[i, j], phi1[i + 1, j], phi1[i + 2, j], phi1[i + 3, j]
            x1n[j] += a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3
            x1s[j] += b0 * v0 + b1 * v1 + b2 * v2 + b3 * v3
    for i in range(n - n % 4, n):
        for j in range(m):
            x1n[j] += q1a[i] * phi1[i, j]
            x1s[j] += qstar[i] * phi1[i, j]


@jit()
def _shape_from_forces(x2g, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset, root,
                       quat, p_root, strain, pos, rot):
    """Strains at the Gauss points of x2g and the deformed shape (see :func:`shape_kernel`)."""
    n_el = lengths.shape[0]
    expo = np.empty((n_el, 3, 3))
    chord = np.empty((n_el, 3))
    k = np.empty((3, 3))
    k2 = np.empty((3, 3))
    row = np.empty(3)
    for e in range(n_el):
        for g in range(2):
            for a in range(6):
                strain[e, g, a] = 0.0
            for b in range(6):
                c = x2g[e, g, b]
                for a in range(6):
                    strain[e, g, a] += compliance[e, a, b] * c
        length = lengths[e]
        p0 = length * 0.5 * (strain[e, 0, 3] + strain[e, 1, 3])
        p1 = length * 0.5 * (strain[e, 0, 4] + strain[e, 1, 4])
        p2 = length * 0.5 * (strain[e, 0, 5] + strain[e, 1, 5])
        theta = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        if theta < 1e-4:
            ca = 1.0 - theta**2 / 6.0
            cb = 0.5 - theta**2 / 24.0
            cc = 1.0 / 6.0 - theta**2 / 120.0
        else:
            ca = math.sin(theta) / theta
            cb = (1.0 - math.cos(theta)) / theta**2
            cc = (theta - math.sin(theta)) / theta**3
        k[0, 0] = 0.0
        k[0, 1] = -p2
        k[0, 2] = p1
        k[1, 0] = p2
        k[1, 1] = 0.0
        k[1, 2] = -p0
        k[2, 0] = -p1
        k[2, 1] = p0
        k[2, 2] = 0.0
        for i in range(3):
            for j in range(3):
                k2[i, j] = k[i, 0] * k[0, j] + k[i, 1] * k[1, j] + k[i, 2] * k[2, j]
        w0 = 1.0 + 0.5 * (strain[e, 0, 0] + strain[e, 1, 0])
        w1 = 0.5 * (strain[e, 0, 1] + strain[e, 1, 1])
        w2 = 0.5 * (strain[e, 0, 2] + strain[e, 1, 2])
        for i in range(3):
            for j in range(3):
                eye = 1.0 if i == j else 0.0
                expo[e, i, j] = eye + ca * k[i, j] + cb * k2[i, j]
                row[j] = length * (eye + cb * k[i, j] + cc * k2[i, j])
            chord[e, i] = row[0] * w0 + row[1] * w1 + row[2] * w2
    # root frame T = (q0^2 - v.v) I + 2 v v^T + 2 q0 v~ of the unit quaternion
    norm = math.sqrt(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3])
    q0, v0, v1, v2 = quat[0] / norm, quat[1] / norm, quat[2] / norm, quat[3] / norm
    diagonal = q0 * q0 - (v0 * v0 + v1 * v1 + v2 * v2)
    rot[root, 0, 0] = diagonal + 2.0 * v0 * v0
    rot[root, 0, 1] = 2.0 * v0 * v1 - 2.0 * q0 * v2
    rot[root, 0, 2] = 2.0 * v0 * v2 + 2.0 * q0 * v1
    rot[root, 1, 0] = 2.0 * v1 * v0 + 2.0 * q0 * v2
    rot[root, 1, 1] = diagonal + 2.0 * v1 * v1
    rot[root, 1, 2] = 2.0 * v1 * v2 - 2.0 * q0 * v0
    rot[root, 2, 0] = 2.0 * v2 * v0 - 2.0 * q0 * v1
    rot[root, 2, 1] = 2.0 * v2 * v1 + 2.0 * q0 * v0
    rot[root, 2, 2] = diagonal + 2.0 * v2 * v2
    for i in range(3):
        pos[root, i] = p_root[i]
    local = np.empty((3, 3))
    turn = np.empty((3, 3))
    step = np.empty(3)
    cvec = np.empty(3)
    for m in range(nodes.shape[0]):
        b = nodes[m]
        a = parents[m]
        e = element[m]
        if e >= 0:
            if reverse[m]:
                for i in range(3):
                    s = 0.0
                    for j in range(3):
                        turn[i, j] = expo[e, j, i]
                        s += expo[e, j, i] * chord[e, j]
                    cvec[i] = -s
            else:
                for i in range(3):
                    cvec[i] = chord[e, i]
                    for j in range(3):
                        turn[i, j] = expo[e, i, j]
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for c in range(3):
                        s += turn[i, c] * rel_b[m, c, j]
                    k[i, j] = s
            for i in range(3):
                step[i] = rel_a[m, i, 0] * cvec[0] + rel_a[m, i, 1] * cvec[1] + rel_a[m, i, 2] * cvec[2]
                for j in range(3):
                    local[i, j] = rel_a[m, i, 0] * k[0, j] + rel_a[m, i, 1] * k[1, j] + rel_a[m, i, 2] * k[2, j]
        else:
            for i in range(3):
                step[i] = offset[m, i]
                for j in range(3):
                    local[i, j] = rel_a[m, i, j]
        for i in range(3):
            pos[b, i] = pos[a, i] + rot[a, i, 0] * step[0] + rot[a, i, 1] * step[1] + rot[a, i, 2] * step[2]
            for j in range(3):
                rot[b, i, j] = rot[a, i, 0] * local[0, j] + rot[a, i, 1] * local[1, j] + rot[a, i, 2] * local[2, j]


@jit()
def _gauss_forces(q2, phi2, x2g):
    """x2g (E, 2, 6) = q2 @ phi2 (a BLAS product)."""
    if q2.shape[0]:
        x2g[:] = np.dot(q2, phi2).reshape(x2g.shape)
    else:
        x2g[:] = 0.0


@jit()
def shape_kernel(q2, phi2, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset,
                 root, quat, p_root, x2g, strain, pos, rot):
    """x2 and strains at the Gauss points, positions and orientations of all nodes.

    Parameters
    ----------
    q2 : (Ne,)
    phi2 : (Ne, 12 E)
        Force modes at the Gauss points (element frames).
    compliance : (E, 6, 6)
    lengths : (E,) [m]
    nodes, parents, element, reverse, rel_a, rel_b, offset :
        The tree of :class:`flexase.structure.recovery.StrainPath`.
    root : int
    quat : (4,), p_root : (3,)
        Pose of the root node: quaternion (any norm) of its frame, position [m].
    x2g, strain : (E, 2, 6) out
    pos : (n_nodes, 3) out [m]
    rot : (n_nodes, 3, 3) out
    """
    _gauss_forces(q2, phi2, x2g)
    _shape_from_forces(x2g, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset, root,
                       quat, p_root, strain, pos, rot)


@jit()
def node_offsets_kernel(q2s, phi2, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset,
                        root, n_nodes, node, out):
    """Position of ``node`` relative to ``root`` in the root's axes (out (T, 3) [m]) for each
    row of q2s (T, Ne): :func:`shape_kernel` of T states, their x2 by one product."""
    n_el = lengths.shape[0]
    x2g = np.zeros((q2s.shape[0], n_el, 2, 6))
    if q2s.shape[1]:
        x2g[:] = np.dot(q2s, phi2).reshape(x2g.shape)
    strain, pos, rot = np.empty((n_el, 2, 6)), np.empty((n_nodes, 3)), np.empty((n_nodes, 3, 3))
    identity, origin = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
    for t in range(q2s.shape[0]):
        _shape_from_forces(x2g[t], compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset,
                           root, identity, origin, strain, pos, rot)
        out[t] = pos[node] - pos[root]


@jit()
def rates_kernel(q1a, qstar, q2, qa, quat, u_controls, u_engines, phi1, phi2, n, omega_e, elastic,
                 phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn,
                 gauss_shape, s_nodes, turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi,
                 control_map, norm_gain, ref, x2g, strain, rot, dx, i_q2, i_qa, i_quat):
    """dx/dt of eq. 34 (the numpy path: ``AeroelasticSystem._evaluate``) into ``dx``, for a shape
    from :func:`shape_kernel` and the air moving relative to the structure (a gust).

    Parameters
    ----------
    q1a : (Na,)
        Velocity amplitudes of the structure (with the freestream mode's, if any).
    qstar : (Na,)
        Those relative to the air: the lag states' input and the strips' velocities.
    q2 : (Ne,), qa : (n_lag, Na), quat : (4,)
    u_controls, u_engines : (n_controls,) [rad], (n_engines,) [N]
    phi1 : (Na, 6 n_nodes); phi2 : (Ne, 12 E)
        Modes; the first ``n`` of phi1 have an equation.
    omega_e : (Ne,) [rad/s], elastic : (Ne,) int
        Frequencies of the elastic modes and their rows in phi1.
    phi1_ref : (N, 6)
        Modes at the reference node.
    element_turn : (E, 2, 3, 3)
        E^T N_k: nodal frame of the element's node k to the element frame.
    gauss_shape : (2, 2)
        Weight of node k in the linear interpolation to Gauss point g.
    kappa_phi : (Na, S), control_map : (n_controls, S)
        Lag-state input and flap deflection of every strip; the others as in
        :class:`flexase.dynamics.system.AeroelasticSystem` (no strips: empty).
    x2g, strain : (E, 2, 6)
        From :func:`shape_kernel`; ``rot`` its orientations.
    dx : out
        ``i_q2``, ``i_qa``, ``i_quat``: start of those blocks.
    """
    x1n = np.empty(phi1.shape[1])
    x1s = np.empty(phi1.shape[1])
    _structure_and_air(q1a, qstar, phi1, x1n, x1s)
    _rates(x1n, x1s, q1a, qstar, q2, qa, quat, u_controls, u_engines, phi1, phi2, n, omega_e, elastic,
           phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape, s_nodes,
           turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi, control_map, norm_gain, ref, x2g,
           strain, rot, dx, i_q2, i_qa, i_quat)


@jit()
def rhs_kernel(x, u, n_controls, airspeed, freestream, phi1, phi2, n, omega_e, elastic, phi1_ref, thrust,
               nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape, s_nodes, turn, quadratic,
               control, lag, lag_weights, lag_rates, kappa_phi, control_map, norm_gain, ref, compliance, lengths,
               nodes, parents, element, reverse, rel_a, rel_b, offset, i_q2, i_qa, i_quat):
    """dx/dt (size of x,) of eq. 34 without gust from the state vector: :func:`shape_kernel`
    and :func:`rates_kernel` in one call.

    Parameters
    ----------
    x : (size,)
        State; q1 first, then q2 from ``i_q2``, the lag states from ``i_qa``,
        the quaternion and the position from ``i_quat``.
    u : (n_controls + n_engines,)
        Control deflections [rad] then engine thrusts [N].
    airspeed : float [m/s], freestream : bool
        With ``freestream`` the last row of phi1 is the freestream mode, of amplitude ``airspeed``.
    The others as in :func:`shape_kernel` and :func:`rates_kernel`.
    """
    ne = omega_e.shape[0]
    na = phi1.shape[0]
    q1a = np.empty(na)
    q1a[:n] = x[:n]
    if freestream:
        q1a[n] = airspeed
    q2 = x[i_q2:i_q2 + ne]
    n_lag = lag_rates.shape[0]
    qa = x[i_qa:i_qa + n_lag * na].reshape((n_lag, na))
    quat = x[i_quat:i_quat + 4]
    p_root = x[i_quat + 4:i_quat + 7]
    x1n = np.dot(q1a, phi1)
    n_el = ends.shape[0]
    x2g = np.empty((n_el, 2, 6))
    strain = np.empty((n_el, 2, 6))
    pos = np.empty((nodal_mass.shape[0], 3))
    rot = np.empty((nodal_mass.shape[0], 3, 3))
    _gauss_forces(q2, phi2, x2g)
    _shape_from_forces(x2g, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset, ref,
                       quat, p_root, strain, pos, rot)
    dx = np.empty(x.shape[0])
    _rates(x1n, x1n, q1a, q1a, q2, qa, quat, u[:n_controls], u[n_controls:], phi1, phi2, n, omega_e, elastic,
           phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape, s_nodes,
           turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi, control_map, norm_gain, ref, x2g,
           strain, rot, dx, i_q2, i_qa, i_quat)
    return dx


@jit()
def spanwise_factor(code, y, y0, length):
    """Vertical gust velocity per unit intensity at the spanwise coordinate ``y`` [m] of the
    shape ``code`` (:data:`flexase.params.GUST_SHAPE_CODES`: 1 cosine, 2 one-minus-cos,
    3 uniform) centred at ``y0`` [m] of length ``length`` [m], as :mod:`flexase.aero.gust`."""
    if code == 1:
        return 0.5 * math.cos(math.pi * (y - y0) / length)
    if code == 2:
        u = (y - y0) / length
        return 0.5 * (1.0 + math.cos(2 * math.pi * u)) if abs(u) < 0.5 else 0.0
    return 1.0


@jit()
def gust_amplitudes(w, pos, rot, ref, s_nodes, strip_rotation, gust_fit, gust_code, gust_y0, gust_length):
    """q1g w (N,): the modal velocity of the gust field of intensities ``w`` (n_gust,) [m/s] at the strips
    of the deformed shape (pos, rot) (``gust_matrix`` @ w; ``gust_fit`` (N, 2 S) on their v2, v3)."""
    n_strips = s_nodes.shape[0]
    local = np.empty(2 * n_strips)
    for st in range(n_strips):
        node = s_nodes[st]
        y = pos[node, 1] - pos[ref, 1]
        vertical = 0.0
        for g in range(w.shape[0]):
            vertical += w[g] * spanwise_factor(gust_code[g], y, gust_y0[g], gust_length[g])
        for i in range(1, 3):  # -T^T v_g, T = rot[node] @ strip_rotation^T: row 2 of T; v2 and v3
            t2i = (rot[node, 2, 0] * strip_rotation[st, i, 0] + rot[node, 2, 1] * strip_rotation[st, i, 1]
                   + rot[node, 2, 2] * strip_rotation[st, i, 2])
            local[2 * st + i - 1] = -t2i * vertical
    return np.dot(gust_fit, local)


@jit()
def rhs_gust_kernel(x, u, w, amplitudes, n_controls, airspeed, freestream, phi1, phi2, n, omega_e, elastic,
                    phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape,
                    s_nodes, turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi, control_map,
                    norm_gain, ref, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset,
                    i_q2, i_qa, i_quat, strip_rotation, gust_fit, gust_code, gust_y0, gust_length):
    """dx/dt of eq. 34 with the gust intensities ``w`` (n_gust,) [m/s] of compiled shapes (the
    arguments of :func:`rhs_kernel`, then ``strip_rotation`` (S, 3, 3), ``gust_fit`` (N, 2 S), the
    shapes' ``gust_code``, ``gust_y0``, ``gust_length`` (n_gust,)): :func:`rhs_kernel` without a
    gust.  ``amplitudes`` (N,) receives q1g w at the deformed shape ((0,): not asked for)."""
    gusting = False
    for g in range(w.shape[0]):
        if w[g] != 0.0:
            gusting = True
    if not gusting or s_nodes.shape[0] == 0 or gust_code.shape[0] == 0:
        return rhs_kernel(x, u, n_controls, airspeed, freestream, phi1, phi2, n, omega_e, elastic, phi1_ref,
                          thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape,
                          s_nodes, turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi, control_map,
                          norm_gain, ref, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b,
                          offset, i_q2, i_qa, i_quat)
    x2g, strain = np.empty((ends.shape[0], 2, 6)), np.empty((ends.shape[0], 2, 6))
    pos, rot = np.empty((nodal_mass.shape[0], 3)), np.empty((nodal_mass.shape[0], 3, 3))
    _gauss_forces(x[i_q2:i_q2 + omega_e.shape[0]], phi2, x2g)
    _shape_from_forces(x2g, compliance, lengths, nodes, parents, element, reverse, rel_a, rel_b, offset, ref,
                       x[i_quat:i_quat + 4], x[i_quat + 4:i_quat + 7], strain, pos, rot)
    return rhs_gust_of_shape(x, u, w, amplitudes, x2g, strain, pos, rot, np.empty(0), n_controls, airspeed,
                             freestream, phi1, phi2, n, omega_e, elastic, phi1_ref, thrust, nodal_mass,
                             mass_translation, g0, weights, ends, element_turn, gauss_shape, s_nodes, turn, quadratic,
                             control, lag, lag_weights, lag_rates, kappa_phi, control_map, norm_gain, ref, compliance,
                             lengths, nodes, parents, element, reverse, rel_a, rel_b, offset, i_q2, i_qa, i_quat,
                             strip_rotation, gust_fit, gust_code, gust_y0, gust_length)


@jit()
def rhs_gust_of_shape(x, u, w, amplitudes, x2g, strain, pos, rot, q1g_w, n_controls, airspeed, freestream, phi1,
                      phi2, n, omega_e, elastic, phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends,
                      element_turn, gauss_shape, s_nodes, turn, quadratic, control, lag, lag_weights, lag_rates,
                      kappa_phi, control_map, norm_gain, ref, compliance, lengths, nodes, parents, element, reverse,
                      rel_a, rel_b, offset, i_q2, i_qa, i_quat, strip_rotation, gust_fit, gust_code, gust_y0,
                      gust_length):
    """:func:`rhs_gust_kernel` with a gust acting, given the deformed shape of ``x`` (``x2g``,
    ``strain``, ``pos``, ``rot``, as :func:`shape_kernel` gives them) and q1g w there
    (``q1g_w`` (N,) of :func:`gust_amplitudes`; (0,): computed)."""
    ne = omega_e.shape[0]
    na = phi1.shape[0]
    q1a = np.empty(na)
    q1a[:n] = x[:n]
    if freestream:
        q1a[n] = airspeed
    q2 = x[i_q2:i_q2 + ne]
    n_lag = lag_rates.shape[0]
    qa = x[i_qa:i_qa + n_lag * na].reshape((n_lag, na))
    quat = x[i_quat:i_quat + 4]
    qstar = q1a.copy()
    q1g = q1g_w if q1g_w.shape[0] == n else gust_amplitudes(w, pos, rot, ref, s_nodes, strip_rotation, gust_fit,
                                                             gust_code, gust_y0, gust_length)
    qstar[:n] += q1g
    if amplitudes.shape[0] == n:
        amplitudes[:] = q1g
    dx = np.empty(x.shape[0])
    rates_kernel(q1a, qstar, q2, qa, quat, u[:n_controls], u[n_controls:], phi1, phi2, n, omega_e, elastic,
                 phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape,
                 s_nodes, turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi, control_map, norm_gain,
                 ref, x2g, strain, rot, dx, i_q2, i_qa, i_quat)
    return dx


@jit()
def _rates(x1n, x1s, q1a, qstar, q2, qa, quat, u_controls, u_engines, phi1, phi2, n, omega_e, elastic,
           phi1_ref, thrust, nodal_mass, mass_translation, g0, weights, ends, element_turn, gauss_shape, s_nodes,
           turn, quadratic, control, lag, lag_weights, lag_rates, kappa_phi, control_map, norm_gain, ref, x2g,
           strain, rot, dx, i_q2, i_qa, i_quat):
    """The body of :func:`rates_kernel` with x1 at the nodes (``x1n``) and the
    strips' velocities (``x1s``) given (6 n_nodes,)."""
    n_nodes = nodal_mass.shape[0]
    n_el = ends.shape[0]
    load = np.empty(6 * n_nodes)
    g3 = np.empty(12 * n_el)
    p = np.empty(6)
    for node in range(n_nodes):
        o = 6 * node
        for a in range(6):
            p[a] = 0.0
        for b in range(6):
            c = x1n[o + b]
            for a in range(6):
                p[a] += nodal_mass[node, a, b] * c
        lg0 = rot[node, 0, 0] * g0[0] + rot[node, 1, 0] * g0[1] + rot[node, 2, 0] * g0[2]
        lg1 = rot[node, 0, 1] * g0[0] + rot[node, 1, 1] * g0[1] + rot[node, 2, 1] * g0[2]
        lg2 = rot[node, 0, 2] * g0[0] + rot[node, 1, 2] * g0[1] + rot[node, 2, 2] * g0[2]
        for a in range(6):
            load[o + a] = (mass_translation[node, a, 0] * lg0 + mass_translation[node, a, 1] * lg1
                           + mass_translation[node, a, 2] * lg2)
        v0, v1, v2 = x1n[o], x1n[o + 1], x1n[o + 2]
        w0, w1, w2 = x1n[o + 3], x1n[o + 4], x1n[o + 5]
        a0, a1, a2, b0, b1, b2 = p[0], p[1], p[2], p[3], p[4], p[5]
        # - L1(x1) M x1 = -[w x a; v x a + w x b]
        load[o] -= w1 * a2 - w2 * a1
        load[o + 1] -= w2 * a0 - w0 * a2
        load[o + 2] -= w0 * a1 - w1 * a0
        load[o + 3] -= (v1 * a2 - v2 * a1) + (w1 * b2 - w2 * b1)
        load[o + 4] -= (v2 * a0 - v0 * a2) + (w2 * b0 - w0 * b2)
        load[o + 5] -= (v0 * a1 - v1 * a0) + (w0 * b1 - w1 * b0)
    xin = np.empty(12)
    x1g = np.empty(12)
    gam2 = np.empty(12)
    for e in range(n_el):
        n0, n1 = ends[e, 0], ends[e, 1]
        # x1 of both nodes in the element frame (E^T N_k, per 3-vector)
        for k in range(2):
            node = n0 if k == 0 else n1
            for half in range(2):
                o = 6 * node + 3 * half
                for i in range(3):
                    xin[6 * k + 3 * half + i] = (element_turn[e, k, i, 0] * x1n[o] + element_turn[e, k, i, 1]
                                                 * x1n[o + 1] + element_turn[e, k, i, 2] * x1n[o + 2])
        for g in range(2):
            for a in range(6):
                x1g[6 * g + a] = gauss_shape[g, 0] * xin[a] + gauss_shape[g, 1] * xin[6 + a]
        for g in range(2):
            o = 6 * g
            ws0 = strain[e, g, 0] * weights[e, g]
            ws1 = strain[e, g, 1] * weights[e, g]
            ws2 = strain[e, g, 2] * weights[e, g]
            ws3 = strain[e, g, 3] * weights[e, g]
            ws4 = strain[e, g, 4] * weights[e, g]
            ws5 = strain[e, g, 5] * weights[e, g]
            f0, f1, f2 = x2g[e, g, 0], x2g[e, g, 1], x2g[e, g, 2]
            m0, m1, m2 = x2g[e, g, 3], x2g[e, g, 4], x2g[e, g, 5]
            # L2(x2) y = [f x b; f x a + m x b], y = [a; b] the weighted strain
            gam2[o] = f1 * ws5 - f2 * ws4
            gam2[o + 1] = f2 * ws3 - f0 * ws5
            gam2[o + 2] = f0 * ws4 - f1 * ws3
            gam2[o + 3] = (f1 * ws2 - f2 * ws1) + (m1 * ws5 - m2 * ws4)
            gam2[o + 4] = (f2 * ws0 - f0 * ws2) + (m2 * ws3 - m0 * ws5)
            gam2[o + 5] = (f0 * ws1 - f1 * ws0) + (m0 * ws4 - m1 * ws3)
            # L1(x1)^T y = [a x w + b x v; b x w]
            og = 12 * e + o
            v0, v1, v2 = x1g[o], x1g[o + 1], x1g[o + 2]
            w0, w1, w2 = x1g[o + 3], x1g[o + 4], x1g[o + 5]
            g3[og] = (ws1 * w2 - ws2 * w1) + (ws4 * v2 - ws5 * v1)
            g3[og + 1] = (ws2 * w0 - ws0 * w2) + (ws5 * v0 - ws3 * v2)
            g3[og + 2] = (ws0 * w1 - ws1 * w0) + (ws3 * v1 - ws4 * v0)
            g3[og + 3] = ws4 * w2 - ws5 * w1
            g3[og + 4] = ws5 * w0 - ws3 * w2
            g3[og + 5] = ws3 * w1 - ws4 * w0
        # back to the nodes: the transposed interpolation
        for k in range(2):
            node = n0 if k == 0 else n1
            for a in range(6):
                xin[a] = gauss_shape[0, k] * gam2[a] + gauss_shape[1, k] * gam2[6 + a]
            for half in range(2):
                o = 6 * node + 3 * half
                for i in range(3):
                    load[o + i] -= (element_turn[e, k, 0, i] * xin[3 * half] + element_turn[e, k, 1, i]
                                    * xin[3 * half + 1] + element_turn[e, k, 2, i] * xin[3 * half + 2])
    n_strips = s_nodes.shape[0]
    if n_strips:
        n_lag = lag_rates.shape[0]
        # lag-state gain of every strip, lag_weights @ (qa @ kappa_phi), as (lag_weights @ qa) @ kappa_phi
        weighted = np.zeros(qa.shape[1])
        for j in range(n_lag):
            for i in range(qa.shape[1]):
                weighted[i] += lag_weights[j] * qa[j, i]
        gains = np.dot(weighted, kappa_phi)
        delta = np.zeros(n_strips)  # u_controls @ control_map
        for j in range(u_controls.shape[0]):
            c = u_controls[j]
            for st in range(n_strips):
                delta[st] += c * control_map[j, st]
        xs = np.empty(3)
        outer = np.empty(9)
        f = np.empty(3)
        for st in range(n_strips):
            o = 6 * s_nodes[st]
            for i in range(3):
                s = 0.0
                for b in range(6):
                    s += turn[st, i, b] * x1s[o + b]
                xs[i] = s
            for i in range(3):
                for j in range(3):
                    outer[3 * i + j] = xs[i] * xs[j]
            gain = gains[st]
            for i in range(3):
                s = 0.0
                for j in range(9):
                    s += (quadratic[st, i, j] + delta[st] * control[st, i, j]) * outer[j]
                t = 0.0
                for j in range(3):
                    t += lag[st, i, j] * xs[j]
                f[i] = s + t * gain
            for b in range(6):
                load[o + b] += turn[st, 0, b] * f[0] + turn[st, 1, b] * f[1] + turn[st, 2, b] * f[2]
    ne = q2.shape[0]
    dq1 = np.dot(phi1[:n], load)
    dq2 = np.dot(phi2, g3) if ne else np.zeros(0)
    for i in range(n):
        s = dq1[i]
        for j in range(u_engines.shape[0]):
            s += thrust[i, j] * u_engines[j]
        dx[i] = s
    for i in range(ne):
        dx[elastic[i]] -= omega_e[i] * q2[i]
        dx[i_q2 + i] = dq2[i] + omega_e[i] * q1a[elastic[i]]
    n_lag = lag_rates.shape[0]
    na = qstar.shape[0]
    for j in range(n_lag):
        for i in range(na):
            dx[i_qa + j * na + i] = qstar[i] - lag_rates[j] * qa[j, i]
    # reference node: p' = 1/2 p (x) [0, w] + gain (1 - |p|^2) p, r' = T_ref v
    vw = np.zeros(6)
    for j in range(n):
        for i in range(6):
            vw[i] += q1a[j] * phi1_ref[j, i]
    pv0, pv1, pv2 = quat[1], quat[2], quat[3]
    om0, om1, om2 = vw[3], vw[4], vw[5]
    sq = quat[0] * quat[0] + pv0 * pv0 + pv1 * pv1 + pv2 * pv2
    norm = norm_gain * (1.0 - sq)
    dx[i_quat] = 0.5 * -(pv0 * om0 + pv1 * om1 + pv2 * om2) + norm * quat[0]
    dx[i_quat + 1] = 0.5 * (quat[0] * om0 + (pv1 * om2 - pv2 * om1)) + norm * pv0
    dx[i_quat + 2] = 0.5 * (quat[0] * om1 + (pv2 * om0 - pv0 * om2)) + norm * pv1
    dx[i_quat + 3] = 0.5 * (quat[0] * om2 + (pv0 * om1 - pv1 * om0)) + norm * pv2
    for i in range(3):
        dx[i_quat + 4 + i] = rot[ref, i, 0] * vw[0] + rot[ref, i, 1] * vw[1] + rot[ref, i, 2] * vw[2]
