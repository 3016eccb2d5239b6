# SPDX-License-Identifier: MIT
# # FE² vs discrete LDPM: a prism in uniaxial tension and in compression (run with mpirun -n 2)
#
# The 50 × 50 × 100 mm prism of the benchmark mix (facet preset A), loaded by the top-face
# displacement, is computed twice per load case (tension and compression with fixed ends,
# compression with frictionless ends):
#
# * **FE²** (``hcg-fe2 fe2``, configs ``demos/configs/fe2_prism_<case>.toml``):
#   P1 tetrahedra on DOLFINx, one periodic LDPM RVE (L = 50 mm, ~85 particles) per Gauss point,
#   activated adaptively when its elastic facet stresses approach the facet strength;
# * **discrete LDPM** (``hcg-fe2 run``): a generated prism of the same size, mix and material,
#   explicit dynamics with a slow velocity ramp (quasi-static).
#
# Both load–displacement curves go on one PNG per case, with the wall times.
#
# Compression is computed by FE² on two meshes (element size h and h/2, ``--compression-meshes``):
# past ε ≈ 1.5e-3 the FE² stress depends on the macro mesh (at 3e-3: 80.95 MPa with h = 50 mm,
# 73.98 MPa with h = 25 mm; the discrete prism gives 67.88 MPa at either loading rate tried). No
# cell softens along its own path up to 3e-3 (a post-peak crack band changes nothing), but the
# cells' tangents come close to losing ellipticity (localization indicator 1e-2 at 1.5e-3, where
# the meshes part, and 1e-4 to 1e-3 at 3e-3): a nearly non-elliptic macro problem whose solution
# follows the mesh, which no crack band can regularize (docs/fe2.md, "The prism in
# compression"). The two FE² curves show where FE² and discrete can be compared (up to ~1.5e-3,
# within 4 %) and where they cannot.
#
# The discrete prism has a size effect of its own: at 3e-3 a prism 2× larger in every dimension
# (same mix and strain rate) gives 59.74 MPa and one 3× larger 58.62 MPa, against 67.88 MPa for
# 50 × 50 × 100 mm, whose nodes lie 73 % on its surface. FE²'s periodic RVE has no surface, so
# its like-for-like reference is the large-prism limit: ``--discrete-scale 2`` runs the discrete
# prisms at twice the size (about 6× the cost, measured; curves in strain and nominal stress).
# The glued end cells' held rotations are not this size effect: with them free
# (``bench_fe2_prism_compression.py --ends fixed_translations``) the three prisms lose < 1 %.
#
# The third case, compression with **frictionless ends** (``compression_frictionless``), takes
# the end restraint out: the FE² state is uniform, so FE² is the RVE's own unconfined response
# (no mesh dependence before the peak; the FE² path ends just past it). The discrete end nodes
# hold u_z only: they slide and rotate freely, as the end face of the FE² continuum carries
# neither shear nor couples. Peaks: 44.35 MPa (FE²) and 45.87 MPa (this discrete prism; 46.16
# MPa for one 2× larger, same seed). Holding the end nodes' rotations as well (the flat platens
# of the LDPM benchmark, ``bench_fe2_prism_compression.py --ends frictionless_flat``) raises the
# small prism's peak to 54.58 MPa, 13 % above the 2× prism's (docs/fe2.md, "The prism in
# compression").
#
# ``mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py demos/demo_fe2_prism.py``
# writes results/demo_fe2/{fe2_tension, fe2_compression, fe2_compression_h25,
# fe2_compression_frictionless, discrete_tension, discrete_compression,
# discrete_compression_frictionless}/ (history.csv, run.json, ...), ``fe2_vs_discrete.png`` and
# ``summary.json``. The default macro mesh (element size 50 mm, 42 tetrahedra; 144 for the
# compression mesh h/2) and 8 increments keep the demo to about 10 minutes on 2 cores (10 min
# 29 s measured with the three cases, idle machine);
# ``--element-size 25 --steps 15`` is the configuration of the shipped configs.
# ``--quick`` runs the tension case only, in 2 increments up to QUICK_FRACTION of the top
# displacement (pre-peak, already nonlinear), and the discrete prism over the same displacement
# at the same loading rate with mass scaling 100: about a minute on one core.
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hcg_fe2.log import setup_logging
from hcg_fe2.parallel import install_abort_handler

CONFIGS = Path(__file__).parent / "configs"
SIZE = (50.0, 50.0, 100.0)
AREA = SIZE[0] * SIZE[1]
#: Load cases: top displacement of the discrete run (mm) and its duration (s), end conditions,
#: plot title. Each has its FE² config demos/configs/fe2_prism_<case>.toml, which sets the FE²
#: path (frictionless: to 0.225 mm, just past the FE² peak; the discrete prism, loaded as in the
#: fixed case, peaks later).
CASES = {"tension": {"u_max": 0.03, "duration": 0.02, "ends": "fixed", "title": "tension"},
         "compression": {"u_max": -0.3, "duration": 0.02, "ends": "fixed", "title": "compression"},
         "compression_frictionless": {"u_max": -0.3, "duration": 0.02, "ends": "frictionless",
                                      "title": "compression, frictionless ends"}}
#: --quick: fraction of the load path (and of the discrete run) that is computed.
QUICK_FRACTION = 0.5
#: --quick: mass scaling of the discrete run (its kinetic energy stays small at this rate).
QUICK_MASS_SCALING = 100.0
#: --discrete-scale: allowed size factors of the discrete prism (4: about 10 000 particles).
DISCRETE_SCALE_RANGE = (1.0, 4.0)


#: End conditions of the discrete prism: the DOFs held on every end node. ``frictionless`` is
#: the discrete counterpart of the FE² config's ends (u_z only: no shear traction and no end
#: couples, as on the face of a Cauchy continuum); ``frictionless_flat`` also holds θ_x = θ_y,
#: the flat-platen convention of the LDPM benchmark's frictionless test
#: (demos/configs/unconfined_compression_free.toml), which restrains the end cells' rotations.
#: ``fixed_translations`` holds the three translations of every end node and leaves its
#: rotations free: the discrete counterpart of the FE² config's fixed ends (a Cauchy continuum
#: has no rotational DOF to hold), against ``fixed``, where the end cells are glued to the
#: platens and cannot rotate.
END_DOFS = {"fixed": ("ux", "uy", "uz", "rx", "ry", "rz"),
            "fixed_translations": ("ux", "uy", "uz"),
            "frictionless": ("uz",),
            "frictionless_flat": ("uz", "rx", "ry")}


def discrete_config(case: str, seed: int, fraction: float = 1.0, mass_scaling: float = 1.0,
                    scale: float = 1.0, ends: str | None = None) -> dict:
    """Discrete LDPM prism test with the ends of the FE² config of ``case`` (velocity ramp).

    ``ends`` (a key of :data:`END_DOFS`, by default the case's) names the DOFs held on the end
    nodes, 0 at the bottom and the ramp in u_z at the top. Fixed ends hold all six. With either
    frictionless kind the end nodes slide freely in x and y, except the node nearest to the
    centre of each end, held in x and y against rigid-body motion.

    ``fraction`` < 1 stops the run at that fraction of the top displacement, at the same rate.
    ``scale`` multiplies every dimension of the prism, at the same strain rate and strain path
    (the top velocity × ``scale``): the same mix in a larger prism, with a smaller share of its
    nodes on the surface.
    """
    c = CASES[case]
    size = [scale * d for d in SIZE]
    ramp = 0.1 * c["duration"]
    velocity = scale * c["u_max"] / (c["duration"] - ramp / 2)
    duration = ramp / 2 + fraction * (c["duration"] - ramp / 2)
    sets = {"bottom": {"plane": "z", "value": 0.0}, "top": {"plane": "z", "value": size[2]}}
    held = END_DOFS[ends or c["ends"]]
    centres = [] if "ux" in held else [("bottom", 0.0), ("top", size[2])]
    for end, z in centres:
        sets[f"{end}_centre"] = {"nearest": [size[0] / 2, size[1] / 2, z]}
    bottom = {k: 0.0 for k in held}
    top = dict(bottom)
    top["uz"] = {"type": "velocity_ramp", "velocity": velocity, "ramp_time": ramp}
    bc = [{"set": "bottom", **bottom}, {"set": "top", **top}]
    bc += [{"set": f"{end}_centre", "ux": 0.0, "uy": 0.0} for end, _ in centres]
    return {"title": f"discrete LDPM prism {'x'.join(f'{d:g}' for d in size)}, {case}",
            "specimen": {"generate": {"mix": "benchmark", "shape": "prism", "size": size, "seed": seed}},
            "material": {"preset": "A"},
            "solver": {"duration": duration, "time_step_factor": 0.9, "mass_scaling": mass_scaling},
            "sets": sets, "bc": bc,
            "output": {"every": int(round(100 * scale)), "progress_every": 0, "fields_every": 0}}


def main(argv=None):
    p = argparse.ArgumentParser(description="FE² vs discrete LDPM on a prism in tension and compression")
    p.add_argument("--outdir", default="results/demo_fe2")
    p.add_argument("--element-size", type=float, default=50.0, help="macro element size, mm")
    p.add_argument("--steps", type=int, default=8, help="FE² load increments")
    p.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    p.add_argument("--compression-meshes", type=int, default=2,
                   help="compression: FE² on this many meshes h, h/2, ... (1: the mesh h only)")
    p.add_argument("--skip-discrete", action="store_true")
    p.add_argument("--discrete-scale", type=float, default=1.0, metavar="S",
                   help=f"discrete prisms S times larger in every dimension, same strain rate "
                        f"({DISCRETE_SCALE_RANGE[0]:g} ≤ S ≤ {DISCRETE_SCALE_RANGE[1]:g}; cost about S³)")
    p.add_argument("--seed", type=int, default=0, help="seed of the RVE and of the discrete specimen")
    p.add_argument("--quick", action="store_true",
                   help=f"tension only, 2 increments to {QUICK_FRACTION} of the displacement")
    args = p.parse_args(argv)
    lo, hi = DISCRETE_SCALE_RANGE
    if not lo <= args.discrete_scale <= hi:   # (also refuses NaN)
        raise SystemExit(f"--discrete-scale {args.discrete_scale:g}: must be in [{lo:g}, {hi:g}]")
    fraction = QUICK_FRACTION if args.quick else 1.0
    if args.quick:
        args.cases, args.steps = ["tension"], 2
    comm = MPI.COMM_WORLD
    setup_logging("INFO", comm)
    from hcg_fe2.discrete.run import read_history as read_discrete
    from hcg_fe2.discrete.run import resolve_config as resolve_discrete
    from hcg_fe2.discrete.run import run as run_discrete
    from hcg_fe2.fe2.run import read_history, resolve_config, run

    out = Path(args.outdir)
    results = {}
    for case in args.cases:
        overrides = [f"mesh.element_size={args.element_size}", f"load.steps={args.steps}",
                     f"material.rve.seed={args.seed}", "output.checkpoint_every=0"]
        if args.quick:
            overrides.append(f"load.path=[{fraction}]")
        cfg = resolve_config(CONFIGS / f"fe2_prism_{case}.toml", overrides)
        comm.barrier()
        t0 = time.perf_counter()
        s = run(cfg, out / f"fe2_{case}", comm)
        fe2_wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        res = {"fe2_wall_s": fe2_wall, "fe2_steps": s.steps, "fe2_completed": s.completed,
               "fe2_rve_solves": s.rve_solves, "fe2_active_fraction": s.active_fraction,
               "fe2_meshes": [{"element_size_mm": args.element_size, "folder": f"fe2_{case}", "wall_s": fe2_wall}]}
        if case == "compression" and not args.quick:
            for k in range(1, args.compression_meshes):     # the same case on meshes h/2, h/4, ...
                h_k = args.element_size / 2 ** k
                cfg_k = resolve_config(CONFIGS / f"fe2_prism_{case}.toml",
                                       overrides + [f"mesh.element_size={h_k}"])
                comm.barrier()
                t0 = time.perf_counter()
                run(cfg_k, out / f"fe2_{case}_h{h_k:g}", comm)
                res["fe2_meshes"].append({"element_size_mm": h_k, "folder": f"fe2_{case}_h{h_k:g}",
                                          "wall_s": comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)})
        if not args.skip_discrete:
            dcfg = resolve_discrete(config=discrete_config(case, args.seed, fraction,
                                                           QUICK_MASS_SCALING if args.quick else 1.0,
                                                           scale=args.discrete_scale))
            comm.barrier()
            t0 = time.perf_counter()
            d = run_discrete(dcfg, out / f"discrete_{case}", comm)
            res["discrete_wall_s"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            res["discrete_size_mm"] = [float(d) for d in dcfg["specimen"]["generate"]["size"]]
            res["discrete_steps"] = d.steps
        results[case] = res
    if comm.rank != 0:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.2), squeeze=False)
    for ax, (case, res) in zip(axes[0], results.items()):
        sign = 1.0 if CASES[case]["u_max"] > 0 else -1.0
        curves = []
        for m in res["fe2_meshes"]:
            h = read_history(out / m["folder"] / "history.csv")
            eps = np.concatenate([[0], sign * h["top.uz_mm"] / SIZE[2]])
            sig = np.concatenate([[0], sign * h["top.Fz_N"] / AREA])
            curves.append((eps, sig))
            m["peak_MPa"] = float(sig.max())
            m["stress_at_end_MPa"] = float(sig[-1])
            label = "FE²" if len(res["fe2_meshes"]) == 1 else f"FE², h = {m['element_size_mm']:g} mm"
            ax.plot(1e3 * eps, sig, "o-", ms=3, label=f"{label} ({m['wall_s']:.0f} s)")
        eps, sig = curves[0]
        res["fe2_peak_MPa"] = float(sig.max())
        if len(curves) > 1:   # how much the FE² stress depends on the mesh, along the path
            (e1, s1), (e2, s2) = curves[0], curves[-1]
            res["fe2_mesh_spread"] = [{"strain": float(e), "coarse_MPa": float(np.interp(e, e1, s1)),
                                       "fine_MPa": float(s)} for e, s in zip(e2[1:], s2[1:])]
        if "discrete_wall_s" in res:
            g = read_discrete(out / f"discrete_{case}" / "history.csv")
            a, b, c = res["discrete_size_mm"]
            e_d = sign * g["top.uz_mm"] / c
            s_d = sign * g["top.Fz_N"] / (a * b)
            what = "discrete LDPM" if args.discrete_scale == 1.0 else f"discrete LDPM, {a:g}×{b:g}×{c:g} mm"
            ax.plot(1e3 * e_d, s_d, "-", label=f"{what} ({res['discrete_wall_s']:.0f} s)")
            res["discrete_peak_MPa"] = float(s_d.max())
            res["discrete_at_end_MPa"] = float(s_d[-1])
            res["wall_time_ratio_fe2_over_discrete"] = res["fe2_wall_s"] / res["discrete_wall_s"]
        ax.set_xlabel("strain |u|/height [‰]")
        ax.set_ylabel("nominal stress |F|/area [MPa]")
        ax.set_title(f"prism 50×50×100, {CASES[case]['title']} ({comm.size} ranks)")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    from hcg_fe2.io.atomic import atomic_path, atomic_write_text

    with atomic_path(out / "fe2_vs_discrete.png") as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    from hcg_fe2.io.results import versions

    atomic_write_text(out / "summary.json", json.dumps(
        {**results, "parameters": {"element_size_mm": args.element_size, "steps": args.steps, "seed": args.seed,
                                   "ranks": comm.size, "quick": args.quick, "load_fraction": fraction,
                                   "discrete_scale": args.discrete_scale},
         "versions": versions()}, indent=2))
    for case, res in results.items():
        line = f"{case}: FE² {res['fe2_wall_s']:.1f} s, peak {res['fe2_peak_MPa']:.2f} MPa"
        if len(res["fe2_meshes"]) > 1:
            line += (" (at the end, h = " + ", ".join(f"{m['element_size_mm']:g} mm: {m['stress_at_end_MPa']:.2f}"
                                                      for m in res["fe2_meshes"]) + " MPa)")
        if "discrete_wall_s" in res:
            line += (f"; discrete {res['discrete_wall_s']:.1f} s, peak {res['discrete_peak_MPa']:.2f} MPa; "
                     f"wall-time ratio FE²/discrete {res['wall_time_ratio_fe2_over_discrete']:.2f}")
        print(line)
    print(f"plot: {out / 'fe2_vs_discrete.png'}")


if __name__ == "__main__":
    install_abort_handler()   # an error on one rank ends the whole mpirun job
    main()
