# SPDX-License-Identifier: MIT
"""The continuum probes of ``benchmarks/bench_fe2_regularization.py``: cells kept elastic near
the load strip (``--elastic-near-load``) answer exactly C ε and never damage, the others are the
Rankine continuum unchanged; the switch statistic reports κ at the switch over κ at the curve's
peak, so a band cell that switched at half its peak strain reads 0.5; ``--switch-at-kappa``
switches on the hardening branch at the given κ; the mid-span section (``--peak-fields``) sums
the openings and averages the stresses of constructed cells as stated."""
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


def test_kappa_switch_at_the_given_fraction_of_the_peak_strain():
    """``--switch-at-kappa 0.745``: a point in uniaxial strain switches in the first increment whose
    κ reaches 0.745 × 2e-4 = 1.49e-4 (κ = 1.5e-4, the 15th), on the hardening branch, where the
    plain band (Δσ:Δε > 0, elliptic tangent) does not switch it."""
    from bench_fe2_regularization import KappaSwitchBand
    from hcg_fe2.fe2.analytic_materials import RankineDamage
    from hcg_fe2.fe2.regularization import PostPeakCrackBand

    probe = KappaSwitchBand(RankineDamage(*CURVE, 1), np.array([2.0]), tolerance=1e-10, kappa_switch=0.745 * 2e-4)
    plain = PostPeakCrackBand(RankineDamage(*CURVE, 1), np.array([2.0]), tolerance=1e-10)
    C = probe.concrete.C
    step = 1e-5 * E / C[0, 0]            # κ = C11 ε11 / E grows by 1e-5 per increment
    switched = []
    for i in range(1, 19):               # κ = 1e-5 … 1.8e-4, below the peak strain 2e-4
        strain = np.zeros((1, 6))
        strain[0, 0] = i * step
        for m in (probe, plain):
            m.update(strain)
            m.advance()
        switched.append((bool(probe.state()["band"][0]), bool(plain.state()["band"][0])))
    first = [i + 1 for i, (a, _) in enumerate(switched) if a][0]
    assert first == 15
    assert not any(b for _, b in switched)


def test_ligament_profile_opening_and_section_stress():
    """The mid-span section of a constructed state: the opening of a bin is Σ V ε_in / (ly dz) of
    its cells (here a band cell with ε_in = 1e-3 in a 2 × 10 × 5 mm cell: 2 µm), the section stress
    the volume mean of σ_xx within the half width."""
    from bench_fe2_regularization import ligament_profile
    from hcg_fe2.fe2.analytic_materials import isotropic_tangent

    C = isotropic_tangent(E, NU)
    stress = np.zeros((3, 6))
    stress[:, 0] = [2.0, 1.0, 3.0]
    strain = np.linalg.solve(C, stress.T).T
    strain[0, 0] += 1e-3                 # inelastic strain in the first cell
    f = {"centroid": np.array([[220.0, 5.0, 62.0], [223.0, 5.0, 63.0], [260.0, 5.0, 61.0]]),
         "volume": np.array([100.0, 100.0, 100.0]), "thickness": 10.0, "strain": strain, "stress": stress,
         "kappa": np.array([1.9e-4, 1.2e-4, 0.0]), "band": np.array([True, False, False])}
    rows = ligament_profile(f, 220.0, 5.0, 5.0, CURVE)
    r = rows[rows[:, 0] == 62.5][0]
    np.testing.assert_allclose(r[1], 1.5, rtol=1e-12)                      # (2 + 1)/2, the third cell is 40 mm away
    np.testing.assert_allclose(r[2:4], [100.0 * 1e-3 / 50.0] * 2, rtol=1e-9)  # 2e-3 mm
    np.testing.assert_allclose(r[4:7], [3.0, 0.0, 1.0])                    # κ ≥ 0.5 κpk: x 220 … 223; ≥ 0.9: one cell


def test_probe_options_are_checked_before_any_work(capsys):
    """``--switch-at-kappa`` outside (0, 1] or without the continuum, and ``--peak-fields`` without
    it: one line naming the option, exit status 2, before the RVE is built."""
    import pytest
    from bench_fe2_regularization import main

    for argv, name in ((["--concrete", "rankine_damage", "--regularizations", "crack_band_post_peak",
                         "--switch-at-kappa", "1.5"], "--switch-at-kappa = 1.5"),
                       (["--switch-at-kappa", "0.5"], "--switch-at-kappa = 0.5"),
                       (["--peak-fields"], "--peak-fields")):
        with pytest.raises(SystemExit) as exc:
            main(["--case", "notched", *argv])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert name in err and "rankine_damage" in err


def test_prepeak_variants_keep_the_peak_and_the_falling_branch():
    """``--rankine-prepeak``: "bilinear" keeps the elastic start, the peak point (the same peak
    strain, so the same pre-peak inelastic strain) and the falling branch, with one straight
    hardening segment between; "linear" puts the peak stress on the elastic line and shifts the
    falling branch by the pre-peak inelastic strain."""
    from bench_fe2_regularization import prepeak_variant

    k = np.array([1e-5, 2e-5, 3e-5, 4e-5, 6e-5, 8e-5, 1e-4])
    f = np.array([0.3, 0.6, 0.85, 1.0, 1.1, 0.8, 0.5])          # elastic (E = 3e4) to 2e-5, peak 1.1 at 6e-5
    kb, fb = prepeak_variant(3e4, k, f, "bilinear")
    np.testing.assert_array_equal(kb, [1e-5, 2e-5, 6e-5, 8e-5, 1e-4])
    np.testing.assert_array_equal(fb, [0.3, 0.6, 1.1, 0.8, 0.5])
    kl, fl = prepeak_variant(3e4, k, f, "linear")
    np.testing.assert_allclose(kl, [1.1 / 3e4, 1.1 / 3e4 + 2e-5, 1.1 / 3e4 + 4e-5], rtol=1e-12)
    np.testing.assert_array_equal(fl, [1.1, 0.8, 0.5])
    kr, fr = prepeak_variant(3e4, k, f, "rve")
    np.testing.assert_array_equal(kr, k)
    np.testing.assert_array_equal(fr, f)


def test_tip_refinement_size_field_and_mesh():
    """``--tip-size``: the size field is the tip size within ``tip_radius`` of the notch roof,
    grows with slope 1/2 beyond it and never exceeds the zone's h; the meshes of h and 2h then
    have the same cells at the roof (count within 10 %, mean in-plane size within 5 % and 10 % of
    the tip size), the plain slab's roof cells are over four times as large."""
    from bench_fe2_regularization import NotchedSlab
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.fe2.reinforcement import owned_cell_vertices

    slab = NotchedSlab(440.0, 10.0, 100.0, span=400.0, strip=10.0, tip_size=1.0, tip_radius=3.0)
    xm, a, h = 220.0, 50.0, 8.0
    assert slab.mesh_size(xm, 0.0, a, h) == 1.0 and slab.mesh_size(xm + 1.0, 0.0, a + 3.0, h) == 1.0
    assert slab.mesh_size(xm + 1.0, 0.0, a + 7.0, h) == 3.0          # 4 mm beyond the radius
    assert slab.mesh_size(xm + 5.0, 0.0, a, h) == 1.5                # 4 mm from the corner, 1 beyond the radius
    assert slab.mesh_size(xm, 0.0, 99.0, h) == h and slab.min_mesh_size(h) == 1.0
    assert NotchedSlab(440.0, 10.0, 100.0, span=400.0).min_mesh_size(h) == h

    def roof_cells(shape, size):
        v = owned_cell_vertices(build_macro_mesh(shape, size))
        c = v.mean(axis=1)
        near = np.array([shape.tip_distance(x, z) for x, z in c[:, [0, 2]]]) < 3.0
        i, j = np.triu_indices(4, 1)                   # the six edges, projected on the xz plane
        edges = np.linalg.norm((v[:, i] - v[:, j])[:, :, [0, 2]], axis=2)
        return near.sum(), float(edges.max(axis=1)[near].mean())

    n1, s1 = roof_cells(slab, 8.0)
    n2, s2 = roof_cells(slab, 4.0)
    assert abs(n1 - n2) < 0.1 * n2 and abs(s1 - s2) < 0.05 * s2
    assert abs(s1 - 1.0) < 0.1 and abs(s2 - 1.0) < 0.1              # the longest in-plane edge ≈ tip size
    _, plain = roof_cells(NotchedSlab(440.0, 10.0, 100.0, span=400.0), 8.0)
    assert plain > 4.0


def test_tip_options_are_checked_before_any_work(capsys):
    """A negative ``--tip-size`` or ``--tip-radius``, or ``--tip-size`` outside the notched case
    or on an unnotched slab:
    one line naming both options and the range, exit status 2, before the RVE is built."""
    import pytest
    from bench_fe2_regularization import main

    for argv in (["--case", "notched", "--tip-size", "-1"], ["--case", "bending", "--tip-size", "1"],
                 ["--case", "notched", "--tip-radius", "-2"],
                 ["--case", "notched", "--notch-depth", "0", "--tip-size", "1"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert "--tip-size" in err and "≥ 0 mm" in err


def test_unnotched_slab_volume_and_column():
    """``--notch-depth 0``: the slab has no slot (its volume is lx ly lz, the notched slab's is
    2 mm × 50 mm × ly less, both to 1e-9), and with ``--aligned`` the column's sides are still
    mesh faces: no cell straddles x = 220 ± h/2."""
    from bench_fe2_regularization import NotchedSlab
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.fe2.reinforcement import owned_cell_vertices

    def volume(v):
        return float(np.abs(np.linalg.det(v[:, 1:] - v[:, :1])).sum() / 6.0)

    full = 440.0 * 10.0 * 100.0
    for depth, expected in ((0.0, full), (50.0, full - 2.0 * 50.0 * 10.0)):
        v = owned_cell_vertices(build_macro_mesh(NotchedSlab(440.0, 10.0, 100.0, span=400.0, notch_depth=depth), 10.0))
        assert abs(volume(v) - expected) < 1e-9 * full
    h = 8.0
    v = owned_cell_vertices(build_macro_mesh(
        NotchedSlab(440.0, 10.0, 100.0, span=400.0, notch_depth=0.0, column=h), h))
    assert abs(volume(v) - full) < 1e-9 * full
    for side in (220.0 - h / 2, 220.0 + h / 2):
        x = v[:, :, 0]
        assert not np.any((x.min(axis=1) < side - 1e-9) & (x.max(axis=1) > side + 1e-9))


def test_notch_options_are_checked_before_any_work(capsys):
    """A negative notch depth, one through the whole slab, or a notch width outside (0, zone):
    one line naming both options and the allowed ranges, exit status 2, before the RVE is built."""
    import pytest
    from bench_fe2_regularization import main

    for argv in (["--notch-depth", "-1"], ["--notch-depth", "100"], ["--notch-width", "0"],
                 ["--notch-width", "70"]):
        with pytest.raises(SystemExit) as exc:
            main(["--case", "notched", *argv])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert "--notch-depth" in err and "--notch-width" in err and "[0, 100) mm" in err


#: two flat cells of the slab (10 mm thick in y), 4 and 8 mm wide in x, 5 mm high: volumes 100/3 and
#: 200/3 mm³, centroids at z = 61.25 and 71.25 mm
_CELLS = np.array([[[218.0, 0.0, 60.0], [222.0, 0.0, 60.0], [220.0, 10.0, 60.0], [220.0, 0.0, 65.0]],
                   [[218.0, 0.0, 70.0], [226.0, 0.0, 70.0], [220.0, 10.0, 70.0], [220.0, 0.0, 75.0]]])


def test_replay_of_a_continuum_record_answers_the_recorded_stresses():
    """``--replay`` drives the band over the Rankine continuum through the recorded strains: a
    record made by that same material (tension with a growing shear, past the peak, one cell
    switching) comes back with its own stresses and band flags to round-off."""
    from bench_fe2_regularization import KappaSwitchBand, ZonedRankineDamage, replay_continuum

    gi = np.array([7, 3])
    m = KappaSwitchBand(ZonedRankineDamage(*CURVE, 2, gi), tolerance=1e-10, cell_vertices=_CELLS,
                        box_length=48.0, switch="bifurcation")
    strain, stress, band = [], [], []
    for t in np.linspace(0.0, 1.0, 41)[1:]:
        e = np.zeros((2, 6))
        e[:, 0] = [4e-4 * t, 1.5e-4 * t]           # the first cell past its peak, the second not
        e[:, 4] = 1e-4 * t ** 2
        r = m.update(e)
        assert np.all(r.ok)
        m.advance()
        strain.append(e)
        stress.append(np.array(r.stress))
        band.append(np.asarray(m.state()["band"], bool).copy())
    record = {"vertices": _CELLS, "global_index": gi, "strain": np.array(strain)}
    s, b = replay_continuum(record, CURVE, 48.0, 1e-10, "bifurcation")
    np.testing.assert_allclose(s, np.array(stress), rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(b, np.array(band))
    assert b[-1].tolist() == [True, False]


def test_section_resultants_of_constructed_stresses():
    """N = Σ σxx V / w and M = −Σ σxx z V / w over the window w = 2 × 5 mm: σxx = 2 and −1 MPa on
    the cells of 100/3 and 200/3 mm³ at z = 61.25 and 71.25 mm give N = 0 and
    M = −(2 · 61.25 · 100/3 − 71.25 · 200/3)/10 = 200/3 N·mm."""
    from bench_fe2_regularization import section_resultants

    stress = np.zeros((1, 2, 6))
    stress[0, :, 0] = [2.0, -1.0]
    r = section_resultants({"vertices": _CELLS, "window": 5.0}, stress)[0]
    np.testing.assert_allclose(r, [0.0, 200.0 / 3.0], rtol=1e-12, atol=1e-12)


def test_history_options_are_checked_before_any_work(capsys, tmp_path):
    """``--ligament-history`` below 0 or on the tension bar, ``--replay`` of a missing file and
    ``--rankine-crack fixed`` without the continuum: one line naming the option, exit status 2,
    before the RVE is built."""
    import pytest
    from bench_fe2_regularization import main

    for argv, name in ((["--case", "notched", "--ligament-history", "-1"], "--ligament-history = -1"),
                       (["--case", "tension", "--ligament-history", "5"], "--ligament-history = 5"),
                       (["--replay", str(tmp_path / "none.npz")], "--replay: no file"),
                       (["--case", "notched", "--rankine-crack", "fixed"], "--rankine-crack fixed")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert name in capsys.readouterr().err.strip().splitlines()[-1]
