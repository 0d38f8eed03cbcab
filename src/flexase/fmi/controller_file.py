"""Write, read and validate the controller exchange file (``controller.npz``).

The file describes a linear, continuous-time state-space controller that works on
deviations from an operating point but exchanges *absolute* signals::

    dz/dt = A z + B (y - y0)
    u     = u0 + C z + D (y - y0)

with ``y`` the plant measurements (the controller's inputs) and ``u`` the plant commands
(the controller's outputs).  The ``HinfController`` FMU (``fmu_src/HinfController.py``)
bundles this file and reads it with numpy alone; this module is the flexase side.

Keys of the ``.npz`` archive (all written with ``allow_pickle=False``):

==================  ==========  =============================================
key                 shape       meaning
==================  ==========  =============================================
``A``               (nz, nz)    state matrix [1/s]
``B``               (nz, ny)    input matrix [state unit / (input unit s)]
``C``               (nu, nz)    output matrix
``D``               (nu, ny)    feed-through matrix
``u0``              (nu,)       commands at the operating point [output units]
``y0``              (ny,)       measurements at the operating point [input units]
``input_names``     (ny,)       FMI variable names of the inputs (str)
``input_units``     (ny,)       units of the inputs (str, may be empty)
``output_names``    (nu,)       FMI variable names of the outputs (str)
``output_units``    (nu,)       units of the outputs (str, may be empty)
``description``     ()          free text (str), optional
``format_version``  ()          int, currently 1, optional on reading
==================  ==========  =============================================

``nz = 0`` (a static gain) is allowed; ``ny`` and ``nu`` must be at least 1.

:func:`save_controller` writes the archive deterministically (fixed entry order, fixed
timestamps), so the same controller always gives the same bytes -- the FMU build relies
on that for byte-identical FMUs.
"""

from __future__ import annotations

import io
import re
import zipfile
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Sequence

import numpy as np

from flexase.errors import ControllerFileError

__all__ = [
    "CONTROLLER_FILE_NAME",
    "FORMAT_VERSION",
    "ControllerData",
    "ControllerFileError",
    "load_controller",
    "save_controller",
    "validate_controller",
]

#: Name under which the file is bundled into the FMU's ``resources`` folder.
CONTROLLER_FILE_NAME = "controller.npz"
#: Version of the file layout written by :func:`save_controller`.
FORMAT_VERSION = 1

_MATRIX_KEYS = ("A", "B", "C", "D")
_VECTOR_KEYS = ("u0", "y0")
_NAME_KEYS = ("input_names", "input_units", "output_names", "output_units")
_REQUIRED_KEYS = _MATRIX_KEYS + _VECTOR_KEYS + _NAME_KEYS
# FMI 2.0 "structured" naming, restricted to dotted identifiers (no array indices).
_NAME_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class ControllerData:
    """A validated linear controller with its operating point and signal names.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        State-space matrices, shapes (nz, nz), (nz, ny), (nu, nz), (nu, ny).
    u0 : numpy.ndarray
        Commands at the operating point, shape (nu,), in ``output_units``.
    y0 : numpy.ndarray
        Measurements at the operating point, shape (ny,), in ``input_units``.
    input_names, input_units : tuple of str
        Names and units of the ny measurements (controller inputs).
    output_names, output_units : tuple of str
        Names and units of the nu commands (controller outputs).
    description : str
        Free text, e.g. how and for which model the controller was designed.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    u0: np.ndarray
    y0: np.ndarray
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    description: str = ""

    @property
    def nz(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def ny(self) -> int:
        """Number of inputs (plant measurements)."""
        return self.B.shape[1]

    @property
    def nu(self) -> int:
        """Number of outputs (plant commands)."""
        return self.C.shape[0]


def _real(name: str, value) -> np.ndarray:
    """``value`` as a float array: numbers only, complex only with a zero imaginary part."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ControllerFileError(f"{name} must hold real numbers: {exc}") from None
    if arr.dtype.kind == "c":
        if np.any(arr.imag != 0):
            raise ControllerFileError(f"{name} is complex ({arr.dtype}, imaginary parts up to "
                                      f"{np.nanmax(np.abs(arr.imag)):.3g}): a controller must be real")
        arr = arr.real
    if arr.size and arr.dtype.kind not in "iuf":
        raise ControllerFileError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    return np.array(arr, dtype=float)


def _as_matrix(name: str, value, shape: tuple[int | None, int | None], labels: str = "") -> np.ndarray:
    arr = _real(name, value)
    if arr.ndim != 2:
        raise ControllerFileError(f"{name} must be 2-D, got shape {arr.shape}")
    if any(want is not None and got != want for got, want in zip(arr.shape, shape)):
        raise ControllerFileError(f"{name} has shape {arr.shape}, expected {shape} {labels}".rstrip())
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ControllerFileError(f"{name}{list(bad)} is not finite ({arr[bad]!r})")
    return arr


def _as_vector(name: str, value, n: int) -> np.ndarray:
    arr = _real(name, value)
    if arr.ndim > 1:
        raise ControllerFileError(f"{name} must be 1-D, got shape {arr.shape}")
    arr = arr.reshape(-1)
    if arr.shape != (n,):
        raise ControllerFileError(f"{name} has length {arr.size}, expected {n}")
    if not np.all(np.isfinite(arr)):
        i = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise ControllerFileError(f"{name}[{i}] is not finite ({arr[i]!r})")
    return arr


def _as_strings(name: str, value, n: int) -> tuple[str, ...]:
    if isinstance(value, str):
        raise ControllerFileError(f"{name} must be a sequence of strings, not a single string")
    arr = np.asarray(value)
    if arr.ndim != 1 or arr.size != n:
        raise ControllerFileError(f"{name} must hold {n} strings, got shape {arr.shape}")
    if arr.size and arr.dtype.kind not in "US":
        raise ControllerFileError(f"{name} must hold strings, got dtype {arr.dtype}")
    out = tuple(str(s.decode() if isinstance(s, bytes) else s) for s in arr.tolist())
    return out


def _check_names(kind: str, names: tuple[str, ...]) -> None:
    for i, s in enumerate(names):
        if not _NAME_PATTERN.match(s):
            raise ControllerFileError(
                f"{kind}[{i}] = {s!r} is not a valid FMI structured variable name "
                "(letters, digits and '_', dot-separated, not starting with a digit)"
            )
    seen: dict[str, int] = {}
    for i, s in enumerate(names):
        if s in seen:
            raise ControllerFileError(f"{kind} has a duplicate {s!r} (entries {seen[s]} and {i})")
        seen[s] = i


def validate_controller(
    A,
    B,
    C,
    D,
    u0,
    y0,
    input_names: Sequence[str],
    input_units: Sequence[str],
    output_names: Sequence[str],
    output_units: Sequence[str],
    description: str = "",
) -> ControllerData:
    """Check shapes, finiteness and names and return a :class:`ControllerData`.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (nz, nz), (nz, ny), (nu, nz), (nu, ny); nz may be 0.
    u0 : array_like, shape (nu,)
        Commands at the operating point [output units].
    y0 : array_like, shape (ny,)
        Measurements at the operating point [input units].
    input_names, input_units : sequence of str, length ny
    output_names, output_units : sequence of str, length nu
    description : str, optional

    Returns
    -------
    ControllerData

    Raises
    ------
    ControllerFileError
        With a message naming the offending array, its shape and the expected shape.
    """
    D_ = _as_matrix("D", D, (None, None))
    nu, ny = D_.shape
    if nu < 1 or ny < 1:
        raise ControllerFileError(f"D has shape {D_.shape}: the controller needs ny >= 1 inputs and nu >= 1 outputs")
    A_ = _real("A", A) if np.size(A) else np.zeros((0, 0))
    if A_.ndim != 2 or A_.shape[0] != A_.shape[1]:
        raise ControllerFileError(f"A must be square (nz, nz), got shape {A_.shape}")
    nz = A_.shape[0]
    A_ = _as_matrix("A", A_, (nz, nz), "= (nz, nz)")
    B_ = _as_matrix("B", np.zeros((nz, ny)) if np.size(B) == 0 else B, (nz, ny), "= (nz, ny)")
    C_ = _as_matrix("C", np.zeros((nu, nz)) if np.size(C) == 0 else C, (nu, nz), "= (nu, nz)")
    u0_ = _as_vector("u0", u0, nu)
    y0_ = _as_vector("y0", y0, ny)
    in_names = _as_strings("input_names", input_names, ny)
    in_units = _as_strings("input_units", input_units, ny)
    out_names = _as_strings("output_names", output_names, nu)
    out_units = _as_strings("output_units", output_units, nu)
    _check_names("input_names", in_names)
    _check_names("output_names", out_names)
    both = sorted(set(in_names) & set(out_names))
    if both:
        raise ControllerFileError(f"names used both as input and output: {both}")
    if not isinstance(description, str):
        raise ControllerFileError(f"description must be a str, got {type(description).__name__}")
    for arr in (A_, B_, C_, D_, u0_, y0_):
        arr.setflags(write=False)
    return ControllerData(
        A=A_, B=B_, C=C_, D=D_, u0=u0_, y0=y0_,
        input_names=in_names, input_units=in_units,
        output_names=out_names, output_units=out_units,
        description=description,
    )


def save_controller(
    path: str | PathLike,
    A,
    B,
    C,
    D,
    u0,
    y0,
    input_names: Sequence[str],
    input_units: Sequence[str],
    output_names: Sequence[str],
    output_units: Sequence[str],
    *,
    description: str = "",
) -> Path:
    """Validate a controller and write it to ``path`` as a deterministic ``.npz``.

    Parameters are those of :func:`validate_controller`.  The same arguments always
    produce the same bytes (fixed entry order and zip timestamps).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    data = validate_controller(
        A, B, C, D, u0, y0, input_names, input_units, output_names, output_units, description
    )
    arrays: dict[str, np.ndarray] = {
        "A": data.A, "B": data.B, "C": data.C, "D": data.D,
        "u0": data.u0, "y0": data.y0,
        "input_names": np.array(data.input_names, dtype=str),
        "input_units": np.array(data.input_units, dtype=str),
        "output_names": np.array(data.output_names, dtype=str),
        "output_units": np.array(data.output_units, dtype=str),
        "description": np.array(data.description, dtype=str),
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    path.write_bytes(buffer.getvalue())
    return path


def load_controller(path: str | PathLike) -> ControllerData:
    """Read and validate a controller ``.npz`` written by :func:`save_controller`.

    Parameters
    ----------
    path : str or path-like
        The ``.npz`` file.

    Returns
    -------
    ControllerData

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ControllerFileError
        If keys are missing, the format version is unknown or the content is invalid.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"controller file not found: {path}")
    try:
        loaded = np.load(path, allow_pickle=False)
        content = None
        if isinstance(loaded, np.lib.npyio.NpzFile):
            with loaded as npz:
                content = {key: npz[key] for key in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise ControllerFileError(f"{path}: not a readable .npz archive ({exc or type(exc).__name__})") from None
    if content is None:
        raise ControllerFileError(f"{path}: a single array (.npy), not an .npz archive of the controller's keys")
    missing = [k for k in _REQUIRED_KEYS if k not in content]
    if missing:
        raise ControllerFileError(f"{path}: missing keys {missing} (has {sorted(content)})")
    try:
        version = int(content.get("format_version", FORMAT_VERSION))
    except (TypeError, ValueError):
        raise ControllerFileError(f"{path}: format_version must be an integer") from None
    if version != FORMAT_VERSION:
        raise ControllerFileError(f"{path}: format_version {version} is not supported (expected {FORMAT_VERSION})")
    description = str(content["description"]) if "description" in content else ""
    try:
        return validate_controller(
            *(content[k] for k in _REQUIRED_KEYS), description=description
        )
    except ControllerFileError as exc:
        raise ControllerFileError(f"{path}: {exc}") from None
