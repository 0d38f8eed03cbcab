"""Output: figures (:mod:`flexase.io.plots`) and CSV tables."""
