# SPDX-License-Identifier: MIT
"""Distribution of an LDPM specimen over MPI ranks through a DOLFINx mesh.

Owns the mapping between the specimen (global node / tet / facet ids, held on rank 0) and the
rank-local data of the discrete solver: the specimen's Delaunay tetrahedra *are* the cells of a
DOLFINx mesh, partitioned the same way on every run (``hcg_fe2.mesh_partition``), the 6 DOF
per node live in a blocked P1 space, and the ghost scatter (reverse add, then forward)
assembles nodal forces across ranks.
Does not own the mechanics (``hcg_fe2.ldpm``) or the time stepping (``explicit``).

Each rank keeps the facets of its owned cells only (12 per tet), so every facet is integrated
exactly once. Local node numbering = DOLFINx local block numbering (owned nodes first, then
ghosts).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hcg_fe2.ldpm.tessellation import tet_volumes
from hcg_fe2.mesh_partition import deterministic_cell_partitioner

#: Facet arrays sent to every rank (the fields of FacetData the solver needs).
FACET_FIELDS = ("tet", "node_a", "node_b", "centroid", "normal", "tangent_m", "tangent_l", "area", "length",
                "volume", "lever_a", "lever_b", "vertices")


@dataclass
class LocalFacets:
    """Facets of the owned cells of one rank; ``node_a/node_b`` are LOCAL node indices.

    ``global_row`` is the row of each facet in the specimen's facet arrays (12·tet + k);
    ``local_tet`` indexes :attr:`LocalPart.tets_local`.
    """

    global_row: np.ndarray
    local_tet: np.ndarray
    node_a: np.ndarray
    node_b: np.ndarray
    centroid: np.ndarray
    normal: np.ndarray
    tangent_m: np.ndarray
    tangent_l: np.ndarray
    area: np.ndarray
    length: np.ndarray
    volume: np.ndarray
    lever_a: np.ndarray
    lever_b: np.ndarray
    vertices: np.ndarray

    @property
    def n_facets(self) -> int:
        return int(self.area.shape[0])


@dataclass
class LocalPart:
    """Rank-local view of a distributed specimen.

    Attributes:
        comm: the communicator.
        mesh: the DOLFINx mesh whose cells are the specimen's tetrahedra.
        space: blocked P1 space with 6 components (u_x, u_y, u_z, θ_x, θ_y, θ_z) per node.
        n_owned_nodes: nodes owned by this rank (the first local blocks).
        node_original: (n_local,) specimen node id of each local node (owned, then ghosts).
        x0: (n_local, 3) reference coordinates, mm.
        diameters: (n_local,) particle diameters, mm (0 = surface node).
        mass: (n_local,) lumped mass, t.
        rotational_inertia: (n_local, 3) lumped rotational inertia, t·mm².
        tet_original: (n_cells,) specimen tet id of each owned cell.
        tets_local: (n_cells, 4) local node ids of each owned cell, in the specimen's vertex order.
        tet_volume: (n_cells,) reference tet volumes, mm³.
        facets: the facets of the owned cells (:class:`LocalFacets`).
        n_nodes_global, n_tets_global: specimen sizes.
        density: density the masses were computed with, t/mm³.
    """

    comm: object
    mesh: object
    space: object
    n_owned_nodes: int
    node_original: np.ndarray
    x0: np.ndarray
    diameters: np.ndarray
    mass: np.ndarray
    rotational_inertia: np.ndarray
    tet_original: np.ndarray
    tets_local: np.ndarray
    tet_volume: np.ndarray
    facets: LocalFacets
    n_nodes_global: int
    n_tets_global: int
    density: float = 0.0

    @property
    def n_local_nodes(self) -> int:
        return int(self.node_original.shape[0])

    def new_function(self, name: str):
        """A DOLFINx Function on the 6-DOF space (owned + ghost values)."""
        from dolfinx import fem

        return fem.Function(self.space, name=name)

    def assemble(self, local_values: np.ndarray, work=None) -> np.ndarray:
        """Sum per-rank nodal contributions over ranks (reverse add, then forward scatter).

        Args:
            local_values: (n_local, 6) contributions of this rank's facets to its local nodes.
            work: optional Function reused as communication buffer.

        Returns:
            (n_local, 6) assembled values (ghost entries equal to their owner's value).
        """
        from dolfinx import la

        f = work if work is not None else self.new_function("assembly")
        f.x.array[:] = local_values.reshape(-1)
        f.x.scatter_reverse(la.ScatterMode.add)
        f.x.scatter_forward()
        return f.x.array.reshape(-1, 6).copy()

    def owned_sum(self, values) -> float:
        """Global sum of a per-node quantity over owned nodes (collective)."""
        from mpi4py import MPI

        return self.comm.allreduce(float(np.sum(values[: self.n_owned_nodes])), op=MPI.SUM)


def distribute_specimen(specimen, comm) -> LocalPart:
    """Build the DOLFINx mesh of ``specimen`` and the rank-local facet and node data (collective).

    Args:
        specimen: the :class:`~hcg_fe2.geometry.specimen.Specimen` on rank 0 (ignored elsewhere,
            may be None there).
        comm: MPI communicator.
    """
    import ufl
    from dolfinx import fem, mesh

    rank = comm.rank
    if rank == 0:
        cells = np.ascontiguousarray(specimen.tets, dtype=np.int64)
        x = np.ascontiguousarray(specimen.nodes, dtype=np.float64)
        sizes = (specimen.n_nodes, specimen.n_tets, float(specimen.density))
    else:
        cells = np.zeros((0, 4), dtype=np.int64)
        x = np.zeros((0, 3), dtype=np.float64)
        sizes = None
    n_nodes_global, n_tets_global, density = comm.bcast(sizes, root=0)
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", ufl.tetrahedron, 1))
    msh = mesh.create_mesh(comm, cells, x, domain, ghost_mode=mesh.GhostMode.none,
                           partitioner=deterministic_cell_partitioner())
    space = fem.VectorFunctionSpace(msh, ("CG", 1), dim=6)

    n_cells = msh.topology.index_map(3).size_local
    geom = msh.geometry.dofmap.array.reshape(-1, 4)[:n_cells]
    dofs = space.dofmap.list.array.reshape(-1, 4)[:n_cells]
    imap = space.dofmap.index_map
    n_owned = imap.size_local
    n_local = n_owned + imap.num_ghosts
    node_original = np.full(n_local, -1, dtype=np.int64)
    node_original[dofs.reshape(-1)] = np.asarray(msh.geometry.input_global_indices, dtype=np.int64)[geom.reshape(-1)]
    if np.any(node_original < 0):
        raise RuntimeError("a local DOF block is not attached to any owned cell (unexpected ghost layout)")
    tet_original = np.asarray(msh.topology.original_cell_index, dtype=np.int64)[:n_cells]

    # rank 0 sends each rank the rows it needs (tets, facets, node data) — no global broadcast
    requests = comm.gather((tet_original, node_original), root=0)
    if rank == 0:
        payload = [_payload(specimen, t, n) for t, n in requests]
    else:
        payload = None
    data = comm.scatter(payload, root=0)

    order = np.argsort(node_original, kind="stable")
    sorted_ids = node_original[order]

    def to_local(ids):
        pos = np.searchsorted(sorted_ids, ids)
        if np.any(pos >= sorted_ids.size) or np.any(sorted_ids[np.minimum(pos, sorted_ids.size - 1)] != ids):
            raise RuntimeError("facet node not present on this rank")
        return order[pos]

    tets_local = to_local(data["tets"].reshape(-1)).reshape(-1, 4)
    f = data["facets"]
    facets = LocalFacets(
        global_row=data["facet_rows"], local_tet=np.repeat(np.arange(n_cells, dtype=np.int64), 12),
        node_a=to_local(f["node_a"]), node_b=to_local(f["node_b"]),
        **{k: f[k] for k in FACET_FIELDS if k not in ("tet", "node_a", "node_b")})
    return LocalPart(comm=comm, mesh=msh, space=space, n_owned_nodes=int(n_owned), node_original=node_original,
                     x0=data["x0"], diameters=data["diameters"], mass=data["mass"],
                     rotational_inertia=data["rotational_inertia"], tet_original=tet_original,
                     tets_local=tets_local, tet_volume=data["tet_volume"], facets=facets,
                     n_nodes_global=int(n_nodes_global), n_tets_global=int(n_tets_global),
                     density=float(density))


def _payload(specimen, tet_ids, node_ids) -> dict:
    """Rows of the specimen needed by one rank (run on rank 0)."""
    rows = (12 * tet_ids[:, None] + np.arange(12)[None, :]).reshape(-1)
    fd = specimen.facets
    tets = specimen.tets[tet_ids]
    return {
        "tets": tets,
        "tet_volume": tet_volumes(specimen.nodes, tets),
        "facet_rows": rows,
        "facets": {k: np.ascontiguousarray(getattr(fd, k)[rows]) for k in FACET_FIELDS},
        "x0": specimen.nodes[node_ids],
        "diameters": specimen.diameters[node_ids],
        "mass": specimen.cells.mass[node_ids],
        "rotational_inertia": specimen.cells.rotational_inertia[node_ids],
    }


def local_facets_as_dict(facets: LocalFacets) -> dict:
    """Plain dict of the local facet arrays (for kernels taking arrays by name)."""
    return {f.name: getattr(facets, f.name) for f in dataclasses.fields(facets)}
