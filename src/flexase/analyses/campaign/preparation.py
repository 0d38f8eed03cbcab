"""What a worker builds once for a whole campaign: the H-infinity controller of
``controller = "design"`` and the FMUs of the ``fmu`` route.

Both take and return file contents (bytes), not paths, so they run on any worker of a
cluster whether or not it shares a file system with the process that runs the campaign;
that process writes what they return into the campaign folder.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from flexase.analyses.campaign.worker import WORKER
from flexase.analyses.design import design_controller_file

__all__ = ["build_fmus", "design_controller"]


def design_controller(model_file: bytes, model_name: str, spec_file: bytes, spec_name: str, *,
                      n_modes: int | None = None, payload_kg: float | None = None) -> bytes:
    """The controller file (bytes) of the H-infinity design of the model at its trim with
    the design file ``spec_file`` (:func:`flexase.analyses.design.design_controller_file`)."""
    WORKER.pin_blas_threads()
    with tempfile.TemporaryDirectory(prefix="flexase-design-") as folder:
        path = Path(folder) / "controller.npz"
        design_controller_file(WORKER.materialise(model_file, model_name), path,
                               WORKER.materialise(spec_file, spec_name), payload_kg=payload_kg, n_modes=n_modes)
        return path.read_bytes()


def build_fmus(model_file: bytes, model_name: str, controller_file: bytes) -> tuple[bytes, bytes]:
    """(plant FMU, controller FMU) contents built from a model file and a controller file
    (:mod:`flexase.fmi.build`)."""
    # fmi.build (about 60 ms of imports) only on the fmu route: the engine imports this module always
    from flexase.fmi.build import build_controller_fmu, build_plant_fmu

    WORKER.pin_blas_threads()
    with tempfile.TemporaryDirectory(prefix="flexase-fmus-") as folder:
        plant = build_plant_fmu(WORKER.materialise(model_file, model_name), folder)
        controller = build_controller_fmu(WORKER.materialise(controller_file, "controller.npz"), folder)
        return plant.read_bytes(), controller.read_bytes()
