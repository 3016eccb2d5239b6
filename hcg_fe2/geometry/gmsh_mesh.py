# SPDX-License-Identifier: MIT
"""Gmsh meshing of specimen shapes: the surface-node triangulation and the constrained tetrahedralization.

Owns every call into gmsh (docs/ldpm_geometry.md, 'Surface nodes', 'Tetrahedralization'). Two
passes over the same OCC solid:

1. :func:`build_surface_mesh` meshes only the surface (element size ≈ ``spacing``, which the
   caller keeps in ``[d0, 2·d0]``). Its vertices are the zero-radius surface nodes, its
   triangles the constraints of the 3-D mesh. Particle placement needs these nodes first.
2. :func:`tetrahedralize` rebuilds the same CAD, embeds the particle centres as mesh points of
   the volume and meshes 2-D + 3-D with HXT without Steiner points and without optimisation.
   The pass-2 surface must reproduce pass 1 exactly; this is verified.

Gmsh 4.8 facts this module relies on: points must be added *before* meshing (adding them
after ``generate(2)`` crashes, discrete points added later are ignored by the 3-D mesher);
``General.NumThreads = 1`` makes the meshes deterministic; embedded points with a huge mesh
size plus ``MeshSizeExtendFromBoundary = MeshSizeFromPoints = 0`` give no interior Steiner
points. Gmsh is GPL and imported lazily, only inside these functions.
"""
from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.geometry.shapes import shape_signed_distance
from hcg_fe2.ldpm.tessellation import tet_volumes

__all__ = ["SurfaceMesh", "MeshingError", "build_surface_mesh", "tetrahedralize", "tet_volumes"]

#: Relative tolerance (× specimen size) for snapping nodes onto axis-aligned planar faces.
SNAP_REL_TOL = 1e-9
#: Relative tolerance (× specimen size) for matching pass-2 gmsh nodes to our nodes.
MATCH_REL_TOL = 1e-8
#: Tets with ``|V| < DEGENERATE_REL_VOL · (mean edge)³`` are removed (docs/ldpm_geometry.md,
#: 'Tetrahedralization').
DEGENERATE_REL_VOL = 1e-10
#: Mesh size given to embedded points (never the active size: MeshSizeMax clamps it).
_HUGE_SIZE = 1e6

_session_active = False  # our own flag: gmsh 4.8 has no gmsh.isInitialized()


log = logging.getLogger(__name__)


class MeshingError(RuntimeError):
    """Gmsh produced a mesh that breaks an invariant (Steiner points, moved surface, holes...)."""


@dataclass
class SurfaceMesh:
    """Closed, outward-oriented triangulation of a specimen surface.

    Attributes:
        nodes: (S, 3) float64 node coordinates (mm), sorted lexicographically by (x, y, z);
            nodes on axis-aligned planar faces lie exactly on the plane.
        triangles: (K, 3) int64 node indices, counter-clockwise seen from outside
            (normal ``(b - a) × (c - a)`` points out of the solid).
        spacing: target element size used by gmsh (mm).
    """

    nodes: np.ndarray
    triangles: np.ndarray
    spacing: float = float("nan")

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def enclosed_volume(self) -> float:
        """Volume enclosed by the triangulation (mm³), by the divergence theorem.

        Positive for an outward-oriented closed surface. Coordinates are shifted to the
        bounding-box centre first to limit cancellation.
        """
        x = self.nodes - 0.5 * (self.nodes.min(axis=0) + self.nodes.max(axis=0))
        a, b, c = x[self.triangles[:, 0]], x[self.triangles[:, 1]], x[self.triangles[:, 2]]
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def area(self) -> float:
        """Total surface area (mm²)."""
        a, b, c = (self.nodes[self.triangles[:, k]] for k in range(3))
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())

    def spacing_stats(self) -> dict:
        """Nearest-neighbour distance between surface nodes: ``{"min", "median", "max"}`` (mm)."""
        from scipy.spatial import cKDTree

        d, _ = cKDTree(self.nodes).query(self.nodes, k=2)
        nn = d[:, 1]
        return {"min": float(nn.min()), "median": float(np.median(nn)), "max": float(nn.max())}


# --------------------------------------------------------------------------------------------
# gmsh session handling
# --------------------------------------------------------------------------------------------

def _import_gmsh():
    try:
        import gmsh  # noqa: PLC0415  (GPL, optional, imported lazily)
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(
            "the gmsh Python module is required to mesh specimen shapes (surface nodes and "
            "constrained tetrahedralization); install it, e.g. `apt install python3-gmsh` or "
            "`pip install gmsh`") from exc
    return gmsh


@contextlib.contextmanager
def _gmsh_session(name: str):
    """Initialise gmsh (unless already running), yield the module, always clean up.

    If gmsh is already initialised (``gmsh.isInitialized()`` where it exists — gmsh 4.8 lacks
    it, so there only sessions opened by this module are detected), a separate model is
    used, the options changed here are restored afterwards and gmsh is left initialised.
    Options are set explicitly (no user gmshrc is read) so that pass 1 and pass 2 mesh the
    surface identically.
    """
    global _session_active
    gmsh = _import_gmsh()
    is_init = getattr(gmsh, "isInitialized", None)
    external = bool(is_init()) if callable(is_init) else _session_active
    saved = {}
    if external:
        previous_model = gmsh.model.getCurrent()
        for opt in ("General.Terminal", "General.NumThreads", "Mesh.MeshSizeMin", "Mesh.MeshSizeMax",
                    "Mesh.Algorithm", "Mesh.MeshSizeFromCurvature",
                    "Mesh.Optimize", "Mesh.Algorithm3D", "Mesh.MeshSizeExtendFromBoundary",
                    "Mesh.MeshSizeFromPoints"):
            saved[opt] = gmsh.option.getNumber(opt)
    else:
        gmsh.initialize([], False)  # no user gmshrc: reproducible
        _session_active = True
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add(name)
        yield gmsh
    finally:
        if external:
            with contextlib.suppress(Exception):
                gmsh.model.remove()
                gmsh.model.setCurrent(previous_model)
            for opt, value in saved.items():
                with contextlib.suppress(Exception):
                    gmsh.option.setNumber(opt, value)
        else:
            _session_active = False
            gmsh.finalize()


def _set_surface_options(gmsh, spacing: float) -> None:
    gmsh.option.setNumber("Mesh.MeshSizeMin", spacing)
    gmsh.option.setNumber("Mesh.MeshSizeMax", spacing)
    gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay (gmsh default), explicit
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.Optimize", 0)
    gmsh.option.setNumber("Mesh.Algorithm3D", 10)  # HXT


def _generate(gmsh, dim: int, what: str) -> None:
    """``gmsh.model.mesh.generate(dim)`` with gmsh's bare exceptions turned into MeshingError."""
    try:
        gmsh.model.mesh.generate(dim)
    except Exception as exc:  # gmsh raises plain Exception
        raise MeshingError(f"gmsh failed to generate the {what}: {exc}") from exc


def _shape_size(shape) -> float:
    lo, hi = shape.bounds()
    return float(np.max(np.asarray(hi, float) - np.asarray(lo, float)))


def _check_spacing(shape, spacing: float) -> float:
    spacing = require_positive("surface spacing", spacing, "mm")
    feature = shape.min_feature() if hasattr(shape, "min_feature") else _shape_size(shape)
    if spacing > feature:
        raise InputError(f"surface spacing = {spacing:g} mm must be <= the smallest specimen dimension "
                         f"{feature:g} mm")
    return spacing


def _raw_surface(gmsh):
    """Nodes (gmsh tags, coords) and triangles (gmsh tags) of the current 2-D mesh."""
    tags, xyz, _ = gmsh.model.mesh.getNodes(-1, -1, False, False)
    tags = np.asarray(tags, np.int64)
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    tags, first = np.unique(tags, return_index=True)
    xyz = xyz[first]
    _, tri = gmsh.model.mesh.getElementsByType(2)
    tri = np.asarray(tri, np.int64).reshape(-1, 3)
    return tags, xyz, tri


def _plane_snaps(gmsh, shape, size: float, tags: np.ndarray, xyz: np.ndarray):
    """List of (node tags, axis, value) for the nodes of axis-aligned planar faces.

    A planar face is axis-aligned along ``axis`` if its mesh nodes (boundary included) spread
    less than the tolerance along it. The plane value is the shape's bounding-box coordinate
    if within tolerance (OCC boolean operations leave ~1e-13 noise on vertices), otherwise the
    median node coordinate.
    """
    lo, hi = (np.asarray(v, float) for v in shape.bounds())
    tol = SNAP_REL_TOL * size
    lookup = np.full(int(tags.max()) + 1, -1, np.int64)
    lookup[tags] = np.arange(tags.size)
    snaps = []
    for _, face in gmsh.model.getEntities(2):
        if gmsh.model.getType(2, face) != "Plane":
            continue
        ntags, _, _ = gmsh.model.mesh.getNodes(2, face, True, False)
        ntags = np.unique(np.asarray(ntags, np.int64))
        if ntags.size < 3:
            continue
        fxyz = xyz[lookup[ntags]]
        for axis in range(3):
            col = fxyz[:, axis]
            if col.max() - col.min() >= tol:
                continue
            value = float(np.median(col))
            for bound in (lo[axis], hi[axis]):
                if abs(value - bound) < tol:
                    value = float(bound)
            snaps.append((ntags, axis, value))
    return snaps


def _edge_pairs(tri: np.ndarray, n: int):
    """Directed edges of a closed triangulation paired by undirected edge.

    Returns ``(start, e1, e2, owner)``: ``start[e]`` is the first vertex of directed edge ``e``
    (edge ``3t + k`` runs from ``tri[t, k]`` to ``tri[t, (k+1) % 3]``), ``e1[i], e2[i]`` the two
    directed edges of undirected edge ``i``, ``owner[e]`` the triangle of edge ``e``.

    Raises:
        MeshingError: an edge is not shared by exactly two triangles.
    """
    a = tri[:, [0, 1, 2]].ravel()
    b = tri[:, [1, 2, 0]].ravel()
    owner = np.repeat(np.arange(tri.shape[0]), 3)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    counts = np.unique(key[order], return_counts=True)[1]
    if np.any(counts != 2):
        raise MeshingError(f"surface triangulation is not a closed 2-manifold: {int(np.sum(counts != 2))} "
                           "edges are not shared by exactly two triangles")
    return a, order[0::2], order[1::2], owner


def _orient_outward(nodes: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Orient a closed manifold triangulation consistently and outward.

    Raises:
        MeshingError: the surface is not closed/manifold or not orientable.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    k = tri.shape[0]
    a, e1, e2, owner = _edge_pairs(tri, nodes.shape[0])
    t1, t2 = owner[e1], owner[e2]
    same_dir = a[e1] == a[e2]  # same direction → the two triangles disagree
    adj = coo_matrix((np.ones(t1.size), (t1, t2)), shape=(k, k)).tocsr()
    adj = adj + adj.T
    flip_w = {}
    for u, v, w in zip(t1.tolist(), t2.tolist(), same_dir.tolist()):
        flip_w[(u, v)] = w
        flip_w[(v, u)] = w
    flip = np.zeros(k, bool)
    ncomp, labels = connected_components(adj, directed=False)
    for comp in range(ncomp):
        root = int(np.flatnonzero(labels == comp)[0])
        seq, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
        for t in seq[1:].tolist():
            p = int(pred[t])
            flip[t] = flip[p] ^ flip_w[(p, t)]
    out = tri.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    # consistency check after flipping
    a2, f1, f2, _ = _edge_pairs(out, nodes.shape[0])
    if np.any(a2[f1] == a2[f2]):
        raise MeshingError("surface triangulation is not orientable")
    x = nodes - 0.5 * (nodes.min(axis=0) + nodes.max(axis=0))
    vol = np.einsum("ij,ij->i", x[out[:, 0]], np.cross(x[out[:, 1]], x[out[:, 2]])) / 6.0
    for comp in range(ncomp):
        sel = labels == comp
        if vol[sel].sum() < 0.0:
            out[sel] = out[sel][:, [0, 2, 1]]
    return out


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------

def build_surface_mesh(shape, spacing: float) -> SurfaceMesh:
    """Triangulate the surface of ``shape`` with gmsh (pass 1, docs/ldpm_geometry.md, 'Surface nodes').

    Args:
        shape: a shape of ``hcg_fe2.geometry.shapes`` (``add_to_occ``, ``bounds``).
        spacing: target element size, mm (the LDPM generator keeps it in ``[d0, 2·d0]``).

    Returns:
        SurfaceMesh with nodes sorted by (x, y, z), snapped exactly onto axis-aligned planar
        faces, and outward-oriented triangles.

    Raises:
        InputError: spacing not > 0 or larger than the smallest specimen dimension.
        MeshingError: gmsh returned an open or non-orientable surface.
        ImportError: gmsh missing.
    """
    spacing = _check_spacing(shape, spacing)
    size = _shape_size(shape)
    with _gmsh_session("hcg_fe2_surface") as gmsh:
        shape.add_to_occ(gmsh.model.occ)
        gmsh.model.occ.synchronize()
        _set_surface_options(gmsh, spacing)
        _generate(gmsh, 2, "surface mesh")
        tags, xyz, tri_tags = _raw_surface(gmsh)
        snaps = _plane_snaps(gmsh, shape, size, tags, xyz)
    return _assemble_surface(tags, xyz, tri_tags, snaps, size, spacing)


def _assemble_surface(tags, xyz, tri_tags, snaps, size, spacing) -> SurfaceMesh:
    """Raw gmsh surface → SurfaceMesh: snap, drop unused/merge coincident nodes, sort, orient."""
    if tri_tags.size == 0:
        raise MeshingError("gmsh produced no surface triangles")
    lookup = np.full(int(tags.max()) + 1, -1, np.int64)
    lookup[tags] = np.arange(tags.size)
    tri = lookup[tri_tags]
    if np.any(tri < 0):
        raise MeshingError("surface triangles reference unknown gmsh nodes")
    xyz = xyz.copy()
    tol = SNAP_REL_TOL * size
    for ntags, axis, value in snaps:
        idx = lookup[ntags]
        idx = idx[idx >= 0]
        close = np.abs(xyz[idx, axis] - value) < tol
        xyz[idx[close], axis] = value
    # keep only used nodes, merge coincident ones, renumber in lexicographic order
    used = np.unique(tri)
    xyz = xyz[used]
    remap = np.full(tags.size, -1, np.int64)
    remap[used] = np.arange(used.size)
    tri = remap[tri]
    from scipy.spatial import cKDTree

    pairs = cKDTree(xyz).query_pairs(MATCH_REL_TOL * size, output_type="ndarray")
    if len(pairs):
        rep = np.arange(xyz.shape[0])
        for i, j in sorted(map(tuple, np.sort(pairs, axis=1).tolist())):
            rep[j] = rep[i]
        while True:  # resolve chains
            nxt = rep[rep]
            if np.array_equal(nxt, rep):
                break
            rep = nxt
        keep = np.unique(rep)
        newid = np.full(xyz.shape[0], -1, np.int64)
        newid[keep] = np.arange(keep.size)
        tri = newid[rep[tri]]
        xyz = xyz[keep]
        tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    order = np.lexsort((xyz[:, 2], xyz[:, 1], xyz[:, 0]))
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    nodes = np.ascontiguousarray(xyz[order])
    tri = rank[tri]
    tri = _orient_outward(nodes, tri)
    # deterministic triangle order: rotate so the smallest index is first, then sort rows
    rot = np.argmin(tri, axis=1)
    tri = np.stack([tri[np.arange(tri.shape[0]), (rot + k) % 3] for k in range(3)], axis=1)
    tri = tri[np.lexsort((tri[:, 2], tri[:, 1], tri[:, 0]))]
    return SurfaceMesh(nodes=nodes, triangles=np.ascontiguousarray(tri, np.int64), spacing=float(spacing))


def tetrahedralize(shape, surface: SurfaceMesh, interior_points, spacing: float) -> np.ndarray:
    """Constrained tetrahedralization of surface nodes + interior points (pass 2,
    docs/ldpm_geometry.md, 'Tetrahedralization').

    Rebuilds the CAD of ``shape``, embeds every interior point as a mesh point of the volume,
    meshes the surface exactly as :func:`build_surface_mesh` did and fills the volume with
    HXT (no optimisation, no Steiner points). Works for non-convex shapes: the tets tile the
    volume enclosed by ``surface`` and none lies outside.

    Args:
        shape: the shape ``surface`` was built from.
        surface: result of ``build_surface_mesh(shape, spacing)``.
        interior_points: (P, 3) points strictly inside the shape (mm), e.g. particle centres.
        spacing: the same element size as used for ``surface`` (mm).

    Returns:
        (T, 4) int64 positively oriented tets; node ids ``0..S-1`` are ``surface.nodes``,
        ``S..S+P-1`` the interior points in the given order, rows in a canonical order
        (independent of gmsh's element order). Zero-volume tets are removed (docs/ldpm_geometry.md,
        'Tetrahedralization');
        they arise where mirror-symmetric surface meshes meet at a box edge and make four
        nodes exactly coplanar, so the two diagonals of such a flat quad then appear as
        unmatched faces of the neighbouring tets (a zero-volume gap, harmless for LDPM).

    Raises:
        InputError: bad array shapes, non-finite or outside points.
        MeshingError: gmsh inserted Steiner points, moved a surface node, changed the surface
            triangulation, or left surface nodes or interior points out.
    """
    from scipy.spatial import cKDTree

    spacing = _check_spacing(shape, spacing)
    size = _shape_size(shape)
    pts = np.asarray(interior_points, dtype=float)
    if pts.size == 0:
        pts = pts.reshape(0, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"interior_points must have shape (P, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("interior_points contain NaN or inf")
    if pts.shape[0]:
        sd = shape_signed_distance(shape, pts)
        if np.any(sd >= 0.0):
            i = int(np.argmax(sd))
            raise InputError(f"{int(np.sum(sd >= 0))} interior points are not strictly inside the shape, "
                             f"e.g. point {i} at {pts[i].tolist()} (signed distance {sd[i]:.3g} mm)")
    s = surface.n_nodes
    all_nodes = np.vstack([surface.nodes, pts])
    tol = MATCH_REL_TOL * size
    tree = cKDTree(all_nodes)
    close = tree.query_pairs(tol, output_type="ndarray")
    if len(close):
        i, j = close[0]
        raise InputError(f"{len(close)} pairs of nodes closer than {tol:.3g} mm, e.g. nodes {i} and {j} "
                         "(surface nodes first, then interior points)")

    # HXT first (fast); in rare configurations it inserts a Steiner point, then gmsh's
    # classic Delaunay kernel (slower, also without Steiner points) is tried
    errors = []
    for algorithm in (10, 1):
        try:
            return _tetrahedralize_with(shape, surface, pts, spacing, algorithm, tree, tol, s, all_nodes)
        except MeshingError as err:
            errors.append(f"algorithm {algorithm}: {err}")
            log.info("3-D meshing with gmsh algorithm %d failed (%s); trying the next one", algorithm, err)
    raise MeshingError("constrained tetrahedralization failed: " + "; ".join(errors))


def _tetrahedralize_with(shape, surface, pts, spacing, algorithm, tree, tol, s, all_nodes):
    """One pass-2 attempt of :func:`tetrahedralize` with gmsh 3-D algorithm ``algorithm``."""
    with _gmsh_session("hcg_fe2_volume") as gmsh:
        occ = gmsh.model.occ
        vol = shape.add_to_occ(occ)
        ptags = [occ.addPoint(float(x), float(y), float(z), _HUGE_SIZE) for x, y, z in pts]
        occ.synchronize()
        if ptags:
            gmsh.model.mesh.embed(0, ptags, 3, vol)
        _set_surface_options(gmsh, spacing)
        _generate(gmsh, 2, "surface mesh (pass 2)")
        gmsh.option.setNumber("Mesh.MeshSizeMin", _HUGE_SIZE)
        gmsh.option.setNumber("Mesh.MeshSizeMax", _HUGE_SIZE)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.Algorithm3D", algorithm)
        _generate(gmsh, 3, "constrained tetrahedralization")
        tags, xyz, _ = gmsh.model.mesh.getNodes(-1, -1, False, False)
        _, tri_tags = gmsh.model.mesh.getElementsByType(2)
        _, tet_tags = gmsh.model.mesh.getElementsByType(4)
    tags = np.asarray(tags, np.int64)
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    tri_tags = np.asarray(tri_tags, np.int64).reshape(-1, 3)
    tet_tags = np.asarray(tet_tags, np.int64).reshape(-1, 4)
    tags, first = np.unique(tags, return_index=True)
    xyz = xyz[first]
    # keep only nodes used by the 2-D/3-D elements (CAD points of embedded entities are used)
    used_tags = np.unique(np.concatenate([tri_tags.ravel(), tet_tags.ravel()]))
    keep = np.isin(tags, used_tags)
    tags, xyz = tags[keep], xyz[keep]

    dist, idx = tree.query(xyz, k=1, distance_upper_bound=tol)
    bad = ~np.isfinite(dist)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        d_near, i_near = tree.query(xyz[j])
        kind = "surface node" if i_near < s else "interior point"
        raise MeshingError(
            f"gmsh created {int(bad.sum())} nodes that match no input node (Steiner points or moved surface "
            f"nodes), e.g. {xyz[j].tolist()} at {d_near:.3g} mm from {kind} {int(i_near)}; "
            "check that the spacing equals the one used for build_surface_mesh and that interior points "
            "keep a clearance from the surface")
    counts = np.bincount(idx, minlength=all_nodes.shape[0])
    if np.any(counts > 1):
        raise MeshingError("several gmsh nodes match the same input node")
    if np.any(counts == 0):
        missing = np.flatnonzero(counts == 0)
        n_surf = int(np.sum(missing < s))
        raise MeshingError(f"{missing.size} input nodes are missing from the gmsh mesh ({n_surf} surface nodes, "
                           f"{missing.size - n_surf} interior points), e.g. node {int(missing[0])}")
    lookup = np.full(int(tags.max()) + 1, -1, np.int64)
    lookup[tags] = idx
    tri = lookup[tri_tags]
    if not np.array_equal(_face_keys(tri, s + pts.shape[0]), _face_keys(surface.triangles, s + pts.shape[0])):
        raise MeshingError("the pass-2 surface triangulation differs from the one of build_surface_mesh "
                           "(same shape and spacing are required)")
    tets = lookup[tet_tags]
    if tets.shape[0] == 0:
        raise MeshingError("gmsh produced no tetrahedra")
    return _clean_orient(all_nodes, tets)


def _face_keys(tri: np.ndarray, n: int) -> np.ndarray:
    t = np.sort(tri, axis=1).astype(np.int64)
    return np.sort((t[:, 0] * n + t[:, 1]) * n + t[:, 2])


def _clean_orient(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Drop tets with ``|V| < 1e-10·(mean edge)³``, orient the rest positively, sort rows."""
    x = nodes[tets]
    e1, e2, e3 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    vol = np.einsum("ij,ij->i", e1, np.cross(e2, e3)) / 6.0
    edges = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    mean_edge = sum(np.linalg.norm(x[:, i] - x[:, j], axis=1) for i, j in edges) / 6.0
    ok = np.abs(vol) >= DEGENERATE_REL_VOL * mean_edge**3
    tets = tets[ok].copy()
    neg = vol[ok] < 0.0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    return _canonical_tets(tets)


def _canonical_tets(tets: np.ndarray) -> np.ndarray:
    """Order-independent form: ids sorted ascending up to an even permutation, rows sorted.

    Keeps each tet's orientation (an even permutation of its nodes), so the output does not
    depend on the order in which gmsh reports the elements.
    """
    perm = np.argsort(tets, axis=1, kind="stable")
    inversions = np.zeros(tets.shape[0], np.int64)
    for i in range(4):
        for j in range(i + 1, 4):
            inversions += perm[:, i] > perm[:, j]
    out = np.take_along_axis(tets, perm, axis=1)
    odd = (inversions % 2) == 1
    out[odd] = out[odd][:, [0, 1, 3, 2]]
    out = out[np.lexsort((out[:, 3], out[:, 2], out[:, 1], out[:, 0]))]
    return np.ascontiguousarray(out, np.int64)



