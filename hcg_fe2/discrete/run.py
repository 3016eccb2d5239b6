# SPDX-License-Identifier: MIT
"""``hcg-fe2 run CONFIG.toml``: a discrete LDPM test as a user runs it (config → outputs).

Owns the TOML schema of discrete runs (docs/configuration.md, "Discrete runs"), the explicit
step (:class:`DiscreteRun`, a stepper of the run lifecycle ``hcg_fe2.io.lifecycle``, which does
the loop, progress reports, checkpoints and restart), and the output files: ``history.csv``,
``run.json``, ``fields.xdmf`` (nodal displacements and rotations, P1), ``facets/*.vtu`` +
``facets.pvd`` (crack opening, damage) and ``load_displacement.png``. All files are written by
rank 0 (or collectively for XDMF) and atomically where they are replaced.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hcg_fe2.config import add_run_command, ANY, check_schema
from hcg_fe2.discrete.boundary import DofTable, make_node_set, parse_dofs, PointLoad, Prescription
from hcg_fe2.discrete.contact import plate_attachments
from hcg_fe2.discrete.explicit import ExplicitSolver, _Snapshot
from hcg_fe2.discrete.partition import distribute_specimen
from hcg_fe2.discrete.reinforcement import reinforcement_from_config
from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.geometry.mix import check_material_mix, mix_from_config
from hcg_fe2.geometry.reinforcement import bars_from_config, steel_properties
from hcg_fe2.geometry.shapes import make_shape
from hcg_fe2.geometry.specimen import check_generation_size, generate_specimen, _surface_area
from hcg_fe2.geometry.workbench import import_workbench, workbench_files
from hcg_fe2.io.hdf5 import load_specimen
from hcg_fe2.io.lifecycle import (check_max_steps, History, prepare_run_folder, Progress, resolve_config as _resolve,
                                  RunLifecycle)
from hcg_fe2.io.results import plot_history_columns, read_history_csv
from hcg_fe2.io.vtk import read_pvd, write_facets_vtu, write_pvd
from hcg_fe2.io.xdmf import XdmfFieldWriter, fields_path
from hcg_fe2.ldpm.facet_law import facet_damage
from hcg_fe2.ldpm.material import material_from_config

log = logging.getLogger(__name__)

DOF_KEYS = ("ux", "uy", "uz", "rx", "ry", "rz")
_SET_SCHEMA = {"plane": ANY, "value": ANY, "tolerance": ANY, "box": ANY, "cylinder_surface": ANY,
               "nearest": ANY, "nodes": ANY, "surface": ANY, "all": ANY, "surface_only": ANY}
SCHEMA = {
    "title": ANY,
    "specimen": {"file": ANY, "workbench": ANY, "d0": ANY, "density": ANY,
                 "generate": {"mix": ANY, "shape": ANY, "size": ANY, "seed": ANY, "surface_spacing": ANY}},
    "material": ANY,  # preset + FacetMaterial fields, checked by FacetMaterial
    "solver": {"duration": ANY, "time_step": ANY, "time_step_factor": ANY, "damping": ANY,
               "mass_scaling": ANY},
    "sets": ANY,  # {name: node-set table}, checked per set below
    "reinforcement": ANY,  # checked by hcg_fe2.geometry.reinforcement
    "plate": ANY,  # [[plate]] tables, checked by hcg_fe2.discrete.contact
    "bc": [{"set": ANY, **{k: ANY for k in DOF_KEYS}}],
    "load": [{"set": ANY, **{k: ANY for k in DOF_KEYS}}],
    "output": {"every": ANY, "fields_every": ANY, "checkpoint_every": ANY, "progress_every": ANY,
               "facets": ANY, "xdmf": ANY,
               "plot": {"x": ANY, "y": ANY, "x_scale": ANY, "y_scale": ANY, "x_label": ANY, "y_label": ANY}},
}


@dataclass
class RunSummary:
    """What a finished run reports."""

    outdir: Path
    steps: int
    time: float
    time_step: float
    wall_time: float
    energy_error: float
    history_rows: int


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------

def resolve_config(path=None, overrides=None, config: dict | None = None) -> dict:
    """Load, override and validate a run configuration (no heavy work). Returns the dict."""
    return _resolve(path, overrides, config, schema=SCHEMA, validate=_validate)


def _validate(cfg: dict) -> None:
    """Values of a schema-checked run configuration (InputError naming the entry); fills defaults."""
    if cfg.get("plate") and "bc" not in cfg:
        cfg["bc"] = []  # plates alone may support and load the specimen
    for key in ("specimen", "material", "solver", "sets", "bc"):
        if key not in cfg:
            raise InputError(f"missing [{key}] in the run configuration"
                             + (" (boundary conditions: at least one [[bc]] table)" if key == "bc" else ""))
    if not cfg["bc"] and not cfg.get("plate"):
        raise InputError("missing boundary conditions: at least one [[bc]] table is required")
    spec = cfg["specimen"]
    sources = [k for k in ("file", "workbench", "generate") if k in spec]
    if len(sources) != 1:
        raise InputError("[specimen] needs exactly one of file (HDF5), workbench (prefix) or [specimen.generate]")
    if "file" in spec and not Path(spec["file"]).is_file():
        raise InputError(f"specimen.file = {spec['file']!r} does not exist")
    if "workbench" in spec:
        workbench_files(spec["workbench"])  # raises on a missing file
    if "generate" in spec:
        g = spec["generate"]
        mix = mix_from_config(g.get("mix", "benchmark"))
        shape = make_shape(g.get("shape", "prism"), g.get("size"))
        check_generation_size(mix, shape.volume(), _surface_area(shape), g.get("surface_spacing"),
                              hint="generate it with hcg-fe2 generate --force and give specimen.file")
        check_material_mix(cfg["material"], mix)
    _material(cfg)  # validates preset and fields
    if "reinforcement" in cfg:
        table = cfg["reinforcement"]
        bars_from_config({k: v for k, v in table.items() if k not in ("layer", "stirrups")})
        steel_properties(table)
        if "element_length" in table:
            require_positive("reinforcement.element_length", table["element_length"], "mm")
    solver = cfg["solver"]
    if "duration" not in solver:
        raise InputError("missing solver.duration (s)")
    require_positive("solver.duration", solver["duration"], "s")
    require_range("solver.time_step_factor", solver.get("time_step_factor", 0.9), 0.0, 1.0, low_open=True)
    if "time_step" in solver:
        require_positive("solver.time_step", solver["time_step"], "s")
    require_range("solver.damping", solver.get("damping", 0.0), 0.0, math.inf, high_open=True, unit="1/s")
    require_range("solver.mass_scaling", solver.get("mass_scaling", 1.0), 1.0, math.inf, high_open=True)
    sets = cfg["sets"]
    if not isinstance(sets, dict) or not sets:
        raise InputError("[sets] must define at least one node set, e.g. [sets.bottom] plane = 'z', value = 0")
    for name, s in sets.items():
        check_schema(s, _SET_SCHEMA, f"sets.{name}")
        _check_node_set(name, s)
    for kind in ("bc", "load"):
        for i, item in enumerate(cfg.get(kind, [])):
            if "set" not in item:
                raise InputError(f"{kind}[{i}] needs a 'set' (one of: {', '.join(sets)})")
            if item["set"] not in sets:
                raise InputError(f"{kind}[{i}].set = {item['set']!r} is not defined in [sets]; "
                                 f"defined: {', '.join(sets)}")
            if not any(k in item for k in DOF_KEYS):
                raise InputError(f"{kind}[{i}] prescribes no DOF; use some of {', '.join(DOF_KEYS)}")

            parse_dofs({k: v for k, v in item.items() if k != "set"}, f"{kind}[{i}]")
    out = cfg.setdefault("output", {})
    for key in ("every", "fields_every", "checkpoint_every", "progress_every"):
        if key in out and not (isinstance(out[key], int) and out[key] >= 0):
            raise InputError(f"output.{key} = {out[key]!r} must be an integer number of steps >= 0")


def _number(name: str, value, shape=()) -> np.ndarray:
    """``value`` as a finite float array of ``shape``, else InputError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != tuple(shape) or not np.all(np.isfinite(arr)):
        what = "a finite number" if not shape else f"an array of {' × '.join(map(str, shape))} finite numbers"
        raise InputError(f"{name} = {value!r} must be {what} (mm)")
    return arr


def _check_node_set(name: str, s) -> None:
    """Types of the numeric entries of a node set (the selection itself needs the specimen)."""
    if not isinstance(s, dict):
        raise InputError(f"sets.{name} must be a table")
    if "tolerance" in s:
        require_range(f"sets.{name}.tolerance", s["tolerance"], 0.0, math.inf, high_open=True, unit="mm")
    if "plane" in s:
        if s["plane"] not in ("x", "y", "z"):
            raise InputError(f"sets.{name}.plane = {s['plane']!r} must be one of x, y, z")
        if "value" not in s:
            raise InputError(f"sets.{name} needs a value (mm, 'max' or 'min')")
        if s["value"] not in ("max", "min"):
            if isinstance(s["value"], (bool, str)):
                raise InputError(f"sets.{name}.value = {s['value']!r} must be a number (mm), 'max' or 'min'")
            _number(f"sets.{name}.value", s["value"])
    if "box" in s:
        _number(f"sets.{name}.box", s["box"], (2, 3))
    if "nearest" in s:
        _number(f"sets.{name}.nearest", s["nearest"], (3,))
    if "cylinder_surface" in s:
        c = s["cylinder_surface"]
        if not isinstance(c, dict) or "radius" not in c:
            raise InputError(f"sets.{name}.cylinder_surface must be a table with axis, center, radius")
        require_positive(f"sets.{name}.cylinder_surface.radius", c["radius"], "mm")
        _number(f"sets.{name}.cylinder_surface.center", c.get("center", [0.0, 0.0]), (2,))


def _material(cfg):
    return material_from_config(cfg["material"])


def _load_specimen(cfg, comm):
    """The specimen on rank 0 (None elsewhere)."""
    if comm.rank != 0:
        return None
    spec = cfg["specimen"]
    if "file" in spec:
        return load_specimen(spec["file"])
    if "workbench" in spec:
        kw = {"density": float(spec["density"])} if "density" in spec else {}
        return import_workbench(spec["workbench"], d0=spec.get("d0"), **kw)

    g = spec["generate"]
    shape = make_shape(g.get("shape", "prism"), g.get("size"))
    bars = None
    if cfg.get("reinforcement") and cfg["reinforcement"].get("aggregates_clear_of_bars", True):
        bars = bars_from_config(cfg["reinforcement"], shape.bounds())
    return generate_specimen(mix_from_config(g.get("mix", "benchmark")), shape, int(g.get("seed", 0)),
                             surface_spacing=g.get("surface_spacing"), bars=bars)


# ----------------------------------------------------------------------------------------------
# the run
# ----------------------------------------------------------------------------------------------

class DiscreteRun:
    """Set up a discrete run from a validated config (collective).

    The stepper of :class:`~hcg_fe2.io.lifecycle.RunLifecycle`: ``advance()`` is one explicit
    time step; ``checkpoint_state`` / ``check_checkpoint`` / ``restore_checkpoint`` carry the
    solver state in specimen (partition-independent) ordering.
    """

    checkpoint_arrays_required = ("node_u", "facet_stress", "scalars", "sums")

    def __init__(self, cfg: dict, comm, outdir: Path):
        self.cfg, self.comm, self.outdir = cfg, comm, Path(outdir)
        self.material = _material(cfg)
        t0 = time.perf_counter()
        specimen = _load_specimen(cfg, comm)
        check_material_mix(cfg["material"], specimen)  # rank 0 (the specimen); a failure aborts the job
        self.specimen_info = comm.bcast(
            {"source": specimen.source, "seed": specimen.seed, **specimen.summary()} if comm.rank == 0 else None)
        self.part = distribute_specimen(specimen, comm)

        self.bars = reinforcement_from_config(cfg.get("reinforcement"), specimen, self.part, comm)
        del specimen
        self.sets = {name: make_node_set(self.part, name, s) for name, s in cfg["sets"].items()}
        prescriptions = [Prescription(self.sets[b["set"]], parse_dofs({k: v for k, v in b.items() if k != "set"},
                                                                       f"bc {b['set']}")) for b in cfg["bc"]]
        loads = [PointLoad(self.sets[b["set"]], parse_dofs({k: v for k, v in b.items() if k != "set"},
                                                           f"load {b['set']}")) for b in cfg.get("load", [])]
        dofs = DofTable(self.part, prescriptions, loads)
        self.attachments = [] if self.bars is None else [self.bars]
        if cfg.get("plate"):
            self.attachments += plate_attachments(cfg["plate"])
        solver = cfg["solver"]
        self.solver = ExplicitSolver(
            self.part, self.material, dofs, self.sets, time_step=solver.get("time_step"),
            time_step_factor=float(solver.get("time_step_factor", 0.9)), damping=float(solver.get("damping", 0.0)),
            density_scaling=float(solver.get("mass_scaling", 1.0)), attachments=self.attachments)
        self.setup_time = time.perf_counter() - t0
        self.duration = float(solver["duration"])
        self._check_time_step(solver)
        self.n_steps = int(np.ceil(self.duration / self.solver.dt - 1e-9))
        out = cfg.get("output", {})
        self.every = int(out.get("every", max(1, self.n_steps // 500)))
        self.fields_every = int(out.get("fields_every", 0))
        self.checkpoint_every = int(out.get("checkpoint_every", 0))
        self.progress_every = int(out.get("progress_every", max(1, self.n_steps // 20)))
        self.columns = ["time_s"]
        for name in self.sets:
            self.columns += [f"{name}.{k}" + ("_mm" if k[0] == "u" else "_rad") for k in DOF_KEYS]
            self.columns += [f"{name}.{k}" for k in ("Fx_N", "Fy_N", "Fz_N", "Mx_Nmm", "My_Nmm", "Mz_Nmm")]
        self.attachment_columns = [k for a in self.attachments for k in a.history()]
        self.columns += self.attachment_columns
        self.driven_plates = [a for a in self.attachments if getattr(getattr(a, "plate", None), "motion", None)]
        if self.driven_plates:
            self.columns.append("driven_plates.load_N")
        self.columns += ["external_work_Nmm", "internal_work_Nmm", "kinetic_energy_Nmm", "damping_work_Nmm",
                         "dissipated_energy_Nmm", "energy_error"]
        self.history = History(self.columns, "hcg_fe2 discrete run history; units: s, mm, rad, N, N·mm; reactions = "
                               "forces of the supports on the specimen, set displacements = mean over the set")
        self.lifecycle: RunLifecycle | None = None

    @property
    def rows(self) -> list:
        """The history rows recorded so far."""
        return self.history.rows

    def _check_time_step(self, solver: dict) -> None:
        """Refuse a given Δt above the stability bound and a Δt that is not shorter than the run
        (both known only once the specimen is distributed; checked before any step or output)."""
        s = self.solver
        bound = s.stable.dt_critical
        if "time_step" in solver and s.dt > bound:
            raise InputError(f"solver.time_step = {s.dt:.4e} s exceeds the stability bound {bound:.4e} s of this "
                             "specimen and material (central differences would diverge); use a smaller time_step "
                             "or omit it for time_step_factor × the bound")
        if s.dt >= self.duration:
            scaling = float(solver.get("mass_scaling", 1.0))
            raise InputError(f"time step Δt = {s.dt:.4e} s (mass_scaling = {scaling:g}) is not shorter than "
                             f"solver.duration = {self.duration:.4e} s: lower solver.mass_scaling or "
                             "solver.time_step, or lengthen solver.duration")

    # ------------------------------------------------------------------ history
    def record(self) -> list:
        s = self.solver
        row = [s.report_time]
        for name in self.sets:
            row += list(s.set_displacement(name)) + list(s.set_reactions(name))
        values = {}
        for a in self.attachments:
            values.update(a.history())
        row += list(values.values())
        if self.driven_plates:  # total load of the driven plates along their normals (N, > 0 pressing)
            row.append(sum(float(np.dot([values[f"{a.name}.F{c}_N"] for c in "xyz"], a.plate.normal))
                           for a in self.driven_plates))
        e = s.energies()
        row += [e.external_work, e.internal_work, e.kinetic, e.damping_work, e.dissipated, e.balance_error]
        return self.history.append(row)

    # ------------------------------------------------------------------ the step
    @property
    def steps_done(self) -> int:
        return self.solver.step_count

    def started(self, restart: bool) -> None:
        """Open the fields file once the state is set (a refused restart writes nothing)."""
        self.open_fields(restart)

    def finished(self) -> bool:
        return self.solver.step_count >= self.n_steps

    def advance(self) -> None:
        """One explicit step: history row every ``output.every`` steps, fields, lifecycle bookkeeping."""
        s = self.solver
        s.step()
        k = s.step_count
        text = None
        if k % self.every == 0 or k == self.n_steps:
            row = self.record()
            text = lambda: self._progress_text(row)  # noqa: E731
        if self.fields_every and k % self.fields_every == 0:
            self.write_fields()
        self.lifecycle.step_done(k, text=text)

    def _progress_text(self, row) -> str:
        if "driven_plates.load_N" in self.columns:
            label, load = "plate load", row[self.columns.index("driven_plates.load_N")]
        else:
            label, load = f"{next(iter(self.sets))}.Fz", row[1 + 6 + 2] if len(row) > 9 else float("nan")
        return f"t = {row[0]:.4e} s  {label} = {load:.4g} N  energy error {row[-1]:.2e}"

    # ------------------------------------------------------------------ checkpoint
    _NODE_ARRAYS = ("u", "theta", "velocity", "f_int", "_previous_external", "_previous_q")
    _STATE_FIELDS = ("strain", "stress", "max_normal_strain", "max_shear_strain", "internal_work",
                     "dissipated_energy", "crack_opening")

    #: Other components that carry state (collective ``checkpoint_arrays() -> dict`` returning
    #: global arrays on rank 0, and ``restore_arrays(arrays: dict)`` on every rank); their
    #: arrays are stored in the same atomic checkpoint file under their own names.
    checkpoint_components: tuple = ()

    def checkpoint_arrays(self) -> dict | None:
        """The solver state as named arrays in specimen (global) ordering (collective).

        Nodal arrays (``node_*``) are indexed by specimen node id, facet states (``facet_*``) by
        specimen facet row, and the rank-local energy sums are reduced, so a restart may use
        another partition (or another number of ranks). Returns the dict on rank 0, None elsewhere.
        """
        from mpi4py import MPI

        s, part, comm = self.solver, self.part, self.comm
        own = slice(0, part.n_owned_nodes)
        nodes = {name: getattr(s, name)[own] for name in self._NODE_ARRAYS}
        nodes["snapshot_q"] = s._snapshot.q[own]
        nodes["snapshot_reaction"] = s._snapshot.reaction[own]
        facets = {name: getattr(s.state, name) for name in self._STATE_FIELDS}
        sums = comm.allreduce(np.array([s._local_external, s._local_damping, s._snapshot.external,
                                        s._snapshot.damping, s._snapshot.kinetic, s._snapshot.internal,
                                        s._snapshot.dissipated]), op=MPI.SUM)
        gathered = comm.gather((part.node_original[own], nodes, part.facets.global_row, facets), root=0)
        extra = [c.checkpoint_arrays() for c in self.checkpoint_components]
        extra += [{f"attachment{k}_{name}": value for name, value in a.checkpoint().items()}  # collective
                  for k, a in enumerate(self.attachments)]
        if comm.rank != 0:
            return None
        ids = np.concatenate([g[0] for g in gathered])
        rows = np.concatenate([g[2] for g in gathered])
        out = {}
        for name in nodes:
            first = gathered[0][1][name]
            arr = np.zeros((part.n_nodes_global,) + first.shape[1:])
            arr[ids] = np.concatenate([g[1][name] for g in gathered])
            out[f"node_{name}"] = arr
        for name in facets:
            first = gathered[0][3][name]
            arr = np.zeros((12 * part.n_tets_global,) + first.shape[1:])
            arr[rows] = np.concatenate([g[3][name] for g in gathered])
            out[f"facet_{name}"] = arr
        out["sums"] = sums
        out["scalars"] = np.array([s.time, s.step_count, s.dt, s._snapshot.time])
        for arrays in extra:
            clash = set(arrays) & set(out)
            if clash:
                raise RuntimeError(f"checkpoint array names used twice: {sorted(clash)}")
            out.update(arrays)
        return out

    def checkpoint_state(self):
        """(:meth:`checkpoint_arrays`, manifest entries) for the lifecycle's checkpoint (collective)."""
        return self.checkpoint_arrays(), {"time": self.solver.time}

    def check_checkpoint(self, arrays, manifest, path) -> None:
        """The discrete checks of a checkpoint (the lifecycle checked the file and the rows)."""
        part, s = self.part, self.solver
        if arrays["node_u"].shape[0] != part.n_nodes_global or arrays["facet_stress"].shape[0] != 12 * part.n_tets_global:
            raise InputError(f"checkpoint {path} does not match this specimen (node/facet counts differ)")
        sc = arrays["scalars"]
        if int(sc[1]) != int(manifest["step"]):
            raise InputError(f"checkpoint {path}: state of step {int(sc[1])}, manifest of step {manifest['step']}: "
                             "refusing to restart from an inconsistent checkpoint")
        if manifest["rows"] and float(manifest["rows"][-1][0]) > float(sc[0]) * (1 + 1e-12) + 1e-300:
            raise InputError(f"checkpoint {path}: history rows go beyond the state time {sc[0]} s")
        if abs(float(sc[2]) - s.dt) > 1e-9 * s.dt:
            raise InputError(f"checkpoint time step {sc[2]} s differs from this run's {s.dt} s; keep the same config")

    def restore_checkpoint(self, arrays, manifest) -> None:
        """Restore the state of a checked checkpoint (any partition; every rank)."""
        self.restore_arrays(arrays)
        for c in self.checkpoint_components:
            c.restore_arrays(arrays)

    def restore_arrays(self, z: dict) -> None:
        """Set the solver state from :meth:`checkpoint_arrays` output (this rank's part)."""
        s, part = self.solver, self.part
        sc = z["scalars"]
        # the stability bound of another partition differs by round-off: continue with the run's step
        s.dt = float(sc[2])
        ids, rows = part.node_original, part.facets.global_row
        for name in self._NODE_ARRAYS:
            values = z[f"node_{name}"][ids]
            if name in ("u", "theta"):
                getattr(s, name)[:] = values
            else:
                setattr(s, name, values.copy())
        for name in self._STATE_FIELDS:
            np.copyto(getattr(s.state, name), z[f"facet_{name}"][rows])
        for k, a in enumerate(self.attachments):
            prefix = f"attachment{k}_"
            a.restore({name[len(prefix):]: z[name] for name in z if name.startswith(prefix)})
        sums = z["sums"] if self.comm.rank == 0 else np.zeros(7)
        s.time, s.step_count = float(sc[0]), int(sc[1])
        s._local_external, s._local_damping = float(sums[0]), float(sums[1])
        s._snapshot = _Snapshot(time=float(sc[3]), external=float(sums[2]), damping=float(sums[3]),
                                kinetic=float(sums[4]), internal=float(sums[5]), dissipated=float(sums[6]),
                                q=z["node_snapshot_q"][ids].copy(), reaction=z["node_snapshot_reaction"][ids].copy())
        # snapshot energies are global sums held by rank 0; the facet-based ones are recomputed
        # locally at the next step, so only rank 0 carries the (already reduced) values

    # ------------------------------------------------------------------ fields
    def open_fields(self, restart: bool = False):
        """Field outputs. A restart writes its XDMF frames to ``fields_restart<k>.xdmf`` and
        continues the facet and steel VTU series after their frames up to the restart time (the
        frames written after the checkpoint, before the run was stopped, are written again)."""
        out = self.cfg.get("output", {})
        self._xdmf = None
        if self.fields_every and out.get("xdmf", True):
            from dolfinx import fem

            self._v3 = fem.VectorFunctionSpace(self.part.mesh, ("CG", 1))
            if not np.array_equal(self._v3.dofmap.list.array, self.part.space.dofmap.list.array):
                raise RuntimeError("P1 dof layouts differ between the 3- and 6-component spaces")
            self._u3 = fem.Function(self._v3, name="displacement_mm")
            self._t3 = fem.Function(self._v3, name="rotation_rad")
            self._xdmf = XdmfFieldWriter(self.comm, fields_path(self.outdir, restart, self.comm), self.part.mesh)
        t = self.solver.report_time
        self._facet_frames = read_pvd(self.outdir / "facets.pvd", t) if restart else []
        self._steel_frames = read_pvd(self.outdir / "steel.pvd", t) if restart else []

    def write_fields(self) -> None:
        s = self.solver
        if self._xdmf is not None:
            n = self._u3.x.array.size // 3
            self._u3.x.array[:] = s._snapshot.q[:n, :3].reshape(-1)
            self._t3.x.array[:] = s._snapshot.q[:n, 3:].reshape(-1)
            self._xdmf.write([self._u3, self._t3], s.report_time)
        if self.cfg.get("output", {}).get("facets", True):
            self._write_facets()
        if self.bars is not None:
            self._write_steel()

    def _write_facets(self) -> None:
        s, f = self.solver, self.part.facets
        st = s.state
        m = self.material
        damage = facet_damage(st.strain, st.stress, m.normal_modulus, m.shear_normal_coupling)
        parts = self.comm.gather((f.global_row, f.vertices, st.crack_opening, damage, st.stress,
                                  st.dissipated_energy), root=0)
        if self.comm.rank != 0:
            return
        rows = np.concatenate([p[0] for p in parts])
        order = np.argsort(rows)
        cat = [np.concatenate([p[k] for p in parts])[order] for k in range(1, 6)]
        k = len(self._facet_frames)
        d = self.outdir / "facets"
        d.mkdir(parents=True, exist_ok=True)
        name = f"facets_{k:05d}.vtu"
        write_facets_vtu(d / name, cat[0], {"crack_opening_mm": cat[1], "damage": cat[2], "stress_MPa": cat[3],
                                            "dissipated_energy_Nmm": cat[4]})
        self._facet_frames.append((s.report_time, f"facets/{name}"))
        write_pvd(self.outdir / "facets.pvd", self._facet_frames)

    def _write_steel(self) -> None:
        if self.comm.rank != 0:
            return
        frames = self._steel_frames
        d = self.outdir / "steel"
        d.mkdir(parents=True, exist_ok=True)
        name = f"steel_{len(frames):05d}.vtu"
        self.bars.write_vtu(d / name)
        frames.append((self.solver.report_time, f"steel/{name}"))
        write_pvd(self.outdir / "steel.pvd", frames)

    def close_fields(self) -> None:
        self._xdmf = None

    # ------------------------------------------------------------------ plot / run.json
    def plot(self) -> None:
        if self.comm.rank != 0 or not self.rows:
            return

        plot_history_columns(self.outdir / "load_displacement.png", self.columns, self.rows,
                             self.cfg.get("output", {}).get("plot", {}), self._default_plot_keys(),
                             self.cfg.get("title", "hcg_fe2 discrete LDPM"))

    def _default_plot_keys(self):
        for b in self.cfg["bc"]:
            for k in DOF_KEYS:
                if isinstance(b.get(k), dict):
                    force = {"ux": "Fx_N", "uy": "Fy_N", "uz": "Fz_N", "rx": "Mx_Nmm", "ry": "My_Nmm", "rz": "Mz_Nmm"}[k]
                    return f"{b['set']}.{k}_mm" if k[0] == "u" else f"{b['set']}.{k}_rad", f"{b['set']}.{force}"
        name = next(iter(self.sets))
        return "time_s", f"{name}.ux_mm"

    def run_info(self) -> dict:
        """The discrete entries of run.json (the lifecycle adds config, status, seeds, wall time, versions)."""
        s = self.solver
        return {"specimen": self.specimen_info, "material": self.material.to_dict(),
                "ranks": self.comm.size, "time_step_s": s.dt, "stable_time_step_s": s.stable.dt_critical,
                "stable_step_governing_node": s.stable.node, "steps": s.step_count, "time_s": s.time,
                "setup_time_s": self.setup_time,
                "final_energy_error": self.rows[-1][-1] if self.rows else None}


def run(cfg: dict, outdir, comm=None, restart: bool = False, max_steps: int | None = None) -> RunSummary:
    """Run a validated configuration (collective); ``restart`` continues from the checkpoint.

    Args:
        cfg: output of :func:`resolve_config`.
        outdir: output folder (created).
        comm: MPI communicator (default COMM_WORLD).
        restart: continue from ``outdir/checkpoint``.
        max_steps: stop after this many steps in total (testing of restarts), default: duration.
    """
    from mpi4py import MPI

    comm = MPI.COMM_WORLD if comm is None else comm
    check_max_steps(max_steps)
    lc = RunLifecycle("run", cfg, outdir, comm, checkpoint_every=int(cfg.get("output", {}).get("checkpoint_every", 0)),
                      checkpoint_at_end=False, kind="discrete")
    r = DiscreteRun(cfg, comm, lc.outdir)
    s = r.solver
    r.lifecycle, lc.history = lc, r.history
    lc.progress = Progress(r.n_steps, r.progress_every, "step", root=comm.rank == 0)
    log.info("%d ranks, %d facets, Δt = %.4e s (stable bound %.4e s), %d steps", comm.size,
             comm.allreduce(r.part.facets.n_facets), s.dt, s.stable.dt_critical, r.n_steps)
    outcome = lc.run(r, restart=restart, max_steps=max_steps)
    if r.fields_every and s.step_count % r.fields_every != 0:
        r.write_fields()
    r.close_fields()
    wall = lc.wall_time
    lc.write_run_json(r.run_info(), outcome=outcome, seeds={"specimen": r.specimen_info.get("seed")}, wall_time=wall)
    if s.step_count >= r.n_steps:
        r.plot()
    err = r.rows[-1][-1] if r.rows else 0.0
    return RunSummary(outdir=lc.outdir, steps=s.step_count, time=s.time, time_step=s.dt, wall_time=wall,
                      energy_error=err, history_rows=len(r.rows))


def read_history(path) -> dict:
    """Read ``history.csv`` into {column: array}."""
    return read_history_csv(path)


def cmd_run(args) -> int:
    """``hcg-fe2 run``: resolve, run (or restart) and print the summary (collective)."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    outdir, cfg = prepare_run_folder(args, resolve_config, "run", comm)
    summary = run(cfg, outdir, comm, restart=bool(args.restart), max_steps=args.max_steps)
    if comm.rank == 0:
        print(f"steps: {summary.steps}\ntime: {summary.time:.6e} s (Δt = {summary.time_step:.4e} s)\n"
              f"energy error: {summary.energy_error:.3e}\nwall time: {summary.wall_time:.1f} s\n"
              f"outputs: {summary.outdir}/history.csv, run.json, load_displacement.png, fields.xdmf, facets.pvd")
    return 0


def add_cli(subparsers) -> None:
    """Register ``run`` on the ``hcg-fe2`` subparsers."""
    add_run_command(subparsers, "run", "run a discrete LDPM test from a TOML configuration (mpirun-able)", cmd_run,
                    example="solver.duration=0.001", restartable=True)
