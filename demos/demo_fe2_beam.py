# SPDX-License-Identifier: MIT
# # FE² of a reinforced-concrete deep beam: Kosa B10 in four-point bending (run with mpirun -n 2)
#
# The beam of ``demos/demo_deep_beam.py`` (1900 × 240 × 475 mm, span 1300 mm, shear span 600 mm,
# loading points 100 mm apart, five tension bars, no shear-span stirrups) by FE²
# (``hcg-fe2 fe2``, config ``demos/configs/fe2_beam_cg.toml`` or ``fe2_beam_fs.toml``):
#
# * P1 tetrahedra on DOLFINx; the discrete model's plates become partial-surface bcs (strips of
#   the bottom and top faces at the plates' positions and sizes, docs/fe2.md "Partial surfaces");
# * the B10 bars and stirrups smeared into the macro cells (docs/fe2.md, "Reinforcement in FE²");
# * one periodic LDPM RVE (CG: 250 mm box of C30 coarsened by n = 2.5) per Gauss point,
#   activated adaptively, crack-band regularized (docs/fe2.md, "Objective softening");
# * an elastic reference: the same mesh, bcs and steel with the RVE's homogenized elastic tangent
#   at every point (``material.model = "ldpm_elastic"``), and Timoshenko beam theory with the
#   transformed (steel) section for the elastic slope.
#
# ``mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py demos/demo_fe2_beam.py
# [--discrete results/demo_deep_beam/cg]`` writes into ``--outdir`` (default results/demo_fe2_beam):
# ``fe2_<model>/`` (history.csv, run.json, fields.xdmf with the DG0 damage / crack opening /
# active / indicator fields, checkpoints), ``elastic_reference/``, ``load_deflection.png``
# (FE² curve, elastic line, the discrete run's curve if ``--discrete RUN_FOLDER`` names a
# discrete run folder, e.g. the ``cg`` folder of ``demos/demo_deep_beam.py --beam B10 --models
# cg``, the curves of other FE² runs named by ``--compare LABEL=RUN_FOLDER``; and the active
# fraction of RVEs per increment), ``damage_map.png`` (side view of the cells
# coloured by their RVE's mean facet damage at the last stored increment, read back from the
# XDMF file) and ``summary.json`` (peak load, deflection at peak, wall time, time per increment,
# active fractions, elastic slopes, damage-map counts).
#
# ``--quick``: a coarse mesh (element size QUICK_ELEMENT_SIZE) and QUICK_STEPS increments up to a
# plate displacement of QUICK_PLATE_MM, inside the elastic range (largest activation indicator
# ≈ 0.72 < 0.8: no RVE solve), under a minute on one core. ``--max-steps N`` stops the FE² run
# after N increments (a checkpoint is written; ``--restart`` continues it).
from __future__ import annotations

import argparse
import copy
import json
import math
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hcg_fe2.log import setup_logging
from hcg_fe2.parallel import install_abort_handler

CONFIGS = Path(__file__).parent / "configs"
#: --quick: macro element size (mm), increments and final plate displacement (mm).
QUICK_ELEMENT_SIZE = 95.0
QUICK_STEPS = 2
QUICK_PLATE_MM = 0.04
LOADS = ("load_left", "load_right")
SUPPORTS = ("support_left", "support_right")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="FE² of the Kosa deep beam B10 in four-point bending")
    p.add_argument("--model", default="cg", help="cg, fs (configs/fe2_beam_<model>.toml) or a TOML path")
    p.add_argument("--outdir", default="results/demo_fe2_beam")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--discrete", default=None, metavar="RUN_FOLDER",
                   help="discrete run folder (history.csv with midspan.uz_mm, driven_plates.load_N) to plot")
    p.add_argument("--compare", action="append", default=[], metavar="LABEL=RUN_FOLDER",
                   help="another FE² run of the beam (its folder, or the demo outdir holding fe2_<model>/) "
                        "to plot beside this one, e.g. another regularization; repeatable")
    p.add_argument("--max-steps", type=int, default=None, help="stop the FE² run after this many increments")
    p.add_argument("--restart", action="store_true", help="continue the FE² run from its checkpoint")
    p.add_argument("--skip-elastic", action="store_true", help="no elastic reference run")
    p.add_argument("--quick", action="store_true",
                   help=f"h = {QUICK_ELEMENT_SIZE:g} mm, {QUICK_STEPS} increments to {QUICK_PLATE_MM} mm (elastic range)")
    args = p.parse_args(argv)
    args.compare = [compare_run(c) for c in args.compare]
    return args


def compare_run(text: str) -> tuple[str, Path]:
    """``LABEL=RUN_FOLDER`` of ``--compare`` → (label, history.csv), checked before any work."""
    label, sep, folder = text.partition("=")
    if not sep or not label or not folder:
        raise SystemExit(f"--compare {text!r}: expected LABEL=RUN_FOLDER")
    for f in (Path(folder) / "history.csv", *sorted(Path(folder).glob("fe2_*/history.csv"))):
        if f.is_file():
            return label, f
    raise SystemExit(f"--compare {text!r}: no history.csv in {folder} nor in {folder}/fe2_*/")


def config_path(model: str) -> Path:
    return CONFIGS / f"fe2_beam_{model}.toml" if model in ("cg", "fs") else Path(model)


def curves(h: dict) -> dict:
    """Load (N), mid-span and plate deflections (mm, positive down).

    The load is the sum of the two support reactions: the two loading strips, 25 mm apart, share
    the nodes of the elements across the gap on coarse meshes, and the reaction of a shared node
    would count in both strips' sums (``strips_N``, for the record)."""
    return {"load_N": sum(h[f"{n}.Fz_N"] for n in SUPPORTS), "strips_N": -sum(h[f"{n}.Fz_N"] for n in LOADS),
            "midspan_mm": -h["midspan.uz_mm"], "plate_mm": -h["load_left.uz_mm"]}


def transformed_section(layout, e_concrete: float) -> tuple[float, float]:
    """(I, z of the centroid) of the uncracked section with the longitudinal steel transformed by
    n = E_s/E_c (bars counted as (n − 1) A_s: their concrete is in the gross section), mm⁴, mm."""
    b, d = layout.width, layout.depth
    n = layout.steel["youngs_modulus"] / e_concrete
    bars = [(math.pi * bar.diameter ** 2 / 4.0, float(bar.points[0, 2])) for bar in layout.bars
            if bar.name in ("tension", "compression")]
    area = b * d + sum((n - 1.0) * a for a, _ in bars)
    zc = (b * d * d / 2.0 + sum((n - 1.0) * a * z for a, z in bars)) / area
    inertia = b * d ** 3 / 12.0 + b * d * (d / 2.0 - zc) ** 2 + sum((n - 1.0) * a * (z - zc) ** 2 for a, z in bars)
    return inertia, zc


def timoshenko_stiffness(tangent, layout) -> dict:
    """Mid-span stiffness P/δ of four-point bending by Timoshenko beam theory: E = 1/S₁₁ and
    G = 1/(2 S₅₅) of the RVE's homogenized elastic tangent (Mandel, S = C⁻¹), κ = 5/6, transformed
    section; δ = (P/2) a (3L² − 4a²)/(24 E I) + (P/2) a/(κ G A)."""
    S = np.linalg.inv(np.asarray(tangent, float))
    e_mod, g_mod = 1.0 / S[0, 0], 1.0 / (2.0 * S[4, 4])
    inertia, zc = transformed_section(layout, e_mod)
    span, a = layout.span, layout.shear_span
    bend = 0.5 * a * (3.0 * span ** 2 - 4.0 * a ** 2) / (24.0 * e_mod * inertia)
    shear = 0.5 * a / (5.0 / 6.0 * g_mod * layout.width * layout.depth)
    return {"E_MPa": e_mod, "G_MPa": g_mod, "I_transformed_mm4": inertia, "centroid_z_mm": zc,
            "stiffness_N_per_mm": 1.0 / (bend + shear), "shear_share": shear / (bend + shear)}


def read_discrete(folder: Path):
    """(deflection mm, load N) of a discrete deep-beam run folder (or its ``cg`` subfolder)."""
    from hcg_fe2.discrete.run import read_history

    for f in (folder / "history.csv", folder / "cg" / "history.csv"):
        if f.is_file():
            h = read_history(f)
            return -h["midspan.uz_mm"], h["driven_plates.load_N"], f
    raise SystemExit(f"--discrete {folder}: no history.csv there nor in {folder / 'cg'}")


def plot(out: Path, fe2: dict, hist: dict, elastic: dict | None, discrete, title: str, label: str = "FE²",
         others=()) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hcg_fe2.io.atomic import atomic_path

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.3))
    ax.plot(np.r_[0, fe2["midspan_mm"]], np.r_[0, fe2["load_N"]] / 1e3, "o-", ms=3, label=label)
    for other_label, other in others:
        ax.plot(np.r_[0, other["midspan_mm"]], np.r_[0, other["load_N"]] / 1e3, "s-", ms=2.5, lw=1.0,
                label=other_label)
    if elastic is not None:
        ax.plot(np.r_[0, elastic["midspan_mm"]], np.r_[0, elastic["load_N"]] / 1e3, "--", color="0.5",
                label="FE², homogenized elastic")
    if discrete is not None:
        ax.plot(discrete[0], discrete[1] / 1e3, "-", label="discrete CG-LDPM")
    ax.set_xlabel("mid-span deflection (mm)")
    ax.set_ylabel("load (kN)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    bx.plot(hist["step"], hist["active_fraction"], "o-", ms=3)
    bx.set_xlabel("macro increment")
    bx.set_ylabel("active fraction of RVEs")
    bx.set_ylim(-0.02, max(0.1, 1.1 * float(np.max(hist["active_fraction"]))))
    bx.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(out / "load_deflection.png") as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def damage_map(fields: Path, png: Path, title: str, field: str = "rve_mean_facet_damage") -> dict:
    """Side view (x–z) of the cells' DG0 ``field`` at the last stored increment: the FE² crack map.

    Cells whose RVE never activated are grey dots; the others are coloured by the field (the
    weighted mean facet damage of the cell's RVE), drawn in increasing order so that the damaged
    cells lie on top of the undamaged ones behind them (the beam has several cells across its
    width). With ``regularization = "crack_band_post_peak"`` the cells that switched to the band
    are circled. Returns the frame's load factor, the number of active cells, of cells above 0.1
    and of switched cells (None without the band)."""
    import matplotlib.pyplot as plt

    from hcg_fe2.io.results import save_figure
    from hcg_fe2.io.xdmf import read_xdmf_frame, xdmf_times

    frame = read_xdmf_frame(fields, field)
    active = read_xdmf_frame(fields, "active").values[:, 0] > 0.5
    d = frame.values[:, 0]
    xc = frame.cell_centroids()
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.scatter(xc[~active, 0], xc[~active, 2], s=2, color="0.8", label="elastic (no RVE)")
    order = np.flatnonzero(active)[np.argsort(d[active])]
    sc = ax.scatter(xc[order, 0], xc[order, 2], c=d[order], s=14, cmap="inferno_r", vmin=0.0,
                    vmax=max(0.1, float(d.max(initial=0.0))))
    band = None
    if xdmf_times(fields, "crack_band"):
        band = read_xdmf_frame(fields, "crack_band").values[:, 0] > 0.5
        ax.scatter(xc[band, 0], xc[band, 2], s=40, facecolors="none", edgecolors="tab:blue", linewidths=0.8,
                   label=f"switched to the crack band ({int(band.sum())})")
    fig.colorbar(sc, ax=ax, label="RVE mean facet damage")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"{title}: plate displacement {frame.time:.3g} mm")
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, png)
    return {"fields": str(fields), "load_factor": frame.time, "active_cells": int(active.sum()),
            "cells_damage_above_0.1": int(np.sum(d > 0.1)), "max_damage": float(d.max(initial=0.0)),
            "band_cells": None if band is None else int(band.sum())}


def main(argv=None) -> int:
    args = parse_args(argv)
    comm = MPI.COMM_WORLD
    setup_logging("INFO", comm)
    from hcg_fe2.fe2.rve_material import homogenized_elastic
    from hcg_fe2.fe2.run import _rve_spec, read_history, resolve_config, run
    from hcg_fe2.geometry.reinforcement import deep_beam_layout
    from hcg_fe2.io.atomic import atomic_write_text
    from hcg_fe2.io.results import versions

    out = Path(args.outdir)
    overrides = list(args.set)
    if args.quick:
        overrides = [f"mesh.element_size={QUICK_ELEMENT_SIZE}", f"load.path=[{QUICK_PLATE_MM}]",
                     f"load.steps={QUICK_STEPS}", "output.checkpoint_every=0"] + overrides
    cfg = resolve_config(config_path(args.model), overrides)
    el_cfg = None
    if not args.skip_elastic:
        # the same beam with the RVEs' elastic tangent: no regularization, so no crack_band_* keys
        el_cfg = copy.deepcopy(cfg)
        el_cfg["material"] = {k: v for k, v in el_cfg["material"].items() if not k.startswith("crack_band_")}
        el_cfg["material"].update(model="ldpm_elastic", regularization="none")
        el_cfg["output"].update(fields_every=0, checkpoint_every=0)
        el_cfg = resolve_config(config=el_cfg)
    layout = deep_beam_layout(cfg["reinforcement"].get("preset", "B10"))
    name = f"fe2_{args.model}" if args.model in ("cg", "fs") else "fe2"
    comm.barrier()
    t0 = time.perf_counter()
    s = run(cfg, out / name, comm, restart=args.restart, max_steps=args.max_steps)
    wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    el_wall = None
    if el_cfg is not None:
        t0 = time.perf_counter()
        run(el_cfg, out / "elastic_reference", comm)
        el_wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    tangent = homogenized_elastic(_rve_spec(cfg["material"]))   # cached by the run's RVE library
    if comm.rank != 0:
        return 0
    hist = read_history(out / name / "history.csv")
    fe2 = curves(hist)
    elastic = curves(read_history(out / "elastic_reference" / "history.csv")) if el_cfg is not None else None
    discrete = read_discrete(Path(args.discrete)) if args.discrete else None
    theory = timoshenko_stiffness(tangent, layout)
    k = int(np.argmax(fe2["load_N"]))
    slope = float(fe2["load_N"][0] / fe2["midspan_mm"][0])
    steps_time = np.diff(np.r_[0.0, hist["wall_time_s"]])
    info = json.loads((out / name / "run.json").read_text())
    reg = cfg["material"].get("regularization", "none")
    summary = {
        "beam": layout.name, "model": args.model, "config": str(config_path(args.model)), "quick": args.quick,
        "ranks": comm.size, "cells": info["mesh"]["cells"], "element_size_mm": info["mesh"]["element_size_mm"],
        "regions": info["mesh"]["regions"], "completed": s.completed, "steps": s.steps,
        "regularization": reg,
        "final_plate_displacement_mm": float(fe2["plate_mm"][-1]),
        "peak_load_kN": float(fe2["load_N"][k] / 1e3), "deflection_at_peak_mm": float(fe2["midspan_mm"][k]),
        "peak_is_last_increment": bool(k == len(fe2["load_N"]) - 1),
        "wall_time_s": wall, "setup_time_s": info["setup_time_s"],
        "time_per_increment_s": [float(t) for t in steps_time],
        "active_fraction": [float(a) for a in hist["active_fraction"]],
        "max_indicator": [float(a) for a in hist.get("max_indicator", [])],
        "threshold": float(cfg["material"].get("threshold", 0.8)),
        "rve_solves": s.rve_solves, "evaluations": s.evaluations,
        "strips_over_supports": [float(a / b) for a, b in zip(fe2["strips_N"], fe2["load_N"])],
        "elastic_slope_kN_per_mm": slope / 1e3,
        "timoshenko": {**theory, "stiffness_kN_per_mm": theory["stiffness_N_per_mm"] / 1e3},
        "slope_over_timoshenko": slope / theory["stiffness_N_per_mm"],
        "versions": versions(),
    }
    if elastic is not None:
        n = min(len(elastic["load_N"]), len(fe2["load_N"]))
        summary["elastic_reference"] = {
            "wall_time_s": el_wall, "slope_kN_per_mm": float(elastic["load_N"][0] / elastic["midspan_mm"][0] / 1e3),
            "load_kN": [float(v / 1e3) for v in elastic["load_N"]],
            "fe2_over_elastic_load": [float(a / b) for a, b in zip(fe2["load_N"][:n], elastic["load_N"][:n])]}
    others = [(lab, curves(read_history(f))) for lab, f in args.compare]
    if others:
        summary["compared"] = [
            {"label": lab, "history": str(f), "peak_load_kN": float(c["load_N"].max() / 1e3),
             "deflection_at_peak_mm": float(c["midspan_mm"][int(np.argmax(c["load_N"]))]),
             "final_deflection_mm": float(c["midspan_mm"][-1])} for (lab, f), (_, c) in zip(args.compare, others)]
    if discrete is not None:
        j = int(np.argmax(discrete[1]))
        summary["discrete"] = {"history": str(discrete[2]), "peak_load_kN": float(discrete[1][j] / 1e3),
                               "deflection_at_peak_mm": float(discrete[0][j])}
    plot(out, fe2, hist, elastic, discrete, f"{layout.name} FE² ({args.model.upper()} RVE, {comm.size} ranks)",
         f"FE² ({reg})" if cfg["material"].get("model", "rve") == "rve" else "FE²", others)
    # a restart writes its fields to fields_restart<k>.xdmf (k = 1, 2, …): map the latest frame
    # (a restart that ended at once holds the mesh and no frame)
    from hcg_fe2.io.xdmf import xdmf_times

    restarts = sorted((out / name).glob("fields_restart*.xdmf"),
                      key=lambda f: int(f.stem[len("fields_restart"):]))
    written = [f for f in [out / name / "fields.xdmf", *restarts] if f.is_file() and xdmf_times(f, "active")]
    if written:
        fields = written[-1]
        summary["damage_map"] = damage_map(fields, out / "damage_map.png",
                                           f"{layout.name} FE² ({args.model.upper()} RVE)")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    print(f"{layout.name} FE² ({args.model}): {s.steps} increments{'' if s.completed else ' (NOT completed)'}, "
          f"plate {fe2['plate_mm'][-1]:.3f} mm, peak {summary['peak_load_kN']:.1f} kN at "
          f"{summary['deflection_at_peak_mm']:.3f} mm, active fraction {hist['active_fraction'][-1]:.3f}, "
          f"wall {wall:.1f} s ({np.mean(steps_time):.1f} s per increment)")
    print(f"elastic slope {slope / 1e3:.0f} kN/mm = {summary['slope_over_timoshenko']:.3f} × Timoshenko "
          f"({theory['stiffness_N_per_mm'] / 1e3:.0f} kN/mm, E = {theory['E_MPa']:.0f} MPa, transformed section)")
    print(f"plot: {out / 'load_deflection.png'}; summary: {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    install_abort_handler()   # an error on one rank ends the whole mpirun job
    raise SystemExit(main())
