# SPDX-License-Identifier: MIT
"""Tests of the periodic RVE: exact tiling, one copy per periodic tet, unwrapped facets, periodicity.

Benchmark mix (d0 = 6, da = 12 mm) in a 50 mm box (about 85 particles, 550 tets).
"""
from __future__ import annotations

import numpy as np
import pytest

import hcg_fe2.geometry.mix as mix_module
import hcg_fe2.ldpm.placement as placement_module
from hcg_fe2.errors import InputError
from hcg_fe2.geometry import periodic
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.geometry.periodic import (build_periodic_rve_from_points, extended_points, generate_periodic_rve,
                                       min_box_length, periodic_delaunay)
from hcg_fe2.ldpm import tessellation
from hcg_fe2.ldpm.tessellation import build_facets, tet_volumes

L = 50.0
SEED = 7


@pytest.fixture(scope="module")
def mix():
    return get_mix("benchmark")


@pytest.fixture(scope="module")
def rve(mix):
    return generate_periodic_rve(mix, L, SEED)


def canonical_keys(ids, shifts):
    """(T, 16) int64 rows identifying each tet up to a lattice translation.

    Vertices are sorted by master id and the shifts are taken relative to the first (smallest-id)
    vertex; two tets are lattice translates of each other iff their rows are equal.
    """
    ids = np.asarray(ids, dtype=np.int64)
    shifts = np.asarray(shifts, dtype=np.int64)
    order = np.argsort(ids, axis=1, kind="stable")
    ids_s = np.take_along_axis(ids, order, axis=1)
    sh_s = np.take_along_axis(shifts, order[:, :, None], axis=1)
    rel = sh_s - sh_s[:, :1]
    return np.concatenate([ids_s, rel.reshape(-1, 12)], axis=1)


def unique_rows(a):
    return np.unique(a, axis=0)


# ----------------------------------------------------------------------------- tiling identities
def test_volume_identities(rve):
    V = L**3
    assert rve.volume == V
    tv = tet_volumes(rve.tet_points().reshape(-1, 3), np.arange(4 * rve.n_tets).reshape(-1, 4))
    assert np.all(tv > 0.0)                                    # positively oriented
    assert abs(np.sum(tv) - V) <= 1e-12 * V
    f = rve.facets
    assert rve.n_facets == 12 * rve.n_tets
    assert abs(np.sum(f.area * f.length) - 3.0 * V) <= 1e-12 * 3.0 * V
    assert abs(np.sum(f.volume_signed) - V) <= 1e-12 * V
    assert abs(np.sum(rve.cells.volume_signed) - V) <= 1e-10 * V
    assert np.allclose(rve.cells.mass, rve.density * rve.cells.volume, rtol=1e-14)
    assert np.all(rve.cells.volume > 0.0)
    s = rve.summary()
    assert s["particles"] == rve.n_particles and s["tets"] == rve.n_tets
    assert abs(s["tet_volume_mm3"] - V) <= 1e-10 * V


def test_every_periodic_tet_exactly_once(rve):
    keys = canonical_keys(rve.tets, rve.tet_shifts)
    # each kept tet is stored in its canonical copy: min-id vertex at zero shift
    jmin = np.argmin(rve.tets, axis=1)
    assert np.all(rve.tet_shifts[np.arange(rve.n_tets), jmin] == 0)
    assert np.all(np.abs(rve.tet_shifts) <= 1)
    # no two kept tets are lattice translates of each other
    assert unique_rows(keys).shape[0] == rve.n_tets
    # no tet joins a particle with one of its own images
    srt = np.sort(rve.tets, axis=1)
    assert np.all(srt[:, 1:] != srt[:, :-1])
    # the kept set = all distinct periodic tets of the extended Delaunay with a vertex in the cell
    from scipy.spatial import Delaunay
    pts, master, shift = extended_points(rve.nodes, L, rve.margin)
    simp = Delaunay(pts, qhull_options=periodic.QHULL_OPTIONS).simplices
    ids, shs = master[simp], shift[simp]
    touches_cell = np.any(np.all(shs == 0, axis=2), axis=1)
    assert rve.n_removed_tets == 0
    seen = unique_rows(canonical_keys(ids[touches_cell], shs[touches_cell]))
    assert np.array_equal(seen, unique_rows(keys))


def test_thin_image_layer_is_thickened_to_the_same_triangulation(rve):
    thin = periodic_delaunay(rve.nodes, L, margin=2.0)
    assert thin.margin > 2.0
    assert np.array_equal(unique_rows(canonical_keys(thin.tets, thin.tet_shifts)),
                          unique_rows(canonical_keys(rve.tets, rve.tet_shifts)))


# ----------------------------------------------------------------------------- facets
def test_facet_edges_are_unwrapped_and_short(rve):
    f = rve.facets
    assert np.array_equal(periodic.FACET_PAIRS, tessellation.FACET_PAIRS)
    k = np.arange(rve.n_facets) % 12
    assert np.array_equal(f.node_a, rve.tets[f.tet, periodic.FACET_PAIRS[k, 0]])
    assert np.array_equal(f.node_b, rve.tets[f.tet, periodic.FACET_PAIRS[k, 1]])
    edge = rve.nodes[f.node_b] + L * rve.facet_shift_b - rve.nodes[f.node_a] - L * rve.facet_shift_a
    assert np.allclose(edge, rve.edge_vectors(), rtol=0, atol=0)
    length = np.linalg.norm(edge, axis=1)
    assert np.all(length < 0.5 * L)
    assert np.allclose(length, f.length, rtol=1e-13)
    assert np.allclose(edge / length[:, None], f.normal, rtol=0, atol=1e-13)
    # below L/2 the true edge is also the minimum image of the wrapped difference
    raw = rve.nodes[f.node_b] - rve.nodes[f.node_a]
    assert np.allclose(raw - L * np.round(raw / L), edge, rtol=0, atol=1e-12 * L)
    # lever arms refer to the unwrapped particle positions
    xa = rve.nodes[f.node_a] + L * rve.facet_shift_a
    xb = rve.nodes[f.node_b] + L * rve.facet_shift_b
    assert np.allclose(f.lever_a, f.centroid - xa, rtol=0, atol=1e-12 * L)
    assert np.allclose(f.lever_b, f.centroid - xb, rtol=0, atol=1e-12 * L)


def test_facets_match_the_nonperiodic_kernel_on_unwrapped_tets(rve):
    T = rve.n_tets
    nodes_u = rve.tet_points().reshape(-1, 3)
    d_u = rve.diameters[rve.tets].reshape(-1)
    ref = build_facets(nodes_u, d_u, np.arange(4 * T).reshape(T, 4))
    f = rve.facets
    scale = L
    for name in ("vertices", "centroid", "lever_a", "lever_b"):
        assert np.allclose(getattr(f, name), getattr(ref, name), rtol=0, atol=1e-13 * scale), name
    for name in ("normal", "tangent_m", "tangent_l"):
        assert np.allclose(getattr(f, name), getattr(ref, name), rtol=0, atol=1e-13), name
    for name in ("area", "length", "volume", "volume_signed", "cone_volume_a", "cone_volume_b"):
        a, b = getattr(f, name), getattr(ref, name)
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max()), name


# ----------------------------------------------------------------------------- periodicity
def test_tessellation_does_not_depend_on_the_origin(rve):
    rng = np.random.default_rng(2024)
    t = rng.random(3) * L
    moved = rve.nodes + t
    wrap = np.floor(moved / L).astype(np.int64)               # images crossed by each node
    other = build_periodic_rve_from_points(moved, rve.diameters, L, rve.min_diameter, rve.density)
    assert np.allclose(other.nodes, moved - L * wrap, rtol=0, atol=1e-12 * L)
    assert other.n_tets == rve.n_tets
    # same multiset of facet areas and lengths
    for name in ("area", "length", "volume_signed"):
        a = np.sort(getattr(rve.facets, name))
        b = np.sort(getattr(other.facets, name))
        assert np.allclose(a, b, rtol=1e-9, atol=0), name
    # the same periodic tets: a vertex (id, s) of the old cell is (id, s + wrap[id]) in the new one
    moved_shifts = rve.tet_shifts.astype(np.int64) + wrap[rve.tets]
    assert np.array_equal(unique_rows(canonical_keys(rve.tets, moved_shifts)),
                          unique_rows(canonical_keys(other.tets, other.tet_shifts)))
    # and the same cells per particle
    assert np.allclose(other.cells.volume_signed, rve.cells.volume_signed, rtol=1e-9)
    assert np.allclose(other.cells.rotational_inertia, rve.cells.rotational_inertia, rtol=1e-9)


def test_same_seed_same_rve_other_seed_other_rve(mix, rve):
    again = generate_periodic_rve(mix, L, SEED)
    for name in ("nodes", "diameters", "tets", "tet_shifts", "facet_shift_a", "facet_shift_b"):
        assert np.array_equal(getattr(again, name), getattr(rve, name)), name
    for name in ("area", "centroid", "vertices", "volume_signed"):
        assert np.array_equal(getattr(again.facets, name), getattr(rve.facets, name)), name
    assert again.seed == SEED and again.mix is mix
    other = generate_periodic_rve(mix, L, SEED + 1)
    assert other.seed == SEED + 1
    n = min(other.n_particles, rve.n_particles)
    assert not np.allclose(other.nodes[:n], rve.nodes[:n])
    assert abs(np.sum(other.facets.volume_signed) - L**3) <= 1e-12 * L**3


# ----------------------------------------------------------------------------- refusals
def test_too_small_box_is_refused_before_any_work(mix, monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("work started before validation")

    monkeypatch.setattr(mix_module, "sample_fuller_diameters", boom)
    monkeypatch.setattr(placement_module, "place_particles_periodic", boom)
    l_min = min_box_length(mix)
    assert l_min == 4.0 * mix.max_aggregate_diameter == 48.0
    with pytest.raises(InputError, match=r"RVE too small: box_length = 30 mm must be ≥ 4·da = 48 mm"):
        generate_periodic_rve(mix, 30.0, 0)
    with pytest.raises(InputError, match="box_length"):
        generate_periodic_rve(mix, l_min - 1e-9, 0)
    for bad in (-1, 1.5, True, "3", None):
        with pytest.raises(InputError, match="seed"):
            generate_periodic_rve(mix, L, bad)
    with pytest.raises(InputError, match="box_length"):
        generate_periodic_rve(mix, float("nan"), 0)


def test_particle_meeting_its_own_image_is_refused():
    rng = np.random.default_rng(0)
    centres = rng.random((6, 3)) * 10.0
    with pytest.raises(InputError, match=r"RVE too small: box_length = 10 mm"):
        build_periodic_rve_from_points(centres, np.full(6, 1.0), 10.0, 1.0)


def test_bad_points_are_refused():
    with pytest.raises(InputError, match="diameters"):
        build_periodic_rve_from_points(np.zeros((5, 3)), np.ones(4), 10.0, 1.0)
    with pytest.raises(InputError, match="diameters"):
        build_periodic_rve_from_points(np.random.default_rng(1).random((5, 3)), np.zeros(5), 10.0, 1.0)
    with pytest.raises(InputError, match=r"\[0, box_length\)"):
        periodic_delaunay(np.full((5, 3), 11.0), 10.0)


def test_degenerate_lattice_tiles_exactly_or_is_refused():
    g = (np.arange(6) + 0.5) * 2.0
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)   # cospherical everywhere
    try:
        dt = periodic_delaunay(x, 12.0)
    except InputError as err:
        assert "degenerate" in str(err)
    else:
        assert abs(np.sum(tet_volumes(dt.tet_points.reshape(-1, 3),
                                      np.arange(4 * dt.tets.shape[0]).reshape(-1, 4))) - 12.0**3) < 1e-9 * 12.0**3
    # a tiny periodic-consistent perturbation makes it generic: exact tiling
    y = x + 1e-6 * np.random.default_rng(3).standard_normal(x.shape)
    dt = periodic_delaunay(y, 12.0)
    vol = tet_volumes(dt.tet_points.reshape(-1, 3), np.arange(4 * dt.tets.shape[0]).reshape(-1, 4))
    assert abs(np.sum(vol) - 12.0**3) <= 1e-12 * 12.0**3


# ----------------------------------------------------------------------------- hcg-fe2 info
def test_info_of_a_saved_rve_reports_the_unwrapped_longest_edge(rve, tmp_path, capsys):
    """``hcg-fe2 info`` of a periodic RVE file: valid JSON (no NaN), the longest edge of the
    image-shifted tetrahedra (= the Delaunay's value, < L/2) and a null image-layer margin."""
    import json

    from hcg_fe2.cli import main
    from hcg_fe2.io.hdf5 import save_specimen

    path = save_specimen(rve, tmp_path / "rve.h5")
    assert main(["info", str(path)]) in (0, None)

    def no_nan(token):
        raise AssertionError(f"info printed {token}")

    s = json.loads(capsys.readouterr().out, parse_constant=no_nan)
    assert np.isfinite(rve.max_edge_length)
    assert abs(s["max_edge_length_mm"] - rve.max_edge_length) <= 1e-12 * L
    assert 0.0 < s["max_edge_length_mm"] < 0.5 * L
    assert s["margin_mm"] is None
