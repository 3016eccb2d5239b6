# SPDX-License-Identifier: MIT
"""The deterministic cell partitioner (hcg_fe2.mesh_partition): balanced parts with a short cut
that depend on the graph only (not on the order its neighbour lists arrive in), the trivial
partition on one part, and under mpirun the same macro-mesh and specimen partition on every
call."""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.mesh_partition import partition_graph


def _grid_graph(nx, ny, shuffle=None):
    """CSR of the 4-neighbour grid graph of nx × ny nodes (node = i + nx j); ``shuffle``: a
    generator that permutes every neighbour list."""
    offsets, nbrs = [0], []
    for j in range(ny):
        for i in range(nx):
            lst = [a + nx * b for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)) if 0 <= a < nx and 0 <= b < ny]
            if shuffle is not None:
                shuffle.shuffle(lst)
            nbrs += lst
            offsets.append(len(nbrs))
    return np.array(offsets), np.array(nbrs)


@pytest.mark.parametrize("parts", [2, 3, 5])
def test_parts_are_balanced_with_a_short_cut_and_independent_of_the_list_order(parts):
    """A 40 × 9 grid (360 nodes) in 2, 3, 5 parts: sizes differ by at most one; the edges cut are
    at most twice those of slicing it across its length (9 per interface: the cuts follow the
    graph's bisectors, diagonal in this 4-neighbour metric); shuffled neighbour lists give the
    same owners."""
    off, nb = _grid_graph(40, 9)
    owner = partition_graph(off, nb, parts)
    sizes = np.bincount(owner, minlength=parts)
    assert sizes.max() - sizes.min() <= 1 and sizes.sum() == 360
    rows = np.repeat(np.arange(360), np.diff(off))
    cut = int(np.sum(owner[rows] != owner[nb])) // 2
    assert 9 * (parts - 1) <= cut <= 2 * 9 * (parts - 1)
    off2, nb2 = _grid_graph(40, 9, shuffle=np.random.default_rng(5))
    assert np.array_equal(partition_graph(off2, nb2, parts), owner)


def test_one_part_is_the_trivial_partition():
    off, nb = _grid_graph(7, 3)
    assert np.array_equal(partition_graph(off, nb, 1), np.zeros(21, np.int32))


@pytest.mark.mpi
def test_macro_mesh_and_specimen_partitions_repeat_exactly():
    """Building the same macro mesh (and the same LDPM specimen) twice on the ranks of this run
    gives the same owned cells on every rank, and the owned cells of all ranks are the mesh."""
    from hcg_fe2.discrete.partition import distribute_specimen
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import Prism
    from hcg_fe2.geometry.specimen import generate_specimen

    comm = MPI.COMM_WORLD
    owned = []
    for _ in range(2):
        mm = build_macro_mesh(Prism(60.0, 20.0, 100.0), 8.0, comm)
        n = mm.mesh.topology.index_map(3).size_local
        owned.append(np.sort(np.asarray(mm.mesh.topology.original_cell_index[:n])))
    assert np.array_equal(owned[0], owned[1])
    every = np.sort(np.concatenate(comm.allgather(owned[0])))
    assert np.array_equal(every, np.arange(mm.n_cells))
    spec = generate_specimen(get_mix("benchmark"), Prism(50.0, 50.0, 80.0), 3) if comm.rank == 0 else None
    tets = [np.sort(distribute_specimen(spec, comm).tet_original) for _ in range(2)]
    assert np.array_equal(tets[0], tets[1])
