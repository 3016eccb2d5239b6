# SPDX-License-Identifier: MIT
"""RankineDamage: the local softening continuum with a tabulated uniaxial curve (the reference of
the crack band study in docs/fe2.md, "A local continuum reference")."""
from __future__ import annotations

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.analytic_materials import RankineDamage

E, NU = 36000.0, 0.18
#: a tension curve like an RVE's: linear to 2.6 MPa, hardening to 3.6 MPa at 2.6e-4, softening
STRAIN = np.array([7.3e-5, 1.6e-4, 2.6e-4, 4.0e-4, 7.0e-4, 1.0e-3])
STRESS = np.array([2.6, 3.4, 3.6, 3.1, 2.1, 1.4])


def _uniaxial(k, R=np.eye(3)):
    """Mandel strain of uniaxial stress with axial strain k along R[:, 0] (isotropic, ν = NU)."""
    t = R @ np.diag([k, -NU * k, -NU * k]) @ R.T
    s = np.sqrt(2.0)
    return np.array([t[0, 0], t[1, 1], t[2, 2], s * t[1, 2], s * t[0, 2], s * t[0, 1]])


def _rotation(a, b):
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    return np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]]) @ np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])


@pytest.mark.parametrize("angles", [(0.0, 0.0), (np.pi / 2, 0.0), (0.7, 0.4)])
def test_uniaxial_stress_follows_the_curve_along_any_axis(angles):
    R = _rotation(*angles)
    m = RankineDamage(E, NU, STRAIN, STRESS, 1)
    ks = np.unique(np.concatenate([np.linspace(0.0, 3e-3, 601)[1:], STRAIN]))    # past the table: its tail
    axial = []
    for k in ks:
        r = m.update(_uniaxial(k, R)[None])
        m.advance()
        s = np.array(r.stress[0])
        t = np.array([[s[0], s[5], s[4]], [s[5], s[1], s[3]], [s[4], s[3], s[2]]]) / np.array(
            [[1, np.sqrt(2), np.sqrt(2)], [np.sqrt(2), 1, np.sqrt(2)], [np.sqrt(2), np.sqrt(2), 1]])
        loc = R.T @ t @ R
        assert np.abs(loc - np.diag([loc[0, 0], 0, 0])).max() <= 1e-12 * abs(loc[0, 0])   # uniaxial stress
        axial.append(loc[0, 0])
    f, _ = m.curve(ks)
    assert np.abs(np.array(axial) - f).max() <= 1e-12 * STRESS.max()
    assert np.interp(STRAIN, ks, axial) == pytest.approx(STRESS, rel=1e-12)   # the table points themselves
    # the tail continues the last segment's slope and decays to zero
    slope = (STRESS[-1] - STRESS[-2]) / (STRAIN[-1] - STRAIN[-2])
    assert m.curve(STRAIN[-1] + 1e-12)[1] == pytest.approx(slope, rel=1e-6)
    assert m.curve(STRAIN[-1] + 40 * m.tail_strain)[0] < 1e-15


def test_tangent_is_consistent_and_unloading_is_secant():
    m = RankineDamage(E, NU, STRAIN, STRESS, 1)
    e0 = np.array([[3.3e-4, -6e-5, 2e-5, 5e-5, -3e-5, 8e-5]])      # loading, principal axes off the frame
    T = np.array(m.update(e0).tangent).reshape(6, 6)
    fd = np.zeros((6, 6))
    for c in range(6):
        d = np.zeros((1, 6))
        d[0, c] = 1e-10
        fd[:, c] = (m.update(e0 + d).stress[0] - m.update(e0 - d).stress[0]) / 2e-10
    assert np.abs(T - fd).max() <= 1e-6 * np.abs(T).max()
    assert np.abs(T - T.T).max() > 1e-3 * np.abs(T).max()                 # the loading tangent is not symmetric
    m.update(e0)
    m.advance()
    D = m.cell_fields()["damage"][0]
    assert 0.0 < D < 1.0
    r = m.update(0.5 * e0)                                                # unloading: (1 − D) C, no new damage
    assert np.abs(np.array(r.tangent).reshape(6, 6) - (1 - D) * m.C).max() <= 1e-12 * np.abs(m.C).max()
    assert np.abs(r.stress[0] - (1 - D) * m.C @ (0.5 * e0[0])).max() <= 1e-12 * np.abs(r.stress).max()
    c = _uniaxial(-3e-3)[None]                                            # compression 10× beyond: no loading
    assert np.abs(m.update(c).stress[0] - (1 - D) * m.C @ c[0]).max() <= 1e-12 * np.abs(m.C @ c[0]).max()


def test_dissipates_the_area_under_its_curve():
    """Uniaxial tension to full softening: the work ∫σ dε tends to ∫f dκ, the energy a point
    dissipates per unit volume (G_F/L for the tension curve of an RVE of edge L)."""
    m = RankineDamage(E, NU, STRAIN, STRESS, 1)
    g = m.fracture_energy_density()
    ks = np.concatenate([np.linspace(0, STRAIN[-1], 2001), STRAIN[-1] + m.tail_strain * np.linspace(0, 40, 8001)[1:]])
    sig = []
    for kk in ks[1:]:
        sig.append(m.update(_uniaxial(kk)[None]).stress[0, 0])
        m.advance()
    sig = np.concatenate([[0.0], sig])
    assert np.trapz(sig, ks) == pytest.approx(g, rel=1e-5)


@pytest.mark.parametrize("strain, stress, message", [
    (STRAIN, STRESS * 100, "curve point 0 lies above the elastic line"),
    (STRAIN, np.array([2.6, 3.4, 3.6, 3.1, 2.1, 2.4]), "the curve must end on a falling segment"),
    (np.array([1e-4, 0.9e-4, 2e-4]), np.array([2.0, 2.5, 1.0]), "curve_strain must increase from 0"),
    (np.array([5e-5, 1e-4, 2e-4]), np.array([1.0, 3.5, 1.0]), "the secant f/ε rises at curve point 1"),
])
def test_refuses_a_curve_it_cannot_represent(strain, stress, message):
    with pytest.raises(InputError, match=message):
        RankineDamage(E, NU, strain, stress, 1)
