"""The pythonfmu slave scripts of the two FMUs (``FlexibleAircraft.py``, ``HinfController.py``).

In an installed flexase this folder is the package ``flexase.fmi.slaves``, so that
:mod:`flexase.fmi.build` finds the scripts without the repository.  pythonfmu imports
each script as a top-level module; nothing here is imported by them.
"""
