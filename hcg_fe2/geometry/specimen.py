# SPDX-License-Identifier: MIT
"""The LDPM specimen object and the generation pipeline (mix → particles → Delaunay → facets).

Owns :class:`Specimen` (nodes, tetrahedra, facets, cells and provenance) and
:func:`generate_specimen`. Does not own the kernels (``hcg_fe2.ldpm``), the gmsh meshing
(``gmsh_mesh``) or file formats (``hcg_fe2.io``).

Node order: surface nodes first (diameter 0), then aggregate centres in placement order
(largest first) — the order of the Chrono Workbench files.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.geometry.gmsh_mesh import build_surface_mesh, tetrahedralize
from hcg_fe2.geometry.mix import sample_fuller_diameters
from hcg_fe2.geometry.reinforcement import discretize
from hcg_fe2.ldpm.placement import obstacle_sample_spacing, place_particles
from hcg_fe2.ldpm.tessellation import build_facets, cell_properties, clean_tets

log = logging.getLogger(__name__)

#: Fictitious diameter of surface nodes in the tessellation, as a multiple of d0
#: (docs/ldpm_geometry.md, 'Tessellation').
SURFACE_NODE_DIAMETER_FACTOR = 1.1


def tessellation_diameters(diameters: np.ndarray, min_diameter: float) -> np.ndarray:
    """Copy of ``diameters`` (mm) with zero-radius surface nodes given 1.1·d0
    (docs/ldpm_geometry.md, 'Tessellation')."""
    d = np.array(diameters, dtype=np.float64)
    d[d == 0.0] = SURFACE_NODE_DIAMETER_FACTOR * min_diameter
    return d


@dataclass
class Specimen:
    """A tessellated LDPM specimen (mm, t).

    Attributes:
        nodes: (N, 3) node coordinates, mm. Surface nodes first, then particle centres.
        diameters: (N,) particle diameters, mm; 0 marks a zero-radius surface node.
        tets: (T, 4) Delaunay tetrahedra (node ids), positively oriented.
        facets: per-facet geometry (``hcg_fe2.ldpm.tessellation.FacetData``), 12 per tet.
        cells: per-node cell volume, lumped mass and rotational inertia (``CellData``).
        min_diameter: d0 used for the surface-node fictitious diameter 1.1·d0, mm.
        density: concrete density used for the masses, t/mm³.
        surface_triangles: (S, 3) surface triangulation (node ids) or None (imported meshes).
        mix: the mix design (``MixDesign``) or None.
        shape: the shape object or None.
        seed: the seed of the particle placement, or None.
        target_particle_volume: simulated particle volume V_a0 asked for, mm³ (nan if unknown).
        source: how the specimen was made ("generated", "workbench:<prefix>", "hdf5:<file>").
        timings: wall time of each stage, s.
    """

    nodes: np.ndarray
    diameters: np.ndarray
    tets: np.ndarray
    facets: object
    cells: object
    min_diameter: float
    density: float
    surface_triangles: np.ndarray | None = None
    mix: object = None
    shape: object = None
    seed: int | None = None
    target_particle_volume: float = float("nan")
    source: str = "generated"
    timings: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def is_surface(self) -> np.ndarray:
        """(N,) bool: zero-radius surface node."""
        return self.diameters == 0.0

    @property
    def n_particles(self) -> int:
        return int(np.count_nonzero(self.diameters > 0.0))

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])

    @property
    def n_facets(self) -> int:
        return int(self.facets.area.shape[0])

    @property
    def placed_particle_volume(self) -> float:
        """Σ π d³/6 over the aggregates, mm³."""
        d = self.diameters[self.diameters > 0.0]
        return float(np.pi / 6.0 * np.sum(d**3))

    def tessellation_diameters(self) -> np.ndarray:
        """Diameters used by the tessellation: surface nodes get 1.1·d0 (docs/ldpm_geometry.md,
        'Tessellation')."""
        return tessellation_diameters(self.diameters, self.min_diameter)

    def summary(self) -> dict:
        """Counts and volumes a user wants to see after generation/import."""
        return {
            "particles": self.n_particles,
            "nodes": self.n_nodes,
            "surface_nodes": int(np.count_nonzero(self.is_surface)),
            "tets": self.n_tets,
            "facets": self.n_facets,
            "placed_particle_volume_mm3": self.placed_particle_volume,
            "target_particle_volume_mm3": self.target_particle_volume,
            "tet_volume_mm3": float(np.sum(self.facets.volume_signed)),
            "seed": self.seed,
        }


def tessellate_specimen(nodes, diameters, tets, min_diameter, density, **kwargs) -> Specimen:
    """Build facets and cells for given nodes/tets and return the :class:`Specimen`.

    Args:
        nodes: (N, 3) coordinates, mm.
        diameters: (N,) diameters, mm (0 = surface node).
        tets: (T, 4) node ids; degenerate tets are removed and the rest oriented positively.
        min_diameter: d0, mm (> 0).
        density: concrete density, t/mm³ (> 0).
        **kwargs: remaining :class:`Specimen` fields (mix, shape, seed, ...).
    """
    require_positive("d0 (min_diameter)", min_diameter, "mm")
    require_positive("density", density, "t/mm³")
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    diameters = np.ascontiguousarray(diameters, dtype=np.float64)
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    if nodes.ndim != 2 or nodes.shape[1] != 3:
        raise InputError(f"nodes must have shape (N, 3), got {nodes.shape}")
    if diameters.shape != (nodes.shape[0],):
        raise InputError(f"diameters must have shape ({nodes.shape[0]},), got {diameters.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4 or tets.size == 0:
        raise InputError(f"tets must have shape (T, 4) with T > 0, got {tets.shape}")
    if tets.min() < 0 or tets.max() >= nodes.shape[0]:
        raise InputError(f"tet node ids must lie in [0, {nodes.shape[0] - 1}]")
    timings = kwargs.pop("timings", {})
    t0 = time.perf_counter()
    tets, removed = clean_tets(nodes, tets)
    if removed:
        log.info("removed %d degenerate tetrahedra", removed)
    facets = build_facets(nodes, tessellation_diameters(diameters, min_diameter), tets)
    cells = cell_properties(facets, nodes.shape[0], density)
    timings["tessellation_s"] = time.perf_counter() - t0
    return Specimen(nodes=nodes, diameters=diameters, tets=tets, facets=facets, cells=cells,
                    min_diameter=float(min_diameter), density=float(density), timings=timings, **kwargs)


#: Largest estimated particle count generated without ``force``.
MAX_PARTICLES = 2_000_000
#: Estimated peak memory of generation + tessellation per node, bytes (the final facet and cell
#: arrays take about 15 kB per node; twice that for the temporaries of the pipeline).
BYTES_PER_NODE = 30_000


@dataclass
class GenerationEstimate:
    """Size of a specimen before it is generated: particles, surface nodes, peak memory (bytes)."""

    particles: float
    surface_nodes: float
    memory_bytes: float


def available_memory() -> float:
    """Memory available to a new allocation (``MemAvailable`` of /proc/meminfo), bytes; inf if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return float("inf")


def estimate_generation(mix, volume: float, surface_area: float, spacing: float | None = None) -> GenerationEstimate:
    """Particles (V_a0 / mean Fuller particle volume), surface nodes (area / node area of a
    triangulation of spacing h: √3/2·h²) and peak memory of a specimen of ``volume`` mm³."""
    h = 1.5 * mix.min_aggregate_diameter if spacing is None else float(spacing)
    particles = mix.expected_particle_count(mix.simulated_particle_volume(volume))
    surface = float(surface_area) / (0.5 * math.sqrt(3.0) * h * h)
    return GenerationEstimate(particles=particles, surface_nodes=surface,
                              memory_bytes=BYTES_PER_NODE * (particles + surface))


def check_generation_size(mix, volume: float, surface_area: float, spacing: float | None = None, *,
                          force: bool = False, hint: str = "pass --force to generate anyway") -> GenerationEstimate:
    """Refuse (InputError) a specimen estimated above :data:`MAX_PARTICLES` particles or above the
    available memory, before any work, unless ``force``."""
    est = estimate_generation(mix, volume, surface_area, spacing)
    mem = available_memory()
    log.info("estimated size: %.3g particles, %.3g surface nodes, %.3g GB", est.particles, est.surface_nodes,
             est.memory_bytes / 1e9)
    if force:
        return est
    if est.particles > MAX_PARTICLES or est.memory_bytes > mem:
        raise InputError(f"specimen of {volume:.3g} mm³ would hold about {est.particles:.3g} particles "
                         f"(limit {MAX_PARTICLES:.0e}) and need about {est.memory_bytes / 1e9:.3g} GB of memory "
                         f"({mem / 1e9:.3g} GB available): refused; {hint}")
    return est


def _surface_area(shape) -> float:
    """Surface area of a shape, mm² (``shape.surface_area()`` if defined, else that of a cube of
    the same volume — a lower bound up to 20 %, enough for a size estimate)."""
    if hasattr(shape, "surface_area"):
        return float(shape.surface_area())
    return 6.0 * float(shape.volume()) ** (2.0 / 3.0)


def generate_specimen(mix, shape, seed: int, *, surface_spacing: float | None = None,
                      force: bool = False, bars=None) -> Specimen:
    """Generate a specimen: surface nodes (gmsh), Fuller particles, placement, Delaunay, facets.

    Args:
        mix: ``MixDesign`` (d0, da, fractions, density).
        shape: a shape from ``hcg_fe2.geometry.shapes``.
        seed: seed of ``numpy.random.default_rng`` (recorded in the specimen), integer ≥ 0.
        surface_spacing: target surface-node spacing, mm, in [d0, 2·d0]; default 1.5·d0.
        force: generate even beyond the size limit of :func:`check_generation_size`.
        bars: optional steel bars (``hcg_fe2.geometry.reinforcement.Bar``) that the aggregates
            keep clear of (no overlap anywhere; a gap of 0.2·d0 at the bars' sample points); their volume is taken
            out of the concrete volume that sets the aggregate content.

    Raises:
        InputError: bad seed, spacing outside [d0, 2·d0], a specimen too small for the mix
            (every dimension must be at least 2·da) or too large (estimated particles above
            :data:`MAX_PARTICLES` or memory above the available memory) — raised before any work.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed = {seed!r} must be an integer >= 0")
    d0, da = mix.min_aggregate_diameter, mix.max_aggregate_diameter
    spacing = 1.5 * d0 if surface_spacing is None else float(surface_spacing)
    if not d0 <= spacing <= 2.0 * d0:
        raise InputError(f"surface_spacing = {spacing} must lie in [d0, 2·d0] = [{d0}, {2 * d0}] mm")
    if shape.min_feature() < 2.0 * da:
        raise InputError(
            f"specimen too small: its smallest dimension {shape.min_feature():g} mm must be >= 2·da = {2 * da:g} mm")
    check_generation_size(mix, shape.volume(), _surface_area(shape), spacing, force=force,
                          hint="pass force=True (hcg-fe2 generate --force) to generate anyway")
    rng = np.random.default_rng(int(seed))
    timings = {}
    t0 = time.perf_counter()
    surface = build_surface_mesh(shape, spacing)
    t1 = time.perf_counter()
    steel_volume = sum(b.area * b.length for b in bars) if bars else 0.0
    target = mix.simulated_particle_volume(shape.volume() - steel_volume)
    diameters = sample_fuller_diameters(mix, target, rng)
    obstacles = None
    if bars:
        gap = 0.2 * d0
        spacing_o = obstacle_sample_spacing(0.5 * d0, 0.5 * min(b.diameter for b in bars), gap)
        obstacles = discretize(bars, 1e9).sample_points(spacing_o)
    placement = place_particles(diameters, shape, surface.nodes, d0, rng, obstacles=obstacles)
    t2 = time.perf_counter()
    tets = tetrahedralize(shape, surface, placement.centres, spacing)
    t3 = time.perf_counter()
    timings.update(surface_s=t1 - t0, placement_s=t2 - t1, delaunay_s=t3 - t2)
    nodes = np.vstack([surface.nodes, placement.centres])
    all_d = np.concatenate([np.zeros(surface.nodes.shape[0]), placement.diameters])
    spec = tessellate_specimen(nodes, all_d, tets, d0, mix.density, surface_triangles=surface.triangles,
                               mix=mix, shape=shape, seed=int(seed), target_particle_volume=target,
                               source="generated", timings=timings)
    spec.timings["total_s"] = time.perf_counter() - t0
    return spec
