# SPDX-License-Identifier: MIT
"""Signed distance to the specimen shapes, on plain data (Numba).

A shape of ``hcg_fe2.geometry.shapes`` reduces itself to ``(shape_code, shape_params)``
(``shape.code()``); the kernels here read that pair, so particle placement and the surface
checks run in nopython mode without the shape classes. Distances in mm, negative inside.
"""
from __future__ import annotations

import math

import numba
import numpy as np

#: Shape codes of ``shape.code()``.
SHAPE_BOX = 0
SHAPE_CYLINDER = 1
SHAPE_NOTCHED_BEAM = 2
SHAPE_DOGBONE = 3


@numba.njit(cache=True)
def _box_sdf(x, y, z, x0, y0, z0, x1, y1, z1):
    dx = max(x0 - x, x - x1)
    dy = max(y0 - y, y - y1)
    dz = max(z0 - z, z - z1)
    inside = min(max(dx, max(dy, dz)), 0.0)
    ox = max(dx, 0.0)
    oy = max(dy, 0.0)
    oz = max(dz, 0.0)
    return inside + math.sqrt(ox * ox + oy * oy + oz * oz)


@numba.njit(cache=True)
def signed_distance(code, params, x, y, z):
    """Signed distance (mm) of point (x, y, z) to the shape boundary; negative inside.

    For composite shapes (notch, dog-bone) the value inside is ``max`` of the parts' signed
    distances, a conservative bound: a sphere of radius r centred at a point with
    ``signed_distance <= -r`` lies inside the shape.
    """
    if code == SHAPE_BOX:
        return _box_sdf(x, y, z, params[0], params[1], params[2], params[3], params[4], params[5])
    if code == SHAPE_CYLINDER:
        radius = params[0]
        height = params[1]
        dr = math.sqrt(x * x + y * y) - radius
        dz = max(-z, z - height)
        inside = min(max(dr, dz), 0.0)
        odr = max(dr, 0.0)
        odz = max(dz, 0.0)
        return inside + math.sqrt(odr * odr + odz * odz)
    if code == SHAPE_NOTCHED_BEAM:
        length, thickness, depth, width, ndepth = params[0], params[1], params[2], params[3], params[4]
        r = 0.5 * width
        straight = ndepth - r
        d = _box_sdf(x, y, z, 0.0, 0.0, 0.0, length, thickness, depth)
        # the notch is a prism through y: distance in the x-z plane to the slot ∪ tip disc
        cx = 0.5 * length
        dslot = _box_sdf(x, 0.0, z, cx - r, -1.0, -1e30, cx + r, 1.0, straight)
        dtip = math.sqrt((x - cx) ** 2 + (z - straight) ** 2) - r
        return max(d, -min(dslot, dtip))
    if code == SHAPE_DOGBONE:
        width, thickness, length, radius, neck = params[0], params[1], params[2], params[3], params[4]
        d = _box_sdf(x, y, z, 0.0, 0.0, 0.0, width, thickness, length)
        # distance in the x-z plane to the capsule axes (segments x = 0 and x = width)
        z0 = 0.5 * (length - neck)
        dz = max(z0 - z, max(z - (z0 + neck), 0.0))
        dl = math.sqrt(x * x + dz * dz) - radius
        dr = math.sqrt((x - width) ** 2 + dz * dz) - radius
        return max(d, max(-dl, -dr))
    return 1e30


@numba.njit(cache=True)
def signed_distance_many(code, params, points):
    """Vectorised :func:`signed_distance` over ``points`` (n, 3) → (n,) mm."""
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        out[i] = signed_distance(code, params, points[i, 0], points[i, 1], points[i, 2])
    return out
