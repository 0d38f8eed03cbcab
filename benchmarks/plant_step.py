"""Plant step cost: the flying wing at trim, per modal basis and scenario.

For each basis size (6 rigid-body + symmetric elastic modes) and scenario this
trims the aircraft and times 0.01 s communication steps (CPU time):

* ``flap``: 1 deg of symmetric flap added to the trim, the plant alone
  (:class:`flexase.runtime.plant.AircraftPlant`, ``do_step`` and the outputs);
* ``gust``: the same through a DARPA gust of 2 m/s, t_g 5 s (eq. 45, from t = 0);
* ``closed_loop``: the plant closed by the shipped design's controller
  (:func:`flexase.analyses.design.design_controller_file` on the same basis), in
  process (:meth:`flexase.synthesis.closed_loop.ClosedLoop.simulate`), no gust;
* ``closed_loop_gust``: the same through the DARPA gust.

and, for each, the FMU side (built once into a temporary folder with
:mod:`flexase.fmi.build`): the plant FMU through fmpy (plant scenarios, in
alternating blocks with the in-process plant) or the plant and controller FMUs
through :func:`flexase.fmi.cosim.cosimulate` (closed-loop scenarios: ``ROUNDS`` = 5 runs, each
after an in-process one; the ratio is the median of the five pairs').  The step cost is the
median over blocks of 40 steps of their mean.  Prints per case the CPU ms per step, the
real-time factor (0.01 s over the step's CPU time), right-hand sides and linear solves per
step, the trim's CPU seconds (plant scenarios) and the FMU's step and its ratio to the
in-process one.

    python benchmarks/plant_step.py [--modes 30 150 300] [--scenarios flap gust ...]
                                    [--json] [--markdown FILE] [--no-fmu]
                                    [--tabulate JSON[=CODE] ... [--markdown FILE [--block NAME]]]
                                    [--baseline CHECKOUT [--rounds 3]]

JSON: ``{"cases": [{"n_modes", "scenario", "step_ms", "realtime_factor", "rhs_per_step",
"solves_per_step", "trim_s", "fmu_step_ms", "fmu_ratio"} or {"n_modes", "scenario", "skipped"}
(a closed loop whose controller design fails on that basis), ...], "blas_threads",
"kernels", "probe_s"}`` (``probe_s``: the machine's speed before and after, see
``benchmarks/machine_probe.py``; ``kernels``: ``"numba"`` or ``"numpy"``, see
:mod:`flexase.dynamics.kernels`; ``FLEXASE_NUMBA=0`` forces numpy).  ``--markdown FILE``
also writes the table of those cases as markdown: between the markers of
docs/performance.md when the file has them, else the whole file; ``--tabulate`` makes that
table from earlier ``--json`` outputs (several runs, e.g. per basis size) without running.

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
SCENARIOS = ("flap", "gust", "closed_loop", "closed_loop_gust")
GUST_U_G_M_S, GUST_T_G_S = 2.0, 5.0
CLOSED_LOOP_T_S = 0.05 + BLOCKS * STEPS_PER_BLOCK * STEP_S  # a few warm-up steps, then the blocks
ROUNDS = 5
"""Alternating runs of the in-process loop and the FMU pair per closed-loop case."""


def _cpu_per_step(step, n_steps: int) -> float:
    start = time.process_time()
    for _ in range(n_steps):
        step()
    return (time.process_time() - start) / n_steps


class _FmuPlant:
    """The plant FMU through fmpy: instantiated, initialised at trim, flap set."""

    def __init__(self, fmu_path: Path, unzipped: str, n_modes: int, flap_deg: float, gust: bool):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu_path))
        self.var = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"plant{n_modes}")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.setInteger([self.var["n_modes"].valueReference], [n_modes])
        if gust:
            self.fmu.setReal([self.var["u_g_m_s"].valueReference, self.var["t_g_s"].valueReference],
                             [GUST_U_G_M_S, GUST_T_G_S])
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


def _blocks(stamps) -> float:
    """Median over blocks of STEPS_PER_BLOCK steps of the CPU seconds per step, from the
    CPU clock after every step (the last BLOCKS blocks)."""
    stamps = list(stamps)[-(BLOCKS * STEPS_PER_BLOCK + 1):]
    return statistics.median((stamps[i + STEPS_PER_BLOCK] - stamps[i]) / STEPS_PER_BLOCK
                             for i in range(0, len(stamps) - STEPS_PER_BLOCK, STEPS_PER_BLOCK))


def _plant_case(n, scenario, fmu_path, unzipped):
    from flexase.params import Gust
    from flexase.runtime.plant import AircraftPlant
    from flexase.solvers.trim import trim

    gust = scenario == "gust"
    plant = AircraftPlant(MODEL, n_modes=n, gust=Gust(u_g_m_s=GUST_U_G_M_S, t_g_s=GUST_T_G_S) if gust else Gust())
    trim_s = min(_cpu_per_step(lambda: trim(plant.system), 1) for _ in range(2))
    plant.initialize(start_at_trim=True)
    flap = plant.inputs["flap_symmetric_deg"] + FLAP_OFFSET_DEG
    plant.set_input("flap_symmetric_deg", flap)

    def plant_step():
        plant.do_step(plant.time, STEP_S)
        plant.outputs()

    for _ in range(3):  # the first step evaluates and factorises the Jacobian
        plant_step()
    fmu = _FmuPlant(fmu_path, unzipped, n, flap, gust) if fmu_path is not None else None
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
    return (statistics.median(plant_times), (plant.statistics["rhs_evaluations"] - before["rhs_evaluations"]) / steps,
            (plant.statistics["solves"] - before["solves"]) / steps, trim_s,
            statistics.median(fmu_times) if fmu_times else None)


def _closed_loop_case(n, scenario, fmus, folder):
    """(step s, rhs and solves per step, None, FMU pair step s or None, paired ratio or None)
    of a closed-loop scenario: ROUNDS alternating runs of the in-process loop and the FMU
    pair, each figure the median over the rounds; the ratio the median of the rounds'."""
    from flexase.aero.gust import darpa_intensity
    from flexase.analyses.design import darpa_gust_loop

    controller = Path(folder) / f"controller{n}.npz"
    loop, _ = darpa_gust_loop(MODEL, controller if controller.exists() else None, n_modes=n, out=folder)
    if not controller.exists():
        (Path(folder) / "controller.npz").rename(controller)
    gust = scenario == "closed_loop_gust"
    n_steps = int(round(CLOSED_LOOP_T_S / STEP_S))
    if fmus is not None:
        from flexase.fmi.build import build_controller_fmu
        from flexase.fmi.cosim import cosimulate
        from flexase.params import Gust

        controller_fmu = Path(folder) / f"fmu{n}" / "HinfController.fmu"
        if not controller_fmu.exists():
            controller_fmu = build_controller_fmu(controller, controller_fmu.parent)
        settings = {**Gust.fmu_parameters_of(Gust(u_g_m_s=GUST_U_G_M_S, t_g_s=GUST_T_G_S) if gust else Gust()),
                    "n_modes": n}
    loop_s, fmu_s = [], []
    for _ in range(ROUNDS if fmus is not None else 1):
        stamps = []
        sim = loop.simulate(CLOSED_LOOP_T_S, STEP_S, gust=(lambda t: [darpa_intensity(t, GUST_T_G_S, GUST_U_G_M_S)])
                            if gust else None, stop=lambda t, x: stamps.append(time.process_time()))
        loop_s.append(_blocks(stamps))
        if fmus is not None:
            fmu_stamps = []
            cosimulate(fmus, controller_fmu, step=STEP_S, t_end=n_steps * STEP_S, gust=settings,
                       progress=lambda t, t_end: fmu_stamps.append(time.process_time()))
            fmu_s.append(_blocks(fmu_stamps))
    result = sim.integration
    paired = statistics.median(f / s for f, s in zip(fmu_s, loop_s)) if fmu_s else None
    return (statistics.median(loop_s), result.n_rhs_evals / result.n_steps, result.n_solves / result.n_steps, None,
            statistics.median(fmu_s) if fmu_s else None, paired)


def run(mode_counts, fmu_path: Path | None, scenarios=SCENARIOS):
    from flexase.errors import DesignFailed

    unzipped = None
    if fmu_path is not None:
        from fmpy import extract

        unzipped = extract(str(fmu_path))
    cases = []
    with tempfile.TemporaryDirectory(prefix="flexase-bench-loop-") as folder:
        for n in mode_counts:
            for scenario in scenarios:
                if scenario.startswith("closed_loop"):
                    try:
                        step_s, rhs, solves, trim_s, fmu_s, paired = _closed_loop_case(n, scenario, fmu_path, folder)
                    except DesignFailed as exc:  # no controller on this basis: the case is recorded as skipped
                        cases.append({"n_modes": n, "scenario": scenario, "skipped": str(exc)})
                        print(json.dumps(cases[-1]), file=sys.stderr, flush=True)
                        continue
                else:
                    step_s, rhs, solves, trim_s, fmu_s = _plant_case(n, scenario, fmu_path, unzipped)
                    paired = None
                case = {"n_modes": n, "scenario": scenario, "step_ms": 1e3 * step_s,
                        "realtime_factor": STEP_S / step_s, "rhs_per_step": rhs, "solves_per_step": solves,
                        "trim_s": trim_s, "fmu_step_ms": None, "fmu_ratio": None}
                if fmu_s is not None:
                    case["fmu_step_ms"] = 1e3 * fmu_s
                    case["fmu_ratio"] = case["fmu_step_ms"] / case["step_ms"] if paired is None else paired
                cases.append(case)
                print(json.dumps(case), file=sys.stderr, flush=True)
    return cases


def markdown(record) -> str:
    """The cases of a JSON record as a markdown table (docs/performance.md)."""
    from machine_probe import words

    probes = words(("", p) for p in record.get("probes", [record["probe_s"]] if "probe_s" in record else []))
    lines = [f"CPU ms per 0.01 s step, BLAS threads {record['blas_threads']}, kernels {record['kernels']},",
             "flying wing at trim; FMU: the plant FMU (plant scenarios) or the plant and controller",
             "FMUs (closed-loop scenarios) through fmpy." + (f"  {probes}" if probes else ""), "",
             "| code | modes | scenario | step ms | x real time | rhs/step | solves/step | FMU step ms "
             "| FMU / in-process |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for c in record["cases"]:
        if "skipped" in c:
            lines.append(f"| {c.get('code', 'this')} | {c['n_modes']} | {c['scenario']} | skipped: {c['skipped']} "
                         "| | | | | |")
            continue
        fmu = (f"{c['fmu_step_ms']:.2f} | {c['fmu_ratio']:.2f}" if c["fmu_step_ms"] is not None else "- | -")
        lines.append(f"| {c.get('code', 'this')} | {c['n_modes']} | {c.get('scenario', 'flap')} | {c['step_ms']:.2f} | "
                     f"{c['realtime_factor']:.1f} | {c['rhs_per_step']:.2f} | {c['solves_per_step']:.2f} | {fmu} |")
    return "\n".join(lines) + "\n"


def write_markdown(path: Path, table: str, block: str = "table") -> None:
    """Write ``table`` to ``path``: between the markers ``<!-- plant_step.py <block>: begin -->``
    and ``... end -->`` when the file has them (docs/performance.md), else the whole file."""
    BEGIN, END = f"<!-- plant_step.py {block}: begin -->", f"<!-- plant_step.py {block}: end -->"
    text = path.read_text() if path.exists() else ""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + BEGIN + "\n" + table + rest[rest.index(END):]
    else:
        text = table
    path.write_text(text)


def _compare(args) -> int:
    """Baseline checkout and current code, alternating fresh processes."""
    checkouts = {"baseline": Path(args.baseline).resolve() / "src",
                 "current": Path(__file__).resolve().parent.parent / "src"}
    runs = {name: [] for name in checkouts}
    for _ in range(args.rounds):
        for name, src in checkouts.items():
            env = dict(os.environ, PYTHONPATH=str(src))
            out = subprocess.run([sys.executable, __file__, "--json", "--no-fmu", "--scenarios", "flap", "--modes",
                                  *map(str, args.modes)],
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
    parser.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=list(SCENARIOS))
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    parser.add_argument("--markdown", help="also write the table as markdown to this file")
    parser.add_argument("--no-fmu", action="store_true", help="the in-process plant only")
    parser.add_argument("--baseline", help="another flexase checkout to compare with (see the notes)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of --baseline")
    parser.add_argument("--tabulate", nargs="+", metavar="JSON[=CODE]",
                        help="only merge the cases of these --json outputs (labelled CODE) into the table")
    parser.add_argument("--block", default="table", help="name of the marked block --markdown fills")
    args = parser.parse_args(argv)
    if args.tabulate:
        records = []
        for item in args.tabulate:  # FILE or FILE=CODE (a label for the code that ran, e.g. main)
            name, _, code = item.partition("=")
            record = json.loads(Path(name).read_text().strip().splitlines()[-1])
            records.append({**record, "cases": [{**c, "code": code or "this"} for c in record["cases"]]})
        merged = {**records[0], "cases": [c for r in records for c in r["cases"]],
                  "probes": [r["probe_s"] for r in records if "probe_s" in r]}
        table = markdown(merged)
        if args.markdown:
            write_markdown(Path(args.markdown), table, args.block)
        print(table, end="")
        return 0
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

    from machine_probe import probe_s

    before = probe_s()
    if args.no_fmu:
        cases = run(args.modes, None, args.scenarios)
    else:
        from flexase.fmi.build import build_plant_fmu

        with tempfile.TemporaryDirectory(prefix="flexase-bench-") as folder:
            fmu_path = build_plant_fmu(MODEL, folder)
            cases = run(args.modes, fmu_path, args.scenarios)
    threads = max((p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"), default=None)
    backend = "numba" if compiled() is not None else "numpy"
    record = {"cases": cases, "blas_threads": threads, "kernels": backend,
              "probe_s": {"before": before, "after": probe_s()}}
    if args.markdown:
        write_markdown(Path(args.markdown), markdown(record))
    if args.json:
        print(json.dumps(record))
        return 0
    print(f"flying wing at trim, {STEP_S:g} s steps, CPU time, BLAS threads {threads}, kernels {backend}")
    print(f"{'modes':>6} {'scenario':>17} {'step ms':>8} {'x real time':>11} {'rhs/step':>9} {'solves/step':>12} "
          f"{'trim s':>7} {'FMU step ms':>12} {'FMU/plant':>10}")
    for c in cases:
        if "skipped" in c:
            print(f"{c['n_modes']:6d} {c['scenario']:>17} skipped: {c['skipped']}")
            continue
        fmu = (f"{c['fmu_step_ms']:12.2f} {c['fmu_ratio']:10.2f}" if c["fmu_step_ms"] is not None
               else f"{'-':>12} {'-':>10}")
        trim_s = f"{c['trim_s']:7.2f}" if c["trim_s"] is not None else f"{'-':>7}"
        print(f"{c['n_modes']:6d} {c['scenario']:>17} {c['step_ms']:8.2f} {c['realtime_factor']:11.2f} "
              f"{c['rhs_per_step']:9.2f} {c['solves_per_step']:12.2f} {trim_s} {fmu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
