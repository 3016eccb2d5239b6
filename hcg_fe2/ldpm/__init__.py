# SPDX-License-Identifier: MIT
"""LDPM kernels on plain arrays (Numba): tessellation, placement, signed distance to the shapes,
facet law, kinematics, forces, mass, time step, steel reinforcement beam elements, contact, point
location in tets; Mandel notation (``mandel``).

Never imports dolfinx or MPI; every kernel has a slow NumPy twin in ``tests/``.
"""
