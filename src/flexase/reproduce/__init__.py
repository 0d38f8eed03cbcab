"""``flexase reproduce``: the paper's quantitative results re-run and judged
(:func:`flexase.reproduce.run.reproduce`; the paper's numbers in :mod:`flexase.reproduce.paper`)."""

from flexase.reproduce.run import DEFAULT_DESIGN_FILE, ReproduceReport, ReproduceSettings, reproduce, settings_for

__all__ = ["DEFAULT_DESIGN_FILE", "ReproduceReport", "ReproduceSettings", "reproduce", "settings_for"]
