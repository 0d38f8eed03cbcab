"""Stability boundary of the closed loop in DARPA gusts (paper Fig. 19): a preset of the
gust-load campaign (:mod:`flexase.analyses.campaign`).

Each case is a nonlinear closed-loop simulation from the trim through a DARPA gust of
strength ``u_g`` [m/s] and duration ``t_g`` [s] (eq. 45, the spanwise cosine shape),
classified as

* ``"returned"``: the run completed and, over its last :data:`SETTLE_WINDOW` fraction,
  every measurement stays within ``settle_fraction`` of its peak deviation from the trim
  (the paper's circles);
* ``"diverged"``: the integration failed (non-finite state, modal bound, Newton
  breakdown), or the attitude of the reference node turned more than
  ``attitude_limit_deg`` away from the trim (the divergent dive of the paper's Fig. 18;
  the run is stopped there) (the paper's crosses);
* ``"undecided"``: neither by the end of the run (run longer);
* ``"error"``: the case failed (its message is the status).

The grid ``u_g_m_s`` x ``t_g_s`` runs on the campaign engine: a Dask LocalCluster of ``workers``
worker processes, which design the controller when none is given and build and trim the
plant (once per worker); the cases are also recorded in ``out/results.csv``, so a rerun
with the same settings into the same folder runs only the cases not yet recorded.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import tempfile
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Callable

from flexase.analyses.campaign.case_data import SETTLE_WINDOW, attitude_change_deg, limits_option, settle_ratio
from flexase.analyses.report import Report, jsonable
from flexase.errors import InputError, SpecError

__all__ = ["GUST_BOUNDARY_FILES", "GustBoundaryReport", "GustCase", "OUTCOMES", "SETTLE_WINDOW",
           "attitude_change_deg", "gust_boundary", "settle_ratio"]

OUTCOMES = ("returned", "diverged", "undecided", "error")
GUST_BOUNDARY_FILES = ("gust_boundary.csv", "gust_boundary.png")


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
        The integrator's status (the reason, for an error).
    t_end_s : float
        Time reached [s].
    max_attitude_change_deg : float
        Largest rotation of the reference node from its trim attitude [deg].
    settle_ratio : float
        Largest, over the measurements, ratio of the deviation in the last window to the
        peak deviation (NaN for a run that did not complete).
    """

    u_g_m_s: float
    t_g_s: float
    outcome: str
    status: str
    t_end_s: float
    max_attitude_change_deg: float
    settle_ratio: float

    @classmethod
    def from_row(cls, row: dict) -> "GustCase":
        """The case of a campaign's results row."""
        error = row["status"] == "error"
        return cls(u_g_m_s=row["u_g_m_s"], t_g_s=row["t_g_s"], outcome="error" if error else row["outcome"],
                   status=row["message"], t_end_s=0.0 if error else row["t_end_s"],
                   max_attitude_change_deg=row["peak_attitude_change_deg"], settle_ratio=row["settle_ratio"])


CSV_FIELDS = [f.name for f in fields(GustCase)]


@dataclass
class GustBoundaryReport(Report):
    """Closed-loop DARPA gusts over strength and duration (:func:`gust_boundary`; Fig. 19).

    Attributes
    ----------
    n_modes : int
    t_end_s : float
        Length of every run [s].
    actuator_limits : dict or None
        The limits of the runs: ``deflection_deg``, ``rate_deg_s``, ``thrust_N`` (by plant
        input), ``bandwidth_rad_s``; None without limits.
    cases : list of GustCase
        Sorted by (t_g, u_g); JSON: one dict per case (``u_g_m_s``, ``t_g_s``, ``outcome``,
        ``status``, ``t_end_s``, ``max_attitude_change_deg``, ``settle_ratio``).
    files : list of str
        Written into ``out`` (empty without it); the CSV is written case by case.
    """

    n_modes: int
    t_end_s: float
    actuator_limits: dict | None
    cases: list
    files: list

    def to_dict(self) -> dict:
        out = super().to_dict()
        out["cases"] = [jsonable(asdict(c)) for c in self.cases]
        return out


def _controller_file(controller, folder: Path) -> str:
    """The ``campaign.controller`` entry of a controller given as a path, as loaded data
    (written into ``folder``), or None (designed)."""
    from flexase.fmi.controller_file import ControllerData, save_controller

    if controller is None:
        return "design"
    if isinstance(controller, ControllerData):
        path = folder / "controller_given.npz"
        k = controller
        save_controller(path, k.A, k.B, k.C, k.D, k.u0, k.y0, k.input_names, k.input_units, k.output_names,
                        k.output_units, description=k.description)
        return str(path)
    path = Path(controller)
    if not path.is_file():
        raise InputError(f"controller {path}: no such controller file")
    return str(path.resolve())


def gust_boundary(model, *, controller=None, u_g_m_s=(0.5, 1.0, 2.0, 4.0, 6.0), t_g_s=(1.0, 2.0, 5.0, 10.0),
                  t_end: float = 40.0, step: float = 0.02, attitude_limit_deg: float = 45.0,
                  settle_fraction: float = 0.2, workers: int = 1, payload_kg: float | None = None,
                  n_modes: int | None = None, spec=None, limits=None, out=None, scheduler: str | None = None,
                  on_case: Callable[[GustCase], None] | None = None) -> GustBoundaryReport:
    """Every DARPA gust of the grid ``u_g_m_s`` [m/s] x ``t_g_s`` [s] through the closed loop, each
    simulated over ``t_end`` [s] with the fixed ``step`` [s] and classified
    (:data:`OUTCOMES`), on ``workers`` worker processes (or the Dask scheduler at
    ``scheduler``).  ``model``: a model file or a loaded model; ``controller``: a
    controller file, a loaded one, or None (designed by a worker into ``out`` with the
    design file ``spec``, default the model's); ``limits``: actuator limits
    (:class:`flexase.dynamics.actuators.ActuatorLimits`, None: none).  With ``out``:
    ``gust_boundary.csv`` (case by case), ``gust_boundary.png`` and the campaign's
    ``results.csv``; ``on_case`` is called with each case.

    Raises
    ------
    InputError
        Non-positive times, a settling window that would start before the longest gust,
        ``settle_fraction`` outside (0, 1), a bad model or controller.
    """
    from flexase.analyses.campaign import run_campaign, spec_from_dict
    from flexase.modal.basis import default_n_modes
    from flexase.model import as_model

    if t_end <= 0 or step <= 0 or min(t_g_s) <= 0:
        raise InputError("t_end, step and every t_g must be positive")
    if not 0 < settle_fraction < 1 or attitude_limit_deg <= 0:
        raise InputError("settle_fraction must lie in (0, 1) and attitude_limit_deg be positive")
    settled_from = 1.0 - SETTLE_WINDOW
    if max(t_g_s) >= settled_from * t_end:
        raise InputError(f"t_end = {t_end:g} s: the last {SETTLE_WINDOW:.0%} of the run must come after the "
                         f"longest gust (t_g = {max(t_g_s):g} s); use t_end > {max(t_g_s) / settled_from:g}")
    if controller is not None and Path(str(controller)).suffix.lower() == ".fmu":
        raise InputError(f"controller {controller}: give the controller file (.npz) the FMU was built from "
                         "(it is inside the FMU as resources/controller.npz), not the FMU")
    loaded = as_model(model)
    if loaded.boundary != "free":
        raise InputError(f"{loaded.path}: a closed-loop gust analysis needs a free-flying model "
                         "(boundary = \"free\")")
    with contextlib.ExitStack() as stack:
        folder = Path(out) if out is not None else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        folder.mkdir(parents=True, exist_ok=True)
        top = {"model": str(Path(loaded.path).resolve()), "controller": _controller_file(controller, folder),
               "step_s": float(step), "t_end_s": float(t_end), "attitude_limit_deg": float(attitude_limit_deg),
               "settle_fraction": float(settle_fraction)}
        if n_modes is not None:
            top["n_modes"] = int(n_modes)
        data = {"campaign": top, "grid": {"gust": [{"kind": "darpa", "u_g_m_s": [float(u) for u in u_g_m_s],
                                                    "t_g_s": [float(t) for t in t_g_s], "shape": "cosine"}]}}
        if controller is None:
            data["design"] = {} if spec is None else {"spec": str(Path(spec).resolve())}
        if payload_kg is not None:
            data["grid"]["payload_kg"] = [float(payload_kg)]
            if controller is None:
                data["design"]["payload_kg"] = float(payload_kg)
        try:
            campaign = spec_from_dict(data, "gust-boundary", base=Path.cwd())
        except SpecError as exc:
            raise InputError(exc.reason) from None
        applied = limits_option(limits)
        if applied is not None:
            campaign = dataclasses.replace(campaign, options={**campaign.options, "actuator_limits": applied})
        cases = []
        writer_file = (folder / "gust_boundary.csv").open("w", newline="") if out is not None else None
        writer = csv.DictWriter(writer_file, fieldnames=CSV_FIELDS) if writer_file is not None else None
        if writer is not None:
            writer.writeheader()
            writer_file.flush()

        def record(row: dict, skipped: bool) -> None:
            case = GustCase.from_row(row)
            cases.append(case)
            if writer is not None:
                writer.writerow(asdict(case))
                writer_file.flush()
            if on_case is not None:
                on_case(case)

        try:
            run_campaign(campaign, folder, workers=workers, scheduler=scheduler, on_case=record, plots=False)
        finally:
            if writer_file is not None:
                writer_file.close()
        cases.sort(key=lambda c: (c.t_g_s, c.u_g_m_s))
        n = int(n_modes) if n_modes is not None else default_n_modes(loaded, "plant")
        files = []
        if out is not None:
            from flexase.io import plots

            limited = "" if applied is None else ", actuator limits"
            plots.plot_gust_boundary(cases, title=f"{loaded.name}: closed loop, DARPA gusts, {n} modes, "
                                                  f"{t_end:g} s{limited}", path=folder / "gust_boundary.png")
            files = list(GUST_BOUNDARY_FILES)
    return GustBoundaryReport(n_modes=n, t_end_s=t_end, actuator_limits=applied, cases=cases, files=files)
