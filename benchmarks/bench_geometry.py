# SPDX-License-Identifier: MIT
"""Benchmark: generation + tessellation time versus particle count (one core).

Prints, from one run, the wall time of each stage (surface mesh, Fuller sampling + placement,
constrained Delaunay, tessellation) for the benchmark-mix 100×100×200 prism (~1 500 particles)
and for cubes sized for ~10 000 and ~100 000 particles, then the fitted growth exponent b of
``time ∝ N^b`` (N log N growth shows as b slightly above 1). Targets (issue 2): prism < 5 s,
100 000 particles < 120 s.

Usage: ``.venv/bin/python benchmarks/bench_geometry.py [--largest 100000]``
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def main(argv=None):
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import Prism
    from hcg_fe2.geometry.specimen import generate_specimen

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--largest", type=int, default=100_000, help="particle count of the largest case")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    mix = get_mix("benchmark")
    # warm-up: compile the Numba kernels once so the timings show run time, not compile time
    t0 = time.perf_counter()
    generate_specimen(mix, Prism(60, 60, 60), 0)
    print(f"warm-up (Numba compilation / cache load): {time.perf_counter() - t0:.2f} s")
    per_particle_volume = Prism(100, 100, 200).volume() / 1466.0
    cases = [("prism 100x100x200", Prism(100, 100, 200))]
    for n in (args.largest // 10, args.largest):
        edge = round((n * per_particle_volume) ** (1 / 3), 1)
        cases.append((f"cube {edge:g} mm", Prism(edge, edge, edge)))
    rows = []
    print(f"{'case':>20} {'particles':>10} {'tets':>9} {'facets':>10} {'surface':>8} {'place':>8} "
          f"{'delaunay':>9} {'tessel.':>8} {'total s':>8}")
    for name, shape in cases:
        t0 = time.perf_counter()
        spec = generate_specimen(mix, shape, args.seed)
        total = time.perf_counter() - t0
        t = spec.timings
        rows.append((spec.n_particles, total))
        print(f"{name:>20} {spec.n_particles:10d} {spec.n_tets:9d} {spec.n_facets:10d} {t['surface_s']:8.2f} "
              f"{t['placement_s']:8.2f} {t['delaunay_s']:9.2f} {t['tessellation_s']:8.2f} {total:8.2f}")
        del spec
    n = np.array([r[0] for r in rows], float)
    w = np.array([r[1] for r in rows], float)
    b = np.polyfit(np.log(n), np.log(w), 1)[0]
    nlogn = np.polyfit(np.log(n), np.log(n * np.log(n)), 1)[0]
    print(f"fitted growth exponent: time ∝ N^{b:.2f} (N log N over this range fits N^{nlogn:.2f})")
    print(f"targets: prism {rows[0][1]:.2f} s (< 5 s), {int(n[-1])} particles {w[-1]:.1f} s (< 120 s)")


if __name__ == "__main__":
    main()
