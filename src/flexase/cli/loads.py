"""``flexase loads``: the loads process of a loads spec (tuned gusts, turbulence, search)."""

from __future__ import annotations

from pathlib import Path

from flexase.analyses.loads.process import run_loads
from flexase.analyses.loads.spec import load_spec
from flexase.cli.common import note, positive_int, print_report

__all__ = ["add_commands"]


def _summary(r, out) -> str:
    lines = [f"{r.model} ({r.payload_kg:.1f} kg, {r.n_modes} modes, V = {r.airspeed_m_s:g} m/s): "
             f"{len(r.cases)} cases, {sum(c['status'] == 'completed' for c in r.cases)} completed; "
             f"wrote {', '.join(r.files)} to {out}"]
    if r.search:
        s = r.search
        lines.append(f"  worst case of {s['load']} ({s['sense']}): H = {s['found']['gradient_length_m']:.4g} m, "
                     f"{s['found']['value']:.6g}; grid best H = {s['grid_best']['gradient_length_m']:.4g} m, "
                     f"{s['grid_best']['value']:.6g} ({len(s['evaluations'])} evaluations)")
    if r.turbulence:
        t = r.turbulence
        for name, v in list(t["loads"].items())[:4]:
            lines.append(f"  {name}: rms {v['rms_nonlinear']:.4g} (+-{100 * v['rms_standard_error']:.1f}%) nonlinear, "
                         f"{v['rms_linear']:.4g} linear (A-bar {v['a_bar']:.4g}, N0 {v['n0_hz']:.3g} Hz) "
                         f"at sigma {t['sigma_m_s']:g} m/s")
    lines.append(f"  time: set-up {r.timing['setup_cpu_s']:.1f} s CPU, cases {r.timing['cases_cpu_s']:.1f} s CPU, "
                 f"search {r.timing['search_cpu_s']:.1f} s CPU, {r.timing['wall_s']:.1f} s wall")
    return "\n".join(lines)


def cmd_loads(args) -> int:
    spec = load_spec(args.spec)
    if args.workers is not None:
        import dataclasses

        spec = dataclasses.replace(spec, workers=args.workers)
    out = Path(args.out) if args.out is not None else Path("out") / "loads" / Path(args.spec).stem
    n_tuned = len(spec.tuned.gradient_lengths_m) if spec.tuned else 0
    n_turb = len(spec.turbulence.seeds) if spec.turbulence else 0
    note(f"{n_tuned} tuned gusts, {n_turb} turbulence seeds"
         f"{', a worst-case search' if spec.search else ''} into {out} on {spec.workers} worker(s)")
    r = run_loads(spec, out, progress=note)
    print_report(r, args.json, _summary(r, out))
    return 0 if r.success else 1


def add_commands(sub) -> None:
    p = sub.add_parser("loads", help="gust loads: tuned 1-cos gusts, von Karman turbulence, envelopes, correlated "
                                     "loads and the worst-case search (docs/loads.md)")
    p.add_argument("spec", help="loads spec file (TOML)")
    p.add_argument("--out", default=None, help="output folder (default out/loads/<spec name>)")
    p.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: the spec's)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_loads)
