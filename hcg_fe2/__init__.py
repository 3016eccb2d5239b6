# SPDX-License-Identifier: MIT
"""hcg_fe2: multiscale LDPM (discrete, periodic RVE, coarse graining, FE²) for concrete.

Units everywhere: mm, N, MPa, s, tonne (densities in t/mm³).
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("hcg_fe2")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.1.0"

from hcg_fe2.errors import InputError  # noqa: E402

__all__ = ["InputError", "__version__"]
