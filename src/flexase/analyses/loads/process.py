"""The whole loads process of a spec: tuned gusts, turbulence, the worst-case search, the
linear PSD answer, the envelopes and critical cases (``flexase loads``).

:func:`run_loads` builds the trimmed closed loop once, runs the tuned-gust grid and the
turbulence seeds (on ``workers`` forked processes), runs the bounded worst-case search in
this process, and, with ``out``, writes ``loads.json`` (:class:`LoadsReport`),
``cases.csv`` (one row per case, :func:`~flexase.analyses.loads.monitor.flat_columns`)
and the plots (:mod:`flexase.analyses.loads.plots`).
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexase.analyses.loads.monitor import flat_columns
from flexase.analyses.loads.runner import build_plant, run_case, run_cases
from flexase.analyses.loads.tuned import TunedGustFamily, worst_case_search
from flexase.analyses.report import Report, detail

__all__ = ["LoadsReport", "LOADS_FILES", "run_loads", "turbulence_statistics"]

LOADS_FILES = ("loads.json", "cases.csv", "envelope.png", "correlated.png", "tuned_gust.png")


@dataclass
class LoadsReport(Report):
    """The loads process's summary (``loads.json``).

    Attributes
    ----------
    model : str
    n_modes : int
    payload_kg, airspeed_m_s : float
    stations : list of dict
        ``name``, ``y_m``, ``loads``.
    cases : list of dict
        Per case: ``label``, ``kind`` ("tuned" / "turbulence"), ``gradient_length_m`` and
        ``u_m_s`` or ``seed``, ``status``, ``cpu_s``, and per load ``max``, ``t_max_s``,
        ``min``, ``t_min_s``, ``trim``, ``at_max`` and ``at_min`` (the station's loads at
        those instants).
    critical : dict
        Per load: ``max`` and ``min``, each ``case``, ``value``, ``t_s`` and ``correlated``.
    tuned : dict or None
        ``gradient_lengths_m``, ``u_m_s`` and per load its ``max`` and ``min`` against H.
    search : dict or None
        ``load``, ``sense``, ``found`` (``gradient_length_m``, ``value``), ``grid_best`` (the
        same), ``evaluations`` ([H, load] pairs), ``converged``.
    turbulence : dict or None
        ``sigma_m_s``, ``scale_length_m``, ``seeds``, and per load ``rms_nonlinear``,
        ``rms_standard_error`` (relative), ``rms_linear`` (sigma A-bar), ``a_bar``,
        ``n0_hz`` and the ratio ``nonlinear_over_linear``.
    timing : dict
        ``setup_cpu_s``, ``cases_cpu_s`` (sum over cases), ``search_cpu_s``, ``wall_s``.
    files : list of str
    """

    model: str
    n_modes: int
    payload_kg: float
    airspeed_m_s: float
    stations: list
    cases: list
    critical: dict
    tuned: dict | None
    search: dict | None
    turbulence: dict | None
    timing: dict
    files: list
    runs: list = detail()
    plant: object = detail()

    @property
    def success(self) -> bool:
        return all(c["status"] == "completed" for c in self.cases)


def _case_entry(run, kind: str, **extra) -> dict:
    ex = run.extremes
    loads = {}
    for i, name in enumerate(ex.names):
        loads[name] = {"max": ex.peak[i], "t_max_s": ex.t_peak_s[i], "min": ex.minimum[i], "t_min_s": ex.t_min_s[i],
                       "trim": ex.trim[i], "at_max": ex.correlated(name, "max"), "at_min": ex.correlated(name, "min")}
    return {"label": run.label, "kind": kind, **extra, "status": run.status, "cpu_s": run.cpu_s, "loads": loads}


def critical_cases(runs, names) -> dict:
    """Per load the case of its largest peak and of its smallest minimum (completed runs)."""
    out = {}
    done = [r for r in runs if r.completed]
    for i, name in enumerate(names):
        if not done:
            out[name] = {"max": None, "min": None}
            continue
        hi = max(done, key=lambda r: r.extremes.peak[i])
        lo = min(done, key=lambda r: r.extremes.minimum[i])
        out[name] = {"max": {"case": hi.label, "value": hi.extremes.peak[i], "t_s": hi.extremes.t_peak_s[i],
                             "correlated": hi.extremes.correlated(name, "max")},
                     "min": {"case": lo.label, "value": lo.extremes.minimum[i], "t_s": lo.extremes.t_min_s[i],
                             "correlated": lo.extremes.correlated(name, "min")}}
    return out


def turbulence_statistics(runs, trim: np.ndarray, discard_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(r.m.s. load deviations from the trim pooled over the runs (n_loads,), their relative
    standard errors (n_loads,)) over ``t >= discard_s`` of each run (fixed-step runs).

    The standard error comes from the spread of the runs' mean squares (independent seeds):
    ``se(rms)/rms = 1/2 std(ms_i) / (sqrt(n) mean(ms_i))``; NaN with one run."""
    ms = []
    for r in runs:
        keep = r.t >= discard_s
        ms.append(np.mean((r.loads[keep] - trim) ** 2, axis=0))
    ms = np.array(ms)
    mean = ms.mean(axis=0)
    if len(ms) > 1:
        rel = 0.5 * ms.std(axis=0, ddof=1) / math.sqrt(len(ms)) / np.where(mean > 0, mean, 1.0)
    else:
        rel = np.full(ms.shape[1], math.nan)
    return np.sqrt(mean), rel


def run_loads(spec, out=None, progress=None) -> LoadsReport:
    """Run the loads process of ``spec`` (:class:`~flexase.analyses.loads.spec.LoadsSpec`).

    ``progress(text)`` is told of each case as it ends.  With ``out``: the files of
    :data:`LOADS_FILES` (and ``controller.npz`` if the controller is designed).

    Raises
    ------
    InputError
        A bad model or controller.
    flexase.solvers.trim.TrimFailed
        If the trim does not converge.
    """
    from flexase.aero.turbulence import VonKarmanTurbulence

    wall, cpu = time.perf_counter(), time.process_time()
    if spec.controller is None and out is None:
        from flexase.errors import InputError

        raise InputError("controller = \"design\" needs an output folder to design the controller into")
    plant = build_plant(spec.model, controller=spec.controller, design_spec=spec.design, n_modes=spec.n_modes,
                        stations=spec.stations, out=out)
    setup = time.process_time() - cpu
    v = plant.airspeed_m_s
    names = plant.operator.names
    jobs, kinds, family = [], {}, None
    if spec.tuned is not None:
        t = spec.tuned
        lows = [t.gradient_lengths_m[0]] + ([spec.search.h_min_m] if spec.search else [])
        highs = [t.gradient_lengths_m[-1]] + ([spec.search.h_max_m] if spec.search else [])
        family = TunedGustFamily(t.u_ref_m_s, t.h_ref_m, min(lows), max(highs), v, t.direction, t.gust_start_s)
        for h in t.gradient_lengths_m:
            label = f"tuned_H{h:.4g}m"
            jobs.append((label, family.gust(h), spec.t_end_s))
            kinds[label] = ("tuned", {"gradient_length_m": h, "u_m_s": family.gust(h).u_m_s})
    if spec.turbulence is not None:
        tb = spec.turbulence
        for seed in tb.seeds:
            label = f"turbulence_seed{seed}"
            record = VonKarmanTurbulence(tb.sigma_m_s, tb.scale_length_m, v, seed=seed, duration_s=tb.duration_s,
                                         sample_interval_s=min(spec.step_s, 0.01), fade_in_s=tb.fade_in_s)
            jobs.append((label, record.intensity, tb.duration_s))
            kinds[label] = ("turbulence", {"seed": seed})
    total = len(jobs) + (spec.search.max_evaluations if spec.search else 0)
    done = [0]

    def tell(run):
        done[0] += 1
        if progress is not None:
            progress(f"{done[0]}/{total} (at most) {run.label}: {run.status}, {run.cpu_s:.1f} s CPU")

    runs = run_cases(plant, jobs, spec.step_s, workers=spec.workers, progress=tell)
    cases = [_case_entry(r, kinds[r.label][0], **kinds[r.label][1]) for r in runs]
    tuned_runs = [r for r in runs if kinds[r.label][0] == "tuned"]
    turb_runs = [r for r in runs if kinds[r.label][0] == "turbulence"]

    tuned = None
    if tuned_runs:
        hs = list(spec.tuned.gradient_lengths_m)
        tuned = {"gradient_lengths_m": hs, "u_m_s": [family.gust(h).u_m_s for h in hs],
                 "direction": spec.tuned.direction, "U_ref_m_s": spec.tuned.u_ref_m_s, "H_ref_m": spec.tuned.h_ref_m,
                 "loads": {n: {"max": [r.extremes.peak[i] if r.completed else math.nan for r in tuned_runs],
                               "min": [r.extremes.minimum[i] if r.completed else math.nan for r in tuned_runs]}
                           for i, n in enumerate(names)}}

    search, search_cpu, search_runs = None, 0.0, []
    if spec.search is not None:
        s = spec.search
        i = names.index(s.load)
        start = time.process_time()

        def load_of_h(h):
            run = run_case(plant, f"search_H{h:.5g}m", family.gust(h), spec.t_end_s, spec.step_s)
            search_runs.append(run)
            tell(run)
            if not run.completed:
                return math.nan
            return run.extremes.peak[i] if s.sense == "max" else run.extremes.minimum[i]

        found = worst_case_search(load_of_h, s.h_min_m, s.h_max_m, sense=s.sense, max_evaluations=s.max_evaluations)
        search_cpu = time.process_time() - start
        grid = [(h, v_) for h, v_ in zip(tuned["gradient_lengths_m"], tuned["loads"][s.load][s.sense])
                if math.isfinite(v_)]
        pick = max if s.sense == "max" else min
        best = pick(grid, key=lambda e: e[1]) if grid else (math.nan, math.nan)
        search = {"load": s.load, "sense": s.sense, "range_m": [s.h_min_m, s.h_max_m],
                  "found": {"gradient_length_m": found.gradient_length_m, "value": found.value},
                  "grid_best": {"gradient_length_m": best[0], "value": best[1]},
                  "search_beats_grid": bool((found.value >= best[1]) if s.sense == "max" else (found.value <= best[1])),
                  "evaluations": [list(e) for e in found.evaluations], "converged": found.converged}

    turbulence = None
    if turb_runs:
        from flexase.analyses.loads.spectral import covariance_loads, spectral_loads

        tb = spec.turbulence
        rms, rel = turbulence_statistics([r for r in turb_runs if r.completed], plant.trim_loads, tb.discard_s) \
            if any(r.completed for r in turb_runs) else (np.full(len(names), math.nan),) * 2
        spectral = spectral_loads(plant, tb.scale_length_m)
        a_bar_cov, n0_cov = covariance_loads(plant, tb.scale_length_m)
        linear = spectral.rms(tb.sigma_m_s)
        turbulence = {"sigma_m_s": tb.sigma_m_s, "scale_length_m": tb.scale_length_m, "seeds": list(tb.seeds),
                      "duration_s": tb.duration_s, "discard_s": tb.discard_s,
                      "loads": {n: {"rms_nonlinear": rms[i], "rms_standard_error": rel[i], "rms_linear": linear[i],
                                    "nonlinear_over_linear": rms[i] / linear[i] if linear[i] > 0 else math.nan,
                                    "a_bar": spectral.a_bar[i], "a_bar_covariance": a_bar_cov[i],
                                    "n0_hz": spectral.n0_hz[i], "n0_covariance_hz": n0_cov[i]}
                                for i, n in enumerate(names)}}
    all_runs = runs + search_runs
    cases += [_case_entry(r, "search", gradient_length_m=h) for r, (h, _) in
              zip(search_runs, search["evaluations"] if search else [])]
    report = LoadsReport(
        model=plant.model_name, n_modes=plant.n_modes, payload_kg=plant.payload_kg, airspeed_m_s=v,
        stations=[{"name": st.name, "y_m": st.y_m, "loads": list(st.loads)} for st in plant.stations],
        cases=cases, critical=critical_cases(all_runs, names), tuned=tuned, search=search, turbulence=turbulence,
        timing={"setup_cpu_s": setup, "cases_cpu_s": sum(r.cpu_s for r in runs), "search_cpu_s": search_cpu,
                "workers": spec.workers, "wall_s": 0.0},
        files=[], runs=all_runs, plant=plant)
    if out is not None:
        write_outputs(report, spec, Path(out))
    report.timing["wall_s"] = time.perf_counter() - wall
    if out is not None:
        _write_json(report, Path(out) / "loads.json")
    return report


def _write_json(report: LoadsReport, path: Path) -> None:
    tmp = path.with_suffix(".json.part")
    tmp.write_text(json.dumps(report.to_dict(), indent=1, allow_nan=False))
    tmp.replace(path)


def write_outputs(report: LoadsReport, spec, out: Path) -> None:
    """``cases.csv``, the plots and ``loads.json`` into ``out``."""
    from flexase.analyses.loads import plots

    out.mkdir(parents=True, exist_ok=True)
    rows = [{"label": r.label, "status": r.status, **flat_columns(r.extremes)} for r in report.runs]
    with open(out / "cases.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["label"])
        writer.writeheader()
        writer.writerows(rows)
    plots.envelope(report, out / "envelope.png")
    plots.correlated(report, spec.correlated, out / "correlated.png")
    if report.tuned is not None:
        plots.tuned_curve(report, out / "tuned_gust.png")
    report.files = [f for f in LOADS_FILES if (out / f).exists() or f == "loads.json"]
    _write_json(report, out / "loads.json")
