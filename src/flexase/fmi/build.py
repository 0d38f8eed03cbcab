"""Build the FMUs and the closed-loop SSP, reproducibly (library behind ``build_fmu.py``).

Products (in ``out_dir``):

* ``HinfController.fmu`` -- :func:`build_controller_fmu`: ``fmu_src/HinfController.py``
  with the controller file bundled as ``resources/controller.npz``;
* ``FlexibleAircraft.fmu`` -- :func:`build_plant_fmu`: ``fmu_src/FlexibleAircraft.py`` with the
  runtime part of the ``flexase`` package (:data:`PLANT_RUNTIME`) and the model file (as
  ``resources/model.toml``) bundled;
* ``ClosedLoop.ssp`` -- :func:`flexase.fmi.ssp.build_ssp` (called by :func:`build_all`): SSP 1.0
  archive with ``SystemStructure.ssd`` and ``resources/*.fmu``, signals connected by name.

Reproducibility
---------------
pythonfmu writes a time-based GUID (``uuid1``), the build time
(``generationDateAndTime``), file modification times and a file-system dependent entry
order.  :func:`normalise_fmu` rewrites every FMU after pythonfmu has built it:

* ``generationDateAndTime`` is removed (or set from ``$SOURCE_DATE_EPOCH`` if defined);
* ``guid`` becomes a name-based UUID of the SHA-256 of the whole archive content with the
  GUID blanked, so it changes exactly when the content changes;
* entries are written in a fixed order (``modelDescription.xml`` first, then sorted),
  with a fixed timestamp (1980-01-01, or ``$SOURCE_DATE_EPOCH``), fixed permissions and
  deflate compression; ``__pycache__``/``*.pyc`` are dropped.

The SSP is written the same way, so the same inputs give byte-identical files (for a given
zlib and pythonfmu version).

Hosts
-----
pythonfmu's binary is not linked to libpython; :func:`build_pythonfmu` links it to the
build's shared libpython and records the Python and packages the slave needs
(:mod:`flexase.fmi.pyhost`), so that the FMUs also run in C/C++ hosts without
``LD_PRELOAD``; ``python_host_only=True`` leaves the binary as pythonfmu wrote it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import sys
import tempfile
import time
import uuid
import zipfile
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Iterable, Mapping

from flexase import settings
from flexase.errors import FlexaseError, InputError
from flexase.fmi.archive import write_deterministic_zip
from flexase.fmi.controller_file import CONTROLLER_FILE_NAME, load_controller
from flexase.fmi.input_starts import INPUT_STARTS_FILE, write_input_starts
from flexase.fmi.portable import SHIPPED_KERNELS_DIR, compile_portable_kernels
from flexase.fmi.pyhost import prepare_fmu
from flexase.fmi.ssp import SSP_NAME, build_ssp

__all__ = [
    "BuildReport",
    "CONTROLLER_FMU_NAME",
    "CONTROLLER_PACKAGES",
    "PLANT_FMU_NAME",
    "PLANT_MODEL_FILE_NAME",
    "PLANT_RUNTIME",
    "SSP_NAME",
    "build_all",
    "build_controller_fmu",
    "build_plant_fmu",
    "build_pythonfmu",
    "flexase_package_dir",
    "fmu_src_dir",
    "normalise_fmu",
    "PLANT_PACKAGES",
    "read_fmu_entries",
    "SUPPORT_MODULES",
    "stage_plant_runtime",
]

CONTROLLER_FMU_NAME = "HinfController.fmu"
PLANT_FMU_NAME = "FlexibleAircraft.fmu"
SUPPORT_MODULES = ("pyfmu_host.py", "pyfmu_checks.py")
"""Helper modules of the slaves (``fmu_src/``, standard library and pythonfmu only),
bundled into every flexase FMU: host-process support and FMI call-sequence checks."""
CONTROLLER_PACKAGES = ("numpy",)
"""Packages the controller slave imports (recorded in its FMU)."""
PLANT_PACKAGES = ("numpy", "scipy")
"""Packages the plant slave and its bundled flexase import (recorded in its FMU)."""
PLANT_OPTIONAL_PACKAGES = ("numba",)
"""Used by the plant FMU when installed (the compiled kernels); its version is recorded."""
_GUID_NAMESPACE = uuid.UUID("6f1c3b2e-5d0a-4c1e-9a57-0f1e2d3c4b5a")  # flexase FMU namespace


@dataclass(frozen=True)
class BuildReport:
    """What :func:`build_all` produced.

    Attributes
    ----------
    controller_fmu : pathlib.Path
    plant_fmu : pathlib.Path or None
        None when the plant FMU could not be built (see ``notices``).
    ssp : pathlib.Path or None
        None when there is no plant FMU to connect.
    notices : tuple of str
        Human-readable remarks (skipped products and why).
    """

    controller_fmu: Path
    plant_fmu: Path | None
    ssp: Path | None
    notices: tuple[str, ...] = field(default=())


# --------------------------------------------------------------------------------------
# reproducible FMUs
# --------------------------------------------------------------------------------------
def read_fmu_entries(fmu: str | PathLike) -> dict[str, bytes]:
    """Member name -> content of an FMU archive, without ``__pycache__``/``*.pyc``."""
    with zipfile.ZipFile(fmu) as zf:
        return {
            info.filename: zf.read(info)
            for info in zf.infolist()
            if not info.is_dir()
            and "__pycache__" not in info.filename.split("/")
            and not info.filename.endswith(".pyc")
        }


def normalise_fmu(raw_fmu: str | PathLike, dest: str | PathLike,
                  entries: Mapping[str, bytes] | None = None) -> Path:
    """Rewrite a pythonfmu-built FMU so that it depends on its content only.

    See the module docstring for what is changed.

    Parameters
    ----------
    raw_fmu : str or path-like
        FMU as written by pythonfmu (named in error messages).
    dest : str or path-like
        Normalised FMU (may equal ``raw_fmu``).
    entries : mapping of str to bytes, optional
        The archive content to write (default: read from ``raw_fmu``).

    Returns
    -------
    pathlib.Path
        ``dest``.
    """
    entries = dict(read_fmu_entries(raw_fmu) if entries is None else entries)
    if "modelDescription.xml" not in entries:
        raise InputError(f"{raw_fmu}: no modelDescription.xml")
    xml = entries["modelDescription.xml"].decode("utf-8")
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    stamp = (
        f' generationDateAndTime="{time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(int(epoch)))}"'
        if epoch else ""
    )
    xml, n_date = re.subn(r'\s+generationDateAndTime="[^"]*"', stamp, xml, count=1)
    xml, n_guid = re.subn(r'(<fmiModelDescription\b[^>]*?\sguid=")[^"]*(")', r"\1@GUID@\2", xml, count=1)
    if n_guid != 1:
        raise InputError(f"{raw_fmu}: modelDescription.xml has no guid attribute")
    digest = hashlib.sha256()
    for name in sorted(entries):
        content = xml.encode("utf-8") if name == "modelDescription.xml" else entries[name]
        digest.update(name.encode("utf-8") + b"\0" + len(content).to_bytes(8, "little") + content)
    guid = "{" + str(uuid.uuid5(_GUID_NAMESPACE, digest.hexdigest())) + "}"
    entries["modelDescription.xml"] = xml.replace("@GUID@", guid, 1).encode("utf-8")
    return write_deterministic_zip(dest, entries, first=["modelDescription.xml"])


# --------------------------------------------------------------------------------------
# pythonfmu
# --------------------------------------------------------------------------------------
def fmu_src_dir() -> Path:
    """Folder holding the pythonfmu slave scripts: ``$FLEXASE_FMU_SRC`` if set, else the
    package ``flexase.fmi.slaves`` (the repository's ``fmu_src/``, which an installed
    flexase carries; an editable install maps it to the repository folder)."""
    env = settings.fmu_src_dir()
    if env:
        path = Path(env)
    else:
        import importlib.util

        spec = importlib.util.find_spec("flexase.fmi.slaves")
        locations = list(spec.submodule_search_locations or []) if spec is not None else []
        path = Path(locations[0]) if locations else Path(__file__).resolve().parents[3] / "fmu_src"
    if not path.is_dir():
        raise FileNotFoundError(
            f"FMU slave scripts not found at {path}; set $FLEXASE_FMU_SRC to the fmu_src folder"
        )
    return path


def _with_pythonfmu(entries: dict[str, bytes], model_identifier: str) -> dict[str, bytes]:
    """Add what pythonfmu's builder takes from its own package folder if it left it out:
    its binaries (``binaries/<platform>/<model>.so|.dll``) and its Python files
    (``resources/pythonfmu/*.py``).

    Once an FMU has run in this process, the imported ``pythonfmu`` may be the copy
    bundled in that FMU (all pythonfmu FMUs share ``sys.modules``), whose folder has no
    binaries, or no longer exists; the installed distribution's files are used then.
    """
    has_binaries = any(name.startswith("binaries/") for name in entries)
    has_package = any(name.startswith("resources/pythonfmu/") for name in entries)
    if has_binaries and has_package:
        return entries
    from importlib.metadata import PackageNotFoundError, files

    try:
        installed = files("pythonfmu") or []
    except PackageNotFoundError:
        installed = []
    out = dict(entries)
    for f in installed:
        parts = f.parts
        if not has_binaries and "binaries" in parts and f.suffix in (".so", ".dll", ".dylib") \
                and len(parts) > parts.index("binaries") + 2:
            platform_dir = parts[parts.index("binaries") + 1]
            out[f"binaries/{platform_dir}/{model_identifier}{f.suffix}"] = Path(f.locate()).read_bytes()
        elif not has_package and len(parts) == 2 and parts[0] == "pythonfmu" and f.suffix == ".py":
            out[f"resources/pythonfmu/{parts[1]}"] = Path(f.locate()).read_bytes()
    if not any(name.startswith("binaries/") for name in out) \
            or not any(name.startswith("resources/pythonfmu/") for name in out):
        raise FileNotFoundError("pythonfmu's binaries or Python files not found: is pythonfmu installed?")
    return out


SHIPPED_PLATFORMS = ("linux64",)
"""The binaries an FMU ships: the platforms flexase builds and tests for (pythonfmu also
carries a win64 binary, which nothing here builds for or tests: it is left out)."""


def release_entries(entries: Mapping[str, bytes]) -> dict[str, bytes]:
    """The FMU entries without binaries for platforms outside :data:`SHIPPED_PLATFORMS`,
    and with ``version`` = the flexase version on ``fmiModelDescription``."""
    from flexase import __version__

    out = {name: data for name, data in entries.items()
           if not name.startswith("binaries/") or name.split("/")[1] in SHIPPED_PLATFORMS}
    xml = out["modelDescription.xml"].decode("utf-8")
    xml = re.sub(r'(<fmiModelDescription\b[^>]*?)\s+version="[^"]*"', r"\1", xml, count=1)
    xml = xml.replace("<fmiModelDescription ", f'<fmiModelDescription version="{__version__}" ', 1)
    out["modelDescription.xml"] = xml.encode("utf-8")
    return out


def _support_files() -> list[Path]:
    return [fmu_src_dir() / name for name in SUPPORT_MODULES]


def build_pythonfmu(
    script: str | PathLike,
    out_dir: str | PathLike,
    project_files: Iterable[str | PathLike] = (),
    *,
    options: Mapping[str, bool] | None = None,
    packages: Iterable[str] = (),
    python_host_only: bool = False,
    optional_packages: Iterable[str] = (),
) -> Path:
    """Build a pythonfmu FMU in-process, prepare it for non-Python hosts
    (:func:`flexase.fmi.pyhost.prepare_fmu`) and normalise it (:func:`normalise_fmu`).

    Parameters
    ----------
    script : str or path-like
        The slave script (one ``Fmi2Slave`` subclass).
    out_dir : str or path-like
        Destination folder; the FMU is named after the slave class (``<model>.fmu``).
    project_files : iterable of path-like
        Files/folders to bundle into ``resources/``, each passed separately (a folder is
        copied as ``resources/<folder name>/``; never pass the script's own folder).
    options : mapping of str to bool, optional
        pythonfmu CoSimulation flags (e.g. ``canHandleVariableCommunicationStepSize``).
    packages : iterable of str
        Packages the slave imports besides the standard library and its bundled files
        (recorded in ``resources/python_env.json`` with their versions).
    python_host_only : bool
        Do not link the binary to libpython (the FMU then runs in Python hosts, or in a C
        host with libpython preloaded).
    optional_packages : iterable of str
        Packages the slave uses when installed (recorded with their versions too).

    Returns
    -------
    pathlib.Path
        The normalised FMU.

    Raises
    ------
    flexase.fmi.pyhost.LinkError
        If the binary cannot be linked (no shared libpython, no patchelf).

    Notes
    -----
    pythonfmu imports the script as a top-level module and inserts its folder into
    ``sys.path``; both are undone afterwards, so that an FMU loaded later in the same
    process imports its *bundled* copy.
    """
    from pythonfmu.builder import FmuBuilder

    script = Path(script).resolve()
    if not script.is_file():
        raise FileNotFoundError(f"slave script not found: {script}")
    files = [Path(p).resolve() for p in project_files]
    for p in files:
        if not p.exists():
            raise FileNotFoundError(f"project file not found: {p}")
        if p == script.parent:
            raise InputError(f"do not bundle the script's own folder {p}: pass its files separately")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    module = script.stem
    saved_path = list(sys.path)
    had_module = module in sys.modules
    try:
        with tempfile.TemporaryDirectory(prefix="flexase_fmu_") as tmp:
            raw = FmuBuilder.build_FMU(script, dest=tmp, project_files=files, **dict(options or {}))
            entries = _with_pythonfmu(read_fmu_entries(raw), Path(raw).stem)
            entries = prepare_fmu(entries, tuple(packages), link=not python_host_only,
                                  optional=tuple(optional_packages))
            entries = release_entries(entries)
            return normalise_fmu(raw, out_dir / Path(raw).name, entries)
    finally:
        sys.path[:] = saved_path
        if not had_module:
            sys.modules.pop(module, None)


def build_controller_fmu(controller_file: str | PathLike, out_dir: str | PathLike, *,
                         python_host_only: bool = False) -> Path:
    """Build ``HinfController.fmu`` around a controller file.

    Parameters
    ----------
    controller_file : str or path-like
        Controller ``.npz`` (:mod:`flexase.fmi.controller_file`); validated first, then
        bundled as ``resources/controller.npz``.
    out_dir : str or path-like
        Destination folder.
    python_host_only : bool
        See :func:`build_pythonfmu`.

    Returns
    -------
    pathlib.Path
        ``out_dir/HinfController.fmu``.
    """
    controller_file = Path(controller_file)
    load_controller(controller_file)  # clear errors before pythonfmu instantiates the slave
    with tempfile.TemporaryDirectory(prefix="flexase_ctrl_") as stage:
        bundled = Path(stage) / CONTROLLER_FILE_NAME
        bundled.write_bytes(controller_file.read_bytes())
        fmu = build_pythonfmu(
            fmu_src_dir() / "HinfController.py", out_dir, [bundled, *_support_files()],
            options={"canGetAndSetFMUstate": True, "canSerializeFMUstate": True},
            packages=CONTROLLER_PACKAGES, python_host_only=python_host_only,
        )
    if fmu.name != CONTROLLER_FMU_NAME:
        raise RuntimeError(f"pythonfmu produced {fmu.name}, expected {CONTROLLER_FMU_NAME}")
    return fmu


# --------------------------------------------------------------------------------------
# plant FMU
# --------------------------------------------------------------------------------------
PLANT_MODEL_FILE_NAME = "model.toml"
"""Name of the bundled model file inside the plant FMU's ``resources/``."""


def flexase_package_dir() -> Path:
    """The ``flexase`` package folder (the plant FMU bundles its runtime part)."""
    return Path(__file__).resolve().parents[1]


PLANT_RUNTIME = ("__init__.py", "errors.py", "settings.py", "limits.py", "threads.py", "params.py", "model",
                 "structure", "modal", "aero", "dynamics", "solvers", "runtime")
"""What the plant FMU bundles of the ``flexase`` package (paths relative to it): the model
loader, the physics, the solvers and the plant runtime (:mod:`flexase.runtime`) -- no
analyses, control design, FMI package, FMU builders, co-simulation, plots or command line."""


def stage_plant_runtime(dest: str | PathLike) -> Path:
    """Copy the :data:`PLANT_RUNTIME` part of the ``flexase`` package to ``dest``/flexase.

    Returns
    -------
    pathlib.Path
        The staged package folder.
    """
    source = flexase_package_dir()
    package = Path(dest) / "flexase"
    for entry in PLANT_RUNTIME:
        src, dst = source / entry, package / entry
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copyfile(src, dst)
    return package


def _user_path(text: str, bundled_name: str, user_path: Path) -> str:
    """``text`` with the temporary copies of a bundled file (pythonfmu's and ours) named by
    the user's own path."""
    return re.sub(r"[^\s'\"]*/(?:pythonfmu|flexase)_[^\s'\"/]*/(?:[^\s'\"]*/)?" + re.escape(bundled_name),
                  lambda _: str(user_path), text)


def build_plant_fmu(model_path: str | PathLike, out_dir: str | PathLike, *,
                    python_host_only: bool = False, ship_kernels: bool = True,
                    notices: list[str] | None = None) -> Path:
    """Build ``FlexibleAircraft.fmu`` for a model file.

    ``fmu_src/FlexibleAircraft.py`` is built with two project files: the runtime part of the
    ``flexase`` package (:data:`PLANT_RUNTIME`, as ``resources/flexase/``; the controller FMU
    never bundles it) and the
    model file, validated first and staged as ``resources/model.toml``, where the slave
    finds it at build time (pythonfmu instantiates it once to write modelDescription.xml,
    so the variable names are those of the model) and at run time.  The trim of the
    default parameters is written as ``resources/input_starts.json``: the inputs' start
    values (:mod:`flexase.fmi.input_starts`).

    Parameters
    ----------
    model_path : str or path-like
        Aircraft model file (TOML).
    out_dir : str or path-like
        Destination folder.
    python_host_only : bool
        See :func:`build_pythonfmu`.
    ship_kernels : bool
        Ship the numba kernels compiled for the generic x86-64 CPU
        (``resources/numba_kernels``, :func:`compile_portable_kernels`), so that a first
        use on any machine loads them instead of compiling for half a minute.
    notices : list of str, optional
        Remarks are appended here (kernels that could not be shipped).

    Returns
    -------
    pathlib.Path
        ``out_dir/FlexibleAircraft.fmu`` (normalised: byte-identical for identical inputs).

    Raises
    ------
    flexase.model.ModelError
        If the model file is invalid.
    flexase.errors.InputError
        If the FMU slave refuses the model (the message names ``model_path``).
    """
    from flexase.model import load_model

    model_path = Path(model_path)
    load_model(model_path)  # clear errors before pythonfmu instantiates the slave
    with tempfile.TemporaryDirectory(prefix="flexase_plant_") as stage:
        bundled = Path(stage) / PLANT_MODEL_FILE_NAME
        bundled.write_bytes(model_path.read_bytes())
        package = stage_plant_runtime(stage)
        starts, note = write_input_starts(model_path, Path(stage) / INPUT_STARTS_FILE)
        if note and notices is not None:
            notices.append(f"plant FMU: {note}")
        extra = [starts]
        if ship_kernels:
            kernels = Path(stage) / SHIPPED_KERNELS_DIR
            if compile_portable_kernels(model_path, kernels):
                extra.append(kernels)
            elif settings.numba_enabled() and importlib.util.find_spec("numba") is not None:
                (notices if notices is not None else []).append(
                    f"{PLANT_FMU_NAME} ships no compiled kernels (none in the kernel cache folder after "
                    "compiling): its first use on a machine compiles them, about 30 s")
        try:
            fmu = build_pythonfmu(
                fmu_src_dir() / "FlexibleAircraft.py", out_dir, [package, bundled, *extra, *_support_files()],
                options={"canGetAndSetFMUstate": True, "canSerializeFMUstate": True},
                packages=PLANT_PACKAGES, python_host_only=python_host_only,
                optional_packages=PLANT_OPTIONAL_PACKAGES,
            )
        except (FlexaseError, OSError) as exc:  # the slave refused the model when pythonfmu instantiated it
            raise InputError(_user_path(str(exc), PLANT_MODEL_FILE_NAME, model_path)) from None
    if fmu.name != PLANT_FMU_NAME:
        raise RuntimeError(f"pythonfmu produced {fmu.name}, expected {PLANT_FMU_NAME}")
    return fmu


# --------------------------------------------------------------------------------------
# SSP
# --------------------------------------------------------------------------------------

# --------------------------------------------------------------------------------------
# everything
# --------------------------------------------------------------------------------------
def build_all(
    model_path: str | PathLike,
    controller_file: str | PathLike,
    out_dir: str | PathLike,
    *,
    plant_fmu: str | PathLike | None = None,
    python_host_only: bool = False,
) -> BuildReport:
    """Build controller FMU, plant FMU (if possible) and the SSP into ``out_dir``.

    Parameters
    ----------
    model_path : str or path-like
        Aircraft model file, passed to :func:`build_plant_fmu`.
    controller_file : str or path-like
        Controller ``.npz``.
    out_dir : str or path-like
        Destination folder.
    plant_fmu : str or path-like, optional
        Use this existing plant FMU instead of building one (copied to ``out_dir`` if it is
        elsewhere).
    python_host_only : bool
        See :func:`build_pythonfmu`.

    Returns
    -------
    BuildReport
        Paths written; the plant FMU and the SSP are None (with a notice) if
        :func:`build_plant_fmu` raises ``NotImplementedError``.

    Notes
    -----
    The products are built in a temporary folder inside ``out_dir`` and moved there only
    when all of them are built: a failing build leaves ``out_dir`` as it was.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    notices: list[str] = []
    if plant_fmu is not None and not Path(plant_fmu).is_file():
        raise FileNotFoundError(f"plant FMU not found: {plant_fmu}")
    with tempfile.TemporaryDirectory(prefix=".flexase-build-", dir=out_dir) as staging:
        stage = Path(staging)
        controller = build_controller_fmu(controller_file, stage, python_host_only=python_host_only)
        plant: Path | None
        if plant_fmu is not None:
            plant = Path(shutil.copyfile(plant_fmu, stage / Path(plant_fmu).name))
        else:
            try:
                plant = build_plant_fmu(model_path, stage, python_host_only=python_host_only, notices=notices)
            except NotImplementedError as exc:
                plant = None
                notices.append(f"plant FMU skipped: {exc}")
        ssp = None
        if plant is not None:
            ssp = build_ssp(plant, controller, stage / SSP_NAME)
        else:
            notices.append(f"{SSP_NAME} skipped: it needs the plant FMU")
        # every product built: only now do they replace what out_dir held
        built = [path for path in (controller, plant, ssp) if path is not None]
        for path in built:
            os.replace(path, out_dir / path.name)
    moved = {path: out_dir / path.name for path in built}
    return BuildReport(controller_fmu=moved[controller], plant_fmu=moved.get(plant), ssp=moved.get(ssp),
                       notices=tuple(notices))
