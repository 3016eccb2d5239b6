# SPDX-License-Identifier: MIT
"""Tests of the mix design, presets and Fuller sampling (docs/ldpm_geometry.md, 'Mix design',
'Fuller sampling')."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import MIX_PRESETS, MixDesign, get_mix, sample_fuller_diameters

BENCH = dict(name="b", cement_content=3.75e-10, water_cement_ratio=0.4, min_aggregate_diameter=6.0,
             max_aggregate_diameter=12.0, fuller_exponent=0.5)


def test_benchmark_mix_matches_spec_check():
    mix = get_mix("benchmark")
    assert mix.aggregate_volume_fraction() == pytest.approx(0.70095, rel=1e-4)
    assert mix.simulated_volume_fraction() == pytest.approx(0.20530, rel=1e-4)
    assert mix.simulated_particle_volume(1_949_018.0) == pytest.approx(400_141.6, rel=1e-4)
    assert mix.density == 2.338e-9 and mix.air_fraction == 0.03


@pytest.mark.parametrize("name, c, wc, ac, d0, da, nf", [
    ("C30", 3.11e-10, 0.51, 6.4, 10.0, 20.0, 0.58),
    ("C35", 3.11e-10, 0.51, 6.4, 10.0, 20.0, 0.58),
    ("C40", 2.64e-10, 0.55, 7.1, 5.0, 10.0, 0.50),
])
def test_paper_presets(name, c, wc, ac, d0, da, nf):
    mix = get_mix(name)
    assert (mix.name, mix.min_aggregate_diameter, mix.max_aggregate_diameter) == (name, d0, da)
    assert mix.fuller_exponent == nf and mix.water_cement_ratio == wc
    assert mix.cement_content == pytest.approx(c, rel=1e-12) and mix.aggregate_cement_ratio == ac
    fr = mix.volume_fractions()
    # balance closes by construction; the a/c route is only a loose consistency check
    assert fr["cement"] + fr["water"] + fr["air"] + fr["aggregate"] == pytest.approx(1.0, abs=1e-12)
    assert abs(fr["total_with_ac"] - 1.0) < 0.1
    assert 0.15 < fr["aggregate_simulated"] < 0.3


def test_presets_and_lookup():
    assert set(MIX_PRESETS) == {"benchmark", "C30", "C35", "C40"}
    assert get_mix("c40") is MIX_PRESETS["C40"]
    with pytest.raises(InputError, match="C30") as e:
        get_mix("C50")
    assert "C50" in str(e.value)


def test_dict_round_trip_and_unknown_keys():
    mix = get_mix("C30")
    assert MixDesign.from_dict(mix.to_dict()) == mix
    bad = dict(mix.to_dict(), slump=100)
    with pytest.raises(InputError, match="slump.*allowed: name, cement_content"):
        MixDesign.from_dict(bad)
    with pytest.raises(InputError, match="missing.*fuller_exponent"):
        MixDesign.from_dict({k: v for k, v in mix.to_dict().items() if k != "fuller_exponent"})


@pytest.mark.parametrize("change, word", [
    (dict(min_aggregate_diameter=12.0), "min_aggregate_diameter d0 = 12 must be < max_aggregate_diameter da = 12"),
    (dict(min_aggregate_diameter=0.0), "min_aggregate_diameter"),
    (dict(fuller_exponent=0.0), "fuller_exponent"),
    (dict(fuller_exponent=1.5), "fuller_exponent"),
    (dict(cement_content=-3e-10), "cement_content"),
    (dict(water_cement_ratio=5.0), "water_cement_ratio"),   # v_a <= 0
    (dict(cement_content=375.0), "kg/m³"),                  # unit mistake: hint
    (dict(air_fraction=1.0), "air_fraction"),
    (dict(density=0.0), "density"),
    (dict(max_aggregate_diameter=100.0, fuller_exponent=1.0), "v_a0"),  # simulated fraction > 0.5
])
def test_bad_mix_raises_input_error_naming_parameter(change, word):
    with pytest.raises(InputError) as e:
        MixDesign(**dict(BENCH, **change))
    assert word in str(e.value)


def test_simulated_fraction_message_states_range():
    with pytest.raises(InputError, match=r"\(0, 0.5\]"):
        MixDesign(**dict(BENCH, max_aggregate_diameter=100.0, fuller_exponent=1.0))


def test_fuller_sample_total_bounds_and_order():
    mix = get_mix("benchmark")
    target = mix.simulated_particle_volume(1_949_018.0)
    d = sample_fuller_diameters(mix, target, np.random.default_rng(7))
    vol = math.pi / 6 * np.sum(d**3)
    assert vol <= target and vol > target - math.pi * 12.0**3 / 6
    assert d.min() >= 6.0 and d.max() <= 12.0
    assert np.all(np.diff(d) <= 0.0)
    d2 = sample_fuller_diameters(mix, target, np.random.default_rng(7))
    assert np.array_equal(d, d2)


def test_fuller_bad_target():
    mix = get_mix("benchmark")
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="target_volume"):
        sample_fuller_diameters(mix, -1.0, rng)
    with pytest.raises(InputError, match="target_volume"):
        sample_fuller_diameters(mix, 50.0, rng)  # < π 6³/6 = 113 mm³


@pytest.mark.parametrize("name", ["benchmark", "C30"])
def test_fuller_volume_cdf_and_expected_count(name):
    mix = get_mix(name)
    d0, da, nf = mix.min_aggregate_diameter, mix.max_aggregate_diameter, mix.fuller_exponent
    target = 3.0e4 * math.pi * d0**3  # ~ 20 000–30 000 particles
    d = np.sort(sample_fuller_diameters(mix, target, np.random.default_rng(11)))
    v = d**3
    emp = np.cumsum(v) / v.sum()
    F = lambda s: (s / da) ** nf  # noqa: E731
    theo = (F(d) - F(d0)) / (1 - F(d0))
    assert np.max(np.abs(emp - theo)) < 0.03  # KS-type distance on the volume CDF
    # number CDF too: P(d) of docs/ldpm_geometry.md, 'Fuller sampling'
    q = 3 - nf
    p_theo = (1 - (d0 / d) ** q) / (1 - (d0 / da) ** q)
    p_emp = np.arange(1, d.size + 1) / d.size
    assert np.max(np.abs(p_emp - p_theo)) < 0.02
    assert d.size == pytest.approx(mix.expected_particle_count(target), rel=0.05)
