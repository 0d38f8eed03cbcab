"""What a campaign's worker process keeps between its cases: the files it stores (model,
controller and FMU contents, one file per content in a scratch folder removed at exit),
the trimmed plants it has built (:data:`PLANT_CACHE_SIZE` most recent) and whether its
BLAS threads are pinned.

All of it is held by one :class:`WorkerCache`, :data:`WORKER`, of this process: each
worker process has its own, built empty when the process imports this module.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from flexase.threads import limit_blas_threads

__all__ = ["FileRef", "PLANT_CACHE_SIZE", "WORKER", "WorkerCache", "digest"]

PLANT_CACHE_SIZE = 4
"""Trimmed plants a worker process keeps."""


def digest(data: bytes) -> str:
    """SHA-256 of ``data`` (hex)."""
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class FileRef:
    """A file stored in a worker process by :meth:`WorkerCache.materialise`: its content's
    digest and name."""

    digest: str
    name: str

    @classmethod
    def of(cls, data: bytes, name: str) -> "FileRef":
        return cls(digest(data), name)


@dataclass
class WorkerCache:
    """The files, plants and BLAS setting one process keeps between cases.

    Attributes
    ----------
    plant_cache_size : int
        Most plants kept (the least recently used goes first).
    scratch : Path or None
        The folder of the stored files (made at the first file, removed at exit).
    plants : OrderedDict
        key -> plant, least recently used first.
    blas_pinned : bool
        :meth:`pin_blas_threads` has run.
    """

    plant_cache_size: int = PLANT_CACHE_SIZE
    scratch: Path | None = None
    plants: OrderedDict = field(default_factory=OrderedDict)
    blas_pinned: bool = False

    def pin_blas_threads(self) -> None:
        """Limit this process's BLAS to :func:`flexase.threads.blas_threads` (one) threads,
        once: a worker of any cluster, not only of the ones the campaign starts."""
        if not self.blas_pinned:
            limit_blas_threads()
            self.blas_pinned = True

    def _path(self, sha: str, name: str) -> Path:
        if self.scratch is None:
            self.scratch = Path(tempfile.mkdtemp(prefix="flexase-campaign-"))
            atexit.register(shutil.rmtree, self.scratch, True)
        return self.scratch / sha[:20] / name

    def materialise(self, data: bytes, name: str) -> Path:
        """``data`` as a file named ``name`` in the scratch folder (one per content)."""
        path = self._path(digest(data), name)
        if not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(path.suffix + ".part")
            tmp.write_bytes(data)
            os.replace(tmp, path)
        return path

    def stored(self, ref: FileRef) -> Path:
        """The path of a file :meth:`materialise` stored.

        Raises
        ------
        FileNotFoundError
            If this process has not stored it.
        """
        path = self._path(ref.digest, ref.name)
        if not path.is_file():
            raise FileNotFoundError(f"{ref.name} ({ref.digest[:12]}) is not stored in this worker process")
        return path

    def cached(self, key, build: Callable[[], object]) -> tuple[object, bool]:
        """(the plant of ``key``, whether it was built now): ``build()`` the first time."""
        if key in self.plants:
            self.plants.move_to_end(key)
            return self.plants[key], False
        value = build()
        self.plants[key] = value
        while len(self.plants) > self.plant_cache_size:
            self.plants.popitem(last=False)
        return value, True


WORKER = WorkerCache()
"""This process's cache."""
