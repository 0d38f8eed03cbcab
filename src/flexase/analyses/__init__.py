"""Analyses of the paper's Section IV: flutter, stability, responses, payload sweeps,
modal contributions, gust responses and the gust stability boundary."""
