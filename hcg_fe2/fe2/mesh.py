# SPDX-License-Identifier: MIT
"""Macro meshes of FE²: linear tetrahedra of a specimen shape with named boundary surfaces.

Owns the gmsh → DOLFINx step of the macro problem: the shape (``hcg_fe2.geometry.shapes``) is
meshed by gmsh on rank 0 with P1 tetrahedra of a target size, every boundary surface gets a
physical group, and ``dolfinx.io.gmshio.model_to_mesh`` distributes the mesh over the
communicator with the deterministic partitioner of ``hcg_fe2.mesh_partition`` (the same
partition on every run; cells of the input order, so ``mesh.topology.original_cell_index`` is a
partition-independent cell id).

Surface names: surfaces on the planes of the bounding box are called ``xmin``, ``xmax``,
``ymin``, ``ymax``, ``zmin``, ``zmax`` (aliases ``bottom`` = ``zmin``, ``top`` = ``zmax``);
any other surface is ``surface<k>`` (k = its gmsh tag). Several CAD faces on one plane share
the name. A :class:`SurfaceRegion` names the part of a surface whose facet midpoints lie in an
axis-aligned box (supports and loading strips without contact plates, docs/fe2.md, "Partial
surfaces"); :meth:`MacroMesh.add_region` registers it. Does not own the specimen CAD
(``shapes``) nor the LDPM meshing (``gmsh_mesh``).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.geometry.gmsh_mesh import _gmsh_session
from hcg_fe2.mesh_partition import deterministic_cell_partitioner

log = logging.getLogger(__name__)

__all__ = ["MacroMesh", "SurfaceRegion", "build_macro_mesh", "PLANE_TAGS", "SURFACE_ALIASES", "REGION_AXES"]

#: Physical tags of the bounding-box planes.
PLANE_TAGS = {"xmin": 1, "xmax": 2, "ymin": 3, "ymax": 4, "zmin": 5, "zmax": 6}
#: Extra names of planes.
SURFACE_ALIASES = {"bottom": "zmin", "top": "zmax"}
_OTHER_TAG0 = 100
#: Axes of a region box.
REGION_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class SurfaceRegion:
    """The facets of a named surface whose midpoints lie in an axis-aligned box.

    Attributes:
        name: the name of the part (used like a surface name: bcs, reactions, history columns).
        surface: the name of the parent surface (``bottom``, ``xmin``, ...).
        bounds: ((axis 0..2, min, max), ...) in mm, one entry per restricted axis (min < max).
        where: the configuration entry, for messages (e.g. ``bc.2.region``).
    """

    name: str
    surface: str
    bounds: tuple
    where: str = "region"

    @classmethod
    def from_table(cls, name: str, surface: str, table, where: str) -> "SurfaceRegion":
        """Parse ``{ x = [min, max], ... }`` (any of x, y, z; mm); InputError naming ``where``."""
        if not isinstance(table, dict) or not table:
            raise InputError(f"{where} = {table!r} must be a table of axis ranges, e.g. {{ x = [250.0, 350.0] }}")
        bounds = []
        for key, rng in table.items():
            if key not in REGION_AXES:
                raise InputError(f"{where}: unknown axis {key!r}; allowed: {', '.join(REGION_AXES)}")
            ok = isinstance(rng, (list, tuple)) and len(rng) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in rng)
            if not ok:
                raise InputError(f"{where}.{key} = {rng!r} must be [min, max] in mm (two finite numbers)")
            lo, hi = float(rng[0]), float(rng[1])
            if not lo < hi:
                raise InputError(f"{where}.{key} = [{lo:g}, {hi:g}]: min must be < max (mm)")
            bounds.append((REGION_AXES.index(key), lo, hi))
        return cls(str(name), str(surface), tuple(sorted(bounds)), where)

    def describe(self) -> str:
        return ", ".join(f"{REGION_AXES[a]} in [{lo:g}, {hi:g}]" for a, lo, hi in self.bounds)

    def check_overlaps(self, bounds) -> None:
        """InputError if the box misses the specimen's bounding box ``(lo, hi)`` on some axis."""
        lo, hi = (np.asarray(b, float) for b in bounds)
        for a, r0, r1 in self.bounds:
            if r1 < lo[a] or r0 > hi[a]:
                raise InputError(f"{self.where}.{REGION_AXES[a]} = [{r0:g}, {r1:g}] mm lies outside the specimen "
                                 f"({REGION_AXES[a]} from {lo[a]:g} to {hi[a]:g} mm)")

    def select(self, midpoints) -> np.ndarray:
        """(k,) bool: which of (k, 3) facet midpoints lie in the box (bounds included)."""
        x = np.asarray(midpoints, float).reshape(-1, 3)
        inside = np.ones(x.shape[0], bool)
        for a, lo, hi in self.bounds:
            inside &= (x[:, a] >= lo) & (x[:, a] <= hi)
        return inside


@dataclass
class MacroMesh:
    """A distributed P1 tetrahedral mesh with named boundary surfaces.

    Attributes:
        mesh: ``dolfinx.mesh.Mesh`` (tetrahedra, mm).
        facet_tags: ``MeshTags`` of the boundary facets (values = surface tags).
        surfaces: {name: physical tag}, aliases included.
        element_size: target element size, mm.
        n_cells: global number of cells.
        shape: description of the shape (dict).
    """

    mesh: object
    facet_tags: object
    surfaces: dict
    element_size: float
    n_cells: int
    shape: dict = field(default_factory=dict)
    regions: dict = field(default_factory=dict)

    def surface_tag(self, name: str) -> int:
        """Physical tag of a named surface; InputError listing the names otherwise."""
        if name not in self.surfaces:
            raise InputError(f"surface {name!r} is unknown; surfaces of this mesh: {', '.join(self.surfaces)}")
        return int(self.surfaces[name])

    def surface_facets(self, name: str) -> np.ndarray:
        """Local indices of the facets of a named surface or registered region (this rank)."""
        if name in self.regions:
            return self.regions[name][1]
        tag = self.surface_tag(name)
        return self.facet_tags.indices[self.facet_tags.values == tag]

    def add_region(self, region: SurfaceRegion) -> int:
        """Register a :class:`SurfaceRegion` under its name (collective); the global facet count.

        Raises:
            InputError (on every rank): the name is a surface name or another region's, the
            parent surface is unknown, or no facet midpoint of the surface lies in the box.
        """
        from mpi4py import MPI

        from dolfinx.mesh import compute_midpoints

        if region.name in self.surfaces:
            raise InputError(f"{region.where}: the name {region.name!r} is a surface of the mesh; choose another name")
        if region.name in self.regions:
            if self.regions[region.name][0] == region:
                return int(self.regions[region.name][2])
            raise InputError(f"{region.where}: the name {region.name!r} is already used by another region")
        facets = self.surface_facets(region.surface)
        msh = self.mesh
        fdim = msh.topology.dim - 1
        mid = compute_midpoints(msh, fdim, facets) if facets.size else np.zeros((0, 3))
        # a facet may be seen by two ranks: count the facets of owned cells only, for the message
        sel = facets[region.select(mid)].astype(np.int32)
        owned = _owned_facets(msh, sel)
        n_glob = int(msh.comm.allreduce(int(owned.size), op=MPI.SUM))
        if n_glob == 0:
            raise InputError(f"{region.where}: no facet of surface {region.surface!r} has its midpoint in "
                             f"{region.describe()} (mm); widen the range (element size {self.element_size:g} mm)")
        self.regions[region.name] = (region, sel, n_glob)
        return n_glob

    def describe_regions(self) -> dict:
        """{name: {surface, box, facets}} of the registered regions (run.json)."""
        return {name: {"surface": r.surface, "box_mm": {REGION_AXES[a]: [lo, hi] for a, lo, hi in r.bounds},
                       "facets": int(n)} for name, (r, _, n) in self.regions.items()}

    def global_cell_index(self) -> np.ndarray:
        """(n_owned,) int64 partition-independent index of each owned cell (gmsh input order)."""
        n_own = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        return np.asarray(self.mesh.topology.original_cell_index[:n_own], np.int64)


def _owned_facets(msh, facets) -> np.ndarray:
    """The facets of a list that belong to an owned cell of this rank."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    f2c = msh.topology.connectivity(tdim - 1, tdim)
    n_own = msh.topology.index_map(tdim).size_local
    keep = [f for f in facets if f2c.links(int(f))[0] < n_own]
    return np.asarray(keep, np.int32)


def _classify_surfaces(gmsh, shape) -> dict:
    """{physical tag: (name, [gmsh surface tags])} by the bounding-box planes."""
    lo, hi = (np.asarray(v, float) for v in shape.bounds())
    size = float(np.max(hi - lo))
    tol = 1e-7 * size
    groups: dict = {}
    for _, s in gmsh.model.getEntities(2):
        b = np.asarray(gmsh.model.getBoundingBox(2, s), float)
        smin, smax = b[:3], b[3:]
        name = None
        for axis, ax in enumerate("xyz"):
            if smax[axis] - smin[axis] < tol:
                if abs(smin[axis] - lo[axis]) < tol:
                    name = f"{ax}min"
                elif abs(smin[axis] - hi[axis]) < tol:
                    name = f"{ax}max"
        if name is None:
            tag, name = _OTHER_TAG0 + int(s), f"surface{int(s)}"
        else:
            tag = PLANE_TAGS[name]
        groups.setdefault(tag, (name, []))[1].append(int(s))
    return groups


def _model_to_mesh(gmshio, model, comm):
    """``gmshio.model_to_mesh`` (model on rank 0) with the deterministic cell partitioner.
    DOLFINx 0.5.2's function takes no partitioner; it calls the ``create_mesh`` of its module,
    which is swapped for the duration of the call."""
    from functools import partial

    from dolfinx import mesh as dmesh

    saved = gmshio.create_mesh
    gmshio.create_mesh = partial(dmesh.create_mesh, partitioner=deterministic_cell_partitioner())
    try:
        return gmshio.model_to_mesh(model, comm, 0, gdim=3)
    finally:
        gmshio.create_mesh = saved


def build_macro_mesh(shape, element_size: float, comm=None) -> MacroMesh:
    """Mesh a shape with P1 tetrahedra (gmsh on rank 0) and distribute it (collective).

    Args:
        shape: a shape of ``hcg_fe2.geometry.shapes`` (``add_to_occ`` returning a volume tag or a list
            of them, ``bounds``); a shape with
            ``mesh_size(x, y, z, h)`` and ``max_mesh_size(h)`` grades the mesh (sizes from h
            where the shape says, e.g. fine only where a crack will run); one that also has
            ``min_mesh_size(h)`` may go below h (e.g. at a notch tip).
        element_size: target edge length, mm (> 0, ≤ the largest dimension).
        comm: MPI communicator (default COMM_WORLD).

    Returns:
        :class:`MacroMesh`.

    Raises:
        InputError: bad element size (on every rank).
        RuntimeError: gmsh failed (on every rank).
    """
    from mpi4py import MPI

    from dolfinx.io import gmshio

    comm = MPI.COMM_WORLD if comm is None else comm
    h = require_positive("mesh.element_size", element_size, "mm")
    lo, hi = (np.asarray(v, float) for v in shape.bounds())
    if h > float(np.max(hi - lo)):
        raise InputError(f"mesh.element_size = {h:g} mm exceeds the specimen size {float(np.max(hi - lo)):g} mm")
    desc = shape.describe() if hasattr(shape, "describe") else {"kind": getattr(shape, "kind", "?")}
    if comm.rank == 0:
        with _gmsh_session("hcg_fe2_macro") as gmsh:
            err, surfaces = None, {}
            try:
                vol = shape.add_to_occ(gmsh.model.occ)        # one volume tag, or a list of them
                gmsh.model.occ.synchronize()
                groups = _classify_surfaces(gmsh, shape)
                gmsh.model.addPhysicalGroup(3, [int(v) for v in np.atleast_1d(vol)], 1)
                for tag, (name, ents) in sorted(groups.items()):
                    gmsh.model.addPhysicalGroup(2, ents, tag)
                    gmsh.model.setPhysicalName(2, tag, name)
                    surfaces[name] = tag
                # a shape may grade the mesh: mesh_size(x, y, z, h) -> size at a point (≥ h, or
                # ≥ min_mesh_size(h) if the shape has one)
                graded = getattr(shape, "mesh_size", None)
                finest = getattr(shape, "min_mesh_size", None)
                gmsh.option.setNumber("Mesh.MeshSizeMin", h if graded is None or finest is None else float(finest(h)))
                gmsh.option.setNumber("Mesh.MeshSizeMax", h if graded is None else float(shape.max_mesh_size(h)))
                if graded is not None:
                    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
                    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
                    gmsh.model.mesh.setSizeCallback(lambda dim, tag, x, y, z, *_: float(graded(x, y, z, h)))
                gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
                gmsh.option.setNumber("Mesh.Algorithm", 6)
                gmsh.option.setNumber("Mesh.Algorithm3D", 1)
                gmsh.option.setNumber("Mesh.ElementOrder", 1)
                gmsh.model.mesh.generate(3)
            except Exception as exc:  # gmsh raises bare Exceptions
                err = f"gmsh failed to mesh the macro specimen: {exc}"
            comm.bcast((err, surfaces), root=0)
            if err is not None:
                raise RuntimeError(err)
            msh, _, ft = _model_to_mesh(gmshio, gmsh.model, comm)
    else:
        err, surfaces = comm.bcast(None, root=0)
        if err is not None:
            raise RuntimeError(err)
        msh, _, ft = _model_to_mesh(gmshio, None, comm)
    for alias, name in SURFACE_ALIASES.items():
        if name in surfaces:
            surfaces[alias] = surfaces[name]
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    n_cells = msh.topology.index_map(tdim).size_global
    log.info("macro mesh: %d tetrahedra (h = %g mm), surfaces %s, %d rank(s)", n_cells, h,
             ", ".join(surfaces), comm.size)
    return MacroMesh(mesh=msh, facet_tags=ft, surfaces=surfaces, element_size=h, n_cells=int(n_cells), shape=desc)
