# SPDX-License-Identifier: MIT
"""FE² performance: RVE updates per second per core, time split, 1 → 2 rank efficiency, FE² vs discrete.

``mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py benchmarks/bench_fe2.py`` prints

* RVE updates (equilibrium solves) per second per core inside FE², for an all-active RVE
  material on the clamped 50 × 50 × 100 mm prism (benchmark mix, L = 50 mm RVEs);
* the share of the wall time spent in the RVEs vs DOLFINx (strain evaluation, assembly,
  MUMPS solve) and the rest (Python, communication);
* the 1 → 2 rank parallel efficiency ``T1 / (2 T2)`` (same problem on COMM_SELF and
  COMM_WORLD; under a serial run only T1);
* the wall-time ratio FE² / discrete LDPM for the demo prism, read from
  ``results/demo_fe2/summary.json`` (``demos/demo_fe2_prism.py``) or, if absent, measured here on
  the tension case.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mpi4py import MPI

from hcg_fe2.parallel import install_abort_handler


def fe2_problem(comm, element_size, steps, u_max):
    from hcg_fe2.fe2.rve_material import make_rve_material
    from hcg_fe2.rve.spec import RVESpec
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.fe2.newton import IncrementalSolver, NewtonOptions, StepOptions
    from hcg_fe2.fe2.problem import Dirichlet, MacroProblem
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import Prism
    from hcg_fe2.ldpm.material import get_material

    spec = RVESpec(mix=get_mix("benchmark"), material=get_material("A"), box_length=50.0, seed=0,
                   realizations=1, solver={"backend": "superlu"})
    mm = build_macro_mesh(Prism(50.0, 50.0, 100.0), element_size, comm)
    bcs = [Dirichlet("bottom", c) for c in range(3)] + [Dirichlet("top", 0), Dirichlet("top", 1),
                                                         Dirichlet("top", 2, 0.0, u_max)]
    from hcg_fe2.fe2.rve_material import RVELibrary

    RVELibrary(spec).realization(0)       # geometry built before the clock starts
    comm.barrier()
    t0 = time.perf_counter()
    p = MacroProblem(mm, lambda n, gi: make_rve_material(spec, n, gi, None), bcs)
    s = IncrementalSolver(p, NewtonOptions(rtol=1e-8), StepOptions(grow_factor=1.0))
    s.advance_to(1.0, nominal_increment=1.0 / steps)
    wall = time.perf_counter() - t0
    m = p.material
    out = {"cells": mm.n_cells, "wall_s": wall, "rve_solves": int(m.rve_solves.sum()), "rve_time_s": m.rve_time,
           "material_s": p.timers["material"], "strain_s": p.timers["strain"], "assemble_s": p.timers["assemble"],
           "solve_s": p.timers["solve"], "steps": len(s.records),
           "newton": int(sum(r.iterations for r in s.records))}
    p.destroy()
    return out


def report(label, r, comm):
    ranks = comm.size
    solves = comm.allreduce(r["rve_solves"])
    rve_t = comm.allreduce(r["rve_time_s"])
    wall = comm.allreduce(r["wall_s"], op=MPI.MAX)
    dolfinx_t = comm.allreduce(r["strain_s"] + r["assemble_s"] + r["solve_s"], op=MPI.MAX)
    rve_max = comm.allreduce(r["rve_time_s"], op=MPI.MAX)
    if comm.rank == 0:
        print(f"[{label}] {r['cells']} cells, {r['steps']} increments, {r['newton']} Newton corrections, "
              f"{ranks} rank(s), wall {wall:.2f} s")
        print(f"    RVE updates: {solves}; per second per core inside the RVE solver {solves / rve_t:.1f}, "
              f"overall (solves / wall / ranks) {solves / wall / ranks:.1f}")
        print(f"    time shares of the wall time (slowest rank): RVEs {100 * rve_max / wall:.1f} %, "
              f"DOLFINx strain+assembly+MUMPS {100 * dolfinx_t / wall:.2f} % "
              f"(assembly {r['assemble_s']:.3f} s, solve {r['solve_s']:.3f} s on rank 0), "
              f"rest {100 * max(0.0, wall - rve_max - dolfinx_t) / wall:.1f} %")
    return wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--element-size", type=float, default=50.0)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--u-max", type=float, default=0.02, help="top displacement, mm (tension)")
    ap.add_argument("--demo-summary", default="results/demo_fe2/summary.json")
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    world = fe2_problem(comm, args.element_size, args.steps, args.u_max)
    t2 = report(f"FE², {comm.size} rank(s)", world, comm)
    if comm.size > 1:
        t1 = None
        if comm.rank == 0:
            serial = fe2_problem(MPI.COMM_SELF, args.element_size, args.steps, args.u_max)
            t1 = report("FE², 1 rank", serial, MPI.COMM_SELF)
        t1 = comm.bcast(t1, root=0)
        if comm.rank == 0:
            print(f"1 → {comm.size} rank efficiency T1/({comm.size}·T{comm.size}) = {t1 / (comm.size * t2):.2f} "
                  f"(T1 = {t1:.2f} s, T{comm.size} = {t2:.2f} s)")
    path = Path(args.demo_summary)
    summary = None
    if comm.rank == 0 and path.is_file():
        summary = json.loads(path.read_text())
    summary = comm.bcast(summary, root=0)
    if summary is None:                   # measure it: the demo's tension case
        import importlib.util

        demo = Path(__file__).parents[1] / "demos" / "demo_fe2_prism.py"
        spec = importlib.util.spec_from_file_location("demo_fe2_prism", demo)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mod.main(["--outdir", str(path.parent), "--cases", "tension"])
        summary = comm.bcast(json.loads(path.read_text()) if comm.rank == 0 else None, root=0)
    if comm.rank == 0:
        for case, res in summary.items():
            if isinstance(res, dict) and "discrete_wall_s" in res:
                print(f"demo prism {case}: FE² {res['fe2_wall_s']:.1f} s vs discrete LDPM {res['discrete_wall_s']:.1f} s "
                      f"→ wall-time ratio FE²/discrete = {res['wall_time_ratio_fe2_over_discrete']:.2f} "
                      f"({res.get('fe2_rve_solves', '?')} RVE solves, peak FE² {res.get('fe2_peak_MPa', float('nan')):.2f}"
                      f" / discrete {res.get('discrete_peak_MPa', float('nan')):.2f} MPa)")


if __name__ == "__main__":
    install_abort_handler()   # an error on one rank ends the whole mpirun job
    main()
