"""Turbulence loads: nonlinear time-domain r.m.s. against the linear PSD answer.

The flying wing at full payload, closed loop (the H-infinity controller of its design
file, designed first), in vertical von Karman turbulence (L = 100 m) of each intensity
sigma: ``seeds`` records of ``duration`` s each through the nonlinear closed loop, the
r.m.s. deviation of every monitored load from the trim over t >= 5 s (after a 2 s
fade-in), pooled over the seeds, with its statistical error from the spread of the
seeds (:func:`flexase.analyses.loads.process.turbulence_statistics`), against
``sigma * A-bar`` of the linearised closed loop (:mod:`flexase.analyses.loads.spectral`).
One JSON record per sigma with ``--json``.

    python benchmarks/loads_linear.py [--modes 16] [--sigma 0.05 1 2] [--seeds 8]
        [--duration 120] [--step 0.05] [--workers 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"
STATIONS = [{"name": "root", "beam": "wing", "index": 60, "quantities": ["f3", "M1", "M2", "M3"]},
            {"name": "y12", "beam": "wing", "index": 80, "quantities": ["f3", "M1", "M2", "M3"]},
            {"name": "y27", "beam": "wing", "index": 105, "quantities": ["f3", "M1", "M2", "M3"]}]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=16)
    parser.add_argument("--sigma", type=float, nargs="+", default=[0.05, 1.0, 2.0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--step", type=float, default=0.05)
    parser.add_argument("--scale-length", type=float, default=100.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--controller", default=None, help="controller file (default: designed now)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from flexase.aero.turbulence import VonKarmanTurbulence
    from flexase.analyses.design import design_controller_file
    from flexase.analyses.loads.process import turbulence_statistics
    from flexase.analyses.loads.runner import build_plant, run_cases
    from flexase.analyses.loads.spectral import spectral_loads

    controller = args.controller
    if controller is None:
        controller = Path(tempfile.mkdtemp(prefix="flexase-bench-")) / "controller.npz"
        design_controller_file(MODEL, controller, n_modes=args.modes)
    plant = build_plant(MODEL, controller=controller, n_modes=args.modes, extra_stations=STATIONS)
    spectral = spectral_loads(plant, args.scale_length)
    names = plant.operator.names
    for sigma in args.sigma:
        jobs = [(f"seed{s}", VonKarmanTurbulence(sigma, args.scale_length, plant.airspeed_m_s, seed=s,
                                                 duration_s=args.duration, sample_interval_s=0.01,
                                                 fade_in_s=2.0).intensity, args.duration)
                for s in range(args.seeds)]
        wall, cpu = time.perf_counter(), time.process_time()
        runs = run_cases(plant, jobs, args.step, workers=args.workers)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        done = [r for r in runs if r.completed]
        rms, rel = turbulence_statistics(done, plant.trim_loads, 5.0) if done else ([float("nan")] * len(names),) * 2
        loads = {n: {"rms_nonlinear": float(rms[i]), "rms_linear": float(sigma * spectral.a_bar[i]),
                     "ratio": float(rms[i] / (sigma * spectral.a_bar[i])), "standard_error": float(rel[i])}
                 for i, n in enumerate(names) if spectral.a_bar[i] > 1e-3 * spectral.a_bar.max()}
        record = {"n_modes": plant.n_modes, "sigma_m_s": sigma, "scale_length_m": args.scale_length,
                  "seeds": args.seeds, "duration_s": args.duration, "step_s": args.step,
                  "completed": len(done), "wall_s": wall, "cpu_s": cpu,
                  "stopped": [f"{r.label}: {r.status}" for r in runs if not r.completed], "loads": loads}
        if args.json:
            print(json.dumps(record), flush=True)
        else:
            for line in record["stopped"]:
                print(f"    {line}")
            root = loads["root_M2"]
            print(f"{plant.n_modes} modes, sigma {sigma:g} m/s, {len(done)}/{args.seeds} x {args.duration:g} s: "
                  f"root M2 rms {root['rms_nonlinear']:.4g} N m (+-{100 * root['standard_error']:.1f}%), "
                  f"linear {root['rms_linear']:.4g}, ratio {root['ratio']:.3f}  ({wall:.0f} s wall)", flush=True)
            for n, v in loads.items():
                print(f"    {n:10s} ratio {v['ratio']:.3f} +- {v['standard_error']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
