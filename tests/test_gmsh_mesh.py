# SPDX-License-Identifier: MIT
"""Tests of the gmsh surface triangulation and constrained tetrahedralization
(docs/ldpm_geometry.md, 'Surface nodes', 'Tetrahedralization')."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

pytest.importorskip("gmsh")

from hcg_fe2.errors import InputError  # noqa: E402
from hcg_fe2.geometry.gmsh_mesh import (  # noqa: E402
    MeshingError, SurfaceMesh, build_surface_mesh, tet_volumes, tetrahedralize)
from hcg_fe2.geometry.shapes import Cylinder, DogBone, NotchedBeam, Prism  # noqa: E402
from hcg_fe2.ldpm.signed_distance import signed_distance_many  # noqa: E402

D0 = 6.0
SPACING = 9.0
SHAPES = {
    "prism": Prism(100, 100, 200),
    "cylinder": Cylinder(100, 200),
    "notched_beam": NotchedBeam(100, 100, 200, 5, 102.5),
    "dogbone": DogBone(),
}


def _size(shape) -> float:
    lo, hi = shape.bounds()
    return float(np.max(hi - lo))


def _sd(shape, x):
    code, params = shape.code()
    return signed_distance_many(code, params, np.ascontiguousarray(x, dtype=float))


def _interior_points(shape, n_max=1500, clearance=5.0, min_dist=4.0, seed=0):
    """Random points with signed distance < -clearance, greedily thinned to >= min_dist apart."""
    rng = np.random.default_rng(seed)
    lo, hi = shape.bounds()
    p = rng.uniform(lo, hi, size=(6 * n_max, 3))
    p = p[_sd(shape, p) < -clearance]
    tree = cKDTree(p)
    blocked = np.zeros(len(p), bool)
    keep = []
    for i in range(len(p)):
        if blocked[i]:
            continue
        keep.append(i)
        blocked[tree.query_ball_point(p[i], min_dist)] = True
        if len(keep) == n_max:
            break
    return p[keep]


@pytest.fixture(scope="module")
def surfaces():
    return {name: build_surface_mesh(shape, SPACING) for name, shape in SHAPES.items()}


@pytest.fixture(scope="module")
def volumes(surfaces):
    out = {}
    for name, shape in SHAPES.items():
        pts = _interior_points(shape)
        out[name] = (pts, tetrahedralize(shape, surfaces[name], pts, SPACING))
    return out


@pytest.mark.parametrize("name", list(SHAPES))
def test_surface_nodes_on_surface_and_planes_exact(surfaces, name):
    shape, surf = SHAPES[name], surfaces[name]
    assert isinstance(surf, SurfaceMesh)
    assert surf.nodes.dtype == np.float64 and surf.triangles.dtype == np.int64
    assert surf.nodes.shape[1] == 3 and surf.triangles.shape[1] == 3
    assert np.unique(surf.triangles).size == surf.n_nodes  # every node used, ids 0..S-1
    assert np.max(np.abs(_sd(shape, surf.nodes))) < 1e-9 * _size(shape)
    # planar axis-aligned faces: nodes near the plane are exactly on it
    lo, hi = shape.bounds()
    axes = [2] if name == "cylinder" else [0, 1, 2]
    planes = [(ax, v) for ax in axes for v in (lo[ax], hi[ax])]
    if name == "notched_beam":
        planes += [(0, 47.5), (0, 52.5)]
    for axis, value in planes:
        near = np.abs(surf.nodes[:, axis] - value) < 1e-6
        assert near.any()
        assert np.all(surf.nodes[near, axis] == value), (axis, value)


@pytest.mark.parametrize("name", list(SHAPES))
def test_surface_spacing_in_d0_2d0(surfaces, name):
    stats = surfaces[name].spacing_stats()
    assert D0 <= stats["median"] <= 2 * D0
    assert 0 < stats["min"] <= stats["median"] <= stats["max"] <= 1.1 * 2 * D0


@pytest.mark.parametrize("name", list(SHAPES))
def test_surface_closed_and_outward(surfaces, name):
    shape, surf = SHAPES[name], surfaces[name]
    tri = surf.triangles
    # closed and consistently oriented: every directed edge appears once, its reverse once
    directed = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    keys = directed[:, 0] * surf.n_nodes + directed[:, 1]
    rkeys = directed[:, 1] * surf.n_nodes + directed[:, 0]
    assert np.unique(keys).size == keys.size
    assert np.array_equal(np.sort(keys), np.sort(rkeys))
    # outward: the signed distance grows along every triangle normal
    a, b, c = (surf.nodes[tri[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    g = (a + b + c) / 3
    delta = 0.05
    assert np.all(_sd(shape, g + delta * n) > _sd(shape, g - delta * n))
    assert surf.enclosed_volume() > 0


@pytest.mark.parametrize("name", list(SHAPES))
def test_enclosed_volume(surfaces, name):
    shape, surf = SHAPES[name], surfaces[name]
    rel = abs(surf.enclosed_volume() / shape.volume() - 1)
    assert rel < (1e-12 if name == "prism" else 1e-2)


def test_surface_mesh_deterministic(surfaces):
    again = build_surface_mesh(SHAPES["notched_beam"], SPACING)
    assert np.array_equal(again.nodes, surfaces["notched_beam"].nodes)
    assert np.array_equal(again.triangles, surfaces["notched_beam"].triangles)


@pytest.mark.parametrize("name", list(SHAPES))
def test_tetrahedralize_invariants(surfaces, volumes, name):
    shape, surf = SHAPES[name], surfaces[name]
    pts, tets = volumes[name]
    s, p = surf.n_nodes, len(pts)
    assert p > 300
    assert tets.dtype == np.int64 and tets.shape[1] == 4
    # no Steiner points, every node used
    assert np.array_equal(np.unique(tets), np.arange(s + p))
    nodes = np.vstack([surf.nodes, pts])
    vol = tet_volumes(nodes, tets)
    assert np.all(vol > 0)  # positively oriented, degenerate ones removed
    assert abs(vol.sum() / surf.enclosed_volume() - 1) < 1e-10
    centroids = nodes[tets].mean(axis=1)
    assert np.all(_sd(shape, centroids) <= 1e-9)
    # tiling: every surface triangle is a face of exactly one tet, other faces of at most two
    faces = np.sort(np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 2, 3]], tets[:, [0, 1, 3]],
                                    tets[:, [0, 1, 2]]]), axis=1)
    uniq, counts = np.unique(faces, axis=0, return_counts=True)
    assert counts.max() == 2
    once = {tuple(f) for f in uniq[counts == 1].tolist()}
    surf_faces = {tuple(f) for f in np.sort(surf.triangles, axis=1).tolist()}
    assert surf_faces <= once
    # the only other unmatched faces are the two diagonals of flat quads left by removing
    # zero-volume tets (mirror-symmetric surface meshes at box edges): pair them up
    extra = [set(f) for f in once - surf_faces]
    ell = 0.5 * SPACING
    for f in extra:
        partners = [g for g in extra if g != f and len(f | g) == 4]
        assert partners, f
        q = nodes[sorted(f | partners[0])]
        flat = abs(np.linalg.det(q[1:] - q[0])) / 6
        assert flat < 1e-9 * ell**3
    assert len(extra) <= 0.01 * len(surf_faces)


@pytest.mark.parametrize("name", ["notched_beam", "dogbone"])
def test_tetrahedralize_deterministic(surfaces, volumes, name):
    pts, tets = volumes[name]
    again = tetrahedralize(SHAPES[name], surfaces[name], pts, SPACING)
    assert np.array_equal(again, tets)


def test_no_tet_crosses_the_notch(surfaces, volumes):
    """No tet bridges the two notch faces (x = 47.5 and 52.5) below the notch tip."""
    surf = surfaces["notched_beam"]
    pts, tets = volumes["notched_beam"]
    x = np.vstack([surf.nodes, pts])[tets]
    low = x[:, :, 2].max(axis=1) < 100.0
    crosses = (x[:, :, 0].min(axis=1) < 47.5 + 1e-9) & (x[:, :, 0].max(axis=1) > 52.5 - 1e-9)
    assert not np.any(low & crosses)


def test_tetrahedralize_without_interior_points(surfaces):
    surf = surfaces["prism"]
    tets = tetrahedralize(SHAPES["prism"], surf, np.zeros((0, 3)), SPACING)
    vol = tet_volumes(surf.nodes, tets)
    assert abs(vol.sum() / 2e6 - 1) < 1e-10


def test_tetrahedralize_rejects_bad_input(surfaces):
    shape, surf = SHAPES["notched_beam"], surfaces["notched_beam"]
    with pytest.raises(InputError, match="not strictly inside"):
        tetrahedralize(shape, surf, np.array([[50.0, 50.0, 50.0]]), SPACING)  # inside the notch
    with pytest.raises(InputError, match="shape"):
        tetrahedralize(shape, surf, np.zeros((3, 2)), SPACING)
    with pytest.raises(InputError):
        build_surface_mesh(shape, -1.0)


def test_tetrahedralize_detects_mismatched_surface(surfaces):
    shape, surf = SHAPES["prism"], surfaces["prism"]
    with pytest.raises(MeshingError):
        tetrahedralize(shape, surf, _interior_points(shape, n_max=50), 11.0)
