# SPDX-License-Identifier: MIT
"""Geometry: mix design, particle placement, surface nodes, gmsh specimens, periodic RVEs, importers."""
