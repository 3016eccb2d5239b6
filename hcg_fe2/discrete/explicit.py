# SPDX-License-Identifier: MIT
"""Explicit central-difference (leap-frog) dynamics of a distributed LDPM specimen
(docs/explicit_dynamics.md).

Owns the time stepping: prescribed kinematics, facet strains and the facet law on the owned
cells, internal forces assembled through the DOLFINx ghost scatter, lumped-mass update with
optional mass-proportional damping, the automatic stable time step, reactions of node sets and
the energy balance. Does not own output, configuration or checkpoint files (``run``).

Scheme (per step n → n+1, all local nodes incl. ghosts are updated identically on every rank,
so only the force assembly communicates)::

    q^n prescribed where constrained;  ε_V, ε, σ = law(ε; committed state);  f_int^n
    a^n = M⁻¹(f_ext^n − f_int^n) − c v^{n−½}
    v^{n+½} = v^{n−½} + Δt a^n   (constrained DOFs: v = (g(t^{n+1}) − g(t^n))/Δt)
    q^{n+1} = q^n + Δt v^{n+½}

Reaction of a constrained DOF (force exerted by the support on the specimen, N or N·mm):
R^n = f_int^n − f_ext^n + M (v^{n+½} − v^{n−½})/Δt. Energies: internal work W_int = Σ facet
work; kinetic K^n = ½ v^n·M v^n with v^n = ½(v^{n−½} + v^{n+½}); external work W_ext by point
loads and reactions (trapezoidal in time); damping work W_damp; balance error
|W_ext − W_int − K − W_damp| / max(|W_ext|, |W_int| + K).

Attachments (steel bars, contact plates) couple to the LDPM nodes through the small
:class:`Attachment` protocol: they add lumped mass and Gershgorin row sums before the step is
chosen, add their nodal forces to the rank-local force buffer before the ghost scatter, may
integrate DOFs of their own (bar rotations) and report named energies, history columns and
checkpoint arrays. Their energies enter the balance: W_ext includes the work of driven plates,
W_int the steel and contact work, K the kinetic energy of their own DOFs.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.ldpm.facet_law import FacetState, update
from hcg_fe2.ldpm.forces import elastic_stiffness_row_sums, scatter_internal_forces, stable_time_step
from hcg_fe2.ldpm.kinematics import facet_strains, tet_volumetric_strain

log = logging.getLogger(__name__)


@dataclass
class Energies:
    """Global energies at the current step, N·mm (= mJ)."""

    external_work: float
    internal_work: float
    kinetic: float
    damping_work: float
    dissipated: float

    @property
    def balance_error(self) -> float:
        """|W_ext − W_int − K − W_damp| relative to the energy scale (0 before any work)."""
        scale = max(abs(self.external_work), abs(self.internal_work) + self.kinetic, 1e-300)
        resid = self.external_work - self.internal_work - self.kinetic - self.damping_work
        return abs(resid) / scale if scale > 1e-300 else 0.0


@dataclass
class AttachmentEnergies:
    """Rank-local energies of an attachment, N·mm (each contribution counted on one rank only).

    ``external_work``: work done on the system by driven parts (e.g. a loading plate);
    ``internal_work``: work of the attachment's internal forces (steel, penalty springs, friction),
    dissipated part included; ``kinetic``: kinetic energy of DOFs the attachment integrates itself;
    ``dissipated``: the irreversible part of ``internal_work`` (plastic work, friction).
    """

    external_work: float = 0.0
    internal_work: float = 0.0
    kinetic: float = 0.0
    dissipated: float = 0.0


class Attachment:
    """Protocol (base class with no-op defaults) of a component coupled to the LDPM nodes.

    Call order per step of :class:`ExplicitSolver`: after the nodal displacements q^{n} are set,
    :meth:`add_forces` adds the attachment's internal forces (sign of f_int) to the rank-local
    buffer; after the LDPM velocities are updated, :meth:`advance` integrates the attachment's
    own DOFs over Δt. Every contribution to a rank-local buffer is added on exactly one rank
    (the solver's ghost scatter sums them), except :meth:`nodal_mass`, which must be equal on
    every rank that holds the node (owned or ghost).
    """

    name = "attachment"

    def bind(self, solver: "ExplicitSolver") -> None:
        """Called once by the solver before masses and the time step are set up."""

    def nodal_mass(self) -> np.ndarray | None:
        """(n_local, 6) lumped mass/inertia added to the LDPM nodes, or None."""
        return None

    def stiffness_rows(self) -> np.ndarray | None:
        """(n_local, 6) rank-local contributions to the Gershgorin row sums, or None."""
        return None

    def stable_time_step(self, dt_ldpm: float) -> float:
        """Stable step of the attachment's own DOFs alone, s (inf if it has none; collective).

        ``dt_ldpm`` is the Gershgorin bound of the LDPM nodes (attachment rows included), so an
        attachment may scale its own inertia to stay above it and report the factor.
        """
        return np.inf

    def add_forces(self, time: float, u: np.ndarray, theta: np.ndarray, out: np.ndarray) -> None:
        """Add internal forces at time t (the state of q^n) to ``out`` (n_local, 6)."""

    def advance(self, dt: float, damping: float) -> None:
        """Leap-frog update of the attachment's own DOFs from the forces of the last
        :meth:`add_forces` (called before :meth:`energies` of the same step, so the kinetic
        energy at t^n can use ½(v^{n−½} + v^{n+½}))."""

    def energies(self) -> AttachmentEnergies:
        """Rank-local energies at the time of the last :meth:`add_forces` call."""
        return AttachmentEnergies()

    def history(self) -> dict:
        """{column name with unit: global value} at the last :meth:`add_forces` (collective)."""
        return {}

    def checkpoint(self) -> dict:
        """{name: array} of the state, partition independent (collective; used on rank 0)."""
        return {}

    def restore(self, arrays: dict) -> None:
        """Restore the state written by :meth:`checkpoint` (every rank receives the arrays)."""


class ExplicitSolver:
    """Leap-frog solver on a :class:`~hcg_fe2.discrete.partition.LocalPart`.

    Args:
        part: the distributed specimen.
        material: :class:`~hcg_fe2.ldpm.material.FacetMaterial`.
        dofs: :class:`~hcg_fe2.discrete.boundary.DofTable` (prescriptions and point loads).
        node_sets: {name: NodeSet} whose reactions are reported.
        time_step: Δt in s, or None for ``time_step_factor`` × the Gershgorin stable step.
        time_step_factor: safety factor in (0, 1] on the stable step.
        damping: mass-proportional damping coefficient c ≥ 0, 1/s (translations and rotations).
        density_scaling: mass-scaling factor ≥ 1 applied to all masses and inertias.
        attachments: :class:`Attachment` objects (steel bars, contact plates).
    """

    def __init__(self, part, material, dofs, node_sets: dict, *, time_step: float | None = None,
                 time_step_factor: float = 0.9, damping: float = 0.0, density_scaling: float = 1.0,
                 attachments=()):
        if not 0.0 < time_step_factor <= 1.0:
            raise InputError(f"time_step_factor = {time_step_factor!r} must lie in (0, 1]")
        if not damping >= 0.0:
            raise InputError(f"damping = {damping!r} must be >= 0 (1/s)")
        require_positive("density_scaling", density_scaling)
        self.part = part
        self.material = material
        self.params = material.to_array()
        self.dofs = dofs
        self.node_sets = node_sets
        self.damping = float(damping)
        self.comm = part.comm
        n = part.n_local_nodes
        f = part.facets
        self.n_owned = part.n_owned_nodes
        # material density differs from the specimen's? masses scale with it
        rho_ratio = material.density / self._specimen_density()
        self.mass = np.zeros((n, 6))
        self.mass[:, :3] = (part.mass * rho_ratio * density_scaling)[:, None]
        self.mass[:, 3:] = part.rotational_inertia * rho_ratio * density_scaling
        self.density_scaling = float(density_scaling)
        self.attachments = list(attachments)
        for a in self.attachments:
            a.bind(self)
            extra = a.nodal_mass()
            if extra is not None:
                self.mass += extra * density_scaling
        if np.any(self.mass <= 0.0):
            raise InputError("a node has zero mass or inertia (isolated node?)")
        self.tet_points = np.ascontiguousarray(part.x0[part.tets_local])
        self.u = np.zeros((n, 3))
        self.theta = np.zeros((n, 3))
        self.velocity = np.zeros((n, 6))          # v^{n−½}
        self.state = FacetState.zeros(f.n_facets)
        self._strain = np.zeros((f.n_facets, 3))
        self._eps_v_tet = np.zeros(part.tets_local.shape[0])
        self._local = np.zeros((n, 6))    # rank-local nodal forces (3) and moments (3)
        self._work = part.new_function("assembly_buffer")
        self.time = 0.0
        self.step_count = 0
        self._local_external = 0.0
        self._local_damping = 0.0
        self._previous_external = np.zeros((n, 6))    # f_ext + R at the previous step
        self._previous_q = np.zeros((n, 6))
        self.f_int = np.zeros((n, 6))
        self._snapshot = _Snapshot(time=0.0, external=0.0, damping=0.0, kinetic=0.0, internal=0.0,
                                   dissipated=0.0, q=np.zeros((n, 6)), reaction=np.zeros((n, 6)))
        self.stable = self._stable_step()
        self.dt = float(time_step) if time_step is not None else time_step_factor * self.stable.dt_critical
        if time_step is not None and not 0.0 < self.dt:
            raise InputError(f"time_step = {time_step!r} must be > 0 s")
        if self.dt > self.stable.dt_critical:
            log.warning("time step %.3e s exceeds the Gershgorin bound %.3e s (may be unstable)",
                        self.dt, self.stable.dt_critical)
        self._apply_prescribed(0.0)
        self._internal_forces()

    # ------------------------------------------------------------------ set-up helpers
    def _specimen_density(self) -> float:
        return float(self.part.density) if self.part.density else float(self.material.density)

    def _stable_step(self):
        """Gershgorin bound from facet-additive row sums assembled over ranks (collective)."""
        f = self.part.facets
        m = self.material
        e_normal = max(m.normal_modulus, m.normal_modulus * m.densification_ratio)
        e_t = m.shear_normal_coupling * m.normal_modulus
        local = elastic_stiffness_row_sums(f.area, f.length, f.normal, f.tangent_m, f.tangent_l, f.lever_a,
                                           f.lever_b, f.node_a, f.node_b, self.part.n_local_nodes, e_normal,
                                           e_t, method="facet")
        local6 = np.zeros((self.part.n_local_nodes, 6))
        local6[:] = local
        for a in self.attachments:
            extra = a.stiffness_rows()
            if extra is not None:
                local6 += extra
        rows = self.part.assemble(local6, self._work)
        own = slice(0, self.n_owned)
        if self.n_owned:
            st = stable_time_step(rows[own], self.mass[own, 0], self.mass[own, 3:], safety=1.0)
            best = (st.dt_critical, int(self.part.node_original[st.node]), st.dof)
        else:
            best = (np.inf, -1, -1)
        best = min(self.comm.allgather(best))
        dt_ldpm = best[0]
        for k, a in enumerate(self.attachments):
            dt_a = a.stable_time_step(dt_ldpm)
            if dt_a < best[0]:
                best = (dt_a, -1 - k, -1)
        return _StableStep(dt_critical=best[0], node=best[1], dof=best[2])

    # ------------------------------------------------------------------ mechanics
    def _apply_prescribed(self, t: float) -> None:
        g = self.dofs.prescribed_values(t)
        p = self.dofs.prescribed
        self.u[p[:, :3]] = g[:, :3][p[:, :3]]
        self.theta[p[:, 3:]] = g[:, 3:][p[:, 3:]]

    def _internal_forces(self) -> None:
        part, f = self.part, self.part.facets
        tet_volumetric_strain(self.tet_points, self.u, part.tets_local, part.tet_volume, self._eps_v_tet)
        facet_strains(self.u, self.theta, f.node_a, f.node_b, f.normal, f.tangent_m, f.tangent_l, f.lever_a,
                      f.lever_b, f.length, self._strain)
        eps_v = np.repeat(self._eps_v_tet, 12)  # facets are stored tet-major, 12 per owned cell
        update(self.params, self._strain, eps_v, f.length, f.area, self.state, self.state)
        scatter_internal_forces(self.state.stress, f.area, f.normal, f.tangent_m, f.tangent_l, f.lever_a,
                                f.lever_b, f.node_a, f.node_b, self._local[:, :3], self._local[:, 3:])
        for a in self.attachments:
            a.add_forces(self.time, self.u, self.theta, self._local)
        self.f_int = self.part.assemble(self._local, self._work)

    def q(self) -> np.ndarray:
        """(n_local, 6) current displacements and rotations."""
        return np.concatenate([self.u, self.theta], axis=1)

    def step(self) -> None:
        """Advance one time step Δt (t^n → t^{n+1}); records reactions and energies at t^n."""
        dt = self.dt
        t = self.time
        f_ext = self.dofs.external_forces(t)
        p = self.dofs.prescribed
        acc = (f_ext - self.f_int) / self.mass - self.damping * self.velocity
        v_new = self.velocity + dt * acc
        q = self.q()
        g_next = self.dofs.prescribed_values(t + dt)
        v_new[p] = (g_next[p] - q[p]) / dt
        # reactions at t^n with the discrete acceleration of the prescribed motion
        reaction = np.zeros_like(q)
        reaction[p] = (self.f_int - f_ext + self.mass * (v_new - self.velocity) / dt)[p]
        v_now = 0.5 * (self.velocity + v_new)
        own = slice(0, self.n_owned)
        # rank-local energy accumulators at t^n (reduced only when reported)
        external = f_ext + reaction
        self._local_external += float(np.sum((0.5 * (self._previous_external + external)
                                              * (q - self._previous_q))[own]))
        if self.damping > 0.0:
            # the scheme's damping impulse is c·M·v^{n−½}·Δt; its work against v^n closes the
            # discrete balance ½M(|v^{n+½}|² − |v^{n−½}|²) = Δt (f·v^n − c M v^{n−½}·v^n)
            # (prescribed DOFs take no damping force: their velocity is imposed)
            work = np.where(p, 0.0, self.mass * self.velocity * v_now)
            self._local_damping += self.damping * dt * float(np.sum(work[own]))
        for a in self.attachments:  # own DOFs to t^{n+1}: their kinetic energy at t^n is then known
            a.advance(dt, self.damping)
        extra = [a.energies() for a in self.attachments]
        self._snapshot = _Snapshot(
            time=t, external=self._local_external + sum(e.external_work for e in extra),
            damping=self._local_damping,
            kinetic=0.5 * float(np.sum((self.mass * v_now * v_now)[own])) + sum(e.kinetic for e in extra),
            internal=float(np.sum(self.state.internal_work)) + sum(e.internal_work for e in extra),
            dissipated=float(np.sum(self.state.dissipated_energy)) + sum(e.dissipated for e in extra),
            q=q, reaction=reaction)
        self._previous_external = external
        self._previous_q = q
        # leap-frog update
        self.velocity = v_new
        self.u += dt * v_new[:, :3]
        self.theta += dt * v_new[:, 3:]
        self.time = t + dt
        self.step_count += 1
        self._apply_prescribed(self.time)
        self._internal_forces()

    # ------------------------------------------------------------------ reporting
    @property
    def report_time(self) -> float:
        """Time t^n of the quantities reported (one step behind :attr:`time`), s."""
        return self._snapshot.time

    def energies(self) -> Energies:
        """Global energies at :attr:`report_time` (collective)."""
        s = self._snapshot
        tot = self.comm.allreduce(np.array([s.external, s.internal, s.kinetic, s.damping, s.dissipated]),
                                  op=MPI.SUM)
        return Energies(external_work=float(tot[0]), internal_work=float(tot[1]), kinetic=float(tot[2]),
                        damping_work=float(tot[3]), dissipated=float(tot[4]))

    def set_reactions(self, name: str) -> np.ndarray:
        """Σ reactions over a node set at :attr:`report_time` (6: N, N, N, N·mm, N·mm, N·mm)."""
        mask = self.node_sets[name].mask[: self.n_owned]
        local = self._snapshot.reaction[: self.n_owned][mask].sum(axis=0)
        return self.comm.allreduce(local, op=MPI.SUM)

    def set_displacement(self, name: str) -> np.ndarray:
        """Mean displacement/rotation (6: mm ×3, rad ×3) of a node set at :attr:`report_time`."""
        ns = self.node_sets[name]
        mask = ns.mask[: self.n_owned]
        local = self._snapshot.q[: self.n_owned][mask].sum(axis=0)
        return self.comm.allreduce(local, op=MPI.SUM) / ns.n_global


@dataclass
class _Snapshot:
    """Rank-local quantities at t^n recorded during a step."""

    time: float
    external: float
    damping: float
    kinetic: float
    internal: float
    dissipated: float
    q: np.ndarray
    reaction: np.ndarray


@dataclass
class _StableStep:
    dt_critical: float
    node: int
    dof: int
