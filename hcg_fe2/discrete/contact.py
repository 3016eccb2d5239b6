# SPDX-License-Identifier: MIT
"""Rigid loading/support plates in frictional penalty contact with the LDPM surface nodes.

Owns the plate description (:class:`RigidPlate`: a rectangular rigid face moved by a
prescribed translation history, or held fixed), its validation from ``[[plate]]`` tables
(:func:`plates_from_config`) and the coupling to the explicit solver (:class:`PlateContact`,
an :class:`~hcg_fe2.discrete.explicit.Attachment`): the choice of candidate nodes, the penalty
stiffness and its share of the stable time step, the plate force, work, history columns and a
partition-independent checkpoint. The contact law itself is the Numba kernel
:func:`hcg_fe2.ldpm.contact.contact_forces`. Equations and the choice of a rigid plate:
docs/contact.md.

Conventions: n points from the plate into the concrete; the reported plate force
``F = Σ f`` is the force of the plate on the concrete (N, the same sign as the reaction of a
prescribed-displacement node set in :class:`~hcg_fe2.discrete.explicit.ExplicitSolver`); the
plate's external work is the trapezoidal sum of F·Δd over the plate displacement d(t).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from hcg_fe2.discrete.boundary import Constant, parse_dofs
from hcg_fe2.discrete.explicit import Attachment, AttachmentEnergies
from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.ldpm.contact import ContactState, contact_forces, contact_stiffness_rows
from hcg_fe2.ldpm.forces import elastic_stiffness_row_sums

#: Default ratio k_n / (translational Gershgorin row sum of the node); see docs/contact.md, 'Penalty stiffness and the time step'.
DEFAULT_PENALTY_FACTOR = 1.0
#: Default Coulomb friction coefficient steel on concrete.
DEFAULT_FRICTION = 0.5
#: Default capture distance (and footprint margin) of the candidate nodes, mm.
DEFAULT_CAPTURE_DISTANCE = 1.0
#: A candidate node deeper than this behind the face at t = 0 is an input error, mm.
INITIAL_OVERLAP_TOLERANCE = 1e-6

#: Keys of a ``[[plate]]`` table (for configuration schemas).
PLATE_KEYS = ("name", "centre", "normal", "size", "friction", "penalty_factor", "tangential_penalty_ratio",
              "capture_distance", "ux", "uy", "uz")

_AXES = {"x": 0, "y": 1, "z": 2}


def plane_axes(normal) -> tuple[np.ndarray, np.ndarray]:
    """In-plane unit axes (a1, a2) of a face with unit normal n.

    a1 is the projection onto the face of the global axis least aligned with n (ties → x before
    y before z), a2 = n × a1. For ±z faces (a1, a2) = (x, ±y), for ±x (y, ±z), for ±y (x, ∓z).
    """
    n = np.asarray(normal, dtype=float)
    k = int(np.argmin(np.abs(n)))
    e = np.zeros(3)
    e[k] = 1.0
    a1 = e - (e @ n) * n
    a1 /= np.linalg.norm(a1)
    a2 = np.cross(n, a1)
    return a1, a2 / np.linalg.norm(a2)


@dataclass(frozen=True)
class RigidPlate:
    """A rigid rectangular plate face in contact with the specimen.

    Attributes:
        name: plate name (history column prefix).
        centre: (3,) centre of the contact face at t = 0, mm.
        normal: (3,) unit normal of the face pointing from the plate into the concrete.
        half_size: (2,) half sizes of the rectangle along :attr:`axes` (a1, a2), mm.
        motion: {component 0, 1, 2: loading history} of the plate translation (mm); missing
            components are held at 0 (a fixed support is ``{}``).
        friction: Coulomb coefficient μ ≥ 0.
        penalty_factor: k_n / (the node's translational Gershgorin row sum), > 0.
        tangential_penalty_ratio: k_t / k_n, > 0.
        capture_distance: candidate nodes lie within this distance of the face plane and of the
            footprint, mm, > 0.
    """

    name: str
    centre: tuple
    normal: tuple
    half_size: tuple
    motion: dict = field(default_factory=dict)
    friction: float = DEFAULT_FRICTION
    penalty_factor: float = DEFAULT_PENALTY_FACTOR
    tangential_penalty_ratio: float = 1.0
    capture_distance: float = DEFAULT_CAPTURE_DISTANCE

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "." in self.name or "," in self.name:
            raise InputError(f"plate name = {self.name!r} must be a non-empty string without '.' or ','")
        c = np.asarray(self.centre, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InputError(f"plate {self.name}: centre = {self.centre!r} must be [x, y, z] in mm")
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or not np.linalg.norm(n) > 0.0:
            raise InputError(f"plate {self.name}: normal = {self.normal!r} must be a non-zero 3-vector")
        h = np.asarray(self.half_size, dtype=float)
        if h.shape != (2,) or not np.all(np.isfinite(h)) or not np.all(h > 0.0):
            raise InputError(f"plate {self.name}: half_size = {self.half_size!r} must be two sizes > 0 mm")
        object.__setattr__(self, "centre", tuple(float(v) for v in c))
        object.__setattr__(self, "normal", tuple(float(v) for v in n / np.linalg.norm(n)))
        object.__setattr__(self, "half_size", tuple(float(v) for v in h))
        for k in self.motion:
            if k not in (0, 1, 2):
                raise InputError(f"plate {self.name}: motion component {k!r} must be 0, 1 or 2 (ux, uy, uz)")
        if not (math.isfinite(self.friction) and self.friction >= 0.0):
            raise InputError(f"plate {self.name}: friction = {self.friction!r} must be finite and >= 0")
        require_positive(f"plate {self.name}: penalty_factor", self.penalty_factor)
        require_positive(f"plate {self.name}: tangential_penalty_ratio", self.tangential_penalty_ratio)
        require_positive(f"plate {self.name}: capture_distance", self.capture_distance, "mm")

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """In-plane unit axes (a1, a2), see :func:`plane_axes`."""
        return plane_axes(self.normal)

    def displacement(self, t: float) -> np.ndarray:
        """(3,) plate translation at time t, mm."""
        return np.array([self.motion.get(k, Constant(0.0)).value_at(t) for k in range(3)], dtype=float)


def _normal_from_config(value, where: str) -> tuple:
    if isinstance(value, str):
        v = value.strip().lower()
        if len(v) == 2 and v[0] in "+-" and v[1] in _AXES:
            n = [0.0, 0.0, 0.0]
            n[_AXES[v[1]]] = 1.0 if v[0] == "+" else -1.0
            return tuple(n)
        raise InputError(f"{where}.normal = {value!r} must be one of +x, -x, +y, -y, +z, -z or a vector [nx, ny, nz]")
    try:
        n = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        n = None
    if n is None or n.shape != (3,) or not np.all(np.isfinite(n)) or not np.linalg.norm(n) > 0.0:
        raise InputError(f"{where}.normal = {value!r} must be one of +x, -x, +y, -y, +z, -z or a non-zero vector "
                         "[nx, ny, nz]")
    return tuple(n / np.linalg.norm(n))


def _number(table, key, default, where, *, low=None, positive=False, unit=""):
    value = table.get(key, default)
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not math.isfinite(v) or (positive and not v > 0.0) or (low is not None and v < low):
        rng = "> 0" if positive else f">= {low}"
        raise InputError(f"{where}.{key} = {value!r} must be a finite number {rng}{(' ' + unit) if unit else ''}")
    return v


def plates_from_config(tables) -> list[RigidPlate]:
    """Validated plates from ``[[plate]]`` tables.

    Keys: ``name`` (string, unique), ``centre`` [x, y, z] mm (centre of the contact face),
    ``normal`` ("+x", "-x", "+y", "-y", "+z", "-z" or a vector; from the plate into the
    concrete), ``size`` [a, b] mm (full lengths along the in-plane axes a1, a2 of
    :func:`plane_axes`: x then y for a ±z face, y then z for ±x, x then z for ±y),
    ``friction`` μ ≥ 0 (default 0.5), ``penalty_factor`` > 0 (default 1),
    ``tangential_penalty_ratio`` k_t/k_n > 0 (default 1), ``capture_distance`` mm > 0
    (default 1), and the motion ``ux``, ``uy``, ``uz`` as in ``[[bc]]`` (a number or a loading
    table ``{type = "velocity_ramp", velocity = …, ramp_time = …}``; missing = held at 0).
    """
    if tables is None:
        return []
    if not isinstance(tables, (list, tuple)):
        raise InputError("plate must be an array of tables ([[plate]])")
    plates = []
    for i, table in enumerate(tables):
        where = f"plate[{i}]"
        if not isinstance(table, dict):
            raise InputError(f"{where} must be a table")
        unknown = sorted(set(table) - set(PLATE_KEYS))
        if unknown:
            raise InputError(f"unknown key {unknown[0]!r} in {where}; allowed: {', '.join(sorted(PLATE_KEYS))}")
        for key in ("name", "centre", "normal", "size"):
            if key not in table:
                raise InputError(f"{where} needs '{key}' (keys: name, centre [x, y, z] mm, normal, size [a, b] mm)")
        name = table["name"]
        if not isinstance(name, str) or not name or "." in name or "," in name:
            raise InputError(f"{where}.name = {name!r} must be a non-empty string without '.' or ','")
        where = f"plate {name!r}"
        try:
            centre = np.asarray(table["centre"], dtype=float)
        except (TypeError, ValueError):
            centre = np.zeros(0)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise InputError(f"{where}.centre = {table['centre']!r} must be [x, y, z] (finite, mm)")
        normal = _normal_from_config(table["normal"], where)
        try:
            size = np.asarray(table["size"], dtype=float)
        except (TypeError, ValueError):
            size = np.zeros(0)
        if size.shape != (2,) or not np.all(np.isfinite(size)) or not np.all(size > 0.0):
            raise InputError(f"{where}.size = {table['size']!r} must be [a, b] with a, b > 0 mm "
                             "(lengths along the face's in-plane axes)")
        motion_spec = {k: table[k] for k in ("ux", "uy", "uz") if k in table}
        motion = parse_dofs(motion_spec, f"{where} motion") if motion_spec else {}
        plates.append(RigidPlate(
            name=name, centre=tuple(centre), normal=normal, half_size=tuple(0.5 * size), motion=motion,
            friction=_number(table, "friction", DEFAULT_FRICTION, where, low=0.0),
            penalty_factor=_number(table, "penalty_factor", DEFAULT_PENALTY_FACTOR, where, positive=True),
            tangential_penalty_ratio=_number(table, "tangential_penalty_ratio", 1.0, where, positive=True),
            capture_distance=_number(table, "capture_distance", DEFAULT_CAPTURE_DISTANCE, where, positive=True,
                                     unit="mm")))
    names = [p.name for p in plates]
    for n in names:
        if names.count(n) > 1:
            raise InputError(f"plate name {n!r} is used twice; plate names must be unique")
    return plates


def translational_row_sums(solver) -> np.ndarray:
    """(n_local,) max over ux, uy, uz of the assembled facet Gershgorin row sums, N/mm (collective).

    The same facet bound as the solver's stable step (max(E0, Ed) normal, α E0 shear modulus).
    """
    part, m = solver.part, solver.material
    f = part.facets
    e_normal = max(m.normal_modulus, m.normal_modulus * m.densification_ratio)
    e_t = m.shear_normal_coupling * m.normal_modulus
    local = elastic_stiffness_row_sums(f.area, f.length, f.normal, f.tangent_m, f.tangent_l, f.lever_a,
                                       f.lever_b, f.node_a, f.node_b, part.n_local_nodes, e_normal, e_t,
                                       method="facet")
    rows = part.assemble(np.ascontiguousarray(local, dtype=float))
    return rows[:, :3].max(axis=1)


@dataclass
class _Record:
    """Rank-local plate quantities at one time level (for history and energies)."""

    time: float
    displacement: np.ndarray
    force: np.ndarray          # Σ of owned candidate forces, N
    n_contact: int
    max_penetration: float


class PlateContact(Attachment):
    """Penalty contact of one :class:`RigidPlate` with the specimen's surface nodes.

    Candidate nodes (chosen once, in :meth:`bind`): owned surface nodes (diameter 0) whose
    reference position lies within the footprint enlarged by ``capture_distance`` and within
    ``capture_distance`` of the face plane — a purely geometric choice on owned nodes, so the
    global set does not depend on the partition. Contact forces act on the node translations
    only; each candidate is handled on its owning rank.

    Penalty: k_n = penalty_factor × R, R = max translational Gershgorin row sum of the node
    (facets assembled over ranks), k_t = tangential_penalty_ratio × k_n. The rows are returned
    by :meth:`stiffness_rows`, so the solver's step includes them: a candidate node's own
    stable step shrinks by 1/√(1 + penalty_factor) (k_t = k_n), see docs/contact.md, 'Penalty stiffness and the time step'.
    """

    def __init__(self, plate: RigidPlate):
        if not isinstance(plate, RigidPlate):
            raise InputError(f"PlateContact needs a RigidPlate, got {type(plate).__name__}")
        self.plate = plate
        self.name = plate.name
        self._n = np.asarray(plate.normal, dtype=float)
        self._a1, self._a2 = plate.axes
        self._c = np.asarray(plate.centre, dtype=float)
        self._h = np.asarray(plate.half_size, dtype=float)
        self.bound = False

    # ------------------------------------------------------------------ set-up
    def bind(self, solver) -> None:
        part = solver.part
        self.part, self.comm = part, part.comm
        p = self.plate
        own = part.n_owned_nodes
        x0 = part.x0[:own]
        rel = x0 - self._c
        g0 = rel @ self._n
        cap = p.capture_distance
        # pairing fixed at set-up (small displacements): a node belongs to the footprint if its
        # reference position does. Testing the current position instead lets nodes on the
        # footprint's edge (e.g. a plate as wide as the beam) switch their penetrated spring on
        # and off as they vibrate sideways, which feeds energy in and goes unstable.
        edge = 1e-9 * max(float(np.max(self._h)), 1.0)
        cand = ((part.diameters[:own] == 0.0) & (np.abs(g0) <= cap)
                & (np.abs(rel @ self._a1) <= self._h[0] + edge) & (np.abs(rel @ self._a2) <= self._h[1] + edge))
        self.nodes = np.nonzero(cand)[0].astype(np.int64)
        self.node_ids = part.node_original[self.nodes]
        self.n_global = self.comm.allreduce(int(self.nodes.size), op=MPI.SUM)
        if self.n_global == 0:
            raise InputError(f"plate {p.name!r} captures no surface node within capture_distance = {cap} mm of its "
                             "face and footprint; check centre, normal and size")
        d0 = p.displacement(0.0)
        inside = ((np.abs((rel - d0) @ self._a1) <= self._h[0]) & (np.abs((rel - d0) @ self._a2) <= self._h[1]))
        gap0 = (rel - d0) @ self._n
        local_overlap = float(-gap0[cand & inside].min()) if np.any(cand & inside) else -np.inf
        overlap = self.comm.allreduce(local_overlap, op=MPI.MAX)
        if overlap > INITIAL_OVERLAP_TOLERANCE:
            raise InputError(f"plate {p.name!r} overlaps the specimen by {overlap:.6g} mm at t = 0 (allowed "
                             f"{INITIAL_OVERLAP_TOLERANCE} mm); move its centre to the specimen surface")
        rows = translational_row_sums(solver)
        self.k_n = p.penalty_factor * rows[self.nodes]
        self.k_t = p.tangential_penalty_ratio * self.k_n
        if np.any(~(self.k_n > 0.0)):
            raise InputError(f"plate {p.name!r}: a candidate node has no facet stiffness")
        # positions relative to the face centre, X − c + (u − d): the gap is then computed from
        # small numbers (round-off ~ ε|u| instead of ε|X|, which matters for penetrations of µm)
        self._rel0 = np.ascontiguousarray(part.x0[self.nodes] - self._c)
        self._origin = np.zeros(3)
        self._unbounded = np.full(2, np.inf)  # the footprint was applied when choosing the nodes
        self.state = ContactState.initial(self._rel0 - d0)
        self._n_local = part.n_local_nodes
        self._external = 0.0                     # rank-local trapezoidal Σ F·Δd
        self._previous = _Record(time=0.0, displacement=d0, force=np.zeros(3), n_contact=0, max_penetration=0.0)
        self._current = self._previous
        self._reported = self._previous
        self._advanced = False
        self.bound = True

    def stiffness_rows(self) -> np.ndarray:
        rows = np.zeros((self._n_local, 6))
        rows[self.nodes, :3] = contact_stiffness_rows(self._n, self.k_n, self.k_t)
        return rows

    # ------------------------------------------------------------------ mechanics
    def add_forces(self, time: float, u, theta, out) -> None:
        d = self.plate.displacement(time)
        x = self._rel0 + (u[self.nodes] - d)
        f = contact_forces(x, self._origin, self._n, self._a1, self._a2, self._unbounded, self.k_n, self.k_t,
                           self.plate.friction, self.state)
        out[self.nodes, :3] -= f                  # f_int sign; candidate rows are distinct
        force = f.sum(axis=0)
        prev = self._current
        self._external += 0.5 * float((prev.force + force) @ (d - prev.displacement))
        touching = self.state.normal_force > 0.0
        pen = float(-self.state.gap[touching].min()) if np.any(touching) else 0.0
        self._current = _Record(time=float(time), displacement=d, force=force,
                                n_contact=int(np.count_nonzero(touching)), max_penetration=pen)
        if not self._advanced:
            self._reported = self._current

    def advance(self, dt: float, damping: float) -> None:
        # called at t^n after add_forces(t^n): freeze what history() reports (the solver's report_time)
        self._reported = self._current
        self._advanced = True

    def energies(self) -> AttachmentEnergies:
        s = self.state
        friction = float(np.sum(s.friction_work))
        return AttachmentEnergies(external_work=self._external,
                                  internal_work=float(np.sum(s.penalty_energy)) + friction,
                                  kinetic=0.0, dissipated=friction)

    # ------------------------------------------------------------------ reporting
    def history(self) -> dict:
        """Plate displacement, force of the plate on the concrete, nodes in contact and the
        deepest penetration at the solver's report time (collective)."""
        r = self._reported
        force = self.comm.allreduce(r.force, op=MPI.SUM)
        count = self.comm.allreduce(r.n_contact, op=MPI.SUM)
        pen = self.comm.allreduce(r.max_penetration, op=MPI.MAX)
        n = self.name
        out = {f"{n}.u{c}_mm": float(r.displacement[k]) for k, c in enumerate("xyz")}
        out.update({f"{n}.F{c}_N": float(force[k]) for k, c in enumerate("xyz")})
        out[f"{n}.contact_nodes"] = int(count)
        out[f"{n}.max_penetration_mm"] = pen
        return out

    def plate_force(self) -> np.ndarray:
        """(3,) force of the plate on the concrete at the last :meth:`add_forces`, N (collective)."""
        return self.comm.allreduce(self._current.force, op=MPI.SUM)

    # ------------------------------------------------------------------ checkpoint
    _NODE_FIELDS = ("tangential_force", "relative_position", "normal_force", "gap", "friction_work",
                    "penalty_energy", "force")

    def checkpoint(self) -> dict:
        """Per-candidate state ordered by specimen node id, plus the global work and the two
        recorded time levels (every rank returns the same arrays; collective)."""
        gathered = self.comm.allgather((self.node_ids, {k: getattr(self.state, k) for k in self._NODE_FIELDS}))
        ids = np.concatenate([g[0] for g in gathered])
        order = np.argsort(ids, kind="stable")
        out = {"node_id": ids[order]}
        for k in self._NODE_FIELDS:
            out[k] = np.concatenate([g[1][k] for g in gathered])[order]
        external = self.comm.allreduce(self._external, op=MPI.SUM)
        out["external_work"] = np.array([external])
        # the current level is a function of the per-node state: summed in node-id order, so the
        # arrays do not depend on the partition; the reported level is reduced once
        cur = self._current
        out["current_record"] = np.concatenate([[cur.time], cur.displacement, out["force"].sum(axis=0), [0.0, 0.0]])
        rep = self._reported
        out["reported_record"] = np.concatenate([
            [rep.time], rep.displacement, self.comm.allreduce(rep.force, op=MPI.SUM),
            [self.comm.allreduce(rep.n_contact, op=MPI.SUM), self.comm.allreduce(rep.max_penetration, op=MPI.MAX)]])
        out["advanced"] = np.array([float(self._advanced)])
        return out

    def restore(self, arrays: dict) -> None:
        """Restore :meth:`checkpoint` arrays on any partition (every rank receives them)."""
        ids = np.asarray(arrays["node_id"], dtype=np.int64)
        if ids.size != self.n_global:
            raise InputError(f"plate {self.name!r}: the checkpoint has {ids.size} candidate nodes, this run "
                             f"{self.n_global}; keep the same specimen and plate")
        pos = np.searchsorted(ids, self.node_ids)
        if np.any(pos >= ids.size) or np.any(ids[np.minimum(pos, ids.size - 1)] != self.node_ids):
            raise InputError(f"plate {self.name!r}: the checkpoint's candidate nodes differ from this run's")
        for k in self._NODE_FIELDS:
            np.copyto(getattr(self.state, k), np.asarray(arrays[k], dtype=float)[pos])
        first = self.comm.rank == 0
        self._external = float(arrays["external_work"][0]) if first else 0.0
        # rank-local records: the force of the owned candidates (rebuilt from the per-node state
        # for the current level); global counts of the reported level are held by rank 0
        cur = np.asarray(arrays["current_record"], dtype=float)
        touching = self.state.normal_force > 0.0
        self._current = _Record(time=float(cur[0]), displacement=cur[1:4].copy(), force=self.state.force.sum(axis=0),
                                n_contact=int(np.count_nonzero(touching)),
                                max_penetration=float(-self.state.gap[touching].min()) if np.any(touching) else 0.0)
        rep = np.asarray(arrays["reported_record"], dtype=float)
        self._reported = _Record(time=float(rep[0]), displacement=rep[1:4].copy(),
                                 force=rep[4:7].copy() if first else np.zeros(3),
                                 n_contact=int(rep[7]) if first else 0, max_penetration=float(rep[8]))
        self._advanced = bool(arrays["advanced"][0])


def plate_attachments(tables) -> list:
    """One :class:`PlateContact` per validated ``[[plate]]`` table."""
    return [PlateContact(p) for p in plates_from_config(tables)]
