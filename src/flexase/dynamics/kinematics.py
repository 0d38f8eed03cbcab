"""Orientation and position kinematics of the nodes (paper eq. 4, 33).

Each node carries a quaternion ``p = [p0, p1, p2, p3]`` (scalar first) of the
rotation from its deformed local frame to the global frame, T = R(p / |p|),
so T stays orthonormal whatever the quaternion's norm; the rate

    p' = 1/2 p (x) [0, omega] + k (1 - |p|^2) p

is eq. 4 (T' = T omega~) plus a constraint-stabilising term that pulls |p|
back to one.  Positions follow r' = T v.
"""

from __future__ import annotations

import math

import numpy as np

from flexase.structure.fem import skew

NORM_GAIN = 1.0
"""k of the norm stabilisation [1/s]."""


def quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of rotation matrices (..., 3, 3)."""
    rot = np.asarray(rot, float)
    flat = rot.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    for i, m in enumerate(flat):
        tr = np.trace(m)
        if tr > 0.0:
            s = 2.0 * np.sqrt(1.0 + tr)
            q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        else:
            k = int(np.argmax(np.diag(m)))
            i1, i2 = (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(1.0 + m[k, k] - m[i1, i1] - m[i2, i2])
            q = np.zeros(4)
            q[0] = (m[i2, i1] - m[i1, i2]) / s
            q[1 + k] = 0.25 * s
            q[1 + i1] = (m[i1, k] + m[k, i1]) / s
            q[1 + i2] = (m[i2, k] + m[k, i2]) / s
        q = np.asarray(q, float)
        out[i] = q / np.linalg.norm(q) * (1.0 if q[0] >= 0 else -1.0)
    return out.reshape(rot.shape[:-2] + (4,))


def matrix_from_quat(p: np.ndarray) -> np.ndarray:
    """T = R(p/|p|) (..., 3, 3) for quaternions p (..., 4)."""
    if np.ndim(p) == 1 and np.isrealobj(p):
        return _matrix_from_one_quat(*np.asarray(p, float).tolist())
    q = p / np.linalg.norm(p, axis=-1, keepdims=True)
    q0, v = q[..., 0], q[..., 1:]
    eye = np.eye(3)
    return ((q0**2 - np.einsum("...i,...i->...", v, v))[..., None, None] * eye
            + 2.0 * v[..., :, None] * v[..., None, :] + 2.0 * q0[..., None, None] * skew(v))


def _matrix_from_one_quat(p0: float, p1: float, p2: float, p3: float) -> np.ndarray:
    """:func:`matrix_from_quat` of one quaternion, in scalar arithmetic."""
    return np.array(matrix_rows_from_quat(p0, p1, p2, p3))


def matrix_rows_from_quat(p0: float, p1: float, p2: float, p3: float) -> tuple:
    """The rows of :func:`matrix_from_quat` of one quaternion (three 3-tuples of floats),
    in scalar arithmetic (no arrays: for the checks after every step)."""
    norm = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
    q0, v0, v1, v2 = p0 / norm, p1 / norm, p2 / norm, p3 / norm
    d = q0 * q0 - (v0 * v0 + v1 * v1 + v2 * v2)
    return ((d + 2.0 * v0 * v0, 2.0 * v0 * v1 - 2.0 * q0 * v2, 2.0 * v0 * v2 + 2.0 * q0 * v1),
            (2.0 * v1 * v0 + 2.0 * q0 * v2, d + 2.0 * v1 * v1, 2.0 * v1 * v2 - 2.0 * q0 * v0),
            (2.0 * v2 * v0 - 2.0 * q0 * v1, 2.0 * v2 * v1 + 2.0 * q0 * v0, d + 2.0 * v2 * v2))


def matrix_quat_derivative(p: np.ndarray) -> np.ndarray:
    """dT/dp (..., 3, 3, 4) of :func:`matrix_from_quat` (normalisation included)."""
    norm = np.linalg.norm(p, axis=-1, keepdims=True)
    q = p / norm
    q0, v = q[..., 0], q[..., 1:]
    eye = np.eye(3)
    d = np.empty(p.shape[:-1] + (3, 3, 4))
    d[..., 0] = 2.0 * q0[..., None, None] * eye + 2.0 * skew(v)
    for i in range(3):
        e = eye[i]
        outer = e[:, None] * v[..., None, :] + v[..., :, None] * e[None, :]
        d[..., i + 1] = (-2.0 * v[..., i, None, None] * eye + 2.0 * outer
                         + 2.0 * q0[..., None, None] * skew(e))
    proj = (np.eye(4) - q[..., :, None] * q[..., None, :]) / norm[..., None]
    return np.einsum("...abk,...kl->...abl", d, proj)


def quat_rate(p: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """p' (..., 4) for body rates omega (..., 3) [rad/s]."""
    p0, pv = p[..., :1], p[..., 1:]
    rate = 0.5 * np.concatenate([-np.einsum("...i,...i->...", pv, omega)[..., None],
                                 p0 * omega + np.cross(pv, omega)], axis=-1)
    return rate + NORM_GAIN * (1.0 - np.einsum("...i,...i->...", p, p))[..., None] * p


def quat_rate_jacobians(p: np.ndarray, omega: np.ndarray):
    """d p'/d p (..., 4, 4) and d p'/d omega (..., 4, 3)."""
    n = p.shape[:-1]
    e = np.zeros(n + (4, 4))
    e[..., 0, 1:] = -omega
    e[..., 1:, 0] = omega
    e[..., 1:, 1:] = -skew(omega)
    sq = np.einsum("...i,...i->...", p, p)
    d_p = 0.5 * e + NORM_GAIN * ((1.0 - sq)[..., None, None] * np.eye(4)
                                 - 2.0 * p[..., :, None] * p[..., None, :])
    g = np.zeros(n + (4, 3))
    g[..., 0, :] = -p[..., 1:]
    g[..., 1:, :] = p[..., 0, None, None] * np.eye(3) + skew(p[..., 1:])
    return d_p, 0.5 * g
