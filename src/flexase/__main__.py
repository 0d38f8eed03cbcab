"""``python -m flexase`` and the ``flexase`` console script: the command-line interface
(:mod:`flexase.cli.main`), with a Ctrl-C while its modules load ending quietly (exit status 130)."""

from __future__ import annotations

import sys


def main(argv=None) -> int:
    """Run one command (:func:`flexase.cli.main.main`)."""
    try:
        from flexase.cli.main import main as run
    except KeyboardInterrupt:
        print("\nflexase: interrupted", file=sys.stderr)
        return 130
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
