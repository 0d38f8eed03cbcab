"""Issue 20: a campaign under faults loses nothing and never hangs (the long fault test).

A 40-case campaign (``flexase campaign --scheduler``) on a ``dask scheduler`` and two
single-threaded workers on 127.0.0.1, while

* a worker process is SIGKILLed once the first rows are in, then every 20 s (its nanny
  starts a new one);
* the campaign's own process is SIGKILLed once, then resumed (its lock file, naming the
  dead process, is taken over);
* the scheduler is SIGKILLed once: the run stops with exit 75 and one line, its running
  cases unrecorded; the scheduler is started again on the same port and the campaign
  resumed.

At the end ``results.csv`` has exactly 40 rows, one per case id, each completed.  Marked
``faults`` (it runs in the normal suite; ``-m "not faults"`` leaves it out).
"""

import json
import os
import resource
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import campaign_rows, default_signals, wait_for_rows

REPO = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).parent / "dask"
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg",
       # the injected worker deaths are not the cases' fault: allow more than the default 1 retry
       "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "4", "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}

pytestmark = pytest.mark.faults


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """``dask scheduler`` on a fixed port and ``dask worker --nworkers 2`` on 127.0.0.1."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.scheduler = self.workers = None
        self.logs = []

    def _popen(self, name, args):
        log = open(self.folder / f"{name}-{len(self.logs)}.log", "w")
        self.logs.append(log)
        return subprocess.Popen([str(DASK), *args], env=ENV, stdout=log, stderr=subprocess.STDOUT,
                                preexec_fn=default_signals)

    def start_scheduler(self):
        port = self.address.rsplit(":", 1)[1]
        self.scheduler = self._popen("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", port,
                                                   "--no-dashboard"])

    def ensure_workers(self):
        if self.workers is None or self.workers.poll() is not None:
            self.workers = self._popen("worker", ["worker", self.address, "--nworkers", "2", "--nthreads", "1",
                                                  "--host", "127.0.0.1", "--no-dashboard"])

    def client(self, timeout="5s"):
        from distributed import Client

        return Client(self.address, timeout=timeout)

    def wait_ready(self, n=2, timeout=180):
        with self.client("60s") as c:
            c.wait_for_workers(n, timeout=timeout)

    def kill_a_worker(self) -> int | None:
        """SIGKILL one worker process (by its PID); None if the cluster did not answer."""
        try:
            with self.client() as c:
                pids = c.run(os.getpid, on_error="ignore")
        except Exception:  # noqa: BLE001 - the scheduler is down or restarting: skip this kill
            return None
        for pid in sorted(pids.values())[:1]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                return None
            return pid
        return None

    def stop(self):
        for process in (self.workers, self.scheduler):
            if process is not None and process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        for log in self.logs:
            log.close()


def _campaign(spec: Path, out: Path, address: str):
    return subprocess.Popen([sys.executable, "-m", "flexase.cli", "campaign", str(spec), "--scheduler", address,
                             "--out", str(out), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV, cwd=REPO, preexec_fn=default_signals)


def test_forty_cases_survive_worker_parent_and_scheduler_kills(models_dir, controller16, tmp_path):
    spec = tmp_path / "faults.toml"
    u_g = [round(0.1 * (i + 1), 1) for i in range(20)]
    spec.write_text(f"[campaign]\nmodel = '{models_dir / 'flying_wing.toml'}'\ncontroller = '{controller16}'\n"
                    "n_modes = 16\nstep_s = 0.05\nt_end_s = 6.0\n[grid]\n[[grid.gust]]\nkind = 'darpa'\n"
                    f"u_g_m_s = {u_g}\nt_g_s = [0.5, 1.0]\n")
    out = tmp_path / "out"
    cluster = Cluster(tmp_path)
    kills, stop = [], threading.Event()
    wall = time.monotonic()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_before = before.ru_utime + before.ru_stime

    def chaos():  # a worker SIGKILLed once the first rows are in, then every 20 s
        while not stop.wait(0.2):
            if (out / "results.csv").is_file() and len(campaign_rows(out / "results.csv")) >= 2:
                break
        while not stop.is_set():
            pid = cluster.kill_a_worker()
            if pid is not None:
                kills.append(pid)
            stop.wait(20.0)

    chaos_thread = threading.Thread(target=chaos, daemon=True)
    try:
        cluster.start_scheduler()
        cluster.ensure_workers()
        cluster.wait_ready()
        chaos_thread.start()

        first = _campaign(spec, out, cluster.address)  # the parent, SIGKILLed after 8 rows
        wait_for_rows(out / "results.csv", first, 8)
        first.send_signal(signal.SIGKILL)
        first.communicate(timeout=60)
        assert first.returncode == -signal.SIGKILL
        phases = [("parent killed", time.monotonic() - wall)]

        second = _campaign(spec, out, cluster.address)  # resumed; its scheduler SIGKILLed after 20 rows
        wait_for_rows(out / "results.csv", second, 20)
        cluster.scheduler.send_signal(signal.SIGKILL)
        cluster.scheduler.wait(timeout=60)
        stdout, stderr = second.communicate(timeout=180)
        assert second.returncode == 75, stderr[-3000:]
        assert "Traceback" not in stderr and stderr.strip().splitlines()[-1].startswith("flexase: error: ")
        lost = len(campaign_rows(out / "results.csv"))
        phases.append(("scheduler killed", time.monotonic() - wall))
        assert all(r["status"] == "completed" for r in campaign_rows(out / "results.csv"))  # no fault became a row

        cluster.start_scheduler()  # the same address
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the workers reconnect, or exited and are started again
            cluster.ensure_workers()
            try:
                cluster.wait_ready(timeout=10)
                break
            except Exception:  # noqa: BLE001 - not up yet
                time.sleep(1.0)
        phases.append(("scheduler back", time.monotonic() - wall))
        third = _campaign(spec, out, cluster.address)
        stdout, stderr = third.communicate(timeout=600)
        assert third.returncode == 0, stderr[-3000:]
        summary = json.loads(stdout.strip().splitlines()[-1])
    finally:
        stop.set()
        cluster.stop()
    rows = campaign_rows(out / "results.csv")
    ids = [r["case_id"] for r in rows]
    assert len(rows) == 40 and len(set(ids)) == 40, (len(rows), len(set(ids)))
    assert all(r["status"] == "completed" for r in rows), [r["message"] for r in rows if r["status"] != "completed"]
    assert sorted((float(r["u_g_m_s"]), float(r["t_g_s"])) for r in rows) == \
        sorted((u, t) for u in u_g for t in (0.5, 1.0))
    assert (summary["cases"], summary["completed"], summary["skipped"]) == (40, 40, lost)
    assert kills, "no worker was killed"
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"\nfault test: 40 cases, {len(kills)} worker kills, parent and scheduler killed once: "
          f"{time.monotonic() - wall:.0f} s wall ({', '.join(f'{k} at {t:.0f} s' for k, t in phases)}); CPU "
          f"{children.ru_utime + children.ru_stime - cpu_before:.0f} s in the processes it started and waited for")
