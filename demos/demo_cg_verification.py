# SPDX-License-Identifier: MIT
# # Verification of a coarse-grained (CG) LDPM material on structures: FS vs CG discrete runs
#
# ``mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py demos/demo_cg_verification.py --mix C30 --n 2.5``
#
# Two structural tests, each run with the fine-scale model (FS: the mix as is, its FS facet preset)
# and the coarse-grained model (CG: d0 and da of the mix multiplied by n, the CG facet material),
# for ``--realizations`` seeds each:
#
# * ``cylinder`` (``demos/configs/cgverify_cylinder.toml``): 150 × 300 mm cylinder in unconfined
#   compression between two rigid plates in penalty contact, lubricated (μ = 0.1), top plate at
#   40 mm/s; nominal stress −F_top/(π 75²) against the strain −u_top/300.
# * ``beam`` (``demos/configs/cgverify_beam.toml``): notched beam 700 × 150 × 200 mm, span 600 mm,
#   notch D/3 (40 mm wide), three-point bending on three rigid plates (μ = 0.1), load plate at 20 mm/s.
#
# Both models use surface nodes spaced 2·d0 (the coarsest spacing ``[specimen.generate]`` allows;
# with the default 1.5·d0 the CG particles of C30 at n = 2.5 cannot all be placed in these
# specimens — the random placement jams). The CG material is ``--cg-material`` (a preset name or
# a TOML file with a ``[material]`` table); default: the calibrated preset ``<mix>-CG<n>``, or,
# while it does not exist, the FS preset of the mix (a warning is printed and recorded).
#
# Writes into ``--outdir`` (default results/demo_cg_verification_<mix>_n<n>): one run folder per
# run (``<test>_<model>_s<seed>``: history.csv, run.json, load_displacement.png), one PNG per test
# (``<test>.png``: FS and CG curves of all realizations) and ``summary.json`` (peak load per run,
# mean FS vs mean CG and the error, dissipated energy, kinetic/internal energy, wall time × cores,
# core-hours, the CG gain FS core-hours / CG core-hours, particle and facet counts); the table is
# also printed. ``--fs-steps N`` stops the FS runs after N steps and projects their cost from the
# measured step rate (the gain is then marked as projected).
# ``--include RUN_FOLDER`` adds a finished run of an earlier invocation (e.g. an FS run made on
# its own) to the comparison and the plot.
#
# ``--quick``: the CG cylinder, one seed, loaded to ε ≈ 5e-4 (elastic) — under a minute on one
# core; the test checks the elastic slope against E·A/H and the balance of the two plates.
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hcg_fe2.config import apply_overrides, load_toml
from hcg_fe2.discrete.run import read_history, resolve_config, run
from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import mix_from_config
from hcg_fe2.io.results import save_figure, versions
from hcg_fe2.ldpm.material import get_material, material_from_config
from hcg_fe2.log import setup_logging
from hcg_fe2.parallel import install_abort_handler

CONFIGS = Path(__file__).parent / "configs"
TESTS = ("cylinder", "beam")
#: Surface-node spacing of the generated specimens, × d0 of each model (FS and CG alike).
SURFACE_SPACING_FACTOR = 2.0
CYLINDER_AREA = math.pi * 75.0**2  # mm²
CYLINDER_HEIGHT = 300.0  # mm
RAMP_TIME = 0.002  # s, velocity ramp of the driven plate in both templates
#: Strain window of the cylinder's elastic slope (the dissipated energy stays below 1 % of the
#: internal work there in the CG C30 cylinder at n = 2.5).
ELASTIC_WINDOW = (2e-5, 1.5e-4)
QUICK = {"tests": ["cylinder"], "models": ["cg"], "realizations": 1,
         "set": ["solver.duration=0.0058", "output.every=50", "output.progress_every=0"]}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description="FS vs CG LDPM verification on a cylinder and a notched beam")
    p.add_argument("--mix", default="C30", help="fine-scale mix preset (C30, C35, C40)")
    p.add_argument("--n", type=float, default=2.5, help="coarse-graining factor n (> 1)")
    p.add_argument("--tests", default="cylinder,beam", help="comma-separated: cylinder, beam")
    p.add_argument("--models", default="fs,cg", help="comma-separated: fs, cg")
    p.add_argument("--realizations", type=int, default=2, help="seeds per model and test")
    p.add_argument("--seed", type=int, default=1, help="first seed (FS and CG use seed, seed + 1, …)")
    p.add_argument("--cg-material", default=None,
                   help="CG facet material: preset name or TOML file ([material] table); "
                        "default the calibrated preset <mix>-CG<n>, else the FS preset")
    p.add_argument("--fs-steps", type=int, default=None, help="stop each FS run after this many steps")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (all runs)")
    p.add_argument("--outdir", default=None, help="default results/demo_cg_verification_<mix>_n<n>")
    p.add_argument("--quick", action="store_true", help="CG cylinder, one seed, elastic part only")
    p.add_argument("--include", action="append", default=[], metavar="RUN_FOLDER",
                   help="a finished run folder <test>_<model>_s<seed> of an earlier invocation (same mix and n) "
                        "to add to the comparison and plot instead of running it again (repeatable)")
    args = p.parse_args(argv)
    if not args.n > 1.0:
        raise InputError(f"--n = {args.n} must be > 1 (the coarse-graining factor)")
    if args.realizations < 1:
        raise InputError(f"--realizations = {args.realizations} must be >= 1")
    return args


def cg_material(mix: str, n: float, option: str | None) -> tuple[dict | str, str, str | None]:
    """(material table for the run config, label, warning or None) of the CG model."""
    if option is None:
        name = f"{mix}-CG{n:g}"
        try:
            get_material(name)
            return {"preset": name}, name, None
        except InputError:
            warning = (f"WARNING: no calibrated CG material preset {name!r} exists yet; the CG runs use the "
                       f"fine-scale preset {mix!r} unchanged (pass --cg-material to choose another)")
            get_material(mix)  # the FS preset must exist
            return {"preset": mix}, f"{mix} (FS preset, fallback)", warning
    if option.endswith(".toml"):
        data = load_toml(option)     # InputError naming the file if it is missing or not TOML
        table = data.get("material", data)
        material_from_config(table)  # validates
        return table, option, None
    material_from_config(option)  # raises InputError on an unknown preset
    return {"preset": option}, option, None


def run_config(test: str, model: str, mix: str, n: float, seed: int, material, overrides) -> dict:
    """The validated config of one run: the template with mix, surface spacing, seed and material."""
    cfg = load_toml(CONFIGS / f"cgverify_{test}.toml")
    g = cfg["specimen"]["generate"]
    g["mix"] = mix if model == "fs" else {"preset": mix, "coarse_graining_factor": n}
    g["surface_spacing"] = SURFACE_SPACING_FACTOR * mix_from_config(g["mix"]).min_aggregate_diameter
    g["seed"] = int(seed)
    cfg["material"] = {"preset": mix} if model == "fs" else material
    return resolve_config(config=apply_overrides(cfg, overrides))


def curve(test: str, h: dict) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of the test's plot: cylinder ε, σ (MPa); beam load-point displacement (mm), load (kN)."""
    if test == "cylinder":
        return -h["top.uz_mm"] / CYLINDER_HEIGHT, -h["top.Fz_N"] / CYLINDER_AREA
    return -h["load.uz_mm"], h["driven_plates.load_N"] / 1e3


def run_summary(test: str, folder: Path, comm_size: int, wall: float) -> dict:
    """Numbers of one run from its history.csv and run.json."""
    info = json.loads((folder / "run.json").read_text())
    steps, total = int(info["steps"]), int(round(info["config"]["solver"]["duration"] / info["time_step_s"]))
    setup = float(info.get("setup_time_s", 0.0))
    loop = max(wall - setup, 1e-9)
    out = {"seed": info["specimen"]["seed"], "particles": info["specimen"]["particles"],
           "nodes": info["specimen"]["nodes"], "facets": info["specimen"]["facets"],
           "time_step_s": info["time_step_s"], "steps": steps, "steps_full_run": total,
           "finished": steps >= total, "setup_time_s": setup, "wall_time_s": wall, "ranks": comm_size,
           "core_hours": wall * comm_size / 3600.0, "steps_per_s": steps / loop,
           "projected_full_run_core_hours": (loop / max(steps, 1) * total + setup) * comm_size / 3600.0}
    h = read_history(folder / "history.csv")
    if len(h.get("time_s", [])) == 0:
        return out
    x, y = curve(test, h)
    k = int(np.argmax(y))
    ratio = h["kinetic_energy_Nmm"] / np.maximum(h["internal_work_Nmm"], 1e-30)
    after = h["time_s"] > 2 * RAMP_TIME
    balance = None
    if test == "cylinder":
        balance = float(h["bottom.Fz_N"][-1] / -h["top.Fz_N"][-1] - 1.0)
        peak = {"peak_stress_MPa": float(y[k]), "strain_at_peak": float(x[k]),
                "peak_load_kN": float(y[k]) * CYLINDER_AREA / 1e3}
    else:
        supports = h["support_left.Fz_N"] + h["support_right.Fz_N"]
        balance = float(supports[-1] / h["driven_plates.load_N"][-1] - 1.0)
        peak = {"peak_load_kN": float(y[k]), "displacement_at_peak_mm": float(x[k])}
    out.update(peak)
    out.update({
        "peak_is_last_row": bool(k == len(y) - 1),
        "final_x": float(x[-1]), "final_y": float(y[-1]),
        "support_balance_final": balance,
        "kinetic_to_internal_max_after_ramp": float(ratio[after].max(initial=0.0)),
        "kinetic_to_internal_at_peak": float(ratio[k]),
        "dissipated_energy_Nmm": float(h["dissipated_energy_Nmm"][-1]),
        "external_work_Nmm": float(h["external_work_Nmm"][-1]),
        "final_energy_error": float(h["energy_error"][-1]),
    })
    if test == "cylinder":
        # elastic slope: least squares of σ on ε over ELASTIC_WINDOW (before the facets dissipate)
        sel = (x >= ELASTIC_WINDOW[0]) & (x <= ELASTIC_WINDOW[1])
        if np.count_nonzero(sel) >= 3:
            out["elastic_slope_MPa"] = float(np.polyfit(x[sel], y[sel], 1)[0])
    return out


def compare(runs: dict) -> dict:
    """Mean FS vs mean CG of one test: peak, dissipated energy, core-hours and the gain."""
    res = {}
    for model in ("fs", "cg"):
        rs = [r for r in runs.get(model, [])]
        if not rs:
            continue
        done = [r for r in rs if r["finished"] and "peak_load_kN" in r]
        ch = [r["core_hours"] if r["finished"] else r["projected_full_run_core_hours"] for r in rs]
        res[model] = {"runs": len(rs), "finished": len(done),
                      "mean_peak_load_kN": float(np.mean([r["peak_load_kN"] for r in done])) if done else None,
                      "mean_dissipated_energy_Nmm": float(np.mean([r["dissipated_energy_Nmm"] for r in done]))
                      if done else None,
                      "mean_core_hours_per_run": float(np.mean(ch)), "core_hours_projected": not all(
                          r["finished"] for r in rs),
                      "mean_particles": float(np.mean([r["particles"] for r in rs]))}
    if "fs" in res and "cg" in res:
        fs, cg = res["fs"], res["cg"]
        if fs["mean_peak_load_kN"] and cg["mean_peak_load_kN"]:
            res["peak_error_cg_vs_fs"] = cg["mean_peak_load_kN"] / fs["mean_peak_load_kN"] - 1.0
            res["dissipated_error_cg_vs_fs"] = cg["mean_dissipated_energy_Nmm"] / fs["mean_dissipated_energy_Nmm"] - 1.0
        res["gain_fs_over_cg_core_hours"] = fs["mean_core_hours_per_run"] / cg["mean_core_hours_per_run"]
        res["gain_is_projected"] = fs["core_hours_projected"] or cg["core_hours_projected"]
    return res


def plot_test(out: Path, test: str, folders: dict, title: str) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    colours = {"fs": ("tab:blue", "tab:cyan", "navy"), "cg": ("tab:red", "tab:orange", "darkred")}
    count = {"fs": 0, "cg": 0}
    for (model, seed), folder in folders.items():
        style = dict(color=colours[model][count[model] % 3], ls="-" if model == "fs" else "--")
        count[model] += 1
        h = read_history(folder / "history.csv")
        if len(h.get("time_s", [])):
            x, y = curve(test, h)
            ax.plot(x * (1e3 if test == "cylinder" else 1.0), y, label=f"{model.upper()} seed {seed}",
                    **style)
    if test == "cylinder":
        ax.set_xlabel("nominal strain −u/H (‰)")
        ax.set_ylabel("nominal stress −F/A (MPa)")
    else:
        ax.set_xlabel("load-point displacement (mm)")
        ax.set_ylabel("load (kN)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, out / f"{test}.png")
    plt.close(fig)


def print_table(summary: dict) -> None:
    print(f"\nCG verification, mix {summary['mix']}, n = {summary['n']:g}, CG material: {summary['cg_material']}")
    print(f"{'run':<22}{'particles':>10}{'facets':>9}{'steps':>9}{'done':>6}{'peak':>10}{'W_diss Nmm':>12}"
          f"{'K/W max':>9}{'wall s':>9}{'core-h':>9}")
    for test, t in summary["tests"].items():
        for name, r in t["runs"].items():
            peak = r.get("peak_stress_MPa", r.get("peak_load_kN"))
            unit = "MPa" if "peak_stress_MPa" in r else "kN"
            peak_s = f"{peak:7.2f}{unit:>3}" if peak is not None else f"{'–':>10}"
            wd = r.get("dissipated_energy_Nmm")
            ke = r.get("kinetic_to_internal_max_after_ramp")
            print(f"{name:<22}{r['particles']:>10}{r['facets']:>9}{r['steps']:>9}{'yes' if r['finished'] else 'no':>6}"
                  f"{peak_s}{(f'{wd:12.1f}' if wd is not None else f'{chr(8211):>12}')}"
                  f"{(f'{ke:9.2e}' if ke is not None else f'{chr(8211):>9}')}{r['wall_time_s']:9.1f}"
                  f"{r['core_hours']:9.4f}")
        c = t["comparison"]
        for model in ("fs", "cg"):
            if model in c:
                m = c[model]
                pk = m["mean_peak_load_kN"]
                print(f"  {test} {model.upper()}: mean peak {pk if pk is None else round(pk, 2)} kN over "
                      f"{m['finished']}/{m['runs']} finished runs, mean core-hours per run "
                      f"{m['mean_core_hours_per_run']:.4f}{' (projected)' if m['core_hours_projected'] else ''}")
        if "peak_error_cg_vs_fs" in c:
            print(f"  {test}: peak error CG vs FS {100 * c['peak_error_cg_vs_fs']:+.1f} %, dissipated energy "
                  f"{100 * c['dissipated_error_cg_vs_fs']:+.1f} %")
        if "gain_fs_over_cg_core_hours" in c:
            print(f"  {test}: gain FS/CG core-hours {c['gain_fs_over_cg_core_hours']:.1f}"
                  f"{' (projected)' if c['gain_is_projected'] else ''}")


def main(argv=None) -> int:
    install_abort_handler()
    args = parse_args(argv)
    setup_logging()
    comm = MPI.COMM_WORLD
    tests = [t.strip() for t in args.tests.split(",") if t.strip()]
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    realizations, overrides = args.realizations, list(args.set)
    if args.quick:
        tests, models, realizations = QUICK["tests"], QUICK["models"], QUICK["realizations"]
        overrides = QUICK["set"] + overrides
    for t in tests:
        if t not in TESTS:
            raise InputError(f"--tests: {t!r} is unknown; allowed: {', '.join(TESTS)}")
    for m in models:
        if m not in ("fs", "cg"):
            raise InputError(f"--models: {m!r} is unknown; allowed: fs, cg")
    material, label, warning = cg_material(args.mix, args.n, args.cg_material)
    if warning and comm.rank == 0:
        print(warning, flush=True)
    out = Path(args.outdir or f"results/demo_cg_verification_{args.mix}_n{args.n:g}")
    included = {}
    for d in args.include:
        folder = Path(d)
        parts = folder.name.split("_")
        if len(parts) != 3 or parts[0] not in TESTS or parts[1] not in ("fs", "cg") or not parts[2].startswith("s") \
                or not (folder / "run.json").is_file() or not (folder / "history.csv").is_file():
            raise InputError(f"--include {d}: not a run folder <test>_<model>_s<seed> with run.json and history.csv")
        included[(parts[0], parts[1], int(parts[2][1:]))] = folder
    seeds = [args.seed + k for k in range(realizations)]
    configs = {(t, m, s): run_config(t, m, args.mix, args.n, s, material, overrides)
               for t in tests for m in models for s in seeds}  # all validated before any work
    summary = {"mix": args.mix, "n": args.n, "cg_material": label, "cg_material_warning": warning,
               "surface_spacing_factor": SURFACE_SPACING_FACTOR, "quick": bool(args.quick),
               "command": "demos/demo_cg_verification.py " + " ".join(sys.argv[1:] if argv is None else argv),
               "ranks": comm.size, "versions": versions(), "tests": {}}
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)   # also when every run is --include'd
    for test in tests:
        folders, per_model = {}, {}
        summary["tests"][test] = {"runs": {}}
        for model in models:
            for seed in seeds:
                name = f"{test}_{model}_s{seed}"
                folder = out / name
                t0 = time.perf_counter()
                run(configs[(test, model, seed)], folder, comm, max_steps=args.fs_steps if model == "fs" else None)
                wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
                folders[(model, seed)] = folder
                if comm.rank == 0:
                    s = run_summary(test, folder, comm.size, wall)
                    s["model"] = model
                    summary["tests"][test]["runs"][name] = s
                    per_model.setdefault(model, []).append(s)
        for (t, model, seed), folder in sorted(included.items()):
            if t != test or (model, seed) in folders:
                continue
            folders[(model, seed)] = folder
            if comm.rank == 0:
                info = json.loads((folder / "run.json").read_text())
                s = run_summary(test, folder, int(info["ranks"]), float(info["wall_time_s"]))
                s["model"], s["included_from"] = model, str(folder)
                summary["tests"][test]["runs"][folder.name] = s
                per_model.setdefault(model, []).append(s)
        if comm.rank == 0:
            summary["tests"][test]["comparison"] = compare(per_model)
            plot_test(out, test, folders, f"{test}: {args.mix} FS vs CG n = {args.n:g} ({label})")
    if comm.rank == 0:
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        print_table(summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
