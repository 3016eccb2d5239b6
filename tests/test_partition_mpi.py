# SPDX-License-Identifier: MIT
"""Distribution of a specimen over ranks: every tet/facet exactly once, ghost-scatter assembly.

Runs serially (pytest) and under ``mpirun -n 2 ... -m pytest -m mpi``.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.discrete.partition import distribute_specimen

pytestmark = pytest.mark.mpi


@pytest.fixture(scope="module")
def specimen_and_part():
    comm = MPI.COMM_WORLD
    spec = None
    if comm.rank == 0:
        from hcg_fe2.geometry.mix import get_mix
        from hcg_fe2.geometry.shapes import Prism
        from hcg_fe2.geometry.specimen import generate_specimen

        spec = generate_specimen(get_mix("benchmark"), Prism(50.0, 50.0, 80.0), 3)
    part = distribute_specimen(spec, comm)
    return spec, part


def test_every_tet_and_facet_exactly_once(specimen_and_part):
    spec, part = specimen_and_part
    comm = part.comm
    all_tets = np.concatenate(comm.allgather(part.tet_original))
    assert all_tets.size == part.n_tets_global
    assert np.array_equal(np.sort(all_tets), np.arange(part.n_tets_global))
    rows = np.concatenate(comm.allgather(part.facets.global_row))
    assert np.array_equal(np.sort(rows), np.arange(12 * part.n_tets_global))
    owned = np.concatenate(comm.allgather(part.node_original[: part.n_owned_nodes]))
    assert np.array_equal(np.sort(owned), np.arange(part.n_nodes_global))


def test_ghost_scatter_assembles_cell_volumes(specimen_and_part):
    """Σ over facets of cone volumes, scattered to nodes across ranks = serial cell volumes."""
    spec, part = specimen_and_part
    comm = part.comm
    f = part.facets
    local = np.zeros((part.n_local_nodes, 6))
    # the absolute cone volumes (facet volume split between a and b) are recomputed from geometry
    va = np.abs(_cone(f.vertices, part.x0[f.node_a]))
    vb = np.abs(_cone(f.vertices, part.x0[f.node_b]))
    np.add.at(local[:, 0], f.node_a, va)
    np.add.at(local[:, 0], f.node_b, vb)
    np.add.at(local[:, 1], f.node_a, 1.0)
    np.add.at(local[:, 1], f.node_b, 1.0)
    assembled = part.assemble(local)
    reference = comm.bcast(spec.cells.volume if comm.rank == 0 else None, root=0)
    counts = comm.bcast(np.bincount(np.concatenate([spec.facets.node_a, spec.facets.node_b]),
                                    minlength=spec.n_nodes) if comm.rank == 0 else None, root=0)
    ids = part.node_original
    assert np.allclose(assembled[:, 0], reference[ids], rtol=1e-12, atol=0)
    assert np.array_equal(assembled[:, 1], counts[ids].astype(float))
    total = part.owned_sum(assembled[:, 0])
    assert np.isclose(total, float(np.sum(reference)), rtol=1e-12)


def _cone(vertices, apex):
    a = vertices[:, 0] - apex
    b = vertices[:, 1] - apex
    c = vertices[:, 2] - apex
    return np.einsum("fi,fi->f", a, np.cross(b, c)) / 6.0


def test_local_node_data_matches_specimen(specimen_and_part):
    spec, part = specimen_and_part
    comm = part.comm
    nodes = comm.bcast(spec.nodes if comm.rank == 0 else None, root=0)
    mass = comm.bcast(spec.cells.mass if comm.rank == 0 else None, root=0)
    assert np.array_equal(part.x0, nodes[part.node_original])
    assert np.array_equal(part.mass, mass[part.node_original])
    # the DOLFINx geometry of the local nodes is the specimen's
    n_cells = part.mesh.topology.index_map(3).size_local
    geom = part.mesh.geometry.dofmap.array.reshape(-1, 4)[:n_cells]
    x = part.mesh.geometry.x[geom.reshape(-1)]
    assert np.allclose(np.sort(x[:, 0]), np.sort(part.x0[part.tets_local.reshape(-1), 0]))
    # facet lever arms are consistent with local node positions
    f = part.facets
    assert np.allclose(f.centroid - part.x0[f.node_a], f.lever_a, atol=1e-12)
    assert np.allclose(f.centroid - part.x0[f.node_b], f.lever_b, atol=1e-12)
