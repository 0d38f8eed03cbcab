"""Plant FMU start-up cost, cold and warm: CPU seconds from ``fmi2Instantiate`` to the end
of the first ``fmi2DoStep``, through fmpy and through the C host of the tests.

Builds the plant FMU of the flying wing (with its shipped generic kernels) and the
controller once into a temporary folder, then runs each case in a fresh process
(no LD_PRELOAD, no PYTHONPATH):

* ``cold``: ``XDG_CACHE_HOME`` an empty folder (a first use on a machine);
* ``warm``: the same folder again;
* ``unwritable``: ``XDG_CACHE_HOME`` a folder that cannot be made (under a file), two instances
  one after the other in one process (the second must not compile again);
* ``no_shipped``: ``XDG_CACHE_HOME`` empty and an FMU built without shipped kernels
  (what a first use cost before: numba compiles);
* ``numpy``: ``FLEXASE_NUMBA=0``;
* ``numba_host_cold`` / ``numba_host_warm``: an fmpy host that imported numba before the
  FMU (its numba keeps native code: the shipped generic kernels do not apply), an empty
  ``XDG_CACHE_HOME`` and then the same again -- what every Python host would pay if the
  FMU switched numba to generic code in C hosts only.

fmpy: CPU of the process between the calls (``time.process_time``); the plant's default
basis unless ``--modes``.  C host: CPU of the whole ``fmi_host`` run (both FMUs loaded,
one 0.01 s closed-loop step, freed; ``getrusage`` of the child), an upper bound of the
same interval.

    python benchmarks/fmu_instantiation.py [--modes N] [--no-c-host] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import textwrap
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MODEL = REPO / "models" / "flying_wing.toml"
C_HOST = REPO / "tests" / "c_host" / "fmi_host.c"

CASE = textwrap.dedent("""
    import json, statistics, sys, time
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu_path, n_modes, instances = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    if sys.argv[4] == "1":
        import numba  # noqa: F401  (a host with numba of its own, set up before the FMU)
    md = read_model_description(fmu_path)
    var = {v.name: v.valueReference for v in md.modelVariables}
    out = []
    for i in range(instances):
        folder = extract(fmu_path)
        t0 = time.process_time()
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"plant{i}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        if n_modes > 0:
            fmu.setInteger([var["n_modes"]], [n_modes])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t1 = time.process_time()
        fmu.doStep(0.0, 0.01)
        t2 = time.process_time()
        steps = []
        for k in range(1, 21):
            s = time.process_time()
            fmu.doStep(0.01 * k, 0.01)
            steps.append(time.process_time() - s)
        fmu.terminate()
        fmu.freeInstance()
        out.append({"init_cpu_s": t1 - t0, "first_step_cpu_s": t2 - t1, "to_first_step_cpu_s": t2 - t0,
                    "step_ms": 1e3 * statistics.median(steps)})
    print(json.dumps(out))
""")


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "FLEXASE_NUMBA_CACHE")
           and not k.startswith("NUMBA_")}
    env.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    env.update(extra)
    return env


def _fmpy_case(fmu: Path, n_modes: int, env: dict, instances: int = 1, host_numba: bool = False) -> list[dict]:
    run = subprocess.run([sys.executable, "-c", CASE, str(fmu), str(n_modes), str(instances), str(int(host_numba))],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])


def _c_host_case(exe: Path, plant: Path, controller: Path, env: dict) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run = subprocess.run([str(exe), "--step", "0.01", "--t-end", "0.01", str(plant), str(controller)],
                         env=env, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise RuntimeError(run.stdout[-2000:] + run.stderr[-2000:])
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"run_cpu_s": cpu, "compute_path": next((ln for ln in run.stdout.splitlines() if "compute path" in ln), "")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=0, help="total modes of the plant (0: its default)")
    parser.add_argument("--no-c-host", action="store_true", help="fmpy only")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = parser.parse_args(argv)

    from flexase.fmi.build import build_controller_fmu, build_plant_fmu
    from flexase.fmi.controller_file import save_controller

    import numpy as np

    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="flexase-bench-") as tmp:
        tmp = Path(tmp)
        fmu = build_plant_fmu(MODEL, tmp / "shipped")
        bare = build_plant_fmu(MODEL, tmp / "bare", ship_kernels=False)
        caches = {name: tmp / f"xdg-{name}" for name in ("cold", "no_shipped", "numba_host")}
        for folder in caches.values():
            folder.mkdir()
        (tmp / "a-file").write_text("not a folder")  # no folder can be made under it, not even by root
        caches["unwritable"] = tmp / "a-file" / "cache"
        cases = {"cold": (fmu, {"XDG_CACHE_HOME": str(caches["cold"])}, 1),
                 "warm": (fmu, {"XDG_CACHE_HOME": str(caches["cold"])}, 1),
                 "unwritable": (fmu, {"XDG_CACHE_HOME": str(caches["unwritable"])}, 2),
                 "no_shipped": (bare, {"XDG_CACHE_HOME": str(caches["no_shipped"])}, 1),
                 "numpy": (fmu, {"FLEXASE_NUMBA": "0"}, 1),
                 "numba_host_cold": (fmu, {"XDG_CACHE_HOME": str(caches["numba_host"])}, 1),
                 "numba_host_warm": (fmu, {"XDG_CACHE_HOME": str(caches["numba_host"])}, 1)}
        for name, (path, extra, instances) in cases.items():
            results[name] = {"fmpy": _fmpy_case(path, args.modes, _env(**extra), instances,
                                                host_numba=name.startswith("numba_host"))}
        compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
        if not args.no_c_host and compiler:
            exe = tmp / "fmi_host"
            subprocess.run([compiler, "-std=c11", "-O1", "-o", str(exe), str(C_HOST), "-ldl"], check=True)
            npz = save_controller(tmp / "ctrl.npz", A=-np.eye(1), B=np.zeros((1, 1)), C=np.zeros((1, 1)),
                                  D=np.zeros((1, 1)), u0=np.zeros(1), y0=np.zeros(1), input_names=["v3_mid"],
                                  input_units=["m/s"], output_names=["flap_symmetric_deg"], output_units=["deg"])
            ctrl = build_controller_fmu(npz, tmp / "ctrl")
            unpacked = {}
            for label, path in (("plant", fmu), ("controller", ctrl)):
                unpacked[label] = tmp / f"unpacked-{label}"
                with zipfile.ZipFile(path) as zf:
                    zf.extractall(unpacked[label])
            c_cold = tmp / "xdg-c-cold"
            c_cold.mkdir()
            for name, extra in (("cold", {"XDG_CACHE_HOME": str(c_cold)}), ("warm", {"XDG_CACHE_HOME": str(c_cold)}),
                                ("numpy", {"FLEXASE_NUMBA": "0"})):
                results[name]["c_host"] = _c_host_case(exe, unpacked["plant"], unpacked["controller"], _env(**extra))
    summary = {"n_modes": args.modes or "default", "cases": results}
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"plant FMU, {summary['n_modes']} modes; CPU s from fmi2Instantiate to the end of the first doStep")
    print(f"{'case':>11} {'fmpy init':>10} {'1st step':>9} {'total':>7} {'step ms':>8} {'C host run':>11}")
    for name, r in results.items():
        for k, f in enumerate(r["fmpy"]):
            c = r.get("c_host", {}).get("run_cpu_s") if k == 0 else None
            label = name if k == 0 else f"{name} #{k + 1}"
            print(f"{label:>11} {f['init_cpu_s']:10.2f} {f['first_step_cpu_s']:9.3f} {f['to_first_step_cpu_s']:7.2f} "
                  f"{f['step_ms']:8.2f} {'' if c is None else f'{c:11.2f}'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
