"""The errors flexase raises: one hierarchy.

* :class:`FlexaseError` -- the base of every error below;
* :class:`InputError` -- bad input (a model file, a parameter, a design or campaign
  file, a controller file, an option): the command-line interface exits with status 2;

  * :class:`FileError` -- a file is malformed (file, where, reason): :class:`ModelError` a
    model file (malformed or non-physical), :class:`SpecError` a campaign spec file and its
    subclass :class:`DesignSpecError` an H-infinity design file;
  * :class:`PlantError` -- a plant parameter out of range;
  * :class:`ControllerFileError` -- a controller file is malformed;
  * :class:`BasisError` -- a number of modes outside the admissible range;
  * :class:`ResourceError` -- a request beyond a documented limit (file size, nodes, modes,
    steps, sweep points, memory; :mod:`flexase.limits`), refused before anything is allocated;
  * defined beside their checks: ``flexase.structure.modes.SingularStructure`` (and its
    ``SingularMass``; a model file's structure whose modes cannot be computed) and
    ``flexase.fmi.pyhost.LinkError`` (the machine cannot link an FMU to libpython);

* :class:`SolverError` -- a solver that did not converge or failed on valid input (a trim,
  an H-infinity design that does not stabilise): exit status 1;

  * :class:`TrimFailed` -- the trim an analysis starts from did not converge;
  * :class:`DesignFailed` -- the H-infinity design failed;

* :class:`ClusterError` -- the computing infrastructure failed, not the input nor a solver
  (a Dask scheduler lost, unreachable or silent, no workers): exit status 75 (``EX_TEMPFAIL``,
  try again: a campaign rerun resumes).

Every class also derives from ``ValueError`` (what these errors were before the hierarchy
existed), so a caller's ``except ValueError`` keeps catching them.  The converse does not
hold: a plain ``ValueError`` (or ``TypeError``, ``KeyError``, ...) that reaches a caller is
not one of these and means a bug in flexase; flexase itself never catches ``ValueError`` to
mean bad input (it catches these classes), and the command-line interface reports any
other exception as an internal error with its traceback (exit status 3).  A check that can
only fail through a bug in flexase (an internal invariant) raises ``RuntimeError`` or
``AssertionError``, never one of these classes.
"""

from __future__ import annotations

__all__ = ["BasisError", "ClusterError", "ControllerFileError", "DesignFailed", "DesignSpecError", "FileError",
           "FlexaseError", "InputError", "ModelError", "PlantError", "ResourceError", "SolverError", "SpecError",
           "TrimFailed"]


class FlexaseError(ValueError):
    """Base of every error flexase raises on purpose."""


class InputError(FlexaseError):
    """Bad input: a file, a parameter or an option (CLI exit status 2)."""


class SolverError(FlexaseError):
    """A solver failed on valid input: no convergence, no stabilising design (CLI exit status 1)."""


class FileError(InputError):
    """A file the user gave is malformed: a model file (:class:`ModelError`) or a spec file
    (:class:`SpecError`).

    Parameters
    ----------
    path : str
        The file.
    where : str
        Where inside it: a model file's table path (``"section.wing.EI2"``,
        ``"beam[0].segment[1].length"``) or a spec file's key (``"grid.gust[1].t_g_s"``);
        ``""`` for the file as a whole.
    reason : str
        What is wrong.
    """

    def __init__(self, path: str, where: str, reason: str):
        self.path = str(path)
        self.where = where
        self.reason = reason
        super().__init__(f"{self.path}: {where}: {reason}" if where else f"{self.path}: {reason}")


class ModelError(FileError):
    """A model file is malformed or non-physical (``where``: the table path)."""


class PlantError(InputError):
    """A plant parameter is out of range, or the plant cannot be initialised (its trim failed)."""


class ControllerFileError(InputError):
    """A controller file is malformed (the message names the file and the key)."""


class BasisError(InputError):
    """A number of modes outside the admissible range (the message gives the range)."""


class SpecError(FileError):
    """A spec file (a campaign's or an H-infinity design's TOML file) is malformed
    (``where``: the key, e.g. ``"grid.gust[1].t_g_s"``)."""


class DesignSpecError(SpecError):
    """An H-infinity design file is malformed, or does not fit the model it is applied to
    (``where`` is the key inside the file, e.g. ``"measurement[2].noise.corner_rad_s"``)."""


class ResourceError(InputError):
    """A request beyond a documented limit (:mod:`flexase.limits`): the message gives the
    estimate, the limit and what to change."""


class TrimFailed(SolverError):
    """The trim of an aircraft that an analysis starts from did not converge."""


class DesignFailed(SolverError):
    """The H-infinity design failed (e.g. the controller does not stabilise the full-order model)."""


class ClusterError(FlexaseError):
    """The Dask cluster failed (scheduler lost or unreachable, no workers): not a result of
    any case, which stay unrecorded for a rerun (CLI exit status 75)."""
