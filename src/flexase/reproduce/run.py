"""``flexase reproduce``: every quantitative result of the paper in one run.

Each section of :data:`flexase.reproduce.sections.SECTIONS` writes its figures into
``DIR/<section>/`` and its rows into ``DIR/<section>/rows.json``; a rerun with the same
settings takes a section's rows from there instead of running it again (judged anew
against the current paper table), and the Fig. 19
grid, a campaign, runs only the cases it has not recorded.  ``DIR/results.json`` holds
every row, ``DIR/index.html`` the page.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from flexase.errors import InputError
from flexase.reproduce.rows import VERDICTS, rejudged
from flexase.reproduce.sections import SECTIONS

__all__ = ["DEFAULT_DESIGN_FILE", "ReproduceReport", "ReproduceSettings", "reproduce", "settings_for"]

DEFAULT_DESIGN_FILE = "flying_wing_hinf_paper.toml"
"""The design file (in the models folder) of the controller of Fig. 11-21: the one that
follows the paper's Sec. IV.C (``--spec models/flying_wing_hinf.toml`` runs the shipped
default design instead)."""
COMPARE_DESIGN_FILE = "flying_wing_hinf.toml"
"""The design file (in the models folder) whose results are shown beside: the shipped one."""
CONTROLLER_SECTIONS = ("design", "gust_responses", "boundary", "contributions")
"""The sections that depend on the controller (run again with the comparison design)."""
COMPARE_FOLDER = "compare"
"""Subfolder of the output holding the comparison design's sections."""

_REPO = Path(__file__).resolve().parents[3]


def _shown(path: Path) -> str:
    """``path`` relative to the repository when it lies inside it, else as given."""
    try:
        return Path(path).resolve().relative_to(_REPO).as_posix()
    except ValueError:
        return str(path)


def _sha256(*paths: Path) -> str:
    """One SHA-256 over the contents of ``paths`` (in order)."""
    digest = hashlib.sha256()
    for path in paths:
        data = Path(path).read_bytes()
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


def _models_folder() -> Path:
    """The repository's ``models/`` beside ``src/``, else ``./models``."""
    here = Path(__file__).resolve().parents[3] / "models"
    return here if (here / "flying_wing.toml").is_file() else Path("models")


@dataclass(frozen=True)
class ReproduceSettings:
    """What a reproduction runs.

    Attributes
    ----------
    quick : bool
    models : Path
        Folder holding ``goland.toml``, ``flying_wing.toml`` and the design file.
    spec : Path
        The design file of the controller.
    compare_spec : Path or None
        A second design file whose controller-dependent results (:data:`CONTROLLER_SECTIONS`)
        are shown beside (None: none).
    n_modes : int or None
        Modes of the flying wing (None: the policy's, 150).
    flutter_modes : int or None
    payload_points : int
        Payloads of Fig. 5-7, 0 to 227 kg.
    durations_s, strengths_m_s : tuple of float
        DARPA gusts of Fig. 14-15 (at 0.2 m/s) and Fig. 16-17 (at t_g = 0.5 s).
    boundary_u_g_m_s, boundary_t_g_s : tuple of float
        The Fig. 19 grid.
    boundary_t_end_s : float
        Length of each Fig. 19 run [s].
    workers : int or None
        Local Dask workers of the Fig. 19 grid (None: one per core).
    scheduler : str or None
        Address of a Dask scheduler instead.
    """

    quick: bool
    models: Path
    spec: Path
    n_modes: int | None
    flutter_modes: int | None
    payload_points: int
    durations_s: tuple
    strengths_m_s: tuple
    boundary_u_g_m_s: tuple
    boundary_t_g_s: tuple
    boundary_t_end_s: float
    compare_spec: Path | None = None
    workers: int | None = None
    scheduler: str | None = None

    def shown(self) -> dict:
        """The settings as ``results.json`` records them: paths relative to the repository
        (or as given), without where the grid runs."""
        data = dataclasses.asdict(self)
        for name in ("workers", "scheduler"):
            data.pop(name)
        data["models"], data["spec"] = _shown(self.models), _shown(self.spec)
        data["compare_spec"] = None if self.compare_spec is None else _shown(self.compare_spec)
        return json.loads(json.dumps(data, default=str))

    def key(self) -> dict:
        """What a section's stored rows must have been computed with: the settings, the
        contents (SHA-256) of the two models and the design file instead of their paths,
        with the code of the sections and the ids of the paper's results (not their values
        or the reasons, judged anew), and the flexase version (not where the files lie or
        the grid runs)."""
        import flexase
        from flexase.reproduce import sections
        from flexase.reproduce.paper import PAPER

        data = self.shown()
        data.pop("models"), data.pop("spec"), data.pop("compare_spec")
        data["inputs_sha256"] = _sha256(self.models / "goland.toml", self.models / "flying_wing.toml", self.spec,
                                        Path(sections.__file__))
        data["results_sha256"] = hashlib.sha256("\n".join(PAPER).encode()).hexdigest()
        data["flexase_version"] = flexase.__version__
        return data


def settings_for(quick: bool = False, *, models=None, spec=None, compare_spec="default",
                 workers: int | None = None, scheduler: str | None = None) -> ReproduceSettings:
    """The settings of a full run (the paper's grids, the policy's 150 modes) or of a quick
    one (20 modes, 3 payloads, a 2 x 2 Fig. 19 grid; every result still computed).

    ``spec``: the design file (default :data:`DEFAULT_DESIGN_FILE` in the models folder);
    ``compare_spec``: the design file shown beside it (``"default"``:
    :data:`COMPARE_DESIGN_FILE` in the models folder unless ``spec`` is that file; None:
    none).

    Raises
    ------
    InputError
        A models folder without the paper's models, a missing design file, ``workers`` < 1.
    """
    folder = Path(models) if models is not None else _models_folder()
    for name in ("goland.toml", "flying_wing.toml"):
        if not (folder / name).is_file():
            raise InputError(f"models folder {folder}: no {name} (give --models, the repository's models/)")
    design = Path(spec) if spec is not None else folder / DEFAULT_DESIGN_FILE
    if not design.is_file():
        raise InputError(f"design file {design}: no such file")
    if compare_spec == "default":
        shipped = folder / COMPARE_DESIGN_FILE
        compare_spec = shipped if shipped.is_file() and shipped.resolve() != design.resolve() else None
    if compare_spec is not None:
        compare_spec = Path(compare_spec)
        if not compare_spec.is_file():
            raise InputError(f"comparison design file {compare_spec}: no such file")
    if workers is not None and workers < 1:
        raise InputError(f"workers = {workers}: must be >= 1")
    common = {"models": folder, "spec": design, "compare_spec": compare_spec, "workers": workers,
              "scheduler": scheduler}
    if quick:
        return ReproduceSettings(quick=True, n_modes=20, flutter_modes=None, payload_points=3,
                                 durations_s=(0.5, 2.0), strengths_m_s=(0.2, 2.0), boundary_u_g_m_s=(1.0, 2.0),
                                 boundary_t_g_s=(1.0, 5.0), boundary_t_end_s=30.0, **common)
    return ReproduceSettings(quick=False, n_modes=None, flutter_modes=None, payload_points=11,
                             durations_s=(0.5, 1.0, 2.0, 5.0), strengths_m_s=(0.2, 0.5, 1.0, 2.0),
                             boundary_u_g_m_s=(0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
                             boundary_t_g_s=(1.0, 2.0, 3.0, 5.0, 7.0, 10.0), boundary_t_end_s=60.0, **common)


@dataclass
class ReproduceReport:
    """The rows of a reproduction (:func:`reproduce`).

    Attributes
    ----------
    rows : list of dict
        Every result (keys :data:`flexase.reproduce.rows.ROW_KEYS`); with a comparison
        design, ``compare_value`` and ``compare_figure`` too (None where the result does not
        depend on the controller).
    counts : dict
        Rows per verdict.
    reused : list of str
        Sections taken from an earlier run (``compare/<section>`` for the comparison design).
    files : list of str
        ``results.json``, ``index.html``.
    """

    rows: list
    counts: dict
    reused: list
    files: list

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class _Bar:
    """Work done / total with elapsed time and an ETA on stderr (one line per step)."""

    def __init__(self, total: int, stream=None, width: int = 30):
        self.total, self.done, self.width = total, 0, width
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.monotonic()

    def step(self, what: str, amount: int = 1) -> None:
        self.done = min(self.total, self.done + amount)
        elapsed = time.monotonic() - self.start
        eta = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        filled = int(self.width * self.done / self.total)
        self.stream.write(f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}  {what}  "
                          f"elapsed {elapsed:.0f} s  ETA {eta:.0f} s\n")
        self.stream.flush()


# Rough cost of each section in units of one Fig. 19 case, for the bar.
_WEIGHT = {"goland": 1, "modes": 1, "payload": 4, "open_loop": 2, "design": 4, "gust_responses": 6,
           "contributions": 4}


def _section(name: str, run, settings: ReproduceSettings, folder: Path, key: dict, bar, prefix: str = ""):
    """(rows, reused) of one section run into ``folder`` (its stored rows when they were
    computed with ``key``); figure names relative to the output folder."""
    stored = folder / "rows.json"
    label = f"{prefix}{name}"
    if stored.is_file():
        saved = json.loads(stored.read_text())
        if saved.get("settings") == key:
            bar.step(f"{label} (from the earlier run)", _WEIGHT.get(name, _cases(settings)))
            return [rejudged(row) for row in saved["rows"]], True
    folder.mkdir(parents=True, exist_ok=True)
    if name == "boundary":
        section = run(settings, folder, on_case=lambda case: bar.step(
            f"{prefix}Fig. 19 u_g = {case.u_g_m_s:g} m/s, t_g = {case.t_g_s:g} s: {case.outcome}"))
    else:
        section = run(settings, folder)
        bar.step(label, _WEIGHT[name])
    for row in section:
        if row["figure"] is not None:
            row["figure"] = f"{prefix}{name}/{row['figure']}"
    stored.write_text(json.dumps({"settings": key, "rows": section}, indent=1))
    return section, False


def _cases(settings: ReproduceSettings) -> int:
    return len(settings.boundary_u_g_m_s) * len(settings.boundary_t_g_s)


def reproduce(out, settings: ReproduceSettings | None = None, *, progress: bool = True) -> ReproduceReport:
    """Run every section into the folder ``out`` (reusing what an earlier run with the same
    settings left there), the controller-dependent ones again into ``out/compare`` with the
    comparison design, and write ``results.json`` and ``index.html``.

    Raises
    ------
    InputError
        Bad settings or models (:func:`settings_for`).
    SolverError
        A trim or design that fails.
    """
    from flexase.reproduce.page import write_page

    settings = settings or settings_for()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    compare = None if settings.compare_spec is None else \
        dataclasses.replace(settings, spec=settings.compare_spec, compare_spec=None)
    total = sum(_WEIGHT.values()) + _cases(settings)
    if compare is not None:
        total += sum(_WEIGHT.get(name, 0) for name in CONTROLLER_SECTIONS) + _cases(settings)
    bar = _Bar(total, stream=None if progress else _Null())
    rows, reused = [], []
    key = settings.key()
    for name, run in SECTIONS.items():
        section, again = _section(name, run, settings, out / name, key, bar)
        rows += section
        reused += [name] if again else []
    if compare is not None:
        beside = {}
        compare_key = compare.key()
        for name in CONTROLLER_SECTIONS:
            section, again = _section(name, SECTIONS[name], compare, out / COMPARE_FOLDER / name, compare_key,
                                      bar, prefix=f"{COMPARE_FOLDER}/")
            beside.update((row["id"], row) for row in section)
            reused += [f"{COMPARE_FOLDER}/{name}"] if again else []
        for row in rows:
            other = beside.get(row["id"], {})
            row["compare_value"], row["compare_figure"] = other.get("flexase_value"), other.get("figure")
    counts = {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}
    data = {"quick": settings.quick, "settings": settings.shown(), "counts": counts, "rows": rows}
    (out / "results.json").write_text(json.dumps(data, indent=1))
    write_page(out / "index.html", data, out)
    return ReproduceReport(rows=rows, counts=counts, reused=reused, files=["results.json", "index.html"])


class _Null:
    def write(self, text):
        pass

    def flush(self):
        pass
