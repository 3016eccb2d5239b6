# SPDX-License-Identifier: MIT
"""Study: why FE² and discrete LDPM differ on the compressed 50 × 50 × 100 mm prism.

The prism demo (``demos/demo_fe2_prism.py``) compares, in unconfined compression with fixed
ends, an FE² model (one periodic RVE of L = 50 mm per Gauss point) with a discrete LDPM prism
loaded by a velocity ramp. This script measures the candidate causes of their difference, one
at a time, from one run:

1. **the RVE alone**: the periodic RVE of the FE² run (L = 50 mm) and a larger one
   (``--rve-box``) in unconfined compression (lateral stresses zero) and in compression with
   the lateral strains held at zero, the two limits of the end restraint, along ``--rve-axis``
   (x by default; the prism is loaded along z);
2. **loading rate** of the discrete prism: the demo's ramp (0.3 mm in 0.02 s, 15 mm/s) and
   slower ones (``--rate-factors``: the duration multiplied by each factor);
3. **specimen size / surface layer**: a discrete prism scaled by ``--scale`` (same mix, same
   strain rate), whose cut surface holds a smaller share of the particles;
4. **end restraint**: ``--ends frictionless`` runs the discrete prisms with frictionless ends
   (the demo's case ``compression_frictionless``: end nodes free to slide in x and y and to
   rotate), the loading under which the macro state is uniform and FE² reduces to the
   laterally free RVE of item 1; ``--ends frictionless_flat`` also holds the end nodes'
   rotations θ_x, θ_y (the flat platens of the LDPM benchmark's frictionless test);
   ``--ends fixed_translations`` holds the end nodes' translations and leaves their rotations
   free (fixed ends without the glued cells' rotational restraint).

A fifth candidate, the FE² macro mesh, is measured with ``hcg-fe2 fe2`` runs of the demo's configs
at several ``mesh.element_size`` (docs/fe2.md, "The prism in compression").

Printed: the nominal stress at ε = 3e-3 (the demo's comparison point), the peak and its strain, the wall time
and, for the discrete runs, the largest kinetic / external work ratio.

Usage (one rank: the runs are small; the discrete prisms also run under
``mpirun -n 2 … -m mpi4py``, rank 0 printing and writing the summary)::

    .venv/bin/python benchmarks/bench_fe2_prism_compression.py [--rate-factors 1 2 4]
        [--scale 2] [--rve-box 100] [--rve-axis x] [--ends fixed] [--seed 0] [--set KEY=VALUE]
        [--outdir results/prism_compression_study]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "demos"))

#: Strain at which the demo compares the two models.
EPS_COMPARE = 3e-3


def at_strain(eps, sig, target=EPS_COMPARE) -> float:
    """Stress at ``target`` on a curve (linear interpolation; the last value if the curve ends
    within 2 % short of it, as the discrete history does at its last output; NaN if earlier)."""
    eps, sig = np.asarray(eps), np.asarray(sig)
    if eps.size == 0 or eps.max() < 0.98 * target:
        return float("nan")
    if eps.max() < target:
        return float(sig[np.argmax(eps)])
    return float(np.interp(target, eps, sig))


#: End conditions of the discrete prisms (``--ends``, keys of the demo's ``END_DOFS``) and the
#: demo's load case of each.
ENDS = {"fixed": "compression", "fixed_translations": "compression", "frictionless": "compression_frictionless",
        "frictionless_flat": "compression_frictionless"}


def discrete(case_dir: Path, seed: int, factor: float, scale: float, ends: str = "fixed", overrides=()) -> dict:
    """Discrete compression prism of the demo, duration × ``factor``, size × ``scale``, with
    ``ends`` (a key of :data:`ENDS`) and ``overrides`` (``key=value`` of the discrete run
    configuration, e.g. ``material.tensile_characteristic_length=2000``)."""
    import demo_fe2_prism as demo
    from hcg_fe2.discrete.run import read_history, resolve_config, run

    cfg = demo.discrete_config(ENDS[ends], seed, scale=scale, ends=ends)
    size = cfg["specimen"]["generate"]["size"]
    top = next(b for b in cfg["bc"] if b["set"] == "top")
    top["uz"]["velocity"] /= factor               # same strain, duration × factor
    top["uz"]["ramp_time"] *= factor
    cfg["solver"]["duration"] *= factor
    cfg["output"]["every"] = int(100 * factor * scale)
    from mpi4py import MPI

    t0 = time.perf_counter()
    s = run(resolve_config(config=cfg, overrides=list(overrides)), case_dir)
    MPI.COMM_WORLD.barrier()        # under mpirun rank 0 writes history.csv; the others wait for it
    wall = time.perf_counter() - t0
    h = read_history(case_dir / "history.csv")
    eps = -h["top.uz_mm"] / size[2]
    sig = -h["top.Fz_N"] / (size[0] * size[1])
    ke = h.get("kinetic_energy_Nmm")
    work = h.get("external_work_Nmm")
    ratio = float(np.max(ke[1:] / np.maximum(np.abs(work[1:]), 1e-30))) if ke is not None and work is not None else float("nan")
    return {"rate_mm_per_s": abs(top["uz"]["velocity"]), "strain_rate_per_s": abs(top["uz"]["velocity"]) / size[2],
            "size_mm": size, "ends": ends, "overrides": list(overrides), "sigma_at_3e-3_MPa": at_strain(eps, sig), "peak_MPa": float(np.max(sig)),
            "max_kinetic_over_work": ratio, "strain_at_peak": float(eps[np.argmax(sig)]),
            "steps": s.steps, "wall_s": wall}


#: Axes of the RVE compression (``--rve-axis``); the prism is loaded along z.
AXES = {"x": 0, "y": 1, "z": 2}


def rve(box: float, seed: int, confined: bool, increments: int, axis: str = "x") -> dict:
    """The periodic RVE of the FE² run in compression along ``axis`` (implicit solver, as in
    FE²). One realization is not isotropic: its response depends on the axis by a few per cent."""
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.ldpm.material import get_material
    from hcg_fe2.rve import mixed
    from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions

    r = generate_periodic_rve(get_mix("benchmark"), box, seed)
    solver = PeriodicRVESolver(r, get_material("A"), SolverOptions(compute_tangent=False))
    strain = 1.2 * EPS_COMPARE
    k = AXES[axis]
    if confined:   # all strains prescribed: E_kk = −λ ε, the others 0
        d = np.zeros(6)
        d[k] = -strain
        path = mixed.LoadPath("confined", [mixed.LoadPhase("c", increments, np.ones(6, bool), d, np.zeros(6))], k)
    else:
        path = mixed.unconfined_compression(strain, increments, axis=k)
    t0 = time.perf_counter()
    res = mixed.run_path(solver, path)
    wall = time.perf_counter() - t0
    eps = np.r_[0.0, -res.column("strain", k)]
    sig = np.r_[0.0, -res.column("stress", k)]
    return {"box_mm": box, "particles": int(r.n_particles), "axis": axis,
            "lateral": "strain 0" if confined else "stress 0",
            "sigma_at_3e-3_MPa": at_strain(eps, sig), "peak_MPa": float(np.max(sig)),
            "strain_at_peak": float(eps[np.argmax(sig)]), "increments": len(res.records), "completed": res.completed, "wall_s": wall}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rate-factors", type=float, nargs="*", default=[1.0, 2.0, 4.0])
    p.add_argument("--scale", type=float, nargs="*", default=[2.0], help="larger discrete prisms (size factors)")
    p.add_argument("--rve-box", type=float, nargs="*", default=[50.0, 100.0])
    p.add_argument("--rve-increments", type=int, default=36)
    p.add_argument("--rve-axis", choices=list(AXES), default="x", help="axis of the RVE compression")
    p.add_argument("--ends", choices=list(ENDS), default="fixed", help="end conditions of the discrete prisms")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override of the discrete prisms' run configuration (repeatable), "
                        "e.g. material.tensile_characteristic_length=2000; not applied to the RVEs")
    p.add_argument("--outdir", default="results/prism_compression_study")
    a = p.parse_args(argv)
    import demo_fe2_prism as demo
    from mpi4py import MPI

    from hcg_fe2.discrete.run import resolve_config
    from hcg_fe2.errors import InputError
    from hcg_fe2.log import setup_logging

    try:        # a bad --set is refused before any run
        resolve_config(config=demo.discrete_config(ENDS[a.ends], a.seed, ends=a.ends), overrides=a.set)
    except InputError as err:
        p.error(str(err))

    setup_logging("WARNING")
    root = MPI.COMM_WORLD.rank == 0
    say = print if root else (lambda *args, **kw: None)
    out = Path(a.outdir)
    rows = {"discrete": [], "rve": []}
    for box in a.rve_box:
        for confined in (False, True):
            r = rve(box, a.seed, confined, a.rve_increments, a.rve_axis)
            rows["rve"].append(r)
            say(f"RVE L = {box:g} mm ({r['particles']} particles), along {a.rve_axis}, lateral {r['lateral']}: σ(3e-3) "
                f"{r['sigma_at_3e-3_MPa']:.2f} MPa, peak {r['peak_MPa']:.2f} MPa at ε {r['strain_at_peak']:.3g}, {r['wall_s']:.0f} s", flush=True)
    for f in a.rate_factors:
        r = discrete(out / f"discrete_x{f:g}", a.seed, f, 1.0, a.ends, a.set)
        rows["discrete"].append(r)
        say(f"discrete 50x50x100, {a.ends} ends, rate {r['rate_mm_per_s']:.3g} mm/s: σ(3e-3) {r['sigma_at_3e-3_MPa']:.2f} MPa, "
            f"peak {r['peak_MPa']:.2f} MPa at ε {r['strain_at_peak']:.3g}, max KE/W {r['max_kinetic_over_work']:.3g}, {r['wall_s']:.0f} s", flush=True)
    for s in a.scale:
        r = discrete(out / f"discrete_size{s:g}", a.seed, 1.0, s, a.ends, a.set)
        rows["discrete"].append(r)
        say(f"discrete {r['size_mm']}, {a.ends} ends, rate {r['rate_mm_per_s']:.3g} mm/s (same strain rate): σ(3e-3) "
            f"{r['sigma_at_3e-3_MPa']:.2f} MPa, peak {r['peak_MPa']:.2f} MPa at ε {r['strain_at_peak']:.3g}, max KE/W "
            f"{r['max_kinetic_over_work']:.3g}, {r['wall_s']:.0f} s", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    from hcg_fe2.io.atomic import atomic_write_text

    if root:
        atomic_write_text(out / "summary.json", json.dumps({**rows, "argv": sys.argv[1:]}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
