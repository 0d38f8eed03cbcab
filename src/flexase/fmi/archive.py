"""Deterministic zip archives: the same entries give byte-identical files.

Entries are written in a fixed order, with a fixed timestamp (1980-01-01, or
``$SOURCE_DATE_EPOCH``), fixed permissions and deflate compression.  Used for the FMUs
(:mod:`flexase.fmi.build`) and the SSP (:mod:`flexase.fmi.ssp`).
"""

from __future__ import annotations

import os
import time
import zipfile
from os import PathLike
from pathlib import Path
from typing import Iterable, Mapping

__all__ = ["write_deterministic_zip"]

_DOS_EPOCH = (1980, 1, 1, 0, 0, 0)


def _zip_date_time() -> tuple[int, int, int, int, int, int]:
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if not epoch:
        return _DOS_EPOCH
    t = time.gmtime(max(int(epoch), 315532800))  # zip cannot store dates before 1980
    return (t.tm_year, t.tm_mon, t.tm_mday, t.tm_hour, t.tm_min, t.tm_sec)


def write_deterministic_zip(path: str | PathLike, entries: Mapping[str, bytes], first: Iterable[str] = ()) -> Path:
    """Write ``entries`` (archive name -> content) to a zip that depends on content only.

    Parameters
    ----------
    path : str or path-like
        Output file (overwritten).
    entries : mapping of str to bytes
        Archive member names (``/``-separated) and their content.
    first : iterable of str, optional
        Names written first, in this order; the others follow sorted by name.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    first = [n for n in first if n in entries]
    order = first + sorted(n for n in entries if n not in first)
    date_time = _zip_date_time()
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in order:
            info = zipfile.ZipInfo(name, date_time=date_time)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            zf.writestr(info, entries[name], compresslevel=9)
    os.replace(tmp, path)
    return path

