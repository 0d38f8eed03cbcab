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
is recorded as ``error`` with the reason and the campaign goes on.  A fault of the cluster
itself (the scheduler lost or silent, no workers; :mod:`flexase.analyses.campaign.cluster`)
is no case's result: the run stops with a :class:`flexase.errors.ClusterError` and leaves
the unfinished cases unrecorded for the rerun.

Before any case: the spec's grid, steps and memory are within :mod:`flexase.limits` (the
spec reader checks), one campaign holds the folder (:class:`~flexase.analyses.campaign.folder.FolderLock`),
``results.csv`` is opened (a damaged line moved aside) or created, the plot files are
writable, and a ``controller.npz`` or FMU in the folder that the campaign did not make is
refused (:mod:`flexase.analyses.campaign.folder`).

A ``[search]`` (:mod:`flexase.analyses.campaign.search`) runs after the grid, its cases on
the same cluster, recorded with role ``search``.

Files in ``DIR``: ``results.csv``; ``results.parquet`` (with pyarrow,
:mod:`flexase.analyses.campaign.parquet`); ``controller.npz`` and ``controller.json`` (what it was
designed from) when designed; ``fmu/`` (the FMUs and ``fmu/source.json``) when built;
``loads_envelope.png`` and ``gust_map.png``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import uuid
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from flexase.analyses.campaign.case import plant_key, run_case
from flexase.analyses.campaign.case_data import CaseResult, CaseSettings
from flexase.analyses.campaign.cluster import connect, wait_any, wait_for_workers
from flexase.analyses.campaign.folder import FolderLock, owned_file, write_owned
from flexase.analyses.campaign.preparation import build_fmus, design_controller
from flexase.analyses.campaign.parquet import PARQUET_NAME, parquet_available, write_parquet
from flexase.analyses.campaign.results import ResultsFile
from flexase.analyses.campaign.search import NeedsRun, run_searches, search_case
from flexase.analyses.campaign.spec import CampaignSpec, case_id
from flexase.analyses.campaign.worker import FileRef, digest
from flexase.analyses.loads.monitor import column_names
from flexase.analyses.report import Report, detail
from flexase.errors import ClusterError, FlexaseError, InputError
from flexase.io import plots as figures
from flexase.io.interrupt import deferred
from flexase.io.outputs import output_file
from flexase.model import values

__all__ = ["CAMPAIGN_FILES", "CampaignReport", "CampaignWarning", "campaign_identity", "run_campaign",
           "start_client"]

CAMPAIGN_FILES = ("results.csv", "loads_envelope.png", "gust_map.png")
ALLOWED_FAILURES = 1
"""Worker deaths a case survives on the clusters started here (then it is an error)."""


class CampaignWarning(UserWarning):
    """Something about the campaign folder the user should know (damaged rows moved aside)."""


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
    search : list of dict or None
        The ``[search]``'s result per payload and airspeed, its optimum against the grid's
        best (:func:`flexase.analyses.campaign.search.run_searches`); None without it.
    rows : list of dict
        One row per recorded case, in grid order, then the search's rows (not a JSON key).
    out : Path
    """

    cases: int
    completed: int
    diverged: int
    errors: int
    skipped: int
    files: list
    search: list | None = None
    rows: list = detail()
    out: Path = detail()


def load_columns(spec: CampaignSpec) -> list:
    """The station columns of ``spec``'s results (:func:`flexase.analyses.loads.monitor.column_names`)."""
    return column_names(spec.loads, spec.load_stations)


def campaign_identity(spec: CampaignSpec, model_file: bytes, controller_file: bytes | None) -> dict:
    """What, besides its parameters, a case's result depends on (goes into its ``case_id``)."""
    identity = {"model": digest(model_file), "route": spec.route, "n_modes": spec.n_modes, "step_s": spec.step_s,
                "t_end_s": spec.t_end_s, "attitude_limit_deg": spec.attitude_limit_deg,
                "settle_fraction": spec.settle_fraction, "bending_moment": spec.bending_moment,
                "options": spec.options, "stations": list(spec.stations),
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
        A malformed scheduler address, or ``workers`` < 1.
    ClusterError
        The scheduler does not answer, or has no worker, within the timeouts of
        :mod:`flexase.analyses.campaign.cluster`.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = connect(scheduler)
        try:
            wait_for_workers(client, f"--scheduler {scheduler}")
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
    data = owned_file(path, source, _controller_record(spec, model_file))
    if data is not None:
        return data
    data = _result(client, client.submit(design_controller, model_file, spec.model_path.name,
                                         spec.design_spec.read_bytes(), spec.design_spec.name, n_modes=spec.n_modes,
                                         pure=False, key=f"design-{uuid.uuid4().hex[:8]}", **spec.design),
                   "the controller design")
    write_owned({path: data}, source, _controller_record(spec, model_file))
    return data


def _controller_record(spec: CampaignSpec, model_file: bytes) -> dict:
    """What a designed ``controller.npz`` is made from (its record ``controller.json``)."""
    return {"model": digest(model_file), "n_modes": spec.n_modes, **_design(spec)}


def _result(client, future, what: str):
    """The result of a preparation task (a design, an FMU build), every wait bounded."""
    wait_any(client, [future], f"the campaign, waiting for {what}")
    try:
        return future.result()
    except FlexaseError:  # the task's own failure (a design that fails, a bad file): as it is
        raise
    except Exception as exc:  # noqa: BLE001 - Dask's, or the task's worker died on every retry
        reason = _cluster_reason(exc) if _is_cluster_fault(exc) else \
            f"its worker died on every retry ({_cluster_reason(exc)})"
        raise ClusterError(f"the campaign, waiting for {what}: {reason}") from None


def _fmus(spec: CampaignSpec, client, out: Path, model_file: bytes, controller_file: bytes) -> tuple:
    """The FMUs of the fmu route: the spec's, ``out/fmu/`` if built from the same files, or
    built now by a worker and written there."""
    if spec.plant_fmu is not None:
        return spec.plant_fmu.read_bytes(), spec.controller_fmu.read_bytes()
    found, (plant, controller, source, wanted) = _owned_fmus(out, model_file, controller_file)
    if None not in found:
        return found
    data = _result(client, client.submit(build_fmus, model_file, spec.model_path.name, controller_file, pure=False,
                                         key=f"build-fmus-{uuid.uuid4().hex[:8]}"), "the FMU build")
    write_owned({plant: data[0], controller: data[1]}, source, wanted)
    return data


def _owned_fmus(out: Path, model_file: bytes, controller_file: bytes) -> tuple:
    """The FMUs of ``out/fmu/`` if built from these files (None where absent), and where they
    and their record go; an FMU there built from anything else is refused (InputError)."""
    # fmi.build (about 60 ms of imports, on every command if at module level) only when FMUs are used
    from flexase.fmi.build import CONTROLLER_FMU_NAME, PLANT_FMU_NAME

    folder = out / "fmu"
    plant, controller, source = folder / PLANT_FMU_NAME, folder / CONTROLLER_FMU_NAME, folder / "source.json"
    wanted = {"model": digest(model_file), "controller": digest(controller_file)}
    return (owned_file(plant, source, wanted), owned_file(controller, source, wanted)), (plant, controller, source,
                                                                                         wanted)


def check_folder(out: Path, spec: CampaignSpec, plots: bool) -> None:
    """Refuse, before any case, a campaign folder whose outputs cannot be written or that
    holds files this campaign would overwrite but did not make.

    Raises
    ------
    InputError
    """
    from flexase.fmi.build import CONTROLLER_FMU_NAME, PLANT_FMU_NAME

    if plots:
        for name in CAMPAIGN_FILES[1:]:
            output_file(out / name, "the campaign's plot")
    fresh = not (out / "results.csv").is_file()
    ours = [out / "controller.npz", out / "controller.json", out / "fmu" / PLANT_FMU_NAME,
            out / "fmu" / CONTROLLER_FMU_NAME, out / "fmu" / "source.json"]
    if fresh:
        ours += [out / name for name in (*CAMPAIGN_FILES[1:], PARQUET_NAME)]
    for path in ours:
        if fresh and path.exists():
            raise InputError(f"{path}: exists in a folder without a campaign (no results.csv); this campaign "
                             "would overwrite it: move it away or use another --out")
        if path.exists() and not path.is_file():
            raise InputError(f"{path}: is a folder; the campaign writes a file there")


def _is_cluster_fault(exc: BaseException) -> bool:
    """True unless ``exc`` is the case's own failure (its worker died on every retry): a
    task here never raises (:func:`~flexase.analyses.campaign.case.run_case` returns its
    errors), so any other exception is Dask's (cancelled by a lost scheduler, a lost
    connection, a timeout)."""
    from distributed import KilledWorker

    return not isinstance(exc, KilledWorker)


def _cluster_reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())[:160]
    return f"{type(exc).__name__}{': ' + text if text else ''}"


def _failure(exc: BaseException) -> CaseResult:
    """The error result of a case whose worker process died on every retry (KilledWorker)."""
    reason = (f"its worker process died while running it, on every retry ({exc.args[0] if exc.args else ''}"
              f"; last worker {exc.last_worker.address if getattr(exc, 'last_worker', None) else '?'})")
    return CaseResult(status="error", outcome="", message=f"task failed: {reason}")


def run_campaign(spec: CampaignSpec, out, *, workers: int | None = None, scheduler: str | None = None,
                 client=None, on_case: Callable[[dict, bool], None] | None = None, retry_errors: bool = False,
                 plots: bool = True, on_warning: Callable[[str], None] | None = None) -> CampaignReport:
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
    on_warning : callable, optional
        ``on_warning(text)`` for a remark on the folder (damaged rows of ``results.csv``
        moved aside); default a :class:`CampaignWarning`.

    Returns
    -------
    CampaignReport

    Raises
    ------
    InputError
        An argument of the wrong type, an unusable campaign folder (unwritable, held by
        another running campaign, holding a file the campaign did not make), a malformed
        scheduler address, ``workers`` < 1.
    ClusterError
        The cluster failed (scheduler unreachable, silent or lost, no workers); the
        unfinished cases are not recorded, a rerun runs them.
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
    if out.exists() and not out.is_dir():
        raise InputError(f"out = {out}: is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"out = {out}: cannot create the folder ({exc.strerror or exc})") from None
    with FolderLock(out):
        return _campaign(spec, out, workers, scheduler, client, on_case, retry_errors, plots, on_warning)


def _campaign(spec, out, workers, scheduler, client, on_case, retry_errors, plots, on_warning) -> CampaignReport:
    model_file = spec.model_path.read_bytes()
    controller_file = spec.controller_path.read_bytes() if spec.controller_path is not None else None
    identity = campaign_identity(spec, model_file, controller_file)
    cases = spec.cases()
    ids = [case_id(c, identity) for c in cases]
    results = ResultsFile(out / "results.csv", load_columns(spec))
    for text in results.warnings:
        if on_warning is not None:
            on_warning(text)
        else:
            warnings.warn(text, CampaignWarning, stacklevel=3)
    check_folder(out, spec, plots)
    if controller_file is None:  # a controller.npz here must be this campaign's design (else refused now)
        owned_file(out / "controller.npz", out / "controller.json", _controller_record(spec, model_file))
    elif spec.route == "fmu" and spec.plant_fmu is None:  # and so must the FMUs of fmu/
        _owned_fmus(out, model_file, controller_file)
    results.start()
    recorded = {i for i in ids if i in results.rows
                and not (retry_errors and results.rows[i]["status"] == "error")}
    pending = [(i, c) for i, c in zip(ids, cases) if i not in recorded]
    skipped = len(cases) - len(pending)
    if on_case is not None:
        for i in ids:
            if i in recorded:
                on_case(results.rows[i], True)
    fresh: set = set()  # cases run now, the grid's and the search's (a retried error is not retried twice)

    def recorded_row(case):
        cid = case_id(case, identity)
        row = results.rows.get(cid)
        if row is None or (retry_errors and row["status"] == "error" and cid not in fresh):
            raise NeedsRun(cid)
        return row

    searching = False
    if spec.search is not None:
        try:
            run_searches(spec, recorded_row, {})
        except NeedsRun:
            searching = True
    try:
        if pending or searching:
            with (contextlib.nullcontext(client) if client is not None
                  else start_client(workers, scheduler)) as active:
                _run(spec, active, out, pending, results, model_file, controller_file, on_case,
                     (identity, recorded_row, fresh) if searching else None)
    finally:
        results.close()
    rows = [results.rows[i] for i in ids if i in results.rows]
    on_grid = list(rows)  # the grid's cases, whatever role their row was recorded with
    files = ["results.csv"]
    if parquet_available():  # every recorded case (a resumed campaign's too), as in results.csv
        write_parquet(out / PARQUET_NAME, list(results.rows.values()), results.columns, results.numeric)
        files.append(PARQUET_NAME)
    searches = None
    if spec.search is not None:
        family = spec.gusts[spec.search.gust]
        grid_rows = {(c.payload_kg, c.airspeed_m_s, c.gradient_length_m): results.rows[i] for i, c in zip(ids, cases)
                     if i in results.rows and c.gust_kind == family.kind and c.gust_shape == family.shape
                     and c.u_g_m_s == family.tuned_u_g_m_s(c.gradient_length_m)}
        searches = run_searches(spec, recorded_row, grid_rows)
        grid_ids = set(ids)
        evaluated = dict.fromkeys(case_id(search_case(spec, p["payload_kg"], p["airspeed_m_s"], h), identity)
                                  for p in searches for h, _ in p["evaluations"])
        rows += [results.rows[i] for i in evaluated if i not in grid_ids]
    if spec.controller_path is None and (out / "controller.npz").is_file():
        files.append("controller.npz")
    if plots and rows:
        name = spec.path.stem
        for plot, path, title in ((figures.plot_loads_envelope, out / "loads_envelope.png", "peak loads"),
                                  (figures.plot_gust_map, out / "gust_map.png", "outcome")):
            try:
                plot(on_grid, title=f"{name}: {title}", path=path)
            except OSError as exc:
                raise InputError(f"{path}: cannot write the plot ({exc.strerror or exc}); every row is in "
                                 f"{out / 'results.csv'}") from None
        files += ["loads_envelope.png", "gust_map.png"]
    count = {s: sum(r["status"] == s for r in on_grid) for s in ("completed", "diverged", "error")}
    return CampaignReport(cases=len(cases), completed=count["completed"], diverged=count["diverged"],
                          errors=count["error"], skipped=skipped, files=files, search=searches, rows=rows, out=out)


def _run(spec, client, out, pending, results, model_file, controller_file, on_case, search=None) -> None:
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
                            options=dict(spec.options), stations=spec.stations)
    # Each task carries its settings (the model and controller files, ~10 kB; the FMUs go by
    # the plugin).  No more cases are submitted than the cluster has worker threads: each
    # worker holds the one case it runs, so a worker that dies is charged with that case only,
    # and the scheduler never holds the whole grid.
    queue = deque(sorted(pending, key=lambda item: repr(plant_key(item[1], settings)[4:])))
    futures: dict = {}

    def submit_more():
        try:
            capacity = max(1, sum(client.nthreads().values()))
        except Exception as exc:  # noqa: BLE001 - the scheduler did not answer
            raise ClusterError(f"the campaign: lost the scheduler ({_cluster_reason(exc)})") from None
        while queue and len(futures) < capacity:
            cid, case = queue.popleft()
            future = client.submit(run_case, case, settings, key=f"case-{cid}-{run}", pure=False)
            futures[future] = (cid, case)

    # A first Ctrl-C only sets a flag, polled between waits: raised from wherever the signal
    # lands (a Dask Future.__del__, say) the KeyboardInterrupt could be swallowed.
    with deferred() as stop, contextlib.ExitStack() as cleanup:
        cleanup.callback(_release, client, futures, plugin)
        submit_more()
        while futures:
            if stop():
                raise KeyboardInterrupt
            fault = None
            for future in sorted(wait_any(client, futures, "the campaign", interrupted=stop), key=lambda f: f.key):
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - sorted: the case's failure, or the cluster's
                    if _is_cluster_fault(exc):
                        fault = fault or exc  # no row: the case was not at fault; the others are recorded
                        continue
                    result = _failure(exc)
                cid, case = futures.pop(future)
                row = results.append(cid, case, result)
                if search is not None:
                    search[2].add(cid)  # run now: the search does not retry it again
                if on_case is not None:
                    on_case(row, False)
            if fault is not None:
                raise ClusterError(f"the campaign: the cluster failed ({_cluster_reason(fault)}); {len(futures)} "
                                   f"unfinished case(s) left unrecorded, a rerun into the same folder runs them")
            submit_more()
        if stop():
            raise KeyboardInterrupt
        if search is not None:
            _search(client, settings, results, on_case, search, run, stop, futures, spec)


def _search(client, settings, results, on_case, search, run, stop, futures, spec) -> None:
    """Run the ``[search]``: each evaluation not recorded yet is one case on the cluster,
    recorded with role ``search`` (``futures`` holds it while it runs, for the clean-up)."""
    identity, recorded_row, fresh = search

    def evaluate(case):
        try:
            return recorded_row(case)
        except NeedsRun:
            pass
        cid = case_id(case, identity)
        future = client.submit(run_case, case, settings, key=f"search-{cid}-{run}", pure=False)
        futures[future] = (cid, case)
        while not future.done():
            if stop():
                raise KeyboardInterrupt
            wait_any(client, [future], "the campaign's search", interrupted=stop)
        futures.pop(future)
        try:
            result = future.result()
        except Exception as exc:  # noqa: BLE001 - the case's failure, or the cluster's
            if _is_cluster_fault(exc):
                raise ClusterError(f"the campaign's search: the cluster failed ({_cluster_reason(exc)}); a rerun "
                                   "into the same folder resumes it") from None
            result = _failure(exc)
        fresh.add(cid)
        row = results.append(cid, case, result, role="search")
        if on_case is not None:
            on_case(row, False)
        return row

    run_searches(spec, evaluate, {})


def _release(client, futures: dict, plugin) -> None:
    """Cancel the cases still running and remove the FMU plugin (best effort: the cluster
    may be gone)."""
    with contextlib.suppress(Exception):
        client.cancel(list(futures), force=True)
    if plugin is not None:
        with contextlib.suppress(Exception):
            client.unregister_worker_plugin(plugin)
