"""The loads process's plant and cases: one trimmed closed loop, many gust time histories.

:func:`build_plant` trims the free-flying aircraft once (spanwise-uniform vertical gust
shape: the shape of the tuned discrete gusts and of one-dimensional turbulence), closes
it with the controller (designed, or a controller file) acting about that trim, and
prepares the load stations.  :func:`run_cases` integrates the nonlinear closed loop for
each case's gust intensity ``w(t)`` [m/s, positive up] -- a plain function of time -- in
this process or in ``workers`` forked processes that inherit the plant (built once).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np

from flexase.analyses.loads.monitor import CaseLoads, case_loads
from flexase.analyses.loads.stations import LoadOperator, stations_of, with_extra_stations
from flexase.errors import InputError

__all__ = ["CaseRun", "LoadsPlant", "build_plant", "run_case", "run_cases"]


@dataclass
class LoadsPlant:
    """A trimmed closed loop with its load stations.

    Attributes
    ----------
    loop : flexase.synthesis.closed_loop.ClosedLoop
    stations : tuple of Station
    operator : LoadOperator
    trim_loads : ndarray (n_loads,)
        The loads at the trim [N, N m].
    airspeed_m_s : float
    payload_kg : float
    n_modes : int
    model_name : str
    controller_path : str or None
        The controller file (designed into ``out`` if asked).
    """

    loop: object
    stations: tuple
    operator: LoadOperator
    trim_loads: np.ndarray
    airspeed_m_s: float
    payload_kg: float
    n_modes: int
    model_name: str
    controller_path: str | None = None


def build_plant(model, *, controller=None, design_spec=None, payload_kg: float | None = None,
                n_modes: int | None = None, stations=None, extra_stations=(), out=None) -> LoadsPlant:
    """Trim ``model`` (a file or :class:`flexase.model.Model`, free flying) with the uniform
    gust shape and close the loop with ``controller`` (a controller file; None: designed
    with ``design_spec``, default the model's, into ``out``).

    Parameters
    ----------
    stations : sequence of str, optional
        Station names to monitor (default: every station).
    extra_stations : sequence of dict
        Stations to add (:func:`~flexase.analyses.loads.stations.with_extra_stations`).

    Raises
    ------
    InputError
        A clamped model, an unknown station, a bad controller or design file.
    flexase.solvers.trim.TrimFailed
        If the trim does not converge.
    """
    from flexase.aero.gust import GustShape
    from flexase.analyses.campaign.case import trim_commands
    from flexase.analyses.design import closed_loop_controller
    from flexase.modal.basis import choose_n_modes
    from flexase.model import as_model
    from flexase.solvers.trim import trimmed_aircraft
    from flexase.structure import build_structure
    from flexase.synthesis.closed_loop import ClosedLoop

    loaded = with_extra_stations(as_model(model, payload_kg=payload_kg), extra_stations)
    chosen = stations_of(loaded, stations)
    structure = build_structure(loaded)
    if not structure.fe.free:
        raise InputError(f"{loaded.path}: the loads process needs a free-flying model (boundary = \"free\")")
    n = choose_n_modes(structure, n_modes, "plant", min_elastic=1)
    path, data = closed_loop_controller(loaded, controller, spec=design_spec, n_modes=n, out=out)
    system, trim = trimmed_aircraft(structure, n, [GustShape.uniform()])
    data = dataclasses.replace(data, u0=trim_commands(data, system, trim.inputs))
    loop = ClosedLoop(system, trim.state, trim.inputs, data)
    operator = LoadOperator(system, chosen)
    trim_loads = operator.history(trim.state[None])[0]
    payload = loaded.payload.mass if loaded.payload is not None else 0.0
    return LoadsPlant(loop, chosen, operator, trim_loads, float(system.airspeed), float(payload), n, loaded.name,
                      None if path is None else str(path))


@dataclass
class CaseRun:
    """One case run.

    Attributes
    ----------
    label : str
    status : str
        The integrator's status (``"completed"`` or why it stopped).
    t : ndarray (m,)
        Times [s].
    loads : ndarray (m, n_loads)
        Total loads [N, N m].
    gust_m_s : ndarray (m,)
        The gust intensity [m/s] (positive up).
    extremes : CaseLoads
    cpu_s : float
        CPU time of the run [s].
    """

    label: str
    status: str
    t: np.ndarray
    loads: np.ndarray
    gust_m_s: np.ndarray
    extremes: CaseLoads
    cpu_s: float

    @property
    def completed(self) -> bool:
        return self.status == "completed"


def run_case(plant: LoadsPlant, label: str, gust: Callable[[float], float], t_end_s: float,
             step_s: float) -> CaseRun:
    """Integrate the closed loop from the trim over [0, ``t_end_s``] s with step ``step_s``
    [s] under the gust intensity ``gust(t)`` [m/s] (a float of time, positive up)."""
    import time

    cpu = time.process_time()
    loop = plant.loop
    sim = loop.simulate(t_end_s, step_s, gust=lambda t: [float(gust(t))])
    states = sim.integration.x[:, :loop.n_plant]
    loads = plant.operator.history(states)
    extremes = case_loads(sim.t, loads, plant.operator.names, plant.operator.station_of, plant.trim_loads)
    return CaseRun(label, sim.integration.status, sim.t, loads, sim.gusts[:, 0], extremes,
                   time.process_time() - cpu)


_FORKED: dict = {}  # "plant": the forked workers' plant (inherited from the parent)


def _run_forked(job):
    label, gust, t_end_s, step_s = job
    return run_case(_FORKED["plant"], label, gust, t_end_s, step_s)


def run_cases(plant: LoadsPlant, jobs, step_s: float, workers: int = 1,
              progress: Callable[[CaseRun], None] | None = None) -> list[CaseRun]:
    """Run ``jobs`` (triples (label, gust function (picklable), run length [s])) with the
    step ``step_s`` [s] and return the runs in order.

    With ``workers > 1`` the cases run in that many processes forked from this one (each
    inherits the built plant); ``progress(run)`` is called as each finishes.

    Raises
    ------
    InputError
        ``workers`` < 1.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers = {workers!r}: expected an integer >= 1")
    jobs = list(jobs)
    if workers == 1 or len(jobs) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        out = []
        for label, gust, t_end_s in jobs:
            out.append(run_case(plant, label, gust, t_end_s, step_s))
            if progress is not None:
                progress(out[-1])
        return out
    _FORKED["plant"] = plant
    try:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                 mp_context=multiprocessing.get_context("fork")) as pool:
            futures = [pool.submit(_run_forked, (label, gust, t_end_s, step_s)) for label, gust, t_end_s in jobs]
            out = []
            for f in futures:
                out.append(f.result())
                if progress is not None:
                    progress(out[-1])
            return out
    finally:
        _FORKED.clear()
