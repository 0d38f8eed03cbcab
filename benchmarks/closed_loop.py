"""In-process closed loop through a DARPA gust: deformed-shape cache on vs off.

The right-hand side, the controller's measurements and the gust field of one
state all need the deformed shape (strain integration along the beam, eq.
5); :class:`flexase.dynamics.system.AeroelasticSystem` keeps the last few.
This runs the same closed-loop case with the cache off and on, in one run,
and prints both times, their ratio and the largest difference of the two
trajectories (the cache must not change a bit).

    python benchmarks/closed_loop.py [--modes 30] [--t-end 10] [--json]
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
    parser.add_argument("--t-end", type=float, default=10.0)
    parser.add_argument("--step", type=float, default=0.02)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from flexase.aero.gust import darpa_intensity
    from flexase.analyses.design import darpa_gust_loop, design_controller_file

    controller = Path(tempfile.mkdtemp(prefix="flexase-bench-")) / "controller.npz"
    design_controller_file(MODEL, controller, n_modes=args.modes)
    loop, _ = darpa_gust_loop(MODEL, controller, n_modes=args.modes)
    seconds, states = {}, {}
    for label, size in (("uncached", 0), ("cached", 4)):
        loop.system.shape_cache_size = size  # 0: no lookup, nothing kept
        start = time.perf_counter()
        sim = loop.simulate(args.t_end, args.step, gust=lambda t: [darpa_intensity(t, 1.0, 2.0)])
        seconds[label] = time.perf_counter() - start
        states[label] = sim.integration.x
    record = {"n_modes": args.modes, "t_end_s": args.t_end, "uncached_seconds": seconds["uncached"],
              "cached_seconds": seconds["cached"], "speedup": seconds["uncached"] / seconds["cached"],
              "max_abs_diff": float(np.abs(states["cached"] - states["uncached"]).max())}
    if args.json:
        print(json.dumps(record))
    else:
        print(f"{args.modes} modes, {args.t_end:g} s closed loop: uncached {record['uncached_seconds']:.2f} s, "
              f"cached {record['cached_seconds']:.2f} s, speedup {record['speedup']:.2f}x, "
              f"max |diff| {record['max_abs_diff']:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
