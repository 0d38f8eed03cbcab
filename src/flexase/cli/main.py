"""Command-line interface: ``flexase <command> MODEL [options]``.

Every command prints a human summary, or with ``--json`` one JSON object whose keys are
part of the interface (the fields of the API's result objects, :mod:`flexase`).  A bad
model file or option prints one line naming what is wrong and exits with status 2 (no
traceback); a solver that does not converge exits with status 1 after printing what it
has.  The commands only parse, call the API and print.
"""

from __future__ import annotations

import argparse
import sys

from flexase.cli import campaign, control, cosim, flight, structure
from flexase.errors import InputError, SolverError
from flexase.threads import limit_blas_threads

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexase", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (structure, flight, cosim, control, campaign):
        group.add_commands(sub)
    return parser


def main(argv=None) -> int:
    """Run one command; returns the exit status (0 ok, 1 solver failure, 2 bad input, 130 interrupted)."""
    args = build_parser().parse_args(argv)
    limit_blas_threads()
    try:
        return args.func(args)
    except SolverError as err:
        print(f"flexase: error: {err}", file=sys.stderr)
        return 1
    except (InputError, ValueError) as err:  # a ValueError from a check deeper down is bad input too
        print(f"flexase: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
