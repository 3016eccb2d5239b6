# SPDX-License-Identifier: MIT
"""Embedded steel: the bars integrated along their lines in P2 macro cells (docs/fe2.md,
"Embedded steel in P2 cells").

Geometry (line weights sum to the bar volume, the Gauss-point interpolation of the strain is
exact in P2 cells, the hand-made strain operator of the couplings equals DOLFINx's strain), an
elastic RC prism on an unstructured P2 mesh against the rule of mixtures, the consistent tangent
(one forward-Euler correction solves the linear problem; Newton's quadratic rate with damage
and yielding), the yield plateau, P1 equal to the smeared steel, and a configuration run with
restart.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.fe2.analytic_materials import DamageHardening, IsotropicElastic
from hcg_fe2.fe2.embedded_steel import EmbeddedSteelMaterial, embed_bars
from hcg_fe2.fe2.mesh import build_macro_mesh
from hcg_fe2.fe2.newton import IncrementalSolver, NewtonOptions, StepOptions
from hcg_fe2.fe2.problem import Dirichlet, MacroProblem, point_barycentric
from hcg_fe2.fe2.reinforcement import ReinforcedMaterial, owned_cell_vertices, smear_bars
from hcg_fe2.fe2.run import read_history, resolve_config, run
from hcg_fe2.geometry.reinforcement import Bar
from hcg_fe2.geometry.shapes import Prism
from tests.test_fe2_reinforcement import _config as smeared_config

SELF, WORLD = MPI.COMM_SELF, MPI.COMM_WORLD
E_S, FY = 2.0e5, 400.0
W, L, H_MESH = 60.0, 120.0, 30.0


@pytest.fixture(scope="module")
def prism_mesh():
    return build_macro_mesh(Prism(W, W, L), H_MESH, SELF)


def central_bar(area=20.0, fy=FY):
    return Bar("tie", np.array([[0.5 * W, 0.5 * W, 0.0], [0.5 * W, 0.5 * W, L]]), np.sqrt(4.0 * area / np.pi), fy)


def rollers(delta):
    """Rollers on three faces: the uniform uniaxial-stress field is admissible."""
    return [Dirichlet("bottom", 2), Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("top", 2, 0.0, delta)]


def embedded_factory(mm, concrete, bars, degree, steel_kw=None, fraction="embedded"):
    steel = {"youngs_modulus": E_S, "hardening_modulus": 0.0, **(steel_kw or {})}

    def factory(n, gi):
        return EmbeddedSteelMaterial(concrete(n, gi), embed_bars(bars, owned_cell_vertices(mm), degree, steel),
                                     fraction)

    return factory


def test_line_points_cover_the_bars_and_carry_the_p2_strain(prism_mesh):
    """Σ W_p = Σ A_s ℓ of the bars (1e-12, a bar through the mesh, an inclined polyline, a closed
    loop); ψ sums to 1 and is 1/0 at the Gauss points; for a quadratic displacement field in
    P2 cells the Gauss-point strains interpolated with ψ give the exact axial strain d·ε(x_p)·d
    at every line point (1e-10), and the strain operator of the couplings reproduces the
    problem's Gauss-point strains (1e-12)."""
    mm = prism_mesh
    bars = [central_bar(), Bar("poly", np.array([[5.0, 7.0, 3.0], [50.0, 20.0, 60.0], [12.0, 55.0, 117.0]]), 10.0, FY),
            Bar("loop", np.array([[10.0, 10.0, 40.0], [50.0, 10.0, 40.0], [50.0, 50.0, 40.0], [10.0, 50.0, 40.0]]),
                8.0, FY, closed=True)]
    X = owned_cell_vertices(mm)
    lines = embed_bars(bars, X, 2)
    exact = sum(b.area * b.length for b in bars)
    err_w = abs(lines.weight.sum() / exact - 1.0)
    assert err_w < 1e-12, err_w
    assert np.abs(lines.psi.sum(axis=1) - 1.0).max() < 1e-12
    lam = point_barycentric(2)
    at_points = embed_bars([], X, 2)          # no bars: only the Gauss-point weights
    assert np.allclose(at_points.point_volume.reshape(-1, 4).sum(axis=1),
                       np.abs(np.linalg.det(X[:, 1:] - X[:, :1])) / 6.0, rtol=1e-13, atol=0)
    psi_q = np.linalg.solve(lam.T[None], lam[:, :, None])[..., 0]
    assert np.allclose(psi_q, np.eye(4), atol=1e-13)
    # a quadratic displacement field: u_i = a_i + B_ij x_j + Q_ijk x_j x_k
    rng = np.random.default_rng(3)
    Bm, Q = rng.normal(size=(3, 3)) * 1e-3, rng.normal(size=(3, 3, 3)) * 1e-5
    p = MacroProblem(mm, lambda n, gi: IsotropicElastic(3e4, 0.2, n, gi), rollers(0.0), degree=2)
    p.u.interpolate(lambda x: np.einsum("ij,jn->in", Bm, x) + np.einsum("ijk,jn,kn->in", Q, x, x))
    eps_q = p.strain()

    def grad(x):   # ∂u_i/∂x_j
        return Bm + np.einsum("ijk,k->ij", Q, x) + np.einsum("ikj,k->ij", Q, x)

    d = lines.direction
    exact_d = np.array([di @ grad(x) @ di for di, x in zip(d, lines.position)])
    ppc = 4
    rows = ppc * lines.cell[:, None] + np.arange(ppc)
    interp = np.einsum("li,lq,lqi->l", lines.mandel, lines.psi, eps_q[rows])
    err_e = np.abs(interp - exact_d).max() / np.abs(exact_d).max()
    cells = np.unique(lines.cell)
    B = p.strain_operators(cells)
    nodes = p.V.dofmap.list.array.reshape(p.n_cells_local, -1)[cells]
    ue = p.u.x.array.reshape(-1, 3)[nodes].reshape(len(cells), -1)
    err_b = np.abs(np.einsum("cqia,ca->cqi", B, ue) - eps_q.reshape(-1, 4, 6)[cells]).max() / np.abs(eps_q).max()
    print(f"{lines.n_line_points} line points in {cells.size} cells: bar volume {err_w:.1e}, axial strain "
          f"{err_e:.1e}, strain operator {err_b:.1e}")
    assert err_e < 1e-10 and err_b < 1e-12
    p.destroy()


def _axial(mm, factory, deltas, degree, newton=None):
    p = MacroProblem(mm, factory, rollers(1.0), degree=degree)
    s = IncrementalSolver(p, newton or NewtonOptions(rtol=1e-13, atol=1e-9), StepOptions(grow_factor=1.0))
    out, recs = [], []
    for dl in deltas:
        recs += s.advance_to(dl)
        out.append(p.reactions()["top"][2])
    mat = p.material
    u = p.u.x.array.copy()
    p.destroy()
    return np.array(out), mat, recs, u


def test_p2_elastic_rc_prism_is_the_rule_of_mixtures_and_one_correction_solves_it(prism_mesh):
    """Unstructured P2 prism, central bar, rollers (uniform uniaxial stress admissible):
    F = (E_c A + E_s A_s) ε to 1e-8 for E_c = 1 MPa and 30 GPa, every line point at E_s ε;
    the first correction (tangent and lifting of the couplings) lands on the solution: Newton
    stops after it (|R| ≤ 1e-13 |F_int|) and forward Euler's single correction gives the same
    displacement (1e-10). The same bar smeared over the points of the cells it crosses is printed
    for contrast (it lets the displacement go around the bar)."""
    mm, area, eps = prism_mesh, 20.0, 1.0e-4
    bar = central_bar(area)
    for E_c in (1.0, 3.0e4):
        def concrete(n, gi, E_c=E_c):
            return IsotropicElastic(E_c, 0.2, n, gi)

        fac = embedded_factory(mm, concrete, [bar], 2)
        F, mat, recs_n, u_newton = _axial(mm, fac, [eps * L], 2)
        expected = (E_c * W * W + E_S * area) * eps
        err = abs(F[0] / expected - 1.0)
        sig = mat.state()["steel_stress"][mat.steel.host, mat.steel.slot]
        F1, _, recs, u_fe = _axial(mm, fac, [eps * L], 2, NewtonOptions(scheme="forward_euler"))
        d_fe = np.abs(u_fe - u_newton).max() / np.abs(u_newton).max()

        def smeared(n, gi, E_c=E_c):
            vq = owned_cell_vertices(mm, 4)
            layers = smear_bars([bar], vq, {"youngs_modulus": E_S, "hardening_modulus": 0.0})
            return ReinforcedMaterial(concrete(n, gi), layers, "embedded")

        Fs, *_ = _axial(mm, smeared, [eps * L], 2)
        print(f"E_c = {E_c:g} MPa: embedded F = {F[0]:.6f} N (rule of mixtures {expected:.6f}, error {err:.1e}); "
              f"Newton corrections {recs_n[0].iterations} (|R| {recs_n[0].residuals[-1]:.1e} N), forward Euler vs "
              f"Newton {d_fe:.1e}; smeared over the P2 points {Fs[0]:.3f} N")
        assert err < 1e-8
        assert np.allclose(sig, E_S * eps, rtol=1e-8, atol=0)
        # the one correction lands on the solution: Newton stops after it (|R| ≤ 1e-13 |F_int|), and
        # forward Euler's single correction gives the same displacement
        assert recs_n[0].iterations == 1 and len(recs) == 1 and d_fe < 1e-10


def test_p2_yield_plateau(prism_mesh):
    """Nearly stiffness-free concrete (E_c = 1e-3 MPa), H = 0: after yield the bar carries
    f_y A_s exactly (1e-10); with H > 0 the slope is A_s E_s H/(E_s + H) (+ concrete), 1e-9."""
    mm, area = prism_mesh, 20.0
    eps = np.array([0.5, 1.5, 3.0, 5.0]) * FY / E_S
    for H in (0.0, 2000.0):
        fac = embedded_factory(mm, lambda n, gi: IsotropicElastic(1e-3, 0.2, n, gi), [central_bar(area)], 2,
                               {"hardening_modulus": H})
        F, mat, recs, _ = _axial(mm, fac, list(eps * L), 2)
        steel = F - 1e-3 * eps * W * W
        sigma = np.where(eps * E_S <= FY, E_S * eps, FY + E_S * H / (E_S + H) * (eps - FY / E_S))
        err = np.abs(steel / (area * sigma) - 1.0).max()
        print(f"H = {H:g}: steel force error {err:.1e}")
        assert err < 1e-10
        if H > 0:
            slope = np.diff(F[1:]) / np.diff(eps[1:] * W * W)
            expect = area / (W * W) * E_S * H / (E_S + H) + 1e-3
            assert np.abs(slope / expect - 1.0).max() < 1e-9


def test_p2_newton_is_quadratic_with_damage_and_yielding_bars(prism_mesh):
    """Damage-hardening concrete, a straight and an inclined bar that yield (H = 1500 MPa), three
    increments of 0.1 mm: the macro Newton with the embedded steel's tangent and couplings
    converges quadratically (last observed order of every increment ≥ 1.8)."""
    bars = [central_bar(30.0), Bar("a", np.array([[5.0, 8.0, 0.0], [52.0, 40.0, 120.0]]), 6.0, 350.0)]
    fac = embedded_factory(prism_mesh, lambda n, gi: DamageHardening(3e4, 0.2, 1e-4, 0.5, n, gi), bars, 2,
                           {"hardening_modulus": 1500.0}, "mixture")
    _, mat, recs, _ = _axial(prism_mesh, fac, [0.1, 0.2, 0.3], 2, NewtonOptions(rtol=1e-12, atol=1e-9))
    rates = [[round(r, 2) for r in rec.rates] for rec in recs]
    hist = mat.steel_history()
    print(f"Newton orders per increment {rates}; {hist}")
    assert all(r and r[-1] >= 1.8 for r in rates)
    assert hist["steel.max_plastic_strain"] > 1e-4


def test_p1_embedded_equals_smeared(prism_mesh):
    """In P1 cells (one point, ψ = 1) the line-integrated steel is the smeared steel: the same
    load history (inclined bars, yielding, damage-hardening concrete, both concrete fractions)
    gives the same reactions and concrete states to 1e-12."""
    mm = prism_mesh
    bars = [Bar("a", np.array([[5.0, 8.0, 0.0], [52.0, 40.0, 120.0]]), 6.0, 350.0),
            Bar("b", np.array([[30.0, 30.0, 0.0], [30.0, 30.0, 120.0]]), 8.0, FY)]
    steel = {"youngs_modulus": E_S, "hardening_modulus": 1500.0}

    def concrete(n, gi):
        return DamageHardening(3e4, 0.2, 1e-4, 0.5, n, gi)

    for rule in ("mixture", "embedded"):
        def smeared(n, gi, rule=rule):
            return ReinforcedMaterial(concrete(n, gi), smear_bars(bars, owned_cell_vertices(mm), steel), rule)

        deltas = [0.05, 0.2, 0.4]
        Fs, ms, *_ = _axial(mm, smeared, deltas, 1, NewtonOptions(rtol=1e-12, atol=1e-9))
        Fe, me, *_ = _axial(mm, embedded_factory(mm, concrete, bars, 1, steel, rule), deltas, 1,
                            NewtonOptions(rtol=1e-12, atol=1e-9))
        d = np.abs(Fe - Fs).max() / np.abs(Fs).max()
        ds = np.abs(me.state()["concrete.Stress"] - ms.state()["concrete.Stress"]).max()
        print(f"P1 {rule}: reactions {Fs.round(3)} N, embedded vs smeared {d:.1e}, concrete stress {ds:.1e} MPa")
        assert d < 1e-12 and ds < 1e-9
        assert me.steel_history()["steel.max_plastic_strain"] > 0.0


def test_p2_config_run_yields_and_restarts(tmp_path):
    """``[mesh] degree = 2`` with a [reinforcement] table: the bar yields at f_y, the steel share of
    the reaction while elastic is A_s E_s ε (the bar is continuous: with 1 MPa concrete it carries
    almost all the load), fields carry the steel, and a restart gives the history bitwise."""
    cfg = smeared_config()
    cfg = resolve_config(config={**cfg, "mesh": {**cfg["mesh"], "degree": 2}})
    run(cfg, tmp_path / "full", SELF)
    h = read_history(tmp_path / "full" / "history.csv")
    assert abs(h["steel.max_stress_MPa"][-1] - FY) < 1e-9 * FY and h["steel.max_plastic_strain"][-1] > 0.0
    u1 = h["top.uz_mm"][0]
    share = 20.0 * E_S * u1 / 120.0
    print(f"first increment: F = {h['top.Fz_N'][0]:.2f} N, bar A_s E_s ε = {share:.2f} N")
    assert share <= h["top.Fz_N"][0] <= share * 1.01
    assert "steel_stress_MPa" in (tmp_path / "full" / "fields.xdmf").read_text()
    run(cfg, tmp_path / "part", SELF, max_steps=4)
    run(cfg, tmp_path / "part", SELF, restart=True)
    h2 = read_history(tmp_path / "part" / "history.csv")
    for k in ("top.Fz_N", "steel.max_stress_MPa", "steel.max_plastic_strain"):
        assert np.array_equal(h[k], h2[k]), k


SHORT_BAR = [Bar("short", np.array([[20.0, 20.0, 2.0], [20.0, 20.0, 22.0]]), 12.0, 350.0)]


def _p2_history(comm, bars=None):
    """A P2 RC prism on ``comm``: damage-hardening concrete, an inclined yielding bar and a
    straight one (or ``bars``); tension through yield, unloading, reloading with a lateral shear."""
    mm = build_macro_mesh(Prism(W, W, L), H_MESH, comm)
    bars = bars or [central_bar(30.0), Bar("a", np.array([[5.0, 8.0, 0.0], [52.0, 40.0, 120.0]]), 6.0, 350.0)]
    fac = embedded_factory(mm, lambda n, gi: DamageHardening(3e4, 0.2, 1e-4, 0.5, n, gi), bars, 2,
                           {"hardening_modulus": 1500.0}, "mixture")
    p = MacroProblem(mm, fac, [Dirichlet("bottom", c) for c in range(3)]
                     + [Dirichlet("top", 0, 0.0, 0.02), Dirichlet("top", 2, 0.0, 1.0)], degree=2)
    rows = []
    s = IncrementalSolver(p, NewtonOptions(rtol=1e-11), StepOptions(grow_factor=1.0),
                          on_step=lambda rec: rows.append(p.reactions()["top"].copy()))
    for lam in (0.4, -0.05, 0.5):
        s.advance_to(lam, nominal_increment=0.1)
    st = p.material.state()["steel_stress"]
    sigma = p.gather_by_global_cell(np.abs(st).max(axis=1, initial=0.0))
    n_min = comm.allreduce(p.n_points, op=MPI.MIN)
    steel_min = comm.allreduce(p.material.steel.n_line_points, op=MPI.MIN)
    p.destroy()
    return np.array(rows), sigma, n_min, steel_min


@pytest.mark.mpi
@pytest.mark.parametrize("short", [False, True], ids=["bars through", "bar on one rank"])
def test_p2_embedded_steel_one_and_two_ranks_agree(short):
    """The P2 RC prism with embedded bars on 1 and 2 ranks (line points and their couplings
    split with the cells; or one short bar that only one rank holds, the other assembling no
    coupling): reactions and the largest steel stress at every Gauss point agree to 1e-10."""
    bars = SHORT_BAR if short else None
    world = _p2_history(WORLD, bars)
    assert world[2] > 0
    if short and WORLD.size > 1:
        assert world[3] == 0          # a rank without steel
    err = None
    if WORLD.rank == 0:
        one = _p2_history(SELF, bars)
        try:
            d_f = np.abs(world[0] - one[0]).max() / np.abs(one[0]).max()
            d_s = np.abs(world[1] - one[1]).max() / np.abs(one[1]).max()
            print(f"P2 embedded steel, 1 vs {WORLD.size} ranks: reactions {d_f:.1e}, steel stresses {d_s:.1e}; "
                  f"max steel stress {np.abs(one[1]).max():.1f} MPa")
            assert d_f < 1e-10 and d_s < 1e-10
            assert np.abs(one[1]).max() >= (100.0 if short else 350.0)
        except Exception as exc:
            err = f"{type(exc).__name__}: {exc}"
    err = WORLD.bcast(err, root=0)
    assert err is None, err
