# SPDX-License-Identifier: MIT
"""Tests of hcg_fe2.ldpm.tessellation: facet table, regression data of docs/ldpm_geometry.md,
'Regression tetrahedra', NumPy twin,
volume partition on the benchmark meshes, cell mass and rotational inertia."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.shapes import DogBone, NotchedBeam
from hcg_fe2.geometry.workbench import import_workbench, read_workbench
from hcg_fe2.ldpm.tessellation import (FACET_FACES, FACET_PAIRS, FacetData, build_facets,
                                       cell_properties, clean_tets, tessellate_kernel, tet_volumes)
from tests.twin_tessellation import twin_tessellate

DATA = Path(__file__).parent / "data" / "ldpm-benchmarks"
RHO = 2.338e-9


def prefix(name: str) -> str:
    return str(DATA / name / name)


# ---------------------------------------------------------------------------------------------
# facet table
# ---------------------------------------------------------------------------------------------

def test_facet_table_matches_spec_2_3():
    pairs = [(0, 1), (0, 1), (0, 2), (0, 2), (0, 3), (0, 3), (1, 2), (1, 2), (1, 3), (1, 3), (2, 3), (2, 3)]
    faces = [2, 3, 1, 3, 1, 2, 0, 3, 0, 2, 0, 1]
    assert FACET_PAIRS.shape == (12, 2) and FACET_FACES.shape == (12,)
    assert [tuple(p) for p in FACET_PAIRS.tolist()] == pairs
    assert FACET_FACES.tolist() == faces
    for (a, b), f in zip(pairs, faces):  # the face used contains the edge (is opposite c or d)
        assert a < b and f not in (a, b)


# ---------------------------------------------------------------------------------------------
# Workbench regression tetrahedra (docs/ldpm_geometry.md, 'Regression tetrahedra')
# ---------------------------------------------------------------------------------------------

IRR_T = [0.665594755, 0.922911841, 1.015951510]
IRR_F = [[0.513840695, 1.262604523, 1.384845216], [0.207935376, 0.766355514, 0.303114324],
         [1.208520758, 1.076060223, 1.319452351], [0.703400330, 0.665924409, 1.014470557]]
IRR_E = {(0, 1): [1.478571429, 0.717857143, 1.435714286], (0, 2): [0.097014250, 0.225746438, 0.0],
         (0, 3): [0.782732684, 0.869069266, 0.434534633], (1, 2): [0.517206180, 1.005735393, 1.517206180],
         (1, 3): [1.294126130, 1.735291290, 2.058834841], (2, 3): [-0.281980108, 1.218019893, 0.478679928]}
IRR_AREA = [0.07896114821, 0.06710432382, 0.1566771334, 0.1213850215, 0.1489389089, 0.1509226519,
            0.06354807747, 0.05848029165, 0.1542988889, 0.146512116, 0.1719649281, 0.171131292]
IRR_VOL = [0.09212133958, 0.07828837779, 0.1076660617, 0.08341387749, 0.1137539707, 0.1152690794,
           0.09233321591, 0.08496989383, 0.1311288409, 0.1245113564, 0.1344311681, 0.1337794849]
IRR_CENTROID = [[1.117562314, 0.905609736, 1.257039382], [0.949188838, 0.768897798, 1.155378784],
                [0.323514794, 0.638337931, 0.439688612], [0.488669778, 0.604860896, 0.676807356],
                [0.552087605, 0.852778874, 0.584533489], [0.885616065, 0.956013777, 0.923312831],
                [0.565547210, 1.063750586, 1.306000969], [0.628733755, 0.864857215, 1.182542749],
                [0.824520527, 1.306935885, 1.486543856], [1.056080548, 1.244754451, 1.464746234],
                [0.299151781, 1.134512086, 0.959825552], [0.197183341, 0.969095749, 0.599248588]]
TOL = 1e-8


def _wb_facets(name):
    """Facets of a single-tet Workbench file, tet in the stored (Workbench) node order."""
    w = read_workbench(prefix(name))
    assert np.all(w.diameters > 0)  # all four nodes are particles: no fictitious surface diameter
    return w, build_facets(w.nodes, w.diameters, w.tets)


def test_irregular_tet_points_areas_volumes_centroids():
    w, f = _wb_facets("tet-irregular")
    assert f.n_facets == 12
    assert np.allclose(tet_volumes(w.nodes, w.tets), -1.291666666666667, atol=1e-12)  # stored orientation
    np.testing.assert_allclose(f.vertices[:, 0], np.tile(IRR_T, (12, 1)), atol=TOL, rtol=0)
    for k in range(12):
        a, b = FACET_PAIRS[k]
        p2, p3 = f.vertices[k, 1], f.vertices[k, 2]
        fk, eab = np.array(IRR_F[FACET_FACES[k]]), np.array(IRR_E[(a, b)])
        ok = (np.allclose(p2, fk, atol=TOL, rtol=0) and np.allclose(p3, eab, atol=TOL, rtol=0)) or \
             (np.allclose(p3, fk, atol=TOL, rtol=0) and np.allclose(p2, eab, atol=TOL, rtol=0))
        assert ok, f"facet {k}: vertices {p2}, {p3} != F{FACET_FACES[k]} {fk}, E{a}{b} {eab}"
        # orientation: (P2 - P1) x (P3 - P1) along a -> b
        nraw = np.cross(p2 - f.vertices[k, 0], p3 - f.vertices[k, 0])
        assert nraw @ (w.nodes[b] - w.nodes[a]) > 0
    np.testing.assert_allclose(f.area, IRR_AREA, atol=TOL, rtol=0)
    np.testing.assert_allclose(f.volume, IRR_VOL, atol=TOL, rtol=0)
    np.testing.assert_allclose(f.centroid, IRR_CENTROID, atol=TOL, rtol=0)
    assert f.node_a.tolist() == FACET_PAIRS[:, 0].tolist() and f.node_b.tolist() == FACET_PAIRS[:, 1].tolist()
    assert np.all(f.orientation == 1)
    np.testing.assert_allclose(f.volume_signed, f.area * f.length / 3, rtol=1e-13)
    assert abs(f.volume.sum() - 7.75 / 6) < 1e-12, f.volume.sum()
    np.testing.assert_allclose(f.length, [np.linalg.norm(w.nodes[b] - w.nodes[a]) for a, b in FACET_PAIRS])
    np.testing.assert_allclose(f.lever_a, f.centroid - w.nodes[f.node_a], atol=1e-15)
    np.testing.assert_allclose(f.lever_b, f.centroid - w.nodes[f.node_b], atol=1e-15)
    # frame orthonormal, right-handed, n = edge direction
    for u, v in ((f.normal, f.tangent_m), (f.normal, f.tangent_l), (f.tangent_m, f.tangent_l)):
        assert np.abs(np.einsum("ij,ij->i", u, v)).max() < 1e-15
    np.testing.assert_allclose(np.cross(f.normal, f.tangent_m), f.tangent_l, atol=1e-15)
    for v in (f.normal, f.tangent_m, f.tangent_l):
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-15)


def test_irregular_tet_import_reorients_but_keeps_geometry():
    """import_workbench orients the (negative) stored tet positively: same facets, other order."""
    spec = import_workbench(prefix("tet-irregular"))
    assert spec.tets.tolist() != [[0, 1, 2, 3]] and tet_volumes(spec.nodes, spec.tets)[0] > 0
    got = {}
    for k in range(12):
        ga, gb = spec.tets[0, FACET_PAIRS[k]]
        gface = spec.tets[0, FACET_FACES[k]]  # global node opposite the face used
        got[(min(ga, gb), max(ga, gb), gface)] = (spec.facets.area[k], spec.facets.volume[k])
    for k in range(12):
        a, b = FACET_PAIRS[k]
        area, vol = got[(a, b, FACET_FACES[k])]
        assert abs(area - IRR_AREA[k]) < TOL and abs(vol - IRR_VOL[k]) < TOL


def test_regular_tet_all_facets_equal():
    w, f = _wb_facets("tet-regular")
    np.testing.assert_allclose(f.area, 0.02946278255, atol=TOL, rtol=0)
    np.testing.assert_allclose(f.volume, 0.009820927516, atol=TOL, rtol=0)
    np.testing.assert_allclose(f.length, 1.0, atol=1e-9)
    # the tet point of a regular tet with equal radii is its centroid
    np.testing.assert_allclose(f.vertices[:, 0], np.tile(w.nodes.mean(axis=0), (12, 1)), atol=1e-9)
    assert abs(f.volume_signed.sum() - abs(tet_volumes(w.nodes, w.tets)[0])) < 1e-15


# ---------------------------------------------------------------------------------------------
# kernel = NumPy twin
# ---------------------------------------------------------------------------------------------

def _random_cloud(seed, n=90, size=10.0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.0, size, (n, 3))
    tets = Delaunay(pts).simplices.astype(np.int64)  # mixed orientations on purpose
    radii = rng.uniform(0.05, 1.2, n)
    return pts, tets, radii


@pytest.mark.parametrize("seed", [1, 2])
def test_kernel_equals_numpy_twin(seed):
    pts, tets, radii = _random_cloud(seed)
    assert np.any(tet_volumes(pts, tets) < 0) and np.any(tet_volumes(pts, tets) > 0)
    f = build_facets(pts, 2.0 * radii, tets)
    twin = twin_tessellate(pts[tets], radii[tets])
    for name, ref in twin.items():
        got = getattr(f, name)
        assert got.shape == ref.shape, name
        scale = max(1.0, float(np.abs(ref).max()))
        err = float(np.abs(got - ref).max())
        assert err <= 1e-12 * scale, f"{name}: max |kernel - twin| = {err:.3g} (scale {scale:.3g})"
    # the raw kernel returns the same arrays
    raw = tessellate_kernel(np.ascontiguousarray(pts[tets]), np.ascontiguousarray(radii[tets]))
    assert np.array_equal(raw[5], f.area)
    # exact partition of every tet by the signed cone volumes, also on folded facets
    per_tet = np.bincount(f.tet, weights=f.volume_signed, minlength=len(tets))
    np.testing.assert_allclose(per_tet, np.abs(tet_volumes(pts, tets)), rtol=1e-11)
    np.testing.assert_allclose(f.volume_signed, f.orientation * f.area * f.length / 3, rtol=1e-11, atol=1e-14)


def test_tet_points_override_translates_geometry():
    """Periodic images: passing shifted coordinates moves the facets, ids come from ``tets``."""
    pts, tets, radii = _random_cloud(3, n=40)
    rng = np.random.default_rng(4)
    shift = rng.integers(-1, 2, (len(tets), 1, 3)) * 10.0 * np.ones((1, 4, 1))
    f0 = build_facets(pts, 2 * radii, tets)
    f1 = build_facets(pts, 2 * radii, tets, tet_points=pts[tets] + shift)
    np.testing.assert_allclose(f1.centroid, f0.centroid + np.repeat(shift[:, 0], 12, axis=0), atol=1e-12)
    for name in ("area", "length", "volume_signed", "lever_a", "lever_b", "inertia_a", "normal"):
        np.testing.assert_allclose(getattr(f1, name), getattr(f0, name), rtol=1e-10, atol=1e-12)
    assert np.array_equal(f1.node_a, f0.node_a) and np.array_equal(f1.node_b, f0.node_b)
    with pytest.raises(InputError, match="tet_points"):
        build_facets(pts, 2 * radii, tets, tet_points=pts[tets][:-1])


def test_clean_tets_removes_flat_and_orients():
    nodes = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]])
    tets = np.array([[0, 1, 2, 3], [0, 2, 1, 3], [0, 1, 2, 4]])  # +, -, flat (coplanar)
    out, removed = clean_tets(nodes, tets)
    assert removed == 1 and out.shape == (2, 4) and out.dtype == np.int64
    assert np.all(tet_volumes(nodes, out) > 0)
    assert sorted(out[1].tolist()) == [0, 1, 2, 3]
    nodes2 = nodes.copy()
    nodes2[4, 2] = 1e-12  # nearly flat: |V| = 1.7e-13 < 1e-10 * mean_edge^3
    assert clean_tets(nodes2, tets)[1] == 1
    assert clean_tets(nodes2, tets, rel_tol=0.0)[1] == 0
    with pytest.raises(InputError, match="rel_tol"):
        clean_tets(nodes, tets, rel_tol=-1)
    with pytest.raises(InputError):
        clean_tets(nodes, np.array([[0, 1, 2, 9]]))


# ---------------------------------------------------------------------------------------------
# benchmark meshes: volume partition
# ---------------------------------------------------------------------------------------------

_FACES_OUT = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # outward for a positive tet


def boundary_volume(nodes, tets):
    """Volume enclosed by the faces used by exactly one (positively oriented) tet, mm³."""
    faces = tets[:, _FACES_OUT].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    bnd = faces[cnt[inv.ravel()] == 1]
    p0, p1, p2 = nodes[bnd[:, 0]], nodes[bnd[:, 1]], nodes[bnd[:, 2]]
    return float(np.einsum("ij,ij->i", p0, np.cross(p1, p2)).sum() / 6.0), bnd


# The benchmark dog-bone: quarter-circle fillets of radius 45 mm joined by a 10 mm straight neck
# (fitted to its surface nodes, residual 3e-6 mm) = DogBone() of hcg_fe2.geometry.shapes.
DOGBONE_BENCHMARK_VOLUME = DogBone().volume()

_MESHES = {
    "prism100x100x200": 2.0e6,
    "cylinder100x200": math.pi * 50.0**2 * 200.0,
    "dogbone": DOGBONE_BENCHMARK_VOLUME,
    "notched-core": NotchedBeam(100, 100, 200, 5, 102.5).volume(),
}


@pytest.fixture(scope="module", params=list(_MESHES))
def bench(request):
    return request.param, import_workbench(prefix(request.param), d0=6.0)


def test_benchmark_volumes(bench):
    name, spec = bench
    f, c = spec.facets, spec.cells
    assert f.n_facets == 12 * spec.n_tets
    v_tet = tet_volumes(spec.nodes, spec.tets)
    assert np.all(v_tet > 0)
    V = float(v_tet.sum())
    exact = _MESHES[name]
    v_bnd, bnd = boundary_volume(spec.nodes, spec.tets)
    assert np.all(spec.is_surface[np.unique(bnd)]), "boundary faces must join surface nodes only"
    assert abs(v_bnd / V - 1) < 1e-10, f"{name}: boundary volume {v_bnd!r} vs sum of tets {V!r}"
    if name == "prism100x100x200":
        assert abs(V / exact - 1) < 1e-9, f"prism: sum of tet volumes {V!r} != 2e6"
        assert abs(ConvexHull(spec.nodes).volume / V - 1) < 1e-10
    elif name == "cylinder100x200":
        assert -0.01 < V / exact - 1 < 0, f"cylinder: V = {V!r}, pi 50^2 200 = {exact!r}"
    else:
        assert abs(V / exact - 1) < 0.01, f"{name}: V = {V!r}, analytic {exact!r}, rel {V / exact - 1:.3g}"
    rel = {
        "facets_signed": f.volume_signed.sum() / V - 1,
        "cells_signed": c.volume_signed.sum() / V - 1,
        "facets_abs": f.volume.sum() / V - 1,
        "cells_abs": c.volume.sum() / V - 1,
        "A_l_over_3": (f.area * f.length).sum() / 3.0 / V - 1,
    }
    msg = f"{name}: relative deviations from sum of tet volumes {V:.10g}: " + \
        ", ".join(f"{k}={v:.3g}" for k, v in rel.items())
    assert abs(rel["facets_signed"]) < 1e-10 and abs(rel["cells_signed"]) < 1e-10, msg
    assert -1e-12 <= rel["facets_abs"] < 1e-4 and -1e-12 <= rel["cells_abs"] < 1e-4, msg
    assert abs(rel["A_l_over_3"]) < 1e-4, msg
    # every tet is partitioned exactly by its 12 facets
    per_tet = np.bincount(f.tet, weights=f.volume_signed, minlength=spec.n_tets)
    assert np.abs(per_tet / v_tet - 1).max() < 1e-11
    # every node has a cell; masses and inertias positive
    assert np.all(c.volume > 0) and np.all(c.rotational_inertia > 0)
    np.testing.assert_allclose(c.mass, RHO * c.volume, rtol=1e-15)
    np.testing.assert_allclose(c.mass.sum(), RHO * f.volume.sum(), rtol=1e-12)


def test_notched_core_folded_facets():
    """Where large particles fold a facet the signed partition stays exact (orientation −1), and
    the absolute (reference) convention overcounts by exactly 2 Σ A ℓ / 3 of the folded facets."""
    spec = import_workbench(prefix("notched-core"), d0=6.0)
    f = spec.facets
    folded = f.orientation < 0
    assert 0 < folded.sum() < 1e-3 * f.n_facets, folded.sum()
    assert np.all(f.volume_signed[folded] < 0) and np.all(f.volume_signed[~folded] > 0)
    a_l = f.area * f.length / 3
    np.testing.assert_allclose(np.abs(f.volume_signed), a_l, rtol=1e-10)
    excess = f.volume.sum() - f.volume_signed.sum()
    assert abs(excess - 2 * a_l[folded].sum()) < 1e-9 * f.volume.sum(), (excess, 2 * a_l[folded].sum())


# ---------------------------------------------------------------------------------------------
# mass and rotational inertia
# ---------------------------------------------------------------------------------------------

_KEAST_A, _KEAST_B = 0.5854101966249685, 0.1381966011250105  # degree-2 exact, 4 points, w = 1/4


def quadrature_inertia_diag(o, p1, p2, p3):
    """Diagonal of ∫ (|y|² I − y yᵀ) dV over the tet (o, p1, p2, p3), y = x − o (degree-2 rule)."""
    verts = np.array([o, p1, p2, p3])
    vol = abs(np.linalg.det(np.array([p1 - o, p2 - o, p3 - o]))) / 6.0
    j = np.zeros(3)
    for i in range(4):
        lam = np.full(4, _KEAST_B)
        lam[i] = _KEAST_A
        y = lam @ verts - o
        j += 0.25 * vol * (y @ y - y * y)
    return j


def _first_moments(f: FacetData, nodes, n_nodes):
    """Per node Σ V (a + b + c)/4 of its cones (V = |cone volume|), mm⁴."""
    s = np.zeros((n_nodes, 3))
    for side, ids, v in (("a", f.node_a, f.cone_volume_a), ("b", f.node_b, f.cone_volume_b)):
        rel = f.vertices - nodes[ids][:, None, :]
        np.add.at(s, ids, (np.abs(v) / 4.0)[:, None] * rel.sum(axis=1))
    return s


@pytest.mark.parametrize("name", ["tet-irregular", "tet-regular"])
def test_single_tet_mass_and_parallel_axis_inertia(name):
    w = read_workbench(prefix(name))
    tets, _ = clean_tets(w.nodes, w.tets)
    f = build_facets(w.nodes, w.diameters, tets)
    assert np.all(f.cone_volume_a > 0) and np.all(f.cone_volume_b > 0)  # no inverted cone
    c = cell_properties(f, 4, RHO)
    V = abs(tet_volumes(w.nodes, tets)[0])
    assert abs(c.mass.sum() / (RHO * V) - 1) < 1e-13, (c.mass.sum(), RHO * V)
    # cone formula = exact quadrature, per cone
    for k in range(12):
        for ids, jk in ((f.node_a, f.inertia_a), (f.node_b, f.inertia_b)):
            q = quadrature_inertia_diag(w.nodes[ids[k]], *f.vertices[k])
            np.testing.assert_allclose(jk[k], q, rtol=1e-12)
    # four cells transferred to the tet centroid (parallel axis) = analytic tet inertia
    g = w.nodes.mean(axis=0)
    yv = w.nodes - g
    pi_tet = V / 20.0 * sum(np.outer(y, y) for y in yv)
    j_tet = np.diag(np.trace(pi_tet) * np.eye(3) - pi_tet)
    s = _first_moments(f, w.nodes, 4)
    total = np.zeros(3)
    for i in range(4):
        d = w.nodes[i] - g
        vi = c.mass[i] / RHO
        ji = c.rotational_inertia[i] / RHO
        total += ji + 2 * (s[i] @ d) + vi * (d @ d) - 2 * s[i] * d - vi * d * d
    err = np.abs(total / j_tet - 1).max()
    assert err < 1e-10, f"parallel-axis sum {total} vs analytic {j_tet}: rel {err:.3g}"


def test_cone_inertia_matches_quadrature_random():
    pts, tets, radii = _random_cloud(5, n=40)
    f = build_facets(pts, 2 * radii, tets)
    rng = np.random.default_rng(0)
    for k in rng.choice(f.n_facets, 60, replace=False):
        q = quadrature_inertia_diag(pts[f.node_b[k]], *f.vertices[k])
        np.testing.assert_allclose(f.inertia_b[k], q, rtol=1e-11, atol=1e-14)


def test_cell_properties_validation():
    pts, tets, radii = _random_cloud(6, n=20)
    f = build_facets(pts, 2 * radii, tets)
    with pytest.raises(InputError, match="density"):
        cell_properties(f, len(pts), 0.0)
    with pytest.raises(InputError, match="n_nodes"):
        cell_properties(f, 3, RHO)
    with pytest.raises(InputError, match="tessellation_diameters"):
        build_facets(pts, -np.ones(len(pts)), tets)
