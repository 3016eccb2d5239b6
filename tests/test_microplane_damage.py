# SPDX-License-Identifier: MIT
"""MicroplaneDamage: the 21-direction formula, isotropic elasticity, the tangent, secant
unloading, tension-only damage and the match to the curve's peak."""
import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.analytic_materials import (MicroplaneDamage, RankineDamage, isotropic_tangent,
                                            microplane_directions, uniaxial_stress_path)

E, NU = 36000.0, 0.18
# a tension curve of the RVE's shape: elastic to 1e-4, hardening to its peak, then falling
CURVE_STRAIN = [1e-4, 1.6e-4, 2.6e-4, 3.5e-4, 6e-4]
CURVE_STRESS = [3.6, 4.2, 4.6, 3.5, 1.5]


def _double_factorial(k):
    return 1 if k <= 0 else k * _double_factorial(k - 2)


def test_directions_integrate_even_monomials_to_degree_eight_exactly():
    """Σ w x^2p y^2q z^2r equals the sphere mean (2p−1)!!(2q−1)!!(2r−1)!!/(2n+1)!!, n = p+q+r ≤ 4."""
    n, w = microplane_directions()
    assert n.shape == (21, 3) and np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-15)
    for p in range(5):
        for q in range(5 - p):
            for r in range(5 - p - q):
                exact = (_double_factorial(2 * p - 1) * _double_factorial(2 * q - 1) * _double_factorial(2 * r - 1)
                         / _double_factorial(2 * (p + q + r) + 1))
                got = float(np.sum(w * n[:, 0] ** (2 * p) * n[:, 1] ** (2 * q) * n[:, 2] ** (2 * r)))
                assert got == pytest.approx(exact, abs=1e-15), (p, q, r)


def test_elastic_tensor_is_the_isotropic_one():
    m = MicroplaneDamage(E, NU, CURVE_STRAIN, CURVE_STRESS, 1)
    assert np.max(np.abs(m.C - isotropic_tangent(E, NU))) <= 1e-12 * E
    eps = np.array([[0.5e-4, -0.2e-4, 0.1e-4, 0.3e-4, -0.2e-4, 0.1e-4]]) * 0.5     # below any damage
    r = m.update(eps)
    assert np.allclose(r.stress, eps @ m.C.T, rtol=0, atol=1e-12)


def test_tangent_matches_central_differences_on_loading_and_unloading():
    rng = np.random.default_rng(4)
    m = MicroplaneDamage(E, NU, CURVE_STRAIN, CURVE_STRESS, 4, strain_scale=0.7)
    eps = rng.normal(size=(4, 6)) * 1e-4
    eps[:, 0] += 4e-4
    m.update(eps)
    m.advance()
    for target in (1.1 * eps, 0.9 * eps):                # loading (planes grow), unloading (secant)
        T = m.update(target).tangent.reshape(4, 6, 6)
        h = 1e-10
        for j in range(6):
            d = np.zeros(6)
            d[j] = h
            fd = (m.update(target + d).stress - m.update(target - d).stress) / (2 * h)
            assert np.max(np.abs(fd - T[:, :, j])) <= 1e-7 * E


def test_unloads_along_its_secant_and_does_not_damage_in_compression():
    m = MicroplaneDamage(E, NU, CURVE_STRAIN, CURVE_STRESS, 1, strain_scale=0.7)
    eps = np.array([[5e-4, -1e-4, 0.5e-4, 0.0, 0.4e-4, 0.0]])
    s = m.update(eps).stress
    m.advance()
    assert np.max(m.cell_fields()["damage"]) > 0.5
    for lam in (0.75, 0.3, 0.0):
        assert np.allclose(m.update(lam * eps).stress, lam * s, rtol=0, atol=1e-12)
    c = MicroplaneDamage(E, NU, CURVE_STRAIN, CURVE_STRESS, 1)
    for e in (-1e-3, -5e-3):          # uniaxial compressive strain: every plane's ε_N ≤ 0
        eps = np.array([[e, 0, 0, 0, 0, 0.0]])
        assert np.allclose(c.update(eps).stress, eps @ c.C.T, rtol=1e-14, atol=0)
        c.advance()
    assert np.max(c.cell_fields()["damage"]) == 0.0


def test_matched_scale_gives_the_curves_peak_in_uniaxial_stress():
    m = MicroplaneDamage.matched(E, NU, CURVE_STRAIN, CURVE_STRESS, 1)
    fine = MicroplaneDamage(E, NU, CURVE_STRAIN, CURVE_STRESS, 1, strain_scale=m.strain_scale)
    s, lat = uniaxial_stress_path(fine, np.linspace(0.0, 1.2e-3, 1201)[1:])
    assert s.max() == pytest.approx(max(CURVE_STRESS), rel=2e-3)       # 1.5e-6 strain steps here, 9.8e-7 there
    assert 0.0 < m.strain_scale < 1.0                                  # the planes peak before the point does
    assert lat[0, 0] == pytest.approx(-NU * 1e-6, rel=1e-9)            # elastic: Poisson's contraction
    # the isotropic Rankine damage follows the curve itself in the same test
    s_r, _ = uniaxial_stress_path(RankineDamage(E, NU, CURVE_STRAIN, CURVE_STRESS, 1), [1.6e-4, 2.6e-4])
    assert np.allclose(s_r, [4.2, 4.6], rtol=1e-9)


def test_rejects_poisson_ratio_above_a_quarter():
    with pytest.raises(InputError, match="nu = 0.3 must be ≤ 0.25"):
        MicroplaneDamage(E, 0.3, CURVE_STRAIN, CURVE_STRESS, 1)
