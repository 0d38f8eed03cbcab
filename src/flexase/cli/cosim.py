"""``flexase cosim``: closed-loop co-simulation of the plant and controller FMUs (fmpy)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from flexase import limits
from flexase.cli.common import UsageError, exit_status, finite_float
from flexase.cli.options import renamed_option

__all__ = ["add_commands"]


def cmd_cosim(args) -> int:
    from flexase.fmi.cosim import cosimulate
    from flexase.params import Gust

    if args.step <= 0 or args.t_end <= 0:
        raise UsageError("--step and --t-end must be positive")
    limits.check_run(args.t_end, args.step, what="a co-simulation", advice="lengthen --step or shorten --t-end")
    for label, path in (("--plant", args.plant), ("--controller", args.controller)):
        if not Path(path).is_file():
            raise UsageError(f"{label} {path}: no such FMU (build them with: python build_fmu.py)")
    if args.input is not None and not Path(args.input).is_file():
        raise UsageError(f"--input {args.input}: no such file")
    gust = None
    if args.u_g_m_s is not None or args.t_g_s is not None:
        if args.u_g_m_s is None or args.t_g_s is None or args.t_g_s <= 0:
            raise UsageError("a DARPA gust needs both --u-g-m-s U [m/s] and --t-g-s T [s] > 0")
        gust = Gust(u_g_m_s=args.u_g_m_s, t_g_s=args.t_g_s, gust_start_s=args.gust_start_s)
    width = 40
    tty = sys.stderr.isatty()
    shown = [-1]

    def progress(t, t_end):
        done = int(width * t / t_end) if t_end else width
        if args.quiet or done == shown[0] or (not tty and done % 10):
            return True
        shown[0] = done
        bar = f"[{'#' * done}{'.' * (width - done)}] t = {t:7.2f} / {t_end:.2f} s"
        print(f"\r{bar}" if tty else bar, end="" if tty else "\n", file=sys.stderr, flush=True)
        return True

    result = cosimulate(args.plant, args.controller, step=args.step, t_end=args.t_end, gust=gust,
                        input_csv=args.input, start_at_trim=not args.no_trim, progress=progress,
                        out_dir=args.out)
    if not args.quiet and tty:
        print(file=sys.stderr)
    summary = {"status": result.status, "completed": result.completed, "rows": len(result),
               "out": str(args.out), "messages": list(result.messages)}
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"{result.status}: {len(result)} rows written to {args.out}")
    return exit_status(result.status)


def add_commands(sub) -> None:
    p = sub.add_parser("cosim", help="closed-loop co-simulation of the plant and controller FMUs (fmpy)")
    p.add_argument("--plant", default="dist/FlexibleAircraft.fmu", help="plant FMU")
    p.add_argument("--controller", default="dist/HinfController.fmu", help="controller FMU")
    p.add_argument("--step", type=finite_float, default=0.01, help="communication step [s]")
    p.add_argument("--t-end", type=finite_float, default=20.0, help="[s]")
    renamed_option(p, "cosim", "--u-g-m-s", type=finite_float, default=None, help="DARPA gust strength u_g [m/s]")
    renamed_option(p, "cosim", "--t-g-s", type=finite_float, default=None, help="DARPA gust duration t_g [s]")
    renamed_option(p, "cosim", "--gust-start-s", type=finite_float, default=0.0, help="DARPA gust start [s]")
    p.add_argument("--input", default=None, help="CSV of plant inputs over time")
    p.add_argument("--no-trim", action="store_true", help="start undeformed instead of at trim")
    p.add_argument("-o", "--out", default="out/cosim", help="folder for CSV and plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_cosim)
