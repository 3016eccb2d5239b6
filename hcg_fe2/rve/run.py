# SPDX-License-Identifier: MIT
"""``hcg-fe2 rve CONFIG.toml --outdir DIR``: a periodic-RVE loading path as a user runs it.

Owns the TOML schema of RVE runs (docs/configuration.md, "Periodic RVE runs"; ``[rve]`` is an
RVE table, ``hcg_fe2.rve.spec``), the run (geometry → solver → path, one increment per lifecycle
step of ``hcg_fe2.io.lifecycle``) and its outputs: ``history.csv`` (all six strain and stress
components per converged increment, iterations, status), ``run.json`` (resolved config,
versions, seed, RVE summary, elastic constants, wall time, Newton convergence rates, outcome)
and ``stress_strain.png``. Files are replaced atomically. The CLI hook is :func:`add_cli`
(subcommand ``rve``) with :func:`main_rve` as its handler.

Strains and stresses in ``history.csv`` are *tensor* components (ε_23, not √2 ε_23); the
library works in Mandel form (11, 22, 33, 23, 13, 12).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hcg_fe2.config import add_run_command, ANY, Gone
from hcg_fe2.errors import InputError, RunError
from hcg_fe2.geometry.periodic import generate_periodic_rve
from hcg_fe2.io.lifecycle import (History, prepare_run_folder, Progress, resolve_config as _resolve, RunLifecycle,
                                  RunOutcome)
from hcg_fe2.io.results import read_history_csv, save_figure
from hcg_fe2.rve import mixed
from hcg_fe2.rve.mixed import run_path
from hcg_fe2.rve.operators import RVEOperators
from hcg_fe2.rve.solver import PeriodicRVESolver
from hcg_fe2.rve.spec import RVESpec

log = logging.getLogger(__name__)

SCHEMA = {
    "title": ANY,
    "rve": ANY,          # the RVE table, checked by RVESpec.from_table
    "material": Gone("[material] is gone from RVE runs: give the facet material as rve.material "
                     "(a preset name or a table like [material])"),
    "solver": Gone("[solver] is gone from RVE runs: give the RVE solver options as rve.solver (a table)"),
    "path": {"type": ANY, "axis": ANY, "increments": ANY, "max_strain": ANY, "max_pressure": ANY,
             "confinement": ANY, "max_axial_strain": ANY, "increments_hydrostatic": ANY,
             "plane": ANY, "stop_after_peak": ANY, "max_cuts": ANY},
    "output": {"plot": ANY, "progress_every": ANY},
}

_PATH_KEYS = {
    "uniaxial_tension": ({"max_strain", "increments"}, {"axis"}),
    "unconfined_compression": ({"max_strain", "increments"}, {"axis"}),
    "pure_shear": ({"max_strain", "increments"}, {"plane"}),
    "hydrostatic": ({"increments"}, {"max_pressure", "max_strain"}),
    "triaxial": ({"confinement", "max_axial_strain", "increments_hydrostatic", "increments"}, {"axis"}),
}
_COMMON_PATH_KEYS = {"type", "stop_after_peak", "max_cuts"}

#: Column names of the strain and stress components in history.csv (tensor components).
STRAIN_COLUMNS = ("eps_11", "eps_22", "eps_33", "eps_23", "eps_13", "eps_12")
STRESS_COLUMNS = ("sig_11_MPa", "sig_22_MPa", "sig_33_MPa", "sig_23_MPa", "sig_13_MPa", "sig_12_MPa")
_TENSOR = np.array([1.0, 1.0, 1.0, 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0)])


@dataclass
class RVERunSummary:
    """What a finished ``hcg-fe2 rve`` run reports."""

    outdir: Path
    increments: int
    completed: bool
    reason: str
    peak_stress: float
    wall_time: float


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------

def resolve_config(path=None, overrides=None, config: dict | None = None) -> dict:
    """Load, override and validate an RVE run configuration (no heavy work)."""
    return _resolve(path, overrides, config, schema=SCHEMA, validate=_validate)


def _validate(cfg: dict) -> None:
    """Values of a schema-checked RVE run configuration (InputError naming the entry); fills defaults."""
    if "rve" not in cfg:
        raise InputError("missing [rve] in the RVE configuration")
    rve_spec(cfg)  # the RVE table's keys first (unknown keys before missing tables)
    if "path" not in cfg:
        raise InputError("missing [path] in the RVE configuration")
    build_path(cfg["path"])
    out = cfg.setdefault("output", {})
    pe = out.get("progress_every", 10)
    if isinstance(pe, bool) or not isinstance(pe, int) or pe < 0:
        raise InputError(f"output.progress_every = {pe!r} must be an integer >= 0")


def rve_spec(cfg: dict) -> RVESpec:
    """The RVE of the ``[rve]`` table (the RVE table style of every command)."""
    return RVESpec.from_table(cfg["rve"], "rve", keys=("seed",))


def build_path(p: dict):
    """The :class:`~hcg_fe2.rve.mixed.LoadPath` of a ``[path]`` table (validated)."""
    kind = p.get("type")
    if kind not in _PATH_KEYS:
        raise InputError(f"path.type = {kind!r} is unknown; allowed: {', '.join(_PATH_KEYS)}")
    required, optional = _PATH_KEYS[kind]
    missing = sorted(required - set(p))
    if missing:
        raise InputError(f"path.type = {kind!r} needs {', '.join('path.' + k for k in missing)}")
    extra = sorted(set(p) - required - optional - _COMMON_PATH_KEYS)
    if extra:
        raise InputError(f"path.type = {kind!r} does not use {', '.join('path.' + k for k in extra)}")
    for k in ("increments", "increments_hydrostatic", "max_cuts"):
        if k in p and (isinstance(p[k], bool) or not isinstance(p[k], int) or p[k] < (0 if k == "max_cuts" else 1)):
            raise InputError(f"path.{k} = {p[k]!r} must be an integer >= {0 if k == 'max_cuts' else 1}")
    sap = p.get("stop_after_peak")
    if sap is not None and not 0.0 < float(sap) < 1.0:
        raise InputError(f"path.stop_after_peak = {sap!r} must lie in (0, 1)")
    axis = p.get("axis", "x")
    if kind == "uniaxial_tension":
        return mixed.uniaxial_tension(float(p["max_strain"]), p["increments"], axis)
    if kind == "unconfined_compression":
        return mixed.unconfined_compression(float(p["max_strain"]), p["increments"], axis)
    if kind == "pure_shear":
        return mixed.pure_shear(float(p["max_strain"]), p["increments"], p.get("plane", "xy"))
    if kind == "hydrostatic":
        return mixed.hydrostatic(p["increments"], max_pressure=p.get("max_pressure"), max_strain=p.get("max_strain"))
    return mixed.triaxial(float(p["confinement"]), float(p["max_axial_strain"]), p["increments_hydrostatic"],
                          p["increments"], axis)


# ----------------------------------------------------------------------------------------------
# the run
# ----------------------------------------------------------------------------------------------

def elastic_constants(c) -> dict:
    """Isotropic fit of a Mandel tangent: K, G, E, ν and the relative anisotropy ‖C − C_iso‖/‖C‖."""
    c = np.asarray(c, dtype=np.float64)
    k = float(np.sum(c[:3, :3])) / 9.0
    g = (float(np.trace(c)) - 3.0 * k) / 10.0
    j = np.zeros((6, 6))
    j[:3, :3] = 1.0 / 3.0
    c_iso = 3.0 * k * j + 2.0 * g * (np.eye(6) - j)
    return {"bulk_modulus_MPa": k, "shear_modulus_MPa": g, "young_modulus_MPa": 9.0 * k * g / (3.0 * k + g),
            "poisson_ratio": (3.0 * k - 2.0 * g) / (2.0 * (3.0 * k + g)),
            "anisotropy": float(np.linalg.norm(c - c_iso) / np.linalg.norm(c))}


def run(cfg: dict, outdir) -> RVERunSummary:
    """Run a validated configuration; writes history.csv, run.json, stress_strain.png.

    The path is one call of :func:`~hcg_fe2.rve.mixed.run_path`; every converged increment
    goes to the lifecycle (history row, progress line). No checkpoints: an RVE path is short.
    """
    lc = RunLifecycle("rve", cfg, outdir, history=History(history_columns(), HISTORY_COMMENT))
    outdir = lc.outdir
    t_wall = lc.t_start
    spec = rve_spec(cfg)
    material, options, seed = spec.material, spec.solver_options(), int(spec.seed)
    path = build_path(cfg["path"])
    geometry = generate_periodic_rve(spec.mix, spec.box_length, seed)
    t_geo = time.perf_counter()
    ops = RVEOperators(geometry)
    solver = PeriodicRVESolver(ops, material, options)
    t_setup = time.perf_counter()
    el = elastic_constants(solver.elastic_tangent)
    log.info("RVE L = %g mm, seed %d: %d particles, %d facets; elastic E = %.0f MPa, ν = %.3f (setup %.1f s)",
             geometry.box_length, seed, geometry.n_particles, geometry.n_facets, el["young_modulus_MPa"],
             el["poisson_ratio"], t_setup - t_wall)
    lc.progress = Progress(path.increments, int(cfg.get("output", {}).get("progress_every", 10)), "increment")
    mon = path.monitor
    name = STRAIN_COLUMNS[mon][4:]

    def increment_done(rec):
        lc.step_done(rec.increment, history_row(rec), text=lambda: (
            f"{rec.phase}, λ = {rec.lam:.3f}: ε_{name} = {rec.strain[mon]:.4e}, "
            f"σ_{name} = {rec.stress[mon]:.4g} MPa, {rec.rve_iterations} iterations"
            + (" (approximate)" if rec.approximate else "")))

    p = cfg["path"]
    result = run_path(solver, path, max_cuts=int(p.get("max_cuts", 4)), stop_after_peak=p.get("stop_after_peak"),
                      callback=increment_done)
    wall = time.perf_counter() - t_wall
    if not result.records:
        raise RunError(f"no increment of the {path.name} path converged ({result.reason}); try more "
                       "path.increments, a larger path.max_cuts or other rve.solver options")
    if not result.completed:
        log.warning("path stopped: %s", result.reason)
    lc.write_history(None if result.completed else f"stopped: {result.reason}")
    peak = max((abs(float(r.stress[mon])) for r in result.records), default=0.0)
    info = {
        "seed": seed,
        "rve": {**geometry.summary(), "n_dofs": ops.n_dofs, "fixed_node": ops.fixed_node},
        "material": material.to_dict(), "solver_options": vars(options),
        "elastic": {**el, "tangent_mandel_MPa": solver.elastic_tangent.tolist(),
                    "affine_young_modulus_MPa": material.macroscopic_young_modulus,
                    "affine_poisson_ratio": material.macroscopic_poisson_ratio},
        "path": {"type": path.name, "monitor_component": STRAIN_COLUMNS[mon][4:], "increments_planned": path.increments,
                 "increments_converged": len(result.records), "completed": result.completed,
                 "stopped_after_peak": result.stopped_by_rule, "reason": result.reason,
                 "peak_stress_MPa": peak},
        "convergence": [{"increment": r.increment, "iterations": r.rve_iterations, "corrections": r.corrections,
                         "residuals": r.residuals, "rates": r.rates, "approximate": r.approximate}
                        for r in result.records],
        "geometry_time_s": t_geo - t_wall, "setup_time_s": t_setup - t_geo,
        "solver_stats": dict(solver.stats),
    }
    outcome = RunOutcome("completed" if result.completed else "stopped", "" if result.completed else result.reason,
                         len(result.records))
    lc.write_run_json(info, outcome=outcome, seeds={"rve": seed}, wall_time=wall)
    if cfg.get("output", {}).get("plot", True) and result.records:
        plot(outdir / "stress_strain.png", result, cfg.get("title", f"periodic RVE: {path.name}"))
    return RVERunSummary(outdir=outdir, increments=len(result.records), completed=result.completed,
                         reason=result.reason, peak_stress=peak, wall_time=wall)


def history_columns() -> list:
    """Column names of history.csv."""
    return (["increment", "phase", "lambda"] + list(STRAIN_COLUMNS) + list(STRESS_COLUMNS)
            + ["iterations", "factorizations", "substeps", "path_cuts", "approximate", "held_facets",
               "skew_ratio", "dissipated_energy_MPa", "wall_time_s", "status"])


HISTORY_COMMENT = ("hcg_fe2 periodic RVE history; strains and stresses are tensor components (eps_23 = "
                   "E_Mandel_23/sqrt(2)), MPa; dissipated energy per unit volume, MPa; status of each "
                   "converged increment ('approximate': accepted at a stagnating residual, see run.json)")


def history_row(r) -> list:
    """The history.csv row of a :class:`~hcg_fe2.rve.mixed.PathRecord` (tensor components)."""
    return ([r.increment, r.phase, f"{r.lam:.9g}"] + list(r.strain * _TENSOR) + list(r.stress * _TENSOR)
            + [r.rve_iterations, r.factorizations, r.substeps, r.path_cuts, int(r.approximate),
               r.held_facets, f"{r.skew_ratio:.3e}", f"{r.dissipated_energy:.9e}", f"{r.wall_time:.4f}",
               "approximate" if r.approximate else "converged"])


def read_history(path) -> dict:
    """Read history.csv into {column: array} (numeric columns as float)."""
    return read_history_csv(path)


def plot(path, result, title: str) -> None:
    """Stress–strain curve of the monitored component (compression positive for compressive paths)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mon = result.path.monitor
    strain = np.vstack([np.zeros(6), result.column("strain")])       # the path starts unloaded
    stress = np.vstack([np.zeros(6), result.column("stress")])
    e, s = strain[:, mon], stress[:, mon]
    sign = -1.0 if np.mean(s) < 0.0 else 1.0
    lat = [i for i in range(3) if i != mon]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    name = STRAIN_COLUMNS[mon][4:]
    ax.plot(sign * e, sign * s, "o-", ms=3, label=f"σ_{name} vs ε_{name}")
    for i in lat:
        ax.plot(sign * strain[:, i], sign * s, "--", lw=1, label=f"σ_{name} vs ε_{STRAIN_COLUMNS[i][4:]}")
    word = "compression positive" if sign < 0 else "tension positive"
    ax.set_xlabel(f"strain ({word})")
    ax.set_ylabel(f"σ_{name} [MPa] ({word})")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


# ----------------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------------

def main_rve(args) -> int:
    """Handler of ``hcg-fe2 rve CONFIG.toml --outdir DIR [--set key=value ...]``."""
    outdir, cfg = prepare_run_folder(args, resolve_config, "rve")
    s = run(cfg, outdir)
    print(f"increments: {s.increments}{'' if s.completed else ' (stopped: ' + s.reason + ')'}\n"
          f"peak |stress|: {s.peak_stress:.4g} MPa\nwall time: {s.wall_time:.1f} s\n"
          f"outputs: {s.outdir}/history.csv, run.json, stress_strain.png")
    return 0


def add_cli(subparsers) -> None:
    """Add the ``rve`` subcommand to an ``argparse`` subparsers object (handler: :func:`main_rve`)."""
    add_run_command(subparsers, "rve", "run a periodic-RVE loading path (mixed control) from a TOML file",
                    main_rve, example="path.increments=20")
