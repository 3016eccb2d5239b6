# SPDX-License-Identifier: MIT
"""``hcg-fe2 fe2 CONFIG.toml --outdir DIR``: an FE² test as a user runs it (config → outputs).

Owns the TOML schema of FE² runs (docs/configuration.md, "FE² runs"; ``[material.rve]`` is an
RVE table, ``hcg_fe2.rve.spec``), the load step (:class:`FE2Run`, a stepper of the run lifecycle
``hcg_fe2.io.lifecycle``, which does the loop, progress on rank 0, checkpoints/restart), and the
output files of a run folder:

* ``history.csv`` — one row per converged increment: load factor, mean displacement (mm) and
  reaction force (N) of every loaded/supported surface or surface part (``[[bc]]`` with a
  ``region``: the facets of the surface whose midpoints lie in a box) and of every
  ``[[output.monitor]]`` surface or part (displacement only is meaningful there), Newton iterations, attempts, final
  residual (N), active fraction, Gauss-point evaluations, wall time, the increment's cost split
  (``COST_COLUMNS``: material updates, slowest and fastest rank, assembly, linear solves, the
  increment's wall time and the rest, s), with adaptive RVEs the
  largest activation indicator so far (``max_indicator``; > threshold: some RVE active) and the
  smallest acoustic ratio of the committed RVE tangents (``min_acoustic_ratio``; ≤ 0: loss of
  ellipticity, ``hcg_fe2.fe2.localization``); with a ``[reinforcement]`` table (smeared steel
  in P1 cells, ``hcg_fe2.fe2.reinforcement``; embedded in P2 cells,
  ``hcg_fe2.fe2.embedded_steel``) also ``steel.max_stress_MPa`` and ``steel.max_plastic_strain``;
* ``run.json`` — config, mesh, material and RVE statistics (summed over ranks), timers,
  versions;
* ``fields.xdmf`` — displacement (P1) and cell averages (DG0) of stress, strain and the
  material's indicators (damage, active, indicator, RVE dissipation...);
* ``load_displacement.png``; ``checkpoint/checkpoint.npz`` (one atomic file, partition
  independent: nodes by input index, Gauss points by global cell).

`add_cli` registers the ``fe2`` subcommand on the ``hcg-fe2`` parser.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hcg_fe2.config import add_run_command, ANY
from hcg_fe2.errors import InputError
from hcg_fe2.fe2.analytic_materials import DamageHardening, IsotropicElastic, LDPMHomogenizedElastic
from hcg_fe2.fe2.embedded_steel import embedded_factory
from hcg_fe2.fe2.mesh import build_macro_mesh, PLANE_TAGS, SURFACE_ALIASES, SurfaceRegion
from hcg_fe2.fe2.newton import ConvergenceError, IncrementalSolver, NewtonOptions, StepOptions, StepRecord
from hcg_fe2.fe2.problem import COMPONENTS, POINTS_PER_CELL, Dirichlet, MacroProblem, point_barycentric
from hcg_fe2.fe2.regularization import (PostPeakCrackBand, cell_sizes, check_band_split, check_band_switch,
                                        check_band_tolerance, check_band_width, check_regularization,
                                        length_scale_factors)
from hcg_fe2.fe2.reinforcement import check_table, owned_cell_vertices, reinforced_factory
from hcg_fe2.fe2.rve_material import homogenized_elastic_material, make_rve_material
from hcg_fe2.geometry.shapes import make_shape
from hcg_fe2.io.checkpoint import pickled, unpickled
from hcg_fe2.io.lifecycle import (check_max_steps, History, prepare_run_folder, Progress, resolve_config as _resolve,
                                  RunLifecycle)
from hcg_fe2.io.results import plot_history_columns, read_history_csv
from hcg_fe2.io.xdmf import XdmfFieldWriter, fields_path
from hcg_fe2.rve.spec import RVESpec

log = logging.getLogger(__name__)

__all__ = ["SCHEMA", "resolve_config", "run", "FE2Summary", "read_history", "add_cli", "cmd_fe2",
           "build_material_factory"]

MODELS = ("rve", "ldpm_elastic", "isotropic_elastic", "damage_hardening")
SCHEMA = {
    "title": ANY,
    "mesh": {"shape": ANY, "size": ANY, "element_size": ANY, "degree": ANY},
    "material": {"model": ANY, "adaptive": ANY, "threshold": ANY, "E": ANY, "nu": ANY, "k0": ANY, "p": ANY,
                 "tangent": ANY, "regularization": ANY, "crack_band_width": ANY, "crack_band_switch": ANY,
                 "crack_band_split": ANY, "crack_band_tolerance": ANY,
                 "rve": ANY},  # the RVE table, checked by RVESpec.from_table
    "bc": [{"surface": ANY, "region": ANY, "name": ANY, "ux": ANY, "uy": ANY, "uz": ANY}],
    "load": {"steps": ANY, "path": ANY, "max_cutbacks": ANY, "cutback_factor": ANY, "grow_factor": ANY,
             "easy_iterations": ANY},
    "newton": {"rtol": ANY, "atol": ANY, "stol": ANY, "max_iterations": ANY, "divergence_factor": ANY,
               "rate_floor": ANY, "material_backtracks": ANY, "line_search": ANY,
               "scheme": ANY, "corrections": ANY, "residual_limit": ANY},
    "reinforcement": ANY,  # the table of the discrete runs (docs/reinforcement.md), smeared: docs/fe2.md
    "output": {"fields_every": ANY, "checkpoint_every": ANY, "xdmf": ANY,
               "monitor": [{"surface": ANY, "region": ANY, "name": ANY}],
               "plot": {"x": ANY, "y": ANY, "x_scale": ANY, "y_scale": ANY, "x_label": ANY, "y_label": ANY}},
}
_STEP_KEYS = ("max_cutbacks", "cutback_factor", "grow_factor", "easy_iterations")
#: Per-increment cost columns of history.csv (s; :meth:`FE2Run._cost_split`).
COST_COLUMNS = ("step_material_max_s", "step_material_min_s", "step_assemble_s", "step_solve_s", "step_wall_s",
                "step_other_s")


@dataclass
class FE2Summary:
    """What a finished (or stopped) FE² run reports."""

    outdir: Path
    steps: int
    load_factor: float
    wall_time: float
    cutbacks: int
    active_fraction: float
    evaluations: int
    rve_solves: int
    history_rows: int
    completed: bool


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------

def _rve_spec(mcfg: dict) -> RVESpec:
    """The RVE of the ``[material.rve]`` table (the RVE table style of every command)."""
    spec = RVESpec.from_table(mcfg.get("rve", {}), "material.rve", keys=("seed", "realizations"))
    if spec.solver.get("method") == "explicit":
        raise InputError("material.rve.solver.method = 'explicit' gives stresses only, and the FE² macro Newton "
                         "needs the RVE tangent: use 'auto', 'newton' or 'initial_stiffness'")
    return spec


def _region_of(item: dict, where: str, default_name: str) -> SurfaceRegion | None:
    """The :class:`SurfaceRegion` of a ``[[bc]]`` / ``[[output.monitor]]`` entry (None without ``region``)."""
    if "region" not in item:
        if "name" in item:
            raise InputError(f"{where}.name needs a {where}.region (a whole surface is called by its own name)")
        return None
    name = item.get("name", default_name)
    if not isinstance(name, str) or not name or any(c in name for c in ".,= "):
        raise InputError(f"{where}.name = {name!r} must be a non-empty name without '.', ',', '=' or spaces")
    if name in PLANE_TAGS or name in SURFACE_ALIASES or name.startswith("surface"):
        raise InputError(f"{where}.name = {name!r} is a surface name; choose another name for the part")
    return SurfaceRegion.from_table(name, str(item["surface"]), item["region"], f"{where}.region")


def _parse_regions(cfg: dict) -> list:
    """Every :class:`SurfaceRegion` of the [[bc]] and [[output.monitor]] entries (one per name)."""
    out: dict = {}
    entries = [(f"bc.{i}", item, f"bc{i}") for i, item in enumerate(cfg["bc"])]
    entries += [(f"output.monitor.{i}", item, f"monitor{i}")
                for i, item in enumerate(cfg.get("output", {}).get("monitor", []))]
    for where, item, default in entries:
        if "surface" not in item:
            raise InputError(f"{where} needs a 'surface' (e.g. bottom, top, xmin, ...)")
        r = _region_of(item, where, default)
        if r is None:
            continue
        old = out.get(r.name)
        if old is not None and (old.surface, old.bounds) != (r.surface, r.bounds):
            raise InputError(f"{where}.name = {r.name!r} is used by {old.where} for another surface part")
        out.setdefault(r.name, r)
    return list(out.values())


def _monitors(cfg: dict) -> list:
    """Names of the ``[[output.monitor]]`` parts (mean displacement reported in history.csv)."""
    out = []
    for i, item in enumerate(cfg.get("output", {}).get("monitor", [])):
        r = _region_of(item, f"output.monitor.{i}", f"monitor{i}")
        out.append(str(item["surface"]) if r is None else r.name)
    return out


def _parse_bc(cfg: dict) -> list:
    out = []
    for i, item in enumerate(cfg["bc"]):
        if "surface" not in item:
            raise InputError(f"bc[{i}] needs a 'surface' (e.g. bottom, top, xmin, ...)")
        region = _region_of(item, f"bc.{i}", f"bc{i}")
        surface = str(item["surface"]) if region is None else region.name
        comps = [k for k in COMPONENTS if k in item]
        if not comps:
            raise InputError(f"bc[{i}] prescribes no component; use some of ux, uy, uz")
        for k in comps:
            v = item[k]
            if isinstance(v, dict):
                unknown = set(v) - {"value", "load"}
                if unknown:
                    raise InputError(f"bc[{i}].{k}: unknown key(s) {sorted(unknown)}; allowed: value, load")
                value, load = float(v.get("value", 0.0)), float(v.get("load", 0.0))
            else:
                try:
                    value, load = float(v), 0.0
                except (TypeError, ValueError):
                    raise InputError(f"bc[{i}].{k} = {v!r} must be a number (mm) or {{value = .., load = ..}}") from None
            out.append(Dirichlet(surface, COMPONENTS[k], value, load))
    if not any(d.load != 0.0 for d in out):
        raise InputError("no bc has a 'load' (displacement per unit load factor): nothing drives the test")
    return out


def _load_path(cfg: dict) -> list:
    load = cfg.get("load", {})
    if "path" in load:
        path = [float(x) for x in load["path"]]
        if not path or path[0] == 0.0 and len(path) == 1:
            raise InputError("load.path must list load factors after 0, e.g. [0.5, 1.0]")
        if path[0] == 0.0:
            path = path[1:]
    else:
        path = [1.0]
    steps = load.get("steps", 10)
    if not (isinstance(steps, int) and steps >= 1):
        raise InputError(f"load.steps = {steps!r} must be an integer >= 1 (increments per path segment)")
    return path, int(steps)


def resolve_config(path=None, overrides=None, config: dict | None = None) -> dict:
    """Load, override and validate an FE² configuration (no heavy work). Returns the dict."""
    return _resolve(path, overrides, config, schema=SCHEMA, validate=_validate)


def _validate(cfg: dict) -> None:
    """Values of a schema-checked FE² configuration (InputError naming the entry); fills defaults."""
    for key in ("mesh", "material", "bc"):
        if key not in cfg:
            raise InputError(f"missing [{key}] in the FE² configuration")
    m = cfg["mesh"]
    make_shape(m.get("shape", "prism"), m.get("size"))
    if "element_size" not in m:
        raise InputError("missing mesh.element_size (mm)")
    if not float(m["element_size"]) > 0:
        raise InputError(f"mesh.element_size = {m['element_size']!r} must be > 0 mm")
    mesh_degree(cfg)
    mat = cfg["material"]
    model = mat.get("model", "rve")
    if model not in MODELS:
        raise InputError(f"material.model = {model!r} is unknown; allowed: {', '.join(MODELS)}")
    if model in ("isotropic_elastic", "damage_hardening"):
        for k in ("E", "nu") + (("k0", "p") if model == "damage_hardening" else ()):
            if k not in mat:
                raise InputError(f"material.{k} is required for material.model = {model!r}")
    if model == "rve" or (model == "ldpm_elastic" and "tangent" not in mat):
        _rve_spec(mat)
    if model == "ldpm_elastic" and "tangent" in mat and np.asarray(mat["tangent"], float).shape != (6, 6):
        raise InputError("material.tangent must be a 6 × 6 array (Mandel, MPa)")
    reg = check_regularization(mat.get("regularization", "none"))
    if reg != "none" and model != "rve":
        raise InputError(f"material.regularization = {reg!r} needs material.model = 'rve' (got {model!r})")
    check_band_width(mat.get("crack_band_width", "volume"), reg)
    check_band_switch(mat.get("crack_band_switch"), reg)
    check_band_split(mat.get("crack_band_split"), reg)
    check_band_tolerance(mat.get("crack_band_tolerance"), reg)
    thr = mat.get("threshold", 0.8)
    if not isinstance(thr, (int, float)) or not thr > 0:
        raise InputError(f"material.threshold = {thr!r} must be a number > 0 (≤ 1 to activate before the elastic limit)")
    if "reinforcement" in cfg:
        check_table(cfg["reinforcement"], make_shape(m.get("shape", "prism"), m.get("size")).bounds())
    bounds = make_shape(m.get("shape", "prism"), m.get("size")).bounds()
    for r in _parse_regions(cfg):
        r.check_overlaps(bounds)
    _monitors(cfg)
    _parse_bc(cfg)
    _load_path(cfg)
    NewtonOptions.from_dict(cfg.get("newton", {}))
    StepOptions.from_dict({k: v for k, v in cfg.get("load", {}).items() if k in _STEP_KEYS})
    out = cfg.setdefault("output", {})
    for key in ("fields_every", "checkpoint_every"):
        if key in out and not (isinstance(out[key], int) and out[key] >= 0):
            raise InputError(f"output.{key} = {out[key]!r} must be an integer number of steps >= 0")


def mesh_degree(cfg: dict) -> int:
    """``[mesh] degree``: 1 (P1 displacements, one Gauss point per cell, the default) or 2 (P2,
    four points per cell; docs/fe2.md, "Macro problem"). InputError otherwise."""
    d = cfg["mesh"].get("degree", 1)
    if isinstance(d, bool) or d not in POINTS_PER_CELL:
        raise InputError(f"mesh.degree = {d!r} must be one of {', '.join(map(str, sorted(POINTS_PER_CELL)))} "
                         f"(P1 or P2 macro displacements)")
    return int(d)


def build_material_factory(cfg: dict, macro_mesh=None):
    """``(n_points, global_index) -> GaussPointMaterial`` for the [material] table, wrapped in a
    :class:`~hcg_fe2.fe2.reinforcement.ReinforcedMaterial` when there is a [reinforcement] table
    (then ``macro_mesh``, whose owned cells hold the points, is required; also for
    ``material.regularization = "crack_band"`` / ``"crack_band_post_peak"``, whose factors L/h
    come from the owned cells, docs/fe2.md "Objective softening")."""
    if "reinforcement" in cfg:
        if macro_mesh is None:
            raise ValueError("build_material_factory: a [reinforcement] table needs the macro mesh")
        concrete = build_material_factory({k: v for k, v in cfg.items() if k != "reinforcement"}, macro_mesh)
        bounds = make_shape(cfg["mesh"].get("shape", "prism"), cfg["mesh"].get("size")).bounds()
        if mesh_degree(cfg) == 1:     # steel smeared at the cell's point (= integrated along the bar)
            return reinforced_factory(cfg["reinforcement"], concrete, macro_mesh, bounds)
        return embedded_factory(cfg["reinforcement"], concrete, macro_mesh, mesh_degree(cfg), bounds)
    mat = cfg["material"]
    model = mat.get("model", "rve")
    if model == "isotropic_elastic":
        return lambda n, gi: IsotropicElastic(float(mat["E"]), float(mat["nu"]), n, gi)
    if model == "damage_hardening":
        return lambda n, gi: DamageHardening(float(mat["E"]), float(mat["nu"]), float(mat["k0"]), float(mat["p"]), n, gi)
    if model == "ldpm_elastic":
        if "tangent" in mat:
            C = np.asarray(mat["tangent"], float)
            return lambda n, gi: LDPMHomogenizedElastic(C, n, gi)
        spec = _rve_spec(mat)
        return lambda n, gi: homogenized_elastic_material(spec, n, gi)

    spec = _rve_spec(mat)
    thr = float(mat.get("threshold", 0.8)) if mat.get("adaptive", True) else None
    reg = check_regularization(mat.get("regularization", "none"))
    if reg == "none":
        return lambda n, gi: make_rve_material(spec, n, gi, thr)
    if macro_mesh is None:
        raise ValueError(f"build_material_factory: material.regularization = {reg!r} needs the macro mesh")
    degree = mesh_degree(cfg)
    vertices = owned_cell_vertices(macro_mesh, POINTS_PER_CELL[degree])
    switch = check_band_switch(mat.get("crack_band_switch"), reg)
    split = check_band_split(mat.get("crack_band_split"), reg)
    tol = check_band_tolerance(mat.get("crack_band_tolerance"), reg)
    width = check_band_width(mat.get("crack_band_width", "volume"), reg)
    if width in ("projected", "oliver"):
        lam = point_barycentric(degree, vertices.shape[0] // POINTS_PER_CELL[degree])
        return lambda n, gi: PostPeakCrackBand(make_rve_material(spec, n, gi, thr), cell_vertices=vertices,
                                               box_length=spec.box_length, switch=switch, split=split, tolerance=tol,
                                               band_width=width, point_barycentric=lam, degree=degree)
    factors = length_scale_factors(reg, spec.box_length, cell_sizes(vertices))
    if reg == "crack_band_post_peak":
        return lambda n, gi: PostPeakCrackBand(make_rve_material(spec, n, gi, thr), factors, switch=switch,
                                               split=split, tolerance=tol)
    return lambda n, gi: make_rve_material(spec, n, gi, thr, factors)


# ----------------------------------------------------------------------------------------------
# the run
# ----------------------------------------------------------------------------------------------

class FE2Run:
    """Set up an FE² run from a validated config (collective).

    The stepper of :class:`~hcg_fe2.io.lifecycle.RunLifecycle`: ``advance()`` is one nominal load
    increment (with its cut-backs); every converged increment is one history row and one
    lifecycle step.
    """

    checkpoint_arrays_required = ("u", "points")
    checkpoint_keys_required = ("load_factor", "increment", "segment", "elapsed_s", "attempts", "cutbacks", "cells")

    def __init__(self, cfg: dict, comm, outdir: Path):
        self.cfg, self.comm, self.outdir = cfg, comm, Path(outdir)
        t0 = time.perf_counter()
        m = cfg["mesh"]
        self.shape = make_shape(m.get("shape", "prism"), m.get("size"))
        self.macro_mesh = build_macro_mesh(self.shape, float(m["element_size"]), comm)
        for region in _parse_regions(cfg):
            self.macro_mesh.add_region(region)   # collective; InputError naming bc.<i>.region if empty
        self.bcs = _parse_bc(cfg)
        reported = list(dict.fromkeys([d.surface for d in self.bcs] + _monitors(cfg)))
        self.degree = mesh_degree(cfg)
        self.problem = MacroProblem(self.macro_mesh, build_material_factory(cfg, self.macro_mesh), self.bcs,
                                    reaction_surfaces=reported, degree=self.degree)
        self.n_points = self.macro_mesh.n_cells * self.problem.points_per_cell
        self.setup_time = time.perf_counter() - t0
        self.path, self.steps_per_segment = _load_path(cfg)
        self.solver = IncrementalSolver(
            self.problem, NewtonOptions.from_dict(cfg.get("newton", {})),
            StepOptions.from_dict({k: v for k, v in cfg.get("load", {}).items() if k in _STEP_KEYS}),
            on_step=self._on_step)
        out = cfg.get("output", {})
        self.fields_every = int(out.get("fields_every", 1))
        self.checkpoint_every = int(out.get("checkpoint_every", 0))
        self.columns = ["step", "load_factor"]
        for name in self.problem.reaction_surfaces:
            self.columns += [f"{name}.{k}_mm" for k in ("ux", "uy", "uz")]
            self.columns += [f"{name}.{k}_N" for k in ("Fx", "Fy", "Fz")]
        self.columns += ["newton_iterations", "attempts", "residual_N", "active_fraction", "evaluations",
                         "wall_time_s"] + list(COST_COLUMNS)
        self._timers_prev = dict(self.problem.timers)
        self._wall_prev = 0.0
        self._indicator = getattr(self.problem.material, "max_indicator", None)
        if self._indicator is not None:
            self.columns.append("max_indicator")
        self._acoustic = getattr(self.problem.material, "min_acoustic_ratio", None)
        if self._acoustic is not None:
            self.columns.append("min_acoustic_ratio")
        self._steel = getattr(self.problem.material, "steel_history", None)
        if self._steel is not None:
            self.columns += list(self._steel())
        self.history = History(self.columns, "hcg_fe2 FE² run history; units: mm, N, s; reactions = forces of the "
                               "supports on the specimen, displacements = mean over the surface nodes")
        self.lifecycle: RunLifecycle | None = None
        self.segment = 0
        #: End of the nominal increment in progress (None between nominal increments).
        self.pending_target: float | None = None
        self._xdmf = None
        self._u_p1 = None       # the P1 copy of a P2 displacement written to fields.xdmf
        self._t_start = time.perf_counter()
        self._elapsed0 = 0.0

    @property
    def rows(self) -> list:
        """The history rows recorded so far."""
        return self.history.rows

    # ------------------------------------------------------------------ per step
    def _cost_split(self, wall: float) -> list:
        """This increment's cost split (all attempts), s: Gauss-point material updates (largest
        and smallest over ranks: their gap is the load imbalance the ranks wait for), assembly,
        linear solves (largest over ranks), the whole increment and the rest (strains, bcs,
        reductions, waiting, output: wall − material max − assembly − solves)."""
        from mpi4py import MPI

        t = self.problem.timers
        d = np.array([t[k] - self._timers_prev.get(k, 0.0) for k in ("material", "assemble", "solve")])
        self._timers_prev = dict(t)
        dmax = np.empty(3)
        self.comm.Allreduce(d, dmax, op=MPI.MAX)
        mat_min = self.comm.allreduce(float(d[0]), op=MPI.MIN)
        step_wall = max(wall - self._wall_prev, 0.0)
        self._wall_prev = wall
        other = step_wall - float(dmax.sum())   # (maxima of different ranks: can dip below 0)
        return [float(dmax[0]), mat_min, float(dmax[1]), float(dmax[2]), step_wall, other]

    def _on_step(self, rec) -> None:
        p = self.problem
        row = [rec.step, rec.load_factor]
        disp, react = p.surface_displacements(), p.reactions()
        for name in p.reaction_surfaces:
            row += list(disp[name]) + list(react[name])
        wall = self._elapsed0 + time.perf_counter() - self._t_start
        row += [rec.iterations, rec.attempts, rec.residuals[-1] if rec.residuals else 0.0, rec.active_fraction,
                rec.evaluations, wall] + self._cost_split(wall)
        if self._indicator is not None:
            row.append(self._indicator(self.comm))
        if self._acoustic is not None:
            row.append(self._acoustic(self.comm))
        if self._steel is not None:
            row += list(self._steel(self.comm).values())
        n_act = ("-" if rec.active_fraction != rec.active_fraction else
                 f"{int(round(rec.active_fraction * self.n_points))}/{self.n_points}")
        load_name = self._load_surface()
        f = react[load_name][self._load_component()]
        text = (f"λ = {rec.load_factor:.4f}  Newton {rec.iterations} (attempts {rec.attempts})  |R| = "
                f"{rec.residuals[-1] if rec.residuals else 0.0:.2e} N  {load_name}.F = {f:.5g} N  active {n_act}  "
                f"{rec.wall_time:.1f} s")
        if rec.rates:
            log.debug("          convergence orders %s", " ".join(f"{r:.2f}" for r in rec.rates))
        if self.fields_every and rec.step % self.fields_every == 0:
            self.write_fields()
        if self.lifecycle is None:  # driven without a lifecycle (tests, benchmarks)
            self.history.append(row)
            return
        self.lifecycle.step_done(rec.step, row, text=text, fraction=self.path_fraction())

    def path_fraction(self) -> float:
        """Fraction of the load path done (segments of equal weight)."""
        if self.segment >= len(self.path):
            return 1.0
        target = self.path[self.segment]
        start = 0.0 if self.segment == 0 else self.path[self.segment - 1]
        part = abs(self.solver.load_factor - start) / max(abs(target - start), 1e-300)
        return (self.segment + min(part, 1.0)) / len(self.path)

    def _load_surface(self) -> str:
        return next(d.surface for d in self.bcs if d.load != 0.0)

    def _load_component(self) -> int:
        return next(d.component for d in self.bcs if d.load != 0.0)

    # ------------------------------------------------------------------ the step
    @property
    def steps_done(self) -> int:
        return len(self.solver.records)

    def started(self, restart: bool) -> None:
        """Open the fields file once the state is set (a restart writes to a new file)."""
        self.open_fields(append=restart)
        if not restart and self.fields_every:
            self.write_fields()

    def finished(self) -> bool:
        """True when the load path is complete (segments whose target is reached are passed)."""
        s = self.solver
        while self.segment < len(self.path) and \
                abs(self.path[self.segment] - s.load_factor) <= 1e-14 * max(1.0, abs(self.path[self.segment])):
            self.segment += 1
        return self.segment >= len(self.path)

    def advance(self) -> str | None:
        """One nominal increment towards the current segment's target (cut-backs inside, so
        progress is regular); the reason when it cannot converge.

        With a lifecycle, a stop (``STOP`` file, ``--max-steps``) is also looked for after each
        converged cut-back sub-increment. The end of the nominal increment then in progress
        is kept (:attr:`pending_target`, checkpointed), so a restart continues the same path."""
        s = self.solver
        target = self.path[self.segment]
        start = 0.0 if self.segment == 0 else self.path[self.segment - 1]
        nominal = abs(target - start) / self.steps_per_segment
        if self.pending_target is None:
            nxt = s.load_factor + np.sign(target - s.load_factor) * min(nominal, abs(target - s.load_factor))
            self.pending_target = float(nxt) if abs(target - nxt) > 1e-12 * max(1.0, abs(target)) else target
        interrupt = None if self.lifecycle is None else (lambda: self.lifecycle.interrupt_requested(self.steps_done))
        try:
            s.advance_to(self.pending_target, nominal_increment=nominal, interrupt=interrupt)
        except ConvergenceError as err:
            self.stopped = str(err)
            return self.stopped
        if self._pending_reached():
            self.pending_target = None
        return None

    def _pending_reached(self) -> bool:
        p = self.pending_target
        return p is None or abs(p - self.solver.load_factor) <= 1e-14 * max(1.0, abs(p))

    # ------------------------------------------------------------------ plot, json
    def plot(self) -> None:
        if self.comm.rank != 0 or not self.rows:
            return

        c = "xyz"[self._load_component()]
        surface = self._load_surface()
        plot_history_columns(self.outdir / "load_displacement.png", self.columns, self.rows,
                             self.cfg.get("output", {}).get("plot", {}), (f"{surface}.u{c}_mm", f"{surface}.F{c}_N"),
                             self.cfg.get("title", "hcg_fe2 FE²"), from_origin=True, style="o-")

    def statistics(self) -> dict:
        """Material statistics summed over ranks and timers (max over ranks)."""
        from mpi4py import MPI

        mat = self.problem.material
        st = mat.statistics()
        inner = getattr(mat, "inner", mat)
        extra = inner.statistics() if inner is not mat else {}
        keys = sorted(set(st) | set(extra))
        merged = {k: st.get(k, extra.get(k)) for k in keys}
        tot = {k: self.comm.allreduce(v, op=MPI.SUM) for k, v in merged.items() if isinstance(v, (int, float))}
        timers = {k: self.comm.allreduce(v, op=MPI.MAX) for k, v in self.problem.timers.items()}
        tot["active_fraction"] = mat.active_fraction(self.comm) if hasattr(mat, "active_fraction") else None
        return {"material": tot, "timers_max_over_ranks_s": timers}

    def run_info(self, stats: dict, completed: bool) -> dict:
        """The FE² entries of run.json (the lifecycle adds config, status, seeds, wall time, versions)."""
        s = self.solver
        return {"completed": completed, "stopped": getattr(self, "stopped", None),
                "ranks": self.comm.size,
                "mesh": {"cells": self.macro_mesh.n_cells, "element_size_mm": self.macro_mesh.element_size,
                         "degree": self.degree, "gauss_points": self.n_points,
                         "surfaces": self.macro_mesh.surfaces, "regions": self.macro_mesh.describe_regions(),
                         "shape": self.macro_mesh.shape},
                "material": self.problem.material.name, "statistics": stats,
                "steps": len(s.records), "load_factor": s.load_factor, "attempts": s.total_attempts,
                "cutbacks": s.total_cutbacks, "setup_time_s": self.setup_time,
                "newton": [{"step": r.step, "load_factor": r.load_factor, "iterations": r.iterations,
                            "attempts": r.attempts, "residuals": r.residuals, "rates": r.rates,
                            "failures": r.failures} for r in s.records]}

    # ------------------------------------------------------------------ fields
    def open_fields(self, append: bool = False) -> None:
        if not (self.fields_every and self.cfg.get("output", {}).get("xdmf", True)):
            return
        self._xdmf = XdmfFieldWriter(self.comm, fields_path(self.outdir, append, self.comm), self.macro_mesh.mesh)

    def write_fields(self) -> None:
        if self._xdmf is None:
            return
        self.problem.u.x.scatter_forward()
        self._xdmf.write([self._nodal_displacement(), *self.problem.cell_functions()], self.solver.load_factor)

    def _nodal_displacement(self):
        """The displacement at the mesh nodes (P1): the solution itself, or the vertex values of a
        P2 solution (XDMF holds fields of the mesh's degree)."""
        if self.degree == 1:
            return self.problem.u
        from dolfinx import fem

        if self._u_p1 is None:
            self._u_p1 = fem.Function(fem.VectorFunctionSpace(self.macro_mesh.mesh, ("CG", 1)),
                                      name=self.problem.u.name)
        self._u_p1.interpolate(self.problem.u)
        self._u_p1.x.scatter_forward()
        return self._u_p1

    def close_fields(self) -> None:
        self._xdmf = None

    # ------------------------------------------------------------------ checkpoint
    def _dof_keys(self):
        """(n_local_blocks,) partition-independent key of every dof block of this rank: the input
        (gmsh) index i of its vertex for P1; for P2 i·N + i at a vertex and i·N + j (i < j) at the
        midpoint of edge (i, j), N = number of input nodes."""
        import basix
        from mpi4py import MPI

        msh, V = self.macro_mesh.mesh, self.problem.V
        n_blocks = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
        gd = msh.geometry.dofmap.array.reshape(-1, 4)
        node = np.asarray(msh.geometry.input_global_indices, np.int64)[gd]        # (cells, 4)
        if self.degree == 1:
            key = node
        else:
            # P2: the 4 vertex dofs, then one dof per edge in basix's edge order
            edges = np.array(basix.topology(basix.CellType.tetrahedron)[1])
            a = np.concatenate([node, node[:, edges[:, 0]]], axis=1)
            b = np.concatenate([node, node[:, edges[:, 1]]], axis=1)
            xg = msh.geometry.x[gd]
            xd = V.tabulate_dof_coordinates()[V.dofmap.list.array.reshape(len(gd), -1)]
            mid = np.concatenate([xg, 0.5 * (xg[:, edges[:, 0]] + xg[:, edges[:, 1]])], axis=1)
            if not np.allclose(xd, mid, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(xg).max(initial=0.0)))):
                raise RuntimeError("unexpected P2 dof layout (vertex dofs, then one per edge in basix order)")
            n_nodes = msh.comm.allreduce(int(node.max(initial=-1)) + 1, op=MPI.MAX)
            key = np.minimum(a, b) * n_nodes + np.maximum(a, b)
        out = np.full(n_blocks, -1, np.int64)
        out[V.dofmap.list.array.reshape(len(gd), -1).ravel()] = key.ravel()
        if np.any(out < 0):
            raise RuntimeError("dofs not covered by the cell geometry")
        return out

    def checkpoint_state(self):
        """Committed state in partition-independent form (collective): (arrays on rank 0, manifest)."""
        p, s = self.problem, self.solver
        n_own = p.V.dofmap.index_map.size_local
        idx = self._dof_keys()[:n_own]
        u = p.u_committed[:3 * n_own].reshape(-1, 3)
        nodes = self.comm.gather((idx, u), root=0)
        points = self.comm.gather((p.global_index, p.material.checkpoint_points()), root=0)
        manifest = {"load_factor": s.load_factor, "increment": s.increment, "segment": self.segment,
                    "elapsed_s": self._elapsed0 + time.perf_counter() - self._t_start,
                    "attempts": s.total_attempts, "cutbacks": s.total_cutbacks, "cells": self.macro_mesh.n_cells,
                    "degree": self.degree,
                    "pending_target": None if self._pending_reached() else self.pending_target}
        if self.comm.rank != 0:
            return None, manifest
        ids = np.concatenate([a for a, _ in nodes])
        vals = np.concatenate([b for _, b in nodes])
        by_point = [None] * self.n_points
        for gi, items in points:
            for c, it in zip(gi, items):
                by_point[int(c)] = it
        if self.degree == 1:    # dense by input node index
            uu = np.zeros((int(ids.max()) + 1 if ids.size else 0, 3))
            uu[ids] = vals
            return {"u": uu, "points": pickled(by_point)}, manifest
        keys, first = np.unique(ids, return_index=True)     # P2: sorted keys of the dof blocks
        return {"u": vals[first], "u_keys": keys, "points": pickled(by_point)}, manifest

    def check_checkpoint(self, arrays, manifest, path) -> None:
        """The FE² checks of a checkpoint (the lifecycle checked the file and the rows)."""
        if manifest["cells"] != self.macro_mesh.n_cells:
            raise InputError(f"checkpoint {path} has {manifest['cells']} cells, this mesh {self.macro_mesh.n_cells}: "
                             "keep the same configuration")
        if int(manifest.get("degree", 1)) != self.degree:     # absent before P2 runs existed: P1
            raise InputError(f"checkpoint {path} was written with mesh.degree = {manifest.get('degree', 1)}, this run "
                             f"has {self.degree}: keep the same configuration")
        if int(manifest["step"]) != len(manifest["rows"]):
            raise InputError(f"checkpoint {path}: step {manifest['step']} but {len(manifest['rows'])} history rows: "
                             "refusing to restart from an inconsistent checkpoint")

    def restore_checkpoint(self, arrays, manifest) -> None:
        """Restore the state of a checked checkpoint (any partition; every rank)."""
        p, s = self.problem, self.solver
        idx = self._dof_keys()
        if self.degree == 2:
            keys = np.asarray(arrays["u_keys"])
            pos = np.searchsorted(keys, idx)
            if np.any(pos >= keys.size) or np.any(keys[np.minimum(pos, keys.size - 1)] != idx):
                raise InputError("checkpoint: its P2 displacement does not cover this mesh: keep the same configuration")
            idx = pos
        p.u.x.array[:] = arrays["u"][idx].ravel()
        p.u.x.scatter_forward()
        p.u_committed = p.u.x.array.copy()
        points = unpickled(arrays["points"])
        p.material.restore_points([points[int(c)] for c in p.global_index])
        del arrays, points
        s.load_factor = float(manifest["load_factor"])
        s.increment = manifest["increment"]
        s.total_attempts, s.total_cutbacks = int(manifest["attempts"]), int(manifest["cutbacks"])
        s.records = [StepRecord(step=int(r[0]), load_factor=float(r[1]), iterations=0, attempts=0, residuals=[],
                                rates=[], active_fraction=float("nan"), wall_time=0.0, evaluations=0)
                     for r in self.rows]
        self.segment = int(manifest["segment"])
        pending = manifest.get("pending_target")   # absent in checkpoints written before it was kept
        self.pending_target = None if pending is None else float(pending)
        self._elapsed0 = float(manifest["elapsed_s"])
        self._wall_prev = self._elapsed0
        p.set_load(s.load_factor)


def run(cfg: dict, outdir, comm=None, restart: bool = False, max_steps: int | None = None) -> FE2Summary:
    """Run a validated FE² configuration (collective); ``restart`` continues from the checkpoint.

    Args:
        cfg: output of :func:`resolve_config`.
        outdir: output folder (created).
        comm: MPI communicator (default COMM_WORLD).
        restart: continue from ``outdir/checkpoint``.
        max_steps: stop after this many converged increments in total (testing of restarts).
    """
    from mpi4py import MPI

    comm = MPI.COMM_WORLD if comm is None else comm
    check_max_steps(max_steps)
    lc = RunLifecycle("fe2", cfg, outdir, comm, checkpoint_every=int(cfg.get("output", {}).get("checkpoint_every", 0)))
    outdir = lc.outdir
    r = FE2Run(cfg, comm, outdir)
    r.lifecycle, lc.history = lc, r.history
    lc.progress = Progress(len(r.path) * r.steps_per_segment, 1, "step", root=comm.rank == 0)
    log.info("FE² %s: %d cells, %d rank(s), material %s, path %s × %d increments", cfg.get("title", ""),
             r.macro_mesh.n_cells, comm.size, r.problem.material.name, r.path, r.steps_per_segment)
    outcome = lc.run(r, restart=restart, max_steps=max_steps)
    completed = outcome.completed
    r.close_fields()
    wall = lc.wall_time
    stats = r.statistics()  # collective
    lc.write_run_json(r.run_info(stats, completed), outcome=outcome, seeds=_seeds(cfg), wall_time=wall)
    r.plot()
    s = r.solver
    summary = FE2Summary(outdir=outdir, steps=len(s.records), load_factor=s.load_factor, wall_time=wall,
                         cutbacks=s.total_cutbacks,
                         active_fraction=stats["material"].get("active_fraction") or float("nan"),
                         evaluations=int(stats["material"].get("evaluations", 0)),
                         rve_solves=int(stats["material"].get("rve_solves", 0)), history_rows=len(r.rows),
                         completed=completed)
    r.problem.destroy()
    return summary


def _seeds(cfg: dict) -> dict:
    """Seeds of run.json: the RVE run seed (per-point seeds derive from it), if RVEs are used."""
    mat = cfg["material"]
    if mat.get("model", "rve") == "rve" or (mat.get("model") == "ldpm_elastic" and "tangent" not in mat):
        spec = _rve_spec(mat)
        return {"rve": spec.seed, "realizations": spec.realizations}
    return {}


def read_history(path) -> dict:
    """Read ``history.csv`` into {column: array}."""
    return read_history_csv(path)


# ----------------------------------------------------------------------------------------------
# command line
# ----------------------------------------------------------------------------------------------

def cmd_fe2(args) -> int:
    """``hcg-fe2 fe2``: resolve the config (or the saved one on --restart), run, print a summary."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    outdir, cfg = prepare_run_folder(args, resolve_config, "fe2", comm)
    s = run(cfg, outdir, comm, restart=bool(args.restart), max_steps=args.max_steps)
    if comm.rank == 0:
        print(f"steps: {s.steps} (λ = {s.load_factor:.6g}{'' if s.completed else ', NOT completed'})\n"
              f"cut-backs: {s.cutbacks}\nactive fraction: {s.active_fraction:.3f}\n"
              f"Gauss-point evaluations: {s.evaluations} (RVE solves: {s.rve_solves})\n"
              f"wall time: {s.wall_time:.1f} s\n"
              f"outputs: {s.outdir}/history.csv, run.json, load_displacement.png, fields.xdmf")
    return 0 if s.completed else 1


def add_cli(subparsers) -> None:
    """Register ``fe2`` on the ``hcg-fe2`` subparsers (``sub = parser.add_subparsers(...)``)."""
    add_run_command(subparsers, "fe2", "run an FE² test (macro DOLFINx + RVE per Gauss point) from a TOML "
                    "configuration (mpirun-able)", cmd_fe2, example="load.steps=20", restartable=True)
