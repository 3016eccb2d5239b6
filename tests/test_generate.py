# SPDX-License-Identifier: MIT
"""Generated specimens (the whole pipeline): placement rules, volumes, tiling, seeds, HDF5, CLI."""
from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest
from scipy.spatial import cKDTree

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.geometry.shapes import Cylinder, DogBone, NotchedBeam, Prism, make_shape
from hcg_fe2.geometry.specimen import generate_specimen
from hcg_fe2.ldpm.signed_distance import signed_distance_many

BENCHMARK = get_mix("benchmark")

CASES = {
    "prism": (BENCHMARK, Prism(100.0, 100.0, 200.0)),
    "cylinder": (BENCHMARK, Cylinder(100.0, 200.0)),
    "notched_beam": (BENCHMARK, NotchedBeam(100.0, 100.0, 200.0, 5.0, 102.5)),
    "dogbone": (BENCHMARK, DogBone()),
    "deep_beam": (get_mix("C30"), make_shape("deep_beam", ["B2"])),
}

_cache: dict = {}


def specimen(name, seed=7):
    key = (name, seed)
    if key not in _cache:
        mix, shape = CASES[name]
        _cache[key] = generate_specimen(mix, shape, seed)
    return _cache[key]


def _surface_polyhedron_volume(spec) -> float:
    """Volume enclosed by the surface triangulation (divergence theorem)."""
    x = spec.nodes[spec.surface_triangles]
    return float(np.einsum("ij,ij->i", x[:, 0], np.cross(x[:, 1], x[:, 2])).sum() / 6.0)


@pytest.mark.parametrize("name", list(CASES))
def test_placement_rules_and_volumes(name):
    spec = specimen(name)
    mix, shape = CASES[name]
    d0, da = mix.min_aggregate_diameter, mix.max_aggregate_diameter
    target = mix.simulated_particle_volume(shape.volume())
    placed = spec.placed_particle_volume
    # placed volume just below the target (Fuller sampling stops below V_a0)
    assert placed <= target
    assert placed > target - math.pi * da**3 / 6.0
    part = spec.diameters > 0
    x, r = spec.nodes[part], spec.diameters[part] / 2
    # minimum surface-to-surface gap >= 0.2 d0 (all pairs closer than 2 r_max + gap)
    tree = cKDTree(x)
    pairs = tree.query_pairs(2 * r.max() + 0.2 * d0, output_type="ndarray")
    gaps = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1) - r[pairs[:, 0]] - r[pairs[:, 1]]
    assert gaps.min() >= 0.2 * d0 * (1 - 1e-12), f"min gap {gaps.min()} < 0.2 d0"
    # clearance from surface nodes >= r + 0.55 d0
    surf = spec.nodes[~part]
    dist, _ = cKDTree(surf).query(x)
    assert np.all(dist - r >= 0.55 * d0 * (1 - 1e-12)), f"min clearance {np.min(dist - r)}"
    # every particle inside the specimen
    code, params = shape.code()
    assert np.all(signed_distance_many(code, params, x) <= -r + 1e-9)
    # surface nodes on the surface
    assert np.abs(signed_distance_many(code, params, surf)).max() < 1e-6


@pytest.mark.parametrize("name", list(CASES))
def test_cells_tile_the_surface_polyhedron(name):
    spec = specimen(name)
    mix, shape = CASES[name]
    v_surface = _surface_polyhedron_volume(spec)
    # the polyhedron of the surface nodes approximates the shape (curved faces are faceted)
    assert abs(v_surface - shape.volume()) / shape.volume() < 0.01
    f, c = spec.facets, spec.cells
    assert abs(f.volume.sum() - v_surface) / v_surface < 1e-4
    assert abs(f.volume_signed.sum() - v_surface) / v_surface < 1e-10
    assert abs(c.volume_signed.sum() - v_surface) / v_surface < 1e-10
    assert abs(c.volume.sum() - v_surface) / v_surface < 1e-4
    # A is the absolute projected area: facets whose construction points fall outside a tiny tet
    # (close surface nodes at a notch tip) break the exact identity slightly (issue: 1e-4)
    assert abs((f.area * f.length).sum() / 3 - v_surface) / v_surface < 1e-4
    # no tetrahedron outside the specimen (non-convex shapes in particular)
    code, params = shape.code()
    centroids = spec.nodes[spec.tets].mean(axis=1)
    assert signed_distance_many(code, params, centroids).max() <= 1e-9
    # masses: Σ m = ρ Σ V
    assert np.isclose(c.mass.sum(), spec.density * c.volume.sum(), rtol=1e-12)


def test_same_seed_same_arrays_other_seed_other_placement():
    mix, shape = CASES["prism"]
    a = specimen("prism", seed=7)
    b = generate_specimen(mix, shape, 7)
    for field in ("nodes", "diameters", "tets"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.array_equal(a.facets.area, b.facets.area)
    c = generate_specimen(mix, shape, 8)
    part = a.diameters > 0
    assert a.nodes[part].shape != c.nodes[c.diameters > 0].shape or not np.allclose(
        a.nodes[part], c.nodes[c.diameters > 0])


def test_hdf5_round_trip(tmp_path):
    from hcg_fe2.io.hdf5 import load_specimen, save_specimen

    spec = specimen("notched_beam")
    path = save_specimen(spec, tmp_path / "notched.h5")
    with h5py.File(path) as h5:
        for name in ("/nodes/x", "/nodes/diameter", "/tets", "/facets/node_a", "/facets/node_b", "/facets/tet",
                     "/facets/area", "/facets/length", "/facets/volume", "/facets/centroid", "/facets/normal",
                     "/cells/volume", "/cells/mass"):
            assert name in h5, name
        assert h5["/nodes/x"].shape == spec.nodes.shape
        assert h5["/facets/centroid"].shape == (spec.n_facets, 3)
        assert h5.attrs["seed"] == 7
        assert json.loads(h5.attrs["mix"])["name"] == "benchmark"
        assert h5.attrs["package_version"]
    back = load_specimen(path)
    assert np.array_equal(back.nodes, spec.nodes)
    assert np.array_equal(back.facets.normal, spec.facets.normal)
    assert np.array_equal(back.cells.mass, spec.cells.mass)
    assert back.seed == 7 and back.mix == spec.mix and back.shape == spec.shape
    assert not list(tmp_path.glob(".*tmp")), "temporary file left behind"


@pytest.mark.parametrize("kwargs, word", [
    (dict(mix="benchmark", shape=("prism", [20, 100, 100])), "too small"),
    (dict(mix="benchmark", shape=("prism", [-1, 100, 100])), "lx"),
    (dict(mix="benchmark", shape=("sphere", [10])), "shape"),
    (dict(mix="C99", shape=("prism", [100, 100, 100])), "C99"),
])
def test_bad_input_is_refused_before_work(kwargs, word):
    with pytest.raises(InputError, match=word):
        mix = get_mix(kwargs["mix"])
        shape = make_shape(*kwargs["shape"])
        generate_specimen(mix, shape, 1)


def test_bad_spacing_and_seed():
    mix, shape = CASES["prism"]
    with pytest.raises(InputError, match="surface_spacing"):
        generate_specimen(mix, shape, 1, surface_spacing=3.0)
    with pytest.raises(InputError, match="seed"):
        generate_specimen(mix, shape, -3)


def test_cli_generate_and_import(tmp_path, capsys):
    from pathlib import Path

    from hcg_fe2.cli import main

    out = tmp_path / "out.h5"
    assert main(["generate", "--mix", "C40", "--shape", "prism", "--size", "100", "100", "200", "--seed", "1",
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    for word in ("particles:", "nodes:", "tets:", "facets:", "placed", "target", "wall time"):
        assert word in text
    with h5py.File(out) as h5:
        assert h5.attrs["seed"] == 1
        assert h5["/nodes/x"].shape[0] == h5["/nodes/diameter"].shape[0]
    prefix = Path(__file__).parent / "data" / "ldpm-benchmarks" / "prism100x100x200" / "prism100x100x200"
    out2 = tmp_path / "wb.h5"
    assert main(["import-workbench", str(prefix), "--d0", "6", "-o", str(out2)]) == 0
    text = capsys.readouterr().out
    assert "tets: 12637" in text and "nodes: 2533" in text
    # bad input: exit code 2 and a message naming the parameter
    assert main(["generate", "--mix", "C40", "--shape", "prism", "--size", "10", "100", "200", "-o",
                 str(tmp_path / "x.h5")]) == 2
    assert "too small" in capsys.readouterr().err
    assert main(["import-workbench", str(tmp_path / "missing"), "-o", str(tmp_path / "y.h5")]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["generate", "--mix", "C40", "-o", str(tmp_path / "bad.txt")]) == 2
    assert "--output" in capsys.readouterr().err


def test_hxt_steiner_point_falls_back_to_delaunay():
    """Seed 2 in a 60 mm cube makes gmsh's HXT insert a Steiner point: the classic Delaunay
    kernel is used instead and the specimen still tiles its volume with the given nodes only."""
    spec = generate_specimen(BENCHMARK, Prism(60.0, 60.0, 60.0), 2)
    assert spec.nodes.shape[0] == spec.tets.max() + 1
    assert abs(spec.facets.volume_signed.sum() - 60.0**3) / 60.0**3 < 1e-12
