# SPDX-License-Identifier: MIT
"""hcg_fe2: multiscale LDPM (discrete, periodic RVE, coarse graining, FE²) for concrete.

Units everywhere: mm, N, MPa, s, tonne (densities in t/mm³).
"""
import os as _os
from importlib.metadata import PackageNotFoundError, version as _version

# One BLAS thread per MPI rank: with several ranks per node, OpenBLAS's own threads oversubscribe
# the cores and spin (sched_yield) against the other ranks. Takes effect only if numpy is not yet
# imported; an explicit setting in the environment wins.
if int(_os.environ.get("OMPI_COMM_WORLD_SIZE", _os.environ.get("PMI_SIZE", "1"))) > 1:
    for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        _os.environ.setdefault(_name, "1")

try:
    __version__ = _version("hcg_fe2")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.1.0"

from hcg_fe2.errors import InputError  # noqa: E402

__all__ = ["InputError", "__version__"]
