"""Right-hand side of eq. 34 on the flying wing: tensor path, nodal numpy path, nodal compiled path.

Builds the three systems for each mode count (6 rigid-body + the lowest symmetric
elastic modes, two gust shapes), evaluates them on the same random state with a
gust, flap and thrust acting, and prints their CPU times (one BLAS thread; the
three are timed in turn, round after round, so that their ratios are measured side
by side under the same load), the ratios, and the largest relative difference of
each nodal path from the tensor path.  The tensor path never runs the compiled
kernels (``flexase.dynamics.tensor_form``); without numba the compiled column is empty.

    python benchmarks/rhs.py [--modes 50 300] [--repeat 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from flexase.aero.gust import GustShape
from flexase.dynamics.system import AeroelasticSystem
from flexase.dynamics.tensor_form import TensorSystem
from flexase.model import load_model
from flexase.structure import build_structure
from flexase.threads import limit_blas_threads

MODEL = Path(__file__).resolve().parent.parent / "models" / "flying_wing.toml"


def cpu_times(functions: dict, repeat: int) -> dict:
    """Smallest CPU time [s] of ``repeat`` calls of each function, called in turn."""
    best = {name: np.inf for name in functions}
    for _ in range(repeat):
        for name, function in functions.items():
            start = time.process_time()
            function()
            best[name] = min(best[name], time.process_time() - start)
    return best


def run(mode_counts, repeat: int) -> list[dict]:
    """One record per mode count (times [s], ratios, differences, sizes)."""
    structure = build_structure(load_model(MODEL))
    shapes = [GustShape.one_minus_cos(), GustShape.uniform()]
    rng = np.random.default_rng(0)
    records = []
    for n in mode_counts:
        modes = structure.intrinsic(n, symmetric_only=True)
        systems = {"numpy": AeroelasticSystem(structure, modes, gust_shapes=shapes, compiled=False)}
        probe = AeroelasticSystem(structure, modes, gust_shapes=shapes)
        if probe.compiled:
            systems["compiled"] = probe
        start = time.process_time()
        tensor = TensorSystem(structure, modes, gust_shapes=shapes)
        build = time.process_time() - start
        lay = tensor.layout
        x = tensor.initial_state()
        x[lay.q1] += 0.1 * rng.normal(size=lay.n_modes)
        x[lay.q2] += rng.normal(size=lay.n_elastic)
        u = rng.normal(size=tensor.n_inputs) * 0.01
        w = rng.normal(size=len(shapes))
        reference = tensor.rhs(x, u, w)
        diffs = {name: float(np.abs(s.rhs(x, u, w) - reference).max() / np.abs(reference).max())
                 for name, s in systems.items()}
        times = cpu_times({"tensor": lambda t=tensor: t.rhs(x, u, w),
                           **{name: (lambda s=s: s.rhs(x, u, w)) for name, s in systems.items()}}, repeat)
        compiled = times.get("compiled")
        records.append({
            "n_modes": n, "n_states": lay.size,
            "tensor_seconds": times["tensor"], "nodal_numpy_seconds": times["numpy"],
            "nodal_compiled_seconds": compiled,
            "numpy_vs_tensor": times["tensor"] / times["numpy"],
            "compiled_vs_numpy": None if compiled is None else times["numpy"] / compiled,
            "numpy_max_rel_diff": diffs["numpy"], "compiled_max_rel_diff": diffs.get("compiled"),
            "tensor_build_seconds": build})
        del tensor, systems, probe
    return records


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, nargs="+", default=[50, 300])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", metavar="PATH", help="also write the records to this JSON file")
    args = parser.parse_args(argv)
    limit_blas_threads(1)
    records = run(args.modes, args.repeat)
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1) + "\n")

    def ms(value):
        return f"{'-':>10}" if value is None else f"{1e3 * value:10.3f}"

    def ratio(value):
        return f"{'-':>9}" if value is None else f"{value:9.1f}"

    print("CPU ms per right-hand side (one BLAS thread); ratios of the times (ten/numpy: tensor time over nodal "
          "numpy time); largest relative difference from the tensor path")
    print(f"{'modes':>5} {'states':>6} {'tensor':>10} {'numpy':>10} {'compiled':>10} {'ten/numpy':>9} "
          f"{'numpy/comp':>10} {'diff numpy':>10} {'diff comp':>10} {'build [s]':>9}")
    for r in records:
        comp = r["compiled_max_rel_diff"]
        print(f"{r['n_modes']:5d} {r['n_states']:6d} {ms(r['tensor_seconds'])} {ms(r['nodal_numpy_seconds'])} "
              f"{ms(r['nodal_compiled_seconds'])} {ratio(r['numpy_vs_tensor'])} {ratio(r['compiled_vs_numpy']):>10} "
              f"{r['numpy_max_rel_diff']:10.2e} {'-' if comp is None else format(comp, '.2e'):>10} "
              f"{r['tensor_build_seconds']:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
