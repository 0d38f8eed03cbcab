"""Modal couplings of the intrinsic beam equations (eq. 3, 26) and the mode-basis policy."""
