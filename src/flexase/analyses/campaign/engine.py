"""Running a campaign on a Dask cluster (``dask.distributed``).

:func:`run_campaign` starts a :class:`distributed.LocalCluster` (one single-threaded worker
process per core asked for, BLAS pinned to one thread) or connects to an existing
scheduler, and submits one task per case not yet recorded in ``DIR/results.csv``.  This
process only reads the spec, the model and the controller file and writes results: the
workers design the controller (``controller = "design"``), build the FMUs (``fmu``
route), and build, trim and keep each plant (:mod:`flexase.analyses.campaign.case`).

Rows are appended to ``results.csv`` as cases finish, so an interrupted campaign
(SIGINT) keeps every finished case and a rerun into the same folder runs only the cases
not recorded yet (``skipped`` counts the others).  A case whose worker process dies is
rescheduled by Dask on another worker; if that worker dies too (the scheduler's
``distributed.scheduler.allowed-failures``, set to 1 on the clusters started here) the case
is recorded as ``error`` with the reason and the campaign goes on.

Files in ``DIR``: ``results.csv``; ``controller.npz`` and ``controller.json`` (what it was
designed from) when designed; ``fmu/`` (the FMUs and ``fmu/source.json``) when built;
``loads_envelope.png`` and ``gust_map.png``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import uuid
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from flexase.analyses.campaign.case import plant_key, run_case
from flexase.analyses.campaign.case_data import CaseResult, CaseSettings
from flexase.analyses.campaign.preparation import build_fmus, design_controller
from flexase.analyses.campaign.results import ResultsFile
from flexase.analyses.campaign.spec import CampaignSpec, case_id
from flexase.analyses.campaign.worker import FileRef, digest
from flexase.analyses.report import Report, detail
from flexase.errors import InputError
from flexase.io import plots as figures
from flexase.model import values

__all__ = ["CAMPAIGN_FILES", "CampaignReport", "campaign_identity", "run_campaign", "start_client"]

CAMPAIGN_FILES = ("results.csv", "loads_envelope.png", "gust_map.png")
ALLOWED_FAILURES = 1
"""Worker deaths a case survives on the clusters started here (then it is an error)."""
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


@dataclass
class CampaignReport(Report):
    """A campaign's summary (:func:`run_campaign`).

    Attributes
    ----------
    cases : int
        Cases of the spec's grid.
    completed, diverged, errors : int
        Recorded cases by status (this run's and earlier runs').
    skipped : int
        Cases found recorded at the start, not run again.
    files : list of str
        Written into the campaign folder.
    rows : list of dict
        One row per recorded case, in grid order (not a JSON key).
    out : Path
    """

    cases: int
    completed: int
    diverged: int
    errors: int
    skipped: int
    files: list
    rows: list = detail()
    out: Path = detail()


def campaign_identity(spec: CampaignSpec, model_file: bytes, controller_file: bytes | None) -> dict:
    """What, besides its parameters, a case's result depends on (goes into its ``case_id``)."""
    identity = {"model": digest(model_file), "route": spec.route, "n_modes": spec.n_modes, "step_s": spec.step_s,
                "t_end_s": spec.t_end_s, "attitude_limit_deg": spec.attitude_limit_deg,
                "settle_fraction": spec.settle_fraction, "bending_moment": spec.bending_moment,
                "options": spec.options,
                "controller": digest(controller_file) if controller_file is not None else {"design": _design(spec)}}
    if spec.plant_fmu is not None:
        identity["fmus"] = [digest(spec.plant_fmu.read_bytes()), digest(spec.controller_fmu.read_bytes())]
    return identity


@contextlib.contextmanager
def start_client(workers: int | None = None, scheduler: str | None = None):
    """A ``distributed.Client``: of the scheduler at ``scheduler`` (``tcp://host:port``), or of
    a new LocalCluster of ``workers`` single-threaded worker processes (default: one per
    core), closed on exit.

    Raises
    ------
    InputError
        The scheduler cannot be reached, or ``workers`` < 1.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    values.argument(workers, "workers", values.integer, optional=True)
    n = workers if workers is not None else len(os.sched_getaffinity(0))
    if n < 1:
        raise InputError(f"workers = {n}: need at least one")
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                          "distributed.scheduler.worker-saturation": 1.0,
                          "distributed.nanny.pre-spawn-environ": WORKER_ENV}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL, env=WORKER_ENV)
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def _design(spec: CampaignSpec) -> dict:
    """The design options of ``controller = "design"``, the design file by its content."""
    return {**spec.design, "spec": digest(spec.design_spec.read_bytes())}


def _designed_controller(spec: CampaignSpec, client, out: Path, model_file: bytes) -> bytes:
    """The designed controller: ``out/controller.npz`` if it was designed from the same
    model and options, else designed now by a worker and written there."""
    path, source = out / "controller.npz", out / "controller.json"
    wanted = {"model": digest(model_file), "n_modes": spec.n_modes, **_design(spec)}
    if path.is_file() and source.is_file():
        with contextlib.suppress(ValueError):
            if json.loads(source.read_text()) == wanted:
                return path.read_bytes()
    data = client.submit(design_controller, model_file, spec.model_path.name, spec.design_spec.read_bytes(),
                         spec.design_spec.name, n_modes=spec.n_modes, pure=False,
                         key=f"design-{uuid.uuid4().hex[:8]}", **spec.design).result()
    path.write_bytes(data)
    source.write_text(json.dumps(wanted) + "\n")
    return data


def _fmus(spec: CampaignSpec, client, out: Path, model_file: bytes, controller_file: bytes) -> tuple:
    """The FMUs of the fmu route: the spec's, ``out/fmu/`` if built from the same files, or
    built now by a worker and written there."""
    # fmi.build (about 60 ms of imports, on every command if at module level) only when FMUs are used
    from flexase.fmi.build import CONTROLLER_FMU_NAME, PLANT_FMU_NAME

    if spec.plant_fmu is not None:
        return spec.plant_fmu.read_bytes(), spec.controller_fmu.read_bytes()
    folder = out / "fmu"
    plant, controller, source = folder / PLANT_FMU_NAME, folder / CONTROLLER_FMU_NAME, folder / "source.json"
    wanted = {"model": digest(model_file), "controller": digest(controller_file)}
    if plant.is_file() and controller.is_file() and source.is_file():
        with contextlib.suppress(ValueError):
            if json.loads(source.read_text()) == wanted:
                return plant.read_bytes(), controller.read_bytes()
    data = client.submit(build_fmus, model_file, spec.model_path.name, controller_file, pure=False,
                         key=f"build-fmus-{uuid.uuid4().hex[:8]}").result()
    folder.mkdir(parents=True, exist_ok=True)
    plant.write_bytes(data[0])
    controller.write_bytes(data[1])
    source.write_text(json.dumps(wanted) + "\n")
    return data


def _failure(exc: BaseException) -> CaseResult:
    """The error result of a task that did not return (its worker died, or Dask failed)."""
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        reason = (f"its worker process died while running it, on every retry ({exc.args[0] if exc.args else ''}"
                  f"; last worker {exc.last_worker.address if getattr(exc, 'last_worker', None) else '?'})")
    else:
        reason = f"{type(exc).__name__}: {exc}"
    return CaseResult(status="error", outcome="", message=f"task failed: {reason}")


def run_campaign(spec: CampaignSpec, out, *, workers: int | None = None, scheduler: str | None = None,
                 client=None, on_case: Callable[[dict, bool], None] | None = None, retry_errors: bool = False,
                 plots: bool = True) -> CampaignReport:
    """Run every case of ``spec`` not yet recorded in ``out/results.csv``.

    Parameters
    ----------
    spec : CampaignSpec
    out : folder
        The campaign folder (created).
    workers : int, optional
        Worker processes of the LocalCluster started here (default: one per core).
    scheduler : str, optional
        Address of an existing scheduler to run on instead (``tcp://host:port``).
    client : distributed.Client, optional
        An existing client to run on instead (the caller keeps it).
    on_case : callable, optional
        ``on_case(row, skipped)`` for every case of the grid: first the recorded ones
        (``skipped`` True), then each new row as it is written.
    retry_errors : bool
        Run the cases recorded as ``error`` again.
    plots : bool
        Write the loads envelope and the gust map.

    Returns
    -------
    CampaignReport

    Raises
    ------
    InputError
        An argument of the wrong type, an unusable campaign folder, an unreachable
        scheduler, ``workers`` < 1.
    KeyboardInterrupt
        After cancelling the pending cases; every finished row is in ``results.csv``.
    """
    if not isinstance(spec, CampaignSpec):
        raise InputError(f"spec = {spec!r}: expected a CampaignSpec (flexase.analyses.campaign.load_spec)")
    out = Path(values.argument(out, "out", values.file_name))
    values.argument(workers, "workers", values.integer, minimum=1, optional=True)
    values.argument(scheduler, "scheduler", values.name, optional=True)
    values.argument(retry_errors, "retry_errors", values.boolean)
    values.argument(plots, "plots", values.boolean)
    if on_case is not None and not callable(on_case):
        raise InputError(f"on_case = {on_case!r}: expected a function on_case(row, skipped) or None")
    out.mkdir(parents=True, exist_ok=True)
    model_file = spec.model_path.read_bytes()
    controller_file = spec.controller_path.read_bytes() if spec.controller_path is not None else None
    identity = campaign_identity(spec, model_file, controller_file)
    cases = spec.cases()
    ids = [case_id(c, identity) for c in cases]
    results = ResultsFile(out / "results.csv")
    recorded = {i for i in ids if i in results.rows
                and not (retry_errors and results.rows[i]["status"] == "error")}
    pending = [(i, c) for i, c in zip(ids, cases) if i not in recorded]
    skipped = len(cases) - len(pending)
    if on_case is not None:
        for i in ids:
            if i in recorded:
                on_case(results.rows[i], True)
    try:
        if pending:
            with (contextlib.nullcontext(client) if client is not None
                  else start_client(workers, scheduler)) as active:
                _run(spec, active, out, pending, results, model_file, controller_file, on_case)
    finally:
        results.close()
    rows = [results.rows[i] for i in ids if i in results.rows]
    files = ["results.csv"]
    if spec.controller_path is None and (out / "controller.npz").is_file():
        files.append("controller.npz")
    if plots and rows:
        name = spec.path.stem
        figures.plot_loads_envelope(rows, title=f"{name}: peak loads", path=out / "loads_envelope.png")
        figures.plot_gust_map(rows, title=f"{name}: outcome", path=out / "gust_map.png")
        files += ["loads_envelope.png", "gust_map.png"]
    count = {s: sum(r["status"] == s for r in rows) for s in ("completed", "diverged", "error")}
    return CampaignReport(cases=len(cases), completed=count["completed"], diverged=count["diverged"],
                          errors=count["error"], skipped=skipped, files=files, rows=rows, out=out)


def _run(spec, client, out, pending, results, model_file, controller_file, on_case) -> None:
    from distributed import as_completed

    if controller_file is None:
        controller_file = _designed_controller(spec, client, out, model_file)
    run = uuid.uuid4().hex[:8]
    refs, plugin = (None, None), None
    if spec.route == "fmu":
        # fmu_route loads distributed (at module level it would load with every command), fmi.build as above
        from flexase.analyses.campaign.fmu_route import FmuFiles
        from flexase.fmi.build import CONTROLLER_FMU_NAME, PLANT_FMU_NAME

        fmus = _fmus(spec, client, out, model_file, controller_file)
        refs = FileRef.of(fmus[0], PLANT_FMU_NAME), FileRef.of(fmus[1], CONTROLLER_FMU_NAME)
        plugin = f"flexase-fmus-{run}"
        client.register_plugin(FmuFiles([(PLANT_FMU_NAME, fmus[0]), (CONTROLLER_FMU_NAME, fmus[1])]), name=plugin)
    settings = CaseSettings(model_file=model_file, model_name=spec.model_path.name, controller_file=controller_file,
                            n_modes=spec.n_modes, step_s=spec.step_s, t_end_s=spec.t_end_s, route=spec.route,
                            attitude_limit_deg=spec.attitude_limit_deg, settle_fraction=spec.settle_fraction,
                            bending_moment=spec.bending_moment, plant_fmu=refs[0], controller_fmu=refs[1],
                            options=dict(spec.options))
    # Each task carries its settings (the model and controller files, ~10 kB; the FMUs go by
    # the plugin).  No more cases are submitted than the cluster has worker threads: each
    # worker holds the one case it runs, so a worker that dies is charged with that case only,
    # and the scheduler never holds the whole grid.
    queue = deque(sorted(pending, key=lambda item: repr(plant_key(item[1], settings)[4:])))
    futures: dict = {}
    finished = as_completed()

    def submit_more():
        capacity = max(1, sum(client.nthreads().values()))
        while queue and len(futures) < capacity:
            cid, case = queue.popleft()
            future = client.submit(run_case, case, settings, key=f"case-{cid}-{run}", pure=False)
            futures[future] = (cid, case)
            finished.add(future)

    try:
        submit_more()
        for future in finished:
            cid, case = futures.pop(future)
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - the case is recorded as an error
                result = _failure(exc)
            row = results.append(cid, case, result)
            if on_case is not None:
                on_case(row, False)
            submit_more()
    finally:
        client.cancel(list(futures), force=True)
        if plugin is not None:
            with contextlib.suppress(Exception):
                client.unregister_worker_plugin(plugin)
