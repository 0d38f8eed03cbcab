"""Command-line interface: ``flexase <command> MODEL [options]``.

Every command prints a human summary, or with ``--json`` one JSON object whose keys are
part of the interface (the fields of the API's result objects, :mod:`flexase`).  A bad
model file, option or other input (:class:`flexase.errors.InputError`, a file that cannot
be read or written) prints one line naming what is wrong and exits with status 2 (no
traceback); a solver that does not converge (:class:`flexase.errors.SolverError`) exits
with status 1 after printing what it has; Ctrl-C exits with status 130 (a run keeps and
reports what it computed).  Any other exception is a bug in flexase, never bad input: it
is reported as an internal error with its full traceback and exit status 3.  Output
paths (``--out``, ``--plot``) are checked before any computation.  The commands only
parse, call the API and print.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from flexase.cli import campaign, control, cosim, flight, loads, reproduce, structure
from flexase.cli.common import INTERRUPTED
from flexase.errors import ClusterError, InputError, SolverError
from flexase.io.outputs import output_file, output_folder
from flexase.threads import limit_blas_threads

__all__ = ["build_parser", "main"]

OUTPUT_FOLDERS = {"out": "--out"}
"""Parsed options naming an output folder, and how the user writes them."""
OUTPUT_FILES = {"plot": "--plot"}
"""Parsed options naming an output file."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexase", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (structure, flight, cosim, control, campaign, loads, reproduce):
        group.add_commands(sub)
    return parser


def _missing_top(path: Path) -> Path | None:
    """The outermost folder of ``path`` that does not exist yet (None if it exists)."""
    top = None
    for folder in (path, *path.parents):
        if folder.exists():
            break
        top = folder
    return top


def check_outputs(args) -> list[tuple[Path, Path]]:
    """Check (and create) the output folders and files of parsed ``args`` before any work.

    Returns
    -------
    list of (folder, outermost created folder)
        What was created, for :func:`_remove_created`.

    Raises
    ------
    InputError
        An output path that cannot be written (:mod:`flexase.io.outputs`).
    """
    created = []
    for name, option in {**OUTPUT_FOLDERS, **OUTPUT_FILES}.items():
        value = getattr(args, name, None)
        if value is None:
            continue
        folder = Path(value) if name in OUTPUT_FOLDERS else Path(value).parent
        top = _missing_top(folder)
        (output_folder if name in OUTPUT_FOLDERS else output_file)(value, option)
        if top is not None:
            created.append((folder, top))
    return created


def _remove_created(created) -> None:
    """Remove the folders :func:`check_outputs` created while they are still empty."""
    for folder, top in created:
        for path in (folder, *folder.parents):
            try:
                path.rmdir()
            except OSError:
                break
            if path == top:
                break


INTERNAL_ERROR = 3
"""Exit status of an exception that is not a flexase error: a bug in flexase."""


def main(argv=None) -> int:
    """Run one command; returns the exit status (0 ok, 1 solver failure, 2 bad input,
    3 internal error (a bug), 75 cluster failed, 130 interrupted)."""
    args = build_parser().parse_args(argv)
    limit_blas_threads()
    created = []
    try:
        created = check_outputs(args)
        return args.func(args)
    except SolverError as err:
        print(f"flexase: error: {err}", file=sys.stderr)
        return 1
    except InputError as err:
        print(f"flexase: error: {err}", file=sys.stderr)
        _remove_created(created)
        return 2
    except OSError as err:  # a file that cannot be read or written
        where = f"{err.filename}: " if err.filename else ""
        print(f"flexase: error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
    except MemoryError:
        print("flexase: error: out of memory (the request is beyond this machine; see "
              "FLEXASE_MEMORY_LIMIT_MB in docs/limits-and-errors.md)", file=sys.stderr)
        return 1
    except ClusterError as err:  # the cluster, not the input nor a solver: a rerun resumes
        print(f"flexase: error: {err}", file=sys.stderr)
        return campaign.CLUSTER_FAILED
    except KeyboardInterrupt:
        print("\nflexase: interrupted", file=sys.stderr)
        return INTERRUPTED
    except Exception:  # noqa: BLE001 - not a flexase error: a bug, reported as one
        print("flexase: internal error (a bug in flexase, please report it):", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)
        _remove_created(created)
        return INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
