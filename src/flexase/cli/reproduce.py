"""``flexase reproduce``: every quantitative result of the paper, judged, in one folder."""

from __future__ import annotations

from flexase.cli.common import note, positive_int, print_report

__all__ = ["add_commands"]


def cmd_reproduce(args) -> int:
    from flexase.reproduce import reproduce, settings_for

    compare = None if args.no_compare else (args.compare_spec or "default")
    settings = settings_for(args.quick, models=args.models, spec=args.spec, compare_spec=compare,
                            workers=args.workers, scheduler=args.scheduler)
    note(f"reproducing the paper{' (quick)' if args.quick else ''} into {args.out}")
    r = reproduce(args.out, settings)
    counts = ", ".join(f"{n} {v}" for v, n in r.counts.items())
    print_report(r, args.json, f"{len(r.rows)} results: {counts}; wrote results.json, index.html to {args.out}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("reproduce", help="every quantitative result of the paper against flexase's "
                                         "(results.json, index.html; resumable)")
    p.add_argument("--quick", action="store_true", help="fewer modes and coarser grids (every result still there)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=None,
                       help="worker processes of the local Dask cluster of the Fig. 19 grid (default: one per core)")
    where.add_argument("--scheduler", default=None, help="address of a running Dask scheduler, tcp://host:port")
    p.add_argument("--models", default=None, help="folder of goland.toml and flying_wing.toml "
                                                  "(default: the repository's models/)")
    p.add_argument("--spec", default=None, help="H-infinity design file of Fig. 11-21 (default: "
                                                "flying_wing_hinf_paper.toml in the models folder, the paper's)")
    beside = p.add_mutually_exclusive_group()
    beside.add_argument("--compare-spec", default=None,
                        help="design file whose controller-dependent results are shown beside (default: the "
                             "shipped flying_wing_hinf.toml in the models folder)")
    beside.add_argument("--no-compare", action="store_true", help="run the one design only")
    p.add_argument("--out", required=True, help="output folder (a rerun reuses what it holds)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_reproduce)
