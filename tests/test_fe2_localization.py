# SPDX-License-Identifier: MIT
"""Acoustic tensor indicator of loss of ellipticity (docs/fe2.md, "Localization indicator"):
exact values for isotropic and rank-one-softened tangents, and the RVE cell field."""
from __future__ import annotations

import numpy as np
import pytest

from hcg_fe2.fe2.analytic_materials import isotropic_tangent
from hcg_fe2.fe2.localization import acoustic_ratio, fourth_order, half_sphere_directions
from hcg_fe2.fe2.rve_material import RVELibrary, RVEMaterial
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.ldpm.material import get_material
from hcg_fe2.ldpm.mandel import mandel_dyads, mandel_from_tensor
from hcg_fe2.rve.spec import RVESpec

E, NU = 3.0e4, 0.2


def _lame(E, nu):
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def _isotropic(lam, mu):
    """Mandel tangent with Lamé constants λ, μ."""
    D = 2.0 * mu * np.eye(6)
    D[:3, :3] += lam
    return D


def test_isotropic_acoustic_determinant_is_mu2_lambda_plus_2mu():
    lam, mu = _lame(E, NU)
    n = half_sphere_directions(200)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0) and np.all(n[:, 2] > 0)
    Q = np.einsum("mj,ijkl,ml->mik", n, fourth_order(isotropic_tangent(E, NU)), n)
    assert np.abs(np.linalg.det(Q) / (mu ** 2 * (lam + 2 * mu)) - 1.0).max() < 1e-13
    # an isotropic tangent with other Lamé constants: the ratio is the same for every normal,
    # negative once λ' + 2μ' < 0 (ellipticity lost)
    C = _isotropic(lam, mu)
    for lam2, mu2 in ((0.5 * lam, 0.8 * mu), (-3.0 * mu, mu)):
        r, _ = acoustic_ratio(_isotropic(lam2, mu2), C)
        assert r[0] == pytest.approx(mu2 ** 2 * (lam2 + 2 * mu2) / (mu ** 2 * (lam + 2 * mu)), rel=1e-12)
    assert acoustic_ratio(_isotropic(-3.0 * mu, mu), C)[0][0] < 0


def test_rank_one_softening_loses_ellipticity_across_its_plane():
    """D = C − k (C m)⊗(C m)/(m·C·m), m = n0⊗n0: det Q(n0)/det Q_C(n0) = 1 − k exactly, the minimum."""
    C = isotropic_tangent(E, NU)
    n0 = np.array([1.0, 2.0, 2.0]) / 3.0
    m = mandel_from_tensor(np.outer(n0, n0))
    cm = C @ m
    dirs = np.vstack([n0, half_sphere_directions(400)])
    for k in (0.5, 1.3):
        r, normal = acoustic_ratio(C - k * np.outer(cm, cm) / (m @ cm), C, dirs)
        assert r[0] == pytest.approx(1.0 - k, rel=1e-12, abs=1e-14)
        assert np.allclose(normal[0], n0)


def test_rve_cell_field_is_one_while_elastic_and_drops_past_the_peak():
    spec = RVESpec(mix=get_mix("benchmark"), material=get_material("A"), box_length=48.0, seed=1,
                   realizations=1, solver={"backend": "superlu"})
    m = RVEMaterial(RVELibrary(spec), 2, np.array([0, 1]))
    ratios = []
    for e in np.r_[np.linspace(1e-5, 8e-5, 8), np.linspace(1.2e-4, 4e-4, 8)]:
        strain = np.zeros((1, 6))
        strain[0, 0] = e                       # point 1 is never evaluated: no RVE, ratio 1
        assert m.update(strain, points=np.array([0])).ok.all()
        m.advance()
        ratios.append(m.cell_fields()["rve_acoustic_ratio"].copy())
    ratios = np.array(ratios)
    print(f"\nacoustic ratio of the softening point: {ratios[0, 0]:.6f} (E11 = 1e-5) ... {ratios[-1, 0]:.4f} (4e-4)")
    assert np.all(ratios[:, 1] == 1.0)
    assert ratios[0, 0] == pytest.approx(1.0, abs=1e-8)       # elastic: the tangent is C_el
    assert ratios[-1, 0] < 0.0                               # past the peak in tension: localized


def test_mandel_dyads_are_the_mandel_vectors_of_d_otimes_d():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(5, 3))
    A = rng.normal(size=(3, 3))
    A = A + A.T
    N = mandel_dyads(d)
    assert np.abs(N - np.array([mandel_from_tensor(np.outer(v, v)) for v in d])).max() <= 1e-15 * np.abs(N).max()
    assert np.abs(N @ mandel_from_tensor(A) - np.einsum("ni,ij,nj->n", d, A, d)).max() <= 1e-13
