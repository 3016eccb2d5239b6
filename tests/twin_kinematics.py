# SPDX-License-Identifier: MIT
"""Slow pure-NumPy twin of ``hcg_fe2.ldpm.kinematics`` and ``hcg_fe2.ldpm.forces`` (tests only).

Owns an independent, literal transcription of docs/facet_law.md ('Kinematics', 'Volumetric strain'),
docs/explicit_dynamics.md ('Facet forces') and docs/homogenization.md ('Projection of the macro
strain') in matrix form: per facet the 3 × 6 matrices
``B_k = ℓ⁻¹ [n m l]ᵀ A(x_k, x_C)`` with ``A = [I | −[x_C − x_k]×]`` are built explicitly,
``ε = B_b q_b − B_a q_a``, ``f_int = Σ A ℓ B_fᵀ σ`` and ``K = Σ A ℓ B_fᵀ D B_f`` (dense) with
``B_f = [−B_a, B_b]``; ε_V uses ``np.linalg.det``. Shares no code with the kernels.
"""
from __future__ import annotations

import numpy as np


def skew(r):
    """[r]× with [r]× v = r × v."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def rigid_map(lever):
    """A(x_k, x_C) = [I | −[x_C − x_k]×] (3 × 6): u(x_C) = A q_k for the rigid motion of cell k."""
    return np.hstack([np.eye(3), -skew(lever)])


def facet_b(f, g):
    """(B_a, B_b) (3 × 6 each) of facet f; ``g`` is a dict of facet arrays."""
    rot = np.vstack([g["normal"][f], g["tangent_m"][f], g["tangent_l"][f]])
    ell = g["length"][f]
    return rot @ rigid_map(g["lever_a"][f]) / ell, rot @ rigid_map(g["lever_b"][f]) / ell


def strains(u, theta, g):
    """(F, 3) facet strains ε = B_b q_b − B_a q_a."""
    q = np.hstack([u, theta])
    out = np.empty((len(g["length"]), 3))
    for f in range(len(g["length"])):
        ba, bb = facet_b(f, g)
        out[f] = bb @ q[g["node_b"][f]] - ba @ q[g["node_a"][f]]
    return out


def tet_volumetric_strain(tet_points, u, tets, grad=None):
    """(T,) ε_V = (V − V0)/(3 V0), V from |det| of the current edge matrix, V0 from the reference."""
    grad = np.zeros((3, 3)) if grad is None else np.asarray(grad)
    out = np.empty(len(tets))
    for t in range(len(tets)):
        x0 = tet_points[t]
        x = x0 + x0 @ grad.T + u[tets[t]]
        v0 = abs(np.linalg.det((x0[1:] - x0[0]).T)) / 6.0
        v = abs(np.linalg.det((x[1:] - x[0]).T)) / 6.0
        out[t] = (v - v0) / (3.0 * v0)
    return out


def internal_forces(stress, g, n_nodes):
    """(6N,) f_int = Σ_f A ℓ B_fᵀ σ_f, DOF 6 i + (ux, uy, uz, θx, θy, θz)."""
    f_int = np.zeros(6 * n_nodes)
    for f in range(len(g["length"])):
        ba, bb = facet_b(f, g)
        w = g["area"][f] * g["length"][f]
        a, b = g["node_a"][f], g["node_b"][f]
        f_int[6 * a:6 * a + 6] += -w * ba.T @ stress[f]
        f_int[6 * b:6 * b + 6] += w * bb.T @ stress[f]
    return f_int


def stiffness(g, n_nodes, e_normal, e_tangential):
    """Dense (6N, 6N) K = Σ_f A ℓ B_fᵀ D B_f, D = diag(e_normal, e_tangential, e_tangential)."""
    d = np.diag([e_normal, e_tangential, e_tangential])
    k = np.zeros((6 * n_nodes, 6 * n_nodes))
    for f in range(len(g["length"])):
        ba, bb = facet_b(f, g)
        bf = np.hstack([-ba, bb])
        kf = g["area"][f] * g["length"][f] * bf.T @ d @ bf
        a, b = g["node_a"][f], g["node_b"][f]
        dofs = np.r_[6 * a:6 * a + 6, 6 * b:6 * b + 6]
        k[np.ix_(dofs, dofs)] += kf
    return k


def elastic_energy(u, theta, g, e_normal, e_tangential):
    """½ Σ A ℓ ε·Dε, N·mm."""
    eps = strains(u, theta, g)
    dvec = np.array([e_normal, e_tangential, e_tangential])
    return 0.5 * float(np.sum(g["area"] * g["length"] * np.sum(dvec * eps * eps, axis=1)))


def macro_projection(g):
    """(F, 3, 6) P with P[f, α] · E_mandel = e_α · E n, built by applying basis tensors."""
    sq = np.sqrt(2.0)
    basis = []
    for c in range(6):  # Mandel unit vector c → symmetric tensor
        e = np.zeros((3, 3))
        if c < 3:
            e[c, c] = 1.0
        else:
            i, j = {3: (1, 2), 4: (0, 2), 5: (0, 1)}[c]
            e[i, j] = e[j, i] = 1.0 / sq
        basis.append(e)
    nf = len(g["length"])
    p = np.empty((nf, 3, 6))
    for f in range(nf):
        n = g["normal"][f]
        for al, key in enumerate(("normal", "tangent_m", "tangent_l")):
            for c in range(6):
                p[f, al, c] = g[key][f] @ basis[c] @ n
    return p
