"""Control synthesis (paper Sec. III.B): balanced reduction, H-infinity design, the closed loop."""
