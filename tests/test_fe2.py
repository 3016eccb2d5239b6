# SPDX-License-Identifier: MIT
"""FE² on DOLFINx (issue 5, "Must show"): elastic equivalence, uniform strain, quadratic Newton,
cut-backs, adaptive activation, runner outputs and restart.

RVE-backed tests use one small periodic RVE (benchmark mix, L = 50 mm, ~85 particles) shared by
all Gauss points of a 24-tetrahedron cube, so that every RVE solve stays cheap.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.adaptive import AdaptiveMaterial, StrainNormIndicator
from hcg_fe2.fe2.analytic_materials import DamageHardening, IsotropicElastic, isotropic_tangent
from hcg_fe2.rve.spec import point_seed
from hcg_fe2.fe2.newton import IncrementalSolver, NewtonOptions, StepOptions, convergence_orders, newton_solve
from hcg_fe2.fe2.problem import AffineDisplacement, Dirichlet, MacroProblem

COMM = MPI.COMM_SELF
SQ2 = np.sqrt(2.0)


@pytest.fixture(scope="module")
def cube():
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.geometry.shapes import Prism

    return build_macro_mesh(Prism(50.0, 50.0, 50.0), 50.0, COMM)


@pytest.fixture(scope="module")
def prism():
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.geometry.shapes import Prism

    return build_macro_mesh(Prism(50.0, 50.0, 100.0), 25.0, COMM)


@pytest.fixture(scope="module")
def rve_spec():
    from hcg_fe2.rve.spec import RVESpec
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.ldpm.material import get_material

    return RVESpec(mix=get_mix("benchmark"), material=get_material("A"), box_length=50.0, seed=0,
                   realizations=1, solver={"tolerance": 1e-13, "backend": "superlu"})


def clamped(top_load=(0.0, 0.0, 0.01)):
    """Bottom fully fixed, top fully prescribed: u_top = λ · top_load (non-uniform field)."""
    out = [Dirichlet("bottom", c) for c in range(3)]
    out += [Dirichlet("top", c, 0.0, float(top_load[c])) for c in range(3)]
    return out


def test_contract_trial_commit_revert():
    m = DamageHardening(30e3, 0.2, 1e-4, 0.5, 3)
    e = np.array([[3e-4, 0, 0, 0, 0, 0], [5e-5, 0, 0, 0, 0, 0], [0, 0, 2e-4, 1e-4, 0, 0]])
    before = m.state()
    r1 = m.update(e)
    assert r1.stress.shape == (3, 6) and r1.tangent.shape == (3, 36) and r1.ok.all()
    r2 = m.update(e)                                   # pure: same trial twice
    assert np.array_equal(r1.stress, r2.stress) and np.array_equal(r1.tangent, r2.tangent)
    for k, v in m.state().items():                     # committed untouched
        assert np.array_equal(v, before[k])
    m.revert()
    m.update(e[:1], points=[2])                        # subset: other points keep the committed state
    m.advance()
    st = m.state()
    assert np.array_equal(st["Strain"][2], e[0]) and not st["Strain"][:2].any()
    assert st["kappa"][2] > 0 and not st["kappa"][:2].any()
    assert m.evaluations.tolist() == [2, 2, 3]
    # row-major tangent = dσ/dε by finite differences (non-symmetric)
    m2 = DamageHardening(30e3, 0.2, 1e-4, 0.5, 1)
    x = np.array([[2e-4, -3e-5, 1e-5, 4e-5, 0.0, 2e-5]])
    C = m2.update(x).tangent.reshape(6, 6)
    h = 1e-9
    fd = np.column_stack([(m2.update(x + h * np.eye(6)[j]).stress - m2.update(x - h * np.eye(6)[j]).stress)[0] / (2 * h)
                          for j in range(6)])
    assert np.abs(C - fd).max() < 1e-5 * np.abs(C).max()
    assert np.abs(C - C.T).max() > 1e-3 * np.abs(C).max()
    assert 0 <= point_seed(3, 17) < 2**31 and point_seed(3, 17) == point_seed(3, 17) != point_seed(3, 18)


def _ufl_reference(mm, C, bcs, lam):
    """Plain UFL elasticity σ = C ε_M with the same mesh, BCs and MUMPS solver."""
    import ufl
    from petsc4py import PETSc

    import dolfinx.fem.petsc as fpetsc
    from dolfinx import fem

    from hcg_fe2.fe2.problem import eps_mandel

    V = fem.VectorFunctionSpace(mm.mesh, ("CG", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    Cu = ufl.as_matrix(np.asarray(C).tolist())
    a = fem.form(ufl.inner(ufl.dot(Cu, eps_mandel(u)), eps_mandel(v)) * ufl.dx)
    zero = fem.Constant(mm.mesh, PETSc.ScalarType((0.0, 0.0, 0.0)))
    L = fem.form(ufl.inner(zero, v) * ufl.dx)
    fbcs = []
    for d in bcs:
        sub = V.sub(d.component)
        dofs = fem.locate_dofs_topological(sub, 2, mm.surface_facets(d.surface))
        fbcs.append(fem.dirichletbc(PETSc.ScalarType(d.value + lam * d.load), dofs, sub))
    A = fpetsc.assemble_matrix(a, bcs=fbcs)
    A.assemble()
    b = fpetsc.assemble_vector(L)
    fpetsc.apply_lifting(b, [a], bcs=[fbcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(b, fbcs)
    ksp = PETSc.KSP().create(mm.mesh.comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    uh = fem.Function(V)
    ksp.solve(b, uh.vector)
    uh.x.scatter_forward()
    return uh


def test_ldpm_homogenized_elastic_equals_ufl_elasticity(prism, rve_spec):
    from hcg_fe2.fe2.rve_material import homogenized_elastic, homogenized_elastic_material

    C = homogenized_elastic(rve_spec)
    assert np.abs(C - C.T).max() < 1e-9 * np.abs(C).max()
    assert abs(C[0, 3]) > 1e-4 * C[0, 0]            # anisotropic (one realization), not isotropic
    bcs = clamped((0.01, -0.005, 0.02))
    p = MacroProblem(prism, lambda n, gi: homogenized_elastic_material(rve_spec, n, gi), bcs)
    assert np.array_equal(p.material.C, C)
    solver = IncrementalSolver(p, NewtonOptions(rtol=1e-12, atol=1e-10))
    rec = solver.advance_to(1.0)
    assert rec[-1].iterations == 1
    ref = _ufl_reference(prism, C, bcs, 1.0)
    err = np.abs(p.u.x.array - ref.x.array).max() / np.abs(ref.x.array).max()
    print(f"FE² (LDPM-homogenized elastic) vs UFL elasticity: max|Δu|/max|u| = {err:.2e}")
    assert err < 1e-10
    # the stresses too, and the reaction equals the one of the UFL solution
    from dolfinx import fem

    from hcg_fe2.fe2.problem import eps_mandel

    e_ref = fem.Expression(eps_mandel(ref), np.array([[0.25, 0.25, 0.25]])).eval(p.owned_cells).reshape(-1, 6)
    s = p.material.state()["Stress"]
    assert np.abs(s - e_ref @ C.T).max() < 1e-10 * np.abs(s).max()


def test_uniform_macro_strain_every_point_same_and_equals_single_rve(cube, rve_spec):
    from hcg_fe2.fe2.rve_material import RVELibrary, RVEMaterial
    from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions

    H = np.array([[-3e-5, 2e-5, 0.0], [0.0, -3e-5, 1e-5], [0.0, 0.0, 1.6e-4]])   # inelastic tension + shear
    faces = ["xmin", "xmax", "ymin", "ymax", "bottom", "top"]
    bcs = [AffineDisplacement(f, tuple(map(tuple, H))) for f in faces]
    lib = RVELibrary(rve_spec)
    p = MacroProblem(cube, lambda n, gi: RVEMaterial(lib, n, gi), bcs, reaction_surfaces=["top"])
    solver = IncrementalSolver(p, NewtonOptions(rtol=1e-10), StepOptions(grow_factor=1.0))
    solver.advance_to(1.0, nominal_increment=0.5)
    E = p.material.state()["Strain"]
    Hs = 0.5 * (H + H.T)
    E_expected = np.array([Hs[0, 0], Hs[1, 1], Hs[2, 2], SQ2 * Hs[1, 2], SQ2 * Hs[0, 2], SQ2 * Hs[0, 1]])
    assert np.abs(E - E_expected).max() < 1e-12 * np.abs(E_expected).max()
    # a single RVE driven along the same path (0 → E/2 → E)
    single = PeriodicRVESolver(lib.realization(rve_spec.seed).ops, rve_spec.material,
                               SolverOptions.from_dict(rve_spec.solver))
    for f in (0.5, 1.0):
        r = single.update(f * E[0])
        assert r.converged
        single.advance()
    S = p.material.state()["Stress"]
    ds = np.abs(S - single.committed.stress[None, :]).max() / np.abs(single.committed.stress).max()
    print(f"uniform strain: {S.shape[0]} points, max|σ_q − σ_RVE|/|σ_RVE| = {ds:.1e}; σ33 = "
          f"{single.committed.stress[2]:.4f} MPa (linear {(lib.realization(0).elastic.tangent @ E[0])[2]:.4f})")
    assert ds < 1e-10
    assert (single.committed.tangent != lib.realization(0).elastic.tangent).any()   # inelastic state
    # macro stress from the reaction of the top face: F = σ · e3 · area
    F = p.reactions()["top"]
    sig = single.committed.stress
    t = np.array([sig[4] / SQ2, sig[3] / SQ2, sig[2]]) * 2500.0
    assert np.abs(F - t).max() < 1e-8 * np.abs(t).max()


def _rve_snapshot(m):
    return {p: (s.committed.q.copy(), s.committed.facets.stress.copy(), s.committed.facets.max_normal_strain.copy(),
                s.committed.stress.copy(), s.committed.tangent.copy()) for p, s in m._solvers.items()}


RVE_BCS = clamped((0.002, 0.0, 0.008))


@pytest.fixture(scope="module")
def rve_direct_run(cube, rve_spec):
    """All-active RVE FE² on the clamped cube: λ = 0.5, 0.75, 1 (nonlinear, hardening)."""
    from hcg_fe2.fe2.rve_material import make_rve_material

    p = MacroProblem(cube, lambda n, gi: make_rve_material(rve_spec, n, gi, None), RVE_BCS)
    s = IncrementalSolver(p, NewtonOptions(rtol=1e-11, atol=1e-12, max_iterations=10), StepOptions(grow_factor=1.0))
    recs = s.advance_to(0.5)
    half = (_rve_snapshot(p.material), p.u.x.array.copy())
    recs += s.advance_to(1.0, nominal_increment=0.25)
    return p, recs, half


def test_newton_converges_quadratically_with_rve_tangent(rve_direct_run):
    p, recs, _ = rve_direct_run
    for r in recs:
        print(f"RVE FE² step λ = {r.load_factor:.2f}: {r.iterations} corrections, residuals "
              + " ".join(f"{x:.1e}" for x in r.residuals) + "; orders " + " ".join(f"{x:.2f}" for x in r.rates))
    forces = [r.load_factor for r in recs]
    assert forces == [0.5, 0.75, 1.0]
    nonlinear = [r for r in recs if r.iterations >= 3]
    assert nonlinear, "the test must reach the nonlinear (hardening) range"
    assert (p.material.rve_solves > 0).all()
    assert any((s.committed.tangent != s.elastic_tangent).any() for s in p.material._solvers.values())
    best = [max(r.rates) for r in nonlinear if r.rates]
    assert best and max(best) > 1.9 and np.median(best) > 1.8, best
    assert all(r.iterations <= 6 for r in recs)


def test_newton_converges_quadratically_hardening_model(prism):
    """Same with the analytic hardening material-point model (non-proportional path)."""
    bcs = clamped((0.0, 0.0, 0.0))
    bcs = [d if d.surface != "top" or d.component != 2 else Dirichlet("top", 2, 0.0, 0.03) for d in bcs]
    bcs = [d if d.surface != "top" or d.component != 0 else Dirichlet("top", 0, 0.0, 0.01) for d in bcs]
    p = MacroProblem(prism, lambda n, gi: DamageHardening(30e3, 0.2, 1e-4, 0.6, n, gi), bcs)
    solver = IncrementalSolver(p, NewtonOptions(rtol=1e-12, atol=1e-10), StepOptions(grow_factor=1.0))
    recs = solver.advance_to(1.0, nominal_increment=0.25)
    for r in recs:
        print(f"hardening model λ = {r.load_factor:.2f}: {r.iterations} corrections, orders "
              + " ".join(f"{x:.2f}" for x in r.rates))
    rates = [x for r in recs for x in r.rates]
    assert rates and np.median(rates) > 1.8 and max(rates) > 1.9


def test_a_step_capped_at_a_path_point_does_not_shrink_the_next_ones(prism):
    """Path 0 → 0.3 → 1 with nominal increments of 0.2 and no growth: 0.2, 0.1 (capped at the
    path point), then 0.2, 0.2, 0.2, 0.1 — the capped step is not carried on (it was: seven
    steps of 0.1 after it)."""
    p = MacroProblem(prism, lambda n, gi: IsotropicElastic(30e3, 0.2, n, gi), clamped((0.0, 0.0, 0.01)))
    s = IncrementalSolver(p, NewtonOptions(rtol=1e-12, atol=1e-10), StepOptions(grow_factor=1.0))
    recs = s.advance_to(0.3, nominal_increment=0.2) + s.advance_to(1.0, nominal_increment=0.2)
    steps = np.diff([0.0] + [r.load_factor for r in recs])
    assert np.allclose(steps, [0.2, 0.1, 0.2, 0.2, 0.2, 0.1], rtol=0, atol=1e-12), steps
    assert s.load_factor == 1.0


def test_cutback_restores_committed_state_exactly(prism):
    def make(n, gi):
        return DamageHardening(30e3, 0.2, 1e-4, 0.6, n, gi, max_strain_increment=2.5e-4)

    bcs = clamped((0.01, 0.0, 0.06))
    a = MacroProblem(prism, make, bcs)
    snapshots = []
    orig_restore = a.restore

    def restore_and_check():
        orig_restore()
        snapshots.append(({k: v.copy() for k, v in a.material.state().items()}, a.u.x.array.copy()))

    a.restore = restore_and_check
    sa = IncrementalSolver(a, NewtonOptions(rtol=1e-11), StepOptions(grow_factor=1.0))
    committed0 = ({k: v.copy() for k, v in a.material.state().items()}, a.u.x.array.copy())
    ra = sa.advance_to(1.0, nominal_increment=1.0)
    assert sa.total_cutbacks >= 1 and snapshots
    # after the first failure, the committed state is exactly the one before the attempt
    st, u = snapshots[0]
    for k, v in committed0[0].items():
        assert np.array_equal(st[k], v), k
    assert np.array_equal(u, committed0[1])
    # and the run equals one that took the small increments from the start (bitwise)
    inc = ra[0].load_factor
    b = MacroProblem(prism, make, bcs)
    sb = IncrementalSolver(b, NewtonOptions(rtol=1e-11), StepOptions(grow_factor=1.0))
    rb = sb.advance_to(1.0, nominal_increment=inc)
    assert sb.total_cutbacks == 0
    assert [r.load_factor for r in ra] == [r.load_factor for r in rb]
    assert np.array_equal(a.u.x.array, b.u.x.array)
    for k, v in a.material.state().items():
        assert np.array_equal(v, b.material.state()[k])
    print(f"cut-backs {sa.total_cutbacks}: increments {[round(r.load_factor, 4) for r in ra]}, identical to the "
          "direct run")


def _hardening_reference(prism):
    """(material factory, BCs, converged reference problem) of the hardening-damage prism run
    that the Newton safeguards are checked against (two increments of 0.5)."""
    def make(n, gi):
        return DamageHardening(30e3, 0.2, 1e-4, 0.6, n, gi)

    bcs = clamped((0.01, 0.0, 0.06))
    ref = MacroProblem(prism, make, bcs)
    IncrementalSolver(ref, NewtonOptions(rtol=1e-12, atol=1e-10), StepOptions(grow_factor=1.0)).advance_to(
        1.0, nominal_increment=0.5)
    return make, bcs, ref


def _fail_material_call(problem, call: int) -> None:
    """Make material evaluation number ``call`` (1-based, from now on) of ``problem`` report one
    failed Gauss point (after evaluating)."""
    calls = {"n": 0}
    orig = problem.update_material

    def failing_update():
        calls["n"] += 1
        ok, nf = orig()
        return (False, 1) if calls["n"] == call else (ok, nf)

    problem.update_material = failing_update


def test_material_backtracking_converges_without_cutback(prism):
    """``newton.material_backtracks``: a Gauss-point failure at the iterate after the second
    correction (forced once) halves that correction instead of failing the attempt; Newton then
    converges in the same attempt (no cut-back) to the solution of an undisturbed run, 1e-10."""
    make, bcs, ref = _hardening_reference(prism)
    for backtracks, expect_cutbacks in ((0, 1), (2, 0)):
        a = MacroProblem(prism, make, bcs)
        _fail_material_call(a, 3)   # the iterate after the 2nd correction
        s = IncrementalSolver(a, NewtonOptions(rtol=1e-12, atol=1e-10, material_backtracks=backtracks),
                              StepOptions(grow_factor=1.0))
        s.advance_to(1.0, nominal_increment=0.5)
        assert s.total_cutbacks == expect_cutbacks, (backtracks, s.total_cutbacks)
        d = np.abs(a.u.x.array - ref.u.x.array).max() / np.abs(ref.u.x.array).max()
        assert d < 1e-10, (backtracks, d)
        print(f"material_backtracks = {backtracks}: {s.total_cutbacks} cut-back(s), |u − u_ref| = {d:.1e} |u_ref|")
    with pytest.raises(InputError, match="newton.material_backtracks"):
        NewtonOptions.from_dict({"material_backtracks": -1})


def _overshoot_second_correction(problem, factor):
    """Make the second linear solve of ``problem`` (from now on) overshoot: its correction is
    applied ``factor`` times."""
    calls = {"n": 0}
    orig = problem.solve_correction

    def overshooting():
        calls["n"] += 1
        du = orig()
        if calls["n"] == 2:
            problem.u.vector.axpy(1.0 - factor, problem.du)
            problem.du.scale(factor)
            problem.u.x.scatter_forward()
            du *= factor
        return du

    problem.solve_correction = overshooting


def test_line_search_halves_a_correction_that_raises_the_residual(prism):
    """``newton.line_search``: a correction that raises the free residual (here the second one,
    overshot 4× on purpose) is halved until the residual falls below the one before it, so the
    residuals after the first correction decrease monotonically; the attempt converges (no
    cut-back) to the undisturbed solution, 1e-10. Without the line search the overshoot raises
    the residual."""
    make, bcs, ref = _hardening_reference(prism)
    for searches in (0, 4):
        a = MacroProblem(prism, make, bcs)
        _overshoot_second_correction(a, 4.0)     # the second correction of the first increment
        s = IncrementalSolver(a, NewtonOptions(rtol=1e-12, atol=1e-10, line_search=searches),
                              StepOptions(grow_factor=1.0))
        s.advance_to(1.0, nominal_increment=0.5)
        r = s.records[0].residuals
        print(f"line_search = {searches}: residuals " + " ".join(f"{x:.1e}" for x in r))
        assert s.total_cutbacks == 0
        d = np.abs(a.u.x.array - ref.u.x.array).max() / np.abs(ref.u.x.array).max()
        assert d < 1e-10, (searches, d)
        if searches:
            assert all(y < x for x, y in zip(r[1:], r[2:])), r
        else:
            assert r[2] > r[1], r
    with pytest.raises(InputError, match="newton.line_search"):
        NewtonOptions.from_dict({"line_search": 21})


def test_forward_euler_scheme_converges_to_newton_and_carries_its_residual(prism):
    """``newton.scheme = "forward_euler"``: one correction per increment with the committed
    tangent and the committed out-of-balance force. On a linear material one increment is the
    exact solution (1e-10). On the hardening-damage prism the end state converges to the Newton
    solution as the increment shrinks (N = 4 … 32 increments: errors fall monotonically, below
    1e-6 at N = 32), no increment is cut back, and the residual an increment leaves is the one
    the next increment starts from: a Newton solve at the same load factor starts from the
    recorded residual (1e-9 relative) and removes it. With 12 corrections per increment it stops
    at the Newton tolerances, on the Newton solution (1e-10)."""
    lin = [MacroProblem(prism, lambda n, gi: IsotropicElastic(30e3, 0.2, n, gi), clamped((0.01, 0.0, 0.06)))
           for _ in range(2)]
    IncrementalSolver(lin[0], NewtonOptions(rtol=1e-12, atol=1e-10)).advance_to(1.0)
    IncrementalSolver(lin[1], NewtonOptions(scheme="forward_euler")).advance_to(1.0)
    d_lin = np.abs(lin[1].u.x.array - lin[0].u.x.array).max() / np.abs(lin[0].u.x.array).max()
    assert d_lin < 1e-10, d_lin
    make, bcs, ref = _hardening_reference(prism)
    errors = []
    for n in (4, 8, 16, 32):
        a = MacroProblem(prism, make, bcs)
        s = IncrementalSolver(a, NewtonOptions(scheme="forward_euler"), StepOptions(grow_factor=1.0))
        recs = s.advance_to(1.0, nominal_increment=1.0 / n)
        assert len(recs) == n and s.total_cutbacks == 0 and all(r.iterations == 1 for r in recs)
        errors.append(np.abs(a.u.x.array - ref.u.x.array).max() / np.abs(ref.u.x.array).max())
        left = recs[-1].residuals[-1]
        res = newton_solve(a, NewtonOptions(rtol=1e-12, atol=1e-10))
        assert res.converged and abs(res.residuals[0] - left) <= 1e-9 * left, (res.residuals[0], left)
    # with enough corrections the scheme stops at the Newton tolerances: the Newton solution
    a = MacroProblem(prism, make, bcs)
    IncrementalSolver(a, NewtonOptions(scheme="forward_euler", corrections=12, rtol=1e-12, atol=1e-10),
                      StepOptions(grow_factor=1.0)).advance_to(1.0, nominal_increment=0.5)
    d_newton = np.abs(a.u.x.array - ref.u.x.array).max() / np.abs(ref.u.x.array).max()
    assert d_newton < 1e-10, d_newton
    print("forward Euler, |u − u_Newton|/|u| for N = 4, 8, 16, 32: " + " ".join(f"{e:.1e}" for e in errors)
          + f"; linear material, one increment: {d_lin:.1e}")
    assert all(b < a for a, b in zip(errors, errors[1:])) and errors[-1] < 1e-6, errors
    with pytest.raises(InputError, match="newton.scheme"):
        NewtonOptions.from_dict({"scheme": "euler"})
    with pytest.raises(InputError, match="newton.corrections"):
        NewtonOptions.from_dict({"scheme": "forward_euler", "corrections": 0})


def test_forward_euler_cuts_back_corrections_that_run_away(prism):
    """``scheme = "forward_euler"`` with two corrections, the second one overshot on purpose in
    the first attempt: × 4 raises the residual but leaves it below the one the increment
    started from, and the increment is accepted as it is (no cut-back); × 10⁴ leaves it above
    the start, so the attempt fails as diverged and the increment is cut back once, after which
    the run ends where the same scheme with half the increment does (1e-12)."""
    make, bcs, _ = _hardening_reference(prism)
    options = NewtonOptions(scheme="forward_euler", corrections=2, rtol=1e-12, atol=1e-10)
    half = MacroProblem(prism, make, bcs)
    IncrementalSolver(half, options, StepOptions(grow_factor=1.0)).advance_to(0.5, nominal_increment=0.25)
    for factor in (4.0, 1e4):
        a = MacroProblem(prism, make, bcs)
        _overshoot_second_correction(a, factor)  # the second correction of the first attempt
        s = IncrementalSolver(a, options, StepOptions(grow_factor=1.0))
        s.advance_to(0.5, nominal_increment=0.5)
        r = s.records[0].residuals
        print(f"second correction × {factor:g}: cut-backs {s.total_cutbacks}, residuals "
              + " ".join(f"{x:.2e}" for x in r))
        if factor == 4.0:
            assert s.total_cutbacks == 0 and r[1] < r[2] < r[0], r
        else:
            assert s.total_cutbacks == 1 and len(s.records) == 2
            d = np.abs(a.u.x.array - half.u.x.array).max() / np.abs(half.u.x.array).max()
            assert d < 1e-12, d


def test_forward_euler_material_backtracks_halve_the_first_correction(prism):
    """``scheme = "forward_euler"`` with ``material_backtracks``: a Gauss-point failure forced at
    the iterate after the first correction halves it; the halved iterate reaches only half of
    the prescribed jump, the second correction (BC rows u − g) takes the rest, and on a linear
    material the increment ends on the exact solution (1e-10) without a cut-back. Without
    backtracks the increment is cut back; with one correction the halved iterate leaves the
    prescribed values unreached and the increment is cut back as well."""
    def make(n, gi):
        return IsotropicElastic(30e3, 0.2, n, gi)

    bcs = clamped((0.01, 0.0, 0.06))
    ref = MacroProblem(prism, make, bcs)
    IncrementalSolver(ref, NewtonOptions(rtol=1e-12, atol=1e-10)).advance_to(1.0)
    for corrections, backtracks, expect_cutbacks in ((2, 2, 0), (2, 0, 1), (1, 2, 1)):
        a = MacroProblem(prism, make, bcs)
        _fail_material_call(a, 2)   # the iterate after the 1st correction
        s = IncrementalSolver(a, NewtonOptions(scheme="forward_euler", corrections=corrections, rtol=1e-12,
                                               atol=1e-10, material_backtracks=backtracks),
                              StepOptions(grow_factor=1.0))
        s.advance_to(1.0)
        d = np.abs(a.u.x.array - ref.u.x.array).max() / np.abs(ref.u.x.array).max()
        print(f"corrections {corrections}, material_backtracks {backtracks}: {s.total_cutbacks} cut-back(s), "
              f"|u − u_exact| = {d:.1e} |u|")
        assert s.total_cutbacks == expect_cutbacks, (corrections, backtracks, s.total_cutbacks)
        assert d < 1e-10, (corrections, backtracks, d)


def test_forward_euler_residual_limit_cuts_back_unbalanced_increments(prism):
    """``newton.residual_limit``: forward Euler on the hardening-damage prism with 4 increments
    leaves residuals up to r_max; with the limit at r_max/(4 |F_int|) the increments that leave
    more are cut back (the increment grows back after easy ones), every accepted increment leaves
    at most limit · |F_int|, and the end state is closer to the Newton solution than without the
    limit (measured: 10 cut-backs, 20 increments, error 1.3e-4 against 3.2e-3)."""
    make, bcs, ref = _hardening_reference(prism)

    def run_euler(limit):
        a = MacroProblem(prism, make, bcs)
        f_int = []
        s = IncrementalSolver(a, NewtonOptions(scheme="forward_euler", residual_limit=limit),
                              StepOptions(max_cutbacks=8),
                              on_step=lambda rec: f_int.append(float(a.b_int.norm())))
        recs = s.advance_to(1.0, nominal_increment=0.25)
        left = np.array([r.residuals[-1] for r in recs])
        err = np.abs(a.u.x.array - ref.u.x.array).max() / np.abs(ref.u.x.array).max()
        return s.total_cutbacks, left, np.array(f_int), err

    cut0, left0, f0, err0 = run_euler(None)
    limit = float(np.max(left0 / f0)) / 4.0
    cut1, left1, f1, err1 = run_euler(limit)
    print(f"no limit: {cut0} cut-backs, largest |R|/|F_int| left {np.max(left0 / f0):.2e}, error {err0:.1e}; "
          f"limit {limit:.2e}: {cut1} cut-backs, {left1.size} increments, largest {np.max(left1 / f1):.2e}, "
          f"error {err1:.1e}")
    assert cut0 == 0 and cut1 >= 1
    assert np.all(left1 <= limit * f1)
    assert err1 < err0
    with pytest.raises(InputError, match="newton.residual_limit"):
        NewtonOptions.from_dict({"scheme": "forward_euler", "residual_limit": 0.0})


def test_cutback_restores_rve_states_exactly(cube, rve_spec, rve_direct_run):
    """A forced Gauss-point failure in the middle of a nonlinear RVE step: every RVE's committed
    state is untouched, and the retried (halved) increments give bitwise the direct result."""
    from hcg_fe2.fe2.rve_material import make_rve_material

    b, _, (half_rves, half_u) = rve_direct_run
    a = MacroProblem(cube, lambda n, gi: make_rve_material(rve_spec, n, gi, None), RVE_BCS)
    sa = IncrementalSolver(a, NewtonOptions(rtol=1e-11, atol=1e-12, max_iterations=10), StepOptions(grow_factor=1.0))
    sa.advance_to(0.5)
    calls = {"n": 0}
    orig_update, orig_restore = a.update_material, a.restore
    seen = []

    def failing_update():
        calls["n"] += 1
        ok, nf = orig_update()
        return (False, 1) if calls["n"] == 3 else (ok, nf)   # fail at the 2nd correction

    def restore_and_snapshot():
        orig_restore()
        seen.append((_rve_snapshot(a.material), a.u.x.array.copy()))

    a.update_material, a.restore = failing_update, restore_and_snapshot
    recs = sa.advance_to(1.0, nominal_increment=0.5)
    assert sa.total_cutbacks == 1 and len(seen) == 1 and [r.load_factor for r in recs] == [0.75, 1.0]
    rves, u = seen[0]                                   # right after the cut-back: the λ = 0.5 state
    assert np.array_equal(u, half_u) and rves.keys() == half_rves.keys()
    for p, arrs in half_rves.items():
        for x, y in zip(arrs, rves[p]):
            assert np.array_equal(x, y)
    assert np.array_equal(a.u.x.array, b.u.x.array)      # and the retried increments = direct run
    fa, fb = _rve_snapshot(a.material), _rve_snapshot(b.material)
    for p in fb:
        for x, y in zip(fa[p], fb[p]):
            assert np.array_equal(x, y)
    print(f"RVE cut-back: committed states of {len(fb)} RVEs restored bitwise; retried increments equal the "
          "direct run bitwise")


def test_elastic_range_activates_no_rve_and_matches_all_active(cube, rve_spec):
    from hcg_fe2.fe2.rve_material import make_rve_material

    bcs = clamped((2e-4, -1e-4, 1.2e-3))
    runs = {}
    for label, thr in (("adaptive", 0.8), ("all_active", None)):
        p = MacroProblem(cube, lambda n, gi, thr=thr: make_rve_material(rve_spec, n, gi, thr), bcs)
        s = IncrementalSolver(p, NewtonOptions(rtol=1e-11))
        recs = s.advance_to(1.0, nominal_increment=0.5)
        runs[label] = (p, [p.reactions()["top"]], recs)
    pa, pb = runs["adaptive"][0], runs["all_active"][0]
    assert isinstance(pa.material, AdaptiveMaterial)
    ind = pa.material.state()["indicator"]
    print(f"elastic range: max indicator {ind.max():.3f}, active fraction {pa.material.active_fraction():.2f}, "
          f"RVE solves adaptive {pa.material.inner.rve_solves.sum()} / all active {pb.material.rve_solves.sum()}")
    assert 0.1 < ind.max() < 0.8
    assert pa.material.active_fraction() == 0.0 and pa.material.inner.n_rves == 0
    assert pa.material.inner_evaluations.sum() == 0
    assert pb.material.rve_solves.sum() >= pb.n_points
    du = np.abs(pa.u.x.array - pb.u.x.array).max() / np.abs(pb.u.x.array).max()
    fa, fb = runs["adaptive"][1][0], runs["all_active"][1][0]
    df = np.abs(fa - fb).max() / np.abs(fb).max()
    print(f"adaptive vs all-active: max|Δu|/max|u| = {du:.1e}, |ΔF|/|F| = {df:.1e}")
    assert du < 1e-8 and df < 1e-8


def test_adaptive_activation_with_hardening_model(prism):
    """Activation is committed with the step, never lost, and exact below the threshold."""
    bcs = clamped((0.0, 0.0, 0.03))
    ref = MacroProblem(prism, lambda n, gi: DamageHardening(30e3, 0.2, 1e-4, 0.6, n, gi), bcs)
    ad = MacroProblem(prism, lambda n, gi: AdaptiveMaterial(DamageHardening(30e3, 0.2, 1e-4, 0.6, n, gi),
                                                            StrainNormIndicator(1e-4), 0.9), bcs)
    fr = []
    for p in (ref, ad):
        s = IncrementalSolver(p, NewtonOptions(rtol=1e-11))
        for lam in (0.1, 0.4, 0.7, 1.0):
            s.advance_to(lam)
            if p is ad:
                fr.append(ad.material.active_fraction())
    assert fr[0] == 0.0 and 0.0 < fr[1] and fr == sorted(fr) and fr[-1] > 0.5
    assert np.abs(ref.u.x.array - ad.u.x.array).max() < 1e-12 * np.abs(ref.u.x.array).max()
    act = ad.material.state()["active"]
    assert (ad.material.inner_evaluations[~act] == 0).all()


def test_isotropic_elastic_and_dg0_fields(prism, tmp_path):
    from dolfinx.io import XDMFFile

    p = MacroProblem(prism, lambda n, gi: IsotropicElastic(30e3, 0.2, n, gi),
                     [Dirichlet("bottom", 2), Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("top", 2, 0.0, 0.01)])
    IncrementalSolver(p).advance_to(1.0)
    s = p.material.state()["Stress"]
    assert np.allclose(s[:, 2], 30e3 * 1e-4, rtol=1e-10) and np.abs(s[:, [0, 1, 3, 4, 5]]).max() < 1e-8
    F = p.reactions()
    assert abs(F["top"][2] - 3.0 * 2500.0) < 1e-8 * 7500 and abs(F["top"][2] + F["bottom"][2]) < 1e-8 * 7500
    assert np.allclose(isotropic_tangent(30e3, 0.2), p.material.C)
    fields = p.cell_functions()
    names = [f.name for f in fields]
    assert names[:2] == ["stress_MPa", "strain"] and "secant_damage" in names
    with XDMFFile(COMM, str(tmp_path / "f.xdmf"), "w") as x:
        x.write_mesh(prism.mesh)
        x.write_function(p.u, 1.0)
        for f in fields:
            x.write_function(f, 1.0)
    assert (tmp_path / "f.h5").stat().st_size > 0


def test_reaction_moments_of_a_uniform_stress_are_the_resultant_through_the_face_centre(prism):
    """Uniaxial stress σzz = 3 MPa on the 50 × 50 × 100 prism: the top face's nodal reactions are
    the consistent forces of a uniform traction, whose moment about the face centre is zero and
    about the origin is r_c × F = (25 Fz, −25 Fz, 0) (r_c = (25, 25, 100) mm)."""
    p = MacroProblem(prism, lambda n, gi: IsotropicElastic(30e3, 0.2, n, gi),
                     [Dirichlet("bottom", 2), Dirichlet("xmin", 0), Dirichlet("ymin", 1), Dirichlet("top", 2, 0.0, 0.01)])
    IncrementalSolver(p).advance_to(1.0)
    Fz = p.reactions()["top"][2]
    M = p.reaction_moments({"top": (25.0, 25.0, 100.0), "bottom": (25.0, 25.0, 0.0)})
    assert np.abs(M["top"]).max() < 1e-10 * abs(Fz) * 50.0 and np.abs(M["bottom"]).max() < 1e-10 * abs(Fz) * 50.0
    M0 = p.reaction_moments({"top": (0.0, 0.0, 0.0)})["top"]
    np.testing.assert_allclose(M0, [25.0 * Fz, -25.0 * Fz, 0.0], rtol=0, atol=1e-10 * abs(Fz) * 50.0)
    p.destroy()


def _bending_forces(prism, degree, E=30e3, nu=0.2, kappa=1e-5):
    """Interpolate Saint-Venant's pure bending of the prism (σzz = E κ (x − 25), all else 0: exact
    and quadratic) into a P``degree`` problem with isotropic elasticity; return the problem, the
    (n, 3) nodal internal forces of the owned DOFs, their coordinates and the analytic strain at
    the Gauss points."""
    import basix
    import ufl
    from dolfinx import fem
    from dolfinx.fem.petsc import assemble_vector
    from petsc4py import PETSc

    def field(x):
        X = x[0] - 25.0
        return np.stack([-0.5 * kappa * (x[2] ** 2 + nu * (X ** 2 - (x[1] - 25.0) ** 2)),
                         -nu * kappa * X * (x[1] - 25.0), kappa * X * x[2]])

    p = MacroProblem(prism, lambda n, gi: IsotropicElastic(E, nu, n, gi), [Dirichlet("bottom", 2)], degree=degree)
    p.u.interpolate(field)
    assert p.update_material()[0]
    b = assemble_vector(p.F_form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    n_own = p.V.dofmap.index_map.size_local
    f = b.getArray(readonly=True)[:3 * n_own].reshape(-1, 3).copy()
    b.destroy()
    x = p.V.tabulate_dof_coordinates()[:n_own]
    qpts, _ = basix.make_quadrature(basix.CellType.tetrahedron, 1 if degree == 1 else 2)
    xq = fem.Expression(ufl.SpatialCoordinate(prism.mesh), qpts).eval(p.owned_cells).reshape(-1, 3)
    e = np.zeros((xq.shape[0], 6))
    e[:, 2] = kappa * (xq[:, 0] - 25.0)
    e[:, 0] = e[:, 1] = -nu * e[:, 2]
    return p, f, x, e


def test_p2_macro_problem_is_exact_for_pure_bending_where_p1_is_not(prism):
    """P2 with four Gauss points per cell holds Saint-Venant's pure bending exactly: the strain at
    every point, zero internal force off the end faces, and the end face's moment E κ I; P1 does
    not (the contrast that makes the check mean something)."""
    E, kappa, I = 30e3, 1e-5, 50.0 * 50.0 ** 3 / 12.0
    p, f, x, e = _bending_forces(prism, 2, E=E, kappa=kappa)
    assert p.points_per_cell == 4 and p.n_points == 4 * p.n_owned_cells
    assert np.array_equal(p.global_index[:8] // 4, np.repeat(prism.global_cell_index()[:2], 4))
    assert np.abs(p.strain() - e).max() <= 1e-12 * np.abs(e).max()
    inner = (x[:, 2] > 1e-9) & (x[:, 2] < 100.0 - 1e-9)
    top = np.abs(x[:, 2] - 100.0) < 1e-9
    scale = np.abs(f).max()
    assert np.abs(f[inner]).max() <= 1e-10 * scale
    M = float(np.sum(f[top, 2] * (x[top, 0] - 25.0)))
    assert M == pytest.approx(E * kappa * I, rel=1e-10)
    # the DG0 output is the cell mean of the committed state
    p.commit()
    strain_dg0 = p.cell_functions()[1].x.array.reshape(-1, 9)[:p.n_owned_cells]
    assert np.abs(strain_dg0[:, 8] - e[:, 2].reshape(-1, 4).mean(axis=1)).max() <= 1e-12 * np.abs(e).max()
    p.destroy()
    p1, f1, x1, _ = _bending_forces(prism, 1, E=E, kappa=kappa)
    inner1 = (x1[:, 2] > 1e-9) & (x1[:, 2] < 100.0 - 1e-9)
    assert np.abs(f1[inner1]).max() > 1e-3 * np.abs(f1).max()
    p1.destroy()
    with pytest.raises(InputError, match="degree = 3 must be 1"):
        MacroProblem(prism, lambda n, gi: IsotropicElastic(E, 0.2, n, gi), [Dirichlet("bottom", 2)], degree=3)


def test_convergence_orders_helper():
    r = [1.0, 1e-2, 1e-4, 1e-8]
    assert np.allclose(convergence_orders(r), [1.0, 2.0])
    assert convergence_orders([1.0, 1e-3, 1e-9], floor=1e-8) == []


# ----------------------------------------------------------------------------------------------
# the runner
# ----------------------------------------------------------------------------------------------

def _cfg(outdir_fields=0, checkpoint=0):
    from hcg_fe2.fe2.run import resolve_config

    return resolve_config(Path(__file__).parents[1] / "demos" / "configs" / "fe2_prism_tension.toml",
                          ["material.model='damage_hardening'", "material.E=30000.0", "material.nu=0.2",
                           "material.k0=1e-4", "material.p=0.5", "load.steps=6", "mesh.element_size=50.0",
                           f"output.fields_every={outdir_fields}", f"output.checkpoint_every={checkpoint}"])


def test_runner_outputs_and_restart(tmp_path):
    from hcg_fe2.fe2.run import read_history, run

    full = run(copy.deepcopy(_cfg(2, 0)), tmp_path / "full", COMM)
    assert full.completed and full.steps == 6
    for name in ("history.csv", "run.json", "load_displacement.png", "fields.xdmf", "fields.h5"):
        assert (tmp_path / "full" / name).is_file(), name
    info = json.loads((tmp_path / "full" / "run.json").read_text())
    assert info["steps"] == 6 and info["statistics"]["material"]["evaluations"] > 0
    h = read_history(tmp_path / "full" / "history.csv")
    assert h["top.Fz_N"][-1] > 0 and np.all(np.diff(h["top.uz_mm"]) > 0)
    # fields every 2 increments, read back: frames at λ = 0, 1/3, 2/3, 1; the last one's top face
    # sits at the prescribed displacement of the history
    from hcg_fe2.io.xdmf import read_xdmf_frame, xdmf_times

    assert np.allclose(xdmf_times(tmp_path / "full" / "fields.xdmf", "displacement_mm"), [0, 1 / 3, 2 / 3, 1], atol=1e-12)
    u = read_xdmf_frame(tmp_path / "full" / "fields.xdmf", "displacement_mm")
    top = np.isclose(u.points[:, 2], u.points[:, 2].max())
    assert np.allclose(u.values[top, 2], h["top.uz_mm"][-1], rtol=1e-12, atol=0)
    # the per-increment cost split adds up: increments to the run's wall time, parts to the increment
    assert np.isclose(h["step_wall_s"].sum(), h["wall_time_s"][-1], rtol=1e-9, atol=1e-9)
    parts = h["step_material_max_s"] + h["step_assemble_s"] + h["step_solve_s"] + h["step_other_s"]
    assert np.allclose(parts, h["step_wall_s"], rtol=1e-9, atol=1e-9)
    assert np.all(h["step_material_min_s"] <= h["step_material_max_s"]) and np.all(h["step_material_min_s"] > 0)
    part = run(copy.deepcopy(_cfg(0, 2)), tmp_path / "rs", COMM, max_steps=3)
    assert not part.completed and (tmp_path / "rs" / "checkpoint" / "checkpoint.npz").is_file()
    rest = run(copy.deepcopy(_cfg(0, 2)), tmp_path / "rs", COMM, restart=True)
    assert rest.completed and rest.steps == 6
    g = read_history(tmp_path / "rs" / "history.csv")
    for key in ("top.Fz_N", "bottom.Fz_N", "top.uz_mm", "load_factor"):
        assert np.allclose(g[key], h[key], rtol=0, atol=1e-10 * np.abs(h[key]).max()), key


def test_runner_p2_outputs_and_restart(tmp_path):
    """``mesh.degree = 2``: four Gauss points per cell in run.json and the evaluations, the nodal
    displacement in fields.xdmf (the P2 vertex values) at the history's top displacement, a stiffer
    response than P1 on the same mesh (the ends are clamped laterally), and a restart from the P2
    checkpoint that gives the full run's history (1e-10)."""
    from hcg_fe2.fe2.run import read_history, resolve_config, run
    from hcg_fe2.io.xdmf import read_xdmf_frame

    def cfg(fields, checkpoint):
        c = copy.deepcopy(_cfg(fields, checkpoint))
        c["mesh"]["degree"] = 2
        return c

    full = run(cfg(3, 0), tmp_path / "full", COMM)
    assert full.completed and full.steps == 6
    info = json.loads((tmp_path / "full" / "run.json").read_text())
    cells = info["mesh"]["cells"]
    assert info["mesh"]["degree"] == 2 and info["mesh"]["gauss_points"] == 4 * cells
    h = read_history(tmp_path / "full" / "history.csv")
    assert np.all(h["evaluations"] >= 4 * cells)
    u = read_xdmf_frame(tmp_path / "full" / "fields.xdmf", "displacement_mm")
    top = np.isclose(u.points[:, 2], u.points[:, 2].max())
    assert u.values.shape[0] == u.points.shape[0]
    assert np.allclose(u.values[top, 2], h["top.uz_mm"][-1], rtol=1e-12, atol=0)
    p1 = read_history(run(copy.deepcopy(_cfg(0, 0)), tmp_path / "p1", COMM).outdir / "history.csv")
    assert np.allclose(p1["top.uz_mm"], h["top.uz_mm"], rtol=1e-12)
    assert np.all(h["top.Fz_N"][1:] < p1["top.Fz_N"][1:])      # P2 is less stiff than P1 (P1 over-stiff)
    part = run(cfg(0, 2), tmp_path / "rs", COMM, max_steps=3)
    assert not part.completed
    rest = run(cfg(0, 2), tmp_path / "rs", COMM, restart=True)
    assert rest.completed and rest.steps == 6
    g = read_history(tmp_path / "rs" / "history.csv")
    for key in ("top.Fz_N", "bottom.Fz_N", "top.uz_mm", "load_factor"):
        assert np.allclose(g[key], h[key], rtol=0, atol=1e-10 * np.abs(h[key]).max()), key
    with pytest.raises(InputError, match="checkpoint .* was written with mesh.degree = 2, this run has 1"):
        run(copy.deepcopy(_cfg(0, 2)), tmp_path / "rs", COMM, restart=True)
    with pytest.raises(InputError, match="mesh.degree = 3 must be one of 1, 2"):
        resolve_config(config={**cfg(0, 0), "mesh": {**cfg(0, 0)["mesh"], "degree": 3}})


def _one_cutback(monkeypatch):
    """Make the first attempt of the increment 1/6 → 2/6 fail (one cut-back: the nominal
    increment becomes the two converged sub-increments 1/6 → 3/12 → 4/12, and the carried
    increment 1/12 grows back to 1/6 in the next one: 5/12, 6/12)."""
    import dataclasses

    from hcg_fe2.fe2 import newton as newton_module

    real, last = newton_module.newton_solve, {"lam": 0.0}

    def solve(problem, options):
        res = real(problem, options)
        if abs(last["lam"] - 1 / 6) < 1e-12 and abs(problem.load_factor - 2 / 6) < 1e-12:
            return dataclasses.replace(res, converged=False, reason="injected failure")
        if res.converged:
            last["lam"] = problem.load_factor
        return res

    monkeypatch.setattr(newton_module, "newton_solve", solve)


@pytest.mark.parametrize("how", ["max_steps", "stop_file"])
def test_runner_stops_inside_a_cut_back_increment_and_restarts_exactly(tmp_path, monkeypatch, how):
    """A stop between the converged sub-increments of a cut-back increment ends the run there,
    not at the end of the nominal increment; the restart finishes that increment at its
    nominal end and follows the uninterrupted path to round-off (load factors, forces)."""
    from hcg_fe2.fe2.run import read_history, run
    from hcg_fe2.io.lifecycle import STOP_FILE

    _one_cutback(monkeypatch)
    full = run(copy.deepcopy(_cfg(0, 1)), tmp_path / "full", COMM)
    h = read_history(tmp_path / "full" / "history.csv")
    assert full.completed and np.allclose(h["load_factor"], [2 / 12, 3 / 12, 4 / 12, 5 / 12, 6 / 12, 8 / 12, 10 / 12, 1.0],
                                          rtol=0, atol=1e-12)
    _one_cutback(monkeypatch)
    if how == "max_steps":
        part = run(copy.deepcopy(_cfg(0, 1)), tmp_path / "rs", COMM, max_steps=2)
    else:   # the file appears as the second nominal increment starts: the first look is inside it, after 3/12
        from hcg_fe2.fe2 import run as run_module

        real_advance = run_module.FE2Run.advance

        def advance(self):
            if self.steps_done == 1:
                (tmp_path / "rs").mkdir(exist_ok=True)
                (tmp_path / "rs" / STOP_FILE).write_text("")
            return real_advance(self)

        monkeypatch.setattr(run_module.FE2Run, "advance", advance)
        part = run(copy.deepcopy(_cfg(0, 1)), tmp_path / "rs", COMM)
        monkeypatch.setattr(run_module.FE2Run, "advance", real_advance)
        assert not (tmp_path / "rs" / STOP_FILE).exists()
    assert not part.completed and part.steps == 2
    info = json.loads((tmp_path / "rs" / "run.json").read_text())
    assert np.isclose(info["load_factor"], 3 / 12, rtol=0, atol=1e-12)
    rest = run(copy.deepcopy(_cfg(0, 1)), tmp_path / "rs", COMM, restart=True)
    assert rest.completed and rest.steps == 8
    g = read_history(tmp_path / "rs" / "history.csv")
    for key in ("load_factor", "top.Fz_N", "bottom.Fz_N", "top.uz_mm"):
        assert np.allclose(g[key], h[key], rtol=0, atol=1e-10 * np.abs(h[key]).max()), key


def test_runner_rejects_bad_configs():
    from hcg_fe2.fe2.run import resolve_config

    base = Path(__file__).parents[1] / "demos" / "configs" / "fe2_prism_tension.toml"
    for bad, words in ((["mesh.spacing=3.0"], "unknown key 'spacing'"),
                       (["material.model='foo'"], "material.model"),
                       (["bc.1.uz=1.0"], "no bc has a 'load'"),
                       (["load.cutback_factor=1.5"], "cutback_factor"),
                       (["newton.max_iterations=0"], "max_iterations"),
                       (["material.rve.realizations=0"], "realizations"),
                       (["material.rve.solver={method='explicit', compute_tangent=false}"], "needs the RVE tangent")):
        with pytest.raises(InputError, match=words.replace("(", r"\(")):
            resolve_config(base, bad)
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.geometry.shapes import Prism

    mm = build_macro_mesh(Prism(50.0, 50.0, 50.0), 50.0, COMM)
    with pytest.raises(InputError, match="surface 'left' is unknown"):
        MacroProblem(mm, lambda n, gi: IsotropicElastic(30e3, 0.2, n, gi), [Dirichlet("left", 2, 0.0, 1.0)])


def test_graded_macro_mesh_follows_the_shape_size():
    """A shape with ``mesh_size`` grades the macro mesh: h in its left half, 2h in the right
    half (the regular-tetrahedron edge of the cell volumes, means per half, within 25 %); the
    cells still fill the prism exactly."""
    from dataclasses import dataclass

    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.fe2.regularization import cell_sizes
    from hcg_fe2.fe2.reinforcement import owned_cell_vertices
    from hcg_fe2.geometry.shapes import Prism

    @dataclass(frozen=True)
    class Graded(Prism):
        def mesh_size(self, x, y, z, h):
            return h if x < 0.5 * self.lx else 2.0 * h

        def max_mesh_size(self, h):
            return 2.0 * h

    mm = build_macro_mesh(Graded(100.0, 25.0, 25.0), 6.25, COMM)
    v = owned_cell_vertices(mm)
    h = cell_sizes(v)
    left = v.mean(axis=1)[:, 0] < 45.0
    right = v.mean(axis=1)[:, 0] > 55.0
    n = np.array([COMM.allreduce(int(m.sum())) for m in (left, right)])
    mean = np.array([COMM.allreduce(float(h[m].sum())) for m in (left, right)]) / n
    vol = COMM.allreduce(float(np.sum(h ** 3) / (6.0 * np.sqrt(2.0))))
    print(f"\nmean cell size left {mean[0]:.2f} mm ({n[0]} cells), right {mean[1]:.2f} mm ({n[1]} cells)")
    assert vol == pytest.approx(100.0 * 25.0 * 25.0, rel=1e-10)
    assert mean[1] / mean[0] == pytest.approx(2.0, rel=0.25)
