# SPDX-License-Identifier: MIT
"""Smeared reinforcement at the Gauss points of FE² (docs/fe2.md, "Reinforcement in FE²").

Geometry (segment–tet clipping, steel volume), the shared 1D J2 kernel against its NumPy twin,
an elastic RC prism against the rule of mixtures, the yield plateau and hardening slope, state
bookkeeping (advance/revert/checkpoint), a config run with restart, the comparison with the
discrete RC prism of ``tests/test_reinforcement.py`` and 1 vs 2 ranks.

The exact prism is a column of triangular wedges (right triangle with legs a, height h per slab)
split into three tetrahedra each, with the bar on the column's centroid line: the line spends
h/3 in each of the three tets (of volume V_wedge/3), so every cell has ρ = A_s/A and a uniform
strain solves the macro problem exactly.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.analytic_materials import DamageHardening, IsotropicElastic
from hcg_fe2.fe2.embedded_steel import EmbeddedSteelMaterial, embed_bars
from hcg_fe2.fe2.mesh import MacroMesh, build_macro_mesh
from hcg_fe2.fe2.newton import IncrementalSolver, NewtonOptions, StepOptions
from hcg_fe2.fe2.problem import Dirichlet, MacroProblem
from hcg_fe2.fe2.reinforcement import (ReinforcedMaterial, SmearedSteel, owned_cell_vertices, segment_tet_lengths,
                                       smear_bars)
from hcg_fe2.fe2.run import read_history, resolve_config, run
from hcg_fe2.geometry.reinforcement import Bar, bars_from_config
from hcg_fe2.geometry.shapes import Prism
from hcg_fe2.ldpm.steel import uniaxial_j2
from tests.twin_steel import twin_fibre

SELF, WORLD = MPI.COMM_SELF, MPI.COMM_WORLD
E_S, FY = 2.0e5, 400.0


# ---------------------------------------------------------------------------------------- helpers
def wedge_column(comm, a=30.0, h=20.0, slabs=6) -> MacroMesh:
    """Right-triangle prism [legs a along x and y] × [0, slabs·h], 3 tets per slab, surfaces
    bottom/top (z), xmin (x = 0), ymin (y = 0)."""
    import ufl
    from dolfinx.mesh import create_mesh, locate_entities_boundary, meshtags

    tri = np.array([[0.0, 0.0], [a, 0.0], [0.0, a]])
    x = np.array([[*tri[i], k * h] for k in range(slabs + 1) for i in range(3)])
    cells = []
    for k in range(slabs):
        A, B = 3 * k + np.arange(3), 3 * (k + 1) + np.arange(3)
        cells += [[A[0], A[1], A[2], B[2]], [A[0], A[1], B[1], B[2]], [A[0], B[0], B[1], B[2]]]
    cells = np.array(cells, np.int64)
    if comm.rank != 0:
        x, cells = np.zeros((0, 3)), np.zeros((0, 4), np.int64)
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", ufl.tetrahedron, 1))
    msh = create_mesh(comm, cells, x, domain)
    msh.topology.create_connectivity(2, 3)
    L = slabs * h
    planes = {"xmin": (1, lambda p: np.isclose(p[0], 0.0)), "ymin": (3, lambda p: np.isclose(p[1], 0.0)),
              "zmin": (5, lambda p: np.isclose(p[2], 0.0)), "zmax": (6, lambda p: np.isclose(p[2], L))}
    idx, val = [], []
    for tag, marker in planes.values():
        f = locate_entities_boundary(msh, 2, marker)
        idx.append(f)
        val.append(np.full(f.size, tag, np.int32))
    idx, val = np.concatenate(idx), np.concatenate(val)
    order = np.argsort(idx)
    tags = meshtags(msh, 2, idx[order].astype(np.int32), val[order])
    surfaces = {k: v[0] for k, v in planes.items()}
    surfaces.update(bottom=5, top=6)
    return MacroMesh(msh, tags, surfaces, h, 3 * slabs, {"kind": "wedge_column", "a": a, "length": L})


def column_bar(a, L, area):
    c = a / 3.0
    return Bar("tie", np.array([[c, c, 0.0], [c, c, L]]), math.sqrt(4.0 * area / math.pi), FY)


def uniaxial_bcs(delta):
    """Rollers: the uniform uniaxial-stress field is admissible (lateral contraction free)."""
    return [Dirichlet("bottom", 2), Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("top", 2, 0.0, delta)]


def column_problem(comm, concrete, steel_kw=None, a=30.0, h=20.0, slabs=6, area=40.0, fraction="mixture"):
    mm = wedge_column(comm, a, h, slabs)
    bar = column_bar(a, slabs * h, area)
    steel = {"youngs_modulus": E_S, "hardening_modulus": 0.0, **(steel_kw or {})}

    def factory(n, gi):
        return ReinforcedMaterial(concrete(n, gi), smear_bars([bar], owned_cell_vertices(mm), steel), fraction)

    return mm, bar, factory


# ---------------------------------------------------------------------------------------- kernel
def test_uniaxial_j2_matches_the_numpy_twin():
    """The shared Numba return mapping equals the twin's over a cyclic path (to round-off: the
    kernel multiplies by 1/(E + H), the twin divides), the tangent exactly."""
    rng = np.random.default_rng(3)
    m = 40
    E, H, fy = rng.uniform(1.5e5, 2.1e5, m), rng.uniform(0.0, 3e3, m), rng.uniform(300.0, 600.0, m)
    ep, al = np.zeros(m), np.zeros(m)
    path = np.cumsum(rng.normal(0.0, 1.5e-3, (30, m)), axis=0)
    worst = 0.0
    for eps in path:
        sig, ep1, al1, et = uniaxial_j2(eps, ep, al, E, H, fy)
        for k in range(m):
            s, e, a_, dg = twin_fibre(E[k], H[k], fy[k], eps[k], ep[k], al[k])
            worst = max(worst, abs(s - sig[k]) / fy[k], abs(e - ep1[k]) / (fy[k] / E[k]),
                        abs(a_ - al1[k]) / (fy[k] / E[k]))
            assert et[k] == (E[k] * H[k] / (E[k] + H[k]) if dg > 0 else E[k])
        ep, al = ep1, al1
    print(f"uniaxial_j2 vs twin: max error {worst:.1e} (relative to f_y, ε_y)")
    assert worst < 1e-14, worst
    assert np.all(al > 0.0)  # the path does yield everywhere


# ---------------------------------------------------------------------------------------- geometry
def _inside(p, X):
    T = (X[1:] - X[0]).T
    lam = np.linalg.solve(T, (p - X[0]).T).T
    return (lam >= 0).all(axis=1) & (lam.sum(axis=1) <= 1)


def test_segment_tet_clipping_against_point_sampling():
    """ℓ_in from the four half-spaces vs the fraction of 20 000 midpoint samples inside: within
    one sample spacing; and a segment on a shared face is counted once."""
    rng = np.random.default_rng(7)
    n_s = 20000
    worst = 0.0
    for _ in range(200):
        X = rng.uniform(0.0, 10.0, (4, 3))
        if abs(np.linalg.det(X[1:] - X[0])) < 20.0:
            continue
        a, b = rng.uniform(-2.0, 12.0, (2, 3))
        L = np.linalg.norm(b - a)
        s = (np.arange(n_s) + 0.5) / n_s
        est = _inside(a + s[:, None] * (b - a), X).mean() * L
        ell = segment_tet_lengths(a, b, X[None])[0]
        worst = max(worst, abs(ell - est) / L)
        assert abs(ell - est) <= 2.0 * L / n_s, (ell, est)
    print(f"clipping vs sampling: max |Δℓ|/L = {worst:.2e} (sample spacing 5e-5)")
    # two tets sharing the face (0,0,0), (1,0,0), (0,1,0); a segment in that face
    X = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1]]], float)
    ell = segment_tet_lengths([0.1, 0.1, 0.0], [0.6, 0.2, 0.0], X)
    assert np.count_nonzero(ell) == 1 and abs(ell.sum() - math.hypot(0.5, 0.1)) < 1e-15


def test_total_steel_volume_equals_bar_volume():
    """Σ_cells ρ V over an unstructured and a structured mesh = Σ A_s L (bars inside) to 1e-12,
    including bars along interior edges and in interior faces of the structured mesh."""
    from dolfinx.mesh import CellType, create_box

    table = {"bar": [{"start": [13.0, 17.0, 5.0], "end": [83.0, 61.0, 290.0], "diameter": 12.0, "yield_stress": 500},
                     {"points": [[10, 10, 10], [90, 10, 10], [90, 70, 150], [20, 40, 280]], "area": 50.0,
                      "yield_stress": 400}],
             "stirrups": [{"spacing": 60.0, "diameter": 8.0, "yield_stress": 400.0, "x_range": [30.0, 70.0],
                           "cover": 15.0}]}
    mm = build_macro_mesh(Prism(100.0, 80.0, 300.0), 40.0, SELF)
    bars = bars_from_config(table, (np.zeros(3), np.array([100.0, 80.0, 300.0])))
    X = owned_cell_vertices(mm)
    vol = np.abs(np.einsum("ki,ki->k", X[:, 1] - X[:, 0], np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]))) / 6
    st = smear_bars(bars, X)
    steel = float(np.sum(st.fraction * vol[st.point]))
    exact = sum(b.area * b.length for b in bars)
    err1 = abs(steel / exact - 1.0)
    # structured box, 4 × 4 × 4 cubes of 10 mm, 6 tets each: bars on grid lines (interior edges),
    # in a grid plane (interior faces) and along cube diagonals
    box = create_box(SELF, [np.zeros(3), np.full(3, 40.0)], [4, 4, 4], CellType.tetrahedron)
    gd = box.geometry.dofmap.array.reshape(-1, 4)
    Xb = box.geometry.x[gd]
    volb = np.abs(np.einsum("ki,ki->k", Xb[:, 1] - Xb[:, 0], np.cross(Xb[:, 2] - Xb[:, 0], Xb[:, 3] - Xb[:, 0]))) / 6
    grid = [Bar("edge", np.array([[20.0, 20.0, 0.0], [20.0, 20.0, 40.0]]), 4.0, FY),
            Bar("face", np.array([[3.0, 20.0, 7.0], [37.0, 20.0, 31.0]]), 4.0, FY),
            Bar("diag", np.array([[0.0, 0.0, 0.0], [40.0, 40.0, 40.0]]), 4.0, FY),
            Bar("loop", np.array([[10.0, 10.0, 10.0], [30.0, 10.0, 10.0], [30.0, 30.0, 10.0], [10.0, 30.0, 10.0]]),
                4.0, FY, closed=True)]
    stb = smear_bars(grid, Xb)
    steel_b = float(np.sum(stb.fraction * volb[stb.point]))
    exact_b = sum(b.area * b.length for b in grid)
    err2 = abs(steel_b / exact_b - 1.0)
    print(f"steel volume: unstructured rel. error {err1:.1e} ({mm.n_cells} cells, {st.n_layers} layers), "
          f"structured {err2:.1e} ({stb.n_layers} layers)")
    assert err1 < 1e-12 and err2 < 1e-12
    d = st.direction
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-14)


# ---------------------------------------------------------------------------------------- mechanics
def _axial_history(mm, factory, deltas, newton=None):
    p = MacroProblem(mm, factory, uniaxial_bcs(1.0))
    s = IncrementalSolver(p, newton or NewtonOptions(rtol=1e-13, atol=1e-9), StepOptions(grow_factor=1.0))
    out = []
    for dl in deltas:
        s.advance_to(dl)
        out.append(p.reactions()["top"][2])
    mat = p.material
    p.destroy()
    return np.array(out), mat


def test_elastic_rc_prism_rule_of_mixtures():
    """Uniform ρ = A_s/A in every cell, ν = 0.2: F/(ε A) = (1 − ρ) E_c + ρ E_s exactly (the
    smeared steel has no lateral stiffness, so no Poisson mismatch), to 1e-8; with the embedded
    concrete fraction E_c + ρ E_s."""
    a, h, slabs, area = 30.0, 20.0, 6, 40.0
    A, L = a * a / 2, h * slabs
    E_c = 3.0e4
    eps = 1.0e-4
    for rule, expected in (("mixture", (1 - area / A) * E_c + area / A * E_S), ("embedded", E_c + area / A * E_S)):
        mm, bar, factory = column_problem(SELF, lambda n, gi: IsotropicElastic(E_c, 0.2, n, gi),
                                          steel_kw={"hardening_modulus": 1500.0}, a=a, h=h, slabs=slabs, area=area,
                                          fraction=rule)
        F, mat = _axial_history(mm, factory, [eps * L])
        assert np.allclose(mat.steel.total_fraction(), area / A, rtol=1e-13, atol=0)
        err = abs(F[0] / (eps * A) / expected - 1.0)
        print(f"elastic RC column ({rule}): F = {F[0]:.8g} N, rule-of-mixtures error {err:.1e}")
        assert err < 1e-8
        st = mat.state()
        assert np.allclose(st["steel_stress"][:, 0], E_S * eps, rtol=1e-10)
        assert np.allclose(st["concrete.Strain"][:, 0], -0.2 * eps, rtol=1e-9)  # free lateral contraction


def test_yield_plateau_and_hardening_slope():
    """Nearly stiffness-free concrete (E_c = 1e-3 MPa): after yield F − (1 − ρ) E_c ε A = f_y A_s
    to 1e-10 (H = 0); with H > 0 the slope is A_s E_s H/(E_s + H) (+ the concrete's) exactly."""
    a, h, slabs, area = 30.0, 20.0, 6, 40.0
    A, L = a * a / 2, h * slabs
    E_c = 1e-3
    eps = np.array([0.5, 1.5, 3.0, 5.0, 8.0]) * FY / E_S
    for H in (0.0, 2000.0):
        mm, bar, factory = column_problem(SELF, lambda n, gi: IsotropicElastic(E_c, 0.2, n, gi),
                                          steel_kw={"hardening_modulus": H}, a=a, h=h, slabs=slabs, area=area)
        F, mat = _axial_history(mm, factory, list(eps * L))
        steel_force = F - (1 - area / A) * E_c * eps * A
        sigma = np.where(eps * E_S <= FY, E_S * eps, FY + E_S * H / (E_S + H) * (eps - FY / E_S))
        err = np.abs(steel_force / (area * sigma) - 1.0).max()
        print(f"H = {H:g} MPa: steel force vs f_y A_s + A_s E_t (ε − ε_y): max rel. error {err:.1e}")
        assert err < 1e-10
        if H > 0:
            slope = np.diff(F[1:]) / np.diff(eps[1:] * A)
            expect = area / A * E_S * H / (E_S + H) + (1 - area / A) * E_c
            assert np.abs(slope / expect - 1.0).max() < 1e-9
        st = mat.state()
        assert np.allclose(st["steel_plastic_strain"][:, 0], eps[-1] - sigma[-1] / E_S, rtol=1e-9)


def test_state_advance_revert_and_checkpoint_bitwise():
    """Trials leave the committed state alone, revert discards, advance commits, checkpoint and
    set_state round trips are bitwise; evaluating a subset of points equals the full evaluation;
    points without steel return the concrete response untouched."""
    rng = np.random.default_rng(11)
    n = 12
    X = rng.normal(size=(n, 4, 3)) * 10.0 + np.arange(n)[:, None, None] * np.array([30.0, 0.0, 0.0])
    bars = [Bar("b", np.array([[-20.0, 0.0, 0.0], [n * 30.0, 1.0, 0.5]]), 10.0, 300.0),
            Bar("c", np.array([[0.0, -30.0, -3.0], [20.0, 40.0, 3.0]]), 12.0, 450.0)]
    st = smear_bars(bars, X, {"youngs_modulus": E_S, "hardening_modulus": 1200.0})
    assert 0 < st.steel_points().size < n

    def make():
        return ReinforcedMaterial(DamageHardening(3e4, 0.2, 1e-4, 0.5, n), st, "embedded")

    m = make()
    path = np.cumsum(rng.normal(0.0, 8e-4, (6, n, 6)), axis=0)
    for e in path[:3]:
        m.update(e)
        m.advance()
    before = m.state()
    r_trial = m.update(path[3])
    assert all(np.array_equal(before[k], v) for k, v in m.state().items())
    m.revert()
    assert all(np.array_equal(before[k], v) for k, v in m.state().items())
    r_full = m.update(path[3])
    assert np.array_equal(r_trial.stress, r_full.stress)
    sub = np.array([1, 4, 5, 9])
    m.revert()
    r_sub = m.update(path[3][sub], points=sub)
    assert np.array_equal(r_sub.stress, r_full.stress[sub]) and np.array_equal(r_sub.tangent, r_full.tangent[sub])
    m.update(path[3])
    m.advance()
    assert np.abs(m.state()["steel_plastic_strain"]).max() > 0.0
    bare = np.setdiff1d(np.arange(n), st.steel_points())
    conc = DamageHardening(3e4, 0.2, 1e-4, 0.5, n)
    for e in path[:4]:
        rc = conc.update(e)
        conc.advance()
    assert np.array_equal(rc.stress[bare], r_full.stress[bare]) and np.array_equal(rc.tangent[bare],
                                                                                  r_full.tangent[bare])
    # checkpoint round trip, then the same continuation
    items = m.checkpoint_points()
    saved = m.state()
    m2 = make()
    m2.restore_points(items)
    assert all(np.array_equal(saved[k], v) for k, v in m2.state().items())
    m3 = make()
    m3.set_state(saved)
    for mat in (m, m2, m3):
        for e in path[4:]:
            mat.update(e)
            mat.advance()
    end = m.state()
    for other in (m2, m3):
        assert all(np.array_equal(end[k], v) for k, v in other.state().items())
    with pytest.raises(InputError, match="steel entries"):
        bad = [dict(it, state=dict(it["state"], steel_stress=np.zeros(3))) for it in items]
        make().restore_points(bad)
    with pytest.raises(InputError, match="volume fraction"):
        ReinforcedMaterial(IsotropicElastic(3e4, 0.2, 2), SmearedSteel.uniform(2, 1.2, [0, 0, 1]))


def test_tangent_is_the_derivative_of_the_stress():
    """Mandel tangent (1 − ρ) C_c + ρ E_t P⊗P against central differences of the stress, for an
    oblique layer in the elastic and in the plastic range (H > 0), relative error < 1e-7."""
    d = np.array([0.3, -0.5, 0.81])
    st = SmearedSteel.uniform(1, 0.04, d, E_S, 1500.0, FY)
    dd = np.outer(d, d) / np.dot(d, d)
    P = np.array([dd[0, 0], dd[1, 1], dd[2, 2], math.sqrt(2) * dd[1, 2], math.sqrt(2) * dd[0, 2],
                  math.sqrt(2) * dd[0, 1]])
    worst = {}
    for label, scale in (("elastic", 0.5), ("plastic", 3.0)):
        rng = np.random.default_rng(5)
        e0 = rng.normal(0.0, 1e-4, 6)
        e0 += (scale * FY / E_S - P @ e0) * P  # sets ε_d = scale·ε_y (|P| = 1)
        m = ReinforcedMaterial(IsotropicElastic(3e4, 0.2, 1), st)
        C = m.update(e0[None]).tangent.reshape(6, 6)
        h = 1e-9
        fd = np.zeros((6, 6))
        for j in range(6):
            ej = np.zeros(6)
            ej[j] = h
            fd[:, j] = (m.update((e0 + ej)[None]).stress[0] - m.update((e0 - ej)[None]).stress[0]) / (2 * h)
        worst[label] = np.abs(fd - C).max() / np.abs(C).max()
        et = E_S * 1500.0 / (E_S + 1500.0) if label == "plastic" else E_S
        assert np.allclose(C, 0.96 * IsotropicElastic(3e4, 0.2, 1).C + 0.04 * et * np.outer(P, P), rtol=0, atol=1e-9)
    print(f"tangent vs central differences: {worst}")
    assert max(worst.values()) < 1e-7


# ---------------------------------------------------------------------------------------- config run
def _config(outdir_unused=None, steps=6):
    return resolve_config(config={
        "title": "RC prism, smeared bar",
        "mesh": {"shape": "prism", "size": [60.0, 60.0, 120.0], "element_size": 30.0},
        "material": {"model": "isotropic_elastic", "E": 1.0, "nu": 0.2},
        "reinforcement": {"bar": [{"start": [30.0, 30.0, 0.0], "end": [30.0, 30.0, 120.0], "area": 20.0,
                                   "yield_stress": FY}], "steel": {"hardening_modulus": 0.0}},
        "bc": [{"surface": "bottom", "ux": 0.0, "uy": 0.0, "uz": 0.0},
               {"surface": "top", "ux": 0.0, "uy": 0.0, "uz": {"load": 1.0}}],
        "load": {"steps": steps, "path": [0.6]},
        "newton": {"rtol": 1e-11},
        "output": {"fields_every": 3, "checkpoint_every": 2},
    })


def test_config_run_history_fields_and_restart(tmp_path):
    """A [reinforcement] table in an FE² config: the bar yields (steel.max_stress_MPa reaches f_y),
    fields carry steel stress/plastic strain, and a restart reproduces the history bitwise."""
    cfg = _config()
    full = run(cfg, tmp_path / "full", SELF)
    h = read_history(tmp_path / "full" / "history.csv")
    assert full.completed and "steel.max_stress_MPa" in h and "steel.max_plastic_strain" in h
    assert abs(h["steel.max_stress_MPa"][-1] - FY) < 1e-9 * FY and h["steel.max_plastic_strain"][-1] > 0.0
    xdmf = (tmp_path / "full" / "fields.xdmf").read_text()
    assert "steel_stress_MPa" in xdmf and "steel_plastic_strain" in xdmf
    run(cfg, tmp_path / "part", SELF, max_steps=4)
    run(cfg, tmp_path / "part", SELF, restart=True)
    h2 = read_history(tmp_path / "part" / "history.csv")
    for k in ("top.Fz_N", "steel.max_stress_MPa", "steel.max_plastic_strain"):
        assert np.array_equal(h[k], h2[k]), k
    with pytest.raises(InputError, match="no bar"):
        resolve_config(config=dict(cfg, reinforcement={"steel": {}}))
    with pytest.raises(InputError, match="reinforcement.concrete_fraction"):
        resolve_config(config=dict(cfg, reinforcement=dict(cfg["reinforcement"], concrete_fraction="half")))
    emb = resolve_config(config=dict(cfg, reinforcement=dict(cfg["reinforcement"], concrete_fraction="embedded"),
                                     load={"steps": 1, "path": [0.005]}, output={"fields_every": 0}))
    run(emb, tmp_path / "embedded", SELF)
    he = read_history(tmp_path / "embedded" / "history.csv")
    ratio = he["top.Fz_N"][0] / (h["top.Fz_N"][0] * 0.005 / (0.6 / 6))  # both elastic at these loads
    assert 1.0 < ratio < 1.0 + 1e-3  # E_c = 1 MPa: the embedded concrete adds ~ρ·E_c only


# ---------------------------------------------------------------------------------------- discrete
@pytest.mark.slow
def test_smeared_prism_matches_the_discrete_rc_prism(tmp_path):
    """The discrete RC prism of tests/test_reinforcement.py (50 × 50 × 150 mm, central bar of 8 mm,
    same end conditions) against FE² on a gmsh mesh of the same prism with the bar smeared: the
    concrete is isotropic with the E_c that makes the FE² plain prism as stiff as the discrete
    plain prism (ν = 0.2), and the axial rigidities with the bar agree within 3 %; so does FE² in
    P2 cells with the bar integrated along its line (docs/fe2.md, "Embedded steel in P2 cells")."""
    from tests import test_reinforcement as tr

    spec_file = str(tmp_path / "prism_bar.h5")
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.specimen import generate_specimen
    from hcg_fe2.io.hdf5 import save_specimen

    bar = Bar("tie", np.array([tr.TIE["start"], tr.TIE["end"]]), tr.D_BAR, tr.FY)
    save_specimen(generate_specimen(get_mix("benchmark"), Prism(tr.W, tr.W, tr.L), 3, bars=[bar]), spec_file)
    strain = 1.0e-4
    kw = dict(material=tr.ELASTIC, strain=strain, duration=3.0e-3, ramp_time=1.5e-3, damping=3000.0)
    plain = tr._run_to_end(tr.tie_config(spec_file, bar=False, **kw), tmp_path / "plain")
    rc = tr._run_to_end(tr.tie_config(spec_file, bar=True, **kw), tmp_path / "rc")
    delta = strain * tr.L
    ea_plain_d = plain.solver.set_reactions("top")[2] / delta * tr.L
    ea_rc_d = rc.solver.set_reactions("top")[2] / delta * tr.L

    mm = build_macro_mesh(Prism(tr.W, tr.W, tr.L), 20.0, SELF)
    bcs = [Dirichlet("bottom", c) for c in range(3)] + [Dirichlet("top", 0), Dirichlet("top", 1),
                                                       Dirichlet("top", 2, 0.0, delta)]

    def rigidity(factory, degree=1):
        p = MacroProblem(mm, factory, bcs, degree=degree)
        IncrementalSolver(p, NewtonOptions(rtol=1e-12)).advance_to(1.0)
        ea = p.reactions()["top"][2] / delta * tr.L
        p.destroy()
        return ea

    e_ref = 1.0e4
    ea_plain_unit = rigidity(lambda n, gi: IsotropicElastic(e_ref, 0.2, n, gi))
    e_c = e_ref * ea_plain_d / ea_plain_unit  # FE² plain prism as stiff as the discrete one
    bar_fe2 = Bar("tie", np.array([tr.TIE["start"], tr.TIE["end"]]), tr.D_BAR, tr.FY)
    verts = owned_cell_vertices(mm)
    ea_rc_f = rigidity(lambda n, gi: ReinforcedMaterial(IsotropicElastic(e_c, 0.2, n, gi),
                                                        smear_bars([bar_fe2], verts)))
    e_c_nominal = ea_plain_d / (tr.W * tr.W)
    mix = e_c_nominal * (tr.W ** 2 - tr.A_S) + E_S * tr.A_S
    # P2 cells with the bar integrated along its line (its own E_c: the P2 plain prism is softer)
    e_c2 = e_ref * ea_plain_d / rigidity(lambda n, gi: IsotropicElastic(e_ref, 0.2, n, gi), 2)
    ea_rc_2 = rigidity(lambda n, gi: EmbeddedSteelMaterial(IsotropicElastic(e_c2, 0.2, n, gi),
                                                           embed_bars([bar_fe2], verts, 2)), 2)
    print(f"discrete: EA plain {ea_plain_d:.6g}, RC {ea_rc_d:.6g} N; FE² RC {ea_rc_f:.6g} N "
          f"(E_c {e_c:.5g} MPa): FE²/discrete − 1 = {ea_rc_f / ea_rc_d - 1:+.2%}, FE²/mixture − 1 = "
          f"{ea_rc_f / mix - 1:+.2%}; P2 embedded {ea_rc_2:.6g} N (E_c {e_c2:.5g} MPa): "
          f"{ea_rc_2 / ea_rc_d - 1:+.2%}")
    assert abs(ea_rc_f / ea_rc_d - 1.0) < 0.03
    assert abs(ea_rc_2 / ea_rc_d - 1.0) < 0.03


# ---------------------------------------------------------------------------------------- MPI
def _column_history(comm):
    mm, bar, factory = column_problem(comm, lambda n, gi: DamageHardening(3e4, 0.2, 1e-4, 0.5, n, gi),
                                      steel_kw={"hardening_modulus": 1500.0}, slabs=8)
    p = MacroProblem(mm, factory, [Dirichlet("bottom", c) for c in range(3)]
                     + [Dirichlet("top", 0, 0.0, 0.02), Dirichlet("top", 2, 0.0, 1.0)])
    rows = []
    s = IncrementalSolver(p, NewtonOptions(rtol=1e-11), StepOptions(grow_factor=1.0),
                          on_step=lambda rec: rows.append(p.reactions()["top"].copy()))
    for lam in (0.5, -0.1, 0.6):
        s.advance_to(lam, nominal_increment=0.1)
    sigma = p.gather_by_global_cell(p.material.state()["steel_stress"][:, 0])
    n_min = comm.allreduce(p.n_points, op=MPI.MIN)
    p.destroy()
    return np.array(rows), sigma, n_min


@pytest.mark.mpi
def test_one_and_two_ranks_agree():
    """Same load history (tension through yield, compression, reloading; a lateral shear too)
    on 1 and 2 ranks: reactions and per-cell steel stresses agree to 1e-10."""
    world = _column_history(WORLD)
    assert world[2] > 0  # every rank holds Gauss points
    err = None
    if WORLD.rank == 0:
        one = _column_history(SELF)
        try:
            scale = np.abs(one[0]).max()
            d_f = np.abs(world[0] - one[0]).max() / scale
            d_s = np.abs(world[1] - one[1]).max() / np.abs(one[1]).max()
            print(f"1 vs {WORLD.size} ranks: reactions {d_f:.1e}, steel stresses {d_s:.1e}; max steel stress "
                  f"{np.abs(one[1]).max():.1f} MPa")
            assert d_f < 1e-10 and d_s < 1e-10
            assert np.abs(one[1]).max() >= FY
        except Exception as exc:
            err = f"{type(exc).__name__}: {exc}"
    err = WORLD.bcast(err, root=0)
    assert err is None, err
