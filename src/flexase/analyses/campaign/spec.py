"""Campaign spec files: the TOML file ``flexase campaign`` reads, validated, and its grid.

A spec names the model, the controller (a file, or ``"design"``), the basis, the step and
run length, the route, and the grid: payloads x airspeeds x every ``[[grid.gust]]`` table's
own product of strengths and durations (or gradient lengths).  Relative paths are relative
to the spec file.  Every problem raises one :class:`flexase.errors.SpecError` naming the
file, the key and the reason; unknown keys are errors.  The tables are documented in
docs/campaigns.md ("Campaign spec files")::

    [campaign]
    model = "flying_wing.toml"
    controller = "design"            # or a controller file (.npz)
    route = "in-process"             # or "fmu"
    n_modes = 16
    step_s = 0.05
    t_end_s = 5.0

    [grid]
    payload_kg = [227.0]
    airspeed_m_s = [12.2]

    [[grid.gust]]
    kind = "darpa"
    u_g_m_s = [1.0, 2.0]
    t_g_s = [1.0]

Each case gets a stable ``case_id`` (:func:`case_id`): a hash of its parameters and of
everything else its result depends on (model and controller file contents, basis, step,
run length, route, limits, options), so a rerun into the same folder recognises the cases
it has already recorded.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from itertools import product
from pathlib import Path

from flexase import limits as resource
from flexase.analyses.campaign.case_data import TURBULENCE_FIELDS, CaseParameters, limits_option
from flexase.analyses.campaign.gust_tables import (GUST_KEYS, GustAxes, SearchSpec, gust_axes, gust_count,
                                                   number_list, search_spec)
from flexase.dynamics.actuators import ActuatorLimits
from flexase.errors import InputError, ModelError, SpecError
from flexase.fmi.controller_file import load_controller
from flexase.model import load_model, values
from flexase.model.source import read_document
from flexase.synthesis.spec import default_spec_path, load_design_spec

__all__ = ["CampaignSpec", "GustAxes", "ROUTES", "SPEC_TABLES", "case_id", "load_spec", "spec_from_dict"]

ROUTES = ("in-process", "fmu")
SPEC_TABLES = {
    "campaign": (("model", "controller", "t_end_s"),
                 ("route", "n_modes", "step_s", "attitude_limit_deg", "settle_fraction", "bending_moment",
                  "stations")),
    "grid": (("gust",), ("payload_kg", "airspeed_m_s")),
    "grid.gust": (("kind",), tuple(dict.fromkeys(k for r, o in GUST_KEYS.values() for k in (*r, *o)))),
    "design": ((), ("payload_kg", "spec")),
    "limits": ((), ("deflection_deg", "rate_deg_s", "bandwidth_rad_s")),
    "fmu": (("plant", "controller"), ()),
    "search": (("load",), ("sense", "gust", "H_min_m", "H_max_m", "max_evaluations")),
}
"""(required, optional) keys of every table of a spec file."""


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec (:func:`load_spec`).

    Attributes
    ----------
    path : Path
        The spec file (where messages point).
    model_path : Path
    controller_path : Path or None
        None: designed by a worker at the start (``controller = "design"``) with the
        ``design`` options (``payload_kg``) and the design file ``design_spec``.
    route : {"in-process", "fmu"}
    n_modes : int or None
    step_s, t_end_s, attitude_limit_deg, settle_fraction : float
    bending_moment : str or None
    payloads_kg, airspeeds_m_s : tuple of float
    gusts : tuple of GustAxes
    stations : tuple of str
        The load stations monitored in every case (``campaign.stations``, default every
        station of the model: :mod:`flexase.analyses.loads.stations`); ``loads`` their
        loads' names and ``load_stations`` the station of each.
    search : SearchSpec or None
        The ``[search]`` table: the worst-case H of a tuned family
        (:mod:`flexase.analyses.campaign.search`).
    plant_fmu, controller_fmu : Path or None
        Prebuilt FMUs of the ``fmu`` route (None: a worker builds them).
    design_spec : Path or None
        The H-infinity design file of ``controller = "design"`` (``design.spec``, default
        the model's ``<model stem>_hinf.toml``).
    options : dict
        Plant and closed-loop options handed to every case: ``actuator_limits`` (the
        ``[limits]`` table, :func:`flexase.analyses.campaign.case_data.limits_option`).
    """

    path: Path
    model_path: Path
    controller_path: Path | None
    route: str
    n_modes: int | None
    step_s: float
    t_end_s: float
    attitude_limit_deg: float
    settle_fraction: float
    bending_moment: str | None
    payloads_kg: tuple
    airspeeds_m_s: tuple
    gusts: tuple
    design: dict = field(default_factory=dict)
    plant_fmu: Path | None = None
    controller_fmu: Path | None = None
    design_spec: Path | None = None
    options: dict = field(default_factory=dict)
    stations: tuple = ()
    loads: tuple = ()
    load_stations: tuple = ()
    search: SearchSpec | None = None

    def cases(self) -> list[CaseParameters]:
        """Every case of the grid, payload outermost (cases sharing a plant are adjacent)."""
        cases, seen = [], set()
        for payload, airspeed in product(self.payloads_kg, self.airspeeds_m_s):
            for gust in self.gusts:
                for fields_ in gust.case_fields():
                    case = CaseParameters(payload, airspeed, gust.kind, gust.shape, **fields_)
                    if case not in seen:
                        seen.add(case)
                        cases.append(case)
        return cases


def case_id(case: CaseParameters, identity: dict) -> str:
    """A stable 16-hex-digit id of ``case`` under the campaign ``identity`` (a JSON-able dict
    of everything else the result depends on)."""
    parameters = {k: v for k, v in asdict(case).items() if not (k in TURBULENCE_FIELDS and v is None)}
    text = json.dumps({"case": parameters, "campaign": identity}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_spec(path) -> CampaignSpec:
    """Read and validate a campaign spec file (see the module docstring).

    Raises
    ------
    SpecError
        A missing or unreadable file, bad TOML, an unknown or missing key, a value out of
        range, a model or controller file that does not exist, a bad model file.
    ResourceError
        A grid of more cases than :data:`flexase.limits.POINTS`, a case of more steps than
        :data:`flexase.limits.STEPS`, a basis beyond :data:`flexase.limits.MEMORY`.
    """
    path = Path(values.argument(path, "path", values.file_name))
    return spec_from_dict(read_document(path, SpecError), path)


def _file(value, where: str, base: Path) -> Path:
    target = Path(values.name(value, where))
    target = target if target.is_absolute() else base / target
    if target.exists() and not target.is_file():
        raise values.Invalid(where, f"{target}: is not a regular file (a folder, FIFO or device); give a file")
    if not target.is_file():
        raise values.Invalid(where, f"no such file: {target}")
    return target


def spec_from_dict(data: dict, path, base: Path | None = None) -> CampaignSpec:
    """Validate a spec given as its TOML tables (``path`` names it in messages; relative
    file names are relative to ``base``, default the spec file's folder).

    Raises
    ------
    SpecError
    """
    path = Path(values.argument(path, "path", values.file_name))
    base = path.parent if base is None else Path(values.argument(base, "base", values.file_name))
    try:
        return _validated(data, path, base)
    except values.Invalid as exc:
        raise SpecError(path, exc.where, exc.reason) from None


def _length(value) -> int:
    return len(value) if isinstance(value, list) else 1


def _check_grid(path: Path, grid: dict, entries: list) -> None:
    """Refuse a grid of more cases than :data:`flexase.limits.POINTS` from the lengths of its
    lists, before any list is validated or any case made."""
    count = _length(grid.get("payload_kg", 0.0)) * _length(grid.get("airspeed_m_s", 0.0)) * sum(
        gust_count(e) for e in entries if isinstance(e, dict))
    resource.check_count(resource.POINTS, count, f"{path}: grid: a campaign of payloads x airspeeds x gusts",
                         "split the grid into several campaigns (or raise the limit)")


def _validated(data: dict, path: Path, base: Path) -> CampaignSpec:
    values.table(data, "", required=("campaign", "grid"), optional=("design", "fmu", "limits", "search"))
    top = values.table(data["campaign"], "campaign", *SPEC_TABLES["campaign"])
    model_path = _file(top["model"], "campaign.model", base)
    try:
        model = load_model(model_path)
    except ModelError as exc:
        raise values.Invalid("campaign.model", str(exc)) from None
    if model.boundary != "free":
        raise values.Invalid("campaign.model", f"{model_path}: a gust campaign needs a free-flying model "
                                               "(boundary = \"free\")")
    controller = values.name(top["controller"], "campaign.controller")
    controller_path = None if controller == "design" else _file(controller, "campaign.controller", base)
    if controller_path is not None and controller_path.suffix.lower() == ".fmu":
        raise values.Invalid("campaign.controller", f"{controller_path}: give the controller file (.npz) the FMU "
                                                    "was built from, not the FMU")
    if controller_path is not None:
        try:
            load_controller(controller_path)
        except InputError as exc:
            raise values.Invalid("campaign.controller", str(exc)) from None
    route = values.choice(top.get("route", "in-process"), "campaign.route", ROUTES)
    n_dof = 6 * model.n_nodes
    n_modes = values.integer(top["n_modes"], "campaign.n_modes", minimum=7) if "n_modes" in top else None
    if n_modes is not None and n_modes > n_dof:
        raise values.Invalid("campaign.n_modes", f"{n_modes} modes: the model has {model.n_nodes} nodes, at most "
                                                 f"{n_dof} modes")
    step = values.number(top.get("step_s", 0.02), "campaign.step_s", minimum=0.0, exclusive=True)
    t_end = values.number(top["t_end_s"], "campaign.t_end_s", minimum=0.0, exclusive=True)
    # a case keeps its closed loop's trajectory: 4 n_modes + 7 plant states per step (and the controller's)
    resource.check_run(t_end, step, None if n_modes is None else 4 * n_modes + 7,
                       what=f"{path}: campaign: every case, a run", advice="lengthen campaign.step_s or shorten "
                       "campaign.t_end_s")
    if n_modes is not None:
        resource.check_memory(resource.basis_bytes(n_modes, model.n_nodes), f"{path}: campaign.n_modes = "
                              f"{n_modes} on {model.n_nodes} nodes", "use fewer modes")
    limit = values.number(top.get("attitude_limit_deg", 45.0), "campaign.attitude_limit_deg", minimum=0.0,
                          exclusive=True)
    settle = values.number(top.get("settle_fraction", 0.2), "campaign.settle_fraction", minimum=0.0,
                           maximum=1.0, exclusive=True)
    moment = top.get("bending_moment")
    if moment is not None:
        moment = values.lookup(moment, "campaign.bending_moment", [m.name for m in model.measurements],
                               "measurement")
    if route == "fmu":
        steps = t_end / step
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise values.Invalid("campaign.t_end_s", f"must be a multiple of step_s = {step:g} s on the fmu route")

    grid = values.table(data["grid"], "grid", *SPEC_TABLES["grid"])
    if "payload_kg" in grid:
        if model.payload is None:
            raise values.Invalid("grid.payload_kg", f"{model_path} has no [payload] table")
        payloads = number_list(grid["payload_kg"], "grid.payload_kg", minimum=0.0)
        heavy = [p for p in payloads if p > model.payload.max_mass]
        if heavy:
            raise values.Invalid("grid.payload_kg", f"{heavy[0]:g} kg is above the model's max_mass_kg = "
                                                    f"{model.payload.max_mass:g}")
    else:
        payloads = (float(model.payload.mass) if model.payload is not None else 0.0,)
    airspeeds = number_list(grid.get("airspeed_m_s", model.flight.airspeed), "grid.airspeed_m_s", minimum=0.0,
                        exclusive=True)
    gusts = []
    entries = values.tables(grid["gust"], "grid.gust", nonempty=True)
    _check_grid(path, grid, entries)
    for i, entry in enumerate(entries):
        gusts.append(gust_axes(entry, f"grid.gust[{i}]", airspeeds, t_end))
    stations, loads, load_stations = _stations(model, top.get("stations"))
    search = None
    if "search" in data:
        search = search_spec(values.table(data["search"], "search", *SPEC_TABLES["search"]), gusts, loads,
                             min(airspeeds), t_end)

    design, design_spec = {}, None
    if "design" in data and controller_path is not None:
        raise values.Invalid("design", "only with campaign.controller = \"design\"")
    if controller_path is None:
        table = values.table(data.get("design", {}), "design", *SPEC_TABLES["design"])
        if "payload_kg" in table:
            if model.payload is None:
                raise values.Invalid("design.payload_kg", f"{model_path} has no [payload] table")
            design["payload_kg"] = values.number(table["payload_kg"], "design.payload_kg", minimum=0.0,
                                                 maximum=model.payload.max_mass)
        if "spec" in table:
            design_spec = _file(table["spec"], "design.spec", base)
        else:
            design_spec = default_spec_path(model_path)
            if not design_spec.is_file():
                raise values.Invalid("design.spec", f"the model's design file {design_spec} does not exist; "
                                                    "give one")
        try:
            load_design_spec(design_spec)
        except InputError as exc:
            raise values.Invalid("design.spec", str(exc)) from None
    options = {}
    if "limits" in data:
        table = values.table(data["limits"], "limits", *SPEC_TABLES["limits"])
        actuator = {k: values.number(table[k], f"limits.{k}", minimum=0.0, exclusive=True)
                    for k in ("deflection_deg", "rate_deg_s", "bandwidth_rad_s") if k in table}
        limits = ActuatorLimits.uniform([g.name for g in model.control_groups], **actuator)
        if limits.active:
            options["actuator_limits"] = limits_option(limits)
    plant_fmu = controller_fmu = None
    if "fmu" in data:
        if route != "fmu":
            raise values.Invalid("fmu", "only with campaign.route = \"fmu\"")
        fmus = values.table(data["fmu"], "fmu", *SPEC_TABLES["fmu"])
        plant_fmu = _file(fmus["plant"], "fmu.plant", base)
        controller_fmu = _file(fmus["controller"], "fmu.controller", base)
    return CampaignSpec(path=path, model_path=model_path, controller_path=controller_path, route=route,
                        n_modes=n_modes, step_s=step, t_end_s=t_end, attitude_limit_deg=limit, settle_fraction=settle,
                        bending_moment=moment, payloads_kg=payloads, airspeeds_m_s=airspeeds, gusts=tuple(gusts),
                        design=design, plant_fmu=plant_fmu, controller_fmu=controller_fmu,
                        design_spec=design_spec, options=options, stations=stations, loads=loads,
                        load_stations=load_stations, search=search)


def _stations(model, asked) -> tuple:
    """(station names, load names, each load's station) of ``campaign.stations`` (default:
    every load station of the model, none if it has no load measurement)."""
    from flexase.analyses.loads.stations import stations_of

    if asked is not None:
        if not isinstance(asked, list) or not asked or not all(isinstance(n, str) for n in asked):
            raise values.Invalid("campaign.stations", "expected a non-empty array of station names")
        if len(set(asked)) != len(asked):
            raise values.Invalid("campaign.stations", f"a station named twice ({asked})")
    try:
        chosen = stations_of(model, asked)
    except InputError as exc:
        if asked is None:  # a model without load measurements: no station columns
            return (), (), ()
        raise values.Invalid("campaign.stations", str(exc)) from None
    return (tuple(st.name for st in chosen), tuple(n for st in chosen for n in st.loads),
            tuple(st.name for st in chosen for _ in st.loads))
