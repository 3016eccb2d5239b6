# SPDX-License-Identifier: MIT
"""Periodic-RVE operators: DOF map, per-facet G/P operators, ε_V kinematics and sparse assembly.

Owns the linear algebra of the periodic LDPM RVE problem (docs/homogenization.md) on
one geometry realization, shared by every RVE (Gauss point) that uses it:

* the periodic DOF map: 6 fluctuation DOFs (w, φ) per master particle, DOF ``6 i + k`` with
  k in (ux, uy, uz, θx, θy, θz); the 3 translations of one particle (``fixed_node``) are fixed
  (rigid translation; a uniform φ is not a zero-energy mode, docs/homogenization.md, 'The RVE problem');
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
* the elastic factorization (``hcg_fe2.rve.linear_solvers``), cached per (E0, α) so all RVEs
  of one geometry share it (:meth:`RVEOperators.elastic`).

Fixed DOFs are kept in the system as identity rows/columns (zero residual), so all vectors
have length ``6 N``. Does not own the facet law (``hcg_fe2.ldpm.facet_law``), the Newton
solver (``hcg_fe2.rve.solver``) or the geometry (``hcg_fe2.geometry.periodic``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
import scipy.sparse as sp

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.kinematics import add_macro_strain, facet_macro_strain_projection, facet_strains
from hcg_fe2.ldpm.mandel import mandel_basis, mandel_to_tensor
from hcg_fe2.rve.linear_solvers import make_factorization

#: Local (a, b) vertex pair of facet k of a tetrahedron (same table as the tessellation).
FACET_LOCAL_PAIRS = np.array([[0, 1], [0, 1], [0, 2], [0, 2], [0, 3], [0, 3],
                              [1, 2], [1, 2], [1, 3], [1, 3], [2, 3], [2, 3]], dtype=np.int64)

# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------

def fluctuation_facet_strains(q, node_a, node_b, normal, tangent_m, tangent_l, lever_a, lever_b,
                              length, projection, macro_strain, out):
    """Total facet strains ``ε = G q + P E`` (N, M, L) of the periodic RVE.

    ``G q`` is the facet-strain kernel of ``hcg_fe2.ldpm.kinematics`` (:func:`facet_strains`)
    on the translations and rotations of the fluctuation DOFs (unwrapped lever arms), ``P E``
    is added by :func:`add_macro_strain`.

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
    dofs = q.reshape(-1, 6)
    facet_strains(dofs[:, :3], dofs[:, 3:], node_a, node_b, normal, tangent_m, tangent_l, lever_a,
                  lever_b, length, out)
    return add_macro_strain(projection, macro_strain, out)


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
def _cross_into(rx, ry, rz, vx, vy, vz, out, i):
    """``out[i, :] = r × v`` (helper of :func:`assemble_rve`)."""
    out[i, 0] = ry * vz - rz * vy
    out[i, 1] = rz * vx - rx * vz
    out[i, 2] = rx * vy - ry * vx


class FacetResponse(NamedTuple):
    """What the facet law returns to the assembly (arrays of the facets, F rows)."""

    stress: np.ndarray           # (F, 3) facet tractions (σ_N, σ_M, σ_L), MPa
    tangent: np.ndarray          # (F, 3, 3) D = ∂σ/∂ε, MPa (read if K_ff or macro blocks are wanted)
    dstress_dvol: np.ndarray     # (F, 3) v = ∂σ/∂ε_V, MPa


class FacetGeometry(NamedTuple):
    """Facet arrays of :class:`RVEOperators` read by the assembly kernel."""

    tets: np.ndarray             # (T, 4) master ids
    facet_local: np.ndarray      # (F, 2) local vertex (0..3) of node a and node b in the facet's tet
    node_a: np.ndarray           # (F,) master ids
    node_b: np.ndarray
    normal: np.ndarray           # (F, 3) facet frame n, m, l
    tangent_m: np.ndarray
    tangent_l: np.ndarray
    lever_a: np.ndarray          # (F, 3) unwrapped lever arms x_C − X_a, x_C − X_b, mm
    lever_b: np.ndarray
    length: np.ndarray           # (F,) ℓ, mm
    weight: np.ndarray           # (F,) A ℓ, mm³
    projection: np.ndarray       # (F, 3, 6) P


class VolumetricDerivatives(NamedTuple):
    """Per-tet derivatives of ε_V (:func:`tet_volumetric_kinematics`)."""

    deps_dx: np.ndarray          # (T, 4, 3) ∂ε_V/∂x_k, 1/mm
    deps_de: np.ndarray          # (T, 6) ∂ε_V/∂E


class SparsePattern(NamedTuple):
    """CSC pattern of K_ff and the fixed DOFs (see :class:`RVEOperators`)."""

    block_offset: np.ndarray     # (T, 4, 4) offset of the block of row node tets[t, i] in column block tets[t, k]
    indptr: np.ndarray           # (6 N + 1,) CSC column pointers
    is_fixed: np.ndarray         # (6 N,) bool
    diag_pos: np.ndarray         # (6 N,) position of the diagonal entry in the CSC data
    fixed_entries: np.ndarray    # positions in the CSC data of the entries in a fixed row or column


class Assembly(NamedTuple):
    """Output arrays of the assembly kernel (views of a :class:`Workspace`)."""

    residual: np.ndarray         # (6 N,) r = Σ A ℓ Gᵀ t, N (N·mm for rotations)
    k_data: np.ndarray           # (nnz,) CSC data of K_ff, N/mm (N, N·mm for rotations)
    k_fm: np.ndarray             # (6 N, 6) K_fM
    k_mf: np.ndarray             # (6, 6 N) K_Mf
    k_mm: np.ndarray             # (6, 6) K_MM
    sigma_full: np.ndarray       # (3, 3) Σ A ℓ t ⊗ n (divide by V for σ), N·mm
    force_scale: np.ndarray      # (6 N,) Σ A ℓ |G|ᵀ |t| (the magnitude of the balanced forces)


@numba.njit(cache=True)
def assemble_rve(want_k, want_macro, response, geometry, volumetric, pattern, out):
    """Residual, consistent tangent (CSC data), macro blocks and homogenized stress of the RVE.

    Facets are processed tet by tet (facet row 12 t + j belongs to tet t): each tet's
    contributions are summed into local matrices (24 × 24 for K_ff, 24 × 6 for K_fM, 6 × 24
    for K_Mf; 4 vertices × 6 DOFs) and scattered once. Fixed DOFs get identity rows/columns
    and zero residual (their entries are overwritten after the scatter).

    The facet operator is used in factored form. With F the (3, 3) frame (rows n, m, l), r_s
    the lever arm of side s (a: sign −1, b: +1) and X_s the cross-product matrix
    (X_s v = r_s × v), ``G_s = (sgn_s/ℓ) F [I | X_sᵀ]`` (translations, then rotations). Hence,
    with ``M = Fᵀ D F`` (the facet tangent in global axes, MPa):

    * residual of side s: ``A ℓ (sgn_s/ℓ) [t; r_s × t]`` with the traction ``t = Fᵀ σ``;
    * K block (s, s'): ``A ℓ sgn_s sgn_s'/ℓ² [[M, M X_s'ᵀ], [X_s M, X_s M X_s'ᵀ]]``;
    * K_fM rows of side s: ``A ℓ (sgn_s/ℓ) [Q; X_s Q]`` with ``Q = Fᵀ D P`` (3 × 6);
    * K_Mf columns of side s: ``A ℓ (sgn_s/ℓ) [R | R X_sᵀ]`` with ``R = Pᵀ D F`` (6 × 3);
    * K_MM: ``A ℓ Pᵀ D P``.

    The ε_V coupling terms (v = ∂σ/∂ε_V) are outer products with the per-tet derivatives
    ∂ε_V/∂x_k, ∂ε_V/∂E, which are the same for the 12 facets of a tet: the facet factors
    ``A ℓ G_sᵀ v`` and ``A ℓ Pᵀ v`` are summed over the tet first and multiplied once.

    Args:
        want_k: assemble ``k_data`` (K_ff).
        want_macro: assemble ``k_fm``, ``k_mf``, ``k_mm``.
        response: :class:`FacetResponse` (σ, D, v of every facet).
        geometry: :class:`FacetGeometry`.
        volumetric: :class:`VolumetricDerivatives` of the current kinematics.
        pattern: :class:`SparsePattern`.
        out: :class:`Assembly`, overwritten (``k_data`` only if want_k; ``k_fm``, ``k_mf``,
            ``k_mm`` only if want_macro).
    """
    stress, tangent, dstress_dvol = response.stress, response.tangent, response.dstress_dvol
    tets, facet_local = geometry.tets, geometry.facet_local
    node_a, node_b = geometry.node_a, geometry.node_b
    normal, tangent_m, tangent_l = geometry.normal, geometry.tangent_m, geometry.tangent_l
    lever_a, lever_b = geometry.lever_a, geometry.lever_b
    length, weight, projection = geometry.length, geometry.weight, geometry.projection
    deps_dx, deps_de = volumetric.deps_dx, volumetric.deps_de
    block_offset, indptr, is_fixed = pattern.block_offset, pattern.indptr, pattern.is_fixed
    diag_pos, fixed_entries = pattern.diag_pos, pattern.fixed_entries
    residual, k_data, force_scale, sigma_full = out.residual, out.k_data, out.force_scale, out.sigma_full
    k_fm, k_mf, k_mm = out.k_fm, out.k_mf, out.k_mm
    nt = tets.shape[0]
    want_tangent = want_k or want_macro
    residual[:] = 0.0
    force_scale[:] = 0.0
    sigma_full[:, :] = 0.0
    if want_k:
        k_data[:] = 0.0
    if want_macro:
        k_fm[:, :] = 0.0
        k_mf[:, :] = 0.0
        k_mm[:, :] = 0.0
    # per-tet local matrices (local DOF 6 k + c of tet vertex k)
    ke_t = np.empty((24, 24))        # K_ff, transposed: ke_t[column, row] (contiguous scatter)
    fm_local = np.empty((24, 6))     # K_fM
    mf_local = np.empty((6, 24))     # K_Mf
    gv_tet = np.empty(24)            # Σ_f A ℓ G_fᵀ v_f (ε_V coupling of the tet's facets)
    pv_tet = np.empty(6)             # Σ_f A ℓ P_fᵀ v_f
    # per-facet scratch
    frame = np.empty((3, 3))         # rows n, m, l
    lever = np.empty((2, 3))         # r_a, r_b, mm
    local = np.empty(2, dtype=np.int64)
    node = np.empty(2, dtype=np.int64)
    sign = np.array([-1.0, 1.0])     # side a, side b
    arm_cross = np.empty((2, 3, 3))  # arm_cross[s, α] = r_s × e_α
    ft_d = np.empty((3, 3))          # Fᵀ D
    d_f = np.empty((3, 3))           # D F
    m_glob = np.empty((3, 3))        # M = Fᵀ D F
    m_rot = np.empty((2, 3, 3))      # M X_sᵀ (row i = r_s × M[i, :])
    rot_m = np.empty((2, 3, 3))      # X_s M (column j = r_s × M[:, j]), stored transposed
    rot_rot = np.empty((3, 3))       # X_s M X_s'ᵀ, stored transposed
    q_fm = np.empty((3, 6))          # Q = Fᵀ D P
    r_mf = np.empty((6, 3))          # R = Pᵀ D F
    d_p = np.empty((3, 6))           # D P
    for t in range(nt):
        if want_k:
            ke_t[:, :] = 0.0
        if want_macro:
            fm_local[:, :] = 0.0
            mf_local[:, :] = 0.0
        has_v_tet = False
        gv_tet[:] = 0.0
        pv_tet[:] = 0.0
        for j in range(12):
            f = 12 * t + j
            w = weight[f]
            inv = 1.0 / length[f]
            wi = w * inv
            s0 = stress[f, 0]
            s1 = stress[f, 1]
            s2 = stress[f, 2]
            for i in range(3):
                frame[0, i] = normal[f, i]
                frame[1, i] = tangent_m[f, i]
                frame[2, i] = tangent_l[f, i]
                lever[0, i] = lever_a[f, i]
                lever[1, i] = lever_b[f, i]
            local[0] = facet_local[f, 0]
            local[1] = facet_local[f, 1]
            node[0] = node_a[f]
            node[1] = node_b[f]
            # traction in global axes t = Fᵀ σ; stress Σ A ℓ t ⊗ n
            tx = s0 * frame[0, 0] + s1 * frame[1, 0] + s2 * frame[2, 0]
            ty = s0 * frame[0, 1] + s1 * frame[1, 1] + s2 * frame[2, 1]
            tz = s0 * frame[0, 2] + s1 * frame[1, 2] + s2 * frame[2, 2]
            for k in range(3):
                wn = w * frame[0, k]
                sigma_full[0, k] += tx * wn
                sigma_full[1, k] += ty * wn
                sigma_full[2, k] += tz * wn
            # residual and force magnitude Σ A ℓ |G|ᵀ|σ| (translational part equal on both sides)
            a0 = abs(s0)
            a1 = abs(s1)
            a2 = abs(s2)
            for s in range(2):
                rx = lever[s, 0]
                ry = lever[s, 1]
                rz = lever[s, 2]
                for al in range(3):
                    _cross_into(rx, ry, rz, frame[al, 0], frame[al, 1], frame[al, 2], arm_cross[s], al)
                d = 6 * node[s]
                c = sign[s] * wi
                residual[d] += c * tx
                residual[d + 1] += c * ty
                residual[d + 2] += c * tz
                residual[d + 3] += c * (ry * tz - rz * ty)
                residual[d + 4] += c * (rz * tx - rx * tz)
                residual[d + 5] += c * (rx * ty - ry * tx)
                for i in range(3):
                    force_scale[d + i] += wi * (a0 * abs(frame[0, i]) + a1 * abs(frame[1, i])
                                                + a2 * abs(frame[2, i]))
                    force_scale[d + 3 + i] += wi * (a0 * abs(arm_cross[s, 0, i]) + a1 * abs(arm_cross[s, 1, i])
                                                    + a2 * abs(arm_cross[s, 2, i]))
            if not want_tangent:
                continue
            v_0 = dstress_dvol[f, 0]
            v_1 = dstress_dvol[f, 1]
            v_2 = dstress_dvol[f, 2]
            has_v = v_0 != 0.0 or v_1 != 0.0 or v_2 != 0.0
            has_d = False
            for al in range(3):
                for be in range(3):
                    if tangent[f, al, be] != 0.0:
                        has_d = True
            if has_v:
                # ε_V coupling: Σ A ℓ G_sᵀ v = A ℓ (sgn_s/ℓ) [u; r_s × u], u = Fᵀ v; Σ A ℓ Pᵀ v
                has_v_tet = True
                ux = v_0 * frame[0, 0] + v_1 * frame[1, 0] + v_2 * frame[2, 0]
                uy = v_0 * frame[0, 1] + v_1 * frame[1, 1] + v_2 * frame[2, 1]
                uz = v_0 * frame[0, 2] + v_1 * frame[1, 2] + v_2 * frame[2, 2]
                for s in range(2):
                    rx = lever[s, 0]
                    ry = lever[s, 1]
                    rz = lever[s, 2]
                    b = 6 * local[s]
                    c = sign[s] * wi
                    gv_tet[b] += c * ux
                    gv_tet[b + 1] += c * uy
                    gv_tet[b + 2] += c * uz
                    gv_tet[b + 3] += c * (ry * uz - rz * uy)
                    gv_tet[b + 4] += c * (rz * ux - rx * uz)
                    gv_tet[b + 5] += c * (rx * uy - ry * ux)
                for i in range(6):
                    pv_tet[i] += w * (projection[f, 0, i] * v_0 + projection[f, 1, i] * v_1
                                      + projection[f, 2, i] * v_2)
            if not has_d:
                continue                 # D = 0 (e.g. a fully open crack): no further terms
            # Fᵀ D and D F
            for i in range(3):
                for be in range(3):
                    ft_d[i, be] = (frame[0, i] * tangent[f, 0, be] + frame[1, i] * tangent[f, 1, be]
                                   + frame[2, i] * tangent[f, 2, be])
                    d_f[be, i] = (tangent[f, be, 0] * frame[0, i] + tangent[f, be, 1] * frame[1, i]
                                  + tangent[f, be, 2] * frame[2, i])
            if want_k:
                for i in range(3):
                    for k in range(3):
                        m_glob[i, k] = ft_d[i, 0] * frame[0, k] + ft_d[i, 1] * frame[1, k] + ft_d[i, 2] * frame[2, k]
                for s in range(2):
                    rx = lever[s, 0]
                    ry = lever[s, 1]
                    rz = lever[s, 2]
                    for i in range(3):
                        _cross_into(rx, ry, rz, m_glob[i, 0], m_glob[i, 1], m_glob[i, 2], m_rot[s], i)
                        _cross_into(rx, ry, rz, m_glob[0, i], m_glob[1, i], m_glob[2, i], rot_m[s], i)
                for s in range(2):
                    rx = lever[s, 0]
                    ry = lever[s, 1]
                    rz = lever[s, 2]
                    bs = 6 * local[s]
                    for s2 in range(2):
                        bt = 6 * local[s2]
                        c = sign[s] * sign[s2] * wi * inv
                        # X_s (M X_s'ᵀ): column k = r_s × (M X_s'ᵀ)[:, k]
                        for k in range(3):
                            _cross_into(rx, ry, rz, m_rot[s2, 0, k], m_rot[s2, 1, k], m_rot[s2, 2, k],
                                        rot_rot, k)
                        for i in range(3):
                            for k in range(3):
                                ke_t[bt + k, bs + i] += c * m_glob[i, k]
                                ke_t[bt + 3 + k, bs + i] += c * m_rot[s2, i, k]
                                ke_t[bt + k, bs + 3 + i] += c * rot_m[s, k, i]
                                ke_t[bt + 3 + k, bs + 3 + i] += c * rot_rot[k, i]
            if want_macro:
                for i in range(3):
                    for cc in range(6):
                        q_fm[i, cc] = (ft_d[i, 0] * projection[f, 0, cc] + ft_d[i, 1] * projection[f, 1, cc]
                                       + ft_d[i, 2] * projection[f, 2, cc])
                        d_p[i, cc] = (tangent[f, i, 0] * projection[f, 0, cc] + tangent[f, i, 1] * projection[f, 1, cc]
                                      + tangent[f, i, 2] * projection[f, 2, cc])
                for ii in range(6):
                    for k in range(3):
                        r_mf[ii, k] = (projection[f, 0, ii] * d_f[0, k] + projection[f, 1, ii] * d_f[1, k]
                                       + projection[f, 2, ii] * d_f[2, k])
                    for cc in range(6):
                        k_mm[ii, cc] += w * (projection[f, 0, ii] * d_p[0, cc] + projection[f, 1, ii] * d_p[1, cc]
                                             + projection[f, 2, ii] * d_p[2, cc])
                for s in range(2):
                    rx = lever[s, 0]
                    ry = lever[s, 1]
                    rz = lever[s, 2]
                    b = 6 * local[s]
                    c = sign[s] * wi
                    for cc in range(6):
                        qx = q_fm[0, cc]
                        qy = q_fm[1, cc]
                        qz = q_fm[2, cc]
                        fm_local[b, cc] += c * qx
                        fm_local[b + 1, cc] += c * qy
                        fm_local[b + 2, cc] += c * qz
                        fm_local[b + 3, cc] += c * (ry * qz - rz * qy)
                        fm_local[b + 4, cc] += c * (rz * qx - rx * qz)
                        fm_local[b + 5, cc] += c * (rx * qy - ry * qx)
                    for ii in range(6):
                        px = r_mf[ii, 0]
                        py = r_mf[ii, 1]
                        pz = r_mf[ii, 2]
                        mf_local[ii, b] += c * px
                        mf_local[ii, b + 1] += c * py
                        mf_local[ii, b + 2] += c * pz
                        mf_local[ii, b + 3] += c * (ry * pz - rz * py)
                        mf_local[ii, b + 4] += c * (rz * px - rx * pz)
                        mf_local[ii, b + 5] += c * (rx * py - ry * px)
        if not want_tangent:
            continue
        if has_v_tet:
            # ε_V coupling of the tet: (Σ A ℓ Gᵀ v) ⊗ ∂ε_V/∂x, ⊗ ∂ε_V/∂E; (Σ A ℓ Pᵀ v) ⊗ ...
            if want_k:
                for r in range(24):
                    gr = gv_tet[r]
                    if gr == 0.0:
                        continue
                    for k in range(4):
                        for i in range(3):
                            ke_t[6 * k + i, r] += gr * deps_dx[t, k, i]
            if want_macro:
                for r in range(24):
                    for cc in range(6):
                        fm_local[r, cc] += gv_tet[r] * deps_de[t, cc]
                for ii in range(6):
                    for k in range(4):
                        for i in range(3):
                            mf_local[ii, 6 * k + i] += pv_tet[ii] * deps_dx[t, k, i]
                    for cc in range(6):
                        k_mm[ii, cc] += pv_tet[ii] * deps_de[t, cc]
        if want_macro:
            for k in range(4):
                d = 6 * tets[t, k]
                for r in range(6):
                    for cc in range(6):
                        k_fm[d + r, cc] += fm_local[6 * k + r, cc]
                        k_mf[cc, d + r] += mf_local[cc, 6 * k + r]
        if want_k:
            # scatter K[6 n_i + r, 6 n_k + c] to the CSC entry (row 6 n_i + r, column 6 n_k + c)
            for k in range(4):
                nk = tets[t, k]
                for i in range(4):
                    boff = block_offset[t, k, i]       # row block tets[t, i] within column block nk
                    for c in range(6):
                        base = indptr[6 * nk + c] + 6 * boff
                        for r in range(6):
                            k_data[base + r] += ke_t[6 * k + c, 6 * i + r]
    if want_k:
        for p in range(fixed_entries.shape[0]):
            k_data[fixed_entries[p]] = 0.0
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
# elastic operators
# ----------------------------------------------------------------------------------------------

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

@numba.njit(cache=True)
def _assemble_rve_arrays(want_k, want_macro, stress, tangent, dstress_dvol, tets, facet_local, node_a,
                         node_b, normal, tangent_m, tangent_l, lever_a, lever_b, length, weight, projection,
                         deps_dx, deps_de, block_offset, indptr, is_fixed, diag_pos, fixed_entries, residual,
                         k_data, k_fm, k_mf, k_mm, sigma_full, force_scale):
    """:func:`assemble_rve` with the fields of its records as separate arguments.

    The entry point called from Python: Numba types plain array arguments in its C dispatcher,
    while each named-tuple argument is typed in Python on every call (about 0.5 ms per call
    for the five records, a tenth of an RVE residual evaluation). The records are rebuilt here,
    inside compiled code, at no cost."""
    assemble_rve(want_k, want_macro, FacetResponse(stress, tangent, dstress_dvol),
                 FacetGeometry(tets, facet_local, node_a, node_b, normal, tangent_m, tangent_l, lever_a,
                               lever_b, length, weight, projection),
                 VolumetricDerivatives(deps_dx, deps_de),
                 SparsePattern(block_offset, indptr, is_fixed, diag_pos, fixed_entries),
                 Assembly(residual, k_data, k_fm, k_mf, k_mm, sigma_full, force_scale))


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
        csr_order: (nnz,) the CSR data of K_ff (same indptr, indices) are ``k_data[csr_order]``.
        block_offset: (T, 4, 4) offset of the block of node tets[t, j] within block column
            tets[t, i] (``block_offset[t, i, j]``).
        is_fixed (6 N,) bool, fixed_dofs (3,), diag_pos (6 N,), fixed_entries (positions in the CSC
            data of the entries in a fixed row or column).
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
        entry_col = np.repeat(np.arange(self.n_dofs), np.diff(self.indptr))
        self.fixed_entries = np.ascontiguousarray(
            np.nonzero(self.is_fixed[entry_col] | self.is_fixed[self.indices])[0], dtype=np.int64)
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
        # the pattern is symmetric, so (indptr, indices) is also the CSR pattern of K_ff; its CSR
        # data are the CSC data gathered in row-major order: csr_data = k_data[csr_order]
        label = sp.csc_matrix((np.arange(1, self.nnz + 1, dtype=np.float64), indices, indptr),
                              shape=(6 * n, 6 * n))
        transposed = label.T.tocsc()
        transposed.sort_indices()
        if not (np.array_equal(transposed.indptr, indptr) and np.array_equal(transposed.indices, indices)):
            raise InputError("internal error: the K_ff pattern is not symmetric")
        self.csr_order = np.ascontiguousarray(transposed.data.astype(np.int64) - 1)

    def csc(self, k_data) -> sp.csc_matrix:
        """The K_ff matrix with the given CSC data (shares the pattern arrays)."""
        m = sp.csc_matrix((k_data, self.indices, self.indptr), shape=(self.n_dofs, self.n_dofs))
        m.has_sorted_indices = True
        m.csr_order = self.csr_order        # CSR data = data[csr_order] (same index arrays)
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
                 want_macro: bool, pattern: SparsePattern | None = None) -> None:
        """Residual (and tangent blocks) into ``ws`` from facet tractions and tangents.

        ``pattern``: another fixed-DOF set on the same sparsity (default :meth:`sparse_pattern`;
        :meth:`free_pattern` fixes nothing)."""
        pat = self.sparse_pattern() if pattern is None else pattern
        _assemble_rve_arrays(want_k, want_macro, stress, tangent, dstress_dvol, *self.facet_geometry(),
                             ws.deps_dx, ws.deps_de, *pat, ws.residual, ws.k_data, ws.k_fm, ws.k_mf, ws.k_mm,
                             ws.sigma_full, ws.force_scale)

    def facet_geometry(self) -> FacetGeometry:
        """The facet arrays as one record for the kernels (built on each call: cheap, and it
        follows attributes replaced after construction)."""
        return FacetGeometry(self.tets, self.facet_local, self.node_a, self.node_b, self.normal, self.tangent_m,
                             self.tangent_l, self.lever_a, self.lever_b, self.length, self.weight,
                             self.projection)

    def sparse_pattern(self) -> SparsePattern:
        """The K_ff pattern and fixed DOFs as one record for the kernels."""
        return SparsePattern(self.block_offset, self.indptr, self.is_fixed, self.diag_pos, self.fixed_entries)

    def free_pattern(self) -> SparsePattern:
        """The K_ff pattern with no fixed DOF (the singular K of the periodic cell)."""
        return SparsePattern(self.block_offset, self.indptr, np.zeros(self.n_dofs, dtype=np.bool_),
                             self.diag_pos, np.zeros(0, dtype=np.int64))

    def elastic_facet_tangent(self, e0: float, alpha: float) -> np.ndarray:
        """(F, 3, 3) elastic facet tangents diag(E0, α E0, α E0), MPa."""
        tangent = np.zeros((self.n_facets, 3, 3))
        tangent[:, 0, 0] = e0
        tangent[:, 1, 1] = alpha * e0
        tangent[:, 2, 2] = alpha * e0
        return tangent

    # ------------------------------------------------------------------ elastic operators
    def elastic(self, material, backend: str = "auto") -> ElasticOperators:
        """Elastic factorization, modes and C_el for ``material`` (cached per (E0, α, backend)).

        Args:
            material: ``FacetMaterial`` (only E0 and α are used).
            backend: LU backend (see ``hcg_fe2.rve.linear_solvers.make_factorization``).
        """
        e0 = float(material.normal_modulus)
        alpha = float(material.shear_normal_coupling)
        key = (e0, alpha, backend)
        if key not in self._elastic:
            ws = self.workspace()
            nf = self.n_facets
            tangent = self.elastic_facet_tangent(e0, alpha)
            zero = np.zeros(self.n_dofs)
            self.kinematics(zero, np.zeros(6), ws)
            self.assemble(np.zeros((nf, 3)), tangent, np.zeros((nf, 3)), ws, True, True)
            lu = make_factorization(self.csc(ws.k_data), backend, spd=True)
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
