# SPDX-License-Identifier: MIT
"""``hcg-fe2 cg-calibrate CONFIG.toml --outdir DIR``: an HCG calibration as a user runs it.

Owns the TOML schema of calibrations (docs/configuration.md, "Coarse-graining calibration"; the
fine-scale RVE is an RVE table, ``hcg_fe2.rve.spec``), the run and its outputs, all written
atomically through the run lifecycle (``hcg_fe2.io.lifecycle``):

* ``targets.h5`` — the FS target responses (reused by a later run with ``[output] targets``);
* ``calibration.json`` — resolved config, identified parameters, objective at the start and
  the optimum, every evaluation (parameters, Φ, wall time), seeds, versions, wall time;
* ``evaluations.csv`` — the same evaluations as a table (the run history, rewritten after
  every evaluation);
* ``run.json`` — the lifecycle's record: command, status, seeds, wall time, versions;
* ``cg_material.toml`` — the identified CG facet material as a ``[material]`` table that a
  discrete config can include (``preset`` + the identified fields; in an RVE table of an RVE
  or FE² config the same fields go into ``material = {...}``);
* ``fit.png`` — FS targets vs CG responses at the start and at the optimum, per history.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from hcg_fe2.cg.calibration import (calibrate, CalibrationSetup, characteristic_length_bound, compute_targets,
                                    DEFAULT_PARAMETERS, History, Targets)
from hcg_fe2.config import add_run_command, ANY, Gone
from hcg_fe2.errors import InputError
from hcg_fe2.io.atomic import atomic_write_text
from hcg_fe2.io.lifecycle import (History as RunHistory, prepare_run_folder, Progress, resolve_config as _resolve,
                                  RunLifecycle, RunOutcome)
from hcg_fe2.io.results import save_figure, versions, write_json
from hcg_fe2.rve.spec import RVESpec

log = logging.getLogger(__name__)

SCHEMA = {
    "title": ANY,
    "coarse_graining_factor": ANY,
    # the RVE table (fine-scale mix, material, seeds; solver of FS and CG RVEs) + cg_seeds,
    # checked by RVESpec.from_table
    "rve": ANY,
    "history": [{"type": ANY, "max_strain": ANY, "increments": ANY, "weight": ANY, "stop_after_peak": ANY}],
    "parameters": {"names": ANY, "bounds": ANY, "initial": ANY},
    "optimizer": {"max_evaluations": ANY, "diff_step": ANY, "parameter_tolerance": ANY},
    "output": {"targets": ANY},
    "fine": Gone("[fine] is gone: put mix and material in [rve] (rve.mix, rve.material)"),
    "solver": Gone("[solver] is gone from cg-calibrate: give the RVE solver options as rve.solver (a table)"),
}
#: Default seeds of the FS (``rve.seeds``) and CG (``rve.cg_seeds``) realizations.
DEFAULT_FS_SEEDS, DEFAULT_CG_SEEDS = (1, 2), (11, 12, 13)


def build_setup(cfg: dict):
    """The :class:`~hcg_fe2.cg.calibration.CalibrationSetup` of a configuration (validated)."""
    for key in ("coarse_graining_factor", "rve", "history"):
        if key not in cfg:
            raise InputError(f"missing {key!r} in the calibration configuration")
    spec = RVESpec.from_table(cfg["rve"], "rve", keys=("seeds",), extra=("cg_seeds",))
    cg_seeds = cfg["rve"].get("cg_seeds", DEFAULT_CG_SEEDS)
    if not isinstance(cg_seeds, (list, tuple)) or not cg_seeds or \
            not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in cg_seeds):
        raise InputError(f"rve.cg_seeds = {cg_seeds!r} must be a non-empty list of integers >= 0")
    histories = []
    for i, h in enumerate(cfg["history"]):
        if "type" not in h:
            raise InputError(f"history[{i}] needs a type ({', '.join(('uniaxial_tension', 'unconfined_compression'))})")
        histories.append(History(**h))
    params = cfg.get("parameters", {})
    bounds = {k: tuple(v) for k, v in params.get("bounds", {}).items()}
    for k, v in bounds.items():
        if len(v) != 2:
            raise InputError(f"parameters.bounds.{k} must be [low, high]")
    return CalibrationSetup(fine_mix=spec.mix, fine_material=spec.material,
                            coarse_graining_factor=float(cfg["coarse_graining_factor"]),
                            box_length=spec.box_length, histories=histories,
                            fs_seeds=spec.seeds or DEFAULT_FS_SEEDS, cg_seeds=tuple(cg_seeds),
                            parameters=tuple(params.get("names", DEFAULT_PARAMETERS)), bounds=bounds,
                            initial=dict(params.get("initial", {})), solver_options=dict(spec.solver),
                            **_optimizer(cfg.get("optimizer", {})))


def _optimizer(o: dict) -> dict:
    out = {"max_evaluations": o.get("max_evaluations", 60)}
    if not (isinstance(out["max_evaluations"], int) and not isinstance(out["max_evaluations"], bool)):
        raise InputError(f"optimizer.max_evaluations = {out['max_evaluations']!r} must be an integer >= 1")
    for key in ("diff_step", "parameter_tolerance"):
        if key in o:
            try:
                out[key] = float(o[key])
            except (TypeError, ValueError):
                raise InputError(f"optimizer.{key} = {o[key]!r} must be a number") from None
    return out


def resolve_config(path=None, overrides=None, config: dict | None = None) -> dict:
    """Load, override and validate a calibration configuration (no heavy work)."""
    return _resolve(path, overrides, config, schema=SCHEMA, validate=_validate)


def _validate(cfg: dict) -> None:
    build_setup(cfg)


def run(cfg: dict, outdir):
    """Run a validated calibration; returns the :class:`~hcg_fe2.cg.calibration.CalibrationResult`.

    One lifecycle step is one objective evaluation: a row of ``evaluations.csv`` (rewritten
    after every evaluation) and a progress line. No checkpoints (the FS targets are the
    expensive part and are reused through ``[output] targets``).
    """
    setup = build_setup(cfg)
    lc = RunLifecycle("cg-calibrate", cfg, outdir,
                      history=RunHistory(["evaluation"] + list(setup.parameters) + ["objective", "wall_time_s"],
                                      "hcg_fe2 HCG calibration: one row per objective evaluation; parameters in mm, "
                                      "MPa; objective Φ dimensionless", filename="evaluations.csv"),
                      progress=Progress(setup.max_evaluations, 1, "evaluation"))
    outdir = lc.outdir
    target_file = cfg.get("output", {}).get("targets")
    targets = None
    if target_file and Path(target_file).is_file():
        targets = Targets.load(target_file)
        log.info("FS targets read from %s", target_file)
    if targets is None:
        targets = compute_targets(setup.fine_mix, setup.fine_material, setup.box_length, setup.fs_seeds,
                                  setup.histories, setup.solver_options)
    targets.save(outdir / "targets.h5")
    if target_file and not Path(target_file).is_file():
        targets.save(target_file)

    def evaluation_done(k, e):
        lc.step_done(k, [k] + e["x"] + [e["objective"], e["wall_time_s"]], text=lambda: (
            ", ".join(f"{p} = {v:.5g}" for p, v in zip(setup.parameters, e["x"])) + f" → Φ = {e['objective']:.4e}"))
        lc.write_history()

    result = calibrate(setup, targets, on_evaluation=evaluation_done)
    info = {"config": cfg, "parameters": result.parameters,
            "fine_parameters": {p: float(getattr(setup.fine_material, p)) for p in setup.parameters},
            "objective": result.objective, "initial_objective": result.initial_objective,
            "evaluations": result.iterations, "optimizer": {"status": result.optimizer_status,
                                                             "message": result.optimizer_message},
            "coarse_mix": setup.coarse_mix.to_dict(), "fs_seeds": list(setup.fs_seeds),
            "cg_seeds": list(setup.cg_seeds), "cg_material": result.material.to_dict(),
            "targets": [{"history": h.__dict__, "increments": t.n, "completed": t.completed, "reason": t.reason,
                         "peak_stress_MPa": float(np.max(np.abs(t.stress))) if t.n else None,
                         "characteristic_length_lower_bound_mm": characteristic_length_bound(t, setup.box_length)
                         if h.type == "uniaxial_tension" else None}
                        for h, t in zip(targets.histories, targets.responses)],
            "wall_time_s": lc.wall_time, "versions": versions()}
    write_json(outdir / "calibration.json", info)
    lc.write_history()
    ok = result.optimizer_status > 0
    lc.write_run_json({"parameters": result.parameters, "objective": result.objective,
                       "initial_objective": result.initial_objective, "evaluations": len(result.iterations),
                       "optimizer": info["optimizer"], "outputs": ["calibration.json", "evaluations.csv",
                                                                   "cg_material.toml", "targets.h5", "fit.png"]},
                      outcome=RunOutcome("completed" if ok else "stopped", "" if ok else result.optimizer_message,
                                         len(result.iterations)),
                      seeds={"fs": list(setup.fs_seeds), "cg": list(setup.cg_seeds)}, wall_time=info["wall_time_s"])
    _write_material_toml(outdir / "cg_material.toml", setup, result)
    _plot_fit(outdir / "fit.png", setup, targets, result.start_responses, result.cg_responses, cfg.get("title", "HCG calibration"))
    return result


def _write_material_toml(path, setup, result) -> None:
    lines = [f"# CG facet parameters identified by hcg-fe2 cg-calibrate (n = {setup.coarse_graining_factor:g}, "
             f"L = {setup.box_length:g} mm); use with the coarse-grained mix", "[material]"]
    for k, v in result.material.to_dict().items():
        lines.append(f"{k} = {float(v)!r}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def _plot_fit(path, setup, targets, start, final, title) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(targets.histories)
    fig, axes = plt.subplots(1, k, figsize=(5.2 * k, 4), squeeze=False)
    for ax, h, t, s, f in zip(axes[0], targets.histories, targets.responses, start or [None] * k, final):
        sign = 1.0 if h.type == "uniaxial_tension" else -1.0
        for resp, style, label in ((t, "k-", "FS target"), (s, "b:", "CG start"), (f, "r--", "CG calibrated")):
            if resp is None or resp.n == 0:
                continue
            e = np.concatenate([[0.0], sign * resp.strain[:, 0]])
            sg = np.concatenate([[0.0], sign * resp.stress[:, 0]])
            ax.plot(1e3 * e, sg, style, label=label)
        ax.set_xlabel("|ε̄11| [‰]")
        ax.set_ylabel("|σ̄11| [MPa]")
        ax.set_title(f"{h.type.replace('_', ' ')}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def cmd_calibrate(args) -> int:
    """Handler of ``hcg-fe2 cg-calibrate CONFIG.toml --outdir DIR [--set key=value ...]``."""
    outdir, cfg = prepare_run_folder(args, resolve_config, "cg-calibrate")
    r = run(cfg, outdir)
    print("identified: " + ", ".join(f"{k} = {v:.5g}" for k, v in r.parameters.items()) + "\n"
          f"objective: {r.initial_objective:.4e} → {r.objective:.4e} in {len(r.iterations)} evaluations\n"
          f"wall time: {r.wall_time:.1f} s\n"
          f"outputs: {outdir}/calibration.json, evaluations.csv, cg_material.toml, targets.h5, fit.png")
    return 0


def add_cli(subparsers) -> None:
    """Register ``cg-calibrate`` on the ``hcg-fe2`` subparsers."""
    add_run_command(subparsers, "cg-calibrate", "identify coarse-grained facet parameters from fine-scale "
                    "periodic RVE responses (HCG)", cmd_calibrate, example="coarse_graining_factor=1.5")
