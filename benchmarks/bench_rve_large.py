# SPDX-License-Identifier: MIT
"""Benchmark: the periodic RVE at calibration sizes (one process, the machine's BLAS threads).

HCG calibrations need fine-scale RVEs of L ≥ 5·n·da: C30 at n = 2.5 gives L = 250 mm and about
2 800 particles; C40 at n = 5 gives L = 250 mm with d0 = 5 mm and about 20 600 particles. For
one such RVE this prints, from one run:

* set-up: geometry, operators, elastic factorization (MUMPS Cholesky), fill of the factors;
* a uniaxial tension path under mixed control (lateral stresses zero) through the peak: wall time
  and corrections of every increment, and the mean over the nonlinear increments (those that
  needed more than one correction), for ``compute_tangent = false`` (stresses only, the
  calibration's setting) or ``true`` (condensed tangent, as FE² needs);
* the peak resident memory of the process.

Usage::

    .venv/bin/python benchmarks/bench_rve_large.py --mix C30 --box 250 --increments 24 --max-strain 3.6e-4
    .venv/bin/python benchmarks/bench_rve_large.py --mix C40 --box 250 --increments 6 --max-strain 1.2e-4
    .venv/bin/python benchmarks/bench_rve_large.py --mix C30 --box 250 --tangent      # FE² setting
    .venv/bin/python benchmarks/bench_rve_large.py --mix C30 --box 250 --method explicit --max-strain 4.8e-4

``--method explicit`` runs the quasi-static explicit increments (stresses only; ``--rate`` is
``explicit_strain_per_period``); every increment then counts as nonlinear (its time steps are
printed as corrections).

Target (HCG calibration): < 5 s per nonlinear increment at 2 800 particles.
"""
from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from hcg_fe2.geometry.mix import mix_from_config
from hcg_fe2.geometry.periodic import generate_periodic_rve
from hcg_fe2.ldpm.material import material_from_config
from hcg_fe2.rve import mixed
from hcg_fe2.rve.mixed import run_path
from hcg_fe2.rve.operators import RVEOperators
from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions


def peak_rss_gb() -> float:
    """Peak resident set size of this process, GB (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mix", default="C30")
    ap.add_argument("--material", default=None, help="facet preset (default: the mix name)")
    ap.add_argument("--box", type=float, default=250.0, help="RVE edge L, mm")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--increments", type=int, default=24)
    ap.add_argument("--max-strain", type=float, default=3.6e-4)
    ap.add_argument("--tangent", action="store_true", help="compute the condensed tangent every increment")
    ap.add_argument("--backend", default="auto", choices=("auto", "mumps", "superlu"))
    ap.add_argument("--method", default="auto", choices=("auto", "newton", "initial_stiffness", "explicit"))
    ap.add_argument("--rate", type=float, default=1e-5, help="explicit_strain_per_period (explicit method)")
    a = ap.parse_args(argv)

    mix = mix_from_config(a.mix)
    material = material_from_config(a.material or a.mix)
    t0 = time.perf_counter()
    rve = generate_periodic_rve(mix, a.box, a.seed)
    t_geo = time.perf_counter() - t0
    t0 = time.perf_counter()
    ops = RVEOperators(rve)
    t_ops = time.perf_counter() - t0
    t0 = time.perf_counter()
    el = ops.elastic(material, a.backend)
    t_el = time.perf_counter() - t0
    print(f"RVE {a.mix}, L = {a.box:g} mm, seed {a.seed}: {ops.n_dofs // 6} particles, {ops.n_dofs} DOFs, "
          f"{ops.n_facets} facets, K nnz {ops.nnz}")
    print(f"set-up: geometry {t_geo:.1f} s, operators {t_ops:.1f} s, elastic factorization + 6 solves {t_el:.1f} s "
          f"(factor nnz {el.factorization.nnz_factors:,}); peak memory so far {peak_rss_gb():.2f} GB")

    if a.method == "explicit" and a.tangent:
        ap.error("--method explicit gives stresses only (no --tangent)")
    extra = {"explicit_strain_per_period": a.rate} if a.method == "explicit" else {}
    opts = SolverOptions(method=a.method, compute_tangent=a.tangent, backend=a.backend, **extra)
    solver = PeriodicRVESolver(ops, material, opts)
    rows = []

    def report(rec):
        rows.append((rec.increment, rec.strain[0], rec.stress[0], rec.rve_iterations, rec.factorizations,
                     rec.wall_time))
        print(f"  increment {rec.increment:3d}: ε11 = {rec.strain[0]:.3e}, σ11 = {rec.stress[0]:7.4f} MPa, "
              f"{rec.rve_iterations:3d} corrections, {rec.factorizations} factorizations, {rec.wall_time:6.2f} s",
              flush=True)

    print(f"uniaxial tension, {a.increments} increments to ε11 = {a.max_strain:g}, "
          f"method {a.method}, compute_tangent = {str(a.tangent).lower()}")
    if solver.explicit_setup is not None:
        st = solver.explicit_setup
        print(f"explicit: Δt = {st.time_step:.3e} s, ω₁ = {st.omega_1:.4g} rad/s, {st.steps_per_period:.1f} steps "
              f"per period, rate {a.rate:g} per period")
    t0 = time.perf_counter()
    result = run_path(solver, mixed.uniaxial_tension(a.max_strain, a.increments, "x"), stop_after_peak=0.3,
                      callback=report)
    t_path = time.perf_counter() - t0
    arr = np.array(rows, float).reshape(-1, 6)
    nonlinear = (arr if a.method == "explicit" else arr[arr[:, 3] > 1]) if arr.size else arr
    peak = float(np.max(arr[:, 2])) if arr.size else float("nan")
    print(f"path: {len(rows)} increments in {t_path:.1f} s ({'completed' if result.completed else result.reason}); "
          f"peak σ11 {peak:.4f} MPa")
    if len(nonlinear):
        print(f"nonlinear increments: {len(nonlinear)}, mean {nonlinear[:, 5].mean():.2f} s, "
              f"max {nonlinear[:, 5].max():.2f} s, mean corrections {nonlinear[:, 3].mean():.1f}; "
              f"target < 5 s at ~2 800 particles")
    print(f"peak memory: {peak_rss_gb():.2f} GB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
