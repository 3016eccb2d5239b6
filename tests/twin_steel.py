# SPDX-License-Identifier: MIT
"""Slow NumPy twin of ``hcg_fe2.ldpm.steel.bar_forces`` (tests only).

An independent transcription of docs/reinforcement.md ("Steel beam element"): a Python loop over
the elements with the explicit 12 × 12 rotation T = diag(R, R, R, R) (R rows e1, e2, e3) and the
6 × 12 strain matrix B of the one-point Timoshenko element, e = B T q, fibre return mapping in a
Python loop, f = L Tᵀ Bᵀ s. Shares no code with the kernel (only the parameter column indices).
"""
from __future__ import annotations

import numpy as np

from hcg_fe2.ldpm.steel import S_E, S_FY, S_G, S_H


def twin_b_matrix(length):
    """6 × 12 B of (ε0, κ1, κ2, κ3, γ2, γ3) w.r.t. local (u_i, θ_i, u_j, θ_j)."""
    b = np.zeros((6, 12))
    ui, ti, uj, tj = 0, 3, 6, 9
    for row, col in ((0, 0), (1, 0), (2, 1), (3, 2)):
        base_i, base_j = (ui, uj) if row == 0 else (ti, tj)
        b[row, base_i + col] = -1.0 / length
        b[row, base_j + col] = 1.0 / length
    # γ2 = Δu_2/L − θ̄_3, γ3 = Δu_3/L + θ̄_2
    b[4, ui + 1] = -1.0 / length
    b[4, uj + 1] = 1.0 / length
    b[4, ti + 2] = -0.5
    b[4, tj + 2] = -0.5
    b[5, ui + 2] = -1.0 / length
    b[5, uj + 2] = 1.0 / length
    b[5, ti + 1] = 0.5
    b[5, tj + 1] = 0.5
    return b


def twin_rotation(frame_e):
    t = np.zeros((12, 12))
    for k in range(4):
        t[3 * k:3 * k + 3, 3 * k:3 * k + 3] = frame_e
    return t


def twin_fibre(e_mod, h_mod, fy, eps, ep_n, alpha_n):
    """1D J2 return mapping; returns (σ, εp, α, Δγ)."""
    trial = e_mod * (eps - ep_n)
    f = abs(trial) - (fy + h_mod * alpha_n)
    if f <= 0.0:
        return trial, ep_n, alpha_n, 0.0
    dg = f / (e_mod + h_mod)
    sgn = np.sign(trial)
    return trial - e_mod * dg * sgn, ep_n + dg * sgn, alpha_n + dg, dg


def twin_bar_forces(u, theta, el, old):
    """Returns (forces (nb, 6), new state as a dict of SteelState field arrays)."""
    ne, nf = el.fibre_area.shape
    nb = u.shape[0]
    out = np.zeros((nb, 6))
    new = {k: np.array(getattr(old, k), copy=True) for k in (
        "fibre_stress", "fibre_plastic_strain", "fibre_hardening", "strain", "axial_force",
        "moments", "shear_force", "internal_work", "plastic_work")}
    for e in range(ne):
        i, j = int(el.node_i[e]), int(el.node_j[e])
        L = float(el.length[e])
        p = el.params[e]
        E, G, fy, H = p[S_E], p[S_G], p[S_FY], p[S_H]
        q = np.concatenate([u[i], theta[i], u[j], theta[j]])
        T = twin_rotation(el.frame[e])
        B = twin_b_matrix(L)
        strain = B @ (T @ q)
        N = M2 = M3 = 0.0
        wp = 0.0
        for f in range(nf):
            a, y, z = el.fibre_area[e, f], el.fibre_y[e, f], el.fibre_z[e, f]
            eps_f = strain[0] + z * strain[2] - y * strain[3]
            sig, ep, al, dg = twin_fibre(E, H, fy, eps_f, old.fibre_plastic_strain[e, f],
                                         old.fibre_hardening[e, f])
            # exact dissipation of linear hardening over the step: Δγ × mean flow stress
            wp += a * L * dg * 0.5 * ((fy + H * old.fibre_hardening[e, f]) + (fy + H * al))
            new["fibre_stress"][e, f] = sig
            new["fibre_plastic_strain"][e, f] = ep
            new["fibre_hardening"][e, f] = al
            N += a * sig
            M2 += a * sig * z
            M3 += -a * sig * y
        s = np.array([N, G * el.torsion_constant[e] * strain[1], M2, M3,
                      G * el.shear_area[e] * strain[4], G * el.shear_area[e] * strain[5]])
        s_old = np.concatenate([[old.axial_force[e]], old.moments[e], old.shear_force[e]])
        new["internal_work"][e] = old.internal_work[e] + 0.5 * L * np.dot(
            s_old + s, strain - old.strain[e])
        new["plastic_work"][e] = old.plastic_work[e] + wp
        new["strain"][e] = strain
        new["axial_force"][e] = N
        new["moments"][e] = s[1:4]
        new["shear_force"][e] = s[4:6]
        fe = L * T.T @ (B.T @ s)
        out[i] += fe[:6]
        out[j] += fe[6:]
    return out, new
