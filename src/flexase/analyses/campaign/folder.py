"""A campaign folder (``--out``): one campaign in it at a time, and no file in it
overwritten that is not the campaign's own.

* :class:`FolderLock` -- ``DIR/.campaign.lock`` holds the PID of the campaign running in
  the folder and an exclusive ``flock`` on it for as long as it runs.  The kernel drops the
  ``flock`` when that process dies (even by SIGKILL), so a lock file left by a dead process
  is taken over; a live owner is refused with its PID.
* :func:`owned_file` / :func:`write_owned` -- a file the campaign writes (the designed
  controller, the built FMUs) goes with a record (``controller.json``, ``fmu/source.json``)
  of what it was made from and of the file's content (sha256).  A file whose record is
  missing or does not match its content came from elsewhere and is refused, never
  overwritten.  The record is written before the file, each atomically (a temporary file
  renamed), so a campaign killed between the two leaves a record without its file: the
  next run makes the file again.
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path

from flexase.analyses.campaign.worker import digest
from flexase.errors import InputError

__all__ = ["LOCK_NAME", "FolderLock", "owned_file", "write_owned"]

LOCK_NAME = ".campaign.lock"


class FolderLock:
    """The lock of a campaign folder, held from :meth:`acquire` to :meth:`release`.

    Raises
    ------
    InputError
        (from :meth:`acquire`) Another live process holds the folder, or the lock file
        cannot be created.
    """

    def __init__(self, folder):
        self.path = Path(folder) / LOCK_NAME
        self._fd = None

    def acquire(self) -> "FolderLock":
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot create the campaign's lock file ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            owner = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise InputError(f"{self.path.parent}: another campaign (PID {owner}) is running in this folder; "
                             f"wait for it to end or use another --out (lock file {self.path})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.close(self._fd)  # drops the flock
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def _record(source: Path) -> dict | None:
    try:
        record = json.loads(source.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return record if isinstance(record, dict) else None


def owned_file(path: Path, source: Path, wanted: dict) -> bytes | None:
    """The content of ``path`` if the campaign made it from ``wanted``, else None when it
    has to be made (``path`` absent).

    Raises
    ------
    InputError
        ``path`` exists but its record ``source`` is missing, is another file's, or says it
        was made from something else (a file from elsewhere, or of another campaign).
    """
    if not path.exists():
        return None
    record = _record(source)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if record is not None:
        hashes = record.pop("sha256", {})
        content = hashes.get(path.name) if isinstance(hashes, dict) else "(not a table of hashes)"
        if record == wanted and (content is None or content == digest(data)):
            return data
    why = "has no record" if record is None else "was not made from this campaign's files"
    raise InputError(f"{path}: exists and {why} ({source.name}); this campaign would overwrite it: move it "
                     "away or use another --out")


def _atomic(path: Path, data: bytes) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    with temporary.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(temporary, path)


def write_owned(files: dict, source: Path, wanted: dict) -> None:
    """Write ``files`` ({path: bytes}, in one folder) and their record ``source``: first the
    record (what they were made from and their sha256), then each file, atomically."""
    record = {**wanted, "sha256": {Path(p).name: digest(d) for p, d in files.items()}}
    source.parent.mkdir(parents=True, exist_ok=True)
    _atomic(source, (json.dumps(record) + "\n").encode())
    for path, data in files.items():
        _atomic(Path(path), data)
