# SPDX-License-Identifier: MIT
"""Boundary conditions of the discrete solver: node sets, loading histories, prescribed DOFs.

Owns the geometric selection of node sets (plane, box, cylinder surface, nearest point, node
ids, surface nodes, Python predicate) on the rank-local nodes, the loading histories of time
(velocity ramps, force ramps with release) and the resolution of prescriptions into per-DOF
arrays. Selections are made on reference coordinates and are collective where they need a
global value (``"max"``/``"min"`` planes, nearest node), so they do not depend on the number of
ranks. Does not own the time stepping (``explicit``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.errors import InputError

DOF_INDEX = {"ux": 0, "uy": 1, "uz": 2, "rx": 3, "ry": 4, "rz": 5}
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


# ----------------------------------------------------------------------------------------------
# loading histories
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Constant:
    """A constant prescribed value (displacement mm / rotation rad, or force N)."""

    value: float = 0.0

    def value_at(self, t: float) -> float:
        return self.value

    def rate_at(self, t: float) -> float:
        return 0.0

    def describe(self) -> dict:
        return {"type": "constant", "value": self.value}


@dataclass(frozen=True)
class VelocityRamp:
    """Displacement driven at ``velocity`` (mm/s or rad/s), reached linearly over ``ramp_time`` (s).

    u(t) = v t²/(2 t_r) for t < t_r, then v (t − t_r/2); constant acceleration v/t_r in the ramp.
    """

    velocity: float
    ramp_time: float = 0.0

    def __post_init__(self):
        if not math.isfinite(self.velocity):
            raise InputError(f"velocity = {self.velocity!r} must be finite")
        if not (self.ramp_time >= 0.0):
            raise InputError(f"ramp_time = {self.ramp_time!r} must be >= 0 s")

    def value_at(self, t: float) -> float:
        tr = self.ramp_time
        if t <= 0.0:
            return 0.0
        if t < tr:
            return self.velocity * t * t / (2.0 * tr)
        return self.velocity * (t - 0.5 * tr)

    def rate_at(self, t: float) -> float:
        if t <= 0.0:
            return 0.0
        if t < self.ramp_time:
            return self.velocity * t / self.ramp_time
        return self.velocity

    def describe(self) -> dict:
        return {"type": "velocity_ramp", "velocity": self.velocity, "ramp_time": self.ramp_time}


@dataclass(frozen=True)
class RampRelease:
    """A value ramped linearly to ``peak`` over ``ramp_time``, then released linearly to 0 over
    ``release_time`` (s), 0 afterwards — e.g. the 50 N pulse of the free-vibration benchmark."""

    peak: float
    ramp_time: float
    release_time: float = 0.0

    def __post_init__(self):
        if not self.ramp_time > 0.0:
            raise InputError(f"ramp_time = {self.ramp_time!r} must be > 0 s")
        if not self.release_time >= 0.0:
            raise InputError(f"release_time = {self.release_time!r} must be >= 0 s")

    def value_at(self, t: float) -> float:
        if t <= 0.0:
            return 0.0
        if t < self.ramp_time:
            return self.peak * t / self.ramp_time
        if t < self.ramp_time + self.release_time:
            return self.peak * (1.0 - (t - self.ramp_time) / self.release_time)
        return 0.0

    def rate_at(self, t: float) -> float:
        if 0.0 < t < self.ramp_time:
            return self.peak / self.ramp_time
        if self.ramp_time <= t < self.ramp_time + self.release_time:
            return -self.peak / self.release_time
        return 0.0

    def describe(self) -> dict:
        return {"type": "ramp_release", "peak": self.peak, "ramp_time": self.ramp_time,
                "release_time": self.release_time}


@dataclass(frozen=True)
class SmoothRamp:
    """A value brought from 0 to ``value`` over ``ramp_time`` (s) with zero rate at both ends,
    then held: u(t) = U (τ − sin(2πτ)/(2π)), τ = t/t_r — the usual quasi-static ramp of explicit
    dynamics (no velocity jump at the start or at the hold)."""

    value: float
    ramp_time: float

    def __post_init__(self):
        if not math.isfinite(self.value):
            raise InputError(f"value = {self.value!r} must be finite")
        if not self.ramp_time > 0.0:
            raise InputError(f"ramp_time = {self.ramp_time!r} must be > 0 s")

    def value_at(self, t: float) -> float:
        if t <= 0.0:
            return 0.0
        if t >= self.ramp_time:
            return self.value
        tau = t / self.ramp_time
        return self.value * (tau - math.sin(2.0 * math.pi * tau) / (2.0 * math.pi))

    def rate_at(self, t: float) -> float:
        if not 0.0 < t < self.ramp_time:
            return 0.0
        return self.value / self.ramp_time * (1.0 - math.cos(2.0 * math.pi * t / self.ramp_time))

    def describe(self) -> dict:
        return {"type": "smooth_ramp", "value": self.value, "ramp_time": self.ramp_time}


def make_history(spec) -> object:
    """Build a history from a number (constant) or a dict ``{"type": ..., ...}``."""
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        if not math.isfinite(spec):
            raise InputError(f"loading value = {spec!r} must be finite")
        return Constant(float(spec))
    if not isinstance(spec, dict) or "type" not in spec:
        raise InputError(f"loading {spec!r} must be a number or a table with a 'type' "
                         "(constant, velocity_ramp, ramp_release, smooth_ramp)")
    kind = spec["type"]
    args = {}
    for k, v in spec.items():
        if k == "type":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"loading {spec!r}: {k} = {v!r} must be a finite number")
        args[k] = float(v)
    classes = {"constant": Constant, "velocity_ramp": VelocityRamp, "ramp_release": RampRelease,
               "smooth_ramp": SmoothRamp}
    if kind not in classes:
        raise InputError(f"loading type = {kind!r} is unknown; allowed: {', '.join(classes)}")
    try:
        return classes[kind](**args)
    except TypeError as err:
        raise InputError(f"loading {spec!r}: {err}") from None


# ----------------------------------------------------------------------------------------------
# node sets
# ----------------------------------------------------------------------------------------------

SELECTORS = ("plane", "box", "cylinder_surface", "nearest", "nodes", "surface", "all", "predicate")


def select_nodes(part, spec) -> np.ndarray:
    """Local boolean mask of the nodes of a set (collective).

    Args:
        part: :class:`~hcg_fe2.discrete.partition.LocalPart`.
        spec: one of
            ``{"plane": "z", "value": 200.0 | "max" | "min", "tolerance": 1e-6}``;
            ``{"box": [[x0, y0, z0], [x1, y1, z1]]}``;
            ``{"cylinder_surface": {"axis": "z", "center": [0, 0], "radius": 50.0}, "tolerance": 1e-3}``;
            ``{"nearest": [x, y, z]}`` (the one node closest to the point, ties → lowest id);
            ``{"nodes": [ids]}`` (specimen node ids); ``{"surface": true}`` (zero-radius nodes);
            ``{"all": true}``; ``{"predicate": callable(x (n,3)) -> bool (n,)}``.
            Optional ``"surface_only": true`` restricts any selection to surface nodes.
    """
    from mpi4py import MPI

    if not isinstance(spec, dict):
        raise InputError(f"node set {spec!r} must be a table")
    keys = [k for k in spec if k in SELECTORS]
    if len(keys) != 1:
        raise InputError(f"node set {spec!r} must have exactly one of: {', '.join(SELECTORS)}")
    kind = keys[0]
    allowed = {kind, "tolerance", "surface_only", "value"}
    unknown = set(spec) - allowed
    if unknown:
        raise InputError(f"node set {spec!r}: unknown key(s) {', '.join(sorted(unknown))}; "
                         f"allowed with {kind!r}: {', '.join(sorted(allowed))}")
    x = part.x0
    comm = part.comm
    tol = float(spec.get("tolerance", 1e-6))
    if kind == "plane":
        axis = spec["plane"]
        if axis not in AXIS_INDEX:
            raise InputError(f"plane = {axis!r} must be one of x, y, z")
        k = AXIS_INDEX[axis]
        value = spec.get("value")
        if value in ("max", "min"):
            local = x[: part.n_owned_nodes, k]
            if value == "max":
                value = comm.allreduce(float(local.max()) if local.size else -np.inf, op=MPI.MAX)
            else:
                value = comm.allreduce(float(local.min()) if local.size else np.inf, op=MPI.MIN)
        elif value is None:
            raise InputError(f"plane node set {spec!r} needs a 'value' (mm, 'max' or 'min')")
        mask = np.abs(x[:, k] - float(value)) <= tol
    elif kind == "box":
        lo, hi = (np.asarray(b, dtype=float) for b in spec["box"])
        mask = np.all((x >= lo - tol) & (x <= hi + tol), axis=1)
    elif kind == "cylinder_surface":
        c = spec["cylinder_surface"]
        k = AXIS_INDEX[c.get("axis", "z")]
        others = [i for i in range(3) if i != k]
        center = np.asarray(c.get("center", [0.0, 0.0]), dtype=float)
        r = np.hypot(x[:, others[0]] - center[0], x[:, others[1]] - center[1])
        mask = np.abs(r - float(c["radius"])) <= tol
    elif kind == "nearest":
        p = np.asarray(spec["nearest"], dtype=float)
        own = slice(0, part.n_owned_nodes)
        d = np.linalg.norm(x[own] - p, axis=1)
        if d.size:
            i = int(np.argmin(d))
            best = (float(d[i]), int(part.node_original[i]))
        else:
            best = (np.inf, -1)
        best = min(comm.allgather(best))
        mask = part.node_original == best[1]
    elif kind == "nodes":
        mask = np.isin(part.node_original, np.asarray(spec["nodes"], dtype=np.int64))
    elif kind == "surface":
        mask = part.diameters == 0.0
    elif kind == "all":
        mask = np.ones(part.n_local_nodes, dtype=bool)
    else:
        fn = spec["predicate"]
        if not callable(fn):
            raise InputError("predicate node sets take a Python callable (API use only)")
        mask = np.asarray(fn(x), dtype=bool)
    if spec.get("surface_only", False):
        mask &= part.diameters == 0.0
    return mask


@dataclass
class NodeSet:
    """A named node set: local mask and global size."""

    name: str
    mask: np.ndarray
    n_global: int


def make_node_set(part, name: str, spec) -> NodeSet:
    """Select a node set and refuse an empty one (collective)."""
    from mpi4py import MPI

    mask = select_nodes(part, spec)
    n = part.comm.allreduce(int(np.count_nonzero(mask[: part.n_owned_nodes])), op=MPI.SUM)
    if n == 0:
        raise InputError(f"node set {name!r} ({spec!r}) selects no node")
    return NodeSet(name=name, mask=mask, n_global=n)


@dataclass
class Prescription:
    """Prescribed DOFs of one node set: {dof index: history}."""

    node_set: NodeSet
    dofs: dict = field(default_factory=dict)


@dataclass
class PointLoad:
    """Nodal forces/moments on a node set: {dof index: history (N or N·mm per node)}."""

    node_set: NodeSet
    dofs: dict = field(default_factory=dict)


def parse_dofs(spec: dict, what: str) -> dict:
    """{"ux": history-spec, ...} → {0: history, ...} with clear errors."""
    out = {}
    for key, value in spec.items():
        if key not in DOF_INDEX:
            raise InputError(f"{what}: DOF {key!r} is unknown; allowed: {', '.join(DOF_INDEX)}")
        out[DOF_INDEX[key]] = make_history(value)
    if not out:
        raise InputError(f"{what}: no DOF given (allowed: {', '.join(DOF_INDEX)})")
    return out


class DofTable:
    """Per-DOF resolution of prescriptions and point loads on the local nodes.

    ``prescribed`` (n_local, 6) bool; ``history_id`` (n_local, 6) int index into ``histories``
    (−1 = free). Two sets prescribing the same DOF of a node with different histories is an
    error (raised collectively).
    """

    def __init__(self, part, prescriptions: list[Prescription], loads: list[PointLoad]):
        from mpi4py import MPI

        n = part.n_local_nodes
        self.histories: list = []
        self.history_id = np.full((n, 6), -1, dtype=np.int64)
        conflict = None
        for p in prescriptions:
            for dof, hist in p.dofs.items():
                hid = self._register(hist)
                rows = np.nonzero(p.node_set.mask)[0]
                taken = self.history_id[rows, dof]
                clash = (taken >= 0) & (taken != hid)
                if np.any(clash) and conflict is None:
                    conflict = (p.node_set.name, dof)
                self.history_id[rows, dof] = hid
        conflicts = part.comm.allgather(conflict)
        conflicts = [c for c in conflicts if c is not None]
        if conflicts:
            name, dof = conflicts[0]
            raise InputError(f"node set {name!r} prescribes DOF {list(DOF_INDEX)[dof]} already prescribed "
                             "differently by another set; make the sets disjoint or the prescriptions equal")
        self.prescribed = self.history_id >= 0
        self.load_id = np.full((n, 6), -1, dtype=np.int64)
        for ld in loads:
            for dof, hist in ld.dofs.items():
                hid = self._register(hist)
                self.load_id[ld.node_set.mask, dof] = hid
        clash = self.prescribed & (self.load_id >= 0)
        if part.comm.allreduce(int(np.count_nonzero(clash)), op=MPI.SUM):
            raise InputError("a point load acts on a prescribed DOF; loads must act on free DOFs")
        self.n_histories = len(self.histories)

    def _register(self, hist) -> int:
        for i, h in enumerate(self.histories):
            if h == hist:
                return i
        self.histories.append(hist)
        return len(self.histories) - 1

    def values(self, t: float) -> np.ndarray:
        """(n_histories,) history values at time t."""
        return np.array([h.value_at(t) for h in self.histories], dtype=float)

    def prescribed_values(self, t: float) -> np.ndarray:
        """(n_local, 6) prescribed displacement/rotation at t (0 where free)."""
        vals = np.append(self.values(t), 0.0)
        return np.where(self.prescribed, vals[self.history_id], 0.0)

    def external_forces(self, t: float) -> np.ndarray:
        """(n_local, 6) point loads at t (N, N·mm)."""
        vals = np.append(self.values(t), 0.0)
        return np.where(self.load_id >= 0, vals[self.load_id], 0.0)
