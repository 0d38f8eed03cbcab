"""Plant FMU memory over instantiate/free cycles: VmRSS of an fmpy host after each of N
cycles (instantiate, initialise, one 0.01 s step, terminate, free), and the growth per
cycle after the first 10.  The issue-21 bound: at most 0.2 MB per cycle.

Builds the plant FMU of the flying wing into a temporary folder and runs the cycles in a
fresh process (one unpacked copy, as a host that re-instantiates does).

    python benchmarks/fmu_memory.py [--modes N] [--cycles 100] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"

CASE = textwrap.dedent("""
    import json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path, n_modes, cycles = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    md = read_model_description(path)
    var = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(path)

    def rss_mb():
        with open("/proc/self/status") as fh:
            return next(int(line.split()[1]) / 1024 for line in fh if line.startswith("VmRSS"))

    rss = []
    for i in range(cycles):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"plant{i}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        if n_modes > 0:
            fmu.setInteger([var["n_modes"]], [n_modes])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.01)
        fmu.terminate()
        fmu.freeInstance()
        rss.append(rss_mb())
    print(json.dumps(rss))
""")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=0, help="total modes of the plant (0: its default)")
    parser.add_argument("--cycles", type=int, default=100, help="instantiate/free cycles (> 11)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = parser.parse_args(argv)
    if args.cycles < 12:
        parser.error("--cycles must be at least 12")

    from flexase.fmi.build import build_plant_fmu

    with tempfile.TemporaryDirectory(prefix="flexase-bench-") as folder:
        fmu = build_plant_fmu(MODEL, folder)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        run = subprocess.run([sys.executable, "-c", CASE, str(fmu), str(args.modes), str(args.cycles)],
                             env=env, capture_output=True, text=True, check=True)
    rss = json.loads(run.stdout.strip().splitlines()[-1])
    growth = (rss[-1] - rss[9]) / (len(rss) - 10)
    summary = {"n_modes": args.modes or "default", "cycles": len(rss), "rss_mb": rss,
               "growth_mb_per_cycle_after_10": growth, "bound_mb_per_cycle": 0.2}
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"plant FMU, {summary['n_modes']} modes, {len(rss)} instantiate/free cycles through fmpy")
    print(f"VmRSS after cycle 1: {rss[0]:.1f} MB, 10: {rss[9]:.1f} MB, {len(rss)}: {rss[-1]:.1f} MB")
    print(f"growth after the first 10: {growth:.3f} MB per cycle (bound 0.2)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
