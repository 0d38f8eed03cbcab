"""The pythonfmu slave scripts of the two FMUs (``FlexibleAircraft.py``, ``HinfController.py``)
and their helpers (``pyfmu_host.py``: libpython, the Python environment, a clean exit;
``pyfmu_checks.py``: FMI call-sequence checks), which both FMUs bundle.

In an installed flexase this folder is the package ``flexase.fmi.slaves``, so that
:mod:`flexase.fmi.build` finds the scripts without the repository.  pythonfmu imports
each script as a top-level module; nothing here is imported by them.
"""
