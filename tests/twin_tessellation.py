# SPDX-License-Identifier: MIT
"""Slow pure-NumPy twin of ``hcg_fe2.ldpm.tessellation.tessellate_kernel`` (tests only).

Owns an independent, literal transcription of docs/ldpm_geometry.md, 'Tessellation' and 'Masses and
inertias': one Python loop over
the tets and over the 12 facets, vector formulas written as in the spec (``np.cross``,
``np.linalg.det`` for cone volumes, ``np.outer`` for the second moments). It shares no code with
the kernel; the facet table is re-derived here from "the faces containing edge (a, b) are the
faces opposite the two other nodes c < d", and the facet orientation used by the signed cone
volumes from a reference tet with zero radii.
"""
from __future__ import annotations

import itertools

import numpy as np


def facet_table():
    """(12, 3) rows (a, b, face): for each edge a < b in lexicographic order, faces c then d."""
    rows = []
    for a, b in itertools.combinations(range(4), 2):
        c, d = [k for k in range(4) if k not in (a, b)]
        rows.append((a, b, c))
        rows.append((a, b, d))
    return np.array(rows, dtype=np.int64)


def reference_signs(table):
    """(12,) orientation of (T, F, E_ab) w.r.t. a → b in the tet (0, e_x, e_y, e_z) with zero radii.

    This is the orientation of facet k as part of the boundary of the cell of a (outward = towards
    b) in a positively oriented tet; the tessellation is a piecewise-linear image of it.
    """
    x = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    E, F, T = tet_points_of(x, np.zeros(4))
    return np.array([np.sign(np.dot(np.cross(F[c] - T, E[(a, b)] - T), x[b] - x[a])) for a, b, c in table])


def gap_midpoint(p, xk, rk):
    """G(p, k) = p + (x_k − p)/|x_k − p| · (|x_k − p| − r_k)/2."""
    v = xk - p
    dist = np.linalg.norm(v)
    return p + v / dist * (dist - rk) / 2.0


def tet_points_of(x, r):
    """Edge points E[(a, b)], face points F[k] and tet point T of one tet (x (4,3), r (4,))."""
    E = {}
    for a, b in itertools.combinations(range(4), 2):
        ell = np.linalg.norm(x[b] - x[a])
        e = (x[b] - x[a]) / ell
        E[(a, b)] = x[a] + e * (r[a] + 0.5 * (ell - r[a] - r[b]))
    F = {}
    for k in range(4):
        face = [j for j in range(4) if j != k]
        pts = []
        for j in face:
            other = tuple(sorted(i for i in face if i != j))
            pts.append(gap_midpoint(E[other], x[j], r[j]))
        F[k] = np.mean(pts, axis=0)
    T = np.mean([gap_midpoint(F[k], x[k], r[k]) for k in range(4)], axis=0)
    return E, F, T


def vol(o, a, b, c):
    """Signed volume of the tet (o, a, b, c) = det[a−o, b−o, c−o]/6."""
    return np.linalg.det(np.array([a - o, b - o, c - o])) / 6.0


def cone_inertia_diag(o, p1, p2, p3):
    """Diagonal of J = tr(Π) I − Π of the tet (o, p1, p2, p3) about o, with |V| (unit density)."""
    a, b, c = p1 - o, p2 - o, p3 - o
    v = abs(np.dot(a, np.cross(b, c))) / 6.0
    s = a + b + c
    pi = v / 20.0 * (np.outer(a, a) + np.outer(b, b) + np.outer(c, c) + np.outer(s, s))
    j = np.trace(pi) * np.eye(3) - pi
    return np.diag(j).copy()


def tangent_of(n):
    """normalize(n × e_k), k = first axis of the smallest |n_k|."""
    k = int(np.argmin(np.abs(n)))
    m = np.cross(n, np.eye(3)[k])
    return m / np.linalg.norm(m)


def twin_tessellate(tet_points, tet_radii) -> dict:
    """Facet geometry of all tets, same rows and meaning as the kernel outputs (dict of arrays)."""
    tet_points = np.asarray(tet_points, float)
    tet_radii = np.asarray(tet_radii, float)
    table = facet_table()
    sigma = reference_signs(table)
    nf = 12 * tet_points.shape[0]
    out = {k: np.zeros((nf, 3)) for k in ("centroid", "normal", "tangent_m", "tangent_l", "lever_a",
                                         "lever_b", "inertia_a", "inertia_b")}
    out["vertices"] = np.zeros((nf, 3, 3))
    for k in ("area", "length", "volume", "volume_signed", "cone_volume_a", "cone_volume_b", "orientation"):
        out[k] = np.zeros(nf)
    for t in range(tet_points.shape[0]):
        x, r = tet_points[t], tet_radii[t]
        E, F, T = tet_points_of(x, r)
        tet_sign = -1.0 if np.linalg.det(np.array([x[1] - x[0], x[2] - x[0], x[3] - x[0]])) < 0 else 1.0
        for k, (a, b, face) in enumerate(table):
            row = 12 * t + k
            ell = np.linalg.norm(x[b] - x[a])
            e_ab = (x[b] - x[a]) / ell
            p1, p2, p3 = T, F[face], E[(a, b)]
            # cone volumes with the facet oriented as the boundary of the cell of a (then of b)
            s = tet_sign * sigma[k]
            va = s * vol(x[a], p1, p2, p3)
            vb = -s * vol(x[b], p1, p2, p3)
            n_raw = np.cross(p2 - p1, p3 - p1)
            out["orientation"][row] = s * np.sign(np.dot(n_raw, e_ab)) if np.dot(n_raw, e_ab) != 0 else s
            a_f = 0.5 * np.linalg.norm(n_raw)
            n_f = n_raw / np.linalg.norm(n_raw)
            if np.dot(n_f, e_ab) < 0:
                n_f = -n_f
                p2, p3 = p3, p2
            xc = (p1 + p2 + p3) / 3.0
            m = tangent_of(e_ab)
            out["vertices"][row] = [p1, p2, p3]
            out["centroid"][row] = xc
            out["normal"][row] = e_ab
            out["tangent_m"][row] = m
            out["tangent_l"][row] = np.cross(e_ab, m)
            out["area"][row] = a_f * abs(np.dot(n_f, e_ab))
            out["length"][row] = ell
            out["volume"][row] = abs(va) + abs(vb)
            out["volume_signed"][row] = va + vb
            out["cone_volume_a"][row] = va
            out["cone_volume_b"][row] = vb
            out["lever_a"][row] = xc - x[a]
            out["lever_b"][row] = xc - x[b]
            out["inertia_a"][row] = cone_inertia_diag(x[a], p1, p2, p3)
            out["inertia_b"][row] = cone_inertia_diag(x[b], p1, p2, p3)
    return out
