"""Run the benchmarks the docs' performance page shows and keep their JSON here.

    python docs/data/update_benchmarks.py [NAME ...]

Each benchmark's JSON output goes to ``docs/data/benchmarks/<NAME>.json`` with the
command that made it and the date; ``docs/performance-data.rst`` renders them
(one BLAS thread, CPU or wall time as each benchmark states).
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

BENCHMARKS = {
    "rhs": ["benchmarks/rhs.py", "--modes", "50", "150", "--repeat", "3", "--json", "{tmp}"],
    "plant_step": ["benchmarks/plant_step.py", "--modes", "30", "150", "--json", "--no-fmu"],
    "closed_loop": ["benchmarks/closed_loop.py", "--modes", "30", "--t-end", "10", "--json"],
}
"""Name -> command (``{tmp}``: a file the benchmark writes its JSON to)."""


def run(name: str) -> Path:
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder) / "out.json"
        command = [part.replace("{tmp}", str(tmp)) for part in BENCHMARKS[name]]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        done = subprocess.run([sys.executable, *command], cwd=REPO, env=env, capture_output=True, text=True,
                              check=True)
        output = json.loads(tmp.read_text()) if "{tmp}" in BENCHMARKS[name] else \
            json.loads(done.stdout.strip().splitlines()[-1])
    shown = " ".join(part.replace("{tmp}", "OUT.json") for part in BENCHMARKS[name])
    path = HERE / "benchmarks" / f"{name}.json"
    path.write_text(json.dumps({"benchmark": name, "command": f"python {shown}",
                                "date": datetime.date.today().isoformat(), "output": output}, indent=1) + "\n")
    return path


if __name__ == "__main__":
    for name in sys.argv[1:] or BENCHMARKS:
        print(run(name))
