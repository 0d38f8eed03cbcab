"""Loading the compiled kernels: where numba caches them, and by what key.

numba caches a ``cache=True`` function next to its source file (``__pycache__``,
else a user-wide folder named after the source's folder) and keys it by the
file's content.  An FMU unpacks its copy of flexase into a fresh temporary folder
each time a host loads it, so numba's own places would miss and the kernels would
compile again (about 15 s) at every first use.  So the kernel sources
(:data:`SOURCES`) are copied once to a folder named by a digest of their text and
of :mod:`flexase.dynamics.kernel_arrays` (the definition of what the kernels are
given), and imported from there: every copy of the package with the same kernels
finds the same folder, and numba's ordinary in-tree cache next to it.  No numba
internals are touched, and a change of any of those files (a called kernel in
another file included, which numba alone would not notice) is a new folder.

The folder: ``<settings.numba_cache_dir()>/<digest>/flexase_kernels``
(``FLEXASE_NUMBA_CACHE``, else the user cache folder's ``flexase/numba``).  When it
cannot be written, the package's own files are imported the same way (numba then
caches next to them, or in its user-wide folder).  The package's modules
``flexase.dynamics.kernels`` and ``step_kernel`` themselves hold the plain Python
functions (importing them costs no numba set-up).
``NUMBA_CACHE_DIR``, if set, wins as numba documents.

Shipped code (the plant FMU).  numba keys a cached kernel by the CPU it was compiled
for; code compiled for ``generic`` x86-64 (``NUMBA_CPU_NAME=generic``) runs on every
x86-64 CPU, and numba's source stamps are content hashes (they survive a zip).  So
the FMU build compiles the kernels once for ``generic`` (:func:`export_cache`) and
ships numba's cache files; at instantiation the FMU calls :func:`use_shipped`, which
makes this process's numba generate generic code (:func:`portable_code`; only when
numba was not imported before, so a host's own numba set-up is never changed) and
seeds the kernel folder's ``__pycache__`` with the shipped files.  A first use then
loads them (about 0.1 s) instead of compiling (about 35 s CPU at 150 modes).  Where the
user cache folder cannot be written, the kernel folder is one inside the FMU's unpacked
resources (:func:`use_shipped`), so the process compiles at most once, with one
warning.

Not chosen: ``NUMBA_CACHE_DIR`` alone (numba names the sub-folder after the source's
folder, fresh for each FMU run), and a locator class of our own (numba's
``NUMBA_CACHE_LOCATOR_CLASSES`` takes one, but only as a process-wide environment
variable read when numba is imported, which a host may have done before us).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from flexase import settings

__all__ = ["SOURCES", "KEYED", "CompiledKernels", "cache_key", "cache_folder", "load", "export_cache",
           "portable_code", "prepared", "use_shipped", "Shipped"]

_HERE = Path(__file__).resolve().parent
SOURCES = ("trbdf2.py", "kernels.py", "step_kernel.py")
"""The kernel sources, copied and imported together (they import each other relatively)."""
KEYED = SOURCES + ("kernel_arrays.py",)
"""The files whose text makes the cache key: the kernels and the structure they are given."""
PACKAGE = "flexase_kernels"
"""Name of the copied package inside the cache folder."""


@dataclass(frozen=True)
class CompiledKernels:
    """The modules of the compiled kernels.

    Attributes
    ----------
    rhs : module
        :mod:`flexase.dynamics.kernels` (right-hand side and deformed shape).
    step : module
        :mod:`flexase.dynamics.step_kernel` (TR-BDF2 step).
    folder : Path
        Where they were imported from (the cache copy, or the package's folder).
    """

    rhs: ModuleType
    step: ModuleType
    folder: Path


def cache_key(source_dir: Path | None = None) -> str:
    """Digest (16 hex digits) of the text of the files :data:`KEYED` in ``source_dir``
    (default: this package's ``dynamics`` folder)."""
    folder = _HERE if source_dir is None else Path(source_dir)
    digest = hashlib.sha256()
    for name in KEYED:
        digest.update(name.encode() + b"\0" + (folder / name).read_bytes() + b"\0")
    return digest.hexdigest()[:16]


_chosen: dict[str, Path] = {}
"""The kernel folder :func:`use_shipped` chose for this process (key ``"folder"``)."""


def cache_folder() -> Path:
    """The folder of the copied kernel sources (and of numba's cache of them):
    ``<settings.numba_cache_dir()>/<digest>/flexase_kernels`` (``<digest>_generic`` when
    numba targets the generic CPU: such code is kept apart from native code of the same
    kernels).  :func:`load` uses the folder :func:`use_shipped` chose, if it ran."""
    return Path(settings.numba_cache_dir()) / (cache_key() + ("_generic" if _targets_generic() else "")) / PACKAGE


def _targets_generic() -> bool:
    """numba compiles (or will compile) for the ``generic`` CPU in this process."""
    if "numba" in sys.modules:
        try:
            from numba.core import config
        except ImportError:
            return False
        return str(config.CPU_NAME).lower() == "generic"
    return os.environ.get("NUMBA_CPU_NAME", "").lower() == "generic"


def portable_code() -> bool:
    """Make this process's numba compile for (and look up cached code of) the
    ``generic`` CPU, unless numba was imported before (a host's own set-up) or
    ``NUMBA_CPU_NAME`` is set.  Returns True when numba now targets ``generic``."""
    if "numba" in sys.modules:
        from numba.core import config

        return str(config.CPU_NAME).lower() == "generic"
    if os.environ.get("NUMBA_CPU_NAME"):
        return os.environ["NUMBA_CPU_NAME"].lower() == "generic"
    try:
        from numba.core import config
    except ImportError:
        return False
    config.CPU_NAME, config.CPU_FEATURES = "generic", ""  # numba keeps direct settings until NUMBA_* change
    return True


def _cache_files(folder: Path) -> list[Path]:
    return sorted(f for f in folder.iterdir() if f.suffix in (".nbi", ".nbc")) if folder.is_dir() else []


def export_cache(dest: str | os.PathLike) -> int:
    """Copy numba's cache files of the kernels in :func:`cache_folder` (``*.nbi``,
    ``*.nbc`` of its ``__pycache__``) to ``dest`` (created); returns how many."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    files = _cache_files(cache_folder() / "__pycache__")
    for f in files:
        (dest / f.name).write_bytes(f.read_bytes())
    return len(files)


@dataclass(frozen=True)
class Shipped:
    """What :func:`use_shipped` did.

    Attributes
    ----------
    folder : Path
        The kernel folder of this process.
    seeded : int
        Cache files copied from the shipped ones (0: none shipped, or already there).
    portable : bool
        numba targets the ``generic`` CPU (the shipped code can be used).
    warning : str or None
        Why the user cache folder is not used (it cannot be written), or None.
    """

    folder: Path
    seeded: int
    portable: bool
    warning: str | None


def prepared() -> bool:
    """True once :func:`use_shipped` has run in this process."""
    return "result" in _chosen


def use_shipped(shipped: str | os.PathLike, fallback: str | os.PathLike) -> Shipped:
    """Prepare this process to load the kernels from numba cache files shipped in
    ``shipped`` (see the module docstring): :func:`portable_code`, then the kernel
    folder's ``__pycache__`` seeded with the shipped files it lacks.  The kernel folder
    is ``<settings.numba_cache_dir()>/<digest>_generic/flexase_kernels`` (without
    ``_generic`` when numba cannot target the generic CPU) when it can be written, else
    the same under ``fallback`` (a folder of the FMU's own).  Once per process: later calls return the first choice.
    """
    if "result" in _chosen:
        return _chosen["result"]
    portable = portable_code()
    shipped = Path(shipped)
    warning = None
    folder = cache_folder()
    try:
        _copy_sources(folder)
    except OSError as exc:
        warning = (f"the kernel cache folder {folder} cannot be written ({exc.strerror or exc}); "
                   "using a folder inside the FMU: kernels not shipped in the FMU are compiled "
                   "once per process")
        folder = Path(fallback) / folder.parent.name / PACKAGE
        try:
            _copy_sources(folder)
        except OSError:
            folder = _HERE  # load() imports the package's own files
    seeded = 0
    if portable and folder != _HERE:
        pycache = folder / "__pycache__"
        for f in _cache_files(shipped):
            target = pycache / f.name
            if not target.exists():
                try:
                    pycache.mkdir(exist_ok=True)
                    handle, temporary = tempfile.mkstemp(dir=pycache, suffix=".tmp")
                    with os.fdopen(handle, "wb") as out:
                        out.write(f.read_bytes())
                    os.replace(temporary, target)
                    seeded += 1
                except OSError:
                    break
    if folder != _HERE:
        _chosen["folder"] = folder
    _chosen["result"] = Shipped(folder, seeded, portable, warning)
    return _chosen["result"]


def _copy_sources(folder: Path) -> None:
    """Write :data:`SOURCES` (and an empty ``__init__.py``) to ``folder`` unless there
    with the same text; each file written whole (a temporary file renamed), so
    that processes starting together never see half a file.  Raises OSError."""
    folder.mkdir(parents=True, exist_ok=True)
    init = b'"""A copy of flexase\'s compiled kernels (see flexase.dynamics.kernel_cache)."""\n'
    for name, text in [("__init__.py", init), *((name, (_HERE / name).read_bytes()) for name in SOURCES)]:
        target = folder / name
        if target.exists() and target.read_bytes() == text:
            continue
        handle, temporary = tempfile.mkstemp(dir=folder, suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as out:
                out.write(text)
            os.replace(temporary, target)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise


def _import_copy(folder: Path, name: str) -> CompiledKernels:
    """Import the kernel sources in ``folder`` as a package of the name ``name``
    (its kernels then compiled by numba: ``kernels.LOADED``)."""
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    return CompiledKernels(importlib.import_module(f"{name}.kernels"), importlib.import_module(f"{name}.step_kernel"),
                           folder)


@functools.lru_cache(maxsize=None)
def load() -> CompiledKernels | None:
    """The compiled kernels, or None when numba is missing or ``FLEXASE_NUMBA=0``
    (decided at the first call).  Compiling (or loading from the cache) happens at
    each kernel's first call (seconds, or 0.1 s)."""
    if not settings.numba_enabled():
        return None
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    try:
        folder = _chosen.get("folder") or cache_folder()
        _copy_sources(folder)
        kernels = _import_copy(folder, f"_{PACKAGE}_{folder.parent.name}")
    except OSError:  # the cache folder cannot be written: the package's files, numba's own places
        kernels = _import_copy(_HERE, f"_{PACKAGE}_package")
    return kernels if kernels.rhs.available() else None
