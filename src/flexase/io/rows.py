"""Rows of a run streamed to a CSV file as they are computed.

:class:`RowWriter` appends each row to the file at once (handed to the operating system
row by row), so that an interruption, a crash or a kill keeps every row computed, and keeps
the rows in memory in fixed-size blocks (no preallocation of the whole run) for the result
object.
"""

from __future__ import annotations

import time
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["RowWriter"]

_BLOCK = 4096


class RowWriter:
    """Rows of ``len(header)`` floats: to ``path`` (if given) and to memory.

    Parameters
    ----------
    path : str, path-like or None
        The CSV file (overwritten); None keeps the rows in memory only.
    header : sequence of str
        Column titles (the first line of the file).
    digits : int
        Significant digits of the values (17: an exact round trip).
    newline : str
        Line terminator.
    flush_s : float
        Longest time [s] a written row stays in Python's file buffer (0: none).
    """

    def __init__(self, path: str | PathLike | None, header: Sequence[str], *, digits: int = 17,
                 newline: str = "\n", flush_s: float = 0.0):
        self.header = list(header)
        self.path = None if path is None else Path(path)
        self._format = f"{{:.{int(digits)}g}}"
        self._newline = newline
        self._flush_s = flush_s
        self._blocks: list[np.ndarray] = []
        self._used = _BLOCK
        self.n_rows = 0
        self._file = None
        if self.path is not None:
            self._file = open(self.path, "w", newline="")
            self._file.write(",".join(self.header) + newline)
            self._file.flush()
        self._flushed = time.monotonic()

    def write(self, row) -> None:
        """Append one row (``len(header)`` values; ``nan`` for a missing one)."""
        values = np.asarray(row, float).reshape(len(self.header))
        if self._used == _BLOCK:
            self._blocks.append(np.empty((_BLOCK, len(self.header))))
            self._used = 0
        self._blocks[-1][self._used] = values
        self._used += 1
        self.n_rows += 1
        if self._file is not None:
            self._file.write(",".join(self._format.format(v) for v in values.tolist()) + self._newline)
            now = time.monotonic()
            if now - self._flushed >= self._flush_s:
                self._file.flush()
                self._flushed = now

    def array(self) -> np.ndarray:
        """Every row written, shape (n_rows, len(header))."""
        if not self._blocks:
            return np.zeros((0, len(self.header)))
        return np.concatenate(self._blocks)[:self.n_rows]

    def close(self) -> None:
        """Flush and close the file (the rows stay available)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "RowWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
