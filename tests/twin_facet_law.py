# SPDX-License-Identifier: MIT
"""Slow pure-Python twin of ``hcg_fe2.ldpm.facet_law.update_facets`` (tests only).

Owns an independent, literal transcription of docs/facet_law.md ('Parameters and state' … 'Update
algorithm'): one Python loop over the facets,
every formula written as printed in the spec (σ0(ω) with its "σt if cos ω ≈ 0" guard, evaluated
in 50-digit ``decimal`` arithmetic so that the printed form does not lose digits for cos ω → 0;
σ_bc with its three cases; σ_bs with the plain exp). It shares no code with the kernel and takes
the material as a ``dict`` of FacetMaterial field names.

Besides the new state it returns, per facet, the set of branch labels visited (``BRANCHES``), so
that tests can assert that random paths exercised every branch.
"""
from __future__ import annotations

import math
from decimal import Decimal, localcontext

import numpy as np

CHI = 0.99  # large-edge guard, docs/facet_law.md, 'Large edges'

#: Branch labels reported by :func:`twin_point`.
BRANCHES = (
    "zero_strain",            # ε_eff = 0
    "tension_elastic",        # ε_N > 0, 0 ≤ σ* ≤ σ_bt
    "tension_boundary",       # ε_N > 0, σ* > σ_bt (on the tensile/shear boundary)
    "tension_softened",       # ε_max > ε0(ω) (exponential part of the boundary active)
    "tension_zero_clip",      # σ* < 0 clipped to 0
    "tension_kt_off",         # kt rule set σ_bt = 0
    "tension_long_edge",      # ℓ ≥ χ ℓt guard
    "compression_elastic",    # −σ_bc ≤ σ_N* ≤ 0
    "compression_zero_clip",  # σ_N* > 0 clipped to 0
    "compression_yield_plateau",      # σ_N = −σ_bc with −ε_DV ≤ εc0
    "compression_yield_hardening",    # σ_N = −σ_bc with εc0 < −ε_DV ≤ εc1
    "compression_yield_rehardening",  # σ_N = −σ_bc with −ε_DV > εc1
    "compression_rdv_above_kc1",      # on the boundary with r_DV > κc1 (H_c < H_c0)
    "densified",              # E_Nc = Ed (σ_N_old ≤ −σc0)
    "friction_elastic",       # σ_T* ≤ σ_bs
    "friction_sliding",       # σ_T* > σ_bs, radial return
    "shear_cohesion_damaged",  # r_Hs > 0 and σs degraded by the history
)


def sigma0_printed(omega, sigma_t, r_st, alpha):
    """σ0(ω) exactly as written in docs/facet_law.md, 'Fracture (tension and shear)', step 1, in
    50-digit decimal arithmetic."""
    c = math.cos(omega)
    s = math.sin(omega)
    if abs(c) < 1e-15:
        return sigma_t
    with localcontext() as ctx:
        ctx.prec = 50
        S = Decimal(s)
        C2 = Decimal(c) * Decimal(c)
        A = Decimal(alpha)
        R2 = Decimal(r_st) * Decimal(r_st)
        num = -S + (S * S + 4 * A * C2 / R2).sqrt()
        den = 2 * A * C2 / R2
        return float(Decimal(sigma_t) * num / den)


def twin_point(m, eps, eps_v, ell, area, old):
    """One facet, one step. ``m``: dict of FacetMaterial fields; ``eps``: (3,) new strains;
    ``old``: dict with keys strain (3,), stress (3,), eNmax, eTmax, work.

    Returns ``(new, labels)``: dict with strain, stress, eNmax, eTmax, work, dissipated, crack,
    and the set of branch labels taken.
    """
    labels = set()
    E0 = m["normal_modulus"]
    alpha = m["shear_normal_coupling"]
    ET = alpha * E0
    sigma_t = m["tensile_strength"]
    lt = m["tensile_characteristic_length"]
    r_st = m["shear_tensile_strength_ratio"]
    sigma_s = r_st * sigma_t
    nt = m["softening_exponent"]
    sigma_c0 = m["compressive_yield_stress"]
    Hc0 = m["initial_hardening_ratio"] * E0
    Hc1 = m["final_hardening_ratio"] * E0
    kc0 = m["transitional_strain_ratio"]
    kc1 = m["deviatoric_strain_threshold_ratio"]
    kc2 = m["deviatoric_damage_parameter"]
    kc3 = m["volumetric_strain_ratio"]
    beta = m["volumetric_deviatoric_coupling"]
    Ed = m["densification_ratio"] * E0
    mu0 = m["initial_friction"]
    muinf = m["asymptotic_friction"]
    sigma_N0 = m["transitional_normal_stress"]
    kt = m["tensile_unloading"]
    Hs = m["shear_softening_ratio"] * E0
    eps_c0 = sigma_c0 / E0
    eps_c1 = kc0 * eps_c0
    eps_V0 = kc3 * eps_c0

    eN, eM, eL = (float(v) for v in eps)
    eN_old, eM_old, eL_old = (float(v) for v in old["strain"])
    sN_old, sM_old, sL_old = (float(v) for v in old["stress"])

    # step 2
    eT = math.hypot(eM, eL)
    eNmax = max(old["eNmax"], eN)
    eTmax = max(old["eTmax"], eT)
    # step 3
    e_eff = math.sqrt(eN ** 2 + alpha * eT ** 2)
    e_max = math.sqrt(eNmax ** 2 + alpha * eTmax ** 2)
    crack = 0.0
    if e_eff == 0.0:
        labels.add("zero_strain")
        sN = sM = sL = 0.0
    elif eN > 0.0:
        # fracture (docs/facet_law.md, 'Fracture (tension and shear)')
        omega = math.atan2(eN, math.sqrt(alpha) * eT)
        if ell >= CHI * lt:
            labels.add("tension_long_edge")
            Ht = 2.0 * E0 * CHI / (1.0 - CHI)
            st_eff = sigma_t * math.sqrt(CHI * lt / ell)
        else:
            Ht = 2.0 * E0 / (lt / ell - 1.0)
            st_eff = sigma_t
        # σs unchanged: r_st seen by σ0 is σs/σt_eff
        sigma0 = sigma0_printed(omega, st_eff, sigma_s / st_eff, alpha)
        eps0 = sigma0 / E0
        H0 = Hs / alpha + (Ht - Hs / alpha) * (2.0 * omega / math.pi) ** nt
        if e_max - eps0 > 0.0:
            labels.add("tension_softened")
        sigma_bt = sigma0 * math.exp(-H0 / sigma0 * max(e_max - eps0, 0.0))
        if kt * (e_max - sigma_bt / E0) > e_eff:
            labels.add("tension_kt_off")
            sigma_bt = 0.0
        s_old = math.sqrt(sN_old ** 2 + (sM_old ** 2 + sL_old ** 2) / alpha)
        e_old = math.sqrt(eN_old ** 2 + alpha * (eM_old ** 2 + eL_old ** 2))
        s_star = s_old + E0 * (e_eff - e_old)
        s = min(max(s_star, 0.0), sigma_bt)
        if s_star > sigma_bt:
            labels.add("tension_boundary")
        elif s_star < 0.0:
            labels.add("tension_zero_clip")
        else:
            labels.add("tension_elastic")
        sN = s * eN / e_eff
        sM = alpha * s * eM / e_eff
        sL = alpha * s * eL / e_eff
        crack = float(np.linalg.norm(ell * np.array([eN - sN / E0, eM - sM / ET,
                                                     eL - sL / ET])))
    else:
        # compression ('Pore collapse (compression)')
        eD = eN - eps_v
        eDV = eps_v + beta * eD
        if eps_v <= 0.0:
            r_DV = -abs(eD) / (eps_v - eps_V0)
        else:
            r_DV = abs(eD) / eps_V0
        Hc = (Hc0 - Hc1) / (1.0 + kc2 * max(r_DV - kc1, 0.0)) + Hc1
        sigma_c1 = sigma_c0 + (eps_c1 - eps_c0) * Hc
        if -eDV <= 0.0:
            sigma_bc = sigma_c0
            region = "compression_yield_plateau"
        elif -eDV <= eps_c1:
            sigma_bc = sigma_c0 + max(-eDV - eps_c0, 0.0) * Hc
            region = ("compression_yield_plateau" if -eDV <= eps_c0
                      else "compression_yield_hardening")
        else:
            sigma_bc = sigma_c1 * math.exp((-eDV - eps_c1) * Hc / sigma_c1)
            region = "compression_yield_rehardening"
        if sN_old > -sigma_c0:
            ENc = E0
        else:
            ENc = Ed
            labels.add("densified")
        sN_star = sN_old + ENc * (eN - eN_old)
        sN = min(max(sN_star, -sigma_bc), 0.0)
        if sN_star < -sigma_bc:
            labels.add(region)
            if r_DV > kc1 and region != "compression_yield_plateau":
                labels.add("compression_rdv_above_kc1")
        elif sN_star > 0.0:
            labels.add("compression_zero_clip")
        else:
            labels.add("compression_elastic")
        # friction ('Friction (shear under compression)') with the current σN
        sigma_s_coh = sigma_s
        if Hs > 0.0:
            sigma_s_coh = sigma_s * math.exp(
                -Hs * max(e_max / math.sqrt(alpha) - sigma_s / ET, 0.0) / sigma_s)
            if sigma_s_coh < sigma_s:
                labels.add("shear_cohesion_damaged")
        sigma_bs = (sigma_s_coh + (mu0 - muinf) * sigma_N0 - muinf * sN
                    - (mu0 - muinf) * sigma_N0 * math.exp(sN / sigma_N0))
        sM_star = sM_old + ET * (eM - eM_old)
        sL_star = sL_old + ET * (eL - eL_old)
        sT_star = math.sqrt(sM_star ** 2 + sL_star ** 2)
        sT = min(sT_star, sigma_bs)
        if sT_star > sigma_bs:
            labels.add("friction_sliding")
        else:
            labels.add("friction_elastic")
        if sT_star == 0.0:
            sM = sL = 0.0
        else:
            sM = sT * sM_star / sT_star
            sL = sT * sL_star / sT_star

    # step 19
    sig = np.array([sN, sM, sL])
    sig_old = np.array([sN_old, sM_old, sL_old])
    deps = np.array([eN - eN_old, eM - eM_old, eL - eL_old])
    work = old["work"] + ell * area * float(np.sum(0.5 * (sig_old + sig) * deps))
    elastic = 0.5 * ell * area * (sN ** 2 / E0 + (sM ** 2 + sL ** 2) / ET)
    new = dict(strain=np.array([eN, eM, eL]), stress=sig, eNmax=eNmax, eTmax=eTmax,
               work=work, dissipated=work - elastic, crack=crack)
    return new, labels


def twin_update(m, strain, eps_v, length, area, old):
    """All facets, one step. ``old``: dict of arrays (strain (F,3), stress (F,3), eNmax, eTmax,
    work (F,)). Returns ``(new, labels)``: dict of arrays (as ``old`` plus dissipated, crack) and
    a list of per-facet label sets."""
    n = strain.shape[0]
    new = dict(strain=np.zeros((n, 3)), stress=np.zeros((n, 3)), eNmax=np.zeros(n),
               eTmax=np.zeros(n), work=np.zeros(n), dissipated=np.zeros(n), crack=np.zeros(n))
    labels = []
    for i in range(n):
        o = dict(strain=old["strain"][i], stress=old["stress"][i], eNmax=float(old["eNmax"][i]),
                 eTmax=float(old["eTmax"][i]), work=float(old["work"][i]))
        r, lab = twin_point(m, strain[i], float(eps_v[i]), float(length[i]), float(area[i]), o)
        for k in new:
            new[k][i] = r[k]
        labels.append(lab)
    return new, labels


def twin_zeros(n):
    """Virgin twin state of n facets."""
    return dict(strain=np.zeros((n, 3)), stress=np.zeros((n, 3)), eNmax=np.zeros(n),
                eTmax=np.zeros(n), work=np.zeros(n), dissipated=np.zeros(n), crack=np.zeros(n))
