"""``results.csv`` of a campaign: one row per case, appended (and flushed) as each case
finishes, read back on a rerun to skip the recorded cases.

Columns (:data:`COLUMNS`): ``case_id``, ``role`` (``grid``, or ``search``: an evaluation
of the worst-case search), the case parameters (``payload_kg``,
``airspeed_m_s``, ``gust_kind``, ``gust_shape``, ``u_g_m_s``, ``t_g_s``,
``gradient_length_m``; the timing that does not apply is empty), ``gust_duration_s``,
``gust_length_m``, then the fields of :class:`flexase.analyses.campaign.case_data.CaseResult`,
then the station columns of the campaign's monitored loads (``<load>_max``, ``_t_max_s``,
``_min``, ``_t_min_s``, ``_trim``, ``<load>_max__<other>`` ...:
:func:`flexase.analyses.loads.monitor.column_names`).
Numbers are written with 17 significant digits (exact round trip); NaN as an empty field.
Every row is one line (messages are made one line), so a damaged line cannot hide the
next: a line that is not a whole row (cut short by a killed process, an unclosed quote, a
field that is not a number, an unknown status) is moved aside, verbatim, to
``results.csv.damaged-N`` (the first free N) when the file is opened, and the file is
rewritten without it (atomically); :attr:`ResultsFile.warnings` says which line went
where.  A case recorded twice (rerun with ``retry_errors``) counts by its last row.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict, fields
from pathlib import Path

from flexase.analyses.campaign.case_data import CaseParameters, CaseResult
from flexase.errors import InputError

__all__ = ["COLUMNS", "NUMERIC", "ResultsFile"]

PARAMETER_COLUMNS = [f.name for f in fields(CaseParameters)]
ROLES = ("grid", "search")
"""``role`` of a row: a case of the grid, or an evaluation of the ``[search]``."""
COLUMNS = ["case_id", "role", *PARAMETER_COLUMNS, "gust_duration_s", "gust_length_m",
           *[f.name for f in fields(CaseResult) if f.name != "loads"]]
"""The columns of every campaign; the station columns of its monitored loads follow them."""
NUMERIC = {"payload_kg", "airspeed_m_s", "u_g_m_s", "t_g_s", "gradient_length_m", "gust_duration_s", "gust_length_m",
           "sigma_m_s", "scale_length_m", "seed", "fade_in_s", "t_end_s", "settle_ratio", "wall_s", "cpu_s",
           "setup_s"} | {c for c in COLUMNS if c.startswith("peak_")}
"""The numeric columns of :data:`COLUMNS` (the station columns are all numeric)."""
STATUSES = ("completed", "diverged", "error")


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _parsed(row: dict, numeric=NUMERIC) -> dict:
    out = {}
    for key, text in row.items():
        if key in numeric:
            out[key] = float(text) if text not in ("", None) else math.nan
        else:
            out[key] = text
    return out


def _row(line: str, columns=COLUMNS, numeric=NUMERIC) -> tuple[dict | None, str]:
    """One line of the file as a parsed row, or (None, what is wrong with it)."""
    try:
        (fields_,) = list(csv.reader([line], strict=True))
    except (csv.Error, ValueError):
        return None, "cut short or an unclosed quote"
    if len(fields_) != len(columns):
        return None, f"{len(fields_)} fields instead of {len(columns)} (cut short?)"
    row = dict(zip(columns, fields_))
    if not row["case_id"]:
        return None, "no case_id"
    if row["status"] not in STATUSES:
        return None, f"status {row['status'][:20]!r} is not one of {', '.join(STATUSES)}"
    for key in numeric:
        try:
            float(row[key] or "nan")
        except ValueError:
            return None, f"{key} = {row[key][:20]!r} is not a number"
    return _parsed(row, numeric), ""


def _free(path: Path) -> Path:
    n = 1
    while path.with_name(f"{path.name}.damaged-{n}").exists():
        n += 1
    return path.with_name(f"{path.name}.damaged-{n}")


class ResultsFile:
    """The results file of a campaign folder.

    Parameters
    ----------
    path : Path
        ``DIR/results.csv``; created with its header on the first :meth:`append`.
    load_columns : sequence of str
        The station columns after :data:`COLUMNS` (numeric;
        :func:`flexase.analyses.loads.monitor.column_names`).

    Attributes
    ----------
    rows : dict
        The recorded rows by ``case_id`` (numbers as floats, NaN for empty).
    warnings : list of str
        One line per damaged line moved aside when the file was opened (file, line, reason,
        where it went).

    Raises
    ------
    InputError
        An existing file whose header is not :data:`COLUMNS` (another program's file, or
        one of another flexase version): it is left as it is; a path that is not a
        regular file, or a file that cannot be read or written.
    """

    def __init__(self, path, load_columns=()):
        self.path = Path(path)
        self.columns = [*COLUMNS, *load_columns]
        self.numeric = NUMERIC | set(load_columns)
        self.rows: dict[str, dict] = {}
        self.warnings: list[str] = []
        self._handle = None
        if self.path.exists() and not self.path.is_file():
            raise InputError(f"{self.path}: is not a regular file (a folder?); the campaign's results go there")
        try:
            data = self.path.read_bytes() if self.path.is_file() else b""
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read it ({exc.strerror or exc})") from None
        if not data:
            return
        lines = [piece + b"\n" for piece in data.split(b"\n")]  # only "\n" ends a row, not "\u2028"
        lines[-1] = lines[-1][:-1]
        try:
            header = next(csv.reader([lines[0].decode("utf-8")]), [])
        except UnicodeDecodeError:
            header = []
        if header != self.columns:
            raise InputError(f"{self.path}: not a results file of this campaign format (columns "
                             f"{header[:4]}...); use another --out folder")
        kept, damaged = [lines[0]], []  # the lines as bytes: a damaged one is moved aside verbatim
        for number, line in enumerate(lines[1:], start=2):
            if not line.strip():
                continue
            try:
                text = line.decode("utf-8")
            except UnicodeDecodeError as exc:
                damaged.append((number, line, f"not UTF-8 text (byte {exc.start + 1})"))
                continue
            row, reason = _row(text.rstrip("\r\n"), self.columns, self.numeric)
            if row is None or not text.endswith("\n"):
                damaged.append((number, line, reason or "cut short (no end of line)"))
            else:
                self.rows[row["case_id"]] = row
                kept.append(line)
        if damaged:
            self._quarantine(kept, damaged)

    def _quarantine(self, kept: list, damaged: list) -> None:
        """Move the damaged lines to ``results.csv.damaged-N`` and rewrite the file without them."""
        aside = _free(self.path)
        temporary = self.path.with_name(f".{self.path.name}.rewrite")
        try:
            with aside.open("xb") as fh:
                fh.writelines(line if line.endswith(b"\n") else line + b"\r\n" for _, line, _ in damaged)
            with temporary.open("wb") as fh:
                fh.writelines(kept)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(temporary, self.path)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot move its damaged rows aside to {aside} "
                             f"({exc.strerror or exc})") from None
        shown = "; ".join(f"line {n}: {reason}" for n, _, reason in damaged[:3])
        more = f" and {len(damaged) - 3} more" if len(damaged) > 3 else ""
        self.warnings.append(f"{self.path}: {len(damaged)} damaged row{'s' if len(damaged) > 1 else ''} "
                             f"({shown}{more}) moved to {aside}; those cases run again")

    def start(self) -> None:
        """Create the file with its header if it does not exist (before the first case, so
        that an unwritable file is found before any compute).

        Raises
        ------
        InputError
            The file cannot be created.
        """
        if self.path.is_file() and self.path.stat().st_size > 0:
            return
        try:
            with self.path.open("w", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow(self.columns)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write it ({exc.strerror or exc})") from None

    def append(self, cid: str, case: CaseParameters, result: CaseResult, role: str = "grid") -> dict:
        """Write one row (flushed at once) and return it as a dict (numbers as floats);
        ``role`` one of :data:`ROLES`."""
        outcome = asdict(result)
        loads = outcome.pop("loads")
        row = {"case_id": cid, "role": role, **asdict(case), "gust_duration_s": case.duration_s,
               "gust_length_m": case.gust_length_m, **outcome, **{c: loads.get(c, math.nan) for c in
                                                                 self.columns[len(COLUMNS):]}}
        row["message"] = " ".join(str(row["message"]).split())  # one line
        if self._handle is None:
            new = not self.path.is_file() or self.path.stat().st_size == 0
            self.path.parent.mkdir(parents=True, exist_ok=True)
            cut = not new and not self.path.read_bytes().endswith(b"\n")
            self._handle = self.path.open("a", newline="", encoding="utf-8")
            self._writer = csv.writer(self._handle)
            if new:
                self._writer.writerow(self.columns)
            elif cut:
                self._handle.write("\r\n")  # end the row cut short, which reading skips
        self._writer.writerow([_text(row[c]) for c in self.columns])
        self._handle.flush()
        parsed = _parsed({c: _text(row[c]) for c in self.columns}, self.numeric)
        self.rows[cid] = parsed
        return parsed

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None
