# SPDX-License-Identifier: MIT
"""Steel bars embedded in the distributed LDPM specimen (perfect bond), as an explicit-solver
:class:`~hcg_fe2.discrete.explicit.Attachment`.

Owns the coupling of the steel beam elements (``hcg_fe2.ldpm.steel``) to the concrete: every
bar node is tied to the tetrahedron that contains it by kinematic embedding — its translation
is u_b = Σ N_i u_i of the host tet's four LDPM nodes, its rotations are DOFs of its own — so the
bond needs no penalty stiffness and no extra time-step limit (docs/reinforcement.md,
"Perfect bond"). Does not own the element (``ldpm.steel``), the layouts
(``geometry.reinforcement``) or the time loop (``explicit``).

Parallel layout: the bar data (a few thousand nodes) is replicated on every rank. The rank that
owns a bar node's host tet computes u_b (all four tet nodes are local there) and one small
all-reduce per step gives every rank all u_b; every rank then evaluates all bar elements (the
same arithmetic everywhere, so the rotational DOFs stay identical on all ranks), and the
translational bar forces N_i f_b go into the rank-local force buffer on the host tet's rank
only, from where the solver's ghost scatter assembles them. The bar's translational mass is
lumped to the tet nodes with the same weights (row-sum lumping of Nᵀ m N).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from mpi4py import MPI

from hcg_fe2.discrete.explicit import Attachment, AttachmentEnergies
from hcg_fe2.errors import InputError
from hcg_fe2.geometry.reinforcement import BarMesh, bars_from_config, discretize, steel_properties
from hcg_fe2.io.vtk import write_vtu
from hcg_fe2.ldpm.embedding import locate_points
from hcg_fe2.ldpm.steel import (BarElements, FibreSection, SteelMaterial, SteelState, bar_forces, lumped_mass,
                                stiffness_row_sums)

log = logging.getLogger(__name__)

_STATE_FIELDS = ("strain", "fibre_stress", "fibre_plastic_strain", "fibre_hardening", "axial_force", "moments",
                 "shear_force", "internal_work", "plastic_work")


@dataclass
class BondData:
    """Host tetrahedra of the bar nodes (replicated on every rank).

    Attributes:
        host_tet: (nb,) specimen tet id.
        host_nodes: (nb, 4) specimen node ids of the host tet.
        weights: (nb, 4) barycentric coordinates N_i.
        snapped: number of bar nodes moved onto the mesh within the tolerance.
    """

    host_tet: np.ndarray
    host_nodes: np.ndarray
    weights: np.ndarray
    snapped: int


def locate_bars(specimen, bar_mesh: BarMesh, comm) -> BondData:
    """Host tets of all bar nodes, found on rank 0 and broadcast (collective)."""
    if comm.rank == 0:
        try:
            emb = locate_points(specimen.nodes, specimen.tets, bar_mesh.nodes, what="bar node")
            data = BondData(emb.tet, specimen.tets[emb.tet].astype(np.int64), emb.weights, int(emb.snapped.sum()))
        except InputError as e:
            data = e
    else:
        data = None
    data = comm.bcast(data, root=0)
    if isinstance(data, Exception):
        raise data
    return data


def bar_elements(bar_mesh: BarMesh, steel: dict) -> BarElements:
    """Beam elements of the bars: one circular fibre section and one steel law per bar."""
    sections = [FibreSection.circular(diameter=b.diameter) for b in bar_mesh.bars]
    materials = [SteelMaterial(yield_stress=b.yield_stress, **steel) for b in bar_mesh.bars]
    return BarElements.from_nodes(bar_mesh.nodes, bar_mesh.elements, sections, materials,
                                  element_section=bar_mesh.element_bar, element_material=bar_mesh.element_bar,
                                  reference_vector=bar_mesh.reference_vectors())


class EmbeddedBars(Attachment):
    """Steel bars tied to the LDPM tets by kinematic embedding (see the module docstring).

    Args:
        part: the distributed specimen (:class:`~hcg_fe2.discrete.partition.LocalPart`).
        bar_mesh: the discretized bars.
        bond: host tets of the bar nodes (:func:`locate_bars`).
        steel: steel properties (E, ν, H, ρ) common to the bars.
        rotational_inertia_scaling: factor ≥ 1 on the bars' rotational inertia, or ``"auto"``:
            the smallest factor that keeps the bars' own rotational DOFs from lowering the
            LDPM stable step (quasi-static runs; reported in :attr:`inertia_scaling`).
    """

    name = "steel"

    def __init__(self, part, bar_mesh: BarMesh, bond: BondData, steel: dict, *,
                 rotational_inertia_scaling="auto"):
        self.part, self.comm = part, part.comm
        self.mesh = bar_mesh
        self.bond = bond
        self.elements = bar_elements(bar_mesh, steel)
        nb, ne = bar_mesh.n_nodes, bar_mesh.n_elements
        self.nf = self.elements.fibre_area.shape[1]
        self.state = SteelState.zeros(ne, self.nf)
        if rotational_inertia_scaling != "auto":
            s = float(rotational_inertia_scaling)
            if not s >= 1.0:
                raise InputError(f"reinforcement.rotational_inertia_scaling = {rotational_inertia_scaling!r} "
                                 "must be 'auto' or a number >= 1")
        self._scaling_request = rotational_inertia_scaling
        self.inertia_scaling = 1.0
        # host tets owned by this rank
        order = np.argsort(part.tet_original)
        pos = np.searchsorted(part.tet_original[order], bond.host_tet)
        pos = np.minimum(pos, max(part.tet_original.size - 1, 0))
        found = part.tet_original.size > 0
        hosted = np.zeros(nb, dtype=bool)
        if found:
            hosted = part.tet_original[order][pos] == bond.host_tet
        self.hosted = np.flatnonzero(hosted)
        self.host_local = part.tets_local[order[pos[self.hosted]]] if self.hosted.size else np.zeros((0, 4), int)
        self.host_weights = bond.weights[self.hosted]
        # P (n_local × nb): u_b = Pᵀ u for the bar nodes hosted here (0 for the others), and the
        # bar forces go back as f += P f_b
        self.embed = sp.csr_matrix((self.host_weights.reshape(-1), (self.host_local.reshape(-1),
                                                                   np.repeat(self.hosted, 4))),
                                   shape=(part.n_local_nodes, nb))
        self.embed_t = self.embed.T.tocsr()
        self.u_bar = np.zeros((nb, 3))
        self.theta_bar = np.zeros((nb, 3))
        self.omega = np.zeros((nb, 3))
        self.moment = np.zeros((nb, 3))
        self._force = np.zeros((nb, 6))
        self._kinetic = 0.0
        self._damping_work = 0.0
        self.mass_t, inertia = lumped_mass(self.elements, nb)
        self.inertia = np.array(inertia, dtype=np.float64)
        self.rows = stiffness_row_sums(self.elements, nb)

    # ---------------------------------------------------------------- Attachment protocol
    def bind(self, solver) -> None:
        s = solver.density_scaling
        self.inertia = self.inertia * s
        self.solver = solver

    def nodal_mass(self) -> np.ndarray:
        glob = np.zeros(self.part.n_nodes_global)
        np.add.at(glob, self.bond.host_nodes.reshape(-1), (self.bond.weights * self.mass_t[:, None]).reshape(-1))
        out = np.zeros((self.part.n_local_nodes, 6))
        out[:, :3] = glob[self.part.node_original][:, None]
        return out

    def stiffness_rows(self) -> np.ndarray:
        out = np.zeros((self.part.n_local_nodes, 6))
        out[:, :3] = self.embed @ self.rows[:, :3]
        return out

    def stable_time_step(self, dt_ldpm: float) -> float:
        rot = self.rows[:, 3:]
        with np.errstate(divide="ignore"):
            omega2 = np.where(self.inertia > 0.0, rot / np.maximum(self.inertia, 1e-300), 0.0)
        w = float(np.sqrt(omega2.max())) if omega2.size else 0.0
        dt_bar = 2.0 / w if w > 0.0 else np.inf
        if self._scaling_request == "auto":
            factor = max(1.0, (dt_ldpm / dt_bar) ** 2) if np.isfinite(dt_bar) else 1.0
        else:
            factor = float(self._scaling_request)
        if factor != 1.0:
            self.inertia *= factor
            self.inertia_scaling *= factor
            dt_bar *= np.sqrt(factor)
            log.info("steel: rotational inertia of the bar nodes scaled by %.3g (own stable step %.3e s)",
                     self.inertia_scaling, dt_bar)
        return dt_bar

    def add_forces(self, time: float, u: np.ndarray, theta: np.ndarray, out: np.ndarray) -> None:
        ub = np.ascontiguousarray(self.embed_t @ u)
        if self.comm.size > 1:
            self.comm.Allreduce(MPI.IN_PLACE, ub, op=MPI.SUM)
        self.u_bar = ub
        f = self._force
        f[:] = 0.0
        bar_forces(self.u_bar, self.theta_bar, self.elements, self.state, self.state, f)
        self.moment = f[:, 3:].copy()
        out[:, :3] += self.embed @ f[:, :3]

    def advance(self, dt: float, damping: float) -> None:
        acc = -self.moment / self.inertia - damping * self.omega
        omega_new = self.omega + dt * acc
        mid = 0.5 * (self.omega + omega_new)
        self._kinetic = 0.5 * float(np.sum(self.inertia * mid * mid))
        if damping > 0.0:
            self._damping_work += damping * dt * float(np.sum(self.inertia * self.omega * mid))
        self.omega = omega_new
        self.theta_bar = self.theta_bar + dt * omega_new

    def energies(self) -> AttachmentEnergies:
        if self.comm.rank != 0:  # replicated data: counted once
            return AttachmentEnergies()
        plastic = float(np.sum(self.state.plastic_work))
        return AttachmentEnergies(internal_work=float(np.sum(self.state.internal_work)) + self._damping_work,
                                  kinetic=self._kinetic, dissipated=plastic + self._damping_work)

    # ---------------------------------------------------------------- reporting
    def element_report(self) -> dict:
        """Per-element steel quantities (replicated): axial force, stress, fibre extremes, yielding."""
        st = self.state
        area = self.elements.area
        return {"axial_force_N": st.axial_force.copy(), "axial_stress_MPa": st.axial_force / area,
                "max_fibre_stress_MPa": np.abs(st.fibre_stress).max(axis=1),
                "max_plastic_strain": np.abs(st.fibre_plastic_strain).max(axis=1),
                "yielded": (np.abs(st.fibre_plastic_strain).max(axis=1) > 0.0).astype(np.uint8)}

    def history(self) -> dict:
        rep = self.element_report()
        length = self.elements.length
        out = {"steel.max_stress_MPa": float(rep["max_fibre_stress_MPa"].max(initial=0.0)),
               "steel.max_plastic_strain": float(rep["max_plastic_strain"].max(initial=0.0)),
               "steel.yielded_length_mm": float(np.sum(length[rep["yielded"] > 0])),
               "steel.plastic_work_Nmm": float(np.sum(self.state.plastic_work))}
        group = self.mesh.element_group()
        for g, name in enumerate(self.mesh.group_names):
            sel = group == g
            out[f"{name}.max_axial_stress_MPa"] = float(np.abs(rep["axial_stress_MPa"][sel]).max(initial=0.0))
        return out

    def checkpoint(self) -> dict:
        out = {f"state_{k}": getattr(self.state, k) for k in _STATE_FIELDS}
        out.update(u_bar=self.u_bar, theta_bar=self.theta_bar, omega=self.omega, moment=self.moment,
                   scalars=np.array([self._kinetic, self._damping_work, self.inertia_scaling]))
        return out

    def restore(self, arrays: dict) -> None:
        for k in _STATE_FIELDS:
            np.copyto(getattr(self.state, k), arrays[f"state_{k}"])
        self.u_bar = np.array(arrays["u_bar"])
        self.theta_bar = np.array(arrays["theta_bar"])
        self.omega = np.array(arrays["omega"])
        self.moment = np.array(arrays["moment"])
        self._kinetic, self._damping_work = float(arrays["scalars"][0]), float(arrays["scalars"][1])

    def write_vtu(self, path) -> None:
        """Bars as VTK lines at their reference position, bar-node displacements and per-element
        steel quantities (rank 0 writes)."""
        if self.comm.rank != 0:
            return
        ne = self.mesh.n_elements
        rep = self.element_report()
        rep["bar_group"] = self.mesh.element_group()
        write_vtu(path, self.mesh.nodes, self.mesh.elements.reshape(-1), 2 * np.arange(1, ne + 1),
                  np.full(ne, 3), point_data={"displacement_mm": self.u_bar}, cell_data=rep)


def reinforcement_from_config(table: dict | None, specimen, part, comm) -> EmbeddedBars | None:
    """The embedded bars of a ``[reinforcement]`` table, or None (collective).

    ``specimen`` is the specimen on rank 0 (None elsewhere); layer/stirrup rules use its bounding
    box, and the default element length is its d0 (bars are cut about as finely as the cells).
    """
    if not table:
        return None
    info = None
    if comm.rank == 0:
        info = (specimen.nodes.min(axis=0), specimen.nodes.max(axis=0), float(specimen.min_diameter))
    lo, hi, d0 = comm.bcast(info, root=0)
    bars = bars_from_config(table, (lo, hi))
    if not bars:
        raise InputError("[reinforcement] defines no bar (use preset, [[reinforcement.bar]], .layer or .stirrups)")
    mesh = discretize(bars, float(table.get("element_length", d0)))
    bond = locate_bars(specimen, mesh, comm)
    return EmbeddedBars(part, mesh, bond, steel_properties(table),
                        rotational_inertia_scaling=table.get("rotational_inertia_scaling", "auto"))
