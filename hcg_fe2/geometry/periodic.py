# SPDX-License-Identifier: MIT
"""The periodic LDPM RVE: image particles, periodic Delaunay (one copy per tet), periodic facets.

Owns :class:`PeriodicRVE`, :func:`generate_periodic_rve`, :func:`build_periodic_rve_from_points`
and the periodic Delaunay :func:`periodic_delaunay` (docs/ldpm_geometry.md, 'Periodic RVE
geometry'). Does not own
the particle placement (``hcg_fe2.ldpm.placement``), the mix (``hcg_fe2.geometry.mix``) or the
facet/cell kernels (``hcg_fe2.ldpm.tessellation``), which it calls.

Conventions (mm, t):

* The cell is the cube ``[0, L)³``; the N master particle centres lie in it.
* A tetrahedron vertex is a pair (master id, image shift ``s ∈ {-1,0,1}³``) placed at
  ``X = nodes[id] + L·s`` (the *unwrapped* position). Its fluctuation DOFs are the master's.
* Exactly one copy of every periodic tetrahedron is kept: the copy whose vertex with the
  smallest master id has zero shift. So ``tet_shifts`` is relative to that vertex and two
  kept tetrahedra are never lattice translates of each other.
* Facets are built by the LDPM kernel from the unwrapped vertex positions; ``facet_shift_a`` /
  ``facet_shift_b`` give the shifts of ``node_a`` / ``node_b`` within the facet's tetrahedron, so
  ``nodes[b] + L·s_b − nodes[a] − L·s_a`` is the true edge vector (never the minimum image by
  accident: every edge is checked to be shorter than L/2, so both agree).
* An RVE is refused (InputError "RVE too small") if a tetrahedron joins a particle to one of
  its own images or has an edge ≥ L/2.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import Delaunay

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.geometry.mix import sample_fuller_diameters
from hcg_fe2.ldpm.placement import place_particles_periodic
from hcg_fe2.ldpm.tessellation import build_facets, cell_properties

log = logging.getLogger(__name__)

#: Default concrete density, t/mm³ (2400 kg/m³), used when no mix is given.
DEFAULT_DENSITY = 2.4e-9

#: The smallest box edge allowed by :func:`generate_periodic_rve`, as a multiple of da.
#: Every Delaunay edge must be shorter than L/2 (so that the edge is the minimum image and no
#: particle meets its own image). The longest edges of a Fuller packing are about 1.7–2.0·da
#: whatever L (measured for the "benchmark" and "C40" mixes), so below 4·da most RVEs would be
#: refused; at 4·da a few per cent still are (another seed or a larger box fixes that).
MIN_BOX_LENGTH_FACTOR = 4.0

#: The 27 image shifts, (27, 3) int8; index 13 is the zero shift.
SHIFTS = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)], dtype=np.int8)

#: Local (a, b) node pair of facet k of a tetrahedron (docs/ldpm_geometry.md, 'The 12 facets').
FACET_PAIRS = np.array([[0, 1], [0, 1], [0, 2], [0, 2], [0, 3], [0, 3],
                        [1, 2], [1, 2], [1, 3], [1, 3], [2, 3], [2, 3]], dtype=np.int64)

#: Qhull options of the extended Delaunay (scipy always adds "Qt"): Qbb scales the last
#: coordinate, Qc keeps coplanar points, Qz adds a point at infinity (cospherical input), Q12
#: allows wide facets.
QHULL_OPTIONS = "Qbb Qc Qz Q12"

_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], dtype=np.int64)


@dataclass
class PeriodicDelaunay:
    """One copy of every tetrahedron of the periodic Delaunay triangulation.

    Attributes:
        tets: (T, 4) int64 master ids, positively oriented in unwrapped coordinates.
        tet_shifts: (T, 4, 3) int8 image shifts; the vertex with the smallest master id has 0.
        tet_points: (T, 4, 3) unwrapped vertex positions ``nodes[tets] + L·tet_shifts``, mm.
        margin: thickness of the image layer that was used, mm.
        n_extended: number of points (masters + images) given to Qhull.
        n_removed: degenerate (zero-volume) tetrahedra dropped.
        max_edge_length: longest tetrahedron edge, mm.
    """

    tets: np.ndarray
    tet_shifts: np.ndarray
    tet_points: np.ndarray
    margin: float
    n_extended: int
    n_removed: int
    max_edge_length: float


@dataclass
class PeriodicRVE:
    """A periodic LDPM representative volume element (mm, t).

    Attributes:
        box_length: cube edge L, mm; the cell is ``[0, L)³``.
        nodes: (N, 3) master particle centres in ``[0, L)³``, mm.
        diameters: (N,) particle diameters, mm (all > 0: a periodic RVE has no surface nodes).
        tets: (T, 4) master ids of the kept tetrahedra.
        tet_shifts: (T, 4, 3) int8 image shifts: vertex j of tet t is at
            ``nodes[tets[t, j]] + L·tet_shifts[t, j]``.
        facets: ``FacetData`` built from the unwrapped tetrahedra, 12 per tet (row 12t+k).
        facet_shift_a: (F, 3) int8 image shift of ``facets.node_a`` within its tetrahedron.
        facet_shift_b: (F, 3) int8 image shift of ``facets.node_b`` within its tetrahedron.
        cells: ``CellData`` (cell volume, mass, rotational inertia per master particle).
        mix: the ``MixDesign`` or None.
        seed: placement seed, or None for given points.
        min_diameter: d0, mm.
        density: concrete density, t/mm³.
        target_particle_volume: simulated particle volume V_a0 asked for, mm³ (nan if unknown).
        margin: thickness of the image layer used by the Delaunay, mm.
        max_edge_length: longest tetrahedron edge, mm (< L/2 by construction).
        n_removed_tets: degenerate (zero-volume) tetrahedra dropped from the Delaunay.
        timings: wall time of each stage, s.
    """

    box_length: float
    nodes: np.ndarray
    diameters: np.ndarray
    tets: np.ndarray
    tet_shifts: np.ndarray
    facets: object
    facet_shift_a: np.ndarray
    facet_shift_b: np.ndarray
    cells: object
    mix: object = None
    seed: int | None = None
    min_diameter: float = float("nan")
    density: float = DEFAULT_DENSITY
    target_particle_volume: float = float("nan")
    margin: float = float("nan")
    max_edge_length: float = float("nan")
    n_removed_tets: int = 0
    timings: dict = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])

    @property
    def n_facets(self) -> int:
        return int(self.facets.area.shape[0])

    @property
    def volume(self) -> float:
        """Cell volume L³, mm³."""
        return float(self.box_length) ** 3

    @property
    def placed_particle_volume(self) -> float:
        """Σ π d³/6 over the particles, mm³."""
        return float(np.pi / 6.0 * np.sum(self.diameters**3))

    def tet_points(self) -> np.ndarray:
        """(T, 4, 3) unwrapped vertex positions, mm."""
        return self.nodes[self.tets] + self.box_length * self.tet_shifts

    def edge_vectors(self) -> np.ndarray:
        """(F, 3) true (unwrapped) edge vector x_b − x_a of every facet, mm."""
        L = self.box_length
        a, b = self.facets.node_a, self.facets.node_b
        return self.nodes[b] + L * self.facet_shift_b - self.nodes[a] - L * self.facet_shift_a

    def longest_edge(self) -> float:
        """Longest tetrahedron edge, mm, measured between the unwrapped (image-shifted) vertices.

        Uses the value of the Delaunay run when known; an RVE read from a file recomputes it from
        ``tet_points()`` (the same edges, so the same number).
        """
        if np.isfinite(self.max_edge_length):
            return float(self.max_edge_length)
        if self.n_tets == 0:
            return 0.0
        p = self.tet_points()
        edges = p[:, _EDGES[:, 1]] - p[:, _EDGES[:, 0]]
        return float(np.sqrt(np.max(np.einsum("tei,tei->te", edges, edges))))

    def summary(self) -> dict:
        """Counts and volumes a user wants to see after generation."""
        return {
            "box_length_mm": float(self.box_length),
            "volume_mm3": self.volume,
            "particles": self.n_particles,
            "tets": self.n_tets,
            "facets": self.n_facets,
            "tets_per_particle": self.n_tets / max(self.n_particles, 1),
            "placed_particle_volume_mm3": self.placed_particle_volume,
            "target_particle_volume_mm3": float(self.target_particle_volume),
            "particle_volume_fraction": self.placed_particle_volume / self.volume,
            "tet_volume_mm3": float(np.sum(self.facets.volume_signed)),
            "cell_volume_mm3": float(np.sum(self.cells.volume_signed)),
            "max_edge_length_mm": self.longest_edge(),
            # the image-layer thickness is a detail of the Delaunay run, not stored in the HDF5
            # file: null (not NaN, which is not JSON) for an RVE read back from a file
            "margin_mm": float(self.margin) if np.isfinite(self.margin) else None,
            "removed_degenerate_tets": int(self.n_removed_tets),
            "seed": self.seed,
        }


# ----------------------------------------------------------------------------- periodic Delaunay
def extended_points(centres: np.ndarray, box_length: float, margin: float):
    """Masters plus the images that fall in the layer ``[-margin, L + margin)³``.

    Args:
        centres: (N, 3) master centres in ``[0, L)³``, mm.
        box_length: L, mm.
        margin: layer thickness, mm, in (0, L].

    Returns:
        ``(points (M, 3), master (M,) int64, shift (M, 3) int8)`` with
        ``points = centres[master] + L·shift``; the N masters come first, in order.
    """
    L = float(box_length)
    n = centres.shape[0]
    order = np.argsort(np.any(SHIFTS != 0, axis=1), kind="stable")   # zero shift first
    pts, mid, sh = [], [], []
    for s in SHIFTS[order]:
        p = centres + L * s.astype(np.float64)
        inside = np.all((p >= -margin) & (p < L + margin), axis=1)
        idx = np.nonzero(inside)[0]
        pts.append(p[idx])
        mid.append(idx)
        sh.append(np.broadcast_to(s, (idx.size, 3)))
    points = np.ascontiguousarray(np.concatenate(pts))
    master = np.concatenate(mid).astype(np.int64)
    shift = np.ascontiguousarray(np.concatenate(sh)).astype(np.int8)
    assert np.array_equal(master[:n], np.arange(n))
    return points, master, shift


def _signed_volumes(p: np.ndarray) -> np.ndarray:
    """(T,) signed volumes of tetrahedra with vertices p (T, 4, 3)."""
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def _circumspheres(p: np.ndarray):
    """Circumcentres (T, 3) and radii (T,) of tetrahedra p (T, 4, 3); nan for flat ones."""
    m = p[:, 1:] - p[:, :1]                                  # (T, 3, 3) rows a, b, c
    rhs = 0.5 * np.einsum("tij,tij->ti", m, m)
    det = np.linalg.det(m)
    ok = np.abs(det) > 1e-14 * np.einsum("tij,tij->t", m, m) ** 1.5
    x = np.full((p.shape[0], 3), np.nan)
    if np.any(ok):
        x[ok] = np.linalg.solve(m[ok], rhs[ok][:, :, None])[:, :, 0]
    return p[:, 0] + x, np.linalg.norm(x, axis=1)


def _too_small(L: float, why: str) -> InputError:
    return InputError(f"RVE too small: box_length = {L:g} mm {why}; use a larger box_length "
                      f"(generate_periodic_rve asks for at least {MIN_BOX_LENGTH_FACTOR:g}·da)")


def periodic_delaunay(centres, box_length: float, *, margin: float | None = None) -> PeriodicDelaunay:
    """Periodic Delaunay triangulation of points in ``[0, L)³``, one copy per tetrahedron.

    Builds the Delaunay triangulation of the masters plus their images in a layer of thickness
    ``margin`` and keeps a tetrahedron iff its vertex with the smallest master id has zero
    shift. Every kept tetrahedron is checked to be a true periodic Delaunay tetrahedron (its
    circumsphere lies inside the image layer, where all periodic points are present); if not,
    the layer is thickened (×1.5, up to L) and the triangulation redone. The kept tetrahedra
    are then checked to tile the cell: Σ V = L³.

    Args:
        centres: (N, 3) master centres in ``[0, L)³``, mm; N ≥ 4, not cospherical-degenerate.
        box_length: L, mm.
        margin: initial image-layer thickness, mm; default ``min(L, 3·(L³/N)^(1/3))``.

    Returns:
        :class:`PeriodicDelaunay`.

    Raises:
        InputError: a tetrahedron joins a particle to its own image, or has an edge ≥ L/2
            ("RVE too small"); points outside ``[0, L)³``; or the kept tetrahedra do not tile the
            cell (degenerate, e.g. lattice, input).
    """
    L = require_positive("box_length", box_length, "mm")
    x = np.ascontiguousarray(centres, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 4:
        raise InputError(f"centres must have shape (N, 3) with N >= 4, got {x.shape}")
    if not np.all(np.isfinite(x)) or x.min() < 0.0 or x.max() >= L:
        raise InputError(f"centres must lie in [0, box_length)³ = [0, {L:g})³ mm")
    n = x.shape[0]
    m = min(L, 3.0 * (L**3 / n) ** (1.0 / 3.0)) if margin is None else require_positive("margin", margin, "mm")
    m = min(m, L)
    tol = 1e-9 * L
    while True:
        pts, master, shift = extended_points(x, L, m)
        tri = Delaunay(pts, qhull_options=QHULL_OPTIONS)
        simp = tri.simplices.astype(np.int64)
        mids, shs = master[simp], shift[simp]                  # (T,4), (T,4,3)
        in_cell = np.all(shs == 0, axis=2)                     # (T,4)
        cand = np.any(in_cell, axis=1)
        simp, mids, shs, in_cell = simp[cand], mids[cand], shs[cand], in_cell[cand]
        jmin = np.argmin(mids, axis=1)
        keep = in_cell[np.arange(mids.shape[0]), jmin]
        p = pts[simp]
        cc, r = _circumspheres(p)
        # nearly flat tets (cospherical input) have ill-defined circumspheres: exempt them if
        # they are far too short to reach the hull of the extended set; the tiling check stays
        e = p[:, _EDGES[:, 1]] - p[:, _EDGES[:, 0]]
        lmax = np.sqrt(np.max(np.einsum("tei,tei->te", e, e), axis=1))
        flat = ~np.isfinite(r) | ((np.abs(_signed_volumes(p)) < 1e-9 * lmax**3) & (lmax < 0.5 * m))
        inside = flat | np.all((cc - r[:, None] > -m + tol) & (cc + r[:, None] < L + m - tol), axis=1)
        if np.all(inside[keep]):
            break
        if m >= L:
            raise _too_small(L, "has Delaunay tetrahedra wider than the cell")
        log.info("periodic Delaunay: image layer %.3g mm too thin, thickening", m)
        m = min(L, 1.5 * m)
    # every candidate with a genuine circumsphere: no particle may meet its own image
    srt = np.sort(mids[inside], axis=1)
    if np.any(srt[:, 1:] == srt[:, :-1]):
        raise _too_small(L, "gives a tetrahedron that joins a particle to its own image")
    mids, shs, p = mids[keep], shs[keep], p[keep]
    edges = p[:, _EDGES[:, 1]] - p[:, _EDGES[:, 0]]
    max_edge = float(np.sqrt(np.max(np.einsum("tei,tei->te", edges, edges))))
    if max_edge >= 0.5 * L:
        raise _too_small(L, f"gives a Delaunay edge of {max_edge:.4g} mm ≥ L/2 = {0.5 * L:g} mm")
    vol = _signed_volumes(p)
    degenerate = np.abs(vol) <= 1e-10 * L**3 / max(vol.size, 1)
    n_removed = int(np.count_nonzero(degenerate))
    mids, shs, p, vol = mids[~degenerate], shs[~degenerate], p[~degenerate], vol[~degenerate]
    neg = vol < 0.0
    for arr in (mids, shs, p):                                 # orient positively: swap 2 ↔ 3
        arr[neg, 2], arr[neg, 3] = arr[neg, 3].copy(), arr[neg, 2].copy()
    total = float(np.sum(np.abs(vol)))
    if abs(total - L**3) > 1e-9 * L**3:
        raise InputError(f"periodic Delaunay failed to tile the cell (Σ V = {total:.12g} mm³ ≠ L³ = "
                         f"{L**3:.12g} mm³): degenerate (cospherical/lattice) centres; perturb them")
    return PeriodicDelaunay(tets=np.ascontiguousarray(mids), tet_shifts=np.ascontiguousarray(shs),
                            tet_points=np.ascontiguousarray(p), margin=float(m), n_extended=int(pts.shape[0]),
                            n_removed=n_removed, max_edge_length=max_edge)


# ----------------------------------------------------------------------------- RVE builders
def build_periodic_rve_from_points(centres, diameters, box_length: float, d0: float,
                                   density: float = DEFAULT_DENSITY, *, margin: float | None = None,
                                   **kwargs) -> PeriodicRVE:
    """Tessellate given periodic particles: periodic Delaunay, LDPM facets, cells.

    Args:
        centres: (N, 3) particle centres, mm; wrapped into ``[0, L)³`` (mod L).
        diameters: (N,) particle diameters, mm, all > 0.
        box_length: L, mm.
        d0: minimum aggregate diameter, mm (recorded; > 0).
        density: concrete density, t/mm³.
        margin: initial image-layer thickness, mm (see :func:`periodic_delaunay`).
        **kwargs: further :class:`PeriodicRVE` fields (mix, seed, target_particle_volume, timings).

    Returns:
        :class:`PeriodicRVE`.

    Raises:
        InputError: bad shapes or values, or an RVE too small for its particles.
    """
    L = require_positive("box_length", box_length, "mm")
    d0 = require_positive("d0", d0, "mm")
    density = require_positive("density", density, "t/mm³")
    x = np.asarray(centres, dtype=np.float64)
    d = np.ascontiguousarray(diameters, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 4:
        raise InputError(f"centres must have shape (N, 3) with N >= 4, got {x.shape}")
    if d.shape != (x.shape[0],):
        raise InputError(f"diameters must have shape ({x.shape[0]},), got {d.shape}")
    if not (np.all(np.isfinite(d)) and np.all(d > 0.0)):
        raise InputError("diameters must be finite and > 0 (a periodic RVE has no surface nodes)")
    x = np.mod(x, L)
    x[x >= L] = 0.0                                            # mod can round up to L
    x = np.ascontiguousarray(x)
    timings = kwargs.pop("timings", {})
    t0 = time.perf_counter()
    dt = periodic_delaunay(x, L, margin=margin)
    t1 = time.perf_counter()
    facets = build_facets(x, d, dt.tets, tet_points=dt.tet_points)
    cells = cell_properties(facets, x.shape[0], density)
    k = np.arange(facets.area.shape[0]) % 12
    t_of_f = np.asarray(facets.tet, dtype=np.int64)
    shift_a = np.ascontiguousarray(dt.tet_shifts[t_of_f, FACET_PAIRS[k, 0]])
    shift_b = np.ascontiguousarray(dt.tet_shifts[t_of_f, FACET_PAIRS[k, 1]])
    t2 = time.perf_counter()
    timings.update(delaunay_s=t1 - t0, tessellation_s=t2 - t1)
    if dt.n_removed:
        log.info("periodic RVE: removed %d degenerate tetrahedra", dt.n_removed)
    return PeriodicRVE(box_length=L, nodes=x, diameters=d, tets=dt.tets, tet_shifts=dt.tet_shifts,
                       facets=facets, facet_shift_a=shift_a, facet_shift_b=shift_b, cells=cells,
                       min_diameter=d0, density=density, margin=dt.margin,
                       max_edge_length=dt.max_edge_length, n_removed_tets=dt.n_removed, timings=timings, **kwargs)


def min_box_length(mix) -> float:
    """Smallest box edge accepted by :func:`generate_periodic_rve`: 4·da, mm."""
    return MIN_BOX_LENGTH_FACTOR * float(mix.max_aggregate_diameter)


def generate_periodic_rve(mix, box_length: float, seed: int, *, margin: float | None = None) -> PeriodicRVE:
    """Generate a periodic RVE: Fuller diameters, periodic placement, periodic Delaunay, facets.

    Args:
        mix: ``MixDesign`` (d0, da, density, simulated particle volume).
        box_length: cube edge L, mm; at least :func:`min_box_length` = 4·da.
        seed: seed of ``numpy.random.default_rng`` (recorded), integer ≥ 0.
        margin: initial image-layer thickness, mm; default ``min(L, max(2·da, 0.35·L))``.

    Returns:
        :class:`PeriodicRVE`.

    Raises:
        InputError: bad seed, ``box_length`` < 4·da (before any work), or an RVE whose
            tessellation joins a particle to its own image or has an edge ≥ L/2.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed = {seed!r} must be an integer >= 0")
    L = require_positive("box_length", box_length, "mm")
    d0, da = float(mix.min_aggregate_diameter), float(mix.max_aggregate_diameter)
    l_min = min_box_length(mix)
    if L < l_min:
        raise InputError(f"RVE too small: box_length = {L:g} mm must be ≥ {MIN_BOX_LENGTH_FACTOR:g}·da = "
                         f"{l_min:g} mm (da = {da:g} mm)")
    if margin is None:
        margin = min(L, max(2.0 * da, 0.35 * L))
    else:
        margin = require_positive("margin", margin, "mm")
    rng = np.random.default_rng(int(seed))
    t0 = time.perf_counter()
    target = mix.simulated_particle_volume(L**3)
    diameters = sample_fuller_diameters(mix, target, rng)
    placement = place_particles_periodic(diameters, L, d0, rng)
    t1 = time.perf_counter()
    rve = build_periodic_rve_from_points(placement.centres, placement.diameters, L, d0, mix.density,
                                         margin=margin, mix=mix, seed=int(seed),
                                         target_particle_volume=float(target),
                                         timings={"placement_s": t1 - t0})
    rve.timings["total_s"] = time.perf_counter() - t0
    return rve
