"""CSV tables written by the analyses."""

from __future__ import annotations

import csv
from os import PathLike
from pathlib import Path

__all__ = ["write_rows"]


def write_rows(path: str | PathLike, rows: list[dict]) -> Path:
    """Write dicts with the same keys as a CSV table (header from the first row's keys).

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
        writer.writeheader()
        writer.writerows(rows)
    return path
