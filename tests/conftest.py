# SPDX-License-Identifier: MIT
"""Under ``mpirun`` every rank gets its own pytest base temporary folder.

Two ranks sharing ``/tmp/pytest-of-USER`` race when pytest prunes old folders. Tests that need
one folder on all ranks broadcast rank 0's ``tmp_path``.
"""
import os
import tempfile


def pytest_configure(config):
    size = int(os.environ.get("OMPI_COMM_WORLD_SIZE", os.environ.get("PMI_SIZE", "1")))
    if size > 1 and config.option.basetemp is None:
        rank = os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0"))
        config.option.basetemp = tempfile.mkdtemp(prefix=f"pytest-rank{rank}-")
