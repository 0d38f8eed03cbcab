"""The plant FMU's input start values: the trim of its default parameters, computed at build.

A host that sets nothing flies the plant FMU at its default parameters with the inputs'
``start`` values, so the build trims that plant (the FMU's defaults: the model file's
flight condition and payload, the default modal basis) and writes the trim's control and
engine inputs to ``resources/input_starts.json``, which the slave reads for its inputs'
start values (written with an exact round trip).  The FMU never overwrites an input; a
host at other parameters feeds the ``trim.<input>`` calculated parameters instead
(``flexase.fmi.cosim`` does).
"""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path

from flexase.errors import FlexaseError

__all__ = ["INPUT_STARTS_FILE", "default_trim_inputs", "write_input_starts"]

INPUT_STARTS_FILE = "input_starts.json"
"""Name of the file in the plant FMU's ``resources/`` (``fmu_src/FlexibleAircraft.py`` reads it)."""


def default_trim_inputs(model_path: str | PathLike) -> tuple[dict[str, float], str]:
    """The trim's control and engine inputs of the plant FMU at its default parameters.

    Returns
    -------
    inputs : dict of str to float
        Input name -> trim value (deg for control groups, N for engine groups); the gust
        input is 0.  Empty for a clamped model (no trim: the inputs start at 0) and when
        the trim fails (the FMU's initialisation then reports it).
    note : str
        Why the trim failed (the inputs then start at 0), else ''.
    """
    from flexase.model import load_model
    from flexase.modal.basis import default_n_modes
    from flexase.runtime.plant import GUST_INPUT, AircraftPlant

    model = load_model(model_path)
    if model.boundary != "free":
        return {}, ""  # clamped: no trim to find, the inputs start at 0
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl ships with scipy's stack here
        threadpool_limits = None
    try:
        plant = AircraftPlant(model, n_modes=default_n_modes(model, "plant"))
        if threadpool_limits is None:
            plant.initialize(True)
        else:
            with threadpool_limits(limits=1, user_api="blas"):  # as the FMU runs (flexase.threads)
                plant.initialize(True)
    except FlexaseError as exc:
        return {}, f"no trim at the default parameters ({exc}): the inputs start at 0"
    return {**plant.trim_inputs(), GUST_INPUT: 0.0}, ""


def write_input_starts(model_path: str | PathLike, dest: str | PathLike) -> tuple[Path, str]:
    """Write ``dest`` (JSON: ``{"inputs": {name: value}}``, values with an exact round
    trip) for :func:`default_trim_inputs` of ``model_path``.  Returns (the file, the note)."""
    inputs, note = default_trim_inputs(model_path)
    dest = Path(dest)
    dest.write_text(json.dumps({"what": "start values of the inputs: the trim of the default parameters",
                                "inputs": inputs}, indent=1, sort_keys=True) + "\n")
    return dest, note
