"""Co-simulation of the two FMUs vs the same closed loop in one process.

Builds the plant and controller FMUs of the flying wing (the controller
designed by the build), co-simulates them with fmpy through a DARPA gust at
several communication steps, and compares each run with the in-process
closed loop (:class:`flexase.synthesis.closed_loop.ClosedLoop`, same modes, same
controller, fine time step).  The co-simulation holds inputs over a step
(zero-order hold, Gauss-Seidel), so the difference should fall like h.

    python benchmarks/cosim_convergence.py [--modes 16] [--t-end 4] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=16)
    parser.add_argument("--t-end", type=float, default=4.0)
    parser.add_argument("--steps", type=float, nargs="+", default=[0.04, 0.02, 0.01])
    parser.add_argument("--u-g-m-s", type=float, default=0.5)
    parser.add_argument("--t-g-s", type=float, default=1.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from flexase.aero.gust import GustShape, darpa_intensity
    from flexase.synthesis.closed_loop import ClosedLoop
    from flexase.fmi.cosim import cosimulate
    from flexase.dynamics.system import AeroelasticSystem
    from flexase.fmi.build import build_all
    from flexase.fmi.controller_file import load_controller
    from flexase.analyses.design import design_controller_file
    from flexase.model import load_model
    from flexase.structure import build_structure
    from flexase.solvers.trim import trim

    model_path = REPO / "models" / "flying_wing.toml"
    work = Path(tempfile.mkdtemp(prefix="flexase-cosim-"))
    controller_file = work / "controller.npz"
    design_controller_file(model_path, controller_file, n_modes=args.modes)
    report = build_all(model_path, controller_file, work)

    structure = build_structure(load_model(model_path))
    system = AeroelasticSystem(structure, structure.intrinsic(args.modes, symmetric_only=True),
                               gust_shapes=[GustShape.cosine()])
    trimmed = trim(system)
    controller = load_controller(controller_file)
    start = time.perf_counter()
    reference = ClosedLoop(system, trimmed.state, trimmed.inputs, controller).simulate(
        args.t_end, 0.0025, gust=lambda t: [darpa_intensity(t, args.t_g_s, args.u_g_m_s)])
    t_ref = time.perf_counter() - start
    names = reference.output_names

    records = []
    for h in args.steps:
        start = time.perf_counter()
        result = cosimulate(report.plant_fmu, report.controller_fmu, step=h, t_end=args.t_end,
                            gust={"n_modes": args.modes, "max_step_s": 0.0025, "gust_shape": 1,
                                  "u_g_m_s": args.u_g_m_s, "t_g_s": args.t_g_s})
        elapsed = time.perf_counter() - start
        t = result.time
        errors = []
        for k, name in enumerate(names):
            ref = np.interp(t, reference.t, reference.outputs[:, k])
            scale = np.abs(reference.outputs[:, k] - reference.outputs[0, k]).max()
            errors.append(float(np.abs(result[name] - ref).max() / scale))
        records.append({"step_s": h, "max_rel_error": max(errors), "errors": dict(zip(names, errors)),
                        "cosim_seconds": elapsed, "status": result.status})
    for prev, rec in zip(records[:-1], records[1:]):
        rec["ratio"] = prev["max_rel_error"] / rec["max_rel_error"]
        rec["order"] = float(np.log(rec["ratio"]) / np.log(prev["step_s"] / rec["step_s"]))
    if args.json:
        print(json.dumps({"reference_seconds": t_ref, "records": records}))
        return 0
    print(f"in-process closed loop ({args.modes} modes, dt = 0.0025 s): {t_ref:.1f} s")
    print(f"{'step [s]':>9} {'max rel error':>14} {'ratio':>7} {'order':>6} {'cosim [s]':>10}  status")
    for r in records:
        print(f"{r['step_s']:9.4f} {r['max_rel_error']:14.3e} {r.get('ratio', float('nan')):7.2f} "
              f"{r.get('order', float('nan')):6.2f} {r['cosim_seconds']:10.1f}  {r['status']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
