"""Shared fixtures: the shipped models, built once per test session."""

import os
import signal

# Dense eigen-solutions of a few hundred dofs run 5-7x slower with OpenBLAS's
# threads than without on this 2-core class of machine (measured); must be
# set before numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from flexase.model import load_model  # noqa: E402
from flexase.structure import build_structure  # noqa: E402

MODELS = Path(__file__).resolve().parent.parent / "models"

# A background job or a CI runner may start the suite with SIGINT ignored, and an ignored
# signal stays ignored in every child: the Ctrl-C tests (in-process, and of child processes)
# would test nothing.  Restore Python's default handling here, for this process, and give
# each child that a test signals a default disposition (:func:`default_signals`).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def default_signals() -> None:
    """``preexec_fn`` of a child a test signals: SIGINT and SIGTERM at their defaults."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def campaign_rows(path: Path) -> list:
    """The whole rows of a campaign's ``results.csv`` (none if absent; a row cut short by
    a killed writer has no status and is left out; read only: a campaign may be appending)."""
    import csv

    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return [r for r in csv.DictReader(fh) if r.get("status") in ("completed", "diverged", "error")]


def wait_for_rows(path: Path, run, n: int, timeout: float = 300.0) -> None:
    """Wait until ``path`` (a ``results.csv``) holds ``n`` whole rows while the process
    ``run`` (a ``Popen``) runs; fails with its stderr if it exits first, or after ``timeout`` [s]."""
    import time

    deadline = time.monotonic() + timeout
    while len(campaign_rows(path)) < n:
        assert run.poll() is None, run.communicate()[1][-3000:]
        assert time.monotonic() < deadline, f"fewer than {n} rows in {timeout:g} s"
        time.sleep(0.1)


def trivial_controller(path: Path) -> Path:
    """A first-order controller file for the flying wing's FMUs that barely acts: reads
    ``v3_mid`` and ``Psi1_mid``, drives ``flap_symmetric_deg`` and ``thrust_symmetric_N``."""
    import numpy as np

    from flexase.fmi.controller_file import save_controller

    return save_controller(
        path, A=-np.eye(1), B=np.ones((1, 2)), C=np.ones((2, 1)) * 1e-3, D=np.zeros((2, 2)), u0=[0.5, 40.0],
        y0=[-0.9, 0.0], input_names=["v3_mid", "Psi1_mid"], input_units=["m/s", "rad"],
        output_names=["flap_symmetric_deg", "thrust_symmetric_N"], output_units=["deg", "N"])


def dask_cluster(folder: Path, env: dict):
    """Start ``dask scheduler`` and ``dask worker`` (2 single-threaded worker processes
    under their nannies) on 127.0.0.1 with the environment ``env``, logs in ``folder``;
    a generator for a fixture: yields the scheduler's address, stops both after."""
    import json
    import subprocess
    import sys
    import time

    dask = Path(sys.executable).parent / "dask"
    address_file = folder / "scheduler.json"
    logs = [open(folder / f"{name}.log", "w") for name in ("scheduler", "worker")]
    started = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                 "--scheduler-file", str(address_file)], env=env, stdout=logs[0],
                                stderr=subprocess.STDOUT)]
    try:
        deadline, address = time.monotonic() + 120, None
        while address is None and time.monotonic() < deadline:
            time.sleep(0.2)
            try:
                address = json.loads(address_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                continue  # not written yet
        started.append(subprocess.Popen([str(dask), "worker", address, "--nworkers", "2", "--nthreads", "1",
                                         "--host", "127.0.0.1", "--no-dashboard"], env=env, stdout=logs[1],
                                        stderr=subprocess.STDOUT))
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=180)
        yield address
    finally:
        for process in reversed(started):
            process.terminate()
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        for log in logs:
            log.close()


@pytest.fixture(scope="session")
def models_dir() -> Path:
    return MODELS


@pytest.fixture(scope="session")
def goland():
    return build_structure(load_model(MODELS / "goland.toml"))


@pytest.fixture(scope="session")
def flying_wing():
    return build_structure(load_model(MODELS / "flying_wing.toml"))


@pytest.fixture(scope="session")
def elastica():
    return build_structure(load_model(MODELS / "elastica.toml"))


@pytest.fixture(scope="session")
def controller16(tmp_path_factory):
    """The H-infinity controller file of the flying wing on a 16-mode basis (6 rigid-body +
    10 symmetric elastic modes): the closed-loop gust tests' controller."""
    from flexase.analyses.design import design_controller_file

    path = tmp_path_factory.mktemp("controller16") / "controller.npz"
    design_controller_file(MODELS / "flying_wing.toml", path, n_modes=16)
    return path
