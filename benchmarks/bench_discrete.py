# SPDX-License-Identifier: MIT
"""Benchmark of the discrete LDPM solver, printed from one run.

1. Facet kernel throughput (strain + facet law + force assembly) on the benchmark prism mesh
   (151 644 facets), in facet updates per second on one core, next to the memory bandwidth
   measured in the same run (a large array copy) and the implied fraction of the bandwidth
   roofline (bytes that one facet update must move at least / measured bandwidth).
2. Explicit step time of the full solver on the prism (one rank), steps per second.
3. 1 → 2 rank parallel efficiency of the explicit solver: the same number of steps under
   ``mpirun -n 1`` and ``mpirun -n 2`` (launched by this script), efficiency = t1 / (2 t2).

Usage: ``.venv/bin/python benchmarks/bench_discrete.py [--steps 2000]``
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hcg_fe2.parallel import install_abort_handler

ROOT = Path(__file__).resolve().parents[1]
PRISM = ROOT / "tests" / "data" / "ldpm-benchmarks" / "prism100x100x200" / "prism100x100x200"
#: bytes a facet update must move at least: geometry n, m, l, r_a, r_b, A, ℓ (17 doubles) and
#: two node ids (2 int64) read; state read (ε, σ, ε_N^max, ε_T^max, W: 9 doubles) and written
#: (ε, σ, maxima, W, dissipation, crack opening: 11 doubles); ε_V (1 double) read.
BYTES_PER_FACET = (17 + 2 + 9 + 11 + 1) * 8


def memory_bandwidth(n_bytes: int = 400_000_000, repeats: int = 5) -> float:
    """Copy bandwidth (read + write) of a large float64 array, GB/s (best of ``repeats``)."""
    a = np.ones(n_bytes // 8)
    b = np.empty_like(a)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t0)
    return 2 * n_bytes / best / 1e9


def kernel_throughput(strain_scale: float = 2e-4, repeats: int = 100) -> dict:
    """Facet updates per second on one core for a random affine strain field of ``strain_scale``.

    2e-4 is about three times the elastic limit σt/E0 of set A: nearly every facet is on a
    fracture or friction boundary (the expensive branches); 1e-5 keeps every facet elastic.
    """
    from hcg_fe2.geometry.workbench import import_workbench
    from hcg_fe2.ldpm.facet_law import FacetState, update_facets
    from hcg_fe2.ldpm.forces import scatter_internal_forces
    from hcg_fe2.ldpm.kinematics import facet_strains, tet_volumetric_strain
    from hcg_fe2.ldpm.material import get_material
    from hcg_fe2.ldpm.tessellation import tet_volumes

    spec = import_workbench(str(PRISM), d0=6.0)
    f = spec.facets
    p = get_material("A").to_array()
    n = spec.n_nodes
    rng = np.random.default_rng(0)
    grad = rng.normal(scale=strain_scale, size=(3, 3))
    u = spec.nodes @ grad.T
    theta = rng.normal(scale=1e-5, size=(n, 3))
    strain = np.zeros((f.n_facets, 3))
    eps_v_tet = np.zeros(spec.n_tets)
    v0 = tet_volumes(spec.nodes, spec.tets)
    tet_points = np.ascontiguousarray(spec.nodes[spec.tets])
    st = FacetState.zeros(f.n_facets)
    force, moment = np.zeros((n, 3)), np.zeros((n, 3))

    def one():
        tet_volumetric_strain(tet_points, u, spec.tets, v0, eps_v_tet)
        facet_strains(u, theta, f.node_a, f.node_b, f.normal, f.tangent_m, f.tangent_l, f.lever_a, f.lever_b,
                      f.length, strain)
        update_facets(p, strain, np.repeat(eps_v_tet, 12), f.length, f.area, st.strain, st.stress,
                      st.max_normal_strain, st.max_shear_strain, st.internal_work, st.strain, st.stress,
                      st.max_normal_strain, st.max_shear_strain, st.internal_work, st.dissipated_energy,
                      st.crack_opening)
        scatter_internal_forces(st.stress, f.area, f.normal, f.tangent_m, f.tangent_l, f.lever_a, f.lever_b,
                                f.node_a, f.node_b, force, moment)

    one()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        one()
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {"facets": f.n_facets, "best_s": best, "median_s": float(np.median(times)),
            "updates_per_s": f.n_facets / best, "updates_per_s_median": f.n_facets / float(np.median(times))}


def worker(steps: int) -> None:
    """Run ``steps`` explicit steps of the free-vibration set-up; print JSON on rank 0."""
    from mpi4py import MPI

    from hcg_fe2.discrete.run import DiscreteRun, resolve_config

    comm = MPI.COMM_WORLD
    cfg = resolve_config(ROOT / "demos" / "configs" / "free_vibration.toml",
                         [f"specimen.workbench={PRISM}"])
    r = DiscreteRun(cfg, comm, Path("/tmp"))
    s = r.solver
    for _ in range(20):
        s.step()
    comm.barrier()
    t0 = time.perf_counter()
    for _ in range(steps):
        s.step()
    comm.barrier()
    wall = time.perf_counter() - t0
    wall = comm.allreduce(wall, op=MPI.MAX)
    if comm.rank == 0:
        print(json.dumps({"ranks": comm.size, "steps": steps, "wall_s": wall}))


def launch(n: int, steps: int) -> dict:
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", str(n), sys.executable, "-m", "mpi4py",
           __file__, "--worker", "--steps", str(steps)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    line = [ln for ln in out.splitlines() if ln.startswith("{")][-1]
    return json.loads(line)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(args.steps)
        return
    bw = memory_bandwidth()
    k = kernel_throughput(2e-4)
    k_el = kernel_throughput(1e-5)
    roofline = bw * 1e9 / BYTES_PER_FACET
    print(f"memory bandwidth (array copy, read + write): {bw:.1f} GB/s")
    print(f"facet kernel (ε_V + strain + law + forces), {k['facets']} facets, damaging state (strains ~2e-4): best {k['best_s'] * 1e3:.2f} ms "
          f"→ {k['updates_per_s'] / 1e6:.1f} M facet updates/s/core (median {k['updates_per_s_median'] / 1e6:.1f} M/s)")
    print(f"bandwidth roofline at ≥ {BYTES_PER_FACET} B/facet: {roofline / 1e6:.1f} M updates/s → "
          f"{100 * k['updates_per_s'] / roofline:.0f} % of the roofline (target ≥ 40 M/s/core)")
    print(f"same kernel with every facet elastic (strains ~1e-5): {k_el['updates_per_s'] / 1e6:.1f} M facet "
          f"updates/s/core ({100 * k_el['updates_per_s'] / roofline:.0f} % of the roofline)")
    one = launch(1, args.steps)
    two = launch(2, args.steps)
    step_ms = one["wall_s"] / one["steps"] * 1e3
    eff = one["wall_s"] / (2 * two["wall_s"])
    print(f"explicit step on the prism (151 644 facets), 1 rank: {step_ms:.2f} ms/step = "
          f"{1e3 / step_ms:.0f} steps/s = {151644 / step_ms * 1e3 / 1e6:.1f} M facet updates/s")
    print(f"2 ranks: {two['wall_s'] / two['steps'] * 1e3:.2f} ms/step; 1→2 rank parallel efficiency "
          f"{100 * eff:.0f} % (target ≥ 85 %)")


if __name__ == "__main__":
    install_abort_handler()   # an error on one rank ends the whole mpirun job
    main()
