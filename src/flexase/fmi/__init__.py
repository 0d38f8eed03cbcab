"""FMI: the controller exchange file, the FMU and SSP builders, and the fmpy co-simulation
(the stepping plant the plant FMU wraps is :mod:`flexase.runtime.plant`).

* :mod:`flexase.fmi.controller_file` -- the ``controller.npz`` that the ``HinfController``
  FMU (``fmu_src/HinfController.py``) bundles and reads;
* :mod:`flexase.fmi.build` -- builds the FMUs reproducibly (behind ``build_fmu.py``);
* :mod:`flexase.fmi.pyhost` -- links the FMU binaries to libpython and records the Python
  they need, so that C/C++ hosts can run them;
* :mod:`flexase.fmi.ssp` -- the closed-loop SSP archive;
* :mod:`flexase.fmi.cosim` -- closed-loop co-simulation of the two FMUs with fmpy.

Nothing is imported here, so that importing this package does not pull in fmpy,
pythonfmu or the builders.
"""
