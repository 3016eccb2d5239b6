# SPDX-License-Identifier: MIT
"""Benchmark: periodic LDPM RVE solver costs (one core).

Prints, from one run:

1. elastic operator assembly, sparse LU factorization and solve times for RVEs of ~200,
   ~1 000 and ~3 000 particles (benchmark mix; MUMPS through petsc4py and, up to ~1 000
   particles, SuperLU), with the fill of the factors;
2. the cost of one nonlinear increment of a ~200-particle RVE (uniaxial tension under mixed
   control, increments past the onset of damage; target: < 50 ms), for the default method and
   for full Newton;
3. the batch throughput — RVE increments per second per core — of 100 RVEs sharing one
   geometry realization, for elastic increments and for damaging ones.

Usage: ``.venv/bin/python benchmarks/bench_rve.py [--largest 3000] [--batch 100] [--quick]``
(``--quick``: ~200 and ~1 000 particles, a batch of 20).
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

#: Box edges (mm) giving ~200, ~1 000 and ~3 000 particles with the benchmark mix.
BOXES = {200: 66.0, 1000: 112.0, 3000: 161.0}


def _t(fn, reps=1):
    t0 = time.perf_counter()
    for _ in range(reps):
        out = fn()
    return (time.perf_counter() - t0) / reps, out


def elastic_costs(mix, material, sizes):
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.rve.linear_solvers import MumpsLU, SparseLU, have_mumps
    from hcg_fe2.rve.operators import RVEOperators

    print("\n1. elastic factorization and solves")
    print(f"{'particles':>9} {'DOFs':>6} {'facets':>7} {'K nnz':>9} {'assembly':>9} {'backend':>8} {'factor':>9} "
          f"{'L+U nnz':>10} {'1 solve':>9} {'6 solves':>9}")
    for n in sizes:
        rve = generate_periodic_rve(mix, BOXES[n], 1)
        ops = RVEOperators(rve)
        ws = ops.workspace()
        e0, a = material.normal_modulus, material.shear_normal_coupling
        tangent = np.zeros((ops.n_facets, 3, 3))
        tangent[:, 0, 0], tangent[:, 1, 1], tangent[:, 2, 2] = e0, a * e0, a * e0
        zero = np.zeros((ops.n_facets, 3))
        ops.kinematics(np.zeros(ops.n_dofs), np.zeros(6), ws)
        ops.assemble(zero, tangent, zero, ws, True, True)                     # compile / warm
        t_asm, _ = _t(lambda: ops.assemble(zero, tangent, zero, ws, True, True), 3)
        k = ops.csc(ws.k_data)
        backends = []
        if have_mumps():
            backends.append(("MUMPS", MumpsLU))
        if n <= 1000:
            backends.append(("SuperLU", SparseLU))
        for name, cls in backends:
            if name == "MUMPS":
                cls(k)                                                          # library start-up
            t_f, lu = _t(lambda: cls(k))
            b1 = np.ones(ops.n_dofs)
            t_1, _ = _t(lambda: lu.solve(b1), 5)
            t_6, _ = _t(lambda: lu.solve(ws.k_fm), 3)
            fill = lu.nnz_factors if lu.nnz_factors > 0 else float("nan")
            print(f"{rve.n_particles:>9} {ops.n_dofs:>6} {ops.n_facets:>7} {ops.nnz:>9} {1e3 * t_asm:>7.1f}ms "
                  f"{name:>8} {t_f:>8.3f}s {fill:>10.3g} {1e3 * t_1:>7.2f}ms {1e3 * t_6:>7.2f}ms")
            del lu


def nonlinear_increment(mix, material):
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.rve import mixed
    from hcg_fe2.rve.operators import RVEOperators
    from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions

    rve = generate_periodic_rve(mix, BOXES[200], 1)
    ops = RVEOperators(rve)
    print(f"\n2. one nonlinear increment, {rve.n_particles}-particle RVE ({ops.n_facets} facets, {ops.n_dofs} DOFs): "
          f"uniaxial tension, mixed control, steps of 1e-5 from 6e-5 to 3e-4 (peak ≈ 3e-4)")
    for method in ("auto", "newton", "initial_stiffness"):
        s = PeriodicRVESolver(ops, material, SolverOptions(method=method))
        mixed.run_path(s, mixed.uniaxial_tension(6e-5, 2))                    # elastic, warms up
        times, its, facs = [], [], []

        def rec(r):
            times.append(r.wall_time)
            its.append(r.rve_iterations)
            facs.append(r.factorizations)

        path = mixed.LoadPath("t", [mixed.LoadPhase("t", 24, np.eye(6, dtype=bool)[0],
                                                    np.array([2.4e-4, 0, 0, 0, 0, 0]), np.zeros(6))])
        t0 = time.perf_counter()
        mixed.run_path(s, path, callback=rec)
        wall = time.perf_counter() - t0
        t = np.array(times)
        print(f"   {method:>17}: median {1e3 * np.median(t):6.1f} ms, mean {1e3 * t.mean():6.1f} ms, max "
              f"{1e3 * t.max():6.0f} ms per increment; median {int(np.median(its))} corrections, "
              f"{np.median(facs):.0f} factorizations ({wall:.1f} s for {len(t)} increments)")


def batch_throughput(mix, material, n_rve):
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.rve.batch import BatchRVE

    rve = generate_periodic_rve(mix, BOXES[200], 1)
    batch = BatchRVE(rve, material, n_rve)
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(n_rve, 6))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    directions[:, 0] = np.abs(directions[:, 0]) + 0.5                     # mostly tensile
    print(f"\n3. batch of {n_rve} RVEs ({rve.n_particles} particles each) sharing one geometry")
    for label, scale, steps in (("elastic", (5e-6, 1e-5), 2), ("damaging", (8e-5, 1.1e-4, 1.4e-4), 3)):
        t_all = 0.0
        its = 0
        for a in scale:
            t0 = time.perf_counter()
            res = batch.update(a * directions)
            t_all += time.perf_counter() - t0
            its += int(res.iterations.sum())
            if not res.all_converged:
                print(f"   {int((~res.converged).sum())} RVEs did not converge at scale {a:g}")
                batch.revert()
                break
            batch.advance()
        n_inc = n_rve * len(scale)
        print(f"   {label:>9} increments: {n_inc / t_all:8.1f} RVE increments/s per core "
              f"({1e3 * t_all / n_inc:.1f} ms each, {its / n_inc:.1f} corrections on average)")
        del steps


def main(argv=None):
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.ldpm.material import get_material

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--largest", type=int, default=3000, choices=sorted(BOXES), help="largest RVE (particles)")
    p.add_argument("--batch", type=int, default=100, help="RVEs in the batch")
    p.add_argument("--quick", action="store_true", help="~200 and ~1 000 particles, batch of 20")
    args = p.parse_args(argv)
    mix, material = get_mix("benchmark"), get_material("A")
    sizes = [n for n in sorted(BOXES) if n <= (1000 if args.quick else args.largest)]
    t0 = time.perf_counter()
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.rve.solver import PeriodicRVESolver

    PeriodicRVESolver(generate_periodic_rve(mix, 50.0, 1), material).update(np.array([1e-4, 0, 0, 0, 0, 0]))
    print(f"warm-up (Numba compilation / cache load): {time.perf_counter() - t0:.1f} s")
    elastic_costs(mix, material, sizes)
    nonlinear_increment(mix, material)
    batch_throughput(mix, material, 20 if args.quick else args.batch)


if __name__ == "__main__":
    main()
