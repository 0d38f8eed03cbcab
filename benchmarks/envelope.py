"""The cost of the range-of-validity check (:mod:`flexase.dynamics.envelope`).

The envelope is evaluated after every accepted step (strip velocities with the gust, the
attitude, the induced rotation speed).  This runs the in-process closed loop through a
DARPA gust and the plant's doStep loop with the envelope off and on, alternating, and
prints the CPU times (best of ``--repeat``), their ratio and the largest difference of
the trajectories (the check must not change a bit of a run that stays inside).

    python benchmarks/envelope.py [--modes 30] [--t-end 5] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=30)
    parser.add_argument("--t-end", type=float, default=5.0)
    parser.add_argument("--step", type=float, default=0.02)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from flexase.aero.gust import darpa_intensity
    from flexase.analyses.design import darpa_gust_loop, design_controller_file
    from flexase.dynamics.envelope import DEFAULT_ENVELOPE
    from flexase.params import Gust
    from flexase.runtime.plant import AircraftPlant

    controller = Path(tempfile.mkdtemp(prefix="flexase-bench-")) / "controller.npz"
    design_controller_file(MODEL, controller, n_modes=args.modes)
    loop, _ = darpa_gust_loop(MODEL, controller, n_modes=args.modes)
    plant = AircraftPlant(MODEL, n_modes=args.modes, gust=Gust(u_g_m_s=2.0))
    plant.initialize(start_at_trim=True)
    start_state = plant.get_state()

    def closed_loop(envelope):
        sim = loop.simulate(args.t_end, args.step, gust=lambda t: [darpa_intensity(t, 1.0, 2.0)], envelope=envelope)
        return sim.integration.x

    def plant_run(envelope):
        plant.envelope = envelope
        plant.set_state(start_state)
        rows, t = [], 0.0
        while t < args.t_end - 1e-9 and plant.do_step(t, args.step):
            t += args.step
            rows.append(plant.x.copy())
        return np.array(rows)

    record = {"n_modes": args.modes, "t_end_s": args.t_end}
    for name, run in (("closed_loop", closed_loop), ("plant", plant_run)):
        best, states = {}, {}
        for _ in range(args.repeat):
            for label, envelope in (("off", None), ("on", DEFAULT_ENVELOPE)):
                start = time.process_time()
                states[label] = run(envelope)
                best[label] = min(best.get(label, np.inf), time.process_time() - start)
        record[name] = {"off_cpu_s": best["off"], "on_cpu_s": best["on"], "ratio": best["on"] / best["off"],
                        "max_abs_diff": float(np.abs(states["on"] - states["off"]).max())}
    if args.json:
        print(json.dumps(record))
    else:
        for name in ("closed_loop", "plant"):
            r = record[name]
            print(f"{name}: {args.modes} modes, {args.t_end:g} s: envelope off {r['off_cpu_s']:.2f} s, on "
                  f"{r['on_cpu_s']:.2f} s CPU (ratio {r['ratio']:.3f}), max |diff| {r['max_abs_diff']:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
