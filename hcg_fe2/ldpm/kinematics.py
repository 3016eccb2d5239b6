# SPDX-License-Identifier: MIT
"""LDPM kinematics: facet strains from the nodal rigid-body motions and tet volumetric strains.

Owns docs/facet_law.md, 'Kinematics' and 'Volumetric strain', on plain arrays (no dataclass, so the
same kernels serve specimens,
periodic RVEs with unwrapped image coordinates and partitioned meshes):

* facet strains ε = (ε_N, ε_M, ε_L) from the displacement jump at the facet centroid,
  ``[[u_C]] = u_b + θ_b × r_b − u_a − θ_a × r_a``, ``ε_α = e_α · [[u_C]] / ℓ`` with
  ``e_α ∈ {n, m, l}`` and ``r_k = x_C − x_k`` (reference lever arms, small rotations);
* the tet volumetric strain ``ε_V = (V − V0) / (3 V0)`` from the current vertex positions
  (translations only);
* the macro-strain projection of a periodic RVE (docs/homogenization.md, 'Projection of the macro
strain'): rows
  ``P^α_sym`` in Mandel order (11, 22, 33, 23, 13, 12), so that ``P^α · E = e_α · E · n``.

Does not own the facet geometry (``hcg_fe2.ldpm.tessellation``), the constitutive law or the
force assembly (``hcg_fe2.ldpm.forces``).

Matrix form used throughout (docs/facet_law.md, 'Kinematics'): ``ε = B_b q_b − B_a q_a`` with
``q_k = (u_k, θ_k)`` and row α of ``ℓ B_k`` equal to ``(e_α, r_k × e_α)`` (because
``e_α · (θ × r) = θ · (r × e_α)``).
"""
from __future__ import annotations

import numba
import numpy as np

from hcg_fe2.ldpm.mandel import MANDEL_PAIRS, SQRT2


@numba.njit(cache=True)
def facet_strains(u, theta, node_a, node_b, normal, tangent_m, tangent_l, lever_a, lever_b,
                  length, out):
    """Facet strains (ε_N, ε_M, ε_L) from nodal translations and rotations (docs/facet_law.md, 'Kinematics').

    Args:
        u: (N, 3) nodal translations, mm.
        theta: (N, 3) nodal rotation vectors, rad (small rotations).
        node_a, node_b: (F,) int node ids of the two sides of each facet.
        normal, tangent_m, tangent_l: (F, 3) orthonormal facet frame n (unit a → b), m, l.
        lever_a, lever_b: (F, 3) r_a = x_C − x_a, r_b = x_C − x_b (reference), mm.
        length: (F,) ℓ = |x_b − x_a|, mm.
        out: (F, 3) float64, overwritten with the dimensionless strains (ε_N, ε_M, ε_L).

    Returns:
        ``out``.
    """
    nf = node_a.shape[0]
    for f in range(nf):
        a = node_a[f]
        b = node_b[f]
        # jump [[u_C]] = u_b + θ_b × r_b − u_a − θ_a × r_a
        rax = lever_a[f, 0]
        ray = lever_a[f, 1]
        raz = lever_a[f, 2]
        rbx = lever_b[f, 0]
        rby = lever_b[f, 1]
        rbz = lever_b[f, 2]
        tax = theta[a, 0]
        tay = theta[a, 1]
        taz = theta[a, 2]
        tbx = theta[b, 0]
        tby = theta[b, 1]
        tbz = theta[b, 2]
        jx = (u[b, 0] + (tby * rbz - tbz * rby)) - (u[a, 0] + (tay * raz - taz * ray))
        jy = (u[b, 1] + (tbz * rbx - tbx * rbz)) - (u[a, 1] + (taz * rax - tax * raz))
        jz = (u[b, 2] + (tbx * rby - tby * rbx)) - (u[a, 2] + (tax * ray - tay * rax))
        inv = 1.0 / length[f]
        out[f, 0] = (normal[f, 0] * jx + normal[f, 1] * jy + normal[f, 2] * jz) * inv
        out[f, 1] = (tangent_m[f, 0] * jx + tangent_m[f, 1] * jy + tangent_m[f, 2] * jz) * inv
        out[f, 2] = (tangent_l[f, 0] * jx + tangent_l[f, 1] * jy + tangent_l[f, 2] * jz) * inv
    return out


@numba.njit(cache=True)
def _triple(x, y, z):
    """x · (y × z) of three 3-vectors (rows of small arrays)."""
    return (x[0] * (y[1] * z[2] - y[2] * z[1]) - x[1] * (y[0] * z[2] - y[2] * z[0])
            + x[2] * (y[0] * z[1] - y[1] * z[0]))


@numba.njit(cache=True)
def _volume_change(p, grad, upts, e, d):
    """(6 V0_signed, 6 (V − V0)) of the tet p (4, 3) moved by grad p[k] + upts[k].

    The change is the multilinear expansion of det(e + d) − det(e) over the reference edges
    e_k = p_k − p_0 and their increments d_k = grad e_k + upts_k − upts_0, so it is accurate
    relative to itself (no cancellation of V − V0 for small strains); if the tet inverts, the
    unsigned difference |det(e + d)| − |det(e)| is returned. ``e``, ``d``: (3, 3) scratch.
    """
    for k in range(3):
        for i in range(3):
            e[k, i] = p[k + 1, i] - p[0, i]
    for k in range(3):
        for i in range(3):
            d[k, i] = (grad[i, 0] * e[k, 0] + grad[i, 1] * e[k, 1] + grad[i, 2] * e[k, 2]
                       + (upts[k + 1, i] - upts[0, i]))
    a, b, c = e[0], e[1], e[2]
    da, db, dc = d[0], d[1], d[2]
    det0 = _triple(a, b, c)
    delta = ((_triple(da, b, c) + _triple(a, db, c) + _triple(a, b, dc))
             + (_triple(da, db, c) + _triple(da, b, dc) + _triple(a, db, dc))
             + _triple(da, db, dc))
    det1 = det0 + delta
    if det1 * det0 > 0.0:
        change = delta if det0 > 0.0 else -delta
    else:
        change = abs(det1) - abs(det0)
    return det0, change


@numba.njit(cache=True)
def tet_volumes_from_points(tet_points, out):
    """Unsigned volumes V = |det[x1 − x0, x2 − x0, x3 − x0]| / 6 of the tets.

    Args:
        tet_points: (T, 4, 3) vertex coordinates, mm (unwrapped images for a periodic RVE).
        out: (T,) float64, overwritten with the volumes, mm³.

    Returns:
        ``out``.
    """
    grad = np.zeros((3, 3))
    zero = np.zeros((4, 3))
    e = np.empty((3, 3))
    d = np.empty((3, 3))
    for t in range(tet_points.shape[0]):
        det0, _ = _volume_change(tet_points[t], grad, zero, e, d)
        out[t] = abs(det0) / 6.0
    return out


@numba.njit(cache=True)
def tet_volumetric_strain_affine(tet_points, u, tets, volume0, grad, out):
    """ε_V = (V − V0)/(3 V0) with vertex positions X + grad·X + u (docs/facet_law.md, 'Volumetric
    strain'; periodic RVE).

    V − V0 is evaluated as a multilinear expansion in the vertex displacements (accurate for
    tiny strains, exactly 0 for u = 0 and grad = 0). For a periodic RVE the total vertex
    displacement is ``H X_P + w_P`` at the unwrapped image position ``X_P``
    (docs/homogenization.md, 'Projection of the macro strain'): pass ``grad = H`` and the fluctuations ``w``.

    Args:
        tet_points: (T, 4, 3) reference vertex coordinates X, mm.
        u: (N, 3) nodal translations (fluctuations for an RVE), mm.
        tets: (T, 4) int node ids of the vertices (index ``u``).
        volume0: (T,) reference volumes V0 > 0, mm³ (:func:`tet_volumes_from_points`).
        grad: (3, 3) macroscopic displacement gradient H (``H_ij = ∂u_i/∂x_j``), zero for none.
        out: (T,) float64, overwritten with ε_V (dimensionless).

    Returns:
        ``out``.
    """
    upts = np.empty((4, 3))
    e = np.empty((3, 3))
    d = np.empty((3, 3))
    for t in range(tets.shape[0]):
        for k in range(4):
            n = tets[t, k]
            upts[k, 0] = u[n, 0]
            upts[k, 1] = u[n, 1]
            upts[k, 2] = u[n, 2]
        _, change = _volume_change(tet_points[t], grad, upts, e, d)
        out[t] = change / (18.0 * volume0[t])
    return out


@numba.njit(cache=True)
def tet_volumetric_strain(tet_points, u, tets, volume0, out):
    """ε_V = (V − V0)/(3 V0) of every tet from the current vertex positions X + u
    (docs/facet_law.md, 'Volumetric strain').

    Rotations do not move the vertices. All 12 facets of a tet share its ε_V.

    Args:
        tet_points: (T, 4, 3) reference vertex coordinates X, mm (``nodes[tets]`` for a specimen).
        u: (N, 3) nodal translations, mm.
        tets: (T, 4) int node ids of the vertices.
        volume0: (T,) reference volumes V0 > 0, mm³.
        out: (T,) float64, overwritten with ε_V (dimensionless).

    Returns:
        ``out``.
    """
    return tet_volumetric_strain_affine(tet_points, u, tets, volume0, np.zeros((3, 3)), out)


def facet_macro_strain_projection(normal, tangent_m, tangent_l) -> np.ndarray:
    """Rows P^α_sym of the macro-strain contribution ε_α += P^α · E (docs/homogenization.md,
    'Projection of the macro strain').

    With E in Mandel order ``[E11, E22, E33, √2 E23, √2 E13, √2 E12]`` the row of direction
    e_α (n, m or l) and facet normal n is
    ``[e1 n1, e2 n2, e3 n3, (e2 n3 + e3 n2)/√2, (e1 n3 + e3 n1)/√2, (e1 n2 + e2 n1)/√2]``,
    so that ``P^α · E = e_α · E n`` (the symmetric part of H; the skew part is immaterial with
    θ⁰ = ω_H). ``facet_strains`` of the fluctuations plus ``P E`` is the total facet strain.

    Args:
        normal, tangent_m, tangent_l: (F, 3) facet frames.

    Returns:
        (F, 3, 6) float64 projection, rows α = N, M, L.
    """
    n = np.ascontiguousarray(normal, dtype=np.float64)
    frames = (n, np.asarray(tangent_m, dtype=np.float64), np.asarray(tangent_l, dtype=np.float64))
    p = np.empty((n.shape[0], 3, 6))
    for alpha, e in enumerate(frames):
        for c, (i, j) in enumerate(MANDEL_PAIRS):
            if i == j:
                p[:, alpha, c] = e[:, i] * n[:, i]
            else:
                p[:, alpha, c] = (e[:, i] * n[:, j] + e[:, j] * n[:, i]) / SQRT2
    return p


@numba.njit(cache=True)
def add_macro_strain(projection, macro_strain, out):
    """Add the macro-strain part ``P_f E`` to facet strains in place.

    Args:
        projection: (F, 3, 6) from :func:`facet_macro_strain_projection`.
        macro_strain: (6,) macro strain E, Mandel order (11, 22, 33, 23, 13, 12).
        out: (F, 3) facet strains, incremented in place.

    Returns:
        ``out``.
    """
    for f in range(projection.shape[0]):
        for a in range(3):
            s = 0.0
            for c in range(6):
                s += projection[f, a, c] * macro_strain[c]
            out[f, a] += s
    return out

