"""Plant FMU start-up cost: instantiation and initialisation (trim) through fmpy,
with the numba kernels' cache cold and warm, and with the numpy path.

Builds the plant FMU of the flying wing once into a temporary folder, then runs
each case in a fresh Python process (CPU time of that process, and wall time):

* ``cold``: the kernels' cache folder (``FLEXASE_NUMBA_CACHE``) empty, so the
  first right-hand side compiles them;
* ``warm``: the same folder again: the kernels are loaded from it (a new
  unpacked copy of the FMU, as every host run makes);
* ``numpy``: ``FLEXASE_NUMBA=0``.

For each: seconds from ``fmi2Instantiate`` to the end of
``fmi2ExitInitializationMode`` (the plant is built and trimmed there), of the
first ``doStep``, and the median ms of 20 further 0.01 s steps.

    python benchmarks/fmu_instantiation.py [--modes 30] [--json]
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
    import json, statistics, sys, time
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu_path, n_modes = sys.argv[1], int(sys.argv[2])
    md = read_model_description(fmu_path)
    var = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(fmu_path)
    clocks = (time.process_time, time.perf_counter)
    t0 = [c() for c in clocks]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="plant")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.setInteger([var["n_modes"]], [n_modes])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t1 = [c() for c in clocks]
    fmu.doStep(0.0, 0.01)
    t2 = [c() for c in clocks]
    steps = []
    for k in range(1, 21):
        s = time.process_time()
        fmu.doStep(0.01 * k, 0.01)
        steps.append(time.process_time() - s)
    fmu.terminate()
    fmu.freeInstance()
    print(json.dumps({"init_cpu_s": t1[0] - t0[0], "init_wall_s": t1[1] - t0[1],
                      "first_step_cpu_s": t2[0] - t1[0], "step_ms": 1e3 * statistics.median(steps)}))
""")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=30, help="total modes of the plant")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = parser.parse_args(argv)

    from flexase.fmi.build import build_plant_fmu

    results = {}
    with tempfile.TemporaryDirectory(prefix="flexase-bench-") as folder:
        fmu_path = build_plant_fmu(MODEL, folder)
        cache = Path(folder) / "numba-cache"
        cases = {"cold": {"FLEXASE_NUMBA_CACHE": str(cache)}, "warm": {"FLEXASE_NUMBA_CACHE": str(cache)},
                 "numpy": {"FLEXASE_NUMBA": "0"}}
        for name, extra in cases.items():
            env = {**os.environ, **extra}
            run = subprocess.run([sys.executable, "-c", CASE, str(fmu_path), str(args.modes)], env=env,
                                 capture_output=True, text=True, check=True)
            results[name] = json.loads(run.stdout.strip().splitlines()[-1])
    if args.json:
        print(json.dumps({"n_modes": args.modes, "cases": results}))
        return 0
    print(f"plant FMU, {args.modes} modes, through fmpy, fresh process per case")
    print(f"{'case':>6} {'init CPU s':>11} {'init wall s':>12} {'1st step CPU s':>15} {'step ms':>8}")
    for name, r in results.items():
        print(f"{name:>6} {r['init_cpu_s']:11.2f} {r['init_wall_s']:12.2f} {r['first_step_cpu_s']:15.3f} "
              f"{r['step_ms']:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
