"""The Dask side of a campaign with a bound on every wait: connecting to a scheduler, waiting
for workers, waiting for the cases, and telling a failed case from a failed cluster.

Every connect and wait here ends within its timeout with a
:class:`flexase.errors.ClusterError` (one line, no Dask traceback): a silent listener at
the scheduler's address, a service that is not a Dask scheduler, a scheduler without
workers, a scheduler that goes away, a worker pool that goes away.  Such a fault is never
a case's result: the cases it interrupted stay unrecorded and a rerun runs them.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from urllib.parse import urlsplit

from flexase.errors import ClusterError, InputError

__all__ = ["CONNECT_TIMEOUT_S", "WORKER_TIMEOUT_S", "check_address", "connect", "quiet_dask_logs", "wait_any",
           "wait_for_workers"]

CONNECT_TIMEOUT_S = 20.0
"""Longest wait for a scheduler to answer a connection [s]."""
WORKER_TIMEOUT_S = 120.0
"""Longest wait for a first worker, or without any worker while cases are pending [s]."""
POLL_S = 2.0
"""How often a wait for cases looks at the cluster [s]."""


def check_address(scheduler: str) -> str:
    """``scheduler`` if it is a ``tcp://host:port`` (or ``host:port``) address.

    Raises
    ------
    InputError
        Another protocol (``ucx://``, ``inproc://``, ...), no host or no port.
    """
    text = scheduler if "://" in scheduler else f"tcp://{scheduler}"
    parts = urlsplit(text)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "tcp":
        raise InputError(f"--scheduler {scheduler}: only tcp://host:port addresses are supported "
                         f"(not {parts.scheme}://)")
    if not parts.hostname or port is None or parts.path not in ("", "/"):
        raise InputError(f"--scheduler {scheduler}: expected tcp://host:port")
    return text


def connect(scheduler: str, timeout_s: float | None = None):
    """A ``distributed.Client`` of the scheduler at ``scheduler``, connected within
    ``timeout_s`` [s] (default :data:`CONNECT_TIMEOUT_S`).

    Raises
    ------
    InputError
        A malformed address (:func:`check_address`).
    ClusterError
        Nothing answered as a Dask scheduler within ``timeout_s`` (refused, silent, or
        another service).
    """
    from distributed import Client

    address = check_address(scheduler)
    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    box: dict = {}
    lock = threading.Lock()

    def attempt():
        try:
            client = Client(address, timeout=f"{timeout_s}s")
        except BaseException as exc:  # noqa: BLE001 - reported below, in the caller's thread
            box["error"] = exc
            return
        with lock:
            late = box.get("abandoned", False)
            if not late:
                box["client"] = client
        if late:  # connected after the caller gave up: nobody would close it
            client.close()

    # Client() itself can wait forever on a listener that never answers the handshake: run
    # it in a daemon thread and stop waiting for it at the deadline.
    thread = threading.Thread(target=attempt, name="flexase-connect", daemon=True)
    thread.start()
    thread.join(min(1.0, timeout_s + 2.0))
    parts = urlsplit(address)  # not connected within a second: Client() retries a refused
    refused = thread.is_alive() and _refused(parts.hostname, parts.port)  # address until the timeout
    if not refused:
        thread.join(max(0.0, timeout_s + 1.0))
    with lock:
        if "client" in box:
            return box["client"]
        box["abandoned"] = True
    if refused:
        reason = f"connection refused: nothing listens on {parts.hostname}:{parts.port}"
    elif "error" in box and isinstance(box["error"], MemoryError):
        reason = "it answered something that is not the Dask protocol"
    elif "error" in box:
        reason = f"{type(box['error']).__name__}: {' '.join(str(box['error']).split())[:200]}"
    else:
        reason = f"no Dask scheduler answered within {timeout_s:g} s"
    raise ClusterError(f"--scheduler {scheduler}: cannot connect ({reason})")


def _refused(host: str, port: int) -> bool:
    """A TCP connection to ``host:port`` is refused at once (nothing listens there); False
    when it opens, or for a silent or unreachable address (the Client's timeout decides)."""
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return False
    except ConnectionRefusedError:
        return True
    except OSError:
        return False


def quiet_dask_logs() -> None:
    """Silence Dask's own logging (its connection faults come with tracebacks), including
    the loggers that Dask's configuration gave their own levels: a campaign reports a fault
    of the cluster in one line."""
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.CRITICAL)


def _workers(client) -> int:
    try:
        return len(client.scheduler_info(n_workers=-1)["workers"])
    except TypeError:  # older distributed: no n_workers
        return len(client.scheduler_info()["workers"])


def wait_for_workers(client, where: str, timeout_s: float | None = None) -> None:
    """Return once the scheduler has a worker; at most ``timeout_s`` [s] (default
    :data:`WORKER_TIMEOUT_S`).

    Raises
    ------
    ClusterError
        No worker within ``timeout_s``, or the scheduler went away.
    """
    timeout_s = WORKER_TIMEOUT_S if timeout_s is None else timeout_s
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if _workers(client) > 0:
                return
        except Exception as exc:  # noqa: BLE001 - any failure to ask is the cluster's
            raise ClusterError(f"{where}: the scheduler does not answer ({type(exc).__name__})") from None
        if time.monotonic() > deadline:
            raise ClusterError(f"{where}: no worker joined within {timeout_s:g} s; start workers "
                               f"(dask worker ADDRESS) and run the campaign again")
        time.sleep(0.5)


def wait_any(client, futures, where: str, timeout_s: float | None = None, interrupted=None) -> set:
    """The futures of ``futures`` that are done, waiting until one is (``timeout_s``
    default :data:`WORKER_TIMEOUT_S`); ``interrupted()``, if given, is polled while waiting.

    Raises
    ------
    ClusterError
        The client lost its scheduler, or the cluster had no worker for ``timeout_s`` [s]
        while cases were pending.
    """
    from distributed import wait

    timeout_s = WORKER_TIMEOUT_S if timeout_s is None else timeout_s
    idle_since = None
    while True:
        try:
            done, _ = wait(list(futures), timeout=POLL_S, return_when="FIRST_COMPLETED")
            if done:
                return set(done)
        except TimeoutError:
            pass
        except Exception as exc:  # noqa: BLE001 - cancelled by a lost scheduler, a closed connection
            reason = " ".join(str(exc).split())[:160]
            raise ClusterError(f"{where}: lost the connection to the scheduler ({type(exc).__name__}: "
                               f"{reason}); the unfinished cases are left unrecorded, a rerun runs them") from None
        if interrupted is not None and interrupted():
            raise KeyboardInterrupt
        if client.status not in ("running", "connecting"):
            raise ClusterError(f"{where}: lost the connection to the scheduler")
        try:
            workers = _workers(client)
        except Exception:  # noqa: BLE001 - the scheduler did not answer
            raise ClusterError(f"{where}: lost the connection to the scheduler") from None
        now = time.monotonic()
        idle_since = None if workers else (idle_since or now)
        if idle_since is not None and now - idle_since > timeout_s:
            raise ClusterError(f"{where}: no worker for {timeout_s:g} s while cases were pending")
