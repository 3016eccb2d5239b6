# SPDX-License-Identifier: MIT
"""Tests of hcg_fe2.ldpm.material and hcg_fe2.ldpm.facet_law: facts of the LDPM facet law
(docs/facet_law.md: single-facet tension with its energy check, shear, hydrostatic compression),
kernel = pure-Python twin on random paths that visit
every branch, consistent tangent = central finite differences, material validation/presets."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm import facet_law as fl
from hcg_fe2.ldpm.facet_law import I_L, I_M, I_N, FacetState
from hcg_fe2.ldpm.material import (MATERIAL_PRESETS, N_PARAMS, P_E0, PARAM_FIELDS,
                                   TENSILE_LENGTH_GUARD, FacetMaterial, get_material)
from tests.twin_facet_law import BRANCHES, sigma0_printed, twin_point, twin_update, twin_zeros

SET_A = get_material("A")


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------

def run_path(material, strains, vol=None, length=10.0, area=1.0, state=None):
    """Drive F facets along strain paths (S, F, 3) (ε_V (S, F), default ε_V = ε_N).

    Returns (stress (S, F, 3), dissipated (S, F), crack (S, F), final state)."""
    strains = np.asarray(strains, dtype=np.float64)
    n_steps, n = strains.shape[:2]
    if vol is None:
        vol = strains[:, :, I_N]
    vol = np.asarray(vol, dtype=np.float64)
    p = material.to_array()
    ell = np.full(n, 1.0) * np.asarray(length, dtype=np.float64)
    a = np.full(n, 1.0) * np.asarray(area, dtype=np.float64)
    old = FacetState.zeros(n) if state is None else state
    new = old.copy()
    stress = np.zeros((n_steps, n, 3))
    diss = np.zeros((n_steps, n))
    crack = np.zeros((n_steps, n))
    for s in range(n_steps):
        fl.update(p, np.ascontiguousarray(strains[s]), np.ascontiguousarray(vol[s]), ell, a,
                  old, new)
        old.copy_from(new)
        stress[s] = new.stress
        diss[s] = new.dissipated_energy
        crack[s] = new.crack_opening
    return stress, diss, crack, old


def normal_path(values):
    """(S, 1, 3) path with ε_N = values, no shear."""
    v = np.asarray(values, dtype=np.float64)
    out = np.zeros((v.size, 1, 3))
    out[:, 0, I_N] = v
    return out


def tension_envelope(m, eps, ell):
    """Pure-tension boundary σt exp(−Ht⟨ε − ε0⟩/σt) for ℓ < χ ℓt (docs/facet_law.md, 'Fracture
    (tension and shear)')."""
    e0 = m.normal_modulus
    st = m.tensile_strength
    ht = 2.0 * e0 / (m.tensile_characteristic_length / ell - 1.0)
    return st * np.exp(-ht / st * np.maximum(eps - st / e0, 0.0))


# ----------------------------------------------------------------------------------------------
# pure tension (docs/facet_law.md, 'Fracture (tension and shear)', energy check)
# ----------------------------------------------------------------------------------------------

def test_pure_tension_peak_envelope_and_fracture_energy():
    m = SET_A
    e0, st = m.normal_modulus, m.tensile_strength
    eps0 = st / e0
    lengths = np.array([10.0, 25.0])
    rise = np.linspace(0.0, eps0, 101)[1:]          # last point exactly ε0
    h = eps0 / 50.0
    tail = eps0 + h * np.arange(1, int((0.02 - eps0) / h) + 1)
    eps = np.concatenate([rise, tail])
    path = np.repeat(normal_path(eps), 2, axis=1)
    stress, diss, crack, state = run_path(m, path, length=lengths, area=1.0)
    sn = stress[:, :, I_N]
    ipeak = rise.size - 1
    # peak σN = σt at ε = σt/E0, elastic before, softening after
    np.testing.assert_allclose(sn[ipeak], st, rtol=1e-6)
    np.testing.assert_allclose(sn[:ipeak + 1], e0 * rise[:, None] * np.ones((1, 2)), rtol=1e-12)
    assert np.all(sn.max(axis=0) <= st * (1 + 1e-12))
    assert np.all(sn[ipeak + 1] < sn[ipeak])
    # the softening branch is the exponential envelope with Ht(ℓ) = 2E0/(ℓt/ℓ − 1)
    for j, ell in enumerate(lengths):
        np.testing.assert_allclose(sn[ipeak:, j], tension_envelope(m, eps[ipeak:], ell),
                                   rtol=1e-10, atol=1e-12)
    # no shear stress, crack opening ℓ(ε − σ/E0)
    assert np.all(stress[:, :, I_M] == 0.0) and np.all(stress[:, :, I_L] == 0.0)
    np.testing.assert_allclose(crack[-1], lengths * (eps[-1] - sn[-1] / e0), rtol=1e-12)
    # dissipated energy per unit projected area = G_t = ℓt σt²/(2E0), independent of ℓ
    gt = m.fracture_energy
    assert sn[-1].max() < 1e-5 * st
    np.testing.assert_allclose(diss[-1] / 1.0, gt, rtol=1e-3)
    np.testing.assert_allclose(state.internal_work, gt, rtol=1e-3)


def test_long_edge_guard_reduces_strength_and_keeps_fracture_energy():
    m = SET_A
    e0 = m.normal_modulus
    ell = 600.0                                     # > χ ℓt = 495 mm
    chi, lt = TENSILE_LENGTH_GUARD, m.tensile_characteristic_length
    st_eff = m.tensile_strength * math.sqrt(chi * lt / ell)
    ht = 2.0 * e0 * chi / (1.0 - chi)
    eps0 = st_eff / e0
    decay = st_eff / ht
    rise = np.linspace(0.0, eps0, 51)[1:]
    tail = eps0 + decay / 100.0 * np.arange(1, 3001)
    eps = np.concatenate([rise, tail])
    stress, diss, _, _ = run_path(m, normal_path(eps), length=ell, area=2.0)
    sn = stress[:, 0, I_N]
    np.testing.assert_allclose(sn.max(), st_eff, rtol=1e-12)
    np.testing.assert_allclose(sn[rise.size:], st_eff * np.exp(-ht / st_eff * (tail - eps0)),
                               rtol=1e-9)
    np.testing.assert_allclose(diss[-1, 0] / 2.0, m.fracture_energy, rtol=1e-3)
    np.testing.assert_allclose(m.tensile_softening_modulus(ell), ht)


def test_tension_unloading_reloading_slope_e0_kt0():
    """kt = 0: unloading and reloading are incremental with slope E0 in effective quantities
    ('Fracture (tension and shear)', step 6) — not secant to the origin: after unloading to σ = 0 at ε_b the reloading
    restarts with slope E0 from ε_b, is capped by σ_bt(ε_max), then follows the envelope."""
    m = SET_A
    e0 = m.normal_modulus
    eps0 = m.tensile_strength / e0
    ell = 10.0
    load = np.linspace(0.0, 3.0 * eps0, 61)[1:]
    sa = tension_envelope(m, 3.0 * eps0, ell)
    ea = load[-1]
    d = sa / e0 / 20.0
    unload = ea - d * np.arange(1, 41)               # down to ε_b = ε_a − 2 σ_a/E0
    eb = unload[-1]
    reload = eb + d * np.arange(1, 61)               # up to ε_a + σ_a/E0
    eps = np.concatenate([load, unload, reload])
    stress, _, _, _ = run_path(m, normal_path(eps), length=ell)
    sn = stress[:, 0, I_N]
    i0 = load.size
    su = sn[i0 - 1:i0 + unload.size]                 # from (ε_a, σ_a) down to ε_b
    es = np.concatenate([[ea], unload])
    assert su[0] == pytest.approx(sa, rel=1e-12)
    slope = np.diff(su) / np.diff(es)
    np.testing.assert_allclose(slope[:19], e0, rtol=1e-9)   # σ_a − k E0 d > 0 for k < 20
    assert np.all(su[21:] == 0.0)                    # clipped to 0 while ε is still > 0
    assert unload.min() > 0.0
    sr = sn[i0 + unload.size:]
    expected = np.minimum(e0 * (reload - eb), sa)    # slope E0 from ε_b, cap σ_bt(ε_max)
    beyond = reload > ea
    np.testing.assert_allclose(sr[~beyond], expected[~beyond], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sr[beyond], tension_envelope(m, reload[beyond], ell),
                               rtol=1e-9)


def test_tension_unloading_kt1_removes_boundary_below_transition():
    m = SET_A.replace(tensile_unloading=1.0)
    e0 = m.normal_modulus
    eps0 = m.tensile_strength / e0
    ell = 10.0
    load = np.linspace(0.0, 3.0 * eps0, 61)[1:]
    ea = load[-1]
    sa = tension_envelope(m, ea, ell)
    d = sa / e0 / 20.0
    unload = ea - d * np.arange(1, 41)
    reload = unload[-1] + d * np.arange(1, 41)
    eps = np.concatenate([load, unload, reload])
    stress, _, _, _ = run_path(m, normal_path(eps), length=ell)
    sn = stress[:, 0, I_N]
    np.testing.assert_allclose(sn[:load.size], tension_envelope(m, load, ell) *
                               (load > eps0) + e0 * load * (load <= eps0), rtol=1e-9)
    e_tr = ea - sa / e0                              # kt (ε_max − σ_bt/E0)
    sr = sn[load.size + unload.size:]
    assert np.all(sr[reload < e_tr * (1 - 1e-9)] == 0.0)
    assert np.all(sr[reload > e_tr + 1.5 * d] > 0.0)
    assert sr.max() <= sa * (1 + 1e-12)


def test_proportional_peak_lies_on_parabola():
    """σ0(ω) of the kernel = the formula of docs/facet_law.md, 'Fracture (tension and shear)'; the
    peak point is on σT²/σs² + σN/σt = 1."""
    m = SET_A
    e0, alpha = m.normal_modulus, m.shear_normal_coupling
    st, ss = m.tensile_strength, m.shear_strength
    for omega in (0.05, 0.3, 0.7, 1.1, 1.5, 0.5 * math.pi):
        s0 = sigma0_printed(omega, st, m.shear_tensile_strength_ratio, alpha)
        e_peak = s0 / e0
        t = np.linspace(0.0, e_peak, 21)[1:]
        t = np.concatenate([t, e_peak * np.array([1.001, 1.01])])
        path = np.zeros((t.size, 1, 3))
        path[:, 0, I_N] = t * math.sin(omega)
        path[:, 0, I_M] = t * math.cos(omega) / math.sqrt(alpha)
        stress, _, _, _ = run_path(m, path, length=10.0)
        sn, sm = stress[19, 0, I_N], stress[19, 0, I_M]
        s_eff = math.sqrt(sn ** 2 + sm ** 2 / alpha)
        assert s_eff == pytest.approx(s0, rel=1e-12)
        assert sm ** 2 / ss ** 2 + sn / st == pytest.approx(1.0, rel=1e-11, abs=1e-11)
        s_next = np.sqrt(stress[20:, 0, I_N] ** 2 + stress[20:, 0, I_M] ** 2 / alpha)
        assert np.all(np.diff(np.concatenate([[s_eff], s_next])) < 0.0)


# ----------------------------------------------------------------------------------------------
# pure shear (docs/facet_law.md, 'Fracture (tension and shear)', step 2: perfectly plastic)
# ----------------------------------------------------------------------------------------------

def test_pure_shear_under_tiny_tension_is_perfectly_plastic():
    m = SET_A
    assert m.shear_softening_ratio == 0.0
    et = m.shear_modulus
    ss = m.shear_strength
    gam = np.linspace(0.0, 0.01, 2001)[1:]
    path = np.zeros((gam.size, 2, 3))
    path[:, 0, I_N] = 1e-14                          # tension branch, ω → 0
    path[:, 1, I_N] = 0.0                            # ε_N = 0: friction branch at σ_N = 0
    path[:, :, I_M] = gam[:, None]
    stress, _, _, _ = run_path(m, path, vol=np.zeros((gam.size, 2)), length=10.0)
    elastic = gam < ss / et * (1 - 1e-3)
    np.testing.assert_allclose(stress[elastic, :, I_M], et * gam[elastic, None] * np.ones(2),
                               rtol=1e-9)
    plateau = gam > 1.5 * ss / et
    # tension branch: σ_T = σ0(0) √α = σs, H0 = Ht (2ω/π)^nt → 0: plateau (ω ~ 1e-11 here)
    np.testing.assert_allclose(stress[plateau, 0, I_M], ss, rtol=1e-4)
    assert np.all(np.abs(stress[:, 0, I_N]) < 1e-6)
    # the friction branch at σ_N = 0 gives σ_bs(0) = σs exactly: the two limits meet
    np.testing.assert_allclose(stress[plateau, 1, I_M], ss, rtol=1e-12)
    assert np.all(stress[:, 1, I_N] == 0.0)
    assert np.all(stress[:, :, I_L] == 0.0)


# ----------------------------------------------------------------------------------------------
# compression (docs/facet_law.md, 'Pore collapse (compression)')
# ----------------------------------------------------------------------------------------------

def test_hydrostatic_compression_plateau_hardening_rehardening():
    m = SET_A
    e0 = m.normal_modulus
    sc0 = m.compressive_yield_stress
    ec0 = m.compressive_yield_strain
    ec1 = m.transitional_strain_ratio * ec0
    hc0 = m.initial_hardening_ratio * e0
    hc1 = m.final_hardening_ratio * e0
    t = ec0 / 100.0 * np.arange(1, 1201)             # up to 3 εc1
    # facet 0: ε_N = ε_V = −t (pure volumetric, ε_D = 0 ⇒ r_DV = 0 ⇒ H_c = H_c0)
    # facet 1: ε_N = −t, ε_V = −t/2 (r_DV = (t/2)/(εV0 + t/2) < κc1 ⇒ H_c = H_c0)
    # facet 2: ε_N = −t, ε_V = −t/4 (r_DV > κc1 ⇒ H_c from the formula)
    path = np.zeros((t.size, 3, 3))
    path[:, :, I_N] = -t[:, None]
    vol = -t[:, None] * np.array([1.0, 0.5, 0.25])
    stress, _, _, _ = run_path(m, path, vol=vol, length=10.0)
    sn = -stress[:, :, I_N]                          # positive magnitudes

    def bc(y, hc):
        sc1 = sc0 + (ec1 - ec0) * hc
        return np.where(y <= ec0, sc0, np.where(y <= ec1, sc0 + (y - ec0) * hc,
                                                sc1 * np.exp((y - ec1) * hc / sc1)))
    def clipped(bound):
        """|σ_N| of the law along the path: min(|σ_N^old| + E0 Δt, σ_bc(t))."""
        out = np.zeros_like(bound)
        prev, tprev = 0.0, 0.0
        for k in range(bound.size):
            prev = min(prev + e0 * (t[k] - tprev), bound[k])
            tprev = t[k]
            out[k] = prev
        return out

    # facet 0: elastic up to −ε_V = εc0, then σc0 + H_c0 (−ε_V − εc0), then exponential
    el = t < ec0 * (1 - 1e-9)
    np.testing.assert_allclose(sn[el, 0], e0 * t[el], rtol=1e-12)
    np.testing.assert_allclose(sn[:, 0], clipped(bc(t, hc0)), rtol=1e-10)
    lin = (t > ec0 * 1.01) & (t < ec1 * 0.99)
    np.testing.assert_allclose(np.diff(sn[lin, 0]) / np.diff(t[lin]), hc0, rtol=1e-8)
    sc1 = sc0 + (ec1 - ec0) * hc0
    # on the rehardening boundary while its slope σ_bc H_c0/σ_c1 is below E0; beyond
    # σ_bc = E0 σ_c1/H_c0 the boundary outruns the elastic predictor and σ_N is elastic
    ex = (t > ec1) & (sc1 * np.exp((t - ec1) * hc0 / sc1) < 0.99 * e0 * sc1 / hc0)
    assert ex.sum() > 300
    np.testing.assert_allclose(sn[ex, 0], sc1 * np.exp((t[ex] - ec1) * hc0 / sc1), rtol=1e-10)
    steep = sn[:, 0] > 1.01 * e0 * sc1 / hc0
    assert steep.sum() > 50
    np.testing.assert_allclose(np.diff(sn[steep, 0]) / np.diff(t[steep]), e0, rtol=1e-8)
    # facet 1: plateau σc0 for εc0 ≤ E0|ε_N|/E0 and −ε_V ≤ εc0, then linear in −ε_V
    y1 = t / 2.0
    np.testing.assert_allclose(sn[:, 1], clipped(bc(y1, hc0)), rtol=1e-10)
    assert np.all(sn[(t > ec0 * 1.01) & (y1 < ec0), 1] == sc0)
    hard = (y1 > ec0 * 1.01) & (y1 < ec1 * 0.99)
    np.testing.assert_allclose(sn[hard, 1], sc0 + (y1[hard] - ec0) * hc0, rtol=1e-10)
    # facet 2: H_c(r_DV) = (Hc0 − Hc1)/(1 + κc2⟨r_DV − κc1⟩) + Hc1
    y2 = t / 4.0
    ev0 = m.volumetric_strain_ratio * ec0
    r_dv = (0.75 * t) / (ev0 + y2)
    hc = (hc0 - hc1) / (1.0 + m.deviatoric_damage_parameter
                        * np.maximum(r_dv - m.deviatoric_strain_threshold_ratio, 0.0)) + hc1
    assert np.all(hc[y2 > ec0] < hc0)
    np.testing.assert_allclose(sn[:, 2], clipped(bc(y2, hc)), rtol=1e-10)
    hard = (y2 > ec0 * 1.01) & (y2 < ec1 * 0.99)
    assert hard.sum() > 100
    np.testing.assert_allclose(sn[hard, 2], sc0 + (y2[hard] - ec0) * hc[hard], rtol=1e-10)
    assert not np.any(stress[:, :, [I_M, I_L]])


@pytest.mark.parametrize("ed_ratio", [1.0, 1.81])
def test_compression_unloading_slope_densification(ed_ratio):
    m = SET_A.replace(densification_ratio=ed_ratio)
    e0 = m.normal_modulus
    ec0 = m.compressive_yield_strain
    ec1 = m.transitional_strain_ratio * ec0
    tu = 0.5 * (ec0 + ec1)
    t = np.concatenate([np.linspace(0.0, tu, 200)[1:], tu - 1e-4 * np.arange(1, 21)])
    stress, _, _, _ = run_path(m, normal_path(-t))   # hydrostatic ε_N = ε_V
    sn = stress[:, 0, I_N]
    iu = 198
    s_old = sn[iu:-1]
    slope = np.diff(sn[iu:]) / -np.diff(t[iu:])
    dens = s_old <= -m.compressive_yield_stress
    assert dens.sum() >= 2 and (~dens).sum() >= 2
    np.testing.assert_allclose(slope[dens], ed_ratio * e0, rtol=1e-9)
    np.testing.assert_allclose(slope[~dens], e0, rtol=1e-9)


# ----------------------------------------------------------------------------------------------
# friction (docs/facet_law.md, 'Friction (shear under compression)'): current σ_N in σ_bs
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mu_inf", [0.0, 0.1])
def test_friction_returns_to_boundary_with_current_normal_stress(mu_inf):
    m = SET_A.replace(asymptotic_friction=mu_inf)
    e0, et = m.normal_modulus, m.shear_modulus
    ss, mu0, sn0 = m.shear_strength, m.initial_friction, m.transitional_normal_stress

    def sbs(sn):
        return ss + (mu0 - mu_inf) * sn0 - mu_inf * sn - (mu0 - mu_inf) * sn0 * math.exp(sn / sn0)

    path = np.zeros((3, 1, 3))
    path[0, 0] = [-0.001, 0.008, 0.006]              # one step from the virgin state
    path[1, 0] = [-0.002, 0.012, 0.009]              # more compression and more shear
    path[2, 0] = [-0.002, 0.012 - 1e-3, 0.009]       # shear unloading: elastic
    stress, _, _, _ = run_path(m, path)
    s = stress[:, 0]
    for k, en in enumerate([-0.001, -0.002]):
        assert s[k, I_N] == pytest.approx(e0 * en, rel=1e-12)
        st_ = math.hypot(s[k, I_M], s[k, I_L])
        assert st_ == pytest.approx(sbs(s[k, I_N]), rel=1e-12)
        assert st_ > ss * 1.5                        # not σ_bs(σ_N_old) = σs of step 0
        assert s[k, I_M] / s[k, I_L] == pytest.approx(0.8 / 0.6, rel=1e-12)
    np.testing.assert_allclose(s[2, I_M], s[1, I_M] - et * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(s[2, I_L], s[1, I_L], rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# kernel = twin on random paths
# ----------------------------------------------------------------------------------------------

TEST_MATERIALS = {
    # every option switched on: kt, r_Hs, β, Ed, μ∞, and ℓt small enough for the ℓ ≥ χℓt guard
    "extras": SET_A.replace(tensile_characteristic_length=40.0, tensile_unloading=0.5,
                            shear_softening_ratio=0.05, volumetric_deviatoric_coupling=0.2,
                            densification_ratio=1.5, asymptotic_friction=0.1),
    "A": SET_A,
}


def random_paths(rng, n, steps):
    """Random-walk strain paths (steps, n, 3), ε_V (steps, n); a few facets pass through 0."""
    scale = 10 ** rng.uniform(-5.0, -2.7, size=(n, 1))
    bias = rng.normal(0.0, 1.0, size=(n, 3)) * scale * 0.5
    bias[:, I_N] -= np.abs(rng.normal(0.0, 1.0, n)) * scale[:, 0] * (rng.random(n) < 0.5)
    eps = np.cumsum(rng.normal(0.0, 1.0, size=(steps, n, 3)) * scale + bias, axis=0)
    w = rng.uniform(0.3, 1.2, n)
    vol = w * eps[:, :, I_N] + np.cumsum(rng.normal(0.0, 1.0, size=(steps, n))
                                         * scale[:, 0] * 0.5, axis=0)
    eps[steps // 2, :5] = 0.0                        # ε_eff = 0 branch
    return eps, vol


@pytest.fixture(scope="module")
def twin_runs():
    """Kernel and twin on the same random paths (both materials)."""
    rng = np.random.default_rng(20240611)
    runs = {}
    n, steps = 250, 50
    for name, m in TEST_MATERIALS.items():
        eps, vol = random_paths(rng, n, steps)
        ell = rng.uniform(5.0, 50.0, n)
        area = rng.uniform(1.0, 20.0, n)
        p, md = m.to_array(), m.to_dict()
        old, new = FacetState.zeros(n), FacetState.zeros(n)
        tw = twin_zeros(n)
        err = {}
        visited = {}
        for s in range(steps):
            e, v = np.ascontiguousarray(eps[s]), np.ascontiguousarray(vol[s])
            fl.update(p, e, v, ell, area, old, new)
            old.copy_from(new)
            tw, labels = twin_update(md, e, v, ell, area, tw)
            for lab in labels:
                for b in lab:
                    visited[b] = visited.get(b, 0) + 1
            for field, key, scale in (("stress", "stress", 1.0),
                                      ("max_normal_strain", "eNmax", 1e-6),
                                      ("max_shear_strain", "eTmax", 1e-6),
                                      ("internal_work", "work", 1.0),
                                      ("dissipated_energy", "dissipated", 1.0),
                                      ("crack_opening", "crack", 1e-4)):
                d = np.abs(getattr(new, field) - tw[key]) / (np.abs(tw[key]) + scale)
                err[field] = max(err.get(field, 0.0), float(d.max()))
        runs[name] = dict(err=err, visited=visited)
    return runs


def test_kernel_equals_twin_on_random_paths(twin_runs):
    for name, r in twin_runs.items():
        for field, e in r["err"].items():
            assert e < 1e-12, (name, field, e)


def test_random_paths_visit_every_branch(twin_runs):
    visited = {}
    for r in twin_runs.values():
        for b, c in r["visited"].items():
            visited[b] = visited.get(b, 0) + c
    missing = [b for b in BRANCHES if visited.get(b, 0) == 0]
    assert not missing, missing
    for b in ("tension_boundary", "tension_softened", "compression_yield_hardening",
              "compression_yield_rehardening", "friction_sliding", "densified"):
        assert visited[b] >= 50, (b, visited[b])


# ----------------------------------------------------------------------------------------------
# tangent = central finite differences
# ----------------------------------------------------------------------------------------------

def _twin_key(md, eps, ev, ell, area, old):
    """Branch signature of one facet step (labels + which history maxima move)."""
    _, lab = twin_point(md, eps, ev, ell, area, old)
    return (frozenset(lab), bool(eps[I_N] > old["eNmax"]),
            bool(math.hypot(eps[I_M], eps[I_L]) > old["eTmax"]))


TANGENT_BRANCHES = ("tension_elastic", "tension_boundary", "tension_softened",
                    "tension_long_edge", "compression_elastic", "compression_yield_plateau",
                    "compression_yield_hardening", "compression_yield_rehardening",
                    "compression_rdv_above_kc1", "densified", "friction_elastic",
                    "friction_sliding", "shear_cohesion_damaged")


def test_tangent_equals_central_finite_differences():
    rng = np.random.default_rng(7)
    n, steps, h = 150, 24, 2e-9
    worst = {}
    for name, m in TEST_MATERIALS.items():
        p, md = m.to_array(), m.to_dict()
        eps, vol = random_paths(rng, n, steps)
        ell = rng.uniform(5.0, 50.0, n)
        area = rng.uniform(1.0, 20.0, n)
        old, new, tmp = FacetState.zeros(n), FacetState.zeros(n), FacetState.zeros(n)
        for s in range(steps):
            e, v = np.ascontiguousarray(eps[s]), np.ascontiguousarray(vol[s])
            tan, dvol = fl.update_with_tangent(p, e, v, ell, area, old, new)
            ref = FacetState.zeros(n)
            fl.update(p, e, v, ell, area, old, ref)
            for f in ("strain", "stress", "max_normal_strain", "max_shear_strain",
                      "internal_work", "dissipated_energy", "crack_opening"):
                assert np.array_equal(getattr(ref, f), getattr(new, f)), f

            def stress_at(j, dh):
                e2, v2 = e.copy(), v.copy()
                if j < 3:
                    e2[:, j] += dh
                else:
                    v2 += dh
                fl.update(p, e2, v2, ell, area, old, tmp)
                return tmp.stress.copy()

            cols = []
            for j in range(4):
                d1 = (stress_at(j, h) - stress_at(j, -h)) / (2 * h)
                d2 = (stress_at(j, 2 * h) - stress_at(j, -2 * h)) / (4 * h)
                cols.append((4.0 * d1 - d2) / 3.0)          # Richardson: O(h⁴)
            d_fd = np.stack(cols[:3], axis=2)
            v_fd = cols[3]
            for i in range(0, n, 2):
                o = dict(strain=old.strain[i], stress=old.stress[i],
                         eNmax=float(old.max_normal_strain[i]),
                         eTmax=float(old.max_shear_strain[i]), work=float(old.internal_work[i]))
                key = _twin_key(md, e[i], float(v[i]), ell[i], area[i], o)
                smooth = True
                for j in range(4):
                    for dh in (2 * h, -2 * h):
                        e2, v2 = e[i].copy(), float(v[i])
                        if j < 3:
                            e2[j] += dh
                        else:
                            v2 += dh
                        if _twin_key(md, e2, v2, ell[i], area[i], o) != key:
                            smooth = False
                if not smooth:
                    continue
                scale = max(np.abs(tan[i]).max(), 1.0)
                err = max(np.abs(tan[i] - d_fd[i]).max(), np.abs(dvol[i] - v_fd[i]).max())
                err /= scale
                for b in key[0]:
                    w, c = worst.get(b, (0.0, 0))
                    worst[b] = (max(w, err), c + 1)
            old.copy_from(new)
    for b in TANGENT_BRANCHES:
        assert b in worst and worst[b][1] >= 5, (b, worst.get(b))
        assert worst[b][0] < 1e-6, (b, worst[b])


def test_tangent_virgin_elastic_and_dvol_zero_in_tension():
    m = SET_A
    p = m.to_array()
    n = 2
    e = np.array([[1e-6, 2e-6, -1e-6], [-1e-6, 2e-6, 3e-6]])
    old, new = FacetState.zeros(n), FacetState.zeros(n)
    tan, dvol = fl.update_with_tangent(p, e, np.zeros(n), np.full(n, 10.0), np.ones(n), old, new)
    for i in range(n):
        np.testing.assert_allclose(tan[i], np.diag([m.normal_modulus, m.shear_modulus,
                                                    m.shear_modulus]), rtol=1e-12, atol=1e-9)
    assert not dvol.any()


# ----------------------------------------------------------------------------------------------
# state record and wrapper
# ----------------------------------------------------------------------------------------------

def test_state_copy_commit_and_in_place_update():
    rng = np.random.default_rng(3)
    n = 40
    p = SET_A.to_array()
    e = rng.normal(0.0, 3e-4, (n, 3))
    v = rng.normal(0.0, 3e-4, n)
    ell, area = rng.uniform(5, 20, n), rng.uniform(1, 5, n)
    s0 = FacetState.zeros(n)
    s1 = FacetState.zeros(n)
    fl.update(p, e, v, ell, area, s0, s1)
    assert not s0.stress.any()                         # pure: old untouched
    snapshot = s1.copy()
    fl.update(p, 2 * e, v, ell, area, s1, s0)          # out-of-place
    in_place = snapshot.copy()
    fl.update(p, 2 * e, v, ell, area, in_place, in_place)
    for f in ("strain", "stress", "max_normal_strain", "max_shear_strain", "internal_work",
              "dissipated_energy", "crack_opening"):
        assert np.array_equal(getattr(s0, f), getattr(in_place, f)), f
        assert np.array_equal(getattr(s1, f), getattr(snapshot, f)), f
    s1.copy_from(s0)
    assert np.array_equal(s1.stress, s0.stress) and s1.stress is not s0.stress
    assert FacetState.zeros(0).n_facets == 0


def test_wrapper_rejects_bad_inputs():
    n = 3
    st = FacetState.zeros(n)
    good = dict(strain_new=np.zeros((n, 3)), volumetric_strain=np.zeros(n),
                length=np.ones(n), area=np.ones(n))
    p = SET_A.to_array()
    fl.update(SET_A, *good.values(), st, FacetState.zeros(n))      # FacetMaterial accepted
    with pytest.raises(InputError, match="material_array"):
        fl.update(p[:-1], *good.values(), st, FacetState.zeros(n))
    for key, bad in (("strain_new", np.zeros((n, 2))), ("volumetric_strain", np.zeros(n + 1)),
                     ("length", np.ones(n, dtype=np.float32)), ("area", np.ones((n, 1)))):
        args = dict(good, **{key: bad})
        with pytest.raises(InputError, match=key):
            fl.update(p, *args.values(), st, FacetState.zeros(n))
    with pytest.raises(InputError, match="FacetState.strain"):
        fl.update(p, *good.values(), st, FacetState.zeros(n + 1))


# ----------------------------------------------------------------------------------------------
# material record
# ----------------------------------------------------------------------------------------------

BAD_VALUES = [
    ("density", -1.0), ("density", float("nan")), ("normal_modulus", 0.0),
    ("shear_normal_coupling", 0.0), ("shear_normal_coupling", 1.2),
    ("tensile_strength", -3.0), ("tensile_characteristic_length", 0.0),
    ("shear_tensile_strength_ratio", 0.0), ("softening_exponent", 0.0),
    ("compressive_yield_stress", -1.0), ("initial_hardening_ratio", 0.0),
    ("final_hardening_ratio", -0.1), ("final_hardening_ratio", 0.5),
    ("transitional_strain_ratio", 0.9), ("deviatoric_strain_threshold_ratio", -1.0),
    ("deviatoric_damage_parameter", -0.5), ("volumetric_strain_ratio", 0.0),
    ("volumetric_deviatoric_coupling", 1.5), ("densification_ratio", 0.0),
    ("initial_friction", -0.1), ("asymptotic_friction", 0.5), ("asymptotic_friction", -0.1),
    ("transitional_normal_stress", 0.0), ("tensile_unloading", 1.1),
    ("tensile_unloading", -0.1), ("shear_softening_ratio", -0.01),
    ("normal_modulus", "stiff"),
]


@pytest.mark.parametrize("field,value", BAD_VALUES)
def test_material_bad_field_names_the_field(field, value):
    with pytest.raises(InputError, match=field):
        SET_A.replace(**{field: value})


def test_material_presets_and_derived_constants():
    assert set(MATERIAL_PRESETS) == {"A", "benchmark", "B", "C", "D", "E", "C30", "C35", "C40"}
    assert get_material("benchmark") is get_material("A") is get_material("a")
    a = SET_A
    assert abs(a.macroscopic_young_modulus - 39000.0) <= 10.0
    assert a.macroscopic_poisson_ratio == pytest.approx(0.1765, abs=5e-5)
    assert a.fracture_energy == pytest.approx(0.04908, rel=1e-3)
    assert a.shear_strength == pytest.approx(8.944)
    assert a.tensile_softening_modulus(10.0) == pytest.approx(2460.0, rel=1e-3)
    assert a.wave_speed == pytest.approx(math.sqrt(60273.0 / 2.338e-9))
    assert a.tensile_unloading == 0.0 and a.shear_softening_ratio == 0.0
    assert get_material("B").macroscopic_young_modulus == pytest.approx(28308, abs=2)
    assert get_material("D").macroscopic_young_modulus == pytest.approx(25000, abs=2)
    assert get_material("B").fracture_energy == pytest.approx(0.0223, abs=1e-4)
    e = get_material("E")
    assert (e.normal_modulus, e.shear_normal_coupling, e.deviatoric_strain_threshold_ratio) == \
        (30000.0, 0.2, 0.5)
    c40 = get_material("C40")
    assert (c40.normal_modulus, c40.tensile_characteristic_length, c40.compressive_yield_stress,
            c40.shear_tensile_strength_ratio, c40.softening_exponent) == (49958, 175, 150, 5.4,
                                                                           0.4)
    assert get_material("C35").tensile_strength == 2.9
    with pytest.raises(InputError, match="C30"):
        get_material("C25")


def test_material_array_dict_roundtrip():
    a = get_material("D")
    arr = a.to_array()
    assert arr.shape == (N_PARAMS,) and arr.dtype == np.float64
    assert P_E0 == 0 and arr[P_E0] == a.normal_modulus
    for idx, name in PARAM_FIELDS.items():
        assert arr[idx] == getattr(a, name)
    assert FacetMaterial.from_array(arr) == a
    assert FacetMaterial.from_dict(a.to_dict()) == a
    with pytest.raises(InputError, match="allowed: .*density"):
        FacetMaterial.from_dict(dict(a.to_dict(), youngs_modulus=1.0))
    d = a.to_dict()
    del d["tensile_strength"]
    with pytest.raises(InputError, match="tensile_strength"):
        FacetMaterial.from_dict(d)
    with pytest.raises(InputError, match="allowed"):
        a.replace(friction=0.3)
    b = a.replace(tensile_unloading=0.3)
    assert b.tensile_unloading == 0.3 and a.tensile_unloading == 0.0
    with pytest.raises(Exception):
        a.density = 1.0                                # frozen


def test_facet_damage_secant_definition():
    """facet_damage: 0 for undeformed and elastic facets, 1 − σN/(E0 εN) in pure tension."""
    m = get_material("A")
    e0, alpha = m.normal_modulus, m.shear_normal_coupling
    et = m.tensile_strength / e0                           # strain at the tensile strength
    path = np.zeros((40, 3, 3))
    path[:, 1, I_N] = np.linspace(0.0, 0.2 * et, 40)       # elastic
    path[:, 2, I_N] = np.linspace(0.0, 20.0 * et, 40)      # softened crack
    stress, _, _, state = run_path(m, path)
    d = fl.facet_damage(state.strain, state.stress, e0, alpha)
    assert d.shape == (3,) and d[0] == 0.0
    assert abs(d[1]) < 1e-12
    sn, en = state.stress[2, I_N], state.strain[2, I_N]
    assert 0.1 < d[2] < 1.0
    assert math.isclose(d[2], 1.0 - sn / (e0 * en), rel_tol=1e-12)
