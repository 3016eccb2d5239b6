# SPDX-License-Identifier: MIT
"""Tests of hcg_fe2.ldpm.kinematics and hcg_fe2.ldpm.forces: patch test, rigid motions, ε_V,
energy gradient, stiffness, equilibrium, Gershgorin time step, Numba kernels vs NumPy twins.

Geometries: (i) an independent barycentric-dual tessellation of a scipy Delaunay mesh of random
points (edge midpoints, face centroids, tet centroid; random tangent frames), (ii) the real
tessellation (``build_facets``) of a small jittered-grid particle system, (iii) the benchmark
prism 100 × 100 × 200 mm (151 644 facets) for the cheap kernels and the time step.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh
from scipy.spatial import Delaunay

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm import forces as fo
from hcg_fe2.ldpm import kinematics as kin
from hcg_fe2.ldpm.mandel import mandel_from_tensor
from tests import twin_kinematics as twin

DATA = Path(__file__).parent / "data" / "ldpm-benchmarks"
E0 = 60273.0
ALPHA = 0.25
ET = ALPHA * E0
RHO = 2.338e-9
DVEC = np.array([E0, ET, ET])
KEYS = ("node_a", "node_b", "normal", "tangent_m", "tangent_l", "lever_a", "lever_b", "length", "area")


# ---------------------------------------------------------------------------------------------
# geometries
# ---------------------------------------------------------------------------------------------

def _dual_geometry(seed=3, n_points=30):
    """Barycentric-dual facets of a Delaunay mesh of random points (independent of tessellation.py)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 20.0, size=(n_points, 3))
    tets = Delaunay(x).simplices.astype(np.int64)
    rows = {k: [] for k in KEYS}
    tet_id = []
    for t, tet in enumerate(tets):
        p = x[tet]
        centre = p.mean(axis=0)
        for a, b in itertools.combinations(range(4), 2):
            e_mid = 0.5 * (p[a] + p[b])
            d = p[b] - p[a]
            ell = np.linalg.norm(d)
            n = d / ell
            for c in [k for k in range(4) if k not in (a, b)]:
                face = [k for k in range(4) if k != c]
                f_cen = p[face].mean(axis=0)
                raw = np.cross(f_cen - centre, e_mid - centre)
                area = 0.5 * abs(raw @ n)
                xc = (centre + f_cen + e_mid) / 3.0
                m = np.cross(n, rng.normal(size=3))
                m /= np.linalg.norm(m)
                rows["node_a"].append(tet[a])
                rows["node_b"].append(tet[b])
                rows["normal"].append(n)
                rows["tangent_m"].append(m)
                rows["tangent_l"].append(np.cross(n, m))
                rows["lever_a"].append(xc - p[a])
                rows["lever_b"].append(xc - p[b])
                rows["length"].append(ell)
                rows["area"].append(area)
                tet_id.append(t)
    g = {k: np.ascontiguousarray(np.array(v, dtype=np.int64 if k.startswith("node") else np.float64))
         for k, v in rows.items()}
    g["tet"] = np.array(tet_id, dtype=np.int64)
    return dict(name="dual", nodes=x, tets=tets, g=g, mass=None, inertia=None)


def _from_facets(name, nodes, tets, facets, cells):
    g = {k: np.ascontiguousarray(getattr(facets, k)) for k in KEYS + ("tet",)}
    return dict(name=name, nodes=nodes, tets=tets, g=g, mass=cells.mass, inertia=cells.rotational_inertia)


def _small_real_geometry(seed=5):
    """Real tessellation (build_facets) of a jittered 4 × 4 × 4 grid of particles, spacing 10 mm."""
    from hcg_fe2.ldpm.tessellation import build_facets, cell_properties, clean_tets

    rng = np.random.default_rng(seed)
    grid = np.array(list(itertools.product(range(4), repeat=3)), dtype=np.float64) * 10.0
    x = grid + rng.uniform(-2.0, 2.0, size=grid.shape)
    d = rng.uniform(3.0, 5.0, size=x.shape[0])
    tets, _ = clean_tets(x, Delaunay(x).simplices)
    facets = build_facets(x, d, tets)
    return _from_facets("real-small", x, tets, facets, cell_properties(facets, x.shape[0], RHO))


_cache: dict = {}


def geometry(name):
    if name not in _cache:
        if name == "dual":
            _cache[name] = _dual_geometry()
        elif name == "real-small":
            _cache[name] = _small_real_geometry()
        elif name == "prism":
            from hcg_fe2.geometry.workbench import import_workbench

            prefix = DATA / "prism100x100x200" / "prism100x100x200"
            if not Path(str(prefix) + "-data-nodes.dat").exists():
                pytest.skip("benchmark prism mesh not available")
            s = import_workbench(str(prefix), d0=6.0)
            _cache[name] = _from_facets("prism", s.nodes, s.tets, s.facets, s.cells)
        else:
            raise KeyError(name)
    return _cache[name]


SMALL = ["dual", "real-small"]
ALL = SMALL + ["prism"]


def strains(geo, u, theta):
    g = geo["g"]
    out = np.empty((g["length"].shape[0], 3))
    return kin.facet_strains(u, theta, g["node_a"], g["node_b"], g["normal"], g["tangent_m"],
                             g["tangent_l"], g["lever_a"], g["lever_b"], g["length"], out)


def nodal_forces(geo, stress):
    """(6N,) f_int by the CSR gather."""
    g = geo["g"]
    n = geo["nodes"].shape[0]
    csr = fo.node_facet_csr(g["node_a"], g["node_b"], n)
    f, m = np.empty((n, 3)), np.empty((n, 3))
    work = np.empty((g["length"].shape[0], 9))
    fo.assemble_internal_forces(stress, g["area"], g["normal"], g["tangent_m"], g["tangent_l"],
                                g["lever_a"], g["lever_b"], csr.indptr, csr.facet, csr.side, work,
                                f, m)
    return np.hstack([f, m]).reshape(-1)


def stiffness_args(geo, e_n=E0, e_t=ET):
    g = geo["g"]
    return (g["area"], g["length"], g["normal"], g["tangent_m"], g["tangent_l"], g["lever_a"],
            g["lever_b"], g["node_a"], g["node_b"], geo["nodes"].shape[0], e_n, e_t)


def split(q):
    q = q.reshape(-1, 6)
    return np.ascontiguousarray(q[:, :3]), np.ascontiguousarray(q[:, 3:])


def axial(w):
    """Axial vector ω of a skew matrix W (W v = ω × v)."""
    return np.array([w[2, 1], w[0, 2], w[1, 0]])


def rigid_modes(nodes):
    """(6N, 6) rigid-body modes: 3 translations, 3 rotations (u = ω × x, θ = ω)."""
    n = nodes.shape[0]
    phi = np.zeros((n, 6, 6))
    for k in range(3):
        phi[:, k, k] = 1.0
        w = np.zeros(3)
        w[k] = 1.0
        phi[:, :3, 3 + k] = np.cross(w, nodes)
        phi[:, 3 + k, 3 + k] = 1.0
    return phi.reshape(6 * n, 6)


def random_state(geo, seed=0, scale=1e-3):
    rng = np.random.default_rng(seed)
    n = geo["nodes"].shape[0]
    return scale * rng.normal(size=(n, 3)), scale * rng.normal(size=(n, 3)) / 10.0


# ---------------------------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL)
def test_patch_test_affine_field_gives_projected_strains(name):
    """u = (ε + W) x, θ = axial(W) → ε_N = nᵀεn, ε_M = mᵀεn, ε_L = lᵀεn (docs/facet_law.md, 'Kinematics')."""
    geo = geometry(name)
    g = geo["g"]
    rng = np.random.default_rng(1)
    h = rng.normal(size=(3, 3))
    eps, w = 0.5 * (h + h.T), 0.5 * (h - h.T)
    x = geo["nodes"]
    u = x @ (eps + w).T
    theta = np.tile(axial(w), (x.shape[0], 1))
    got = strains(geo, u, theta)
    en = eps @ g["normal"].T  # (3, F) = ε n
    want = np.stack([np.einsum("fi,if->f", g[k], en) for k in ("normal", "tangent_m", "tangent_l")], axis=1)
    assert np.max(np.abs(got - want)) < 1e-12 * np.max(np.abs(eps))


@pytest.mark.parametrize("name", ALL)
def test_rigid_motion_gives_zero_strain_and_force(name):
    geo = geometry(name)
    g = geo["g"]
    x = geo["nodes"]
    rng = np.random.default_rng(2)
    size = np.ptp(x, axis=0).max()
    ell = g["length"].mean()
    omega = rng.normal(size=3)
    omega *= ell / (size * np.linalg.norm(omega))  # rotation displacement ~ ℓ ("unit strain" size)
    c = ell * rng.normal(size=3)
    u = c + np.cross(omega, x)
    theta = np.tile(omega, (x.shape[0], 1))
    eps = strains(geo, u, theta)
    assert np.max(np.abs(eps)) < 1e-12
    f = nodal_forces(geo, eps * DVEC)
    unit_force = E0 * g["area"].max()
    assert np.max(np.abs(f)) < 1e-12 * unit_force * max(1.0, size)


@pytest.mark.parametrize("name", SMALL)
def test_strains_match_twin(name):
    geo = geometry(name)
    u, theta = random_state(geo, 3)
    got = strains(geo, u, theta)
    want = twin.strains(u, theta, geo["g"])
    assert np.max(np.abs(got - want)) < 1e-12 * np.max(np.abs(want))


def _tet_points(geo):
    return np.ascontiguousarray(geo["nodes"][geo["tets"]])


@pytest.mark.parametrize("name", ALL)
def test_volumetric_strain_of_affine_field(name):
    """ε_V = (det(I + H) − 1)/3 exactly, = tr(ε)/3 to first order; rotation-free of θ."""
    geo = geometry(name)
    pts = _tet_points(geo)
    tets = geo["tets"]
    v0 = kin.tet_volumes_from_points(pts, np.empty(len(tets)))
    rng = np.random.default_rng(4)
    base = rng.normal(size=(3, 3))
    out = np.empty(len(tets))
    for scale in (1e-2, 1e-4, 1e-6):
        h = scale * base
        u = geo["nodes"] @ h.T
        kin.tet_volumetric_strain(pts, u, tets, v0, out)
        # det(I + H) − 1 = tr H + I2(H) + det H, without cancellation
        exact = (np.trace(h) + 0.5 * (np.trace(h) ** 2 - np.trace(h @ h)) + np.linalg.det(h)) / 3.0
        assert np.max(np.abs(out - exact)) < 1e-12 * scale
        assert np.max(np.abs(out - np.trace(h) / 3.0)) < 2.0 * np.sum(h**2)
        # same through the macro-gradient variant with zero fluctuations
        got = kin.tet_volumetric_strain_affine(pts, np.zeros_like(u), tets, v0, h, np.empty(len(tets)))
        assert np.max(np.abs(got - exact)) < 1e-12 * scale
    # a rigid rotation (finite) does not change volumes
    q, _ = np.linalg.qr(base)
    q *= np.sign(np.linalg.det(q))
    u = geo["nodes"] @ (q - np.eye(3)).T
    kin.tet_volumetric_strain(pts, u, tets, v0, out)
    assert np.max(np.abs(out)) < 1e-12


@pytest.mark.parametrize("name", SMALL)
def test_volumetric_strain_matches_twin(name):
    geo = geometry(name)
    pts = _tet_points(geo)
    tets = geo["tets"]
    v0 = kin.tet_volumes_from_points(pts, np.empty(len(tets)))
    u, _ = random_state(geo, 5, scale=1e-2)
    h = 1e-3 * np.random.default_rng(6).normal(size=(3, 3))
    got = kin.tet_volumetric_strain(pts, u, tets, v0, np.empty(len(tets)))
    assert np.max(np.abs(got - twin.tet_volumetric_strain(pts, u, tets))) < 1e-12 * np.max(np.abs(got))
    got = kin.tet_volumetric_strain_affine(pts, u, tets, v0, h, np.empty(len(tets)))
    assert np.max(np.abs(got - twin.tet_volumetric_strain(pts, u, tets, h))) < 1e-12 * np.max(np.abs(got))


@pytest.mark.parametrize("name", SMALL)
def test_macro_strain_projection(name):
    """P E = e_α · E n (twin); equals the patch-test strains of u = E x; add_macro_strain adds it."""
    geo = geometry(name)
    g = geo["g"]
    p = kin.facet_macro_strain_projection(g["normal"], g["tangent_m"], g["tangent_l"])
    assert p.shape == (len(g["length"]), 3, 6)
    assert np.max(np.abs(p - twin.macro_projection(g))) < 1e-14
    h = np.random.default_rng(7).normal(size=(3, 3))
    e = 0.5 * (h + h.T)
    em = mandel_from_tensor(e)
    assert math.isclose(em @ em, np.sum(e * e), rel_tol=1e-14)  # Mandel is norm-preserving
    x = geo["nodes"]
    patch = strains(geo, x @ e.T, np.zeros_like(x))
    out = np.zeros_like(patch)
    kin.add_macro_strain(p, em, out)
    assert np.max(np.abs(out - patch)) < 1e-12 * np.max(np.abs(e))
    # periodic-RVE split: fluctuation strains + P E = total strains of the affine + fluctuation field
    w, phi = random_state(geo, 8)
    total = strains(geo, x @ e.T + w, phi)
    split_ = kin.add_macro_strain(p, em, strains(geo, w, phi))
    assert np.max(np.abs(total - split_)) < 1e-12 * np.max(np.abs(e))


# ---------------------------------------------------------------------------------------------
# forces
# ---------------------------------------------------------------------------------------------

def _energy(geo, q):
    u, theta = split(q)
    eps = strains(geo, u, theta)
    g = geo["g"]
    return 0.5 * float(np.sum(g["area"] * g["length"] * np.sum(DVEC * eps * eps, axis=1)))


@pytest.mark.parametrize("name", SMALL)
def test_internal_force_is_gradient_of_elastic_energy(name):
    """f_int = ∂W/∂q with W = ½ Σ A ℓ ε·Dε (central differences, sign convention of forces.py)."""
    geo = geometry(name)
    u, theta = random_state(geo, 9)
    q = np.hstack([u, theta]).reshape(-1)
    f = nodal_forces(geo, strains(geo, u, theta) * DVEC)
    rng = np.random.default_rng(10)
    dofs = np.concatenate([rng.choice(q.size, 24, replace=False), [0, 3, q.size - 1]])
    h = 1e-6
    fmax = np.max(np.abs(f))
    for r in dofs:
        dq = np.zeros_like(q)
        dq[r] = h
        fd = (_energy(geo, q + dq) - _energy(geo, q - dq)) / (2.0 * h)
        assert abs(fd - f[r]) < 1e-7 * fmax, (r, fd, f[r])
    # and the twin (energy and force)
    assert math.isclose(_energy(geo, q), twin.elastic_energy(u, theta, geo["g"], E0, ET), rel_tol=1e-12)


@pytest.mark.parametrize("name", SMALL)
def test_forces_match_twin_and_scatter(name):
    geo = geometry(name)
    g = geo["g"]
    n = geo["nodes"].shape[0]
    stress = np.random.default_rng(11).normal(size=(len(g["length"]), 3))
    got = nodal_forces(geo, stress)
    want = twin.internal_forces(stress, g, n)
    assert np.max(np.abs(got - want)) < 1e-12 * np.max(np.abs(want))
    f, m = np.empty((n, 3)), np.empty((n, 3))
    fo.scatter_internal_forces(stress, g["area"], g["normal"], g["tangent_m"], g["tangent_l"],
                               g["lever_a"], g["lever_b"], g["node_a"], g["node_b"], f, m)
    assert np.array_equal(np.hstack([f, m]).reshape(-1), got)  # same summation order: bitwise


def test_tension_pulls_node_a_toward_b():
    """One facet in pure tension: the force *applied* to a (= −f_int,a) points along n (a → b)."""
    g = {k: v[:1] for k, v in geometry("real-small")["g"].items()}
    n = 64
    csr = fo.node_facet_csr(g["node_a"], g["node_b"], n)
    f, m = np.empty((n, 3)), np.empty((n, 3))
    fo.assemble_internal_forces(np.array([[1.0, 0.0, 0.0]]), g["area"], g["normal"], g["tangent_m"],
                                g["tangent_l"], g["lever_a"], g["lever_b"], csr.indptr, csr.facet,
                                csr.side, np.empty((1, 9)), f, m)
    a, b = g["node_a"][0], g["node_b"][0]
    np.testing.assert_allclose(-f[a], g["area"][0] * g["normal"][0], rtol=1e-14)
    np.testing.assert_allclose(f[b], g["area"][0] * g["normal"][0], rtol=1e-14)
    np.testing.assert_allclose(m[a], -np.cross(g["lever_a"][0], -f[a]), rtol=1e-13)


@pytest.mark.parametrize("name", ALL)
def test_global_equilibrium(name):
    """Σ F = 0 and Σ (M + x × F) = 0 for the forces of any displacement (elastic law)."""
    geo = geometry(name)
    u, theta = random_state(geo, 12)
    x = geo["nodes"]
    fq = nodal_forces(geo, strains(geo, u, theta) * DVEC).reshape(-1, 6)
    f, m = fq[:, :3], fq[:, 3:]
    scale = np.sum(np.abs(f))
    assert np.max(np.abs(f.sum(axis=0))) < 1e-10 * scale
    mscale = np.sum(np.abs(m)) + np.sum(np.abs(np.cross(x, f)))
    assert np.max(np.abs((m + np.cross(x, f)).sum(axis=0))) < 1e-10 * mscale


def test_node_facet_csr_layout_and_errors():
    na = np.array([2, 0, 1, 2])
    nb = np.array([0, 1, 2, 2])
    csr = fo.node_facet_csr(na, nb, 4)
    assert csr.indptr.tolist() == [0, 2, 4, 8, 8]
    assert list(zip(csr.facet.tolist(), csr.side.tolist())) == [
        (0, 1), (1, 0), (1, 1), (2, 0), (0, 0), (2, 1), (3, 0), (3, 1)]
    with pytest.raises(InputError):
        fo.node_facet_csr(na, nb, 2)


# ---------------------------------------------------------------------------------------------
# stiffness
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", SMALL)
def test_stiffness_matrix(name):
    """K q = f_int(q); K = twin; symmetric; exactly 6 rigid-body null vectors."""
    geo = geometry(name)
    n = geo["nodes"].shape[0]
    k = fo.elastic_stiffness_matrix(*stiffness_args(geo))
    assert isinstance(k, sp.csr_matrix) and k.shape == (6 * n, 6 * n)
    kd = k.toarray()
    kt = twin.stiffness(geo["g"], n, E0, ET)
    kmax = np.max(np.abs(kt))
    assert np.max(np.abs(kd - kt)) < 1e-12 * kmax
    assert np.max(np.abs(kd - kd.T)) < 1e-12 * kmax
    u, theta = random_state(geo, 13)
    q = np.hstack([u, theta]).reshape(-1)
    f = nodal_forces(geo, strains(geo, u, theta) * DVEC)
    assert np.max(np.abs(k @ q - f)) < 1e-12 * np.max(np.abs(f))
    phi = rigid_modes(geo["nodes"])
    assert np.max(np.abs(kd @ phi)) < 1e-12 * kmax * max(1.0, np.max(np.abs(phi)))
    lam = np.linalg.eigvalsh(kd)
    assert np.sum(np.abs(lam) < 1e-10 * lam[-1]) == 6
    assert lam[0] > -1e-10 * lam[-1]


@pytest.mark.parametrize("name", SMALL)
def test_row_sums(name):
    """'global' = Σ_c |K_rc| of the assembled matrix; 'facet' ≥ 'global' and = twin Σ_f |K_f| rows."""
    geo = geometry(name)
    n = geo["nodes"].shape[0]
    k = fo.elastic_stiffness_matrix(*stiffness_args(geo))
    want = np.asarray(abs(k).sum(axis=1)).reshape(n, 6)
    got = fo.elastic_stiffness_row_sums(*stiffness_args(geo))
    assert np.max(np.abs(got - want)) < 1e-12 * np.max(want)
    fac = fo.elastic_stiffness_row_sums(*stiffness_args(geo), method="facet")
    assert np.all(fac >= got * (1.0 - 1e-12))
    # twin of the facet-wise sums: the 12 × 12 facet blocks, one facet at a time
    g = geo["g"]
    want_fac = np.zeros((n, 6))
    for f in range(len(g["length"])):
        sub = {kk: v[f:f + 1] for kk, v in g.items()}
        sub["node_a"], sub["node_b"] = np.array([0]), np.array([1])
        kf = np.abs(twin.stiffness(sub, 2, E0, ET)).sum(axis=1)
        want_fac[g["node_a"][f]] += kf[:6]
        want_fac[g["node_b"][f]] += kf[6:]
    assert np.max(np.abs(fac - want_fac)) < 1e-12 * np.max(want_fac)
    with pytest.raises(InputError):
        fo.elastic_stiffness_row_sums(*stiffness_args(geo), method="exact")


def _exact_dt(k, mass, inertia):
    """2/sqrt(λ_max(M⁻¹K)) with the lumped diagonal M (eigsh on M^-1/2 K M^-1/2)."""
    mdiag = np.hstack([np.repeat(mass[:, None], 3, axis=1), inertia]).reshape(-1)
    s = sp.diags(1.0 / np.sqrt(mdiag))
    a = (s @ k @ s).tocsr()
    lam = eigsh(a, k=1, which="LA", return_eigenvectors=False, tol=1e-8)[0]
    return 2.0 / math.sqrt(lam)


@pytest.mark.parametrize("name", ["real-small", "prism"])
def test_gershgorin_time_step_is_safe_and_tight(name):
    geo = geometry(name)
    k = fo.elastic_stiffness_matrix(*stiffness_args(geo))
    exact = _exact_dt(k, geo["mass"], geo["inertia"])
    for method in ("global", "facet"):
        rs = fo.elastic_stiffness_row_sums(*stiffness_args(geo), method=method)
        est = fo.stable_time_step(rs, geo["mass"], geo["inertia"], safety=1.0)
        print(f"{name} {method}: exact dt_crit = {exact:.4e} s, Gershgorin = {est.dt_critical:.4e} s "
              f"(ratio {exact / est.dt_critical:.2f}), governed by node {est.node} {est.dof_name}")
        assert est.dt_critical <= exact * (1.0 + 1e-8)
        assert exact / est.dt_critical < 3.0
        assert est.dt == est.dt_critical
    # E_d > E0 shortens the step (max(E0, Ed) in the normal modulus)
    rs2 = fo.elastic_stiffness_row_sums(*stiffness_args(geo, e_n=2.0 * E0))
    assert fo.stable_time_step(rs2, geo["mass"], geo["inertia"]).dt < fo.stable_time_step(
        fo.elastic_stiffness_row_sums(*stiffness_args(geo)), geo["mass"], geo["inertia"]).dt


def test_stable_time_step_errors_and_governing_dof():
    rs = np.zeros((2, 6))
    rs[1, 4] = 4.0
    mass = np.array([1.0, 1.0])
    inertia = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 0.0]])
    est = fo.stable_time_step(rs, mass, inertia, safety=0.5)
    assert (est.node, est.dof, est.dof_name) == (1, 4, "ry")
    assert math.isclose(est.dt_critical, 1.0) and math.isclose(est.dt, 0.5)
    rs[1, 5] = 1.0  # stiffness on a DOF without inertia
    with pytest.raises(InputError):
        fo.stable_time_step(rs, mass, inertia)
    with pytest.raises(InputError):
        fo.stable_time_step(np.zeros((2, 6)), mass, inertia)
    with pytest.raises(InputError):
        fo.stable_time_step(rs, mass, inertia, safety=1.5)
