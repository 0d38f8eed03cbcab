"""The loads spec file (``flexase loads SPEC``): what to run, checked before any case runs.

Tables (docs/loads.md describes every key; unknown keys are refused)::

    [loads]            model, controller ("design" or a .npz), design, payload_kg, n_modes,
                       step_s, t_end_s (the tuned gusts' run), workers, stations,
                       correlated (a pair of quantities, x then y, e.g. ["M1", "M2"])
    [[station]]        name, beam, index, quantities: a station added to the model
    [tuned]            U_ref_m_s, H_ref_m, gradient_lengths_m or H_min_m + H_max_m + count,
                       direction ("up" / "down"), gust_start_s
    [turbulence]       sigma_m_s, scale_length_m, seeds, duration_s, fade_in_s, discard_s
    [search]           load, sense ("max" / "min"), H_min_m, H_max_m, max_evaluations

A spec that cannot be simulated is refused with the key named (:class:`flexase.errors.
SpecError`): a negative sigma, a gust of gradient length H that outlasts ``t_end_s``
(``gust_start_s + 2 H / V > t_end_s``), a station or load the model does not have, a
discard window longer than the record.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexase.errors import InputError, SpecError
from flexase.model import values

__all__ = ["LoadsSpec", "SearchSpec", "TunedSpec", "TurbulenceSpec", "load_spec", "spec_from_dict"]

LOADS_KEYS = ("model", "controller", "design", "payload_kg", "n_modes", "step_s", "t_end_s", "workers", "stations",
              "correlated")


@dataclass(frozen=True)
class TunedSpec:
    """``[tuned]``: the 1-cos family's U_ref [m/s], H_ref [m], the grid of gradient lengths
    [m], the direction and the onset [s]."""

    u_ref_m_s: float
    h_ref_m: float
    gradient_lengths_m: tuple
    direction: str = "up"
    gust_start_s: float = 0.5


@dataclass(frozen=True)
class TurbulenceSpec:
    """``[turbulence]``: sigma [m/s], scale length L [m], seeds, record length [s], fade-in
    [s] and the start of the statistics window [s]."""

    sigma_m_s: float
    scale_length_m: float
    seeds: tuple
    duration_s: float
    fade_in_s: float = 2.0
    discard_s: float = 5.0


@dataclass(frozen=True)
class SearchSpec:
    """``[search]``: the load to tune, ``sense`` ("max"/"min"), the H range [m] and the
    most evaluations."""

    load: str
    sense: str
    h_min_m: float
    h_max_m: float
    max_evaluations: int = 16


@dataclass(frozen=True)
class LoadsSpec:
    """A validated loads spec (paths absolute).

    Attributes
    ----------
    path : Path
    model : flexase.model.Model
        The model, stations added.
    model_path : Path
    controller : Path or None
        None: designed (``controller = "design"``).
    design : Path or None
        The design file for that (None: the model's).
    payload_kg : float or None
    n_modes : int or None
    step_s, t_end_s : float
    workers : int
    stations : tuple of str or None
    extra_stations : tuple of dict
    correlated : (str, str)
    tuned, turbulence, search : TunedSpec, TurbulenceSpec, SearchSpec or None
    load_names : tuple of str
        Every monitored load.
    """

    path: Path
    model: object
    model_path: Path
    controller: Path | None
    design: Path | None
    payload_kg: float | None
    n_modes: int | None
    step_s: float
    t_end_s: float
    workers: int
    stations: tuple | None
    extra_stations: tuple
    correlated: tuple
    tuned: TunedSpec | None
    turbulence: TurbulenceSpec | None
    search: SearchSpec | None
    load_names: tuple


def load_spec(path) -> LoadsSpec:
    """Read and validate a loads spec file.

    Raises
    ------
    SpecError
        A missing or unreadable file, bad TOML, an unknown or missing key, a value out of
        range, a spec that cannot be simulated (the key named); a bad model file.
    """
    from flexase.model.source import read_document

    path = Path(values.argument(path, "path", values.file_name))
    return spec_from_dict(read_document(path, SpecError), path)


def spec_from_dict(data: dict, path, base: Path | None = None) -> LoadsSpec:
    """Validate a spec given as its TOML tables (file names relative to ``base``, default
    the spec's folder).

    Raises
    ------
    SpecError
    """
    path = Path(path)
    base = path.parent if base is None else Path(base)
    try:
        return _validated(data, path, base)
    except values.Invalid as exc:
        raise SpecError(path, exc.where, exc.reason) from None


def _file(value, where: str, base: Path) -> Path:
    p = Path(values.file_name(value, where))
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise values.Invalid(where, f"no such file: {p}")
    return p


def _positive(t: dict, key: str, where: str, default=None) -> float:
    if key not in t:
        if default is None:
            raise values.Invalid(values.at(where, key), f"missing required key '{key}'")
        return default
    return values.number(t[key], values.at(where, key), minimum=0.0, exclusive=True)


def _validated(data: dict, path: Path, base: Path) -> LoadsSpec:
    from flexase.analyses.loads.stations import stations_of, with_extra_stations
    from flexase.model import as_model

    doc = values.table(data, "", ("loads",), ("station", "tuned", "turbulence", "search"))
    top = values.table(doc["loads"], "loads", ("model",), LOADS_KEYS[1:])
    model_path = _file(top["model"], "loads.model", base)
    controller_value = top.get("controller", "design")
    controller = None if controller_value == "design" else _file(controller_value, "loads.controller", base)
    design = _file(top["design"], "loads.design", base) if "design" in top else None
    payload = values.number(top["payload_kg"], "loads.payload_kg", minimum=0.0) if "payload_kg" in top else None
    n_modes = values.integer(top["n_modes"], "loads.n_modes", minimum=7) if "n_modes" in top else None
    step = _positive(top, "step_s", "loads", 0.02)
    t_end = _positive(top, "t_end_s", "loads", 20.0)
    if step > t_end:
        raise values.Invalid("loads.step_s", f"{step:g} s is longer than t_end_s = {t_end:g} s")
    workers = values.integer(top.get("workers", 1), "loads.workers", minimum=1)
    extra = tuple(values.tables(doc.get("station", []), "station"))
    try:
        model = with_extra_stations(as_model(model_path, payload_kg=payload), extra)
    except InputError as exc:
        import re

        key = re.match(r"station\[\d+\](\.\w+)?", str(exc))
        if key is None:
            raise values.Invalid("station", str(exc)) from None
        raise values.Invalid(key.group(0), str(exc)[key.end():].lstrip(" =:") or str(exc)) from None
    names = None
    if "stations" in top:
        names = top["stations"]
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise values.Invalid("loads.stations", "expected a non-empty array of station names")
        names = tuple(names)
    try:
        chosen = stations_of(model, names)
    except InputError as exc:
        raise values.Invalid("loads.stations", str(exc)) from None
    load_names = tuple(n for s in chosen for n in s.loads)
    correlated = top.get("correlated", ["M1", "M2"])
    if not (isinstance(correlated, list) and len(correlated) == 2
            and all(q in ("f1", "f2", "f3", "M1", "M2", "M3") for q in correlated)):
        raise values.Invalid("loads.correlated", f"{correlated!r}: expected two load quantities, e.g. [\"M1\", \"M2\"]")
    airspeed = float(model.flight.airspeed)
    tuned = _tuned(doc["tuned"], t_end, airspeed) if "tuned" in doc else None
    turbulence = _turbulence(doc["turbulence"]) if "turbulence" in doc else None
    search = _search(doc["search"], tuned, t_end, airspeed, load_names) if "search" in doc else None
    if tuned is None and turbulence is None:
        raise values.Invalid("", "nothing to run: give a [tuned] or a [turbulence] table")
    return LoadsSpec(path, model, model_path, controller, design, payload, n_modes, step, t_end, workers, names,
                     extra, tuple(correlated), tuned, turbulence, search, load_names)


def _outlasts(h: float, start: float, airspeed: float, t_end: float) -> bool:
    return start + 2.0 * h / airspeed > t_end * (1 + 1e-12)


def _tuned(value, t_end: float, airspeed: float) -> TunedSpec:
    w = "tuned"
    t = values.table(value, w, ("U_ref_m_s", "H_ref_m"),
                     ("gradient_lengths_m", "H_min_m", "H_max_m", "count", "direction", "gust_start_s"))
    u_ref = _positive(t, "U_ref_m_s", w)
    h_ref = _positive(t, "H_ref_m", w)
    start = values.number(t.get("gust_start_s", 0.5), "tuned.gust_start_s", minimum=0.0)
    direction = values.choice(t.get("direction", "up"), "tuned.direction", ("up", "down"))
    if "gradient_lengths_m" in t:
        if any(k in t for k in ("H_min_m", "H_max_m", "count")):
            raise values.Invalid("tuned.gradient_lengths_m", "give either gradient_lengths_m or H_min_m, H_max_m "
                                 "and count, not both")
        hs = t["gradient_lengths_m"]
        if not isinstance(hs, list) or not hs:
            raise values.Invalid("tuned.gradient_lengths_m", "expected a non-empty array of lengths [m]")
        hs = [values.number(h, f"tuned.gradient_lengths_m[{i}]", minimum=0.0, exclusive=True)
              for i, h in enumerate(hs)]
        key = "tuned.gradient_lengths_m"
    else:
        missing = [k for k in ("H_min_m", "H_max_m", "count") if k not in t]
        if missing:
            raise values.Invalid(f"tuned.{missing[0]}", "missing: give gradient_lengths_m or H_min_m, H_max_m "
                                 "and count")
        low, high = _positive(t, "H_min_m", w), _positive(t, "H_max_m", w)
        if low > high:
            raise values.Invalid("tuned.H_min_m", f"{low:g} m > H_max_m = {high:g} m")
        count = values.integer(t["count"], "tuned.count", minimum=1)
        hs = list(np.geomspace(low, high, count)) if count > 1 else [low]
        key = "tuned.H_max_m"
    worst = max(hs)
    if _outlasts(worst, start, airspeed, t_end):
        raise values.Invalid(key, f"a gust of H = {worst:g} m lasts 2 H / V = {2 * worst / airspeed:.3g} s from "
                                  f"{start:g} s: it outlasts t_end_s = {t_end:g} s (V = {airspeed:g} m/s)")
    return TunedSpec(u_ref, h_ref, tuple(sorted(float(h) for h in hs)), direction, start)


def _turbulence(value) -> TurbulenceSpec:
    w = "turbulence"
    t = values.table(value, w, ("sigma_m_s", "scale_length_m", "seeds", "duration_s"), ("fade_in_s", "discard_s"))
    sigma = values.number(t["sigma_m_s"], "turbulence.sigma_m_s", minimum=0.0, exclusive=True)
    length = _positive(t, "scale_length_m", w)
    seeds = t["seeds"]
    if not isinstance(seeds, list) or not seeds:
        raise values.Invalid("turbulence.seeds", "expected a non-empty array of integers >= 0")
    seeds = tuple(values.integer(s, f"turbulence.seeds[{i}]", minimum=0) for i, s in enumerate(seeds))
    if len(set(seeds)) != len(seeds):
        raise values.Invalid("turbulence.seeds", f"{list(seeds)}: repeated seeds")
    duration = _positive(t, "duration_s", w)
    fade = values.number(t.get("fade_in_s", 2.0), "turbulence.fade_in_s", minimum=0.0)
    discard = values.number(t.get("discard_s", 5.0), "turbulence.discard_s", minimum=0.0)
    if discard >= duration:
        raise values.Invalid("turbulence.discard_s", f"{discard:g} s: must be shorter than duration_s = "
                                                      f"{duration:g} s")
    if fade > discard:
        raise values.Invalid("turbulence.fade_in_s", f"{fade:g} s: must not exceed discard_s = {discard:g} s "
                                                      "(the statistics would see the fade-in)")
    return TurbulenceSpec(sigma, length, seeds, duration, fade, discard)


def _search(value, tuned: TunedSpec | None, t_end: float, airspeed: float, load_names) -> SearchSpec:
    w = "search"
    t = values.table(value, w, ("load",), ("sense", "H_min_m", "H_max_m", "max_evaluations"))
    if tuned is None:
        raise values.Invalid("search", "the worst-case search tunes the [tuned] family: give a [tuned] table")
    load = values.lookup(t["load"], "search.load", load_names, "monitored load")
    sense = values.choice(t.get("sense", "max"), "search.sense", ("max", "min"))
    low = _positive(t, "H_min_m", w, tuned.gradient_lengths_m[0])
    high = _positive(t, "H_max_m", w, tuned.gradient_lengths_m[-1])
    if not low < high:
        raise values.Invalid("search.H_min_m", f"{low:g} m: must be below H_max_m = {high:g} m")
    if _outlasts(high, tuned.gust_start_s, airspeed, t_end):
        raise values.Invalid("search.H_max_m", f"a gust of H = {high:g} m outlasts t_end_s = {t_end:g} s")
    evaluations = values.integer(t.get("max_evaluations", 16), "search.max_evaluations", minimum=3)
    return SearchSpec(load, sense, low, high, evaluations)
