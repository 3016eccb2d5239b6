# SPDX-License-Identifier: MIT
"""LDPM facet constitutive law: strain-driven update of all facets and its consistent tangent.

Owns the per-facet state record (:class:`FacetState`), the explicit update of docs/facet_law.md,
'Update algorithm' (the current law of the Chrono and Abaqus-user-element implementations with
the choices of 'Choices among the reference implementations': current σN in the friction
boundary, the large-edge guard ℓ ≥ χ ℓt with χ = 0.99, kt, r_Hs shear softening, densification Ed,
``ε_N > 0`` selects the tensile branch, ``atan2`` for ω) and the algorithmic tangent
D = ∂σ/∂ε of that same update. Does not own kinematics (strains, ε_V), forces, or the
parameter record (``hcg_fe2.ldpm.material``, whose ``P_*`` indices address ``params``).

Legend (literature symbol → name):

* ε_N, ε_M, ε_L → ``strain[:, I_N]``, ``strain[:, I_M]``, ``strain[:, I_L]`` (normal, two
  shear facet strains, –); ε_T = √(ε_M² + ε_L²); ε_V → ``volumetric_strain`` (tet,
  docs/facet_law.md, 'Volumetric strain').
* σ_N, σ_M, σ_L → ``stress[:, I_N | I_M | I_L]`` (MPa, tractions on the projected facet).
* ε_N^max, ε_T^max → ``max_normal_strain``, ``max_shear_strain`` (history, initialised 0).
* ε = √(ε_N² + α ε_T²), σ = √(σ_N² + (σ_M² + σ_L²)/α): effective strain and stress.
* ω = atan2(ε_N, √α ε_T): mode-mixity angle; σ0(ω): parabola strength; H0(ω): softening
  modulus; σ_bt, σ_bc, σ_bs: tensile, compressive and shear (friction) boundaries.
* ℓ → ``length`` (edge length, mm), A → ``area`` (projected facet area, mm²).
* W = ℓ A Σ ½(σ_old + σ)Δε → ``internal_work`` (N·mm); dissipated energy
  W − ½ ℓ A (σ_N²/E0 + (σ_M² + σ_L²)/E_T); crack opening w (mm, tensile branch only).

Numerics: σ0(ω) is evaluated as the stable root 2/(b + √(b² + 4a)) of the parabola along the
ray (algebraically identical to the formula of docs/facet_law.md, 'Fracture (tension and shear)',
without its cancellation for cos ω → 0, so no
cos ω guard is needed). Boundaries that cannot be active are not evaluated, which leaves the
results unchanged and makes elastic facets cheap: σ_bt is skipped if the predictor σ* < 0
(σ = 0 anyway); atan2/pow are skipped if σ* lies below the lower bound
σ0 exp(−max(Ht, Hs/α)⟨ε_max − ε0⟩/σ0) of σ_bt; σ_bc is evaluated only if the trial
σ_N < −σc0 (σ_bc ≥ σc0); σ_bs only if σ_T* exceeds the cohesion (σ_bs ≥ σs for σ_N ≤ 0 and
μ0 ≥ μ∞ ≥ 0). Kernels use ``error_model="numpy"`` (no Python zero-division checks; the law
never divides by zero: ε > 0 in the tensile branch, σ_T* > σ_bs ≥ 0 in the radial return).
Facet deletion at ε_V > 0.2 (jax-ldpm only) is not implemented.
The per-facet code is written once inside the loop of a kernel factory with the compile-time
flag ``want_tangent`` (one kernel without, one with the tangent).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.material import (
    N_PARAMS, P_ALPHA, P_BETA, P_E0, P_ED_RATIO, P_HC0_RATIO, P_HC1_RATIO, P_KC0, P_KC1, P_KC2,
    P_KC3, P_KT, P_LT, P_MU0, P_MU_INF, P_NT, P_R_HS, P_R_ST, P_SIGMA_C0, P_SIGMA_N0, P_SIGMA_T,
    TENSILE_LENGTH_GUARD, FacetMaterial)

#: Component indices of facet strain/stress vectors: normal N, shear M, shear L.
I_N = 0
I_M = 1
I_L = 2

_TWO_OVER_PI = 2.0 / math.pi


@dataclass
class FacetState:
    """State of F facets (one integration point each); float64 arrays, units in brackets.

    Attributes:
        strain: (F, 3) total facet strains [ε_N, ε_M, ε_L] (–), columns ``I_N, I_M, I_L``.
        stress: (F, 3) facet tractions [σ_N, σ_M, σ_L], MPa.
        max_normal_strain: (F,) history maximum ε_N^max (–), initialised 0.
        max_shear_strain: (F,) history maximum ε_T^max (–), initialised 0.
        internal_work: (F,) accumulated ℓ A Σ ½(σ_old + σ)·Δε, N·mm.
        dissipated_energy: (F,) internal work minus ½ ℓ A (σ_N²/E_N + (σ_M² + σ_L²)/E_T), N·mm.
        crack_opening: (F,) ‖ℓ(ε_N − σ_N/E0, ε_M − σ_M/E_T, ε_L − σ_L/E_T)‖ in the tensile
            branch (ε_N > 0), 0 otherwise, mm.
    """

    strain: np.ndarray
    stress: np.ndarray
    max_normal_strain: np.ndarray
    max_shear_strain: np.ndarray
    internal_work: np.ndarray
    dissipated_energy: np.ndarray
    crack_opening: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> "FacetState":
        """Virgin state of ``n`` facets (everything 0)."""
        n = int(n)
        if n < 0:
            raise InputError(f"number of facets n = {n} must be >= 0")
        return cls(strain=np.zeros((n, 3)), stress=np.zeros((n, 3)),
                   max_normal_strain=np.zeros(n), max_shear_strain=np.zeros(n),
                   internal_work=np.zeros(n), dissipated_energy=np.zeros(n),
                   crack_opening=np.zeros(n))

    @property
    def n_facets(self) -> int:
        """Number of facets F."""
        return int(self.strain.shape[0])

    def copy(self) -> "FacetState":
        """Deep copy."""
        return FacetState(**{name: getattr(self, name).copy() for name in _STATE_FIELDS})

    def copy_from(self, other: "FacetState") -> None:
        """Overwrite this state in place with ``other`` (commit or revert of a trial state)."""
        for name in _STATE_FIELDS:
            np.copyto(getattr(self, name), getattr(other, name))

    def check(self, n: int | None = None) -> None:
        """Raise InputError unless all arrays are C-contiguous float64 of consistent shapes."""
        n = self.n_facets if n is None else int(n)
        for name in _STATE_FIELDS:
            a = getattr(self, name)
            shape = (n, 3) if name in ("strain", "stress") else (n,)
            if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64 \
                    or not a.flags.c_contiguous:
                raise InputError(f"FacetState.{name} must be a C-contiguous float64 array of "
                                 f"shape {shape}, got "
                                 f"{getattr(a, 'shape', None)} {getattr(a, 'dtype', None)}")


_STATE_FIELDS = ("strain", "stress", "max_normal_strain", "max_shear_strain", "internal_work",
                 "dissipated_energy", "crack_opening")


# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------

# constants tuple of the law (built once per kernel call by _constants; static indices)
K_E0 = 0             # E0, MPa
K_ALPHA = 1          # α
K_ET = 2             # E_T = α E0, MPa
K_SQRT_ALPHA = 3     # √α
K_SIGMA_T = 4        # σt, MPa
K_LT = 5             # ℓt, mm
K_NT = 6             # nt
K_SIGMA_S = 7        # σs = r_st σt, MPa
K_ALPHA_SS2 = 8      # α/σs², 1/MPa²
K_HS = 9             # Hs = r_Hs E0, MPa
K_HS_ALPHA = 10      # Hs/α, MPa
K_SS_ET = 11         # σs/E_T
K_SIGMA_C0 = 12      # σc0, MPa
K_EPS_C0 = 13        # εc0 = σc0/E0
K_EPS_C1 = 14        # εc1 = κc0 εc0
K_EPS_V0 = 15        # εV0 = κc3 εc0
K_HC0 = 16           # Hc0, MPa
K_HC1 = 17           # Hc1, MPa
K_KC1 = 18           # κc1
K_KC2 = 19           # κc2
K_BETA = 20          # β
K_ED = 21            # Ed, MPa
K_MU_INF = 22        # μ∞
K_MU_SN0 = 23        # (μ0 − μ∞) σN0, MPa
K_SIGMA_N0 = 24      # σN0, MPa
K_KT = 25            # kt
K_INV_E0 = 26        # 1/E0, 1/MPa
K_INV_ALPHA = 27     # 1/α
K_INV_SIGMA_T = 28   # 1/σt, 1/MPa


@numba.njit(cache=True, error_model="numpy")
def _constants(params):
    """Tuple of the law constants (indices ``K_*``) from the flat parameter vector ``P_*``.

    A tuple (not an array) so that the per-facet function takes no array arguments (no
    reference counting in the inner loop)."""
    e0 = params[P_E0]
    alpha = params[P_ALPHA]
    ss = params[P_R_ST] * params[P_SIGMA_T]
    eps_c0 = params[P_SIGMA_C0] / e0
    hs = params[P_R_HS] * e0
    return (e0,                                                   # K_E0
            alpha,                                                # K_ALPHA
            alpha * e0,                                           # K_ET
            math.sqrt(alpha),                                     # K_SQRT_ALPHA
            params[P_SIGMA_T],                                    # K_SIGMA_T
            params[P_LT],                                         # K_LT
            params[P_NT],                                         # K_NT
            ss,                                                   # K_SIGMA_S
            alpha / (ss * ss),                                    # K_ALPHA_SS2
            hs,                                                   # K_HS
            hs / alpha,                                           # K_HS_ALPHA
            ss / (alpha * e0),                                    # K_SS_ET
            params[P_SIGMA_C0],                                   # K_SIGMA_C0
            eps_c0,                                               # K_EPS_C0
            params[P_KC0] * eps_c0,                               # K_EPS_C1
            params[P_KC3] * eps_c0,                               # K_EPS_V0
            params[P_HC0_RATIO] * e0,                             # K_HC0
            params[P_HC1_RATIO] * e0,                             # K_HC1
            params[P_KC1],                                        # K_KC1
            params[P_KC2],                                        # K_KC2
            params[P_BETA],                                       # K_BETA
            params[P_ED_RATIO] * e0,                              # K_ED
            params[P_MU_INF],                                     # K_MU_INF
            (params[P_MU0] - params[P_MU_INF]) * params[P_SIGMA_N0],  # K_MU_SN0
            params[P_SIGMA_N0],                                   # K_SIGMA_N0
            params[P_KT],                                         # K_KT
            1.0 / e0,                                             # K_INV_E0
            1.0 / alpha,                                          # K_INV_ALPHA
            1.0 / params[P_SIGMA_T])                              # K_INV_SIGMA_T


def _make_kernel(want_tangent):
    """Build the update kernel; ``want_tangent`` is a compile-time (closure) constant.

    The per-facet law is written once, inline in the loop (no per-facet call, no array
    arguments to inner functions): with ``want_tangent = False`` the tangent code is removed
    by the compiler.
    """

    def kernel(params, strain_new, volumetric_strain, length, area,
               old_strain, old_stress, old_max_normal_strain, old_max_shear_strain,
               old_internal_work,
               new_strain, new_stress, new_max_normal_strain, new_max_shear_strain,
               new_internal_work, new_dissipated_energy, new_crack_opening,
               tangent, dstress_dvol):
        k = _constants(params)
        for i in range(strain_new.shape[0]):
            # ---- read everything of facet i before writing anything (aliasing-safe) --------
            en = strain_new[i, I_N]
            em = strain_new[i, I_M]
            el = strain_new[i, I_L]
            ev = volumetric_strain[i]
            ell = length[i]
            en_o = old_strain[i, I_N]
            em_o = old_strain[i, I_M]
            el_o = old_strain[i, I_L]
            sn_o = old_stress[i, I_N]
            sm_o = old_stress[i, I_M]
            sl_o = old_stress[i, I_L]
            enmax_o = old_max_normal_strain[i]
            etmax_o = old_max_shear_strain[i]
            work_o = old_internal_work[i]
            la = ell * area[i]

            e0 = k[K_E0]
            alpha = k[K_ALPHA]
            et_mod = k[K_ET]
            sqa = k[K_SQRT_ALPHA]

            # ---- step 2: history (both branches, current strain, before the boundaries) ----
            eshear = math.sqrt(em * em + el * el)
            act_n = en > enmax_o
            act_t = eshear > etmax_o
            enmax = en if act_n else enmax_o
            etmax = eshear if act_t else etmax_o

            sn = 0.0
            sm = 0.0
            sl = 0.0
            crack = 0.0
            dnn = 0.0
            dnm = 0.0
            dnl = 0.0
            dmn = 0.0
            dmm = 0.0
            dml = 0.0
            dln = 0.0
            dlm = 0.0
            dll = 0.0
            vn = 0.0
            vm = 0.0
            vl = 0.0

            if en > 0.0:
                # ===== FRACTURE / COHESION (docs/facet_law.md, 'Fracture (tension and shear)') =====
                eeff = math.sqrt(en * en + alpha * eshear * eshear)
                inv_e = 1.0 / eeff
                inv_e0 = k[K_INV_E0]
                # step 6 predictor in effective quantities (old values from the stored components)
                s_old = math.sqrt(sn_o * sn_o + (sm_o * sm_o + sl_o * sl_o) * k[K_INV_ALPHA])
                e_old = math.sqrt(en_o * en_o + alpha * (em_o * em_o + el_o * el_o))
                s_trial = s_old + e0 * (eeff - e_old)
                clipped_zero = s_trial < 0.0   # then σ = min(0, σ_bt) = 0 whatever σ_bt ≥ 0
                on_boundary = False
                kt_off = False
                ht = 0.0
                inv_st = 0.0
                sin_w = 0.0
                cos_w = 0.0
                root = 1.0
                s0 = 0.0
                inv_s0 = 0.0
                emax = 1.0
                xs = 0.0
                omega = 0.0
                frac = 0.0
                h0 = 0.0
                s = 0.0
                if not clipped_zero:
                    lt = k[K_LT]
                    if ell < TENSILE_LENGTH_GUARD * lt:
                        ht = 2.0 * e0 * ell / (lt - ell)           # = 2 E0/(ℓt/ℓ − 1)
                        inv_st = k[K_INV_SIGMA_T]
                    else:  # large-edge guard (docs/facet_law.md, 'Large edges')
                        ht = 2.0 * e0 * TENSILE_LENGTH_GUARD / (1.0 - TENSILE_LENGTH_GUARD)
                        inv_st = k[K_INV_SIGMA_T] / math.sqrt(TENSILE_LENGTH_GUARD * lt / ell)
                    sin_w = en * inv_e
                    cos_w = sqa * eshear * inv_e
                    # σ0: positive root of a σ² + b σ − 1 = 0 (σ_T²/σs² + σ_N/σt = 1 on the ray)
                    qa = k[K_ALPHA_SS2] * cos_w * cos_w
                    qb = sin_w * inv_st
                    root = math.sqrt(qb * qb + 4.0 * qa)
                    s0 = 2.0 / (qb + root)
                    inv_s0 = 0.5 * (qb + root)
                    emax = math.sqrt(enmax * enmax + alpha * etmax * etmax)
                    xs = emax - s0 * inv_e0                        # ε_max − ε0(ω)
                    if xs > 0.0:
                        # H0(ω) lies between Hs/α and Ht, so σ_bt ≥ lb. If the predictor is
                        # below lb (and kt cannot switch the boundary off) the step is elastic
                        # whatever ω: skip atan2 and pow.
                        lb = 0.0
                        if s_trial < s0:   # (σ* ≥ σ0 ≥ σ_bt: surely on the boundary)
                            lb = s0 * math.exp(-max(ht, k[K_HS_ALPHA]) * inv_s0 * xs)
                        if s_trial <= lb and k[K_KT] * (emax - lb * inv_e0) <= eeff:
                            sbt = lb
                        else:
                            omega = math.atan2(en, sqa * eshear)
                            frac = math.pow(omega * _TWO_OVER_PI, k[K_NT])
                            h0 = k[K_HS_ALPHA] + (ht - k[K_HS_ALPHA]) * frac
                            sbt = s0 * math.exp(-h0 * inv_s0 * xs)
                            kt_off = k[K_KT] * (emax - sbt * inv_e0) > eeff
                            if kt_off:
                                sbt = 0.0
                    else:
                        sbt = s0   # kt (ε_max − σ0/E0) ≤ 0 < ε: kt cannot act
                    on_boundary = s_trial > sbt
                    s = sbt if on_boundary else s_trial
                f = s * inv_e
                sn = f * en
                sm = alpha * f * em
                sl = alpha * f * el
                # w = ℓ ‖(ε_N − σ_N/E0, ε_M − σ_M/E_T, ε_L − σ_L/E_T)‖ = ℓ |1 − f/E0| ‖ε‖ here
                crack = ell * abs(1.0 - f * inv_e0) * math.sqrt(en * en + em * em + el * el)

                if want_tangent:
                    gn = en * inv_e
                    gm = alpha * em * inv_e
                    gl = alpha * el * inv_e
                    dsn = 0.0
                    dsm = 0.0
                    dsl = 0.0
                    if on_boundary:
                        if not kt_off:
                            # dσ0/dω by implicit differentiation of a σ² + b σ − 1 = 0
                            da = -2.0 * k[K_ALPHA_SS2] * sin_w * cos_w
                            db = cos_w * inv_st
                            ds0 = -(da * s0 * s0 + db * s0) / root
                            if xs > 0.0:
                                kk = h0 / s0
                                dh0 = 0.0
                                if omega > 0.0:
                                    dh0 = (ht - k[K_HS_ALPHA]) * k[K_NT] * frac / omega
                                dkk = (dh0 * s0 - h0 * ds0) / (s0 * s0)
                                dsbt_dw = sbt * (ds0 / s0 - dkk * xs + kk * ds0 / e0)
                                dsbt_demax = -sbt * kk
                            else:
                                dsbt_dw = ds0
                                dsbt_demax = 0.0
                            # ∇ω (0 at ε_T = 0: symmetric subgradient of the cone point)
                            dwn = 0.0
                            dwm = 0.0
                            dwl = 0.0
                            if eshear > 0.0:
                                ee2 = eeff * eeff
                                dwn = sqa * eshear / ee2
                                dwm = -sqa * en * em / (eshear * ee2)
                                dwl = -sqa * en * el / (eshear * ee2)
                            # ∇ε_max (only the active maxima move)
                            gmn = (en if act_n else 0.0) / emax
                            gmm = (alpha * em if act_t else 0.0) / emax
                            gml = (alpha * el if act_t else 0.0) / emax
                            dsn = dsbt_dw * dwn + dsbt_demax * gmn
                            dsm = dsbt_dw * dwm + dsbt_demax * gmm
                            dsl = dsbt_dw * dwl + dsbt_demax * gml
                    elif not clipped_zero:
                        dsn = e0 * gn
                        dsm = e0 * gm
                        dsl = e0 * gl
                    # σ = s g(ε), g = ∇ε = P ε/ε, ∂g/∂ε = (P − g gᵀ)/ε, P = diag(1, α, α)
                    dnn = gn * dsn + f * (1.0 - gn * gn)
                    dnm = gn * dsm - f * gn * gm
                    dnl = gn * dsl - f * gn * gl
                    dmn = gm * dsn - f * gm * gn
                    dmm = gm * dsm + f * (alpha - gm * gm)
                    dml = gm * dsl - f * gm * gl
                    dln = gl * dsn - f * gl * gn
                    dlm = gl * dsm - f * gl * gm
                    dll = gl * dsl + f * (alpha - gl * gl)

            elif en < 0.0 or eshear > 0.0:
                # ============ COMPRESSION (docs/facet_law.md, 'Pore collapse (compression)') ============
                sc0 = k[K_SIGMA_C0]
                enc = e0 if sn_o > -sc0 else k[K_ED]
                sn_trial = sn_o + enc * (en - en_o)
                dsn_den = 0.0
                dsn_dev = 0.0
                if sn_trial > 0.0:
                    sn = 0.0
                elif sn_trial >= -sc0:  # σ_bc ≥ σc0: the boundary cannot be active
                    sn = sn_trial
                    dsn_den = enc
                else:
                    beta = k[K_BETA]
                    ed_ = en - ev                # ε_D
                    y = -(ev + beta * ed_)       # −ε_DV
                    eps_c0 = k[K_EPS_C0]
                    eps_c1 = k[K_EPS_C1]
                    hc0 = k[K_HC0]
                    hc1 = k[K_HC1]
                    hc = hc0
                    qq = 1.0
                    u = 0.0
                    rden = 1.0
                    sc1 = sc0
                    region = 0
                    if y <= eps_c0:
                        sbc = sc0
                    else:
                        ev0 = k[K_EPS_V0]
                        rden = ev0 - ev if ev <= 0.0 else ev0
                        u = abs(ed_) / rden - k[K_KC1]     # r_DV − κc1
                        if u > 0.0:
                            qq = 1.0 + k[K_KC2] * u
                            hc = (hc0 - hc1) / qq + hc1
                        if y <= eps_c1:
                            sbc = sc0 + (y - eps_c0) * hc
                            region = 1
                        else:
                            sc1 = sc0 + (eps_c1 - eps_c0) * hc
                            sbc = sc1 * math.exp((y - eps_c1) * hc / sc1)
                            region = 2
                    if sn_trial < -sbc:
                        sn = -sbc
                        if want_tangent and region > 0:
                            if region == 1:
                                dsbc_dy = hc
                                dsbc_dh = y - eps_c0
                            else:
                                dsbc_dy = sbc * hc / sc1
                                dsbc_dh = sbc * ((eps_c1 - eps_c0) / sc1
                                                 + (y - eps_c1) * sc0 / (sc1 * sc1))
                            dhc_dr = 0.0
                            if u > 0.0:
                                dhc_dr = -(hc0 - hc1) * k[K_KC2] / (qq * qq)
                            sgn = 1.0 if ed_ > 0.0 else (-1.0 if ed_ < 0.0 else 0.0)
                            dr_ded = sgn / rden
                            dr_dev = abs(ed_) / (rden * rden) if ev <= 0.0 else 0.0
                            dhc_den = dhc_dr * dr_ded
                            dhc_dev = dhc_dr * (dr_dev - dr_ded)
                            dsn_den = -(dsbc_dy * (-beta) + dsbc_dh * dhc_den)
                            dsn_dev = -(dsbc_dy * (beta - 1.0) + dsbc_dh * dhc_dev)
                    else:
                        sn = sn_trial
                        dsn_den = enc

                # ===== SHEAR / FRICTION (docs/facet_law.md, 'Friction (shear under compression)') =====
                tm = sm_o + et_mod * (em - em_o)
                tl = sl_o + et_mod * (el - el_o)
                tt = math.sqrt(tm * tm + tl * tl)
                ss = k[K_SIGMA_S]
                hs = k[K_HS]
                dss_demax = 0.0
                emax = 0.0
                if hs > 0.0:  # cohesion degradation by the tensile history (Abaqus user element)
                    emax = math.sqrt(enmax * enmax + alpha * etmax * etmax)
                    z = emax / sqa - k[K_SS_ET]
                    if z > 0.0:
                        ss = ss * math.exp(-hs * z / k[K_SIGMA_S])
                        dss_demax = -ss * hs / (k[K_SIGMA_S] * sqa)
                sliding = False
                sbs = ss
                if tt > ss:  # σ_bs ≥ cohesion for σ_N ≤ 0: only then can the boundary be active
                    sbs = ss - k[K_MU_INF] * sn - k[K_MU_SN0] * math.expm1(sn / k[K_SIGMA_N0])
                    if sbs < 0.0:
                        sbs = 0.0
                    sliding = tt > sbs
                if sliding:
                    scale = sbs / tt
                    sm = scale * tm
                    sl = scale * tl
                else:
                    sm = tm
                    sl = tl

                if want_tangent:
                    dnn = dsn_den
                    vn = dsn_dev
                    if sliding:
                        nm = tm / tt
                        nl = tl / tt
                        dsbs_dsn = -k[K_MU_INF] - k[K_MU_SN0] / k[K_SIGMA_N0] * math.exp(
                            sn / k[K_SIGMA_N0])
                        gen = 0.0
                        gem = 0.0
                        gel = 0.0
                        if dss_demax != 0.0 and emax > 0.0:
                            gen = dss_demax * (en if act_n else 0.0) / emax
                            gem = dss_demax * (alpha * em if act_t else 0.0) / emax
                            gel = dss_demax * (alpha * el if act_t else 0.0) / emax
                        dsbs_den = dsbs_dsn * dsn_den + gen
                        dsbs_dev = dsbs_dsn * dsn_dev
                        kk = sbs * et_mod / tt
                        dmn = nm * dsbs_den
                        dmm = kk * (1.0 - nm * nm) + nm * gem
                        dml = -kk * nm * nl + nm * gel
                        dln = nl * dsbs_den
                        dlm = -kk * nm * nl + nl * gem
                        dll = kk * (1.0 - nl * nl) + nl * gel
                        vm = nm * dsbs_dev
                        vl = nl * dsbs_dev
                    else:
                        dmm = et_mod
                        dll = et_mod
            # else: ε_eff = 0 → σ = 0 ('Update algorithm')

            # ---- step 19 energies, step 20 store ---------------------------------------------
            work = work_o + 0.5 * la * ((sn_o + sn) * (en - en_o) + (sm_o + sm) * (em - em_o)
                                        + (sl_o + sl) * (el - el_o))
            new_strain[i, I_N] = en
            new_strain[i, I_M] = em
            new_strain[i, I_L] = el
            new_stress[i, I_N] = sn
            new_stress[i, I_M] = sm
            new_stress[i, I_L] = sl
            new_max_normal_strain[i] = enmax
            new_max_shear_strain[i] = etmax
            new_internal_work[i] = work
            new_dissipated_energy[i] = work - 0.5 * la * k[K_INV_E0] * (
                sn * sn + (sm * sm + sl * sl) * k[K_INV_ALPHA])
            new_crack_opening[i] = crack
            if want_tangent:
                tangent[i, I_N, I_N] = dnn
                tangent[i, I_N, I_M] = dnm
                tangent[i, I_N, I_L] = dnl
                tangent[i, I_M, I_N] = dmn
                tangent[i, I_M, I_M] = dmm
                tangent[i, I_M, I_L] = dml
                tangent[i, I_L, I_N] = dln
                tangent[i, I_L, I_M] = dlm
                tangent[i, I_L, I_L] = dll
                dstress_dvol[i, I_N] = vn
                dstress_dvol[i, I_M] = vm
                dstress_dvol[i, I_L] = vl

    return numba.njit(cache=True, error_model="numpy")(kernel)


_kernel_stress = _make_kernel(False)
_kernel_tangent = _make_kernel(True)


@numba.njit(cache=True, error_model="numpy")
def update_facets(params, strain_new, volumetric_strain, length, area,
                  old_strain, old_stress, old_max_normal_strain, old_max_shear_strain,
                  old_internal_work,
                  new_strain, new_stress, new_max_normal_strain, new_max_shear_strain,
                  new_internal_work, new_dissipated_energy, new_crack_opening):
    """Strain-driven update of F facets (docs/facet_law.md, 'Update algorithm'), pure: reads
    ``old_*``, writes ``new_*``.

    For each facet all old values are read before any new value is written, so the ``new_*``
    arrays may be the ``old_*`` arrays (in-place update).

    Args:
        params: (N_PARAMS,) flat material vector (``FacetMaterial.to_array()``).
        strain_new: (F, 3) current total strains [ε_N, ε_M, ε_L].
        volumetric_strain: (F,) ε_V of each facet's tet (docs/facet_law.md, 'Volumetric strain').
        length: (F,) edge lengths ℓ, mm.
        area: (F,) projected facet areas A, mm².
        old_strain, old_stress: (F, 3) committed strains (–) and stresses (MPa).
        old_max_normal_strain, old_max_shear_strain: (F,) committed ε_N^max, ε_T^max.
        old_internal_work: (F,) committed internal work, N·mm.
        new_strain, new_stress: (F, 3) outputs (strain is copied from ``strain_new``).
        new_max_normal_strain, new_max_shear_strain, new_internal_work,
        new_dissipated_energy, new_crack_opening: (F,) outputs (N·mm, mm).
    """
    _kernel_stress(params, strain_new, volumetric_strain, length, area,
                   old_strain, old_stress, old_max_normal_strain, old_max_shear_strain,
                   old_internal_work,
                   new_strain, new_stress, new_max_normal_strain, new_max_shear_strain,
                   new_internal_work, new_dissipated_energy, new_crack_opening,
                   np.empty((0, 3, 3)), np.empty((0, 3)))


@numba.njit(cache=True, error_model="numpy")
def update_facets_tangent(params, strain_new, volumetric_strain, length, area,
                          old_strain, old_stress, old_max_normal_strain, old_max_shear_strain,
                          old_internal_work,
                          new_strain, new_stress, new_max_normal_strain, new_max_shear_strain,
                          new_internal_work, new_dissipated_energy, new_crack_opening,
                          tangent, dstress_dvol):
    """Same update as :func:`update_facets` plus the algorithmic tangent of this step.

    Extra outputs:
        tangent: (F, 3, 3) D[a, b] = ∂σ_a/∂ε_b (MPa) of the map ε_new → σ_new at fixed old
            state and ε_V; rows/columns indexed by ``I_N, I_M, I_L``.
        dstress_dvol: (F, 3) ∂σ_a/∂ε_V (MPa), non-zero only on the compressive boundary and
            (through σ_bs(σ_N)) when sliding on the friction boundary.
    At kinks (branch switches) the derivative of the branch actually taken is returned; at
    ε_T = 0 on the tensile boundary the symmetric (zero) derivative of ω is used.
    """
    _kernel_tangent(params, strain_new, volumetric_strain, length, area,
                    old_strain, old_stress, old_max_normal_strain, old_max_shear_strain,
                    old_internal_work,
                    new_strain, new_stress, new_max_normal_strain, new_max_shear_strain,
                    new_internal_work, new_dissipated_energy, new_crack_opening,
                    tangent, dstress_dvol)


# ----------------------------------------------------------------------------------------------
# Python wrappers
# ----------------------------------------------------------------------------------------------

def _params_of(material) -> np.ndarray:
    if isinstance(material, FacetMaterial):
        return material.to_array()
    p = np.ascontiguousarray(material, dtype=np.float64)
    if p.shape != (N_PARAMS,):
        raise InputError(f"material_array must have shape ({N_PARAMS},) "
                         f"(FacetMaterial.to_array()), got {p.shape}")
    return p


def _check_inputs(strain_new, volumetric_strain, length, area, old, out):
    if not isinstance(strain_new, np.ndarray) or strain_new.ndim != 2 \
            or strain_new.shape[1] != 3:
        raise InputError(f"strain_new must have shape (F, 3), got "
                         f"{getattr(strain_new, 'shape', None)}")
    n = strain_new.shape[0]
    arrays = {"strain_new": strain_new, "volumetric_strain": volumetric_strain,
              "length": length, "area": area}
    for name, a in arrays.items():
        shape = (n, 3) if name == "strain_new" else (n,)
        if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64 \
                or not a.flags.c_contiguous:
            raise InputError(f"{name} must be a C-contiguous float64 array of shape {shape}, "
                             f"got {getattr(a, 'shape', None)} {getattr(a, 'dtype', None)}")
    old.check(n)
    out.check(n)


def update(material_array, strain_new, volumetric_strain, length, area, old: FacetState,
           out: FacetState) -> FacetState:
    """Update all facets from the committed state ``old`` into ``out`` (docs/facet_law.md, 'Update
    algorithm').

    Args:
        material_array: (N_PARAMS,) ``FacetMaterial.to_array()`` (a FacetMaterial is accepted).
        strain_new: (F, 3) float64 current total strains [ε_N, ε_M, ε_L].
        volumetric_strain: (F,) float64 ε_V of each facet's tet.
        length: (F,) float64 edge lengths ℓ, mm.
        area: (F,) float64 projected facet areas A, mm².
        old: committed state (read only).
        out: trial state (overwritten; may be ``old`` itself for an in-place update).

    Returns:
        ``out``.
    """
    p = _params_of(material_array)
    _check_inputs(strain_new, volumetric_strain, length, area, old, out)
    update_facets(p, strain_new, volumetric_strain, length, area,
                  old.strain, old.stress, old.max_normal_strain, old.max_shear_strain,
                  old.internal_work,
                  out.strain, out.stress, out.max_normal_strain, out.max_shear_strain,
                  out.internal_work, out.dissipated_energy, out.crack_opening)
    return out


def update_with_tangent(material_array, strain_new, volumetric_strain, length, area,
                        old: FacetState, out: FacetState, tangent=None, dstress_dvol=None):
    """:func:`update` plus the algorithmic tangent (for implicit Newton solvers).

    Args:
        material_array, strain_new, volumetric_strain, length, area, old, out: as in
            :func:`update`.
        tangent: optional (F, 3, 3) float64 output buffer for D = ∂σ/∂ε, MPa.
        dstress_dvol: optional (F, 3) float64 output buffer for ∂σ/∂ε_V, MPa.

    Returns:
        ``(tangent, dstress_dvol)``; ``out`` holds the updated state.
    """
    p = _params_of(material_array)
    _check_inputs(strain_new, volumetric_strain, length, area, old, out)
    n = strain_new.shape[0]
    if tangent is None:
        tangent = np.zeros((n, 3, 3))
    if dstress_dvol is None:
        dstress_dvol = np.zeros((n, 3))
    for name, a, shape in (("tangent", tangent, (n, 3, 3)),
                           ("dstress_dvol", dstress_dvol, (n, 3))):
        if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64 \
                or not a.flags.c_contiguous:
            raise InputError(f"{name} must be a C-contiguous float64 array of shape {shape}")
    update_facets_tangent(p, strain_new, volumetric_strain, length, area,
                          old.strain, old.stress, old.max_normal_strain, old.max_shear_strain,
                          old.internal_work,
                          out.strain, out.stress, out.max_normal_strain, out.max_shear_strain,
                          out.internal_work, out.dissipated_energy, out.crack_opening,
                          tangent, dstress_dvol)
    return tangent, dstress_dvol


def facet_damage(strain, stress, normal_modulus: float, shear_normal_coupling: float) -> np.ndarray:
    """Secant damage of every facet, ``d = 1 − σ / (E0 ε)`` clipped to [0, 1] (output only).

    ε = √(ε_N² + α ε_T²) and σ = √(σ_N² + (σ_M² + σ_L²)/α) are the effective strain and stress
    of the law (see the legend above); d = 0 where ε ≤ 1e-14 (undeformed facets). An elastic
    facet has σ = E0 ε, i.e. d = 0; a fully open crack d = 1.

    Args:
        strain: (F, 3) facet strains (ε_N, ε_M, ε_L).
        stress: (F, 3) facet stresses (σ_N, σ_M, σ_L), MPa.
        normal_modulus: E0, MPa.
        shear_normal_coupling: α (–).

    Returns:
        (F,) float64 damage.
    """
    st = np.asarray(strain, dtype=np.float64)
    sg = np.asarray(stress, dtype=np.float64)
    e0, alpha = float(normal_modulus), float(shear_normal_coupling)
    eps_eff = np.sqrt(st[:, 0] ** 2 + alpha * (st[:, 1] ** 2 + st[:, 2] ** 2))
    sig_eff = np.sqrt(sg[:, 0] ** 2 + (sg[:, 1] ** 2 + sg[:, 2] ** 2) / alpha)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(eps_eff > 1e-14, np.clip(1.0 - sig_eff / (e0 * eps_eff), 0.0, 1.0), 0.0)
