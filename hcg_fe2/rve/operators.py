# SPDX-License-Identifier: MIT
"""Periodic-RVE operators: DOF map, per-facet G/P operators, ε_V kinematics and sparse assembly.

Owns the linear algebra of the periodic LDPM RVE problem (homogenization_fe2.md §1.2–1.7) on
one geometry realization, shared by every RVE (Gauss point) that uses it:

* the periodic DOF map: 6 fluctuation DOFs (w, φ) per master particle, DOF ``6 i + k`` with
  k in (ux, uy, uz, θx, θy, θz); the 3 translations of one particle (``fixed_node``) are fixed
  (rigid translation; a uniform φ is not a zero-energy mode, homogenization_fe2.md §1.3);
* facet strains ``ε = G q + P E`` with ``G = [−B_a, B_b]`` (lever arms on the unwrapped
  image coordinates) and ``P`` the Mandel projection of ``hcg_fe2.ldpm.kinematics``;
* the tet volumetric strain ``ε_V = (V − V0)/(3 V0)`` from the *total* vertex displacements
  ``H X + w`` (H = the symmetric tensor of E at the unwrapped vertex positions X), its
  derivatives ``∂ε_V/∂x_k = (∂V/∂x_k)/(3 V0)`` (current configuration) and ``∂ε_V/∂E``;
* the residual ``r = Σ A ℓ Gᵀ t``, the consistent tangent
  ``K_ff = Σ A ℓ Gᵀ (D G + v ⊗ ∂ε_V/∂q)`` (v = ∂σ/∂ε_V, non-symmetric once the compressive
  boundary or friction is active), the macro blocks ``K_fM = Σ A ℓ Gᵀ (D P + v ⊗ ∂ε_V/∂E)``,
  ``K_Mf = Σ A ℓ Pᵀ (D G + v ⊗ ∂ε_V/∂q)``, ``K_MM = Σ A ℓ Pᵀ (D P + v ⊗ ∂ε_V/∂E)`` and the
  full (non-symmetric) homogenized stress ``σ_ij = (1/V) Σ A ℓ t_i n_j``;
* the sparse pattern (node-pair 6 × 6 blocks of the periodic tet graph, stored as CSC with
  sorted indices; the pattern is symmetric) and a per-tet map of block offsets, so the
  kernel scatters tet-local 24 × 24 matrices straight into the CSC data array;
* sparse LU factorizations (:class:`SparseLU`; SuperLU through scipy, LU not Cholesky since
  K_ff loses symmetry and definiteness once facets soften) and the elastic factorization,
  cached per (E0, α) so all RVEs of one geometry share it (:meth:`RVEOperators.elastic`).

Fixed DOFs are kept in the system as identity rows/columns (zero residual), so all vectors
have length ``6 N``. Does not own the facet law (``hcg_fe2.ldpm.facet_law``), the Newton
solver (``hcg_fe2.rve.solver``) or the geometry (``hcg_fe2.geometry.periodic``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.kinematics import MANDEL_PAIRS, facet_macro_strain_projection

#: Local (a, b) vertex pair of facet k of a tetrahedron (same table as the tessellation).
FACET_LOCAL_PAIRS = np.array([[0, 1], [0, 1], [0, 2], [0, 2], [0, 3], [0, 3],
                              [1, 2], [1, 2], [1, 3], [1, 3], [2, 3], [2, 3]], dtype=np.int64)

_SQRT2 = math.sqrt(2.0)


def mandel_to_tensor(e) -> np.ndarray:
    """(3, 3) symmetric tensor of a Mandel vector ``[e11, e22, e33, √2 e23, √2 e13, √2 e12]``."""
    v = np.asarray(e, dtype=np.float64)
    s = 1.0 / _SQRT2
    return np.array([[v[0], s * v[5], s * v[4]], [s * v[5], v[1], s * v[3]], [s * v[4], s * v[3], v[2]]])


def mandel_basis() -> np.ndarray:
    """(6, 3, 3) tensors dH/dE_c of the Mandel components (so that H = Σ_c E_c basis[c])."""
    b = np.zeros((6, 3, 3))
    for c, (i, j) in enumerate(MANDEL_PAIRS):
        if i == j:
            b[c, i, i] = 1.0
        else:
            b[c, i, j] = b[c, j, i] = 1.0 / _SQRT2
    return b


# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def fluctuation_facet_strains(q, node_a, node_b, normal, tangent_m, tangent_l, lever_a, lever_b,
                              length, projection, macro_strain, out):
    """Total facet strains ``ε = G q + P E`` (N, M, L) of the periodic RVE.

    Args:
        q: (6 N,) fluctuation DOFs, DOF ``6 i + k`` = (ux, uy, uz, θx, θy, θz) of master i
            (mm, rad).
        node_a, node_b: (F,) master ids.
        normal, tangent_m, tangent_l: (F, 3) facet frames.
        lever_a, lever_b: (F, 3) unwrapped lever arms x_C − X_a, x_C − X_b, mm.
        length: (F,) ℓ, mm.
        projection: (F, 3, 6) P (Mandel).
        macro_strain: (6,) E (Mandel).
        out: (F, 3) float64, overwritten.

    Returns:
        ``out``.
    """
    for f in range(node_a.shape[0]):
        a = 6 * node_a[f]
        b = 6 * node_b[f]
        rax = lever_a[f, 0]
        ray = lever_a[f, 1]
        raz = lever_a[f, 2]
        rbx = lever_b[f, 0]
        rby = lever_b[f, 1]
        rbz = lever_b[f, 2]
        tax = q[a + 3]
        tay = q[a + 4]
        taz = q[a + 5]
        tbx = q[b + 3]
        tby = q[b + 4]
        tbz = q[b + 5]
        jx = (q[b] + (tby * rbz - tbz * rby)) - (q[a] + (tay * raz - taz * ray))
        jy = (q[b + 1] + (tbz * rbx - tbx * rbz)) - (q[a + 1] + (taz * rax - tax * raz))
        jz = (q[b + 2] + (tbx * rby - tby * rbx)) - (q[a + 2] + (tax * ray - tay * rax))
        inv = 1.0 / length[f]
        en = (normal[f, 0] * jx + normal[f, 1] * jy + normal[f, 2] * jz) * inv
        em = (tangent_m[f, 0] * jx + tangent_m[f, 1] * jy + tangent_m[f, 2] * jz) * inv
        el = (tangent_l[f, 0] * jx + tangent_l[f, 1] * jy + tangent_l[f, 2] * jz) * inv
        for c in range(6):
            en += projection[f, 0, c] * macro_strain[c]
            em += projection[f, 1, c] * macro_strain[c]
            el += projection[f, 2, c] * macro_strain[c]
        out[f, 0] = en
        out[f, 1] = em
        out[f, 2] = el
    return out


@numba.njit(cache=True)
def _triple(a0, a1, a2, b0, b1, b2, c0, c1, c2):
    return a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)


@numba.njit(cache=True)
def tet_volumetric_kinematics(tet_points, q, tets, volume0, grad, basis, eps_v, deps_dx, deps_de,
                              want_derivatives=True):
    """ε_V of every tet from the total vertex displacements, and its derivatives.

    Vertex k of tet t moves by ``grad · (X_k − X_0) + w_k`` relative to vertex 0 (a uniform
    translation changes no volume, so only differences of X enter: results do not depend on
    the origin of the RVE). ``V − V0`` is expanded multilinearly in the edge increments
    (accurate for tiny strains); ``ε_V = (V − V0)/(3 V0)``. Derivatives (current
    configuration): ``deps_dx[t, k] = ∂ε_V/∂x_k = (∂V/∂x_k)/(3 V0)`` and
    ``deps_de[t, c] = Σ_k ∂ε_V/∂x_k · (basis[c] X_k)``.

    Args:
        tet_points: (T, 4, 3) unwrapped reference vertex positions X, mm.
        q: (6 N,) fluctuation DOFs (translations used).
        tets: (T, 4) master ids.
        volume0: (T,) reference volumes V0 > 0 (positively oriented tets), mm³.
        grad: (3, 3) macro displacement gradient H (symmetric tensor of E).
        basis: (6, 3, 3) dH/dE_c (:func:`mandel_basis`).
        eps_v: (T,) out, ε_V.
        deps_dx: (T, 4, 3) out, 1/mm.
        deps_de: (T, 6) out.
        want_derivatives: if False only ``eps_v`` is written.
    """
    e = np.empty((3, 3))
    d = np.empty((3, 3))
    for t in range(tets.shape[0]):
        # reference edges e_k = X_k − X_0 and their displacement increments d_k
        n0 = 6 * tets[t, 0]
        for k in range(3):
            for i in range(3):
                e[k, i] = tet_points[t, k + 1, i] - tet_points[t, 0, i]
        for k in range(3):
            nk = 6 * tets[t, k + 1]
            for i in range(3):
                d[k, i] = (grad[i, 0] * e[k, 0] + grad[i, 1] * e[k, 1] + grad[i, 2] * e[k, 2]
                           + (q[nk + i] - q[n0 + i]))
        a0, a1, a2 = e[0, 0], e[0, 1], e[0, 2]
        b0, b1, b2 = e[1, 0], e[1, 1], e[1, 2]
        c0, c1, c2 = e[2, 0], e[2, 1], e[2, 2]
        da0, da1, da2 = d[0, 0], d[0, 1], d[0, 2]
        db0, db1, db2 = d[1, 0], d[1, 1], d[1, 2]
        dc0, dc1, dc2 = d[2, 0], d[2, 1], d[2, 2]
        delta = ((_triple(da0, da1, da2, b0, b1, b2, c0, c1, c2)
                  + _triple(a0, a1, a2, db0, db1, db2, c0, c1, c2)
                  + _triple(a0, a1, a2, b0, b1, b2, dc0, dc1, dc2))
                 + (_triple(da0, da1, da2, db0, db1, db2, c0, c1, c2)
                    + _triple(da0, da1, da2, b0, b1, b2, dc0, dc1, dc2)
                    + _triple(a0, a1, a2, db0, db1, db2, dc0, dc1, dc2))
                 + _triple(da0, da1, da2, db0, db1, db2, dc0, dc1, dc2))
        s = 1.0 / (18.0 * volume0[t])          # ε_V = Δdet / (6 · 3 V0)
        eps_v[t] = delta * s
        if not want_derivatives:
            continue
        # current edges x_k − x_0 = e + d; ∂det/∂x_1 = x2' × x3', etc.
        p0, p1, p2 = a0 + da0, a1 + da1, a2 + da2
        r0, r1, r2 = b0 + db0, b1 + db1, b2 + db2
        u0, u1, u2 = c0 + dc0, c1 + dc1, c2 + dc2
        g1x = (r1 * u2 - r2 * u1) * s
        g1y = (r2 * u0 - r0 * u2) * s
        g1z = (r0 * u1 - r1 * u0) * s
        g2x = (u1 * p2 - u2 * p1) * s
        g2y = (u2 * p0 - u0 * p2) * s
        g2z = (u0 * p1 - u1 * p0) * s
        g3x = (p1 * r2 - p2 * r1) * s
        g3y = (p2 * r0 - p0 * r2) * s
        g3z = (p0 * r1 - p1 * r0) * s
        deps_dx[t, 1, 0] = g1x
        deps_dx[t, 1, 1] = g1y
        deps_dx[t, 1, 2] = g1z
        deps_dx[t, 2, 0] = g2x
        deps_dx[t, 2, 1] = g2y
        deps_dx[t, 2, 2] = g2z
        deps_dx[t, 3, 0] = g3x
        deps_dx[t, 3, 1] = g3y
        deps_dx[t, 3, 2] = g3z
        deps_dx[t, 0, 0] = -(g1x + g2x + g3x)
        deps_dx[t, 0, 1] = -(g1y + g2y + g3y)
        deps_dx[t, 0, 2] = -(g1z + g2z + g3z)
        # ∂ε_V/∂E_c = Σ_{k≥1} g_k · (basis[c] e_k)  (vertex 0 as origin: Σ_k g_k = 0)
        for c in range(6):
            acc = 0.0
            for k in range(3):
                for i in range(3):
                    hx = basis[c, i, 0] * e[k, 0] + basis[c, i, 1] * e[k, 1] + basis[c, i, 2] * e[k, 2]
                    acc += deps_dx[t, k + 1, i] * hx
            deps_de[t, c] = acc


@numba.njit(cache=True)
def assemble_rve(want_k, want_macro, stress, tangent, dstress_dvol, tets, facet_local, node_a,
                 node_b, normal, tangent_m, tangent_l, lever_a, lever_b, length, weight,
                 projection, deps_dx, deps_de, block_offset, indptr, is_fixed, diag_pos,
                 residual, k_data, k_fm, k_mf, k_mm, sigma_full, force_scale):
    """Residual, consistent tangent (CSC data), macro blocks and homogenized stress of the RVE.

    Facets are processed tet by tet (facet row 12 t + j belongs to tet t): each tet's
    contributions are summed into a local 24 × 24 matrix (4 vertices × 6 DOFs) and scattered
    once. Fixed DOFs get identity rows/columns and zero residual.

    Args:
        want_k: assemble ``k_data`` (K_ff).
        want_macro: assemble ``k_fm``, ``k_mf``, ``k_mm``.
        stress: (F, 3) facet tractions (σ_N, σ_M, σ_L), MPa.
        tangent: (F, 3, 3) D = ∂σ/∂ε, MPa (read if want_k or want_macro).
        dstress_dvol: (F, 3) v = ∂σ/∂ε_V, MPa.
        tets: (T, 4) master ids.
        facet_local: (F, 2) local vertex (0..3) of node a and node b in the facet's tet.
        node_a, node_b, normal, tangent_m, tangent_l, lever_a, lever_b, length: facet arrays.
        weight: (F,) A ℓ, mm³.
        projection: (F, 3, 6) P.
        deps_dx: (T, 4, 3) ∂ε_V/∂x_k; deps_de: (T, 6) ∂ε_V/∂E.
        block_offset: (T, 4, 4) int64 position of node block (tets[t, j]) within the CSC block
            column of node tets[t, i]... see :class:`RVEOperators` (offset of row-node j in
            column-node i).
        indptr: (6 N + 1,) CSC column pointers.
        is_fixed: (6 N,) bool.
        diag_pos: (6 N,) int64 position of the diagonal entry in the CSC data.
        residual: (6 N,) out, r = Σ A ℓ Gᵀ t, N (N·mm for rotations).
        k_data: (nnz,) out, CSC data of K_ff (if want_k).
        k_fm: (6 N, 6) out; k_mf: (6, 6 N) out; k_mm: (6, 6) out (if want_macro).
        sigma_full: (3, 3) out, Σ A ℓ t ⊗ n (divide by V for σ), N·mm.
        force_scale: (6 N,) out, Σ A ℓ |G|ᵀ |t| (the magnitude of the balanced forces).
    """
    nt = tets.shape[0]
    residual[:] = 0.0
    force_scale[:] = 0.0
    sigma_full[:, :] = 0.0
    if want_k:
        k_data[:] = 0.0
    if want_macro:
        k_fm[:, :] = 0.0
        k_mf[:, :] = 0.0
        k_mm[:, :] = 0.0
    ke = np.empty((24, 24))
    g = np.empty((2, 3, 6))          # g[s, α, c] = row α of ℓ B_s / ℓ, times sign of side s
    dg = np.empty((2, 3, 6))         # D g
    dp = np.empty((3, 6))            # D P + v ⊗ ∂ε_V/∂E
    for t in range(nt):
        if want_k:
            ke[:, :] = 0.0
        for j in range(12):
            f = 12 * t + j
            w = weight[f]
            ell = length[f]
            inv = 1.0 / ell
            s0 = stress[f, 0]
            s1 = stress[f, 1]
            s2 = stress[f, 2]
            # frame rows
            for s in range(2):
                sgn = -1.0 if s == 0 else 1.0
                if s == 0:
                    rx = lever_a[f, 0]
                    ry = lever_a[f, 1]
                    rz = lever_a[f, 2]
                else:
                    rx = lever_b[f, 0]
                    ry = lever_b[f, 1]
                    rz = lever_b[f, 2]
                for al in range(3):
                    if al == 0:
                        ex = normal[f, 0]
                        ey = normal[f, 1]
                        ez = normal[f, 2]
                    elif al == 1:
                        ex = tangent_m[f, 0]
                        ey = tangent_m[f, 1]
                        ez = tangent_m[f, 2]
                    else:
                        ex = tangent_l[f, 0]
                        ey = tangent_l[f, 1]
                        ez = tangent_l[f, 2]
                    c = sgn * inv
                    g[s, al, 0] = c * ex
                    g[s, al, 1] = c * ey
                    g[s, al, 2] = c * ez
                    g[s, al, 3] = c * (ry * ez - rz * ey)
                    g[s, al, 4] = c * (rz * ex - rx * ez)
                    g[s, al, 5] = c * (rx * ey - ry * ex)
            # residual and force magnitude
            for s in range(2):
                node = node_a[f] if s == 0 else node_b[f]
                for c in range(6):
                    v0 = g[s, 0, c] * s0
                    v1 = g[s, 1, c] * s1
                    v2 = g[s, 2, c] * s2
                    residual[6 * node + c] += w * (v0 + v1 + v2)
                    force_scale[6 * node + c] += w * (abs(v0) + abs(v1) + abs(v2))
            # stress Σ A ℓ t ⊗ n
            for i in range(3):
                ti = s0 * normal[f, i] + s1 * tangent_m[f, i] + s2 * tangent_l[f, i]
                for k in range(3):
                    sigma_full[i, k] += w * ti * normal[f, k]
            if not (want_k or want_macro):
                continue
            v_0 = dstress_dvol[f, 0]
            v_1 = dstress_dvol[f, 1]
            v_2 = dstress_dvol[f, 2]
            has_v = v_0 != 0.0 or v_1 != 0.0 or v_2 != 0.0
            for s in range(2):
                for al in range(3):
                    for c in range(6):
                        dg[s, al, c] = (tangent[f, al, 0] * g[s, 0, c] + tangent[f, al, 1] * g[s, 1, c]
                                        + tangent[f, al, 2] * g[s, 2, c])
            la = facet_local[f, 0]
            lb = facet_local[f, 1]
            if want_k:
                for s in range(2):
                    ls = la if s == 0 else lb
                    for s2_ in range(2):
                        ls2 = la if s2_ == 0 else lb
                        for r in range(6):
                            for c in range(6):
                                ke[6 * ls + r, 6 * ls2 + c] += w * (
                                    g[s, 0, r] * dg[s2_, 0, c] + g[s, 1, r] * dg[s2_, 1, c]
                                    + g[s, 2, r] * dg[s2_, 2, c])
                    if has_v:
                        for r in range(6):
                            gv = w * (g[s, 0, r] * v_0 + g[s, 1, r] * v_1 + g[s, 2, r] * v_2)
                            for k in range(4):
                                for i in range(3):
                                    ke[6 * ls + r, 6 * k + i] += gv * deps_dx[t, k, i]
            if want_macro:
                for al in range(3):
                    vv = v_0 if al == 0 else (v_1 if al == 1 else v_2)
                    for c in range(6):
                        dp[al, c] = (tangent[f, al, 0] * projection[f, 0, c]
                                     + tangent[f, al, 1] * projection[f, 1, c]
                                     + tangent[f, al, 2] * projection[f, 2, c]
                                     + vv * deps_de[t, c])
                for s in range(2):
                    node = node_a[f] if s == 0 else node_b[f]
                    for r in range(6):
                        for c in range(6):
                            k_fm[6 * node + r, c] += w * (g[s, 0, r] * dp[0, c] + g[s, 1, r] * dp[1, c]
                                                         + g[s, 2, r] * dp[2, c])
                    for i in range(6):
                        for c in range(6):
                            k_mf[i, 6 * node + c] += w * (projection[f, 0, i] * dg[s, 0, c]
                                                         + projection[f, 1, i] * dg[s, 1, c]
                                                         + projection[f, 2, i] * dg[s, 2, c])
                if has_v:
                    for i in range(6):
                        pv = w * (projection[f, 0, i] * v_0 + projection[f, 1, i] * v_1
                                  + projection[f, 2, i] * v_2)
                        for k in range(4):
                            node = tets[t, k]
                            for c in range(3):
                                k_mf[i, 6 * node + c] += pv * deps_dx[t, k, c]
                for i in range(6):
                    for c in range(6):
                        k_mm[i, c] += w * (projection[f, 0, i] * dp[0, c] + projection[f, 1, i] * dp[1, c]
                                           + projection[f, 2, i] * dp[2, c])
        if want_k:
            # scatter K[6 n_i + r, 6 n_k + c] to the CSC entry (row 6 n_i + r, column 6 n_k + c)
            for i in range(4):
                ni = tets[t, i]
                for k in range(4):
                    nk = tets[t, k]
                    boff = block_offset[t, k, i]       # row block ni within column block nk
                    for c in range(6):
                        col = 6 * nk + c
                        if is_fixed[col]:
                            continue
                        base = indptr[col] + 6 * boff
                        for r in range(6):
                            if is_fixed[6 * ni + r]:
                                continue
                            k_data[base + r] += ke[6 * i + r, 6 * k + c]
    for d in range(is_fixed.shape[0]):
        if is_fixed[d]:
            residual[d] = 0.0
            force_scale[d] = 0.0
            if want_k:
                k_data[diag_pos[d]] = 1.0
            if want_macro:
                for c in range(6):
                    k_fm[d, c] = 0.0
                    k_mf[c, d] = 0.0


# ----------------------------------------------------------------------------------------------
# factorization
# ----------------------------------------------------------------------------------------------

class SparseLU:
    """Sparse LU factorization (SuperLU via scipy) of a CSC matrix, reusable for many solves.

    LU with threshold pivoting and a symmetric-mode ordering (``MMD_AT_PLUS_A``) suited to the
    structurally symmetric RVE matrix; works for the non-symmetric/indefinite tangents of
    softening states.

    Args:
        matrix: ``scipy.sparse`` square matrix (converted to CSC).
    """

    def __init__(self, matrix):
        a = matrix.tocsc() if not sp.isspmatrix_csc(matrix) else matrix
        self.shape = a.shape
        self._lu = spla.splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                             options={"SymmetricMode": True})
        self.nnz_factors = int(self._lu.L.nnz + self._lu.U.nnz)

    def solve(self, rhs) -> np.ndarray:
        """Solve ``A x = rhs`` for (n,) or (n, k) right-hand sides."""
        return self._lu.solve(np.asarray(rhs, dtype=np.float64))


@dataclass
class ElasticOperators:
    """Elastic quantities of one geometry and one (E0, α), shared by every RVE that uses them.

    Attributes:
        factorization: LU (``solve(rhs)``) of the elastic K_ff (fixed DOFs as identity rows).
        modes: (6 N, 6) elastic fluctuation modes ``dq/dE = −K_ff⁻¹ K_fM`` (per unit Mandel
            strain), mm (rad).
        tangent: (6, 6) elastic homogenized tangent C_el (Mandel), MPa.
        k_data: (nnz,) CSC data of the elastic K_ff.
        k_mf: (6, 6 N) elastic K_Mf (= K_fMᵀ).
    """

    factorization: object
    modes: np.ndarray
    tangent: np.ndarray
    k_data: np.ndarray
    k_mf: np.ndarray


# ----------------------------------------------------------------------------------------------
# operators
# ----------------------------------------------------------------------------------------------

class RVEOperators:
    """All geometry-dependent data of a periodic RVE, shared by every RVE state built on it.

    Build once per geometry realization (``PeriodicRVE``); it holds no mechanical state. The
    elastic factorization is computed on demand and cached per (E0, α) (:meth:`elastic`).

    Args:
        rve: ``hcg_fe2.geometry.periodic.PeriodicRVE``.
        fixed_node: master particle whose 3 translations are fixed (default 0).

    Attributes (arrays C-contiguous):
        n_nodes, n_dofs (= 6 N), n_facets, n_tets, volume (L³, mm³), box_length (mm).
        tets (T, 4), tet_points (T, 4, 3) unwrapped, tet_volume0 (T,).
        node_a, node_b, facet_tet, facet_local (F, 2), normal, tangent_m, tangent_l, lever_a,
        lever_b, length, area, weight (= A ℓ), projection (F, 3, 6).
        indptr, indices: CSC pattern of K_ff (6 × 6 node blocks, sorted, symmetric).
        block_offset: (T, 4, 4) offset of the block of node tets[t, j] within block column
            tets[t, i] (``block_offset[t, i, j]``).
        is_fixed (6 N,) bool, fixed_dofs (3,), diag_pos (6 N,).
    """

    def __init__(self, rve, fixed_node: int = 0):
        f = rve.facets
        n = int(rve.n_particles)
        if not 0 <= int(fixed_node) < n:
            raise InputError(f"fixed_node = {fixed_node!r} must lie in [0, {n - 1}]")
        self.rve = rve
        self.n_nodes = n
        self.n_dofs = 6 * n
        self.box_length = float(rve.box_length)
        self.volume = float(rve.volume)
        self.fixed_node = int(fixed_node)
        c = np.ascontiguousarray
        self.tets = c(rve.tets, dtype=np.int64)
        self.tet_points = c(rve.tet_points(), dtype=np.float64)
        self.n_tets = int(self.tets.shape[0])
        self.n_facets = int(f.area.shape[0])
        if self.n_facets != 12 * self.n_tets:
            raise InputError(f"the RVE must have 12 facets per tet, got {self.n_facets} for {self.n_tets} tets")
        self.facet_tet = c(f.tet, dtype=np.int64)
        if not np.array_equal(self.facet_tet, np.repeat(np.arange(self.n_tets), 12)):
            raise InputError("facet rows must be ordered 12 t + k (tet t, local facet k)")
        self.node_a = c(f.node_a, dtype=np.int64)
        self.node_b = c(f.node_b, dtype=np.int64)
        self.facet_local = c(np.tile(FACET_LOCAL_PAIRS, (self.n_tets, 1)))
        if not (np.array_equal(self.tets[self.facet_tet, self.facet_local[:, 0]], self.node_a)
                and np.array_equal(self.tets[self.facet_tet, self.facet_local[:, 1]], self.node_b)):
            raise InputError("facet node ids do not match the tet vertices (FACET_PAIRS order)")
        self.normal = c(f.normal, dtype=np.float64)
        self.tangent_m = c(f.tangent_m, dtype=np.float64)
        self.tangent_l = c(f.tangent_l, dtype=np.float64)
        self.lever_a = c(f.lever_a, dtype=np.float64)
        self.lever_b = c(f.lever_b, dtype=np.float64)
        self.length = c(f.length, dtype=np.float64)
        self.area = c(f.area, dtype=np.float64)
        self.weight = c(self.area * self.length)
        self.projection = c(facet_macro_strain_projection(self.normal, self.tangent_m, self.tangent_l))
        p = self.tet_points
        e = p[:, 1:] - p[:, :1]
        self.tet_volume0 = c(np.einsum("ti,ti->t", e[:, 0], np.cross(e[:, 1], e[:, 2])) / 6.0)
        if not np.all(self.tet_volume0 > 0.0):
            raise InputError("RVE tets must be positively oriented with volume > 0")
        self.basis = mandel_basis()
        self._build_pattern()
        self.is_fixed = np.zeros(self.n_dofs, dtype=np.bool_)
        self.fixed_dofs = 6 * self.fixed_node + np.arange(3)
        self.is_fixed[self.fixed_dofs] = True
        self._elastic: dict = {}

    # ------------------------------------------------------------------ pattern
    def _build_pattern(self) -> None:
        n, t = self.n_nodes, self.tets
        rows = np.repeat(t, 4, axis=1).ravel()             # pairs (t[i], t[j]) for all i, j
        cols = np.tile(t, (1, 4)).ravel()
        key = np.unique(np.concatenate([cols * n + rows, np.arange(n, dtype=np.int64) * (n + 1)]))
        bcol, brow = np.divmod(key, n)                         # sorted by column, then row
        counts = np.bincount(bcol, minlength=n)                # blocks per block column
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        # offset of each block within its column
        offset = np.arange(key.size, dtype=np.int64) - start[bcol]
        # CSC: column 6 j + c holds rows 6 i + r for the blocks (i, j) of block column j
        indptr = np.zeros(6 * n + 1, dtype=np.int64)
        per_col = np.repeat(6 * counts, 6)
        np.cumsum(per_col, out=indptr[1:])
        indices = np.empty(indptr[-1], dtype=np.int64)
        for j in range(n):                                     # vectorised per block column
            rws = brow[start[j]:start[j + 1]]
            col_rows = (6 * rws[:, None] + np.arange(6)[None, :]).ravel()
            for c in range(6):
                indices[indptr[6 * j + c]:indptr[6 * j + c + 1]] = col_rows
        self.indptr = indptr
        self.indices = indices
        self.nnz = int(indptr[-1])
        # block offsets per tet: block (row node t[j]) within column node t[i]
        tk = (t[:, :, None] * n + t[:, None, :]).ravel()      # column t[i], row t[j]
        pos = np.searchsorted(key, tk)
        self.block_offset = np.ascontiguousarray(offset[pos].reshape(-1, 4, 4))
        diag_key = np.arange(n, dtype=np.int64) * (n + 1)
        dblk = offset[np.searchsorted(key, diag_key)]
        dofs = np.arange(6 * n)
        self.diag_pos = np.ascontiguousarray(indptr[dofs] + 6 * dblk[dofs // 6] + dofs % 6)

    def csc(self, k_data) -> sp.csc_matrix:
        """The K_ff matrix with the given CSC data (shares the pattern arrays)."""
        m = sp.csc_matrix((k_data, self.indices, self.indptr), shape=(self.n_dofs, self.n_dofs))
        m.has_sorted_indices = True
        m.structurally_symmetric = True     # lets MumpsLU skip the CSR conversion
        return m

    # ------------------------------------------------------------------ workspace
    def workspace(self) -> "Workspace":
        """Fresh scratch arrays for one assembly (not shared between threads)."""
        return Workspace(self)

    # ------------------------------------------------------------------ evaluation helpers
    def kinematics(self, q, macro_strain, ws: "Workspace", derivatives: bool = True) -> None:
        """Facet strains and tet ε_V (and, if ``derivatives``, ∂ε_V/∂x, ∂ε_V/∂E) into ``ws``."""
        e = np.ascontiguousarray(macro_strain, dtype=np.float64)
        h = mandel_to_tensor(e)
        fluctuation_facet_strains(q, self.node_a, self.node_b, self.normal, self.tangent_m,
                                  self.tangent_l, self.lever_a, self.lever_b, self.length,
                                  self.projection, e, ws.strain)
        tet_volumetric_kinematics(self.tet_points, q, self.tets, self.tet_volume0, h, self.basis,
                                  ws.eps_v_tet, ws.deps_dx, ws.deps_de, derivatives)
        np.take(ws.eps_v_tet, self.facet_tet, out=ws.eps_v)

    def assemble(self, stress, tangent, dstress_dvol, ws: "Workspace", want_k: bool,
                 want_macro: bool) -> None:
        """Residual (and tangent blocks) into ``ws`` from facet tractions and tangents."""
        assemble_rve(want_k, want_macro, stress, tangent, dstress_dvol, self.tets, self.facet_local,
                     self.node_a, self.node_b, self.normal, self.tangent_m, self.tangent_l,
                     self.lever_a, self.lever_b, self.length, self.weight, self.projection,
                     ws.deps_dx, ws.deps_de, self.block_offset, self.indptr, self.is_fixed,
                     self.diag_pos, ws.residual, ws.k_data, ws.k_fm, ws.k_mf, ws.k_mm,
                     ws.sigma_full, ws.force_scale)

    # ------------------------------------------------------------------ elastic operators
    def elastic(self, material, backend: str = "auto") -> ElasticOperators:
        """Elastic factorization, modes and C_el for ``material`` (cached per (E0, α, backend)).

        Args:
            material: ``FacetMaterial`` (only E0 and α are used).
            backend: LU backend (see ``hcg_fe2.rve.solver.make_factorization``).
        """
        from hcg_fe2.rve.solver import make_factorization

        e0 = float(material.normal_modulus)
        alpha = float(material.shear_normal_coupling)
        key = (e0, alpha, backend)
        if key not in self._elastic:
            ws = self.workspace()
            nf = self.n_facets
            tangent = np.zeros((nf, 3, 3))
            tangent[:, 0, 0] = e0
            tangent[:, 1, 1] = alpha * e0
            tangent[:, 2, 2] = alpha * e0
            zero = np.zeros(self.n_dofs)
            self.kinematics(zero, np.zeros(6), ws)
            self.assemble(np.zeros((nf, 3)), tangent, np.zeros((nf, 3)), ws, True, True)
            lu = make_factorization(self.csc(ws.k_data), backend)
            modes = -lu.solve(ws.k_fm)
            c = (ws.k_mm + ws.k_mf @ modes) / self.volume
            self._elastic[key] = ElasticOperators(factorization=lu, modes=np.ascontiguousarray(modes),
                                                  tangent=c, k_data=ws.k_data.copy(),
                                                  k_mf=ws.k_mf.copy())
        return self._elastic[key]


class Workspace:
    """Scratch arrays of one RVE evaluation (strains, ε_V, residual, K data, macro blocks)."""

    def __init__(self, ops: RVEOperators):
        nf, nt, nd = ops.n_facets, ops.n_tets, ops.n_dofs
        self.strain = np.zeros((nf, 3))
        self.eps_v = np.zeros(nf)
        self.eps_v_tet = np.zeros(nt)
        self.deps_dx = np.zeros((nt, 4, 3))
        self.deps_de = np.zeros((nt, 6))
        self.residual = np.zeros(nd)
        self.force_scale = np.zeros(nd)
        self.k_data = np.zeros(ops.nnz)
        self.k_fm = np.zeros((nd, 6))
        self.k_mf = np.zeros((6, nd))
        self.k_mm = np.zeros((6, 6))
        self.sigma_full = np.zeros((3, 3))
        self.tangent = np.zeros((nf, 3, 3))
        self.dstress_dvol = np.zeros((nf, 3))
