# SPDX-License-Identifier: MIT
"""Under ``mpirun`` every rank gets its own pytest base temporary folder, and a failing test
aborts the whole job.

Two ranks sharing ``/tmp/pytest-of-USER`` race when pytest prunes old folders. Tests that need
one folder on all ranks broadcast rank 0's ``tmp_path``.

A test that fails on one rank (an assertion checked on rank 0 only, say) leaves the other rank
waiting in the next collective call forever; so under ``mpirun`` the first failure prints its
report and calls ``MPI.COMM_WORLD.Abort(1)``: the job ends at once with a non-zero status.
"""
import os
import sys
import tempfile

import pytest


def _world():
    size = int(os.environ.get("OMPI_COMM_WORLD_SIZE", os.environ.get("PMI_SIZE", "1")))
    rank = os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0"))
    return size, rank


def pytest_configure(config):
    size, rank = _world()
    if size > 1 and config.option.basetemp is None:
        config.option.basetemp = tempfile.mkdtemp(prefix=f"pytest-rank{rank}-")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    size, rank = _world()
    if size > 1 and report.failed:
        from mpi4py import MPI

        sys.stderr.write(f"\n[rank {rank}] FAILED {item.nodeid} ({report.when}) under mpirun — aborting the job "
                         f"so that no rank waits forever:\n{report.longreprtext}\n")
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)
