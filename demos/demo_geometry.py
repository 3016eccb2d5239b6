# SPDX-License-Identifier: MIT
# # LDPM geometry: from a mix design to tessellated specimens and a periodic RVE
#
# This demo runs the geometry pipeline of hcg_fe2 end to end:
#
# 1. a mix design (cement, w/c, air, d0, da, Fuller exponent) gives the simulated aggregate
#    volume V_a0 = [1 − (d0/da)^nF] · v_a · V;
# 2. Fuller diameters are drawn until V_a0 is reached and placed largest first by try-and-reject
#    (gap 0.2·d0, clearance r + 0.55·d0 from the gmsh surface nodes);
# 3. the nodes are tetrahedralized (constrained to the surface triangulation) and every
#    tetrahedron is split into 12 facets (the LDPM tessellation).
#
# It writes, under ``--outdir``: one HDF5 file per specimen, ParaView files (particles, facets,
# cells), a PNG of the particle size distribution against the Fuller curve, and ``run.json``
# with the parameters, versions, seeds and measured identities.
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np


def run(outdir: Path, seed: int, quick: bool = False) -> dict:
    import hcg_fe2
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.geometry.shapes import Cylinder, DogBone, NotchedBeam, Prism
    from hcg_fe2.geometry.specimen import generate_specimen
    from hcg_fe2.io.atomic import atomic_open
    from hcg_fe2.io.hdf5 import save_specimen
    from hcg_fe2.io.vtk import write_cells_vtu, write_facets_vtu, write_particles_vtu

    outdir.mkdir(parents=True, exist_ok=True)
    mix = get_mix("benchmark")
    shapes = {"prism": Prism(100, 100, 200), "notched_beam": NotchedBeam(100, 100, 200, 5, 102.5)}
    if not quick:
        shapes.update(cylinder=Cylinder(100, 200), dogbone=DogBone())
    report = {"package_version": hcg_fe2.__version__, "python": platform.python_version(),
              "numpy": np.__version__, "seed": seed, "mix": mix.to_dict(), "specimens": {}}
    specimens = {}
    for name, shape in shapes.items():
        t0 = time.perf_counter()
        spec = generate_specimen(mix, shape, seed)
        wall = time.perf_counter() - t0
        specimens[name] = spec
        save_specimen(spec, outdir / f"{name}.h5")
        vtk = outdir / "paraview" / name
        vtk.mkdir(parents=True, exist_ok=True)
        part = spec.diameters > 0
        write_particles_vtu(vtk / "particles.vtu", spec.nodes[part], spec.diameters[part])
        f = spec.facets
        write_facets_vtu(vtk / "facets.vtu", f.vertices, {"area": f.area, "length": f.length})
        write_cells_vtu(vtk / "cells.vtu", f.vertices, f.node_a, f.node_b, spec.cells.volume)
        x = spec.nodes[spec.surface_triangles]
        v_surface = float(np.einsum("ij,ij->i", x[:, 0], np.cross(x[:, 1], x[:, 2])).sum() / 6.0)
        s = spec.summary()
        s.update(shape=shape.describe(), wall_time_s=wall, surface_polyhedron_volume_mm3=v_surface,
                 sum_facet_volume_rel_error=float(abs(f.volume.sum() - v_surface) / v_surface),
                 sum_A_l_over_3_rel_error=float(abs((f.area * f.length).sum() / 3 - v_surface) / v_surface))
        report["specimens"][name] = s
        print(f"{name:>13}: {s['particles']:5d} particles, {s['tets']:6d} tets, {s['facets']:7d} facets, "
              f"placed/target = {s['placed_particle_volume_mm3'] / s['target_particle_volume_mm3']:.5f}, "
              f"|ΣV_f − V|/V = {s['sum_facet_volume_rel_error']:.1e}, {wall:.2f} s")
    t0 = time.perf_counter()
    rve = generate_periodic_rve(mix, 48.0 if quick else 60.0, seed)
    wall = time.perf_counter() - t0
    save_specimen(rve, outdir / "periodic_rve.h5")
    s = rve.summary()
    s["wall_time_s"] = wall
    report["specimens"]["periodic_rve"] = s
    print(f"{'periodic_rve':>13}: {s['particles']:5d} particles, {s['tets']:6d} tets, "
          f"Σ tet V / L³ = {rve.facets.volume_signed.sum() / rve.volume:.15f}, {wall:.2f} s")
    _plot_grading(specimens["prism"], mix, outdir / "grading.png")
    with atomic_open(outdir / "run.json", "w") as fh:
        json.dump(report, fh, indent=2, default=float)
    return report


def _plot_grading(spec, mix, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.sort(spec.diameters[spec.diameters > 0])
    v = np.cumsum(d**3) / np.sum(d**3)
    d0, da, nf = mix.min_aggregate_diameter, mix.max_aggregate_diameter, mix.fuller_exponent
    grid = np.linspace(d0, da, 200)
    fuller = ((grid / da) ** nf - (d0 / da) ** nf) / (1 - (d0 / da) ** nf)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(d, v, label=f"placed particles (n = {d.size})")
    ax.plot(grid, fuller, "--", label=f"Fuller curve, nF = {nf}")
    ax.set_xlabel("diameter d [mm]")
    ax.set_ylabel("volume fraction finer than d")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--outdir", default="results/demo_geometry")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--quick", action="store_true", help="two specimens and a small RVE only")
    args = p.parse_args(argv)
    run(Path(args.outdir), args.seed, args.quick)
    print(f"results in {args.outdir}/ (run.json, *.h5, paraview/, grading.png)")


if __name__ == "__main__":
    main()
