# SPDX-License-Identifier: MIT
"""Facet-law driver of the implicit RVE: the LDPM update with a split at ε_N = 0, and its tangent.

Owns how the RVE calls the facet law of ``hcg_fe2.ldpm.facet_law`` over one (large, implicit)
increment. The law is incremental (docs/facet_law.md, 'Update algorithm'): the tensile branch
integrates the effective
stress from the stored state, the compressive branch the normal stress
``σ_N = σ_N_old + E0 (ε_N − ε_N_old)``. Over the tiny steps of an explicit code a facet that
closes a crack reaches ε_N = 0 with σ_N ≈ 0; over one large implicit step from an open, damaged
state (ε_N_old > 0) to ε_N < 0 the compressive predictor starts from the old open strain, so σ_N
*jumps* at ε_N = 0 (by ≈ −E0 ε_N_old; likewise in the other direction for facets that were
sliding). The RVE residual is then discontinuous and no Newton-type iteration converges.

Remedy (this module): a facet whose increment crosses the branch boundary (ε_N_old > 0 ≥ ε_N,
or ε_N_old < 0 < ε_N) is integrated in two stages along the straight strain path of the
increment, split where ε_N = 0 (end of stage 1 on the side it starts from: ε_N = 0⁺ after
tension, 0 after compression), exactly as a small-step integration passes through that point.
This makes the facet response continuous in the new strain (and equal to the one-stage update
for all other facets, bit for bit). The tangent of the two-stage map (which also moves the
split point) is taken by central differences on those few facets (step ``1e-6·‖ε‖``, relative
accuracy ≈ 1e-10 away from kinks); all other facets use the analytic tangent of the law.

ε_V is not stored in the facet state, so both stages use the new ε_V (it only enters the
compressive boundary σ_bc ≥ σc0, which a facet near ε_N = 0 does not reach).
"""
from __future__ import annotations

import numpy as np

from hcg_fe2.ldpm.facet_law import FacetState, update_facets, update_facets_tangent

#: ε_N at the end of stage 1 of a facet that leaves the tensile branch (the limit ε_N → 0⁺).
TENSILE_SIDE_ZERO = 1e-300

#: Relative step of the central differences of the two-stage map.
FD_RELATIVE_STEP = 1e-6


def _call(params, strain, eps_v, length, area, old: FacetState, out: FacetState, tangent=None,
          dstress_dvol=None) -> None:
    args = (params, strain, eps_v, length, area, old.strain, old.stress, old.max_normal_strain,
            old.max_shear_strain, old.internal_work, out.strain, out.stress, out.max_normal_strain,
            out.max_shear_strain, out.internal_work, out.dissipated_energy, out.crack_opening)
    if tangent is None:
        update_facets(*args)
    else:
        update_facets_tangent(*args, tangent, dstress_dvol)


_FIELDS = ("strain", "stress", "max_normal_strain", "max_shear_strain", "internal_work",
           "dissipated_energy", "crack_opening")


def _subset(state: FacetState, idx) -> FacetState:
    return FacetState(**{name: np.ascontiguousarray(getattr(state, name)[idx])
                         for name in ("strain", "stress", "max_normal_strain", "max_shear_strain",
                                      "internal_work", "dissipated_energy", "crack_opening")})


def _split_update(params, old: FacetState, strain, eps_v, length, area) -> FacetState:
    """Update of a facet subset: two stages (old → split point → strain) where the increment
    crosses ε_N = 0, one stage elsewhere."""
    n = strain.shape[0]
    final = FacetState.zeros(n)
    _call(params, strain, eps_v, length, area, old, final)
    idx = crossing_facets(old.strain, strain)
    if idx.size == 0:
        return final
    o = _subset(old, idx)
    s = np.ascontiguousarray(strain[idx])
    ev = np.ascontiguousarray(eps_v[idx])
    ell = np.ascontiguousarray(length[idx])
    a = np.ascontiguousarray(area[idx])
    en_o = o.strain[:, 0]
    t = en_o / (en_o - s[:, 0])
    mid = np.ascontiguousarray(o.strain + t[:, None] * (s - o.strain))
    mid[:, 0] = np.where(en_o > 0.0, TENSILE_SIDE_ZERO, 0.0)
    stage1 = FacetState.zeros(idx.size)
    _call(params, mid, ev, ell, a, o, stage1)
    stage2 = FacetState.zeros(idx.size)
    _call(params, s, ev, ell, a, stage1, stage2)
    for name in _FIELDS:
        getattr(final, name)[idx] = getattr(stage2, name)
    return final


def branch_jump(params, old: FacetState, strain, eps_v, length, area) -> np.ndarray:
    """|σ(0⁺) − σ(0⁻)| (MPa) of facets at their current shear strains: the jump of the law at
    ε_N = 0 from ``old`` (facet subset arrays)."""
    s = np.ascontiguousarray(strain, dtype=np.float64).copy()
    s[:, 0] = TENSILE_SIDE_ZERO
    plus = _split_update(params, old, s, eps_v, length, area).stress
    s[:, 0] = 0.0
    minus = _split_update(params, old, s, eps_v, length, area).stress
    return np.max(np.abs(plus - minus), axis=1)


def crossing_facets(old_strain, strain) -> np.ndarray:
    """Ids of the facets whose increment crosses the tensile/compressive branch boundary."""
    en_o = old_strain[:, 0]
    en_n = strain[:, 0]
    return np.nonzero(((en_o > 0.0) & (en_n <= 0.0)) | ((en_o < 0.0) & (en_n > 0.0)))[0]


def update_rve_facets(params, strain, eps_v, length, area, old: FacetState, out: FacetState,
                      tangent=None, dstress_dvol=None, clamp=None) -> int:
    """Update all facets from ``old`` into ``out``, splitting increments that cross ε_N = 0.

    ``clamp`` (F,) bool marks facets held on the compressive branch: their ε_N > 0 is replaced
    by 0 for the law (the stored strain keeps the true value, ∂σ/∂ε_N = 0). The solver sets it
    for facets that toggle between the branches during the iterations: where a facet that slid
    in compression enters the tensile branch, the law's shear stress turns from the slip
    direction to the strain direction, a jump that no iteration can resolve; held at ε_N = 0
    the facet carries its frictional shear (σ_N = 0), and it enters the tensile branch in the
    next increment, from the committed state, continuously.

    Args:
        params: (N_PARAMS,) ``FacetMaterial.to_array()``.
        strain: (F, 3) new total facet strains.
        eps_v: (F,) ε_V of each facet's tet.
        length, area: (F,) ℓ (mm), A (mm²).
        old: state at the start of the increment (read only; must not be ``out``).
        out: state written.
        tangent: optional (F, 3, 3) output ∂σ/∂ε (MPa); then ``dstress_dvol`` (F, 3) too.

    Returns:
        Number of facets integrated in two stages.
    """
    held = None
    if clamp is not None:
        held = np.nonzero(clamp & (strain[:, 0] > 0.0))[0]
        if held.size:
            true_strain = strain
            strain = strain.copy()
            strain[held, 0] = 0.0
        else:
            held = None
    _call(params, strain, eps_v, length, area, old, out, tangent, dstress_dvol)
    idx = crossing_facets(old.strain, strain)
    if idx.size == 0:
        _restore(held, strain if held is None else true_strain, out, tangent)
        return 0
    sub_old = _subset(old, idx)
    s = np.ascontiguousarray(strain[idx])
    ev = np.ascontiguousarray(eps_v[idx])
    ell = np.ascontiguousarray(length[idx])
    a = np.ascontiguousarray(area[idx])
    final = _split_update(params, sub_old, s, ev, ell, a)
    for name in _FIELDS:
        getattr(out, name)[idx] = getattr(final, name)
    if tangent is not None:
        scale = np.maximum(np.maximum(np.linalg.norm(s, axis=1), np.linalg.norm(sub_old.strain, axis=1)), 1e-6)
        h = FD_RELATIVE_STEP * scale
        for c in range(4):                       # ε_N, ε_M, ε_L, then ε_V
            sp_, sm_ = s.copy(), s.copy()
            evp, evm = ev.copy(), ev.copy()
            if c < 3:
                sp_[:, c] += h
                sm_[:, c] -= h
            else:
                evp += h
                evm -= h
            fp = _split_update(params, sub_old, sp_, evp, ell, a).stress
            fm = _split_update(params, sub_old, sm_, evm, ell, a).stress
            d = (fp - fm) / (2.0 * h)[:, None]
            if c < 3:
                tangent[idx, :, c] = d
            else:
                dstress_dvol[idx, :] = d
    _restore(held, strain if held is None else true_strain, out, tangent)
    return int(idx.size)


def _restore(held, true_strain, out: FacetState, tangent) -> None:
    """Held facets: store the true ε_N, zero ∂σ/∂ε_N."""
    if held is None:
        return
    out.strain[held, 0] = true_strain[held, 0]
    if tangent is not None:
        tangent[held, :, 0] = 0.0
