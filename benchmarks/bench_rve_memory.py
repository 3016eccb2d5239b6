# SPDX-License-Identifier: MIT
"""Benchmark: memory of many periodic RVEs over a long loading history, SuperLU vs MUMPS.

FE² keeps one RVE solver per active Gauss point; every macro Newton iteration is a *trial*
``update`` (which discards the previous trial and its tangent factorization), a converged macro
step ``advance``-s, a cut-back ``revert``-s. This script drives ``--rves`` RVE solvers (one
geometry, as the Gauss points of one realization share it) through ``--increments`` increments of
a tension path into the softening range with the FE² pattern — three trials per increment, every
fifth increment one reverted attempt first — and prints the resident memory every ten increments
for each backend, then the growth from increment 10 to the last one.

``--per-rve`` measures instead what one RVE costs in memory with and without
``keep_factorization`` (the LU of a damaged RVE's tangent kept between increments, or not):
``--rves`` solvers of one geometry are built, taken into the damaged range in ``--increments``
uniaxial-strain increments, and the RSS growth per RVE is printed for construction, the damaged
trial state and the commit, with the mean time and corrections per RVE increment.

Usage::

    .venv/bin/python benchmarks/bench_rve_memory.py [--rves 16] [--increments 50]
    .venv/bin/python benchmarks/bench_rve_memory.py --per-rve --mix C30 --coarsen 2.5 --box 250 --rves 50 --increments 4
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from hcg_fe2.geometry.mix import mix_from_config
from hcg_fe2.geometry.periodic import generate_periodic_rve
from hcg_fe2.ldpm.material import material_from_config
from hcg_fe2.rve.linear_solvers import have_mumps
from hcg_fe2.rve.operators import RVEOperators
from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions


def rss_mb() -> float:
    """Current resident set size of this process, MB."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 1e6


def drive(backend: str, n_rves: int, increments: int, ops, material) -> list:
    """RSS (MB) after every increment of ``n_rves`` RVEs driven with the FE² call pattern."""
    solvers = [PeriodicRVESolver(ops, material, SolverOptions(backend=backend)) for _ in range(n_rves)]
    out = []
    d_eps = 1.2e-5                      # past the peak (~1.9e-4) by increment ~16, far into softening by 50
    for k in range(1, increments + 1):
        for i, s in enumerate(solvers):
            target = np.zeros(6)
            target[0] = d_eps * k * (1.0 + 0.01 * i)
            target[1] = target[2] = -0.18 * target[0]
            if k % 5 == 0:              # a cut-back: one trial, then revert
                s.update(target * 1.05)
                s.revert()
            for frac in (0.9, 0.97, 1.0):   # macro Newton iterations: trials converging to the target
                s.update(target * frac)
            s.advance()
        out.append(rss_mb())
        if k % 10 == 0:
            print(f"  {backend:8s} increment {k:3d}: RSS {out[-1]:8.1f} MB", flush=True)
    del solvers
    return out


def per_rve(ops, material, n_rves: int, increments: int, keep: bool, max_strain: float = 1.2e-4) -> dict:
    """RSS growth per RVE (MB) and mean cost per RVE increment, for one ``keep_factorization``."""
    shared = PeriodicRVESolver(ops, material)
    r0 = rss_mb()
    solvers = [PeriodicRVESolver(ops, material, SolverOptions(keep_factorization=keep), workspace=shared.ws)
               for _ in range(n_rves)]
    r1 = rss_mb()
    t0 = time.perf_counter()
    iters = 0
    r2 = r3 = r1
    for k in range(1, increments + 1):
        target = np.zeros(6)
        target[0] = max_strain * k / increments       # uniaxial strain past the elastic limit
        for s in solvers:
            r = s.update(target)
            if not r.converged:
                raise RuntimeError(f"RVE increment {k} did not converge: {r.status.reason}")
            iters += r.iterations
        r2 = rss_mb()
        for s in solvers:
            s.advance()
        r3 = rss_mb()
    dt = time.perf_counter() - t0
    n = n_rves * increments
    del solvers
    return {"construct": (r1 - r0) / n_rves, "trial": (r2 - r1) / n_rves, "total": (r3 - r0) / n_rves,
            "time": dt / n, "corrections": iters / n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rves", type=int, default=16)
    ap.add_argument("--increments", type=int, default=50)
    ap.add_argument("--box", type=float, default=50.0)
    ap.add_argument("--per-rve", action="store_true", help="memory per RVE with and without keep_factorization")
    ap.add_argument("--mix", default="benchmark")
    ap.add_argument("--material", default=None, help="facet preset (default: A for the benchmark mix, else the mix)")
    ap.add_argument("--coarsen", type=float, default=1.0, help="coarse-graining factor of the mix (CG RVE)")
    ap.add_argument("--max-strain", type=float, default=1.2e-4,
                    help="--per-rve: final uniaxial strain (1.2e-4: damaged, pre-peak; 6e-4: past the peak)")
    ap.add_argument("--keep", choices=("true", "false"), help=argparse.SUPPRESS)   # one setting (child process)
    a = ap.parse_args(argv)
    if a.per_rve and a.keep is None:     # each setting in a fresh process: freed memory is not reused
        import subprocess
        import sys

        args = [sys.executable, __file__] + list(sys.argv[1:] if argv is None else argv)
        for keep in ("true", "false"):
            subprocess.run(args + ["--keep", keep], check=True)
        return 0
    if a.per_rve:
        mix = mix_from_config(a.mix)
        mix = mix.coarsened(a.coarsen) if a.coarsen != 1.0 else mix
        ops = RVEOperators(generate_periodic_rve(mix, a.box, 0))
        material = material_from_config(a.material or ("A" if a.mix == "benchmark" else a.mix))
        print(f"{a.rves} RVEs: mix {a.mix} × {a.coarsen:g}, L = {a.box:g} mm, {ops.n_dofs} DOFs, {ops.n_facets} facets, "
              f"K nnz {ops.nnz}; {a.increments} uniaxial-strain increments to {a.max_strain:g}", flush=True)
        for keep in (a.keep == "true",):
            m = per_rve(ops, material, a.rves, a.increments, keep, a.max_strain)
            print(f"keep_factorization = {str(keep).lower():5s}: per RVE {m['construct']:.2f} MB built, "
                  f"+{m['trial']:.2f} MB damaged trial, {m['total']:.2f} MB in all after the commits; "
                  f"{m['time'] * 1e3:.0f} ms and {m['corrections']:.1f} corrections per RVE increment", flush=True)
        return 0
    ops = RVEOperators(generate_periodic_rve(mix_from_config("benchmark"), a.box, 0))
    material = material_from_config("A")
    print(f"{a.rves} RVEs of {ops.n_dofs // 6} particles (benchmark mix, L = {a.box:g} mm), {a.increments} increments, "
          "3 trials per increment, a revert every 5th", flush=True)
    backends = ["superlu"] + (["mumps"] if have_mumps() else [])
    for b in backends:
        t0 = time.perf_counter()
        rss = drive(b, a.rves, a.increments, ops, material)
        first = rss[min(9, len(rss) - 1)]
        print(f"{b}: RSS after increment 10 {first:.1f} MB, after {len(rss)} {rss[-1]:.1f} MB, growth "
              f"{rss[-1] - first:+.1f} MB ({(rss[-1] - first) / max(len(rss) - 10, 1) * 1e3:+.0f} kB per increment); "
              f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
