"""Campaign throughput on a local Dask cluster: cases per minute with 1 and 2 workers, side
by side in one run, and the per-case overhead beyond the simulation.

A small grid (default 6 closed-loop DARPA gusts of 3 s, 16 modes, one controller designed
first on the same basis; ``--route fmu``: through the plant and controller FMUs) runs into a
fresh folder with ``workers = 1`` and ``workers = 2``, alternately,
``--repeat`` times each; the best run of each is reported.  Figures:

* cases per minute: cases / wall-clock time of :func:`run_campaign` (cluster start-up
  excluded, reported apart), and their ratio;
* per case, from the rows the workers report: the simulation (``wall_s - setup_s``), the
  plant set-up (build and trim, once per worker), and the rest of the workers' wall time
  (``workers x campaign wall / cases - simulation - set-up``: scheduling, transfers, idle);
* on the fmu route the FMUs are built once before the runs (time reported apart), as a
  campaign given ``[fmu]`` files uses them, so the runs time the cases alone;
* CPU: the workers' CPU seconds per case and the share of their wall time that was CPU
  (below 1 when the machine's other processes take the cores), and this process's CPU
  seconds (it reads the spec and writes rows: it does not build, trim or simulate);
* the machine's speed before and after the runs (``probe_s``, ``benchmarks/machine_probe.py``).

    python benchmarks/campaign.py [--repeat 2] [--t-end 3] [--cases 6] [--n-modes 16] [--step 0.05]
                                  [--route in-process|fmu] [--json]

``--json`` prints the best run of each worker count as one JSON line after the table;
``--tabulate OUTPUT ... --markdown FILE`` makes a markdown table of such outputs (one per
route) between the ``campaign`` markers of FILE (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]


def measure(spec, workers: int, folder: Path) -> dict:
    from flexase.analyses.campaign import run_campaign, start_client

    out = folder / f"w{workers}-{time.monotonic_ns()}"
    start = time.perf_counter()
    with start_client(workers) as client:
        client.wait_for_workers(workers)
        started = time.perf_counter() - start
        cpu, wall = time.process_time(), time.perf_counter()
        report = run_campaign(spec, out, client=client, plots=False)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    rows = report.rows
    n = len(rows)
    simulation = sum(r["wall_s"] - r["setup_s"] for r in rows) / n
    setup = sum(r["setup_s"] for r in rows) / n
    worker_cpu = sum(r["cpu_s"] for r in rows) / n
    shutil.rmtree(out, ignore_errors=True)
    return {"workers": workers, "cases": n, "errors": report.errors, "start_s": started, "wall_s": wall,
            "cases_per_min": 60.0 * n / wall, "simulation_s": simulation, "setup_s": setup,
            "rest_s": workers * wall / n - simulation - setup, "worker_cpu_s": worker_cpu,
            "cpu_share": worker_cpu * n / (workers * wall), "parent_cpu_s": cpu,
            "case_walls": sorted(round(r["wall_s"] - r["setup_s"], 1) for r in rows)}


def markdown(records) -> str:
    """The best runs of ``--json`` records (one per route) as a markdown table."""
    lines = ["| route | modes | case s | step s | workers | cases/min | worker CPU s per case | simulation wall s "
             "per case | worker CPU / wall | 2 vs 1 workers |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in records:
        for w, b in sorted(r["best"].items()):
            lines.append(f"| {r['route']} | {r['n_modes']} | {r['t_end_s']:g} | {r['step_s']:g} | {w} | "
                         f"{b['cases_per_min']:.2f} | {b['worker_cpu_s']:.1f} | {b['simulation_s']:.1f} | "
                         f"{b['cpu_share']:.2f} | {r['speedup_2_workers']:.2f}x |")
    from machine_probe import words

    probes = words((r["route"], r["probe_s"]) for r in records if "probe_s" in r)
    if probes:
        lines += ["", probes]
    return "\n".join(lines) + "\n"


def write_markdown(path: Path, table: str) -> None:
    """``table`` between the markers ``<!-- campaign: begin -->`` and ``<!-- campaign: end -->``
    of ``path`` (docs/performance.md), or the whole file without them."""
    begin, end = "<!-- campaign: begin -->", "<!-- campaign: end -->"
    text = path.read_text() if path.exists() else ""
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + begin + "\n" + table + rest[rest.index(end):]
    else:
        text = table
    path.write_text(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--t-end", type=float, default=3.0)
    parser.add_argument("--cases", type=int, default=6, help="cases of the grid (strengths x 2 durations)")
    parser.add_argument("--n-modes", type=int, default=16, help="modal basis of the plant and the design")
    parser.add_argument("--step", type=float, default=0.05, help="time step [s]")
    parser.add_argument("--route", choices=("in-process", "fmu"), default="in-process")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--tabulate", nargs="+", metavar="OUTPUT",
                        help="only tabulate the JSON lines of earlier --json outputs (to --markdown)")
    parser.add_argument("--markdown", help="write the table there (between its campaign markers)")
    args = parser.parse_args()
    if args.tabulate:
        records = [json.loads(Path(f).read_text().strip().splitlines()[-1]) for f in args.tabulate]
        table = markdown(records)
        if args.markdown:
            write_markdown(Path(args.markdown), table)
        print(table, end="")
        return

    from machine_probe import probe_s

    from flexase.analyses.campaign import spec_from_dict
    from flexase.analyses.design import design_controller_file

    folder = Path(tempfile.mkdtemp(prefix="flexase-bench-campaign-"))
    try:
        controller = folder / "controller.npz"
        design_controller_file(REPO / "models" / "flying_wing.toml", controller, n_modes=args.n_modes)
        strengths = [0.5 * (i + 1) for i in range((args.cases + 1) // 2)]
        table = {"campaign": {"model": str(REPO / "models" / "flying_wing.toml"), "controller": str(controller),
                              "n_modes": args.n_modes, "step_s": args.step, "t_end_s": args.t_end,
                              "route": args.route},
                 "grid": {"gust": [{"kind": "darpa", "u_g_m_s": strengths, "t_g_s": [1.0, 1.5]}]}}
        build_s = None
        if args.route == "fmu":  # built once, as the controller is designed once: the runs time the cases
            from flexase.fmi.build import build_controller_fmu, build_plant_fmu

            start = time.perf_counter()
            table["fmu"] = {"plant": str(build_plant_fmu(REPO / "models" / "flying_wing.toml", folder / "fmu")),
                            "controller": str(build_controller_fmu(controller, folder / "fmu"))}
            build_s = time.perf_counter() - start
            print(f"FMUs built in {build_s:.1f} s (not in the runs)")
        spec = spec_from_dict(table, folder / "bench")
        print(f"{len(spec.cases())} cases of {args.t_end:g} s ({args.n_modes} modes, step {args.step:g} s, route "
              f"{args.route}); {os.cpu_count()} cores, "
              f"load average {os.getloadavg()[0]:.1f}")
        probe_before = probe_s()
        runs = {1: [], 2: []}
        for _ in range(args.repeat):
            for workers in (1, 2):
                run = measure(spec, workers, folder)
                runs[workers].append(run)
                print(f"  workers {workers}: {run['wall_s']:6.1f} s wall, {run['cases_per_min']:5.2f} cases/min, "
                      f"worker CPU share {run['cpu_share']:.2f}, case simulations {run['case_walls']} s, "
                      f"load average {os.getloadavg()[0]:.1f}", flush=True)
        best = {w: max(rs, key=lambda r: r["cases_per_min"]) for w, rs in runs.items()}
        print()
        print(f"{'':32s}{'1 worker':>12s}{'2 workers':>12s}")
        for label, key, fmt in (("cases per minute", "cases_per_min", "{:12.2f}"),
                                ("campaign wall [s]", "wall_s", "{:12.1f}"),
                                ("cluster start-up [s]", "start_s", "{:12.1f}"),
                                ("per case: simulation [s]", "simulation_s", "{:12.2f}"),
                                ("per case: plant set-up [s]", "setup_s", "{:12.2f}"),
                                ("per case: rest of worker wall [s]", "rest_s", "{:12.2f}"),
                                ("per case: worker CPU [s]", "worker_cpu_s", "{:12.2f}"),
                                ("worker CPU / worker wall", "cpu_share", "{:12.2f}"),
                                ("this process's CPU [s]", "parent_cpu_s", "{:12.2f}")):
            print(f"{label:32s}" + "".join(fmt.format(best[w][key]) for w in (1, 2)))
        probes = {"before": probe_before, "after": probe_s()}
        print(f"{'machine probe before / after [s]':32s}{probes['before']:12.2f}{probes['after']:12.2f}")
        ratio = best[2]["cases_per_min"] / best[1]["cases_per_min"]
        cpu_bound = min(2.0, best[2]["cpu_share"] * 2 / max(best[1]["cpu_share"], 1e-9))
        print(f"\n2 workers / 1 worker: {ratio:.2f}x cases per minute (target >= 1.7x on 2 idle cores); "
              f"the CPU the workers got allowed {cpu_bound:.2f}x")
        if args.json:
            print(json.dumps({"n_modes": args.n_modes, "t_end_s": args.t_end, "step_s": args.step,
                              "route": args.route, "speedup_2_workers": ratio, "cpu_bound_speedup": cpu_bound,
                              "fmu_build_s": build_s, "probe_s": probes,
                              "best": {str(w): best[w] for w in best}}))
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
