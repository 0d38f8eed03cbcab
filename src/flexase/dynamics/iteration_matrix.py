"""The iteration matrix ``I - dh J`` of the implicit integrator, factorised once and
solved many times: a sparse LU, a dense LU, or the condensed solve that eliminates a
block of states whose block of the matrix is diagonal (the aerodynamic lag states).

:class:`CondensedSolver` keeps its arrays public so that the compiled TR-BDF2 step
(:mod:`flexase.dynamics.step_kernel`) does the same solve.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dgetrs

__all__ = ["CondensedSolver", "condensed_solver", "iteration_solver"]


def iteration_solver(J, dh: float, condense: slice | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """Solver of ``(I - dh J) z = r``: the factorisation the Newton iterations reuse.

    Parameters
    ----------
    J : numpy.ndarray or scipy.sparse matrix, shape (n, n)
        Jacobian.
    dh : float
        Stage coefficient times step [s].
    condense : slice, optional
        States to eliminate first when their block is diagonal (see :func:`flexase.dynamics.integrate.integrate`).

    Returns
    -------
    callable
        ``solve(r) -> z`` (sparse ``splu`` for a sparse ``J``; else the condensed solve
        with the explicit inverse of the Schur complement, or a dense LU).  The same
        arguments give bit-identical solutions, which is how a restored plant state
        repeats the original run exactly.
    """
    n = J.shape[0]
    if sp.issparse(J):
        return spla.splu((sp.identity(n, format="csc") - dh * J).tocsc()).solve
    M = np.eye(n) - dh * J
    solve = condensed_solver(M, condense) if condense is not None else None
    if solve is None:
        solve = _lu_solver(M)
    return solve


def _lu_solver(m: np.ndarray):
    """Solver of m z = r by LU (LAPACK getrf/getrs, as scipy's lu_factor/lu_solve)."""
    lu, piv = sla.lu_factor(m, check_finite=False)

    def solve(r):
        return dgetrs(lu, piv, r)[0]

    return solve


@dataclass
class CondensedSolver:
    """Solver of ``m z = r`` eliminating the states ``start:stop``, whose block of ``m``
    is diagonal (built by :func:`condensed_solver`).  Its arrays are public so that a
    compiled step (``integrate``'s ``fast_step``) can do the same solve.

    Attributes
    ----------
    n, start, stop : int
        Size of ``m``; the eliminated states are ``start:stop`` (nd of them).
    inv_d : ndarray (nd,)
        Inverse of the diagonal block.
    rows : ndarray of int (nr,)
        Kept states (numbered among the n - nd kept ones) the eliminated ones act on.
    m_kd : ndarray (nr, nd)
        Those rows of the kept-by-eliminated block.
    schur_inverse : ndarray (n - nd, n - nd)
        Explicit inverse of the Schur complement of the kept states.
    sparse : bool
        Every eliminated state is driven by at most one kept state: then
        ``values * z_kept[gather]`` replaces ``m_dk @ z_kept[cols]``.
    gather, values : ndarray (nd,)
    cols : ndarray of int (nc,), m_dk : ndarray (nd, nc)
    arrays : tuple
        ``(start, stop, inv_d, rows, m_kd, schur_inverse, sparse, values, gather, m_dk,
        cols)``: a compiled solve's arguments (set on creation).
    """

    n: int
    start: int
    stop: int
    inv_d: np.ndarray
    rows: np.ndarray
    m_kd: np.ndarray
    schur_inverse: np.ndarray
    sparse: bool
    gather: np.ndarray
    values: np.ndarray
    cols: np.ndarray
    m_dk: np.ndarray

    def __post_init__(self):
        rows = self.rows
        # a block of consecutive rows indexes as a slice (faster than a gather in numpy)
        contiguous = len(rows) and rows[-1] - rows[0] + 1 == len(rows)
        self._rows_index = slice(int(rows[0]), int(rows[-1]) + 1) if contiguous else rows
        self.arrays = (self.start, self.stop, self.inv_d, self.rows, self.m_kd, self.schur_inverse, self.sparse,
                       self.values, self.gather, self.m_dk, self.cols)

    def __call__(self, r: np.ndarray) -> np.ndarray:
        """z (n,) with ``m z = r`` (n,)."""
        start, stop, n = self.start, self.stop, self.n
        y = r[start:stop] * self.inv_d
        rk = np.concatenate((r[:start], r[stop:]))  # the kept states: [0, start) then [stop, n)
        rk[self._rows_index] -= self.m_kd @ y
        zk = self.schur_inverse @ rk
        out = np.empty(n)
        out[:start] = zk[:start]
        out[stop:] = zk[start:]
        coupled = self.values * zk[self.gather] if self.sparse else self.m_dk @ zk[self.cols]
        out[start:stop] = y - coupled * self.inv_d
        return out


def condensed_solver(m: np.ndarray, condense: slice) -> CondensedSolver | None:
    """Solver of m z = r eliminating the states ``condense`` (a slice), whose block
    of m is diagonal; None if it is not (or is empty)."""
    n = m.shape[0]
    start, stop, step = condense.indices(n)
    if step != 1 or stop <= start:
        return None
    cond = np.arange(start, stop)
    keep = np.r_[0:start, stop:n]
    d = np.diagonal(m)[cond].copy()
    m_dd = m[start:stop, start:stop]
    if np.count_nonzero(m_dd - np.diag(d)) or np.any(d == 0.0):
        return None
    m_kd = m[np.ix_(keep, cond)]
    m_dk = m[np.ix_(cond, keep)]
    rows = np.flatnonzero(np.any(m_kd != 0.0, axis=1))  # kept states the condensed ones act on
    cols = np.flatnonzero(np.any(m_dk != 0.0, axis=0))  # kept states acting on the condensed ones
    m_kd, m_dk = np.ascontiguousarray(m_kd[rows]), np.ascontiguousarray(m_dk[:, cols])
    schur = m[np.ix_(keep, keep)]
    schur[np.ix_(rows, cols)] -= m_kd @ (m_dk / d[:, None])
    # the explicit inverse: one matrix-vector product per solution reads the
    # matrix once, faster than the two triangular solves of an LU (the
    # Newton iterations need the solution only to rounding)
    schur_inverse = sla.inv(schur, check_finite=False)
    # rows of m_dk with at most one non-zero (lag states driven by one modal
    # velocity each): a gather instead of a matrix product, with the same sums
    sparse = bool(np.all(np.count_nonzero(m_dk, axis=1) <= 1))
    first = np.argmax(m_dk != 0.0, axis=1)
    gather = cols[first] if len(cols) else np.zeros(len(cond), np.int64)
    values = m_dk[np.arange(len(cond)), first] if len(cols) else np.zeros(len(cond))
    return CondensedSolver(n=n, start=start, stop=stop, inv_d=1.0 / d, rows=rows.astype(np.int64), m_kd=m_kd,
                           schur_inverse=schur_inverse, sparse=sparse, gather=gather.astype(np.int64),
                           values=np.ascontiguousarray(values), cols=cols.astype(np.int64), m_dk=m_dk)
