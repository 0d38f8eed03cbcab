"""The plant's numba kernels compiled for the generic x86-64 CPU, for the plant FMU to ship.

A first use of the plant FMU on a machine would otherwise compile them (about 35 s CPU at
150 modes); see :mod:`flexase.dynamics.kernel_cache` for why generic code can be shipped
and how the FMU loads it.
"""

from __future__ import annotations

import subprocess
import sys
from os import PathLike

from flexase import settings

__all__ = ["SHIPPED_KERNELS_DIR", "compile_portable_kernels"]

SHIPPED_KERNELS_DIR = "numba_kernels"
"""Folder in the plant FMU's ``resources/`` holding numba's cache files of the kernels,
compiled for the generic x86-64 CPU at build time (:func:`compile_portable_kernels`)."""

_WARM_UP = """
import sys
from flexase.dynamics import kernel_cache
if not kernel_cache.portable_code():
    sys.exit("numba cannot target the generic CPU here (NUMBA_CPU_NAME is set to another CPU)")
from flexase.threads import limit_blas_threads
limit_blas_threads()
from flexase.errors import FlexaseError
from flexase.model import load_model
from flexase.modal.basis import default_n_modes
from flexase.runtime.plant import AircraftPlant
model = load_model(sys.argv[1])
try:
    plant = AircraftPlant(model, n_modes=default_n_modes(model, "plant"))
except FlexaseError as exc:  # the slave refuses this model too, and the build says why
    print(exc, file=sys.stderr)
    sys.exit(2)
try:
    plant.initialize(model.boundary == "free")
except FlexaseError:  # no trim at the default parameters: the kernels compile all the same
    plant.initialize(False)
for k in range(2):
    plant.do_step(0.01 * k, 0.01)
    plant.outputs()
if model.boundary == "free" and plant.trim is not None:  # the gust's kernels too (a first gust step compiled them)
    from flexase.params import Gust
    gusty = AircraftPlant(model, n_modes=default_n_modes(model, "plant"), gust=Gust(u_g_m_s=1.0, t_g_s=1.0))
    gusty.initialize(True)
    flap = gusty.input_names[0]
    for k in range(4):  # held, then moving inputs: the carried rate, then the start rate on the envelope's shape
        gusty.set_input(flap, gusty.inputs[flap] + (0.1 if k >= 2 else 0.0))
        gusty.do_step(0.01 * k, 0.01)
        gusty.outputs()
if kernel_cache.load() is None:
    sys.exit("numba is not available: no compiled kernels")
print(kernel_cache.export_cache(sys.argv[2]))
"""


def compile_portable_kernels(model_path: str | PathLike, dest: str | PathLike) -> int:
    """Compile the plant's numba kernels for the generic x86-64 CPU and copy numba's
    cache files to ``dest`` (see :mod:`flexase.dynamics.kernel_cache`).

    Runs a short plant of the model (trim, two steps, and for a trimmed free-flying model four
    steps through a gust, the inputs held then moving) in a child process whose numba
    targets the generic CPU (:func:`flexase.dynamics.kernel_cache.portable_code`); its
    cache is the user's (``<digest>_generic``), so a second build with the same kernels
    loads instead of compiling.  The child runs without ``NUMBA_CACHE_DIR``: numba would
    cache there instead of next to the kernels, where the build collects the files.

    Returns
    -------
    int
        Number of cache files copied (0 when numba is not installed or disabled, or when
        the plant refuses the model: the slave's build then says why).

    Raises
    ------
    RuntimeError
        If the child process fails (its stderr in the message).
    """
    import importlib.util

    if not settings.numba_enabled() or importlib.util.find_spec("numba") is None:
        return 0
    env = settings.child_environment(without=("NUMBA_CACHE_DIR",))
    run = subprocess.run([sys.executable, "-c", _WARM_UP, str(model_path), str(dest)],
                         capture_output=True, text=True, env=env)
    if run.returncode == 2:  # a model the plant refuses: building the slave reports it
        return 0
    if run.returncode != 0:
        raise RuntimeError(f"compiling the portable kernels failed: {run.stderr.strip()[-2000:]}")
    return int(run.stdout.strip().splitlines()[-1])
