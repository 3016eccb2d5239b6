# SPDX-License-Identifier: MIT
"""Tests of try-and-reject particle placement (docs/ldpm_geometry.md, 'Particle placement',
'Periodic RVE geometry' step 1).

Every placement is checked by brute force in ``tests/twin_placement.py``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import get_mix, sample_fuller_diameters
from hcg_fe2.geometry.shapes import Cylinder, NotchedBeam, Prism
from hcg_fe2.ldpm.placement import PlacementError, place_particles, place_particles_periodic
from hcg_fe2.ldpm.signed_distance import signed_distance_many
from tests import twin_placement as twin

MIX = get_mix("benchmark")
D0 = MIX.min_aggregate_diameter


def _place(shape, nodes, seed):
    rng = np.random.default_rng(seed)
    d = sample_fuller_diameters(MIX, MIX.simulated_particle_volume(shape.volume()), rng)
    return d, place_particles(d, shape, nodes, D0, rng)


def _check(shape, nodes, d, res):
    assert res.centres.shape == (d.size, 3) and np.array_equal(res.diameters, d)  # d is descending
    assert res.placed_volume == pytest.approx(math.pi / 6 * np.sum(d**3), rel=1e-12)
    assert res.target_volume == res.placed_volume and res.attempts >= d.size
    assert twin.min_pair_gap(res.centres, res.diameters) >= 0.2 * D0 - 1e-9
    assert twin.min_surface_margin(res.centres, res.diameters, nodes) >= 0.55 * D0 - 1e-9
    assert twin.inside_margin(shape, res.centres, res.diameters).min() >= -1e-9


@pytest.fixture(scope="module")
def prism_case():
    shape = Prism(100.0, 100.0, 200.0)
    nodes = twin.prism_surface_nodes(100.0, 100.0, 200.0, 9.0)
    d, res = _place(shape, nodes, seed=2024)
    return shape, nodes, d, res


def test_prism_placement_rules(prism_case):
    shape, nodes, d, res = prism_case
    assert 1300 < d.size < 1600
    _check(shape, nodes, d, res)


def test_prism_same_seed_same_result_and_different_seed_differs(prism_case):
    shape, nodes, d, res = prism_case
    d2, res2 = _place(shape, nodes, seed=2024)
    assert np.array_equal(d2, d) and np.array_equal(res2.centres, res.centres)
    assert res2.attempts == res.attempts
    _, res3 = _place(shape, nodes, seed=2025)
    n = min(res3.centres.shape[0], res.centres.shape[0])
    assert not np.allclose(res3.centres[:n], res.centres[:n])


def test_cylinder_placement_rules():
    shape = Cylinder(100.0, 100.0)
    nodes = twin.cylinder_surface_nodes(100.0, 100.0, 9.0)
    d, res = _place(shape, nodes, seed=5)
    _check(shape, nodes, d, res)


def test_notched_beam_no_sphere_enters_notch():
    shape = NotchedBeam(200.0, 50.0, 100.0, notch_width=5.0, notch_depth=30.0)
    nodes = twin.notched_beam_surface_nodes(shape, 9.0)
    d, res = _place(shape, nodes, seed=9)
    _check(shape, nodes, d, res)  # includes the independent slot/tip distance test
    code, params = shape.code()
    sd = signed_distance_many(code, params, res.centres)
    assert np.all(sd <= -0.5 * res.diameters + 1e-12)
    # some particles sit right next to the notch (the test is not vacuous)
    near = np.abs(res.centres[:, 0] - 100.0) < 0.5 * res.diameters + 6.0
    assert np.any(near & (res.centres[:, 2] < 30.0))


def test_kernel_matches_brute_force_twin():
    shape = Prism(40.0, 30.0, 35.0)
    nodes = twin.prism_surface_nodes(40.0, 30.0, 35.0, 9.0)
    d = sample_fuller_diameters(MIX, MIX.simulated_particle_volume(shape.volume()), np.random.default_rng(1))
    res = place_particles(d, shape, nodes, D0, np.random.default_rng(3))
    c_twin, d_twin, att_twin = twin.place_brute_force(d, shape, nodes, D0, np.random.default_rng(3))
    assert np.array_equal(res.diameters, d_twin)
    assert np.array_equal(res.centres, c_twin) and res.attempts == att_twin


def test_periodic_placement_and_twin():
    L = 60.0
    rng = np.random.default_rng(4)
    d = sample_fuller_diameters(MIX, MIX.simulated_particle_volume(L**3), rng)
    res = place_particles_periodic(d, L, D0, np.random.default_rng(8))
    assert np.all(res.centres >= 0.0) and np.all(res.centres < L)
    assert twin.min_pair_gap(res.centres, res.diameters, box_length=L) >= 0.2 * D0 - 1e-9
    # particles straddle the faces (periodic), which a bounded placement would forbid
    r = res.diameters[:, None] / 2
    assert np.any((res.centres < r) | (res.centres > L - r))
    c_twin, _, att = twin.place_brute_force_periodic(d, L, D0, np.random.default_rng(8))
    assert np.array_equal(res.centres, c_twin) and res.attempts == att


def test_periodic_box_too_small():
    with pytest.raises(InputError, match="box_length"):
        place_particles_periodic([12.0, 6.0], 20.0, D0, np.random.default_rng(0))


def test_bad_placement_inputs():
    rng = np.random.default_rng(0)
    shape = Prism(50.0, 50.0, 50.0)
    with pytest.raises(InputError, match="diameters"):
        place_particles([6.0, -1.0], shape, None, D0, rng)
    with pytest.raises(InputError, match="surface_nodes"):
        place_particles([6.0], shape, np.zeros((4, 2)), D0, rng)
    with pytest.raises(InputError, match="gap_factor"):
        place_particles([6.0], shape, None, D0, rng, gap_factor=-0.1)
    with pytest.raises(InputError, match="rng"):
        place_particles([6.0], shape, None, D0, 42)
    with pytest.raises(InputError, match="d0"):
        place_particles([6.0], shape, None, 0.0, rng)


def test_placement_failure_is_clear_and_fast():
    shape = Prism(30.0, 30.0, 30.0)
    d = np.full(100, 6.0)  # 100 · 113 mm³ = 42 % of 27 000 mm³ with gaps: impossible
    with pytest.raises(PlacementError) as e:
        place_particles(d, shape, None, D0, np.random.default_rng(0), max_attempts_per_particle=2000)
    msg = str(e.value)
    assert "diameter 6 mm" in msg and "particles placed" in msg and "too high" in msg
    with pytest.raises(PlacementError, match="periodic"):
        place_particles_periodic(np.full(200, 6.0), 30.0, D0, np.random.default_rng(0),
                                 max_attempts_per_particle=2000)
    with pytest.raises(PlacementError, match="exceeds"):
        place_particles([40.0], shape, None, D0, np.random.default_rng(0))
