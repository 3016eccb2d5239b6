# SPDX-License-Identifier: MIT
"""A deterministic cell partitioner for the DOLFINx meshes of the discrete model and of FE².

DOLFINx's default graph partitioner (PT-SCOTCH here) does not return the same partition twice:
two identical ``mpirun -n 2`` runs split the same mesh into, e.g., 2 206 + 2 180 and 2 196 + 2 190
cells. The results are partition-independent only up to round-off, and a softening run amplifies
round-off wherever a discrete decision sits on a threshold (an RVE's activation, a crack band
switch, a cut-back): two such runs of the same command then end a few tenths of a per cent
apart. :func:`deterministic_cell_partitioner` makes the partition a function of the mesh alone:

* the distributed dual graph (cells sharing a facet) is gathered on rank 0; what follows
  depends on the graph only, not on the order of its neighbour lists;
* the cells are split by recursive bisection along a graph coordinate, the difference of
  their breadth-first distances to two far-apart cells u and v (``scipy.sparse.csgraph``):
  each cut runs across the longest extent of what it cuts, in proportion to the parts on each
  side. The cuts are not minimal and a part need not be connected: on a 100 × 100 × 200 mm
  LDPM prism on 2 ranks the halves have 111 + 102 ghost nodes against PT-SCOTCH's 73 + 63, a
  costlier interface bought for a reproducible one;
* with ghosting, each cell is also sent to the parts of its neighbours (the shared-facet ghost
  layer that DOLFINx's own partitioner adds).

Used by ``hcg_fe2.discrete.partition`` and ``hcg_fe2.fe2.mesh``; tests
``tests/test_mesh_partition.py``. The partition is the same on every run and every machine for
a given mesh and rank count; on one rank it is the trivial one.
"""
from __future__ import annotations

import numpy as np

__all__ = ["partition_graph", "deterministic_cell_partitioner"]


def _graph_coordinate(g):
    """(n,) d(u) − d(v) of a connected graph ``g`` (CSR): u the node farthest in hops from node 0,
    v the node farthest from u (lowest index on ties)."""
    from scipy.sparse.csgraph import shortest_path

    d0 = shortest_path(g, unweighted=True, indices=0, directed=False)
    u = int(np.argmax(d0))
    du = shortest_path(g, unweighted=True, indices=u, directed=False)
    v = int(np.argmax(du))
    return du - shortest_path(g, unweighted=True, indices=v, directed=False)


def _bisect(g, nodes, first, n_parts, owner):
    """Recursive bisection of the nodes ``nodes`` (ascending global indices) of ``g`` into the parts
    first … first + n_parts − 1, by the graph coordinate of their subgraph, in proportion to the
    parts on each side."""
    from scipy.sparse.csgraph import connected_components

    if n_parts == 1:
        owner[nodes] = first
        return
    sub = g[nodes][:, nodes]
    n_comp, comp = connected_components(sub, directed=False)
    key = np.zeros(nodes.size)
    for c in range(n_comp):                          # components in order of their lowest node
        m = np.flatnonzero(comp == c)
        key[m] = _graph_coordinate(sub[m][:, m]) if m.size > 1 else 0.0
    order = nodes[np.lexsort((nodes, key, comp))]
    left = n_parts // 2
    cut = int(round(nodes.size * left / n_parts))
    _bisect(g, np.sort(order[:cut]), first, left, owner)
    _bisect(g, np.sort(order[cut:]), first + left, n_parts - left, owner)


def partition_graph(offsets, neighbours, n_parts: int):
    """Owner part of every node of a graph (global CSR ``offsets``, ``neighbours``) by recursive
    bisection along a graph coordinate: with u the node farthest (in hops) from the first node and
    v the node farthest from u, the nodes are ordered by d(u) − d(v) (ties by component, then
    index) and cut in proportion to the parts on each side; each side is bisected again the same
    way. The level sets of d(u) − d(v) are the graph's bisectors of u and v, so each cut runs
    across the longest extent of what it cuts. Part sizes differ by at most about one node per
    level. Returns (n,) int32."""
    from scipy.sparse import csr_matrix

    offsets = np.asarray(offsets, np.int64)
    n = offsets.size - 1
    if n_parts <= 1 or n == 0:
        return np.zeros(n, np.int32)
    rows = np.repeat(np.arange(n), np.diff(offsets))
    cols = np.asarray(neighbours, np.int64)
    g = csr_matrix((np.ones(cols.size), (rows, cols)), shape=(n, n))
    g = ((g + g.T) > 0).astype(np.float64).tocsr()
    owner = np.zeros(n, np.int32)
    _bisect(g, np.arange(n), 0, int(n_parts), owner)
    return owner


def _graph_partitioner(comm, n_parts, graph, ghosting):
    """DOLFINx graph partitioner (collective): the distributed dual ``graph`` (local nodes, global
    neighbour indices, nodes numbered rank by rank) → destinations of each local node (owner
    first, then its ghost parts if ``ghosting``)."""
    from dolfinx import cpp

    offsets = np.asarray(graph.offsets, np.int64)
    neighbours = np.asarray(graph.array, np.int64)
    n_local = offsets.size - 1
    parts = comm.gather((n_local, offsets, neighbours), root=0)
    if comm.rank == 0:
        counts = np.array([p[0] for p in parts], np.int64)
        bounds = np.concatenate([[0], np.cumsum(counts)])
        rows = np.concatenate([bounds[r] + np.repeat(np.arange(p[0]), np.diff(p[1])) for r, p in enumerate(parts)])
        cols = np.concatenate([p[2] for p in parts])
        n = int(bounds[-1])
        offsets_g = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))])
        owner = partition_graph(offsets_g, cols, int(n_parts))
        if ghosting:
            # (node, part of a neighbour) pairs where the part is not the node's own: its ghosts
            pairs = np.unique(np.stack([rows, owner[cols]], axis=1), axis=0)
            pairs = pairs[pairs[:, 1] != owner[pairs[:, 0]]]
            n_ghost = np.bincount(pairs[:, 0], minlength=n)
        else:
            pairs, n_ghost = np.zeros((0, 2), np.int64), np.zeros(n, np.int64)
        d_off = np.concatenate([[0], np.cumsum(1 + n_ghost)])
        dest = np.empty(int(d_off[-1]), np.int32)
        dest[d_off[:-1]] = owner                    # owner first …
        g_off = np.concatenate([[0], np.cumsum(n_ghost)])
        slot = d_off[pairs[:, 0]] + 1 + (np.arange(pairs.shape[0]) - g_off[pairs[:, 0]])
        dest[slot] = pairs[:, 1]                    # … then the ghost parts, ascending
        chunks = [(dest[d_off[bounds[r]]:d_off[bounds[r + 1]]], d_off[bounds[r]:bounds[r + 1] + 1] - d_off[bounds[r]])
                  for r in range(comm.size)]
    else:
        chunks = None
    flat, offs = comm.scatter(chunks, root=0)
    return cpp.graph.AdjacencyList_int32(np.ascontiguousarray(flat, np.int32), np.ascontiguousarray(offs, np.int32))


def deterministic_cell_partitioner():
    """A cell partitioner for ``dolfinx.mesh.create_mesh(..., partitioner=...)`` that gives the
    same partition on every run (module docstring)."""
    from dolfinx import cpp

    return cpp.mesh.create_cell_partitioner(_graph_partitioner)
