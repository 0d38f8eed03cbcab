"""Command-line options under their one spelling, with the old spellings kept as hidden
aliases (accepted, absent from ``--help``).

The gust options are named after the quantities (:mod:`flexase.params`): ``--u-g-m-s``
(``u_g_m_s``), ``--t-g-s`` (``t_g_s``), ``--gust-start-s`` (``gust_start_s``).
"""

from __future__ import annotations

import argparse

__all__ = ["RENAMED_OPTIONS", "renamed_option"]

RENAMED_OPTIONS = {
    # command: {old option: new option}
    "cosim": {"--gust-ug": "--u-g-m-s", "--gust-tg": "--t-g-s", "--gust-start": "--gust-start-s"},
    "contributions": {"--gust-ug": "--u-g-m-s", "--gust-tg": "--t-g-s"},
    "gust-response": {"--ug": "--u-g-m-s", "--gust-tg": "--t-g-s"},
    "gust-boundary": {"--ug": "--u-g-m-s", "--tg": "--t-g-s"},
}
"""The renamed options of each command (the README's "Renamed keys" table lists them)."""


def renamed_option(parser, command: str, new: str, **kwargs) -> None:
    """Add option ``new`` to ``parser`` and, as hidden aliases of the same ``dest``, its old
    spellings of :data:`RENAMED_OPTIONS` for ``command``."""
    action = parser.add_argument(new, **kwargs)
    alias = {k: v for k, v in kwargs.items() if k in ("type", "nargs", "action")}
    for old, renamed in RENAMED_OPTIONS.get(command, {}).items():
        if renamed == new:
            parser.add_argument(old, dest=action.dest, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **alias)
