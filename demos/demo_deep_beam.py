# SPDX-License-Identifier: MIT
# # A Kosa reinforced-concrete deep beam in four-point bending: FS-LDPM vs CG-LDPM
#
# ``mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py demos/demo_deep_beam.py --beam B10``
#
# runs ``demos/configs/deep_beam_<beam>_cg.toml`` (coarse-grained, n = 2.5 for B10) and, where
# the machine allows, ``deep_beam_<beam>_fs.toml`` (fine-scale; ``--fs-steps N`` stops it after N
# steps and projects the full run from the measured step rate). Both are discrete LDPM runs on the
# same kernels with the steel bars and stirrups embedded (perfect bond) and four rigid steel
# plates in frictional penalty contact (docs/reinforcement.md, docs/contact.md).
#
# Writes into ``--outdir`` (default results/demo_deep_beam): one run folder per model
# (history.csv, run.json, fields.xdmf, facets/*.vtu, steel/*.vtu, checkpoints),
# ``load_deflection.png`` (load of the loading plates vs mid-span deflection, FS and CG),
# ``cracks_<model>.png`` (facets with a crack opening above ``--crack-opening`` seen on the x–z
# side plane), and ``summary.json``: peak loads, steel yielding, kinetic/internal energy ratio,
# wall time × cores, core-hours and the computational gain FS core-hours / CG core-hours.
#
# ``--quick``: the CG model of the smallest beam (B2) over the first 4 ms of loading (a few
# minutes on one core) — the check is static equilibrium: the supports carry the plates' load.
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hcg_fe2.config import apply_overrides, load_toml
from hcg_fe2.discrete.run import read_history, resolve_config, run
from hcg_fe2.io.results import save_figure, versions
from hcg_fe2.io.vtk import read_vtu
from hcg_fe2.log import setup_logging
from hcg_fe2.parallel import install_abort_handler

CONFIGS = Path(__file__).parent / "configs"
QUICK = {"beam": "B2", "models": ["cg"], "set": ["solver.duration=0.003", "output.every=50",
                                                 "output.fields_every=3600", "output.checkpoint_every=0",
                                                 "output.progress_every=500"]}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--beam", default="B10", help="B2, B8, B10, B11, B12 or B13")
    p.add_argument("--models", default="cg", help="comma-separated: cg, fs")
    p.add_argument("--fs-steps", type=int, default=None, help="stop the FS run after this many steps")
    p.add_argument("--crack-opening", type=float, default=0.05, help="crack map threshold, mm")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (all models)")
    p.add_argument("--outdir", default="results/demo_deep_beam")
    p.add_argument("--quick", action="store_true", help="B2 CG over the first 4 ms only")
    return p.parse_args(argv)


def beam_config(beam: str, model: str, overrides) -> dict:
    path = CONFIGS / f"deep_beam_{beam}_{model}.toml"
    return resolve_config(config=apply_overrides(load_toml(path), overrides))


def crack_map(folder: Path, png: Path, threshold: float, title: str) -> dict:
    """Side view (x–z) of the facets whose crack opening exceeds ``threshold`` (last frame)."""
    import matplotlib.pyplot as plt

    frames = sorted((folder / "facets").glob("facets_*.vtu"))
    if not frames:
        return {"frames": 0}
    grid = read_vtu(frames[-1])
    w = np.asarray(grid["cell_data"]["crack_opening_mm"])
    centroids = grid["points"].reshape(-1, 3, 3).mean(axis=1)
    open_ = w > threshold
    fig, ax = plt.subplots(figsize=(10, 3.2))
    sc = ax.scatter(centroids[open_, 0], centroids[open_, 2], c=w[open_], s=4, cmap="inferno_r",
                    vmin=threshold, vmax=max(threshold * 10, float(w.max(initial=threshold))))
    fig.colorbar(sc, ax=ax, label="crack opening (mm)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"{title}: facets with w > {threshold} mm ({frames[-1].name})")
    save_figure(fig, png)
    plt.close(fig)
    return {"frames": len(frames), "cracked_facets": int(open_.sum()), "max_opening_mm": float(w.max(initial=0.0))}


def model_summary(folder: Path, comm_size: int, wall: float) -> dict:
    h = read_history(folder / "history.csv")
    info = json.loads((folder / "run.json").read_text())
    steps, total = int(info["steps"]), int(round(info["config"]["solver"]["duration"] / info["time_step_s"]))
    loop_wall = wall - info.get("setup_time_s", 0.0)
    timing = {"particles": info["specimen"]["particles"], "facets": info["specimen"]["facets"],
              "time_step_s": info["time_step_s"], "steps": steps, "steps_full_run": total,
              "finished": steps >= total, "wall_time_s": wall, "ranks": comm_size,
              "core_hours": wall * comm_size / 3600.0, "steps_per_s": steps / max(loop_wall, 1e-9),
              "projected_full_run_core_hours": (loop_wall / max(steps, 1) * total + info.get("setup_time_s", 0.0))
              * comm_size / 3600.0}
    if "driven_plates.load_N" not in h or len(h["driven_plates.load_N"]) == 0:
        return timing  # stopped before the first history row (--fs-steps below output.every)
    load = h["driven_plates.load_N"]
    supports = h["support_left.Fz_N"] + h["support_right.Fz_N"]  # plates on the concrete, +z
    k = int(np.argmax(load))
    ratio = h["kinetic_energy_Nmm"] / np.maximum(h["internal_work_Nmm"], 1e-30)
    return {
        **timing, "peak_load_kN": float(load[k]) / 1e3,
        "deflection_at_peak_mm": float(-h["midspan.uz_mm"][k]), "final_deflection_mm": float(-h["midspan.uz_mm"][-1]),
        "final_load_kN": float(load[-1]) / 1e3, "final_support_reaction_kN": float(supports[-1]) / 1e3,
        "kinetic_to_internal_max_after_5pct": float(ratio[len(ratio) // 20:].max(initial=0.0)),
        "final_energy_error": float(h["energy_error"][-1]),
        "steel_max_stress_MPa": float(h["steel.max_stress_MPa"].max()),
        "steel_yielded_length_mm": float(h["steel.yielded_length_mm"][-1]),
    }


def plot_curves(out: Path, runs: dict, beam: str) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for model, folder in runs.items():
        h = read_history(folder / "history.csv")
        if len(h.get("time_s", [])):
            ax.plot(-h["midspan.uz_mm"], h["driven_plates.load_N"] / 1e3, label=f"{model.upper()}-LDPM")
    ax.set_xlabel("mid-span deflection (mm)")
    ax.set_ylabel("load (kN)")
    ax.set_title(f"Deep beam {beam}, four-point bending")
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, out / "load_deflection.png")
    plt.close(fig)


def main(argv=None) -> int:
    install_abort_handler()
    args = parse_args(argv)
    setup_logging()
    comm = MPI.COMM_WORLD
    beam, models, overrides = args.beam, [m.strip() for m in args.models.split(",") if m.strip()], list(args.set)
    if args.quick:
        beam, models, overrides = QUICK["beam"], QUICK["models"], QUICK["set"] + overrides
    out = Path(args.outdir)
    configs = {m: beam_config(beam, m, overrides) for m in models}  # all validated before any work
    runs, summary = {}, {"beam": beam, "models": {}, "command": "demos/demo_deep_beam.py " + " ".join(sys.argv[1:] if argv is None else argv),
                         "ranks": comm.size, "versions": versions()}
    for model, cfg in configs.items():
        t0 = time.perf_counter()
        folder = out / model
        max_steps = args.fs_steps if model == "fs" else None
        run(cfg, folder, comm, max_steps=max_steps)
        wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        runs[model] = folder
        if comm.rank == 0:
            s = model_summary(folder, comm.size, wall)
            s["cracks"] = crack_map(folder, out / f"cracks_{model}.png", args.crack_opening,
                                    f"{beam} {model.upper()}")
            s["seed"] = cfg["specimen"]["generate"].get("seed")
            summary["models"][model] = s
    if comm.rank == 0:
        plot_curves(out, runs, beam)
        m = summary["models"]
        if "fs" in m and "cg" in m:
            fs_ch = m["fs"]["core_hours"] if m["fs"]["finished"] else m["fs"]["projected_full_run_core_hours"]
            cg_ch = m["cg"]["core_hours"] if m["cg"]["finished"] else m["cg"]["projected_full_run_core_hours"]
            summary["gain_fs_over_cg_core_hours"] = fs_ch / cg_ch
            summary["gain_is_projected"] = not (m["fs"]["finished"] and m["cg"]["finished"])
            if m["fs"]["finished"] and m["cg"]["finished"]:
                summary["peak_load_error_cg_vs_fs"] = m["cg"]["peak_load_kN"] / m["fs"]["peak_load_kN"] - 1.0
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        print(json.dumps(summary["models"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
