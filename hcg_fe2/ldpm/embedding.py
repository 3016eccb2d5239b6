# SPDX-License-Identifier: MIT
"""Location of points (steel-bar nodes) in the tetrahedra of an LDPM mesh.

Owns :func:`locate_points`: for each point the containing tetrahedron and the barycentric
coordinates N_1..N_4 (Σ N = 1, all ≥ 0) that define the kinematic embedding of a bar node,
u_bar = Σ N_i u_i (docs/reinforcement.md, "Perfect bond"). Plain NumPy/SciPy on arrays; no
dolfinx, no MPI.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from hcg_fe2.errors import InputError


@dataclass
class Embedding:
    """Host tetrahedra of a set of points.

    Attributes:
        tet: (m,) id of the containing tetrahedron.
        weights: (m, 4) barycentric coordinates in the vertex order of ``tets[tet]``.
        snapped: (m,) the point was outside every tet by less than the tolerance and was moved
            onto the nearest one (weights clipped to ≥ 0 and renormalized).
    """

    tet: np.ndarray
    weights: np.ndarray
    snapped: np.ndarray


def barycentric(nodes: np.ndarray, tets: np.ndarray, tet_ids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(m, 4) barycentric coordinates of ``points[j]`` in tet ``tet_ids[j]``."""
    x = nodes[tets[tet_ids]]                        # (m, 4, 3)
    t = np.transpose(x[:, 1:] - x[:, :1], (0, 2, 1))  # columns x_k − x_0
    lam = np.linalg.solve(t, (points - x[:, 0])[:, :, None])[:, :, 0]
    return np.column_stack([1.0 - lam.sum(axis=1), lam])


def locate_points(nodes: np.ndarray, tets: np.ndarray, points: np.ndarray, *, tolerance: float = 1e-6,
                  what: str = "point") -> Embedding:
    """Find the tetrahedron containing each point.

    Args:
        nodes: (N, 3) mesh nodes, mm.
        tets: (T, 4) tetrahedra.
        points: (m, 3) points to locate, mm.
        tolerance: a point whose smallest barycentric coordinate in the best tet is ≥ −tolerance
            is accepted (snapped onto that tet if negative); farther outside is an input error.
        what: name of the points in error messages.

    Raises:
        InputError: a point lies outside the mesh (beyond ``tolerance``), naming it.
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    m = points.shape[0]
    if m == 0:
        return Embedding(np.zeros(0, dtype=np.int64), np.zeros((0, 4)), np.zeros(0, dtype=bool))
    centroids = nodes[tets].mean(axis=1)
    tree = cKDTree(centroids)
    best_tet = np.full(m, -1, dtype=np.int64)
    best_min = np.full(m, -np.inf)
    todo = np.arange(m)
    for k in (16, 64, 256, tets.shape[0]):
        k = min(k, tets.shape[0])
        _, cand = tree.query(points[todo], k=k)
        cand = np.asarray(cand).reshape(todo.size, k)
        for j in range(k):
            lam = barycentric(nodes, tets, cand[:, j], points[todo])
            lo = lam.min(axis=1)
            better = lo > best_min[todo]
            best_min[todo[better]] = lo[better]
            best_tet[todo[better]] = cand[better, j]
        todo = todo[best_min[todo] < -tolerance]
        if todo.size == 0 or k == tets.shape[0]:
            break
    if todo.size:
        j = int(todo[0])
        raise InputError(f"{what} {j} at {points[j].round(3).tolist()} mm lies outside the specimen's "
                         f"tetrahedra (by barycentric {best_min[j]:.2e}); bars must lie inside the concrete")
    w = barycentric(nodes, tets, best_tet, points)
    snapped = w.min(axis=1) < 0.0
    w = np.clip(w, 0.0, None)
    w /= w.sum(axis=1)[:, None]
    return Embedding(best_tet, w, snapped)
