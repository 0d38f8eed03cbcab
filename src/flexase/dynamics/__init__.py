"""Dynamics: the nonlinear modal system (eq. 34) and its tensor form, kinematics, measurements, the stiff integrator."""
