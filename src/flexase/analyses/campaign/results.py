"""``results.csv`` of a campaign: one row per case, appended (and flushed) as each case
finishes, read back on a rerun to skip the recorded cases.

Columns (:data:`COLUMNS`): ``case_id``, the case parameters (``payload_kg``,
``airspeed_m_s``, ``gust_kind``, ``gust_shape``, ``u_g_m_s``, ``t_g_s``,
``gradient_length_m``; the timing that does not apply is empty), ``gust_duration_s``,
``gust_length_m``, then the fields of :class:`flexase.analyses.campaign.case_data.CaseResult`.
Numbers are written with 17 significant digits (exact round trip); NaN as an empty field.
A row cut short (a process killed while writing it) is ignored when read back; a case
recorded twice (rerun with ``retry_errors``) counts by its last row.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, fields
from pathlib import Path

from flexase.analyses.campaign.case_data import CaseParameters, CaseResult
from flexase.errors import InputError

__all__ = ["COLUMNS", "NUMERIC", "ResultsFile"]

PARAMETER_COLUMNS = [f.name for f in fields(CaseParameters)]
COLUMNS = ["case_id", *PARAMETER_COLUMNS, "gust_duration_s", "gust_length_m", *[f.name for f in fields(CaseResult)]]
NUMERIC = {"payload_kg", "airspeed_m_s", "u_g_m_s", "t_g_s", "gradient_length_m", "gust_duration_s", "gust_length_m",
           "t_end_s", "settle_ratio", "wall_s", "cpu_s", "setup_s"} | {c for c in COLUMNS if c.startswith("peak_")}


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _parsed(row: dict) -> dict:
    out = {}
    for key, text in row.items():
        if key in NUMERIC:
            out[key] = float(text) if text not in ("", None) else math.nan
        else:
            out[key] = text
    return out


class ResultsFile:
    """The results file of a campaign folder.

    Parameters
    ----------
    path : Path
        ``DIR/results.csv``; created with its header on the first :meth:`append`.

    Raises
    ------
    InputError
        An existing file whose header is not :data:`COLUMNS` (another program's file, or
        one of another flexase version): it is left as it is.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.rows: dict[str, dict] = {}
        self._handle = None
        if self.path.is_file() and self.path.stat().st_size > 0:
            with self.path.open(newline="") as fh:
                reader = csv.reader(fh)
                header = next(reader, [])
                if header != COLUMNS:
                    raise InputError(f"{self.path}: not a results file of this campaign format (columns "
                                     f"{header[:4]}...); use another --out folder")
                for values in reader:
                    if len(values) == len(COLUMNS) and values[0]:
                        self.rows[values[0]] = _parsed(dict(zip(COLUMNS, values)))

    def append(self, cid: str, case: CaseParameters, result: CaseResult) -> dict:
        """Write one row (flushed at once) and return it as a dict (numbers as floats)."""
        row = {"case_id": cid, **asdict(case), "gust_duration_s": case.duration_s,
               "gust_length_m": case.gust_length_m, **asdict(result)}
        row["message"] = " ".join(str(row["message"]).split())  # one line
        if self._handle is None:
            new = not self.path.is_file() or self.path.stat().st_size == 0
            self.path.parent.mkdir(parents=True, exist_ok=True)
            cut = not new and not self.path.read_bytes().endswith(b"\n")
            self._handle = self.path.open("a", newline="")
            self._writer = csv.writer(self._handle)
            if new:
                self._writer.writerow(COLUMNS)
            elif cut:
                self._handle.write("\r\n")  # end the row cut short, which reading skips
        self._writer.writerow([_text(row[c]) for c in COLUMNS])
        self._handle.flush()
        parsed = _parsed({c: _text(row[c]) for c in COLUMNS})
        self.rows[cid] = parsed
        return parsed

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None
