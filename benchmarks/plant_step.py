"""Plant step cost: the flying wing at trim with a flap input, per modal basis.

For each basis size (6 rigid-body + symmetric elastic modes) this trims the
aircraft, adds 1 deg of symmetric flap to the trim and times 0.01 s
communication steps (``do_step`` and the outputs, CPU time) of the in-process
plant (:class:`flexase.runtime.plant.AircraftPlant`) and, side by side in
alternating blocks, of the plant FMU (built once into a temporary folder)
through fmpy.  Prints per basis size the CPU ms per step, the real-time factor
(0.01 s over the step's CPU time), right-hand sides and linear solves per step, the
trim's CPU seconds and the FMU's step and its ratio to the in-process one.

    python benchmarks/plant_step.py [--modes 30 150 300] [--json] [--no-fmu]
                                    [--baseline CHECKOUT [--rounds 3]]

JSON: ``{"cases": [{"n_modes", "step_ms", "realtime_factor", "rhs_per_step",
"solves_per_step", "trim_s", "fmu_step_ms", "fmu_ratio"}, ...], "blas_threads",
"kernels"}`` (``kernels``: ``"numba"`` or ``"numpy"``, see
:mod:`flexase.dynamics.kernels`; ``FLEXASE_NUMBA=0`` forces numpy).

``--baseline CHECKOUT`` compares with another checkout of flexase (its ``src``
folder first on the path), without the FMU: each round runs this script once
for the baseline and once for the current code, in fresh processes one after
the other, and the table gives the median over the rounds of both and their
ratio (on a loaded machine the ratio is the figure to read).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"
STEP_S = 0.01
FLAP_OFFSET_DEG = 1.0
BLOCKS = 5
STEPS_PER_BLOCK = 40


def _cpu_per_step(step, n_steps: int) -> float:
    start = time.process_time()
    for _ in range(n_steps):
        step()
    return (time.process_time() - start) / n_steps


class _FmuPlant:
    """The plant FMU through fmpy: instantiated, initialised at trim, flap set."""

    def __init__(self, fmu_path: Path, unzipped: str, n_modes: int, flap_deg: float):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu_path))
        self.var = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"plant{n_modes}")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.setInteger([self.var["n_modes"].valueReference], [n_modes])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.setReal([self.var["flap_symmetric_deg"].valueReference], [flap_deg])
        self.outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.time = 0.0

    def step(self):
        self.fmu.doStep(self.time, STEP_S)
        self.time += STEP_S
        self.fmu.getReal(self.outputs)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def run(mode_counts, fmu_path: Path | None):
    from flexase.runtime.plant import AircraftPlant
    from flexase.solvers.trim import trim

    unzipped = None
    if fmu_path is not None:
        from fmpy import extract

        unzipped = extract(str(fmu_path))
    cases = []
    for n in mode_counts:
        plant = AircraftPlant(MODEL, n_modes=n)
        trim_s = min(_cpu_per_step(lambda: trim(plant.system), 1) for _ in range(2))
        plant.initialize(start_at_trim=True)
        flap = plant.inputs["flap_symmetric_deg"] + FLAP_OFFSET_DEG
        plant.set_input("flap_symmetric_deg", flap)

        def plant_step():
            plant.do_step(plant.time, STEP_S)
            plant.outputs()

        for _ in range(3):  # the first step evaluates and factorises the Jacobian
            plant_step()
        fmu = _FmuPlant(fmu_path, unzipped, n, flap) if fmu_path is not None else None
        if fmu is not None:
            for _ in range(3):
                fmu.step()
        before = dict(plant.statistics)
        plant_times, fmu_times = [], []
        for _ in range(BLOCKS):
            plant_times.append(_cpu_per_step(plant_step, STEPS_PER_BLOCK))
            if fmu is not None:
                fmu_times.append(_cpu_per_step(fmu.step, STEPS_PER_BLOCK))
        if fmu is not None:
            fmu.close()
        steps = BLOCKS * STEPS_PER_BLOCK
        step_s = statistics.median(plant_times)
        case = {"n_modes": n, "step_ms": 1e3 * step_s, "realtime_factor": STEP_S / step_s,
                "rhs_per_step": (plant.statistics["rhs_evaluations"] - before["rhs_evaluations"]) / steps,
                "solves_per_step": (plant.statistics["solves"] - before["solves"]) / steps,
                "trim_s": trim_s, "fmu_step_ms": None, "fmu_ratio": None}
        if fmu_times:
            case["fmu_step_ms"] = 1e3 * statistics.median(fmu_times)
            case["fmu_ratio"] = case["fmu_step_ms"] / case["step_ms"]
        cases.append(case)
    return cases


def _compare(args) -> int:
    """Baseline checkout and current code, alternating fresh processes."""
    checkouts = {"baseline": Path(args.baseline).resolve() / "src",
                 "current": Path(__file__).resolve().parent.parent / "src"}
    runs = {name: [] for name in checkouts}
    for _ in range(args.rounds):
        for name, src in checkouts.items():
            env = dict(os.environ, PYTHONPATH=str(src))
            out = subprocess.run([sys.executable, __file__, "--json", "--no-fmu", "--modes", *map(str, args.modes)],
                                 env=env, capture_output=True, text=True, check=True)
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"baseline {args.baseline} vs current, median of {args.rounds} rounds, CPU time")
    print(f"{'modes':>6} {'step ms base / now':>19} {'ratio':>6} {'trim s base / now':>18} {'ratio':>6}")
    for i, n in enumerate(args.modes):
        base = {k: statistics.median(r["cases"][i][k] for r in runs["baseline"]) for k in ("step_ms", "trim_s")}
        now = {k: statistics.median(r["cases"][i][k] for r in runs["current"]) for k in ("step_ms", "trim_s")}
        print(f"{n:6d} {base['step_ms']:9.2f} / {now['step_ms']:7.2f} {base['step_ms'] / now['step_ms']:6.2f} "
              f"{base['trim_s']:8.3f} / {now['trim_s']:7.3f} {base['trim_s'] / now['trim_s']:6.2f}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, nargs="+", default=[30, 150, 300],
                        help="total modes (6 rigid-body + symmetric elastic) per case")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    parser.add_argument("--no-fmu", action="store_true", help="the in-process plant only")
    parser.add_argument("--baseline", help="another flexase checkout to compare with (see the notes)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of --baseline")
    args = parser.parse_args(argv)
    if args.baseline:
        return _compare(args)

    import threadpoolctl

    try:
        from flexase.dynamics.kernel_cache import load as compiled
    except ImportError:  # a baseline from before the kernel cache module
        try:
            from flexase.dynamics.kernels import compiled
        except ImportError:  # a baseline from before the kernels
            def compiled():
                return None

    if args.no_fmu:
        cases = run(args.modes, None)
    else:
        from flexase.fmi.build import build_plant_fmu

        with tempfile.TemporaryDirectory(prefix="flexase-bench-") as folder:
            fmu_path = build_plant_fmu(MODEL, folder)
            cases = run(args.modes, fmu_path)
    threads = max((p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"), default=None)
    backend = "numba" if compiled() is not None else "numpy"
    if args.json:
        print(json.dumps({"cases": cases, "blas_threads": threads, "kernels": backend}))
        return 0
    print(f"flying wing at trim + {FLAP_OFFSET_DEG:g} deg flap, {STEP_S:g} s steps, CPU time, "
          f"BLAS threads {threads}, kernels {backend}")
    print(f"{'modes':>6} {'step ms':>8} {'x real time':>11} {'rhs/step':>9} {'solves/step':>15} "
          f"{'trim s':>7} {'FMU step ms':>12} {'FMU/plant':>10}")
    for c in cases:
        fmu = (f"{c['fmu_step_ms']:12.2f} {c['fmu_ratio']:10.2f}" if c["fmu_step_ms"] is not None
               else f"{'-':>12} {'-':>10}")
        print(f"{c['n_modes']:6d} {c['step_ms']:8.2f} {c['realtime_factor']:11.2f} {c['rhs_per_step']:9.2f} "
              f"{c['solves_per_step']:15.2f} {c['trim_s']:7.2f} {fmu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
