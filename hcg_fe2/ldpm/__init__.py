# SPDX-License-Identifier: MIT
"""LDPM kernels on plain arrays (Numba): tessellation, placement, facet law, forces, mass, time step,
steel reinforcement beam elements.

Never imports dolfinx or MPI; every kernel has a slow NumPy twin in ``tests/``.
"""
