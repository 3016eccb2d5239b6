# SPDX-License-Identifier: MIT
"""Fail fast under MPI: an uncaught exception on any rank ends the whole job within seconds.

Without this, a rank that raises while the others wait in a collective (a gather of the
checkpoint, a reduction of the residual) leaves the job hanging until it is killed.

* :func:`install_abort_handler` — call once on every rank at start-up (the ``hcg-fe2`` command,
  demos and benchmarks do). When ``MPI.COMM_WORLD.size > 1`` it installs a ``sys.excepthook``
  that prints the traceback and calls ``MPI.COMM_WORLD.Abort(1)``, and it duplicates
  ``COMM_WORLD`` into a private communicator used only by :func:`all_ranks_failed`.
* :func:`all_ranks_failed` — after catching an error, tells whether every rank caught one at
  the same point (a collective input check), so the command can print one message and exit
  normally; otherwise the caller aborts with :func:`abort`.

Serial runs (one rank, or no MPI launcher) are not affected: MPI is not even imported unless the
process was started by a multi-rank launcher or mpi4py is already loaded.
"""
from __future__ import annotations

import os
import sys
import time

__all__ = ["world", "install_abort_handler", "all_ranks_failed", "abort"]

#: Seconds :func:`all_ranks_failed` waits for the other ranks before declaring a one-rank failure.
COLLECTIVE_FAILURE_WAIT = 5.0

_guard = None          # private duplicate of COMM_WORLD (non-blocking barrier of failures)
_previous_hook = None


def _launcher_size() -> int:
    for key in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS"):
        try:
            return int(os.environ[key])
        except (KeyError, ValueError):
            continue
    return 1


def world():
    """``MPI.COMM_WORLD`` if this process is one of several ranks, else None (no MPI import)."""
    if _launcher_size() <= 1 and "mpi4py.MPI" not in sys.modules:
        return None
    from mpi4py import MPI

    return MPI.COMM_WORLD if MPI.COMM_WORLD.size > 1 else None


def abort(code: int, message: str | None = None) -> None:
    """Print ``message`` (prefixed by the rank) and abort every rank of the job with ``code``."""
    comm = world()
    if message:
        prefix = f"[rank {comm.rank}] " if comm is not None else ""
        print(prefix + message, file=sys.stderr, flush=True)
    sys.stdout.flush()
    sys.stderr.flush()
    if comm is None:
        raise SystemExit(code)
    comm.Abort(code)


def _excepthook(exc_type, exc, tb):
    (_previous_hook or sys.__excepthook__)(exc_type, exc, tb)
    comm = world()
    if comm is not None and not issubclass(exc_type, KeyboardInterrupt):
        abort(1, f"uncaught {exc_type.__name__}: aborting all {comm.size} ranks")


def install_abort_handler():
    """Make an uncaught exception on any rank abort the whole MPI job (collective, idempotent).

    Returns:
        ``MPI.COMM_WORLD`` when running on more than one rank, else None.
    """
    global _guard, _previous_hook
    comm = world()
    if comm is None:
        return None
    if _guard is None:
        _guard = comm.Dup()
        if sys.excepthook is not _excepthook:
            _previous_hook = sys.excepthook
            sys.excepthook = _excepthook
    return comm


def all_ranks_failed(timeout: float = COLLECTIVE_FAILURE_WAIT) -> bool:
    """True if every rank calls this within ``timeout`` s (a failure raised collectively).

    Uses a non-blocking barrier on the private communicator, so ranks still busy in another
    collective of ``COMM_WORLD`` cannot be matched by mistake. Call only after
    :func:`install_abort_handler`; on one rank (or without MPI) returns True at once.
    """
    if _guard is None:
        return True
    req = _guard.Ibarrier()
    deadline = time.monotonic() + timeout
    while not req.Test():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True
