# SPDX-License-Identifier: MIT
"""LDPM internal forces, elastic stiffness and stable explicit time step (docs/explicit_dynamics.md).

Owns, on plain facet arrays:

* the deterministic assembly of the internal (resisting) force vector from facet tractions:
  per-facet ``[F, r_a × F, r_b × F]`` (:func:`facet_forces`), then a gather through a
  precomputed node → (facet, side) CSR (no atomics; the summation order per node is fixed by
  the CSR, so results do not depend on any thread count);
* the elastic stiffness K = Σ_f A ℓ B_fᵀ D B_f as a scipy sparse matrix (6N × 6N) assembled from
  node-pair 6 × 6 blocks, and its absolute row sums for the Gershgorin bound — without forming
  the global matrix;
* the stable time step estimate Δt = 2/ω_max with ω_max² ≤ max_r Σ_c |K_rc| / M_rr.

Does not own the facet strains (``hcg_fe2.ldpm.kinematics``), the constitutive law, the
masses (``hcg_fe2.ldpm.tessellation.cell_properties``) or the time integrator.

Sign convention (docs/explicit_dynamics.md, 'Facet forces'). Nodal DOFs are ``q_i = (u_i, θ_i)``;
DOF order of node i in
a global vector is ``6 i + (ux, uy, uz, θx, θy, θz)``. The facet traction is
``t = σ_N n + σ_M m + σ_L l`` (MPa, tension positive) and ``F = A t`` (N). The **internal
(resisting) force vector** is ``f_int = ∂W_int/∂q`` with ``W_int = Σ_f A ℓ σ·ε`` varied at fixed
σ (for the elastic law ``W = ½ Σ A ℓ ε·Dε``), i.e. ``f_int = Σ_f A ℓ B_fᵀ σ``:

* node a receives ``f_int,a = (−F, −r_a × F)``;
* node b receives ``f_int,b = (+F, +r_b × F)``;

and the equation of motion is ``M q̈ = f_ext − f_int``. (The force the facet *applies* to node a
is ``−f_int,a = (+F, r_a × F)``: in tension F ∥ n pulls a toward b.) Here
``ℓ B_k`` has rows ``(e_α, r_k × e_α)``, e_α ∈ {n, m, l}, and ``B_f = [−B_a, B_b]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp

from hcg_fe2.errors import InputError, require_positive, require_choice

#: Names of the 6 DOFs of a node, in storage order.
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")


# ----------------------------------------------------------------------------------------------
# node → facet CSR and force assembly
# ----------------------------------------------------------------------------------------------

@dataclass
class NodeFacetCSR:
    """Node → (facet, side) incidence in CSR form, sorted by node, then facet, then side.

    Attributes:
        indptr: (N + 1,) int64; entries of node i are ``indptr[i]:indptr[i + 1]``.
        facet: (2F,) int64 facet ids.
        side: (2F,) int64, 0 = the node is side a of the facet, 1 = side b.
    """

    indptr: np.ndarray
    facet: np.ndarray
    side: np.ndarray


def node_facet_csr(node_a, node_b, n_nodes: int) -> NodeFacetCSR:
    """Build the node → (facet, side) CSR used by :func:`assemble_internal_forces`.

    Args:
        node_a, node_b: (F,) int node ids of the two sides of each facet (ids < n_nodes).
        n_nodes: number of nodes N.

    Returns:
        :class:`NodeFacetCSR`; within a node the entries are in increasing facet id (side a
        before side b for a facet whose two sides are the same periodic master node).
    """
    na = np.ascontiguousarray(node_a, dtype=np.int64)
    nb = np.ascontiguousarray(node_b, dtype=np.int64)
    n_nodes = int(n_nodes)
    if na.shape != nb.shape or na.ndim != 1:
        raise InputError(f"node_a/node_b must be (F,) arrays of equal shape, got {na.shape}, {nb.shape}")
    if na.size and (min(na.min(), nb.min()) < 0 or max(na.max(), nb.max()) >= n_nodes):
        raise InputError(f"facet node ids must lie in [0, {n_nodes - 1}]")
    nf = na.shape[0]
    nodes = np.concatenate([na, nb])
    facet = np.concatenate([np.arange(nf, dtype=np.int64)] * 2)
    side = np.concatenate([np.zeros(nf, np.int64), np.ones(nf, np.int64)])
    order = np.lexsort((side, facet, nodes))
    counts = np.bincount(nodes, minlength=n_nodes)
    indptr = np.zeros(n_nodes + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return NodeFacetCSR(indptr=indptr, facet=np.ascontiguousarray(facet[order]),
                        side=np.ascontiguousarray(side[order]))


@numba.njit(cache=True)
def facet_forces(stress, area, normal, tangent_m, tangent_l, lever_a, lever_b, out):
    """Per-facet force F = A (σ_N n + σ_M m + σ_L l) and the moments r_a × F, r_b × F.

    Args:
        stress: (F, 3) facet stresses (σ_N, σ_M, σ_L), MPa.
        area: (F,) projected facet areas A, mm².
        normal, tangent_m, tangent_l: (F, 3) facet frames.
        lever_a, lever_b: (F, 3) r_a = x_C − x_a, r_b = x_C − x_b, mm.
        out: (F, 9) float64, overwritten with ``[F (N), r_a × F (N·mm), r_b × F (N·mm)]``.

    Returns:
        ``out``.
    """
    for f in range(area.shape[0]):
        s0 = stress[f, 0]
        s1 = stress[f, 1]
        s2 = stress[f, 2]
        A = area[f]
        Fx = A * (s0 * normal[f, 0] + s1 * tangent_m[f, 0] + s2 * tangent_l[f, 0])
        Fy = A * (s0 * normal[f, 1] + s1 * tangent_m[f, 1] + s2 * tangent_l[f, 1])
        Fz = A * (s0 * normal[f, 2] + s1 * tangent_m[f, 2] + s2 * tangent_l[f, 2])
        out[f, 0] = Fx
        out[f, 1] = Fy
        out[f, 2] = Fz
        rx = lever_a[f, 0]
        ry = lever_a[f, 1]
        rz = lever_a[f, 2]
        out[f, 3] = ry * Fz - rz * Fy
        out[f, 4] = rz * Fx - rx * Fz
        out[f, 5] = rx * Fy - ry * Fx
        rx = lever_b[f, 0]
        ry = lever_b[f, 1]
        rz = lever_b[f, 2]
        out[f, 6] = ry * Fz - rz * Fy
        out[f, 7] = rz * Fx - rx * Fz
        out[f, 8] = rx * Fy - ry * Fx
    return out


@numba.njit(cache=True)
def gather_facet_forces(facet_fm, csr_indptr, csr_facet, csr_side, out_force, out_moment):
    """Internal nodal forces/moments from per-facet ``[F, r_a × F, r_b × F]`` (CSR gather).

    Node a of a facet gets ``(−F, −r_a × F)``, node b ``(+F, +r_b × F)``. Each node sums its
    entries in CSR order (increasing facet id): deterministic, independent of threading.

    Args:
        facet_fm: (F, 9) from :func:`facet_forces`.
        csr_indptr, csr_facet, csr_side: the arrays of :func:`node_facet_csr`.
        out_force: (N, 3) float64, overwritten with the internal forces, N.
        out_moment: (N, 3) float64, overwritten with the internal moments, N·mm.

    Returns:
        ``(out_force, out_moment)``.
    """
    nn = csr_indptr.shape[0] - 1
    for i in range(nn):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        for k in range(csr_indptr[i], csr_indptr[i + 1]):
            f = csr_facet[k]
            if csr_side[k] == 0:
                fx -= facet_fm[f, 0]
                fy -= facet_fm[f, 1]
                fz -= facet_fm[f, 2]
                mx -= facet_fm[f, 3]
                my -= facet_fm[f, 4]
                mz -= facet_fm[f, 5]
            else:
                fx += facet_fm[f, 0]
                fy += facet_fm[f, 1]
                fz += facet_fm[f, 2]
                mx += facet_fm[f, 6]
                my += facet_fm[f, 7]
                mz += facet_fm[f, 8]
        out_force[i, 0] = fx
        out_force[i, 1] = fy
        out_force[i, 2] = fz
        out_moment[i, 0] = mx
        out_moment[i, 1] = my
        out_moment[i, 2] = mz
    return out_force, out_moment


@numba.njit(cache=True)
def assemble_internal_forces(stress, area, normal, tangent_m, tangent_l, lever_a, lever_b,
                             csr_indptr, csr_facet, csr_side, work, out_force, out_moment):
    """Internal (resisting) nodal forces and moments f_int = Σ_f A ℓ B_fᵀ σ_f.

    :func:`facet_forces` into ``work`` (sequential over facets), then
    :func:`gather_facet_forces` (per node, CSR order). Node a of a facet gets
    ``(−F, −r_a × F)``, node b ``(+F, r_b × F)``; ``M q̈ = f_ext − f_int`` (module docstring).

    Args:
        stress: (F, 3) facet stresses (σ_N, σ_M, σ_L), MPa.
        area: (F,) projected facet areas A, mm².
        normal, tangent_m, tangent_l: (F, 3) facet frames.
        lever_a, lever_b: (F, 3) r_a = x_C − x_a, r_b = x_C − x_b, mm.
        csr_indptr, csr_facet, csr_side: the arrays of :func:`node_facet_csr`.
        work: (F, 9) float64 scratch, overwritten with ``[F, r_a × F, r_b × F]`` per facet.
        out_force: (N, 3) float64, overwritten with the internal forces, N.
        out_moment: (N, 3) float64, overwritten with the internal moments, N·mm.

    Returns:
        ``(out_force, out_moment)``.
    """
    facet_forces(stress, area, normal, tangent_m, tangent_l, lever_a, lever_b, work)
    return gather_facet_forces(work, csr_indptr, csr_facet, csr_side, out_force, out_moment)


@numba.njit(cache=True)
def scatter_internal_forces(stress, area, normal, tangent_m, tangent_l, lever_a, lever_b,
                            node_a, node_b, out_force, out_moment):
    """Same as :func:`assemble_internal_forces` by a serial scatter over the facets.

    Deterministic (serial, facet order) and bitwise equal to the CSR gather, whose per-node
    order is also increasing facet id. Serially it is the fastest variant (the node arrays stay
    in cache); the gather is the one that can run in parallel over nodes without atomics.

    Args:
        stress, area, normal, tangent_m, tangent_l, lever_a, lever_b: as in
            :func:`assemble_internal_forces`.
        node_a, node_b: (F,) int node ids.
        out_force, out_moment: (N, 3) float64, overwritten (N, N·mm).

    Returns:
        ``(out_force, out_moment)``.
    """
    out_force[:, :] = 0.0
    out_moment[:, :] = 0.0
    for f in range(area.shape[0]):
        s0 = stress[f, 0]
        s1 = stress[f, 1]
        s2 = stress[f, 2]
        A = area[f]
        Fx = A * (s0 * normal[f, 0] + s1 * tangent_m[f, 0] + s2 * tangent_l[f, 0])
        Fy = A * (s0 * normal[f, 1] + s1 * tangent_m[f, 1] + s2 * tangent_l[f, 1])
        Fz = A * (s0 * normal[f, 2] + s1 * tangent_m[f, 2] + s2 * tangent_l[f, 2])
        a = node_a[f]
        rx = lever_a[f, 0]
        ry = lever_a[f, 1]
        rz = lever_a[f, 2]
        out_force[a, 0] -= Fx
        out_force[a, 1] -= Fy
        out_force[a, 2] -= Fz
        out_moment[a, 0] -= ry * Fz - rz * Fy
        out_moment[a, 1] -= rz * Fx - rx * Fz
        out_moment[a, 2] -= rx * Fy - ry * Fx
        b = node_b[f]
        rx = lever_b[f, 0]
        ry = lever_b[f, 1]
        rz = lever_b[f, 2]
        out_force[b, 0] += Fx
        out_force[b, 1] += Fy
        out_force[b, 2] += Fz
        out_moment[b, 0] += ry * Fz - rz * Fy
        out_moment[b, 1] += rz * Fx - rx * Fz
        out_moment[b, 2] += rx * Fy - ry * Fx
    return out_force, out_moment


# ----------------------------------------------------------------------------------------------
# elastic stiffness: node-pair blocks
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _facet_blocks(f, area, length, normal, tangent_m, tangent_l, lever_a, lever_b, e_normal,
                  e_tangential, g, kaa, kab, kbb):
    """6 × 6 blocks K_aa, K_ab, K_bb of K_f = A ℓ B_fᵀ D B_f of facet f (scratch g: (2, 3, 6)).

    With h_α = (−g_a^α, g_b^α), g_k^α = (e_α, r_k × e_α): K_f = (A/ℓ) Σ_α D_α h_α h_αᵀ.
    """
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
        for s in range(2):
            if s == 0:
                rx = lever_a[f, 0]
                ry = lever_a[f, 1]
                rz = lever_a[f, 2]
            else:
                rx = lever_b[f, 0]
                ry = lever_b[f, 1]
                rz = lever_b[f, 2]
            g[s, al, 0] = ex
            g[s, al, 1] = ey
            g[s, al, 2] = ez
            g[s, al, 3] = ry * ez - rz * ey
            g[s, al, 4] = rz * ex - rx * ez
            g[s, al, 5] = rx * ey - ry * ex
    c = area[f] / length[f]
    d0 = c * e_normal[f]
    d1 = c * e_tangential[f]
    for r in range(6):
        for q in range(6):
            kaa[r, q] = (d0 * g[0, 0, r] * g[0, 0, q]
                         + d1 * (g[0, 1, r] * g[0, 1, q] + g[0, 2, r] * g[0, 2, q]))
            kbb[r, q] = (d0 * g[1, 0, r] * g[1, 0, q]
                         + d1 * (g[1, 1, r] * g[1, 1, q] + g[1, 2, r] * g[1, 2, q]))
            kab[r, q] = -(d0 * g[0, 0, r] * g[1, 0, q]
                          + d1 * (g[0, 1, r] * g[1, 1, q] + g[0, 2, r] * g[1, 2, q]))


@numba.njit(cache=True)
def _stiffness_blocks(area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a,
                      node_b, facet_edge, e_normal, e_tangential, diag, off):
    """Accumulate node diagonal blocks diag (N, 6, 6) and edge blocks off (E, 6, 6) = K_(i, j), i < j."""
    g = np.empty((2, 3, 6))
    kaa = np.empty((6, 6))
    kab = np.empty((6, 6))
    kbb = np.empty((6, 6))
    for f in range(area.shape[0]):
        _facet_blocks(f, area, length, normal, tangent_m, tangent_l, lever_a, lever_b, e_normal,
                      e_tangential, g, kaa, kab, kbb)
        a = node_a[f]
        b = node_b[f]
        e = facet_edge[f]
        for r in range(6):
            for q in range(6):
                diag[a, r, q] += kaa[r, q]
                diag[b, r, q] += kbb[r, q]
        if a == b:  # periodic facet joining a master node to its own image
            for r in range(6):
                for q in range(6):
                    diag[a, r, q] += kab[r, q] + kab[q, r]
        elif a < b:
            for r in range(6):
                for q in range(6):
                    off[e, r, q] += kab[r, q]
        else:
            for r in range(6):
                for q in range(6):
                    off[e, r, q] += kab[q, r]


@numba.njit(cache=True)
def _block_row_sums(diag, off, edge_i, edge_j, out):
    """out (N, 6) = Σ_c |K_rc| from the assembled blocks (K_(j, i) = K_(i, j)ᵀ)."""
    nn = diag.shape[0]
    for i in range(nn):
        for r in range(6):
            s = 0.0
            for q in range(6):
                s += abs(diag[i, r, q])
            out[i, r] = s
    for e in range(off.shape[0]):
        i = edge_i[e]
        j = edge_j[e]
        for r in range(6):
            si = 0.0
            sj = 0.0
            for q in range(6):
                si += abs(off[e, r, q])
                sj += abs(off[e, q, r])
            out[i, r] += si
            out[j, r] += sj
    return out


@numba.njit(cache=True)
def _facet_row_sums(area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b,
                    e_normal, e_tangential, out):
    """out (N, 6) += Σ_f Σ_c |K^f_rc| (facet-wise bound, additive over partitions)."""
    g = np.empty((2, 3, 6))
    kaa = np.empty((6, 6))
    kab = np.empty((6, 6))
    kbb = np.empty((6, 6))
    for f in range(area.shape[0]):
        _facet_blocks(f, area, length, normal, tangent_m, tangent_l, lever_a, lever_b, e_normal,
                      e_tangential, g, kaa, kab, kbb)
        a = node_a[f]
        b = node_b[f]
        for r in range(6):
            sa = 0.0
            sb = 0.0
            for q in range(6):
                sa += abs(kaa[r, q]) + abs(kab[r, q])
                sb += abs(kbb[r, q]) + abs(kab[q, r])
            out[a, r] += sa
            out[b, r] += sb
    return out


def _edges(node_a, node_b):
    """Unique node pairs i < j of the facets: (edge_i, edge_j) (E,) and facet_edge (F,) (−1 if a == b)."""
    lo = np.minimum(node_a, node_b)
    hi = np.maximum(node_a, node_b)
    keep = lo != hi
    pairs = np.stack([lo[keep], hi[keep]], axis=1)
    if pairs.shape[0]:
        uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
    else:
        uniq, inv = np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    facet_edge = np.full(node_a.shape[0], -1, dtype=np.int64)
    facet_edge[keep] = np.asarray(inv, dtype=np.int64).reshape(-1)
    return (np.ascontiguousarray(uniq[:, 0], dtype=np.int64),
            np.ascontiguousarray(uniq[:, 1], dtype=np.int64), facet_edge)


def _prepare(area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b,
             n_nodes, e_normal, e_tangential):
    """Validate and convert the facet arrays; moduli broadcast to (F,)."""
    area = np.ascontiguousarray(area, dtype=np.float64)
    nf = area.shape[0]
    arrs3 = [np.ascontiguousarray(x, dtype=np.float64)
             for x in (normal, tangent_m, tangent_l, lever_a, lever_b)]
    for x in arrs3:
        if x.shape != (nf, 3):
            raise InputError(f"facet vector arrays must have shape ({nf}, 3), got {x.shape}")
    length = np.ascontiguousarray(length, dtype=np.float64)
    na = np.ascontiguousarray(node_a, dtype=np.int64)
    nb = np.ascontiguousarray(node_b, dtype=np.int64)
    if length.shape != (nf,) or na.shape != (nf,) or nb.shape != (nf,):
        raise InputError(f"length/node_a/node_b must have shape ({nf},)")
    n_nodes = int(n_nodes)
    if nf and (min(na.min(), nb.min()) < 0 or max(na.max(), nb.max()) >= n_nodes):
        raise InputError(f"facet node ids must lie in [0, {n_nodes - 1}]")
    if nf and not np.all(length > 0.0):
        raise InputError("facet lengths must be > 0 mm")
    moduli = []
    for name, e in (("e_normal", e_normal), ("e_tangential", e_tangential)):
        e = np.ascontiguousarray(np.broadcast_to(np.asarray(e, dtype=np.float64), (nf,)))
        if not np.all(np.isfinite(e)) or np.any(e < 0.0):
            raise InputError(f"{name} must be finite and >= 0 MPa")
        moduli.append(e)
    return (area, length, *arrs3, na, nb, n_nodes, *moduli)


def elastic_stiffness_blocks(area, length, normal, tangent_m, tangent_l, lever_a, lever_b,
                             node_a, node_b, n_nodes, e_normal, e_tangential):
    """Node-pair 6 × 6 blocks of the elastic stiffness K = Σ_f A ℓ B_fᵀ D B_f.

    Args:
        area: (F,) projected areas A, mm².
        length: (F,) lengths ℓ, mm.
        normal, tangent_m, tangent_l: (F, 3) facet frames.
        lever_a, lever_b: (F, 3) lever arms, mm.
        node_a, node_b: (F,) node ids.
        n_nodes: number of nodes N.
        e_normal: normal modulus D_N, MPa, scalar or (F,) — use max(E0, Ed) for Δt estimates.
        e_tangential: shear modulus D_M = D_L = α E0, MPa, scalar or (F,).

    Returns:
        ``(diag, off, edge_i, edge_j)``: diag (N, 6, 6) block K_(i, i) (N/mm, N, N·mm units by
        DOF pair); off (E, 6, 6) block K_(i, j) for the unique node pairs i = edge_i < j = edge_j
        (K_(j, i) = K_(i, j)ᵀ).
    """
    (area, length, n, m, l, ra, rb, na, nb, n_nodes, en, et) = _prepare(
        area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b, n_nodes,
        e_normal, e_tangential)
    edge_i, edge_j, facet_edge = _edges(na, nb)
    diag = np.zeros((n_nodes, 6, 6))
    off = np.zeros((edge_i.shape[0], 6, 6))
    _stiffness_blocks(area, length, n, m, l, ra, rb, na, nb, facet_edge, en, et, diag, off)
    return diag, off, edge_i, edge_j


def elastic_stiffness_row_sums(area, length, normal, tangent_m, tangent_l, lever_a, lever_b,
                               node_a, node_b, n_nodes, e_normal, e_tangential, *,
                               method: str = "global") -> np.ndarray:
    """Absolute row sums Σ_c |K_rc| of the elastic stiffness per DOF, for the Gershgorin bound.

    Args:
        area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b, n_nodes,
            e_normal, e_tangential: as in :func:`elastic_stiffness_blocks` (use
            ``e_normal = max(E0, Ed)``, ``e_tangential = α E0``).
        method: ``"global"`` (default) — exact row sums of |K| of the assembled matrix, from the
            node-pair blocks (O(N + E) memory, the global matrix is never formed);
            ``"facet"`` — Σ_f Σ_c |K^f_rc|, an upper bound of the former that is additive over
            facet subsets (partitioned meshes: sum the partial arrays over ranks).

    Returns:
        (N, 6) float64 row sums, DOF order (ux, uy, uz, θx, θy, θz); N/mm for translational
        rows (mixed with N for the coupling columns), N·mm for rotational rows.
    """
    require_choice("method", method, ("global", "facet"))
    if method == "global":
        diag, off, ei, ej = elastic_stiffness_blocks(
            area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b,
            n_nodes, e_normal, e_tangential)
        return _block_row_sums(diag, off, ei, ej, np.empty((diag.shape[0], 6)))
    (area, length, n, m, l, ra, rb, na, nb, n_nodes, en, et) = _prepare(
        area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b, n_nodes,
        e_normal, e_tangential)
    return _facet_row_sums(area, length, n, m, l, ra, rb, na, nb, en, et, np.zeros((n_nodes, 6)))


def elastic_stiffness_matrix(area, length, normal, tangent_m, tangent_l, lever_a, lever_b,
                             node_a, node_b, n_nodes, e_normal, e_tangential) -> sp.csr_matrix:
    """Global elastic stiffness K (6N × 6N, CSR) assembled from the facet 12 × 12 blocks.

    ``K q = f_int(q)`` for the elastic law σ = D ε (sign convention of the module docstring).
    DOF ``6 i + k``, k in (ux, uy, uz, θx, θy, θz). Symmetric positive semi-definite with the
    6 rigid-body modes in its null space (for a connected mesh).

    Args:
        area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b, n_nodes,
            e_normal, e_tangential: as in :func:`elastic_stiffness_blocks`.

    Returns:
        ``scipy.sparse.csr_matrix`` of shape (6N, 6N), sorted indices, no duplicates.
    """
    diag, off, ei, ej = elastic_stiffness_blocks(
        area, length, normal, tangent_m, tangent_l, lever_a, lever_b, node_a, node_b, n_nodes,
        e_normal, e_tangential)
    nn = diag.shape[0]
    ids = np.arange(nn, dtype=np.int64)
    brow = np.concatenate([ids, ei, ej])
    bcol = np.concatenate([ids, ej, ei])
    data = np.concatenate([diag, off, np.transpose(off, (0, 2, 1))])
    order = np.lexsort((bcol, brow))
    indptr = np.zeros(nn + 1, dtype=np.int64)
    np.cumsum(np.bincount(brow, minlength=nn), out=indptr[1:])
    bsr = sp.bsr_matrix((np.ascontiguousarray(data[order]), bcol[order], indptr),
                        shape=(6 * nn, 6 * nn), blocksize=(6, 6))
    k = bsr.tocsr()
    k.sort_indices()
    return k


# ----------------------------------------------------------------------------------------------
# stable time step
# ----------------------------------------------------------------------------------------------

@dataclass
class StableTimeStep:
    """Stable explicit time step estimate (docs/explicit_dynamics.md, 'Stable time step').

    Attributes:
        dt: recommended step = safety · dt_critical, s.
        dt_critical: 2/ω_bound, a lower bound of the exact critical step 2/ω_max, s.
        omega_bound: sqrt(max_r Σ_c |K_rc| / M_rr) ≥ ω_max, rad/s.
        safety: the factor applied.
        node: node id of the governing DOF.
        dof: governing DOF of that node, 0..5 = (ux, uy, uz, θx, θy, θz).
    """

    dt: float
    dt_critical: float
    omega_bound: float
    safety: float
    node: int
    dof: int

    @property
    def dof_name(self) -> str:
        return DOF_NAMES[self.dof]


def stable_time_step(row_sums, mass, rotational_inertia, safety: float = 0.9) -> StableTimeStep:
    """Gershgorin estimate of the critical central-difference step, Δt = 2/ω, ω² = max_r Σ|K_r|/M_rr.

    Any eigenvalue λ = ω² of M⁻¹K (lumped diagonal M) lies in a Gershgorin disc of the row-scaled
    matrix, so ω_max² ≤ max_r Σ_c |K_rc| / M_rr and 2/ω_bound ≤ the exact critical step.
    DOFs with a zero row sum (no incident facet) are ignored.

    Args:
        row_sums: (N, 6) from :func:`elastic_stiffness_row_sums`.
        mass: (N,) lumped translational masses, t.
        rotational_inertia: (N, 3) lumped rotational inertias about the node, t·mm².
        safety: factor in (0, 1] applied to the bound (default 0.9).

    Returns:
        :class:`StableTimeStep`.

    Raises:
        InputError: bad shapes or safety; a DOF with stiffness but no positive mass/inertia;
            no stiffness at all.
    """
    safety = require_positive("safety", safety)
    if safety > 1.0:
        raise InputError(f"safety = {safety!r} must lie in (0, 1]")
    rs = np.asarray(row_sums, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64)
    j = np.asarray(rotational_inertia, dtype=np.float64)
    nn = rs.shape[0]
    if rs.shape != (nn, 6) or m.shape != (nn,) or j.shape != (nn, 3):
        raise InputError(f"row_sums (N, 6), mass (N,), rotational_inertia (N, 3) expected, got "
                         f"{rs.shape}, {m.shape}, {j.shape}")
    mdiag = np.concatenate([np.repeat(m[:, None], 3, axis=1), j], axis=1)
    active = rs > 0.0
    if not np.any(active):
        raise InputError("the stiffness row sums are all zero: no facet stiffness")
    bad = active & ~(mdiag > 0.0)
    if np.any(bad):
        i, k = np.argwhere(bad)[0]
        raise InputError(f"node {i} DOF {DOF_NAMES[k]} has stiffness but mass/inertia {mdiag[i, k]!r} <= 0")
    ratio = np.zeros_like(rs)
    ratio[active] = rs[active] / mdiag[active]
    flat = int(np.argmax(ratio))
    node, dof = divmod(flat, 6)
    omega = math.sqrt(float(ratio[node, dof]))
    dtc = 2.0 / omega
    return StableTimeStep(dt=safety * dtc, dt_critical=dtc, omega_bound=omega, safety=safety,
                          node=int(node), dof=int(dof))
