"""Gust step against flap step of the in-process plant, side by side in one process.

For each basis size this trims the flying wing twice (``flap``: 1 deg of symmetric flap
added to the trim; ``gust``: the same through a DARPA gust of 2 m/s, t_g 5 s, from t = 0,
the scenarios of ``benchmarks/plant_step.py``) and times ``BLOCKS`` alternating blocks of
``STEPS_PER_BLOCK`` 0.01 s ``do_step`` + outputs of the two plants (CPU time, the order
swapped every block), so that a loaded machine slows both alike: the ratio of the two is
the figure to read.  Per scenario: best and median block [ms per step], right-hand sides
per step; per basis: ``ratio_best`` and ``ratio_median`` (gust / flap) and ``ratio_paired``,
the median over the block pairs of the gust block over the flap block beside it (the
figure least moved by a machine whose speed drifts).

    python benchmarks/gust_ratio.py [--modes 30 150 300] [--json]
                                    [--tabulate JSON=CODE ... [--markdown FILE]]

``--tabulate`` makes a markdown table of earlier ``--json`` outputs (each labelled with the
code that ran it, e.g. ``main``) between the ``gust_ratio.py`` markers of FILE
(docs/performance.md).  Run it with ``PYTHONPATH=<checkout>/src`` to time another checkout.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"
STEP_S = 0.01
BLOCKS = 8
STEPS_PER_BLOCK = 25
GUST_U_G_M_S, GUST_T_G_S = 2.0, 5.0


def _plant(n: int, u_g: float):
    from flexase.params import Gust
    from flexase.runtime.plant import AircraftPlant

    plant = AircraftPlant(MODEL, n_modes=n, gust=Gust(u_g_m_s=u_g, t_g_s=GUST_T_G_S))
    plant.initialize(start_at_trim=True)
    plant.set_input("flap_symmetric_deg", plant.inputs["flap_symmetric_deg"] + 1.0)
    for _ in range(3):  # the first step evaluates and factorises the Jacobian
        plant.do_step(plant.time, STEP_S)
        plant.outputs()
    return plant


def case(n: int) -> dict:
    """The two scenarios of ``n`` modes, alternating blocks (see the module notes)."""
    plants = {"flap": _plant(n, 0.0), "gust": _plant(n, GUST_U_G_M_S)}
    before = {k: dict(p.statistics) for k, p in plants.items()}
    times = {k: [] for k in plants}
    for b in range(BLOCKS):
        for name in (("flap", "gust") if b % 2 == 0 else ("gust", "flap")):
            plant = plants[name]
            start = time.process_time()
            for _ in range(STEPS_PER_BLOCK):
                plant.do_step(plant.time, STEP_S)
                plant.outputs()
            times[name].append(1e3 * (time.process_time() - start) / STEPS_PER_BLOCK)
    out = {"n_modes": n}
    for name, plant in plants.items():
        steps = plant.statistics["steps"] - before[name]["steps"]
        out[name] = {"best_ms": min(times[name]), "median_ms": statistics.median(times[name]),
                     "rhs_per_step": (plant.statistics["rhs_evaluations"] - before[name]["rhs_evaluations"]) / steps}
    out["ratio_best"] = out["gust"]["best_ms"] / out["flap"]["best_ms"]
    out["ratio_median"] = out["gust"]["median_ms"] / out["flap"]["median_ms"]
    # each gust block against the flap block beside it (the machine's drift cancels)
    out["ratio_paired"] = statistics.median(g / f for g, f in zip(times["gust"], times["flap"]))
    return out


def markdown(records) -> str:
    """``(code, record)`` pairs of ``--json`` outputs as a markdown table."""
    from machine_probe import words

    probes = words((code, r["probe_s"]) for code, r in records if "probe_s" in r)
    lines = ["CPU ms per 0.01 s step (best / median of 8 alternating blocks of 25 steps), flying wing at trim,",
             "1 deg flap; gust: DARPA 2 m/s, t_g 5 s." + (f"  {probes}" if probes else ""), "",
             "| code | modes | flap ms | gust ms | gust / flap (best) | gust / flap (median) | gust / flap (paired) "
             "| rhs/step flap | rhs/step gust |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for code, record in records:
        for c in record["cases"]:
            lines.append(f"| {code} | {c['n_modes']} | {c['flap']['best_ms']:.3f} / {c['flap']['median_ms']:.3f} | "
                         f"{c['gust']['best_ms']:.3f} / {c['gust']['median_ms']:.3f} | {c['ratio_best']:.2f} | "
                         f"{c['ratio_median']:.2f} | {c.get('ratio_paired', float('nan')):.2f} | "
                         f"{c['flap']['rhs_per_step']:.2f} | {c['gust']['rhs_per_step']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, nargs="+", default=[30, 150, 300])
    parser.add_argument("--json", action="store_true", help="print one JSON line instead of the table")
    parser.add_argument("--tabulate", nargs="+", metavar="JSON=CODE", help="only tabulate earlier --json outputs")
    parser.add_argument("--markdown", help="with --tabulate: write the table between the markers of this file")
    args = parser.parse_args(argv)
    if args.tabulate:
        records = []
        for item in args.tabulate:
            name, _, code = item.partition("=")
            records.append((code or "this", json.loads(Path(name).read_text().strip().splitlines()[-1])))
        table = markdown(records)
        if args.markdown:
            path = Path(args.markdown)
            begin, end = "<!-- gust_ratio.py: begin -->", "<!-- gust_ratio.py: end -->"
            text = path.read_text()
            if begin in text and end in text:
                head, rest = text.split(begin, 1)
                path.write_text(head + begin + "\n" + table + rest[rest.index(end):])
            else:
                path.write_text(table)
        print(table, end="")
        return 0
    import threadpoolctl
    from machine_probe import probe_s

    before = probe_s()
    record = {"cases": [case(n) for n in args.modes],
              "blas_threads": max((p["num_threads"] for p in threadpoolctl.threadpool_info()
                                   if p["user_api"] == "blas"), default=None),
              "probe_s": {"before": before, "after": probe_s()}}
    if args.json:
        print(json.dumps(record))
    else:
        print(markdown([("this", record)]), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
