# SPDX-License-Identifier: MIT
"""Slow pure-NumPy twin of the kernels of ``hcg_fe2.rve.operators`` (tests only).

Owns an independent, literal transcription of docs/homogenization.md ('Projection of the macro
strain', 'The RVE
problem', 'Condensed tangent') in
matrix form, sharing no code with the kernels: per facet the 3 × 12 operator
``G_k = (1/ℓ) [n m l]ᵀ [−I, +[r_a]×ᵀ…]`` is built explicitly from ``ε = B_b q_b − B_a q_a``
with ``B_k = ℓ⁻¹ [n m l]ᵀ [I | −[x_C − x_k]×]``; the Mandel projection from ``e_α · E n``;
ε_V from ``np.linalg.det`` of the moved tet; its derivatives by central differences; and the
dense residual ``Σ A ℓ Gᵀ t``, tangent ``Σ A ℓ Gᵀ (D G + v ⊗ ∂ε_V/∂q)`` and macro blocks.
"""
from __future__ import annotations

import math

import numpy as np

SQ2 = math.sqrt(2.0)
PAIRS = [(0, 1), (0, 1), (0, 2), (0, 2), (0, 3), (0, 3), (1, 2), (1, 2), (1, 3), (1, 3), (2, 3), (2, 3)]


def skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def mandel_tensor(e):
    s = 1.0 / SQ2
    return np.array([[e[0], s * e[5], s * e[4]], [s * e[5], e[1], s * e[3]], [s * e[4], s * e[3], e[2]]])


def facet_g(ops, f):
    """(3, 12) G of facet f acting on [q_a (6), q_b (6)]."""
    rot = np.vstack([ops.normal[f], ops.tangent_m[f], ops.tangent_l[f]])
    ell = ops.length[f]
    ba = rot @ np.hstack([np.eye(3), -skew(ops.lever_a[f])]) / ell
    bb = rot @ np.hstack([np.eye(3), -skew(ops.lever_b[f])]) / ell
    return np.hstack([-ba, bb])


def facet_p(ops, f):
    """(3, 6) Mandel projection: row α gives e_α · E n."""
    n = ops.normal[f]
    out = np.empty((3, 6))
    for a, e in enumerate((ops.normal[f], ops.tangent_m[f], ops.tangent_l[f])):
        for c in range(6):
            u = np.zeros(6)
            u[c] = 1.0
            out[a, c] = e @ mandel_tensor(u) @ n
    return out


def dofs(ops, f):
    a, b = ops.node_a[f], ops.node_b[f]
    return np.concatenate([6 * a + np.arange(6), 6 * b + np.arange(6)])


def facet_strains(ops, q, e):
    """(F, 3) ε = G q + P E."""
    return np.array([facet_g(ops, f) @ q[dofs(ops, f)] + facet_p(ops, f) @ e for f in range(ops.n_facets)])


def eps_v(ops, q, e):
    """(T,) ε_V = (V − V0)/(3 V0) with vertex positions X + H X + w (np.linalg.det)."""
    h = mandel_tensor(e)
    out = np.empty(ops.n_tets)
    for t in range(ops.n_tets):
        x = ops.tet_points[t]
        w = q.reshape(-1, 6)[ops.tets[t], :3]
        y = x + x @ h.T + w
        v0 = np.linalg.det((x[1:] - x[0]).T) / 6.0
        v = np.linalg.det((y[1:] - y[0]).T) / 6.0
        out[t] = (v - v0) / (3.0 * v0)
    return out


def eps_v_derivatives(ops, q, e, h=1e-7):
    """(T, 4, 3) ∂ε_V/∂x_k and (T, 6) ∂ε_V/∂E by central differences of :func:`eps_v`."""
    dx = np.zeros((ops.n_tets, 4, 3))
    for t in range(ops.n_tets):
        x = ops.tet_points[t]
        hh = mandel_tensor(e)
        w = q.reshape(-1, 6)[ops.tets[t], :3]
        v0 = np.linalg.det((x[1:] - x[0]).T) / 6.0

        def ev(wloc):
            y = x + x @ hh.T + wloc
            return (np.linalg.det((y[1:] - y[0]).T) / 6.0 - v0) / (3.0 * v0)

        for k in range(4):
            for i in range(3):
                wp, wm = w.copy(), w.copy()
                wp[k, i] += h
                wm[k, i] -= h
                dx[t, k, i] = (ev(wp) - ev(wm)) / (2.0 * h)
    de = np.zeros((ops.n_tets, 6))
    for c in range(6):
        ep, em = e.copy(), e.copy()
        ep[c] += h
        em[c] -= h
        de[:, c] = (eps_v(ops, q, ep) - eps_v(ops, q, em)) / (2.0 * h)
    return dx, de


def assemble(ops, stress, tangent, dstress_dvol, deps_dx, deps_de):
    """Dense residual (6N,), K (6N, 6N), K_fM (6N, 6), K_Mf (6, 6N), K_MM (6, 6), Σ Aℓ t ⊗ n.

    Fixed DOFs are *not* treated here (the caller compares the free block)."""
    nd = ops.n_dofs
    r = np.zeros(nd)
    k = np.zeros((nd, nd))
    kfm = np.zeros((nd, 6))
    kmf = np.zeros((6, nd))
    kmm = np.zeros((6, 6))
    sig = np.zeros((3, 3))
    for f in range(ops.n_facets):
        t = f // 12
        w = ops.area[f] * ops.length[f]
        g = facet_g(ops, f)
        p = facet_p(ops, f)
        d = dofs(ops, f)
        vtx = (6 * ops.tets[t][:, None] + np.arange(3)[None, :]).ravel()     # 12 vertex translations
        gv = deps_dx[t].ravel()
        r[d] += w * g.T @ stress[f]
        k[np.ix_(d, d)] += w * g.T @ tangent[f] @ g
        k[np.ix_(d, vtx)] += w * np.outer(g.T @ dstress_dvol[f], gv)
        dp = tangent[f] @ p + np.outer(dstress_dvol[f], deps_de[t])
        kfm[d] += w * g.T @ dp
        kmf[:, d] += w * p.T @ tangent[f] @ g
        kmf[:, vtx] += w * np.outer(p.T @ dstress_dvol[f], gv)
        kmm += w * p.T @ dp
        tv = stress[f] @ np.vstack([ops.normal[f], ops.tangent_m[f], ops.tangent_l[f]])
        sig += w * np.outer(tv, ops.normal[f])
    return r, k, kfm, kmf, kmm, sig
