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

__all__ = ["SOURCES", "KEYED", "CompiledKernels", "cache_key", "cache_folder", "load"]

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


def cache_folder() -> Path:
    """The folder of the copied kernel sources (and of numba's cache of them)."""
    return Path(settings.numba_cache_dir()) / cache_key() / PACKAGE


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
        folder = cache_folder()
        _copy_sources(folder)
        kernels = _import_copy(folder, f"_{PACKAGE}_{folder.parent.name}")
    except OSError:  # the cache folder cannot be written: the package's files, numba's own places
        kernels = _import_copy(_HERE, f"_{PACKAGE}_package")
    return kernels if kernels.rhs.available() else None
