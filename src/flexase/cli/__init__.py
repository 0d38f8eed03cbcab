"""Command-line interface: ``flexase <command> MODEL [options]`` (see :mod:`flexase.cli.main`)."""

from flexase.cli.main import main

__all__ = ["main"]
