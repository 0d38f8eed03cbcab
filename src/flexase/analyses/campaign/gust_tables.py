"""The ``[[grid.gust]]`` tables of a campaign spec: one reader per gust kind.

* ``darpa``: ``u_g_m_s`` x ``t_g_s`` (eq. 45);
* ``one_minus_cosine``: ``u_g_m_s`` x ``gradient_length_m`` (1-cos of gradient length H);
* ``tuned_one_minus_cosine``: the tuned 1-cos family ``U = U_ref (H / H_ref)^(1/6)``
  (CS-25.341) over ``gradient_length_m`` or ``count`` lengths log-spaced over
  [``H_min_m``, ``H_max_m``], ``direction`` up or down;
* ``von_karman``: continuous turbulence, ``sigma_m_s`` x ``scale_length_m`` x ``seeds``,
  records of ``duration_s`` faded in over ``fade_in_s``.

Each table's keys are those of its kind (another kind's key is refused, named); every
gust, the turbulence record too, must end before the last :data:`SETTLE_WINDOW` of the
run, so that the return to the trim can be judged.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from flexase.analyses.campaign.case_data import CAMPAIGN_GUST_KINDS, SETTLE_WINDOW
from flexase.model import values
from flexase.params import GUST_SHAPES

__all__ = ["GUST_KEYS", "GustAxes", "SearchSpec", "gust_axes", "gust_count", "number_list", "search_spec"]

GUST_KEYS = {
    "darpa": (("u_g_m_s", "t_g_s"), ("shape",)),
    "one_minus_cosine": (("u_g_m_s", "gradient_length_m"), ("shape",)),
    "tuned_one_minus_cosine": (("U_ref_m_s", "H_ref_m"),
                               ("gradient_length_m", "H_min_m", "H_max_m", "count", "direction", "shape")),
    "von_karman": (("sigma_m_s", "scale_length_m", "seeds", "duration_s"), ("fade_in_s", "shape")),
}
"""(required, optional) keys of a ``[[grid.gust]]`` table of each kind, besides ``kind``."""
DEFAULT_SHAPE = {"darpa": "cosine", "one_minus_cosine": "cosine", "tuned_one_minus_cosine": "uniform",
                 "von_karman": "uniform"}
"""The spanwise shape of each kind without ``shape``: eq. 45's for the paper's gusts,
uniform for the loads kinds (the certification gusts are one-dimensional)."""
DIRECTIONS = {"up": -1.0, "down": 1.0}
"""Sign of ``u_g_m_s`` (> 0 blows down, eq. 45) of a tuned gust of each direction."""


@dataclass(frozen=True)
class GustAxes:
    """One ``[[grid.gust]]`` table: its kind, shape and value lists.

    ``tuned_one_minus_cosine`` pairs ``u_g_m_s`` with ``gradient_length_m`` (one U per H);
    the other kinds take the product of their lists.  ``t_g_s`` is the DARPA duration, or
    (one value) the turbulence record's length.
    """

    kind: str
    shape: str
    u_g_m_s: tuple = ()
    t_g_s: tuple = ()
    gradient_length_m: tuple = ()
    sigma_m_s: tuple = ()
    scale_length_m: tuple = ()
    seeds: tuple = ()
    fade_in_s: float | None = None
    u_ref_m_s: float | None = None
    h_ref_m: float | None = None
    direction: str | None = None

    def tuned_u_g_m_s(self, gradient_length_m: float) -> float:
        """A tuned family's ``u_g_m_s`` (signed, eq. 45's convention) at H [m]."""
        return DIRECTIONS[self.direction] * self.u_ref_m_s * (gradient_length_m / self.h_ref_m) ** (1.0 / 6.0)

    def case_fields(self):
        """Each case's gust fields (dicts of :class:`CaseParameters` keywords)."""
        from itertools import product

        if self.kind == "darpa":
            return [{"u_g_m_s": u, "t_g_s": t} for u, t in product(self.u_g_m_s, self.t_g_s)]
        if self.kind == "one_minus_cosine":
            return [{"u_g_m_s": u, "gradient_length_m": h} for u, h in product(self.u_g_m_s, self.gradient_length_m)]
        if self.kind == "tuned_one_minus_cosine":
            return [{"u_g_m_s": u, "gradient_length_m": h} for u, h in zip(self.u_g_m_s, self.gradient_length_m)]
        return [{"u_g_m_s": 0.0, "t_g_s": self.t_g_s[0], "sigma_m_s": s, "scale_length_m": length, "seed": k,
                 "fade_in_s": self.fade_in_s}
                for s, length, k in product(self.sigma_m_s, self.scale_length_m, self.seeds)]


def _length(value) -> int:
    return len(value) if isinstance(value, list) else 1


def gust_count(entry: dict) -> int:
    """Cases of one (unvalidated) gust table, from its lists' lengths (for the grid limit)."""
    kind = entry.get("kind")
    if kind == "tuned_one_minus_cosine":
        count = entry.get("count", 1)
        n = count if isinstance(count, int) and not isinstance(count, bool) and count > 0 else 1
        return _length(entry["gradient_length_m"]) if "gradient_length_m" in entry else n
    if kind == "von_karman":
        return _length(entry.get("sigma_m_s", 0.0)) * _length(entry.get("scale_length_m", 0.0)) * \
            _length(entry.get("seeds", 0))
    return _length(entry.get("u_g_m_s", 0.0)) * _length(entry.get("t_g_s", entry.get("gradient_length_m", 0.0)))


def number_list(value, where: str, *, minimum=None, exclusive=False) -> tuple:
    """A number or a non-empty array of numbers, as a tuple of floats (``where`` names the key
    in the error; raises :class:`flexase.model.values.Invalid`)."""
    items = value if isinstance(value, list) else [value]
    if not items:
        raise values.Invalid(where, "must list at least one value")
    return tuple(values.number(v, f"{where}[{i}]" if isinstance(value, list) else where, minimum=minimum,
                               exclusive=exclusive) for i, v in enumerate(items))


def _seeds(value, where: str) -> tuple:
    items = value if isinstance(value, list) else [value]
    if not items:
        raise values.Invalid(where, "must list at least one seed")
    seeds = tuple(values.integer(v, f"{where}[{i}]" if isinstance(value, list) else where, minimum=0)
                  for i, v in enumerate(items))
    if len(set(seeds)) != len(seeds):
        raise values.Invalid(where, f"the seeds must be distinct (got {list(seeds)})")
    return seeds


def _fits(longest: float, where: str, t_end: float, what: str) -> None:
    if longest >= (1.0 - SETTLE_WINDOW) * t_end:
        raise values.Invalid(where, f"{what} lasts {longest:g} s: the last {SETTLE_WINDOW:.0%} of the run "
                                    f"(t_end_s = {t_end:g}) must come after it")


def gust_axes(entry: dict, where: str, airspeeds: tuple, t_end: float) -> GustAxes:
    """Validate one ``[[grid.gust]]`` table (``where`` names it in messages).

    Raises
    ------
    flexase.model.values.Invalid
        An unknown key or one of another kind, a missing key, a value out of range, a gust
        that outlasts the run's first 80% (the key named).
    """
    if "kind" not in entry:
        raise values.Invalid(f"{where}.kind", "missing required key 'kind'")
    kind = values.choice(entry["kind"], f"{where}.kind", CAMPAIGN_GUST_KINDS)
    required, optional = GUST_KEYS[kind]
    for key in entry:
        if key == "kind" or key in required or key in optional:
            continue
        owners = [k for k, (r, o) in GUST_KEYS.items() if key in r or key in o]
        raise values.Invalid(f"{where}.{key}", f"not a key of a {kind!r} gust (a key of {owners[0]!r})" if owners
                             else f"unknown key (keys of a {kind!r} gust: {', '.join((*required, *optional))})")
    for key in required:
        if key not in entry:
            raise values.Invalid(f"{where}.{key}", f"missing required key '{key}' of a {kind!r} gust")
    shape = values.choice(entry.get("shape", DEFAULT_SHAPE[kind]), f"{where}.shape", GUST_SHAPES)
    slowest = min(airspeeds)
    if kind == "darpa":
        lengths = number_list(entry["t_g_s"], f"{where}.t_g_s", minimum=0.0, exclusive=True)
        _fits(max(lengths), f"{where}.t_g_s", t_end, "the longest gust")
        return GustAxes(kind, shape, u_g_m_s=number_list(entry["u_g_m_s"], f"{where}.u_g_m_s"), t_g_s=lengths)
    if kind == "one_minus_cosine":
        lengths = number_list(entry["gradient_length_m"], f"{where}.gradient_length_m", minimum=0.0, exclusive=True)
        _fits(2.0 * max(lengths) / slowest, f"{where}.gradient_length_m", t_end, "the longest gust")
        return GustAxes(kind, shape, u_g_m_s=number_list(entry["u_g_m_s"], f"{where}.u_g_m_s"),
                        gradient_length_m=lengths)
    if kind == "tuned_one_minus_cosine":
        return _tuned(entry, where, shape, slowest, t_end)
    duration = values.number(entry["duration_s"], f"{where}.duration_s", minimum=0.0, exclusive=True)
    _fits(duration, f"{where}.duration_s", t_end, "the turbulence record")
    fade = values.number(entry.get("fade_in_s", 2.0), f"{where}.fade_in_s", minimum=0.0)
    if fade > duration:
        raise values.Invalid(f"{where}.fade_in_s", f"{fade:g} s: longer than the record (duration_s = "
                                                   f"{duration:g})")
    return GustAxes(kind, shape, t_g_s=(duration,),
                    sigma_m_s=number_list(entry["sigma_m_s"], f"{where}.sigma_m_s", minimum=0.0, exclusive=True),
                    scale_length_m=number_list(entry["scale_length_m"], f"{where}.scale_length_m", minimum=0.0,
                                           exclusive=True),
                    seeds=_seeds(entry["seeds"], f"{where}.seeds"), fade_in_s=fade)


def _tuned(entry: dict, where: str, shape: str, slowest: float, t_end: float) -> GustAxes:
    from flexase.analyses.loads.tuned import TunedGustFamily

    u_ref = values.number(entry["U_ref_m_s"], f"{where}.U_ref_m_s", minimum=0.0, exclusive=True)
    h_ref = values.number(entry["H_ref_m"], f"{where}.H_ref_m", minimum=0.0, exclusive=True)
    direction = values.choice(entry.get("direction", "up"), f"{where}.direction", tuple(DIRECTIONS))
    ranged = [k for k in ("H_min_m", "H_max_m", "count") if k in entry]
    if "gradient_length_m" in entry:
        if ranged:
            raise values.Invalid(f"{where}.{ranged[0]}", "give gradient_length_m or H_min_m, H_max_m and count, "
                                                        "not both")
        lengths = number_list(entry["gradient_length_m"], f"{where}.gradient_length_m", minimum=0.0, exclusive=True)
        longest_key = f"{where}.gradient_length_m"
    else:
        missing = [k for k in ("H_min_m", "H_max_m", "count") if k not in entry]
        if missing:
            raise values.Invalid(f"{where}.{missing[0]}", "missing: give gradient_length_m, or H_min_m, H_max_m "
                                                         "and count")
        h_min = values.number(entry["H_min_m"], f"{where}.H_min_m", minimum=0.0, exclusive=True)
        h_max = values.number(entry["H_max_m"], f"{where}.H_max_m", minimum=h_min)
        count = values.integer(entry["count"], f"{where}.count", minimum=1)
        family = TunedGustFamily(u_ref, h_ref, h_min, h_max, slowest)
        lengths = tuple(float(h) for h in family.grid(count))
        longest_key = f"{where}.H_max_m"
    _fits(2.0 * max(lengths) / slowest, longest_key, t_end, "the longest gust")
    axes = GustAxes("tuned_one_minus_cosine", shape, gradient_length_m=lengths, u_ref_m_s=u_ref, h_ref_m=h_ref,
                    direction=direction)
    return dataclasses.replace(axes, u_g_m_s=tuple(axes.tuned_u_g_m_s(h) for h in lengths))


@dataclass(frozen=True)
class SearchSpec:
    """The ``[search]`` table: the worst-case H of a tuned family, at every payload and
    airspeed of the grid.

    Attributes
    ----------
    load : str
        The monitored load tuned (a station load of the campaign).
    sense : {"max", "min"}
        Its largest (``<load>_max``) or smallest (``<load>_min``) value over a run.
    gust : int
        Index of the ``[[grid.gust]]`` table of the family (``tuned_one_minus_cosine``).
    h_min_m, h_max_m : float
        The search range [m], 0 < H_min < H_max.
    max_evaluations : int
        Most runs of each search (>= 3).
    """

    load: str
    sense: str
    gust: int
    h_min_m: float
    h_max_m: float
    max_evaluations: int


def search_spec(table: dict, gusts: list, loads: tuple, slowest: float, t_end: float) -> SearchSpec:
    """Validate the ``[search]`` table (keys checked by the caller).

    Raises
    ------
    flexase.model.values.Invalid
        A load that is not monitored, no tuned table, a bad range, a gust outlasting the run.
    """
    load = values.name(table["load"], "search.load")
    if load not in loads:
        raise values.Invalid("search.load", f"{load!r} is not a monitored load (monitored: "
                                            f"{', '.join(loads) or 'none: the model has no f/M measurement'})")
    sense = values.choice(table.get("sense", "max"), "search.sense", ("max", "min"))
    tuned = [i for i, g in enumerate(gusts) if g.kind == "tuned_one_minus_cosine"]
    if "gust" in table:
        index = values.integer(table["gust"], "search.gust", minimum=0)
        if index not in tuned:
            raise values.Invalid("search.gust", f"grid.gust[{index}] is not a tuned_one_minus_cosine table "
                                                f"(those are {tuned or 'none'})")
    elif not tuned:
        raise values.Invalid("search", "needs a [[grid.gust]] table of kind = \"tuned_one_minus_cosine\"")
    else:
        index = tuned[0]
    lengths = gusts[index].gradient_length_m
    h_min = values.number(table.get("H_min_m", min(lengths)), "search.H_min_m", minimum=0.0, exclusive=True)
    h_max = values.number(table.get("H_max_m", max(lengths)), "search.H_max_m", minimum=h_min, exclusive=True)
    _fits(2.0 * h_max / slowest, "search.H_max_m", t_end, "the longest gust of the search")
    count = values.integer(table.get("max_evaluations", 16), "search.max_evaluations", minimum=3)
    return SearchSpec(load, sense, index, h_min, h_max, count)
