"""Reading a TOML input file (a model file, a campaign spec, a design file): a regular file
of bounded size, UTF-8 text, TOML.

The checks come before the file is read: a FIFO would block the open, ``/dev/zero`` never
ends, a huge file would fill memory; a file nested beyond Python's recursion limit would
crash the TOML parser.  Every problem is one :class:`flexase.errors.FileError` (by default
a :class:`flexase.errors.ModelError`) naming the file.
"""

from __future__ import annotations

import os
import re
import stat
import tomllib

from flexase import limits
from flexase.errors import FileError, ModelError
from flexase.model.values import Invalid, file_name

__all__ = ["TOO_DEEP", "read_document"]

TOO_DEEP = "arrays or tables nested too deeply (an input file nests a few levels, e.g. NODE tables in arrays)"


def read_document(path, error: type[FileError] = ModelError) -> dict:
    """The parsed TOML document of the input file ``path``.

    Parameters
    ----------
    path : str or PathLike
    error : subclass of flexase.errors.FileError
        What to raise (``error(path, where, reason)``): ModelError for a model file,
        SpecError / DesignSpecError for a spec file.

    Raises
    ------
    error
        ``path`` is not a file name (str or os.PathLike), or the file is missing,
        unreadable, not a regular file, larger than :data:`flexase.limits.FILE_SIZE`, not
        UTF-8, not TOML, or nested too deeply.
    """
    path_str = str(path)
    try:
        file_name(path, "path")
    except Invalid as exc:
        raise error(repr(path) if len(repr(path)) <= 60 else f"<{type(path).__name__}>", "", exc.reason) from None
    try:
        return tomllib.loads(_read_text(path))
    except OSError as exc:
        raise error(path_str, "", f"cannot read the file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise error(path_str, "", f"the file is not UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"line (\d+)", str(exc))
        where = f"line {match.group(1)}" if match else ""
        raise error(path_str, where, f"TOML syntax error: {exc}") from None
    except RecursionError:
        raise error(path_str, "", TOO_DEEP) from None
    except Invalid as exc:
        raise error(path_str, exc.where, exc.reason) from None


def _read_text(path) -> str:
    """The file's text, read without reading more than the size limit.

    Raises
    ------
    OSError, UnicodeDecodeError
    flexase.model.values.Invalid
        Not a regular file, or too large.
    """
    info = os.stat(path)
    if stat.S_ISDIR(info.st_mode):
        raise Invalid("", "is a folder, not a TOML file")
    if not stat.S_ISREG(info.st_mode):
        raise Invalid("", "is not a regular file (a FIFO, socket or device): give a TOML file")
    limit = int(limits.FILE_SIZE.value())
    too_large = Invalid("", f"the file is larger than the limit of {limits.FILE_SIZE.describe()}")
    if info.st_size > limit:
        raise too_large
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise too_large
    return data.decode("utf-8-sig")  # a byte-order mark (some editors write one) is not TOML
