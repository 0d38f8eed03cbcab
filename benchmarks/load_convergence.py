"""How the trim loads converge with the modal basis: the flying wing at its default payload.

The loads are recovered from the modal forces (``x2 = Phi2 q2``), so they converge more
slowly than the deflections (docs/loads.md, "Load stations").  This trims the plant on each
basis and prints every load measurement of the model at the trim, and each one's ratio to
the largest basis's value.

    python benchmarks/load_convergence.py [--modes 30 60 150 300] [--json]

JSON: ``{"model", "cases": [{"n_modes", "loads": {name: value [N, N m]},
"ratio_to_largest": {name: ratio}}, ...]}``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, nargs="+", default=[30, 60, 150, 300],
                        help="total modes (6 rigid-body + symmetric elastic) per case")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = parser.parse_args(argv)

    from flexase.analyses.loads.stations import LOAD_QUANTITIES
    from flexase.model import load_model
    from flexase.runtime.plant import AircraftPlant

    names = [m.name for m in load_model(MODEL).measurements if m.quantity in LOAD_QUANTITIES]
    cases = []
    for n in args.modes:
        plant = AircraftPlant(MODEL, n_modes=n)
        plant.initialize(start_at_trim=True)
        outputs = plant.outputs()
        cases.append({"n_modes": n, "loads": {k: float(outputs[k]) for k in names}})
    largest = max(cases, key=lambda c: c["n_modes"])["loads"]
    for c in cases:
        c["ratio_to_largest"] = {k: (v / largest[k] if largest[k] else None) for k, v in c["loads"].items()}
    if args.json:
        print(json.dumps({"model": MODEL.name, "cases": cases}))
        return 0
    print(f"{MODEL.name} at trim, default payload: load measurements against the basis")
    print(f"{'modes':>6} " + " ".join(f"{k:>22}" for k in names))
    for c in cases:
        print(f"{c['n_modes']:6d} " + " ".join(f"{c['loads'][k]:12.1f} ({c['ratio_to_largest'][k] or 0:6.4f})"
                                              for k in names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
