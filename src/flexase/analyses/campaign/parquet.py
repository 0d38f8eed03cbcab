"""``results.parquet``: the campaign's results as a typed table (Apache Parquet, pyarrow).

Written beside ``results.csv`` at the end of every campaign run (a resumed one too), when
pyarrow is installed (``pip install flexase[parquet]``): one row per case, the last row of
each ``case_id`` as in the CSV (the rows of a resumed campaign included), the same columns
in the same order; the numeric columns as float64 (NaN where the CSV is empty), the others
as strings.  The file is written to a temporary name and renamed, so a reader never sees
half a file; ``results.csv`` stays the log the campaign resumes from.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from flexase.errors import InputError

__all__ = ["PARQUET_NAME", "parquet_available", "read_parquet", "write_parquet"]

PARQUET_NAME = "results.parquet"


def parquet_available() -> bool:
    """Whether pyarrow (the ``parquet`` extra) is installed."""
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def write_parquet(path, rows: list, columns: list, numeric: set) -> Path:
    """Write ``rows`` (dicts of :class:`flexase.analyses.campaign.results.ResultsFile`) with
    ``columns`` to ``path`` atomically; ``numeric`` columns as float64, the rest as strings.

    Raises
    ------
    InputError
        The file cannot be written.
    ImportError
        pyarrow is not installed.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    arrays = []
    for c in columns:
        if c in numeric:
            arrays.append(pa.array([float(r.get(c, math.nan)) for r in rows], type=pa.float64()))
        else:
            arrays.append(pa.array([str(r.get(c, "")) for r in rows], type=pa.string()))
    table = pa.Table.from_arrays(arrays, names=list(columns))
    temporary = path.with_name(f".{path.name}.partial")
    try:
        pq.write_table(table, temporary)
        os.replace(temporary, path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write it ({exc.strerror or exc}); every row is in "
                         f"{path.with_name('results.csv')}") from None
    return path


def read_parquet(path) -> list:
    """The rows of a ``results.parquet`` as dicts (numbers as floats)."""
    import pyarrow.parquet as pq

    return pq.read_table(Path(path)).to_pylist()
