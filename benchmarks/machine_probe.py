"""How fast this machine runs right now: a fixed numpy workload timed in CPU seconds.

The benchmarks record it before and after their runs (``probe_s`` in their JSON), so a
reader can tell a quiet machine from a loaded one: the ratios measured side by side are
the figures to read, and the probe says how far the absolute ones are from a quiet
machine's, roughly: on the project's 2-core machine it read 0.42-0.43 s when a 300-mode
flap step took 0.84-0.89 ms, and up to 0.73 s under other load (CPU time grows with the
load because the cores' caches and memory are shared), but it is a small compute-bound
workload and follows the memory-bound steps' slowdown only loosely.

    python benchmarks/machine_probe.py      # prints the probe [s]
"""

from __future__ import annotations

import time

REPEATS = 3
ITERATIONS = 200
SIZE = 300


def probe_s() -> float:
    """Best of ``REPEATS`` CPU times [s] of ``ITERATIONS`` products of a fixed (SIZE, SIZE)
    matrix with itself and solves with it, on one BLAS thread."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    a = np.random.default_rng(0).standard_normal((SIZE, SIZE))
    shifted = a + SIZE * np.eye(SIZE)
    best = float("inf")
    with threadpool_limits(1, user_api="blas"):
        for _ in range(REPEATS):
            start = time.process_time()
            for _ in range(ITERATIONS):
                b = a @ a
                np.linalg.solve(shifted, b[:, 0])
            best = min(best, time.process_time() - start)
    return best


def words(probes) -> str:
    """``(label, {"before": s, "after": s})`` pairs as the sentence the benchmarks' tables end
    their heading with ("" without any); a label may be empty."""
    runs = "; ".join(f"{label + ': ' if label else ''}{p['before']:.2f} / {p['after']:.2f} s" for label, p in probes)
    return f"Machine probe before / after (`benchmarks/machine_probe.py`): {runs}." if runs else ""


if __name__ == "__main__":
    print(f"{probe_s():.3f}")
