# SPDX-License-Identifier: MIT
"""The continuum probes of ``benchmarks/bench_fe2_regularization.py``: cells kept elastic near
the load strip (``--elastic-near-load``) answer exactly C ε and never damage, the others are the
Rankine continuum unchanged; the switch statistic reports κ at the switch over κ at the curve's
peak, so a band cell that switched at half its peak strain reads 0.5."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

# a uniaxial curve: linear to 3 MPa at 1e-4, hardening to 3.5 MPa at 2e-4 (the peak), falling after
E, NU = 30000.0, 0.2
CURVE = (E, NU, [1e-4, 2e-4, 4e-4], [3.0, 3.5, 1.0])


def test_elastic_zone_is_elastic_and_the_rest_untouched():
    from bench_fe2_regularization import ZonedRankineDamage
    from hcg_fe2.fe2.analytic_materials import RankineDamage

    mask = np.array([True, False, True, False])
    zoned = ZonedRankineDamage(*CURVE, 4, None, elastic=mask)
    plain = RankineDamage(*CURVE, 4, None)
    strain = np.zeros((4, 6))
    strain[:, 0] = [3e-4, 3e-4, 1.5e-4, 1.5e-4]           # past the peak / on the hardening branch
    a, b = zoned.update(strain), plain.update(strain)
    s_a, s_b = np.asarray(a.stress), np.asarray(b.stress)
    np.testing.assert_allclose(s_a[mask], strain[mask] @ zoned.C.T, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(a.tangent).reshape(4, 6, 6)[mask], np.broadcast_to(zoned.C, (2, 6, 6)))
    np.testing.assert_array_equal(s_a[~mask], s_b[~mask])
    zoned.advance()
    assert np.all(zoned.state()["kappa"][mask] == 0.0)
    assert np.all(zoned.state()["kappa"][~mask] > 0.0)


def test_near_load_strip_distance():
    from bench_fe2_regularization import near_load_strip

    size = (440.0, 10.0, 100.0)         # load strip 10 mm wide at x = 215 … 225 on z = 100
    c = np.array([[220.0, 5.0, 99.0],    # under the strip
                  [230.0, 5.0, 100.0],   # 5 mm beside its edge
                  [225.0, 5.0, 84.0],    # 16 mm below its edge
                  [260.0, 5.0, 95.0]])
    assert near_load_strip(c, size, 10.0, 15.0).tolist() == [True, True, False, False]


def test_switch_kappa_ratio():
    from bench_fe2_regularization import switch_kappa_ratio
    from hcg_fe2.fe2.analytic_materials import RankineDamage

    C = RankineDamage(*CURVE, 1).C
    # RVE strains whose largest effective principal stress / E is 1e-4 and 3e-4: ratios 0.5 and 1.5
    target = np.array([1e-4, 3e-4])
    sigma = np.zeros((2, 6))
    sigma[:, 0] = E * target                       # uniaxial effective stress along x
    e = np.linalg.solve(C, sigma.T).T
    state = {"band": np.array([True, False, True]), "band_rve_strain": np.stack([e[0], np.zeros(6), e[1]])}
    np.testing.assert_allclose(switch_kappa_ratio(state, CURVE), [0.5, 1.5], rtol=1e-12)
