# SPDX-License-Identifier: MIT
"""FixedSmearedCrack: the uniaxial curve of RankineDamage as a fixed smeared crack that keeps the
stiffness along and across its plane (the stress-locking probe of docs/fe2.md, "What the RVE's
crack keeps and the continuum's does not")."""
from __future__ import annotations

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.analytic_materials import FixedSmearedCrack, RankineDamage, crack_shear_projectors, isotropic_tangent
from hcg_fe2.ldpm.mandel import mandel_dyads

E, NU = 36000.0, 0.18
#: a tension curve like an RVE's: linear to 2.6 MPa, hardening to 3.6 MPa at 2.6e-4, softening
STRAIN = np.array([7.3e-5, 1.6e-4, 2.6e-4, 4.0e-4, 7.0e-4, 1.0e-3])
STRESS = np.array([2.6, 3.4, 3.6, 3.1, 2.1, 1.4])
C = isotropic_tangent(E, NU)


def _rotation(a, b):
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    return np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]]) @ np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])


def _uniaxial_strain_of(material, kappa, n):
    """Mandel strain of uniaxial stress f(κ) along n with the crack strain κ − f/E along n."""
    f = material.curve(kappa)[0]
    N = mandel_dyads(n)[0]
    return np.linalg.solve(C, f * N) + max(kappa - f / E, 0.0) * N, f * N


@pytest.mark.parametrize("beta", [1.0, 0.3])
@pytest.mark.parametrize("angles", [(0.0, 0.0), (0.7, 0.4)])
def test_uniaxial_stress_follows_the_curve_and_dissipates_its_energy(angles, beta):
    """Along the uniaxial-stress strains of the curve (axis n, any orientation) the stress is
    f(κ) n ⊗ n to 1e-9 MPa, loading and after an unloading to half the stress; the crack normal is
    n; the work on the inelastic strain to complete softening is ∫ f dκ of the curve. A shear
    retention β < 1 changes none of it (the path has no shear across the crack)."""
    n = _rotation(*angles)[:, 0]
    m = FixedSmearedCrack(E, NU, STRAIN, STRESS, 1, shear_retention=beta)
    ks = np.unique(np.concatenate([np.linspace(0.0, 4e-3, 801)[1:], STRAIN]))
    work, prev_e, prev_s = 0.0, np.zeros(6), np.zeros(6)
    for k in ks:
        eps, want = _uniaxial_strain_of(m, k, n)
        r = m.update(eps[None])
        m.advance()
        s = np.array(r.stress[0])
        np.testing.assert_allclose(s, want, rtol=0.0, atol=1e-9)
        work += 0.5 * (s + prev_s) @ (eps - prev_e)
        prev_e, prev_s = eps, s
        if k == 7.0e-4:          # unload on the secant of the crack to half the stress, and back
            f = m.curve(k)[0]
            e = k - f / E
            N = mandel_dyads(n)[0]
            half = np.linalg.solve(C, 0.5 * f * N) + 0.5 * e * N
            np.testing.assert_allclose(np.array(m.update(half[None]).stress[0]), 0.5 * f * N, atol=1e-9)
    assert abs(abs(m.state()["crack_normal"][0] @ n) - 1.0) < 1e-12
    elastic = 0.5 * prev_s @ np.linalg.solve(C, prev_s)
    assert work - elastic == pytest.approx(m.fracture_energy_density(), rel=2e-3)


def test_crack_keeps_the_shear_and_parallel_stiffness_and_its_normal():
    """Cracked along x and open on its falling branch: a shear strain γ_xz adds τ = G γ, a strain
    along the crack plane the stress of C with the crack opening by its own law (C33 −
    C31²/(C11 + t')), where the isotropic damage of RankineDamage keeps less than half of either;
    a later tension along z (a rotated principal stress) does not turn the crack."""
    fixed = FixedSmearedCrack(E, NU, STRAIN, STRESS, 1)
    iso = RankineDamage(E, NU, STRAIN, STRESS, 1)
    eps, _ = _uniaxial_strain_of(fixed, 5e-4, np.array([1.0, 0.0, 0.0]))
    for m in (fixed, iso):
        m.update(eps[None])
        m.advance()
    G = E / (2.0 * (1.0 + NU))
    d = np.zeros(6)
    d[4] = np.sqrt(2.0) * 1e-5                     # ε_xz = 1e-5 (Mandel √2 ε_xz), γ_xz = 2e-5
    s_fixed = np.array(fixed.update((eps + d)[None]).stress[0]) - np.array(fixed.update(eps[None]).stress[0])
    assert s_fixed[4] / np.sqrt(2.0) == pytest.approx(G * 2e-5, rel=1e-9)           # τ = G γ
    s_iso = np.array(iso.update((eps + d)[None]).stress[0]) - np.array(iso.update(eps[None]).stress[0])
    assert s_iso[4] < 0.5 * s_fixed[4]
    # along the crack plane, on the falling branch: C33 − C31²/(C11 + t'(e)) (the crack opens with
    # the Poisson coupling, its own stiffness t' < 0), against (1 − D) C33 − … of the damage
    lam, mu = C[0, 1], 0.5 * (C[0, 0] - C[0, 1])
    tp = fixed.traction(fixed.state()["crack_strain"][0])[1]
    dz = np.zeros(6)
    dz[2] = 1e-9
    s_z = (np.array(fixed.update((eps + dz)[None]).stress[0]) - np.array(fixed.update(eps[None]).stress[0]))[2] / 1e-9
    assert s_z == pytest.approx(lam + 2 * mu - lam ** 2 / (lam + 2 * mu + tp), rel=1e-6)
    s_zi = (np.array(iso.update((eps + dz)[None]).stress[0]) - np.array(iso.update(eps[None]).stress[0]))[2] / 1e-9
    assert s_zi < 0.6 * s_z
    fixed.update(eps[None])
    z = eps.copy()
    z[2] += 2e-4                                   # tension along z, above the elastic limit
    fixed.update(z[None])
    fixed.advance()
    np.testing.assert_allclose(np.abs(fixed.state()["crack_normal"][0]), [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("beta", [1.0, 0.3])
@pytest.mark.parametrize("stage", ["loading", "unloading", "closed"])
def test_tangent_matches_finite_differences(stage, beta):
    m = FixedSmearedCrack(E, NU, STRAIN, STRESS, 1, shear_retention=beta)
    n = _rotation(0.3, 0.2)[:, 0]
    eps, _ = _uniaxial_strain_of(m, 4.5e-4, n)
    m.update(eps[None])
    m.advance()
    rng = np.random.default_rng(3)
    probe = {"loading": 1.05 * eps, "unloading": 0.8 * eps, "closed": -0.5 * eps}[stage]
    probe = probe + 1e-6 * rng.standard_normal(6)
    r = m.update(probe[None])
    D = np.array(r.tangent[0]).reshape(6, 6)
    h = 1e-9
    fd = np.column_stack([(np.array(m.update((probe + h * np.eye(6)[j])[None]).stress[0]) -
                           np.array(m.update((probe - h * np.eye(6)[j])[None]).stress[0])) / (2 * h) for j in range(6)])
    np.testing.assert_allclose(D, fd, rtol=1e-5, atol=1e-3)
    if stage == "closed":
        want = C if beta == 1.0 else C - (1.0 - beta) * C[3, 3] * crack_shear_projectors(n)[0]
        np.testing.assert_allclose(D, want, rtol=1e-12, atol=1e-9)


def test_crack_shear_projectors_are_the_two_shear_modes_of_the_plane():
    """P is symmetric, idempotent, of trace 2, orthogonal to n ⊗ n and to the identity, and
    keeps exactly the shear ε_ns of a tensor in the crack frame (any normal)."""
    rng = np.random.default_rng(5)
    normals = rng.standard_normal((4, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    normals[0] = [1.0, 0.0, 0.0]
    for n, P in zip(normals, crack_shear_projectors(normals)):
        np.testing.assert_allclose(P, P.T, atol=1e-14)
        np.testing.assert_allclose(P @ P, P, atol=1e-14)
        assert np.trace(P) == pytest.approx(2.0, abs=1e-14)
        np.testing.assert_allclose(P @ mandel_dyads(n)[0], 0.0, atol=1e-14)
        np.testing.assert_allclose(P @ np.array([1.0, 1, 1, 0, 0, 0]), 0.0, atol=1e-14)
    P = crack_shear_projectors(np.array([1.0, 0.0, 0.0]))[0]        # n = x: the xy and xz shears
    np.testing.assert_allclose(np.diag(P), [0, 0, 0, 0, 1, 1], atol=1e-14)


def test_shear_retention_keeps_beta_g_across_an_open_crack():
    """Cracked along x and open: a shear γ_xz adds τ = β G γ; the crack-parallel and normal
    responses are those of full retention; β outside (0, 1] is refused."""
    G = E / (2.0 * (1.0 + NU))
    eps, _ = _uniaxial_strain_of(FixedSmearedCrack(E, NU, STRAIN, STRESS, 1), 5e-4, np.array([1.0, 0.0, 0.0]))
    d = np.zeros(6)
    d[4] = np.sqrt(2.0) * 1e-5                     # γ_xz = 2e-5
    dz = np.zeros(6)
    dz[2] = 1e-9
    out = {}
    for beta in (1.0, 0.25):
        m = FixedSmearedCrack(E, NU, STRAIN, STRESS, 1, shear_retention=beta)
        s0 = np.array(m.update(eps[None]).stress[0])
        m.advance()
        ds = np.array(m.update((eps + d)[None]).stress[0]) - s0
        assert ds[4] / np.sqrt(2.0) == pytest.approx(beta * G * 2e-5, rel=1e-9)
        out[beta] = (s0, (np.array(m.update((eps + dz)[None]).stress[0]) - s0)[2])
    np.testing.assert_allclose(out[0.25][0], out[1.0][0], atol=1e-12)
    assert out[0.25][1] == pytest.approx(out[1.0][1], rel=1e-9)
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(InputError, match="shear_retention"):
            FixedSmearedCrack(E, NU, STRAIN, STRESS, 1, shear_retention=bad)
