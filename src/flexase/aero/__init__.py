"""Aerodynamics: strip theory with the rational-function approximation (eq. 6-25), strips of a model, gust fields."""
