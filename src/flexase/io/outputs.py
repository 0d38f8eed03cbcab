"""Output paths, checked before any computation: a folder that is a file, lies below a file,
cannot be created or written, or a file that is a folder is refused at once (an
:class:`flexase.errors.InputError`, exit status 2), so that no long run is lost to an
unwritable path at its end.
"""

from __future__ import annotations

import os
import tempfile
from os import PathLike
from pathlib import Path

from flexase.errors import InputError

__all__ = ["output_file", "output_folder"]


def output_folder(path: str | PathLike, option: str = "out") -> Path:
    """Create the folder ``path`` (and its parents) if needed and check that a file can be
    written into it.

    Parameters
    ----------
    path : str or path-like
    option : str
        How the user gave the path (``"--out"``, ``"out_dir"``), for the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        ``path`` or one of its parents is a file, or the folder cannot be created or
        written.
    """
    return _folder(Path(path), f"{option} {path}")


def _folder(folder: Path, label: str) -> Path:
    for parent in (folder, *folder.parents):
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise InputError(f"{label}: {parent} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{label}: cannot create the folder ({exc.strerror or exc})") from None
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".flexase-write-test-"):
            pass
    except OSError as exc:
        raise InputError(f"{label}: cannot write into the folder ({exc.strerror or exc})") from None
    return folder


def output_file(path: str | PathLike, option: str = "path") -> Path:
    """Check that the file ``path`` can be written (its folder is created if needed).

    Raises
    ------
    InputError
        ``path`` is a folder or an unwritable file, or its folder is refused by
        :func:`output_folder`.
    """
    target = Path(path)
    label = f"{option} {path}"
    if target.is_dir():
        raise InputError(f"{label}: is a folder; give a file name")
    _folder(target.parent, label)
    if target.exists() and not os.access(target, os.W_OK):
        raise InputError(f"{label}: the file is not writable")
    return target
