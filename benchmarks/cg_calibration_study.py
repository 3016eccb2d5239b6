# SPDX-License-Identifier: MIT
"""HCG calibration study: run a calibration, install it as a coarse-grained (CG) material preset, tabulate the presets.

Subcommands (docs/hcg_calibration.md, 'Coarse-grained material presets'):

``run``      one calibration end to end through the library (``hcg_fe2.cg.run``), with progress on
             stdout (size rules, FS targets, each evaluation) and the identified parameters next
             to the FS ones; writes the usual run folder (calibration.json, evaluations.csv,
             cg_material.toml, targets.h5, fit.png). Defaults = the reinforced-concrete setting
             of ``demos/configs/cg_calibration_C30_n2.5.toml`` with L = 5·n·da.
``install``  copy a finished run folder into ``hcg_fe2/data/cg_materials/NAME/`` (refuses a run
             whose optimizer stopped on the evaluation cap).
``report``   table of the installed presets: parameters vs the FS ones, critical size, and the
             trend of each parameter with n per base mix.
``unseen``   an installed CG preset on a loading history it was not fitted to (default: pure
             shear ε̄12, other stresses 0): FS and CG RVEs of the preset's size and seeds, the
             explicit solver of the calibration; prints the peaks, their error and the dissipated
             energies, writes ``unseen_<history>.png`` and ``.json`` into ``--outdir``.
``critical-size``  the critical RVE size l_cr of a mix from the FS uniaxial tension response of one
             small RVE (default L0 = 5·da), and whether a coarsening factor n is admissible
             (5·n·da ≤ L < l_cr) or the largest one that is.

Usage::

    .venv/bin/python benchmarks/cg_calibration_study.py run --mix C30 --n 2.5 --outdir results/cg_C30_n2.5
    .venv/bin/python benchmarks/cg_calibration_study.py install results/cg_C30_n2.5 --name C30-CG2.5
    .venv/bin/python benchmarks/cg_calibration_study.py report
    .venv/bin/python benchmarks/cg_calibration_study.py unseen --preset C30-CG2.5 --outdir results/unseen_C30-CG2.5
    .venv/bin/python benchmarks/cg_calibration_study.py critical-size --mix C30 --n 2.5 --increments 40 --max-strain 6e-4
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from hcg_fe2.cg.calibration import coarse_graining_limit, critical_size_estimate, History, rve_response
from hcg_fe2.cg.presets import install_preset, preset_rows
from hcg_fe2.cg.run import resolve_config, run
from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import mix_from_config
from hcg_fe2.ldpm.material import find_cg_preset, load_cg_preset, material_from_config
from hcg_fe2.parallel import install_abort_handler

#: Short labels of the facet parameters in the tables.
LABELS = {"tensile_strength": "σt", "shear_tensile_strength_ratio": "σs/σt", "tensile_characteristic_length": "ℓt"}


def study_config(a) -> dict:
    """The calibration configuration (``hcg-fe2 cg-calibrate`` schema) of the ``run`` options."""
    mix = mix_from_config(a.mix)
    box = a.box_length if a.box_length is not None else 5.0 * a.n * mix.max_aggregate_diameter
    hist = [{"type": "uniaxial_tension", "max_strain": a.tension_strain, "increments": a.increments,
             "stop_after_peak": 0.25}]
    if not a.tension_only:
        hist.append({"type": "unconfined_compression", "max_strain": a.compression_strain,
                     "increments": a.increments, "stop_after_peak": 0.7})
    cfg = {"title": f"HCG calibration, {a.mix}, n = {a.n:g}, L = {box:g} mm",
           "coarse_graining_factor": float(a.n),
           "rve": {"mix": a.mix, "material": {"preset": a.material or a.mix}, "box_length": float(box),
                   "seeds": list(a.fs_seeds), "cg_seeds": list(a.cg_seeds)},
           "history": hist, "parameters": {"names": list(a.parameters)},
           "optimizer": {"max_evaluations": a.max_evaluations}}
    if a.targets:
        cfg["output"] = {"targets": a.targets}
    return cfg


def cmd_run(a) -> int:
    cfg = resolve_config(config=study_config(a))
    fine_mix = mix_from_config(cfg["rve"]["mix"])
    material = material_from_config(cfg["rve"]["material"])
    n, box = cfg["coarse_graining_factor"], cfg["rve"]["box_length"]
    guide = coarse_graining_limit(fine_mix, material, n)
    print(f"{cfg['title']}: FS mix {fine_mix.name} (d0 = {fine_mix.min_aggregate_diameter:g}, da = "
          f"{fine_mix.max_aggregate_diameter:g} mm), CG d0 = {n * fine_mix.min_aggregate_diameter:g}, "
          f"da = {n * fine_mix.max_aggregate_diameter:g} mm")
    print(f"size rule 5·n·da = {5 * n * fine_mix.max_aggregate_diameter:g} mm ≤ L = {box:g} mm; {guide.source}: "
          f"n ≤ {guide.max_factor:.3g} (rough guide only; the FS tension target decides)", flush=True)
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
    logger = logging.getLogger("hcg_fe2.cg")
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    outdir = Path(a.outdir or f"results/cg_{fine_mix.name}_n{n:g}_L{box:g}")
    r = run(cfg, outdir)
    print(f"\n{'parameter':<32} {'FS':>10} {'CG':>10} {'CG/FS':>7}")
    for p, v in r.parameters.items():
        fs = float(getattr(material, p))
        print(f"{p:<32} {fs:>10.5g} {v:>10.5g} {v / fs:>7.3f}")
    status = "converged" if r.optimizer_status > 0 else "NOT converged (evaluation cap)"
    print(f"Φ {r.initial_objective:.4e} → {r.objective:.4e} in {len(r.iterations)} evaluations, {status}: "
          f"{r.optimizer_message}; {r.wall_time:.0f} s\nrun folder: {outdir}")
    if a.install:
        print(f"installed as {install_preset(outdir, a.install, overwrite=a.overwrite)}")
    return 0


def cmd_install(a) -> int:
    name = a.name or load_cg_preset(a.run_folder).coarse_mix["name"]
    out = install_preset(a.run_folder, name, a.dest, overwrite=a.overwrite)
    p = load_cg_preset(out)
    print(f"installed CG preset {name!r} ({p.base_mix}, n = {p.coarse_graining_factor:g}, L = {p.box_length:g} mm) "
          f"in {out}")
    return 0


def cmd_report(a) -> int:
    rows = preset_rows(a.dir)
    if not rows:
        print("no CG preset installed (hcg_fe2/data/cg_materials/ is empty)")
        return 0
    params = sorted({p for r in rows for p in r.parameters}, key=lambda p: list(LABELS).index(p) if p in LABELS else 99)
    head = (f"{'preset':<16} {'mix':<9} {'n':>4} {'L':>6} {'d0/da CG':>11} "
            + " ".join(f"{LABELS.get(p, p) + ' CG (FS)':>20}" for p in params)
            + f" {'Φ end/start':>12} {'evals':>5} {'l_cr':>7} {'n_max':>6}")
    print(head)
    for r in rows:
        cells = []
        for p in params:
            cells.append(f"{r.parameters[p]:.4g} ({r.fine_parameters[p]:.4g})" if p in r.parameters else "—")
        l_cr = f"{r.critical_size:7.0f}" if r.critical_size is not None else f"{'—':>7}"
        n_max = f"{r.max_factor:6.2f}" if r.max_factor is not None else f"{'—':>6}"
        ratio = r.objective / r.initial_objective if r.initial_objective else float("nan")
        print(f"{r.name:<16} {r.base_mix:<9} {r.coarse_graining_factor:>4g} {r.box_length:>6g} "
              f"{r.min_aggregate_diameter:>5g}/{r.max_aggregate_diameter:<5g} "
              + " ".join(f"{c:>20}" for c in cells)
              + f" {ratio:>12.3g} {r.evaluations:>5d} {l_cr} {n_max}" + ("" if r.converged else "  NOT CONVERGED"))
    print("\ntrend with n (CG/FS ratio per base mix):")
    for mix in sorted({r.base_mix for r in rows}):
        sub = [r for r in rows if r.base_mix == mix]
        for p in params:
            pts = ", ".join(f"n = {r.coarse_graining_factor:g}: {r.ratios[p]:.3f}" for r in sub if p in r.ratios)
            print(f"  {mix:<9} {LABELS.get(p, p):<6} {pts}")
    return 0


def cmd_critical_size(a) -> int:
    mix = mix_from_config(a.mix)
    material = material_from_config(a.material or a.mix)
    box = a.box_length if a.box_length is not None else 5.0 * mix.max_aggregate_diameter
    history = History("uniaxial_tension", a.max_strain, a.increments, stop_after_peak=0.3)
    r = rve_response(mix, material, box, a.seed, history, {"compute_tangent": False})
    print(f"{mix.name}, L0 = {box:g} mm, seed {a.seed}: {r.n} of {a.increments} increments"
          + ("" if r.completed else f" (stopped: {r.reason[:120]})"))
    est = critical_size_estimate(r, box)      # InputError if the path did not pass the peak
    lim = coarse_graining_limit(mix, material, a.n, response=r, box_length=box)
    print(f"peak σ̄11 {est.peak_stress:.3f} MPa; l_cr ≈ {est.length:.0f} mm from the steepest of {est.intervals} "
          f"softening intervals (σ̄11 = {est.stress:.2f} MPa); largest admissible n = l_cr/(5·da) = {lim.max_factor:.2f}")
    if a.n is not None:
        print(f"n = {a.n:g}: " + ("admissible" if lim.admissible else f"NOT admissible: {lim.message}"))
    return 0


def cmd_unseen(a) -> int:
    import numpy as np

    from hcg_fe2.io.results import save_figure

    preset = find_cg_preset(a.preset, a.dir)
    if preset is None:
        raise InputError(f"--preset {a.preset!r} is not an installed CG preset (see the 'report' subcommand)")
    fine_mix = mix_from_config(preset.base_mix)
    cg_mix = fine_mix.coarsened(preset.coarse_graining_factor)
    fs_mat = material_from_config(preset.base_mix)
    cg_mat = preset.material()
    history = History(a.history, a.max_strain, a.increments, stop_after_peak=a.stop_after_peak)
    solver = {"method": "explicit", "compute_tangent": False, "explicit_strain_per_period": a.rate}
    out = Path(a.outdir)
    out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for model, mix, mat, seeds in (("FS", fine_mix, fs_mat, preset.fs_seeds), ("CG", cg_mix, cg_mat, preset.cg_seeds)):
        runs[model] = []
        for seed in seeds:
            r = rve_response(mix, mat, preset.box_length, int(seed), history, solver)
            runs[model].append(r)
            k = history.path().monitor
            print(f"{model} seed {seed}: {r.n} of {history.increments} increments, peak |σ_{k + 1}| "
                  f"{np.max(np.abs(r.stress[:, k])):.4f} MPa (Mandel), {r.wall_time:.0f} s", flush=True)
    k = history.path().monitor
    scale = 1.0 / np.sqrt(2.0) if k >= 3 else 1.0          # Mandel shear → tensor component
    peaks = {m: float(np.mean([np.max(np.abs(r.stress[:, k])) for r in rs])) * scale for m, rs in runs.items()}
    diss = {m: float(np.mean([r.dissipated_energy[-1] for r in rs if r.n])) for m, rs in runs.items()}
    err = peaks["CG"] / peaks["FS"] - 1.0
    print(f"{preset.name}, {a.history}: mean peak FS {peaks['FS']:.4f}, CG {peaks['CG']:.4f} MPa ({err:+.1%}); "
          f"dissipated energy at the last increment FS {diss['FS']:.4g}, CG {diss['CG']:.4g} MPa")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for m, style in (("FS", "-"), ("CG", "--")):
        for i, r in enumerate(runs[m]):
            ax.plot(np.abs(r.strain[:, k]) * scale, np.abs(r.stress[:, k]) * scale, style,
                    color="k" if m == "FS" else "C1", label=m if i == 0 else None, lw=1)
    ax.set_xlabel(f"|ε̄| (component {k + 1}, tensor)")
    ax.set_ylabel("|σ̄| [MPa]")
    ax.set_title(f"{preset.name}: {a.history} (not fitted); peak CG/FS − 1 = {err:+.1%}", fontsize=9)
    ax.legend()
    save_figure(fig, out / f"unseen_{a.history}.png")
    summary = {"preset": preset.name, "history": history.__dict__, "solver": solver, "box_length_mm": preset.box_length,
               "fs_seeds": list(preset.fs_seeds), "cg_seeds": list(preset.cg_seeds), "peak_MPa": peaks,
               "peak_error": err, "dissipated_energy_MPa": diss,
               "wall_time_s": {m: float(sum(r.wall_time for r in rs)) for m, rs in runs.items()},
               "completed": {m: [bool(r.completed) for r in rs] for m, rs in runs.items()}}
    (out / f"unseen_{a.history}.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out}/unseen_{a.history}.png, .json")
    return 0


def main(argv=None) -> int:
    install_abort_handler()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run one calibration end to end (progress on stdout)")
    r.add_argument("--mix", default="C30", help="FS mix preset (default C30)")
    r.add_argument("--n", type=float, required=True, help="coarse-graining factor n")
    r.add_argument("--material", help="FS material preset (default: the mix name)")
    r.add_argument("--box-length", type=float, help="RVE size L, mm (default 5·n·da)")
    r.add_argument("--fs-seeds", type=int, nargs="+", default=[1, 2])
    r.add_argument("--cg-seeds", type=int, nargs="+", default=[11, 12, 13])
    r.add_argument("--increments", type=int, default=30, help="increments per history (default 30)")
    r.add_argument("--tension-strain", type=float, default=4.5e-4)
    r.add_argument("--compression-strain", type=float, default=4.5e-3)
    r.add_argument("--tension-only", action="store_true", help="calibrate on uniaxial tension alone")
    r.add_argument("--parameters", nargs="+", default=list(LABELS), help="facet parameters identified")
    r.add_argument("--max-evaluations", type=int, default=400)
    r.add_argument("--targets", help="FS targets HDF5 (read if it exists, else written)")
    r.add_argument("--outdir", help="run folder (default results/cg_MIX_nN_LL)")
    r.add_argument("--install", metavar="NAME", help="install the finished run as preset NAME")
    r.add_argument("--overwrite", action="store_true", help="replace an installed preset of that name")
    r.set_defaults(func=cmd_run)
    i = sub.add_parser("install", help="install a finished calibration run folder as a CG preset")
    i.add_argument("run_folder", type=Path)
    i.add_argument("--name", help="preset name (default: the CG mix name, e.g. C30-CG2.5)")
    i.add_argument("--dest", type=Path, help="preset root folder (default hcg_fe2/data/cg_materials)")
    i.add_argument("--overwrite", action="store_true")
    i.set_defaults(func=cmd_install)
    p = sub.add_parser("report", help="table of the installed CG presets and the trend with n")
    p.add_argument("--dir", type=Path, help="also read presets from this folder")
    p.set_defaults(func=cmd_report)
    u = sub.add_parser("unseen", help="an installed CG preset vs FS on a history it was not fitted to")
    u.add_argument("--preset", required=True, help="installed CG preset, e.g. C30-CG2.5")
    u.add_argument("--dir", type=Path, help="also read presets from this folder")
    u.add_argument("--history", default="pure_shear", choices=("pure_shear", "uniaxial_tension", "unconfined_compression"))
    u.add_argument("--max-strain", type=float, default=6e-4)
    u.add_argument("--increments", type=int, default=24)
    u.add_argument("--stop-after-peak", type=float, default=0.5)
    u.add_argument("--rate", type=float, default=1e-5, help="explicit_strain_per_period (as the calibration)")
    u.add_argument("--outdir", required=True)
    u.set_defaults(func=cmd_unseen)
    c = sub.add_parser("critical-size", help="l_cr of a mix from one small FS RVE in tension; admissible n")
    c.add_argument("--mix", default="C30")
    c.add_argument("--material", help="FS material preset (default: the mix name)")
    c.add_argument("--n", type=float, help="coarse-graining factor to check")
    c.add_argument("--box-length", type=float, help="L0, mm (default 5·da)")
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--increments", type=int, default=40)
    c.add_argument("--max-strain", type=float, default=6e-4)
    c.set_defaults(func=cmd_critical_size)
    a = ap.parse_args(argv)
    try:
        return a.func(a)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
