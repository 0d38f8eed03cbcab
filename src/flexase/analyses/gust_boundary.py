"""Stability boundary of the closed loop in DARPA gusts (paper Fig. 19).

Each case is a nonlinear closed-loop simulation (:class:`flexase.synthesis.closed_loop.
ClosedLoop`) from the trim through a DARPA gust of strength ``u_g`` [m/s]
and duration ``t_g`` [s] (eq. 45), classified as

* ``"returned"``: the run completed and, over its last ``settle_window``
  fraction, every measurement stays within ``settle_fraction`` of its peak
  deviation from the trim (the paper's circles);
* ``"diverged"``: the integration failed (non-finite state, modal bound,
  Newton breakdown), or the attitude of the reference node turned more than
  ``attitude_limit_deg`` away from the trim (the divergent dive of the
  paper's Fig. 18; the run is stopped there) (the paper's crosses);
* ``"undecided"``: neither by the end of the run (run longer);
* ``"error"``: the case raised an exception (its message is the status).

The cases of a sweep run in worker processes when asked
(:class:`concurrent.futures.ProcessPoolExecutor`); each worker builds the
plant, trims it and loads the controller once.
"""

from __future__ import annotations

import csv
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Callable

import numpy as np

from flexase.analyses.report import Report, jsonable
from flexase.errors import InputError

OUTCOMES = ("returned", "diverged", "undecided", "error")
SETTLE_WINDOW = 0.2
"""Default fraction of the run, at its end, in which a case must have settled."""


@dataclass(frozen=True)
class GustCase:
    """One closed-loop gust response.

    Attributes
    ----------
    u_g_m_s, t_g_s : float
        Gust strength [m/s] and duration [s].
    outcome : str
        One of :data:`OUTCOMES`.
    status : str
        The integrator's status.
    t_end_s : float
        Time reached [s].
    max_attitude_change_deg : float
        Largest rotation of the reference node from its trim attitude [deg].
    settle_ratio : float
        Largest, over the measurements, ratio of the deviation in the last
        window to the peak deviation (NaN for a run that did not complete).
    """

    u_g_m_s: float
    t_g_s: float
    outcome: str
    status: str
    t_end_s: float
    max_attitude_change_deg: float
    settle_ratio: float


def attitude_change_deg(quat: np.ndarray, quat_trim: np.ndarray) -> np.ndarray:
    """Rotation angle [deg] between unit quaternions ``quat`` (..., 4) and
    ``quat_trim`` (4,)."""
    dot = np.abs(np.asarray(quat, float) @ np.asarray(quat_trim, float))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def settle_ratio(t: np.ndarray, deviations: np.ndarray, window: float) -> float:
    """max over channels of (max |deviation| over the last ``window``
    fraction of [t0, t_end]) / (max |deviation| over the whole run).

    ``deviations`` (m, n_channels); channels that never move are ignored.
    """
    dev = np.abs(np.asarray(deviations, float))
    peak = dev.max(axis=0)
    moving = peak > 1e-12 * max(peak.max(), 1e-300)
    if not np.any(moving):
        return 0.0
    late = t >= t[-1] - window * (t[-1] - t[0])
    return float((dev[late][:, moving].max(axis=0) / peak[moving]).max())


class GustCaseRunner:
    """Closed-loop gust cases of one plant and controller.

    Parameters
    ----------
    loop : ClosedLoop
        The trimmed plant with its controller, with one gust shape (the DARPA
        spanwise shape, :func:`flexase.synthesis.closed_loop.darpa_closed_loop`).
    """

    def __init__(self, loop):
        if len(loop.system.gust_shapes) != 1:
            raise ValueError(f"the closed loop has {len(loop.system.gust_shapes)} gust shapes, expected 1")
        self.loop = loop
        self.system = loop.system

    @classmethod
    def from_files(cls, model_path, controller_path, n_modes: int,
                   payload_kg: float | None = None) -> "GustCaseRunner":
        """Build, trim and close the loop of a model file (6 rigid + symmetric
        elastic ``n_modes`` modes) with a controller file."""
        from flexase.synthesis.closed_loop import darpa_closed_loop
        from flexase.fmi.controller_file import load_controller
        from flexase.model import load_model, with_payload
        from flexase.structure import build_structure

        model = load_model(model_path)
        if payload_kg is not None:
            model = with_payload(model, payload_kg)
        return cls(darpa_closed_loop(build_structure(model), load_controller(controller_path), n_modes))

    def run(self, u_g: float, t_g: float, t_end: float, step: float, *, attitude_limit_deg: float = 45.0,
            settle_window: float = SETTLE_WINDOW, settle_fraction: float = 0.2) -> GustCase:
        """Simulate and classify one case (``u_g`` [m/s], ``t_g`` [s] > 0,
        ``t_end``, ``step`` [s])."""
        from flexase.aero.gust import darpa_intensity

        if not (t_g > 0 and t_end > 0 and step > 0) or not np.isfinite([u_g, t_g, t_end, step]).all():
            raise ValueError(f"t_g = {t_g}, t_end = {t_end}, step = {step}: all must be positive and finite, "
                             f"u_g = {u_g} finite")
        if not (0 < settle_window < 1 and 0 < settle_fraction < 1 and attitude_limit_deg > 0):
            raise ValueError(f"settle_window = {settle_window} and settle_fraction = {settle_fraction} must "
                             f"lie in (0, 1), attitude_limit_deg = {attitude_limit_deg} be positive")
        if t_end * (1.0 - settle_window) <= t_g:
            raise ValueError(f"t_end = {t_end} s: the settling window (last {settle_window:.0%}) must start "
                             f"after the gust (t_g = {t_g} s)")
        lay = self.system.layout
        quat_trim = self.loop.x_trim[lay.quat]

        def turned_away(t, x):
            return bool(attitude_change_deg(x[lay.quat], quat_trim) > attitude_limit_deg)

        sim = self.loop.simulate(t_end, step, gust=lambda t: [darpa_intensity(t, t_g, u_g)], stop=turned_away)
        run = sim.integration
        attitude = float(attitude_change_deg(run.x[:, lay.quat], quat_trim).max())
        completed = run.status == "completed"
        ratio = settle_ratio(run.t, sim.outputs - self.loop.controller.y0, settle_window) if completed \
            else float("nan")
        if not run.success or attitude > attitude_limit_deg:
            outcome = "diverged"
        elif completed and ratio <= settle_fraction:
            outcome = "returned"
        else:
            outcome = "undecided"
        return GustCase(float(u_g), float(t_g), outcome, run.status, float(run.t[-1]), attitude, ratio)


_worker: GustCaseRunner | None = None


def _init_worker(args):
    global _worker
    _worker = GustCaseRunner.from_files(*args)


def _run_case(runner: GustCaseRunner, u_g, t_g, options) -> GustCase:
    """One case; an exception becomes an ``"error"`` case naming it."""
    try:
        return runner.run(u_g, t_g, **options)
    except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
        return GustCase(float(u_g), float(t_g), "error", f"{type(exc).__name__}: {exc}", 0.0,
                        float("nan"), float("nan"))


def _run_in_worker(u_g, t_g, options):
    return _run_case(_worker, u_g, t_g, options)


CSV_FIELDS = [f.name for f in fields(GustCase)]


def sweep(model_path, controller_path, u_values, t_values, *, n_modes: int, t_end: float, step: float,
          payload_kg: float | None = None, workers: int = 1, csv_path=None,
          on_case: Callable[[GustCase], None] | None = None, runner: GustCaseRunner | None = None,
          **options) -> list[GustCase]:
    """Every (u_g, t_g) of the grid ``u_values`` x ``t_values``.

    The plant is built, trimmed and given its controller in this process
    first, so a bad model or controller file fails here with its message;
    a case that raises is recorded as an ``"error"`` case and the sweep goes
    on.  Cases are appended to ``csv_path`` (if given) as they finish, so an
    interrupted sweep keeps what it computed; ``on_case`` is called with each.
    ``options`` go to :meth:`GustCaseRunner.run`.  ``runner``: the cases'
    runner in this process if the caller has one (it must be of the same
    files).  Returns the cases sorted by (t_g, u_g).
    """
    grid = [(float(u), float(t)) for t in t_values for u in u_values]
    run_options = dict(t_end=t_end, step=step, **options)
    if runner is None:
        runner = GustCaseRunner.from_files(model_path, controller_path, n_modes, payload_kg)
    writer_file = None
    if csv_path is not None:
        writer_file = open(Path(csv_path), "w", newline="")
        writer = csv.DictWriter(writer_file, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer_file.flush()
    cases = []

    def record(case):
        cases.append(case)
        if writer_file is not None:
            writer.writerow(asdict(case))
            writer_file.flush()
        if on_case is not None:
            on_case(case)

    try:
        if workers <= 1 or len(grid) <= 1:
            for u, t in grid:
                record(_run_case(runner, u, t, run_options))
        else:
            pool = ProcessPoolExecutor(max_workers=min(workers, len(grid)), initializer=_init_worker,
                                       initargs=((model_path, controller_path, n_modes, payload_kg),))
            try:
                futures = [pool.submit(_run_in_worker, u, t, run_options) for u, t in grid]
                for future in as_completed(futures):
                    record(future.result())
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        if writer_file is not None:
            writer_file.close()
    return sorted(cases, key=lambda c: (c.t_g_s, c.u_g_m_s))


GUST_BOUNDARY_FILES = ("gust_boundary.csv", "gust_boundary.png")


@dataclass
class GustBoundaryReport(Report):
    """Closed-loop DARPA gusts over strength and duration (:func:`gust_boundary`; Fig. 19).

    Attributes
    ----------
    n_modes : int
    t_end_s : float
        Length of every run [s].
    cases : list of GustCase
        Sorted by (t_g, u_g); JSON: one dict per case (``u_g_m_s``, ``t_g_s``, ``outcome``,
        ``status``, ``t_end_s``, ``max_attitude_change_deg``, ``settle_ratio``).
    files : list of str
        Written into ``out`` (empty without it); the CSV is written case by case.
    """

    n_modes: int
    t_end_s: float
    cases: list
    files: list

    def to_dict(self) -> dict:
        out = super().to_dict()
        out["cases"] = [jsonable(asdict(c)) for c in self.cases]
        return out


def gust_boundary(model, *, controller=None, ug=(0.5, 1.0, 2.0, 4.0, 6.0), tg=(1.0, 2.0, 5.0, 10.0),
                  t_end: float = 40.0, step: float = 0.02, attitude_limit_deg: float = 45.0,
                  settle_fraction: float = 0.2, workers: int = 1, payload_kg: float | None = None,
                  n_modes: int | None = None, out=None,
                  on_case: Callable[[GustCase], None] | None = None) -> GustBoundaryReport:
    """Every DARPA gust of the grid ``ug`` [m/s] x ``tg`` [s] through the closed loop, each
    simulated over ``t_end`` [s] with the fixed ``step`` [s] and classified
    (:data:`OUTCOMES`); ``workers`` > 1 runs the cases in worker processes.  With ``out``:
    ``gust_boundary.csv`` (case by case) and ``gust_boundary.png``; ``on_case`` is called
    with each finished case.

    Raises
    ------
    InputError
        Non-positive times, a settling window that would start before the longest gust,
        ``settle_fraction`` outside (0, 1), a bad model or controller.
    TrimFailed
        If the trim does not converge.
    """
    from flexase.analyses.design import darpa_gust_loop

    if t_end <= 0 or step <= 0 or min(tg) <= 0:
        raise InputError("t_end, step and every t_g must be positive")
    if not 0 < settle_fraction < 1 or attitude_limit_deg <= 0:
        raise InputError("settle_fraction must lie in (0, 1) and attitude_limit_deg be positive")
    settled_from = 1.0 - SETTLE_WINDOW
    if max(tg) >= settled_from * t_end:
        raise InputError(f"t_end = {t_end:g} s: the last {SETTLE_WINDOW:.0%} of the run must come after the "
                         f"longest gust (t_g = {max(tg):g} s); use t_end > {max(tg) / settled_from:g}")
    loop, controller_path = darpa_gust_loop(model, controller, payload_kg=payload_kg, n_modes=n_modes, out=out)
    n = loop.system.layout.n_modes
    if workers > 1 and controller_path is None:
        raise InputError("workers > 1 need the controller as a file (the workers load it)")
    csv_path = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        csv_path = out / "gust_boundary.csv"
    model_path = model.path if hasattr(model, "path") else model
    cases = sweep(model_path, controller_path, ug, tg, n_modes=n, t_end=t_end, step=step, payload_kg=payload_kg,
                  workers=workers, csv_path=csv_path, on_case=on_case, runner=GustCaseRunner(loop),
                  attitude_limit_deg=attitude_limit_deg, settle_fraction=settle_fraction)
    files = []
    if out is not None:
        from flexase.io import plots

        plots.plot_gust_boundary(cases, title=f"{loop.system.structure.model.name}: closed loop, DARPA gusts, "
                                              f"{n} modes, {t_end:g} s", path=out / "gust_boundary.png")
        files = list(GUST_BOUNDARY_FILES)
    return GustBoundaryReport(n_modes=n, t_end_s=t_end, cases=cases, files=files)
