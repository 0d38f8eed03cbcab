"""The runtime plant: the nonlinear aircraft as a stepping plant (set inputs, step, read
outputs), independent of FMI.

* :mod:`flexase.runtime.plant` -- :class:`~flexase.runtime.plant.AircraftPlant`, what the
  ``FlexibleAircraft`` FMU (``fmu_src/FlexibleAircraft.py``) wraps and what the plant FMU
  bundles with the physics (:data:`flexase.fmi.build.PLANT_RUNTIME`);
* :mod:`flexase.runtime.integrator_state` -- what of the integrator's carried state a
  saved plant state holds;
* :mod:`flexase.runtime.fmu_variables` -- the model-dependent descriptions of the plant
  FMU's variables.

This room sits above :mod:`flexase.solvers` and below :mod:`flexase.fmi` and
:mod:`flexase.analyses`; it imports neither.  Nothing is imported here.
"""
