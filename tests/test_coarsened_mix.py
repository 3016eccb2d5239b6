# SPDX-License-Identifier: MIT
"""Coarse-grained mixes (docs/hcg_calibration.md, 'Coarse-grained mix'): d0 and da enlarged by n,
same mix otherwise.

Facts checked: the simulated aggregate fraction is unchanged, the particle count of a periodic
RVE drops by about n³, and the homogenized elastic response is practically independent of the
particle size (the reason HCG keeps E0 and α): E and ν of a CG RVE equal the fine-scale ones.
"""
from __future__ import annotations

import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import get_mix, mix_from_config


def test_coarsened_mix_scales_diameters_only():
    fs = get_mix("benchmark")
    cg = fs.coarsened(1.5)
    assert (cg.min_aggregate_diameter, cg.max_aggregate_diameter) == (9.0, 18.0)
    assert cg.simulated_volume_fraction() == pytest.approx(fs.simulated_volume_fraction(), rel=1e-14)
    assert cg.aggregate_volume_fraction() == pytest.approx(fs.aggregate_volume_fraction(), rel=1e-14)
    assert cg.fuller_exponent == fs.fuller_exponent and cg.density == fs.density
    assert fs.coarsened(1.0) is fs
    for bad in (0.5, -1.0, float("nan")):
        with pytest.raises(InputError, match="coarse_graining_factor"):
            fs.coarsened(bad)


def test_mix_from_config_forms(tmp_path):
    assert mix_from_config("C40") == get_mix("C40")
    m = mix_from_config({"preset": "benchmark", "coarse_graining_factor": 2, "air_fraction": 0.04})
    assert (m.min_aggregate_diameter, m.max_aggregate_diameter, m.air_fraction) == (12.0, 24.0, 0.04)
    f = tmp_path / "mix.toml"
    f.write_text('[mix]\npreset = "C30"\ncoarse_graining_factor = 1.5\n')
    assert mix_from_config(str(f)).max_aggregate_diameter == pytest.approx(30.0)
    with pytest.raises(InputError, match="does not exist"):
        mix_from_config(str(tmp_path / "missing.toml"))
    with pytest.raises(InputError, match="unknown"):
        mix_from_config({"preset": "benchmark", "max_diameter": 3})


def test_cg_rve_has_n_cubed_fewer_particles_and_the_same_elastic_response():
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.ldpm.material import get_material
    from hcg_fe2.rve.operators import RVEOperators
    from hcg_fe2.rve.run import elastic_constants

    material = get_material("A")
    box = 72.0          # = 4·da_CG for n = 1.5 (the smallest RVE allowed), 6·da for the fine scale
    out = {}
    for n in (1.0, 1.5):
        rve = generate_periodic_rve(get_mix("benchmark").coarsened(n), box, 1)
        out[n] = (rve.n_particles, elastic_constants(RVEOperators(rve).elastic(material).tangent))
    (n_fs, fs), (n_cg, cg) = out[1.0], out[1.5]
    ratio = n_fs / n_cg
    de = cg["young_modulus_MPa"] / fs["young_modulus_MPa"] - 1.0
    print(f"particles FS {n_fs}, CG(n=1.5) {n_cg}: ratio {ratio:.2f} (n³ = 3.38); "
          f"E_CG/E_FS − 1 = {de:+.4f}, ν FS {fs['poisson_ratio']:.4f} CG {cg['poisson_ratio']:.4f}")
    assert 0.85 * 1.5 ** 3 < ratio < 1.15 * 1.5 ** 3
    assert abs(de) < 0.02
    assert abs(cg["poisson_ratio"] - fs["poisson_ratio"]) < 0.005


def test_fe2_and_rve_configs_accept_a_coarse_grained_mix():
    from hcg_fe2.fe2.run import _rve_spec
    from hcg_fe2.rve.run import rve_spec

    spec = _rve_spec({"rve": {"mix": {"preset": "benchmark", "coarse_graining_factor": 1.5}, "box_length": 72.0,
                              "material": "A"}})
    assert spec.mix.max_aggregate_diameter == 18.0
    spec = rve_spec({"rve": {"mix": {"preset": "C40", "coarse_graining_factor": 2.0}, "box_length": 80.0,
                             "material": "C40"}})
    assert spec.mix.min_aggregate_diameter == 10.0
