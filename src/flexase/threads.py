"""BLAS threads of flexase's entry points: the command line, the plant (and so
the plant FMU) and the FMU build set them here, in one place.

On the 2-core machines this project runs on, one BLAS thread is fastest for
every command measured (docs/performance.md): the matrices of a modal
basis of up to 300 modes are too small for a second thread to pay for its
synchronisation, and a second thread competes with the other process of a
co-simulation.  ``FLEXASE_BLAS_THREADS`` overrides the number (``0``: leave
the BLAS libraries as they are).
"""

from __future__ import annotations

from flexase import settings

BLAS_THREADS = 1
"""Default BLAS threads (measured fastest, see the module notes)."""


def blas_threads() -> int:
    """The thread count asked for: ``FLEXASE_BLAS_THREADS`` if set to an integer >= 0, else :data:`BLAS_THREADS`."""
    return settings.blas_threads(BLAS_THREADS)


def limit_blas_threads(threads: int | None = None) -> int:
    """Limit the BLAS libraries of numpy and scipy (each ships its own) and any
    other loaded in this process to ``threads`` threads (default
    :func:`blas_threads`; 0 leaves them alone).  Returns the limit applied (0
    if none, also when threadpoolctl is not installed)."""
    n = blas_threads() if threads is None else int(threads)
    if n <= 0:
        return 0
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # an FMU host's Python may not have it: the BLAS defaults stay
        return 0
    import numpy  # noqa: F401  (load both BLAS libraries, so that both are limited)
    import scipy.linalg  # noqa: F401

    threadpool_limits(limits=n, user_api="blas")
    return n
