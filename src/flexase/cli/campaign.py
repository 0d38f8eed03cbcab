"""``flexase campaign``: a gust-load campaign from a spec file, on Dask."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from flexase.analyses.campaign import load_spec, run_campaign
from flexase.analyses.campaign.cluster import quiet_dask_logs
from flexase.cli.common import note, positive_int, print_report
from flexase.errors import ClusterError

__all__ = ["CLUSTER_FAILED", "ProgressBar", "add_commands"]

CLUSTER_FAILED = 75
"""Exit status of a campaign stopped by its cluster (``EX_TEMPFAIL``: run it again to resume)."""


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class ProgressBar:
    """Cases done / total with the elapsed time and an ETA, on stderr: redrawn in place on a
    terminal, one line per case otherwise.  The ETA is the mean time per case run so far
    times the cases left (the skipped cases count as done, not in the rate)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.start = time.monotonic()
        self.done = self.skipped = self.total = 0
        self.counts = {"completed": 0, "diverged": 0, "error": 0}
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, row: dict, skipped: bool) -> None:
        self.done += 1
        self.skipped += skipped
        self.counts[row["status"]] = self.counts.get(row["status"], 0) + 1
        if skipped:
            return
        self.draw(row)

    def draw(self, row: dict | None = None) -> None:
        total = max(self.total, self.done)
        elapsed = time.monotonic() - self.start
        ran = self.done - self.skipped
        eta = elapsed / ran * (total - self.done) if ran else float("nan")
        filled = int(self.width * self.done / total) if total else 0
        text = (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{total} cases "
                f"({self.counts['completed']} completed, {self.counts['diverged']} diverged, "
                f"{self.counts['error']} errors)  elapsed {_clock(elapsed)}  "
                f"ETA {_clock(eta) if eta == eta else '?'}")
        if self.tty:
            self.stream.write("\r" + text + ("\n" if self.done >= total else ""))
        else:
            last = f"  {row['case_id']} {row['status']}" if row is not None else ""
            self.stream.write(text + last + "\n")
        self.stream.flush()


def cmd_campaign(args) -> int:
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out is not None else Path("out") / "campaign" / Path(args.spec).stem
    bar = ProgressBar()
    bar.total = len(spec.cases())
    if spec.search is not None:  # at most this many search runs more
        bar.total += spec.search.max_evaluations * len(spec.payloads_kg) * len(spec.airspeeds_m_s)
    where = f"the scheduler at {args.scheduler}" if args.scheduler else \
        f"a local cluster of {args.workers or 'one worker per core'}{' workers' if args.workers else ''}"
    note(f"{bar.total} cases into {out} on {where}")
    import distributed  # noqa: F401 - loaded (and its loggers configured) before they are silenced

    quiet_dask_logs()
    try:
        r = run_campaign(spec, out, workers=args.workers, scheduler=args.scheduler, on_case=bar,
                         retry_errors=args.retry_errors, on_warning=lambda text: note(f"warning: {text}"))
    except ClusterError as err:
        print(f"\nflexase: error: {err}" if bar.tty else f"flexase: error: {err}", file=sys.stderr)
        return CLUSTER_FAILED
    if bar.skipped == bar.done:  # nothing ran: draw the bar once
        bar.draw()
    text = (f"{r.cases} cases: {r.completed} completed, {r.diverged} diverged, {r.errors} errors "
            f"({r.skipped} recorded before, skipped); wrote {', '.join(r.files)} to {out}")
    for s in r.search or ():
        grid = s["grid_best"]
        text += (f"\nsearch at {s['payload_kg']:g} kg, {s['airspeed_m_s']:g} m/s: {s['sense']} {s['load']} = "
                 f"{s['found']['value']:.6g} at H = {s['found']['gradient_length_m']:.4g} m "
                 f"({len(s['evaluations'])} runs); grid best "
                 + ("none" if grid is None else f"{grid['value']:.6g} at H = {grid['gradient_length_m']:.4g} m"))
    print_report(r, args.json, text)
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("campaign", help="gust-load campaign over payloads, airspeeds and gusts on Dask "
                                        "(resumable; loads envelope and Fig. 19 map)")
    p.add_argument("spec", help="campaign spec file (TOML)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=None,
                       help="worker processes of a local Dask cluster (default: one per core)")
    where.add_argument("--scheduler", default=None, help="address of a running Dask scheduler, tcp://host:port")
    p.add_argument("--out", default=None, help="campaign folder (default out/campaign/<spec name>)")
    p.add_argument("--retry-errors", action="store_true", help="run the cases recorded as error again")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_campaign)
