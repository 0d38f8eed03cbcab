"""Static solvers (paper Sec. III.A): Newton's method, nonlinear statics, trim, linearisation."""
