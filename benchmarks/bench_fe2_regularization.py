# SPDX-License-Identifier: MIT
"""Objective softening in FE²: mesh refinement with and without crack band (tension bar, 3-point bending).

Two cases, each on macro meshes of element size h, h/2, h/4 (``--element-sizes``) and with
``[material] regularization`` = ``"none"``, ``"crack_band"`` and/or ``"crack_band_post_peak"``
(``--regularizations``; docs/fe2.md, "Objective softening"); FE² with the benchmark mix, facet
preset A, one periodic RVE of L = 48 mm = 4 da per macro Gauss point (one shared geometry),
adaptive activation:

* ``--case tension`` (default): a slender bar (default 12.5 × 12.5 × 100 mm; h = 50, 25, 12.5 mm
  give 1, 2, 4 ... tetrahedron layers along the bar), bottom face fixed, top face pulled
  (uz = λ δ, ux, uy free). The RVE of the cell nearest the bar centre has its facet strength
  lowered by ``--weakening`` (2 %), so the bar localizes there and not at the clamped end.
  The bar is thinner than the RVE: a numerical objectivity check, not a scale-separated FE²
  model.
* ``--case bending``: an unnotched beam (default 300 × 50 × 75 mm, span 250 mm) in three-point
  bending; supports and load act on strips of width ``--strip`` mm imprinted on the bottom/top
  faces (every mesh has the same strips): left support ux = uy = uz = 0, right uy = uz = 0,
  load strip uz = −λ δ. P1 tetrahedra need h ≲ depth/4 for bending, i.e. thousands of RVEs:
  not affordable on a laptop (h = 75 mm, 120 cells, took 3 min for 4 pre-peak increments).
* ``--case notched``: a notched beam in three-point bending as a slab one cell thick (default
  440 × 10 × 100 mm, span 400 mm, notch 50 mm deep and ``--notch-width`` 2 mm wide at
  mid-span; the y faces are free: plane stress), element size h within ``--zone`` (60 mm)
  around mid-span and ``--outer-size`` (12.5 mm) away from it (cells that stay elastic). The crack runs up the ligament through cells
  that are wide in x and one cell thick in y, so the crack band width must be the cells'
  extent along the crack normal: ``--band-width projected``. Only the cells near the ligament
  leave the elastic range, so the RVE count grows like 1/h, not 1/h³. The slab is thinner than
  its RVE: like the bar, a numerical check of the regularization. ``--notch-depth 0`` gives
  the same slab without the slot (an unnotched beam whose mesh grows like 1/h as well).

Prints per run: cells, active RVEs, increments, peak load, displacement at the peak, external
work ∫F du and the RVE dissipation Σ_cells D V (to the last converged increment, also printed:
a run whose macro Newton fails stops there; with ``crack_band_post_peak`` it is the RVEs' own
dissipation, of which a cell dissipates s = L/h times the part after its switch: compare the
external work), and writes ``OUT/curves.png`` (load–displacement, one line per mesh and
regularization) and ``OUT/summary.json``.

Full studies (hours on 2 cores)::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case tension --element-sizes 50 25 12.5 6.25 --steps 50
    mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py benchmarks/bench_fe2_regularization.py \\
        --case bending --element-sizes 18.75 9.375 4.6875 --steps 40

The notched-beam study of docs/results.md ("notched beam in three-point bending"), one process
per run, H = 12.5, 6.25, 3.125 (and ``--regularizations none``)::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --steps 30 --delta 0.3 \\
        --max-cuts 8 --stagnation-tolerance 1e-3 --band-tolerance 1e-4 --rtol 1e-2 --material-backtracks 3 \\
        --newton-retry --element-sizes H --regularizations crack_band_post_peak --band-width projected \\
        --band-switch softening --out results/reg_notched_pp_hH

The same beam with one forward-Euler correction per increment (``--scheme forward_euler``,
docs/fe2.md "Forward Euler with equilibrium correction"), 120 increments of 2.5 µm (and 240 of
1.25 µm for the step check), then one plot::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --steps 120 --delta 0.3 \\
        --max-cuts 8 --stagnation-tolerance 1e-3 --band-tolerance 1e-4 --scheme forward_euler \\
        --newton-retry --no-keep-factorization --element-sizes H --regularizations crack_band_post_peak --band-width projected \\
        --band-switch softening --out results/fe_notched_pp_hH
    (the same with --regularizations none --out results/fe_notched_none_hH)
    .venv/bin/python benchmarks/bench_fe2_regularization.py --merge results/fe_notched_pp_h12.5 \\
        results/fe_notched_pp_h6.25 results/fe_notched_pp_h3.125 results/fe_notched_none_h12.5 \\
        results/fe_notched_none_h6.25 --out results/fe_notched

The tension study of docs/results.md ("Objective softening in FE²"), one process per
regularization on the two cores, then one plot::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case tension --element-sizes 50 25 12.5 \
        --regularizations none --steps 32 --delta 0.08 --out results/reg_tension_none
    .venv/bin/python benchmarks/bench_fe2_regularization.py --case tension --element-sizes 50 25 12.5 \
        --regularizations crack_band --steps 32 --delta 0.08 --out results/reg_tension_cb
    .venv/bin/python benchmarks/bench_fe2_regularization.py --case tension --element-sizes 50 \
        --regularizations crack_band_post_peak --band-switch softening --steps 32 --delta 0.08 \
        --out results/reg_tension_pp_h50
    (the same with 25 and 12.5, one process per mesh)
    .venv/bin/python benchmarks/bench_fe2_regularization.py --merge results/reg_tension_none \
        results/reg_tension_cb results/reg_tension_pp_h50 results/reg_tension_pp_h25 \
        results/reg_tension_pp_h12.5 --out results/reg_tension

The continuum reference of docs/fe2.md ("A local continuum reference"): ``--concrete
rankine_damage`` replaces the RVEs by :class:`~hcg_fe2.fe2.analytic_materials.RankineDamage`
with the uniaxial tension curve of the same RVE (computed first, 9 s; ``--rankine-prepeak
linear`` keeps only its falling branch, ``bilinear`` replaces its flattening hardening by one
straight segment to the same peak), so the macro mesh and the crack band can be studied in
minutes; ``--band-switch softening`` switches cells only at Δσ:Δε < 0 (the default, bifurcation,
also at the loss of ellipticity); ``--aligned``
meshes the ligament as a column of cells. Each run prints the crack area of its switched cells
(Σ V s/L near mid-span: the ligament area if the band is one cell wide) and, for the continuum,
the cells that softened without switching::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --concrete rankine_damage \
        --rankine-prepeak P --steps 120 --delta 0.3 --band-tolerance 1e-8 --scheme newton \
        --element-sizes 12.5 6.25 3.125 1.5625 --regularizations crack_band_post_peak --band-width projected \
        --band-switch S --out results/rk_P_S
    (P = rve, linear; S = bifurcation, softening)

The same continuum on the FE² meshes of the h, h/2, h/4 check (H = 8.8388, 4.4194, 2.2097;
``--steps`` 120 and 240), which separates the peak's drift from the P1 stiffness's; ``--strip``,
``--outer-size`` and ``--zone`` vary the supports and the mesh away from the ligament,
``--elastic-near-load MM`` keeps the cells within MM of the load strip elastic, and each
continuum run prints the band cells that switched before the peak of their curve::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --concrete rankine_damage \
        --rankine-prepeak P --steps 240 --delta 0.3 --band-tolerance 1e-8 --scheme newton \
        --element-sizes H --regularizations crack_band_post_peak --band-width projected \
        --band-switch bifurcation --out results/rk_P_hH_n240

Two more continuum probes on those meshes: ``--peak-fields`` writes the state at the peak load
(``OUT/peak_fields_h*.npz``) and prints the mid-span section per height (mean σxx within 9 mm,
the opening ∫ ε_in dx of all and of the band cells, the x extent of the cells near the peak of
their curve), and ``--switch-at-kappa Q`` also switches a cell once its κ reaches Q κ_peak (the
band then scales the end of the hardening branch too). Every beam run records the strips'
reaction moments about their centres per increment (``strip_history`` in the summary) and prints
the support strips' clamping moments at the peak::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --concrete rankine_damage \
        --rankine-prepeak rve --steps 240 --delta 0.3 --band-tolerance 1e-8 --scheme newton \
        --element-sizes H --regularizations crack_band_post_peak --band-width projected \
        --band-switch bifurcation --peak-fields [--switch-at-kappa Q] --out results/pf_hH

``--band-split secant`` (``[material] crack_band_split``) leaves the strain of a cell's scalar
secant at its switch unscaled: the split consistent with the continuum's isotropic damage, which
unloads to the origin (the RVE unloads nearly elastically, for which the default ``elastic`` is
right); add it to the command above, with or without ``--aligned`` (docs/results.md, "the RVE
unloads elastically, the continuum stand-in does not"). In the plot, runs on aligned meshes have
× markers.

``--tip-size S`` meshes the notch roof at S mm on every mesh (within ``--tip-radius``, default
3 mm, growing with slope 1/2 beyond), so that h, h/2, h/4 resolve the notch tip alike; add it to
the command above.

``--ligament-history MM`` records, per increment, the committed strain, stress and band flag of
the cells within MM of the mid-span plane (``OUT/ligament_history_h*.npz``, any concrete);
``--replay FILE`` then drives the continuum through those strains and prints the section moment
of the recorded cells from both stress sets (what the continuum answers to FE²'s own strain
histories); ``--rankine-crack fixed`` swaps the continuum's isotropic damage for a fixed smeared
crack with the same curve and full shear retention (a stress-locking probe), in runs and
replays::

    mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py benchmarks/bench_fe2_regularization.py \
        --case notched --steps 60 --delta 0.15 --max-cuts 8 --stagnation-tolerance 1e-3 --band-tolerance 1e-4 \
        --scheme forward_euler --corrections 2 --newton-retry --no-keep-factorization --element-sizes H \
        --regularizations crack_band_post_peak --band-width projected --band-switch bifurcation \
        --ligament-history 10 --out results/lh_fe2_hH_c2
    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --band-tolerance 1e-8 \
        --band-switch bifurcation [--rankine-crack fixed] --replay results/lh_fe2_hH_c2/ligament_history_hH.npz

and FE² with the bifurcation switch, forward Euler to u = 0.15 mm, one process per mesh::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --steps 60 --delta 0.15 \
        --max-cuts 8 --stagnation-tolerance 1e-3 --band-tolerance 1e-4 --scheme forward_euler \
        --newton-retry --no-keep-factorization --element-sizes H --regularizations crack_band_post_peak \
        --band-width projected --band-switch bifurcation --out results/bif_notched_pp_hH

``--rankine-crack microplane`` is the continuum as damage on 21 directions
(:class:`~hcg_fe2.fe2.analytic_materials.MicroplaneDamage`: it cracks in every direction the
strain opens and keeps part of its stiffness, as the RVE does); ``--degree 2`` solves the macro
problem with P2 displacements and four Gauss points per cell (any concrete; not with
``--peak-fields``, ``--ligament-history``, ``--replay``), ``--point-width F`` gives each
point the band width F × its cell's, and ``--band-width oliver`` each point its own width from
its cell's shape functions (docs/fe2.md, "A crack in every direction", "The crack band in P2
cells" and "Oliver's band width")::

    .venv/bin/python benchmarks/bench_fe2_regularization.py --case notched --concrete rankine_damage \
        --rankine-crack microplane --rankine-prepeak rve --band-tolerance 1e-8 --regularizations crack_band_post_peak \
        --band-width projected|oliver --band-switch bifurcation --scheme newton --steps 240 --delta 0.3 \
        --band-split elastic [--degree 2 [--point-width F]] --element-sizes H --out results/mp_hH

Macro Newton: ``--rtol`` (default 1e-4 of |F_int|) and ``--line-search`` (default 3 halvings),
because past the peak the piecewise-smooth RVE response makes full Newton corrections cycle
(docs/fe2.md, "Newton with cut-backs").
"""
from __future__ import annotations

import argparse
import logging
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hcg_fe2.fe2.mesh import build_macro_mesh
from hcg_fe2.fe2.newton import ConvergenceError, IncrementalSolver, NewtonOptions, StepOptions
from hcg_fe2.fe2.problem import POINTS_PER_CELL, Dirichlet, MacroProblem, point_barycentric
from hcg_fe2.fe2.regularization import (BAND_SPLIT, BAND_SPLITS, BAND_SWITCH, BAND_SWITCHES, BAND_WIDTHS, REGULARIZATIONS,
                                        PostPeakCrackBand, cell_sizes, length_scale_factors)
from hcg_fe2.fe2.reinforcement import owned_cell_vertices
from hcg_fe2.fe2.adaptive import AdaptiveMaterial
from hcg_fe2.fe2.analytic_materials import FixedSmearedCrack, MicroplaneDamage, RankineDamage, isotropic_tangent
from hcg_fe2.fe2.rve_material import RVELibrary, RVEMaterial
from hcg_fe2.cg.calibration import History, rve_response
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.geometry.shapes import Prism
from hcg_fe2.ldpm.mandel import mandel_to_tensor_rows
from hcg_fe2.ldpm.material import get_material
from hcg_fe2.log import setup_logging
from hcg_fe2.rve.spec import RVESpec

log = logging.getLogger("hcg_fe2.bench")
STRIP_TAGS = {"support_left": 201, "support_right": 202, "load": 203}
#: plot title per case
TITLES = {"tension": "bar in tension", "bending": "three-point bending", "notched": "notched beam, three-point bending"}
#: line style per regularization in the plots
LINE_STYLES = {"none": "--", "crack_band": "-", "crack_band_post_peak": ":"}


@dataclass(frozen=True)
class StripBeam(Prism):
    """A prism whose bottom face carries two support strips and whose top face a load strip
    (imprinted, so the mesh has nodes on the strip edges whatever the element size)."""

    span: float = 250.0
    strip: float = 10.0
    kind: str = field(default="prism", init=False)

    def strips(self) -> dict:
        """{name: (x centre, z of the face)}."""
        x0 = 0.5 * (self.lx - self.span)
        return {"support_left": (x0, 0.0), "support_right": (x0 + self.span, 0.0), "load": (0.5 * self.lx, self.lz)}

    def add_to_occ(self, occ) -> int:
        box = occ.addBox(0, 0, 0, self.lx, self.ly, self.lz)
        rects = [occ.addRectangle(xc - 0.5 * self.strip, 0.0, z, self.strip, self.ly) for xc, z in self.strips().values()]
        out, _ = occ.fragment([(3, box)], [(2, r) for r in rects])
        vols = [t for d, t in out if d == 3]
        if len(vols) != 1:
            raise RuntimeError(f"imprinting the strips gave {len(vols)} volumes")
        return vols[0]


@dataclass(frozen=True)
class NotchedSlab(StripBeam):
    """A notched beam meshed as a slab one cell thick: the outline in the xz plane (with a slot
    ``notch_width`` wide and ``notch_depth`` deep from the bottom at mid-span, none if the depth
    is 0, and the strip ends as points of the outline) is extruded over ly in one layer of
    elements."""

    notch_depth: float = 50.0
    notch_width: float = 2.0
    #: the mesh has the element size h within ``zone``/2 of mid-span, ``outer_size`` (if larger) elsewhere
    zone: float = 60.0
    outer_size: float = 12.5
    #: > 0: the ligament (from the notch roof to the top) is a column of cells this wide whose
    #: sides are mesh faces (the crack path of the beam, aligned with the mesh); 0: no column
    column: float = 0.0
    #: > 0: the element size within ``tip_radius`` of the notch roof (the segment between its two
    #: corners), growing with slope 1/2 beyond it until it meets h; 0: the roof is meshed at h
    tip_size: float = 0.0
    tip_radius: float = 3.0

    def tip_distance(self, x, z):
        """Distance in the xz plane from (x, z) to the notch roof, mm."""
        dx = max(abs(x - 0.5 * self.lx) - 0.5 * self.notch_width, 0.0)
        return float(np.hypot(dx, z - self.notch_depth))

    def mesh_size(self, x, y, z, h):
        d = abs(x - 0.5 * self.lx) - 0.5 * self.zone
        out = max(h, self.outer_size)
        size = h if d <= 0.0 else min(out, h + 0.5 * d)      # grows with slope 1/2 out of the zone
        if 0.0 < self.tip_size < size:
            size = min(size, self.tip_size + 0.5 * max(self.tip_distance(x, z) - self.tip_radius, 0.0))
        return size

    def max_mesh_size(self, h):
        return max(h, self.outer_size)

    def min_mesh_size(self, h):
        return min(h, self.tip_size) if self.tip_size > 0.0 else h

    def add_to_occ(self, occ) -> int:
        xm, a, w, s = 0.5 * self.lx, self.notch_depth, self.notch_width, self.strip
        st = self.strips()
        xl, xr = st["support_left"][0], st["support_right"][0]
        slot = [(xm - w / 2, 0.0), (xm - w / 2, a), (xm + w / 2, a), (xm + w / 2, 0.0)] if a > 0.0 else []
        outline = [(0.0, 0.0), (xl - s / 2, 0.0), (xl + s / 2, 0.0), *slot, (xr - s / 2, 0.0), (xr + s / 2, 0.0),
                   (self.lx, 0.0), (self.lx, self.lz), (xm + s / 2, self.lz), (xm - s / 2, self.lz), (0.0, self.lz)]
        pts = [occ.addPoint(x, 0.0, z) for x, z in outline]
        lines = [occ.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
        face = occ.addPlaneSurface([occ.addCurveLoop(lines)])
        faces = [(2, face)]
        if self.column > 0.0:        # cut the face along the sides and the base of the column
            c = 0.5 * self.column
            q = [occ.addPoint(x, 0.0, z) for x, z in ((xm - c, a), (xm + c, a), (xm + c, self.lz), (xm - c, self.lz))]
            cuts = [occ.addLine(q[0], q[3]), occ.addLine(q[1], q[2])]
            if a > 0.0:                  # without a notch the column's base is the bottom face
                cuts.append(occ.addLine(q[0], q[1]))
            out, _ = occ.fragment([(2, face)], [(1, t) for t in cuts])
            faces = [(d, t) for d, t in out if d == 2]
        out = occ.extrude(faces, 0.0, self.ly, 0.0, numElements=[1])
        vols = [t for d, t in out if d == 3]
        if len(vols) != len(faces):
            raise RuntimeError(f"extruding the slab gave {len(vols)} volumes from {len(faces)} faces")
        return vols if self.column > 0.0 else vols[0]


def tag_strips(mm, beam):
    """The macro mesh with the strip facets tagged as surfaces ``support_left`` ... (replacing zmin/zmax)."""
    from dolfinx.mesh import locate_entities_boundary, meshtags

    msh = mm.mesh
    fdim = msh.topology.dim - 1
    idx, val = [mm.facet_tags.indices.copy()], [mm.facet_tags.values.copy()]
    tol = 1e-6 * beam.lx
    for name, (xc, z) in beam.strips().items():
        f = locate_entities_boundary(msh, fdim, lambda x, xc=xc, z=z: (np.abs(x[2] - z) < tol)
                                     & (np.abs(x[0] - xc) <= 0.5 * beam.strip + tol))
        keep = ~np.isin(idx[0], f)
        idx[0], val[0] = idx[0][keep], val[0][keep]
        idx.append(f.astype(np.int32))
        val.append(np.full(f.size, STRIP_TAGS[name], np.int32))
    i = np.concatenate(idx)
    v = np.concatenate(val)
    order = np.argsort(i)
    ft = meshtags(msh, fdim, i[order], v[order])
    return replace(mm, facet_tags=ft, surfaces={**mm.surfaces, **STRIP_TAGS})


class WeakenedRVEMaterial(RVEMaterial):
    """RVE material whose points in ``weak`` (local indices) have the facet strength × ``factor``."""

    def __init__(self, library, n_points, global_index, length_scale, weak=(), factor=1.0):
        super().__init__(library, n_points, global_index, length_scale)
        self.weak, self.factor = set(int(p) for p in weak), float(factor)

    def material_of(self, p):
        m = super().material_of(p)
        return m.replace(tensile_strength=self.factor * m.tensile_strength) if int(p) in self.weak else m

    #: file for the first failing RVE (``--dump-failure``): its committed state and the strain it failed at
    dump_path = None

    def _evaluate(self, strain, state, points):
        out = super()._evaluate(strain, state, points)
        ok = np.asarray(out[2], bool)
        if self.dump_path is not None and not ok.all():
            import pickle

            i = int(np.flatnonzero(~ok)[0])
            p = int(points[i])
            data = {"global_index": int(self.global_index[p]), "strain": strain[i].copy(),
                    "committed": self._extra(p), "length_scale": float(self.length_scale[p]),
                    "reason": self.last_failure}
            tmp = Path(str(self.dump_path) + ".tmp")
            tmp.write_bytes(pickle.dumps(data))
            tmp.replace(self.dump_path)
            log.warning("dumped the failing RVE of cell %d to %s", data["global_index"], self.dump_path)
            WeakenedRVEMaterial.dump_path = None          # the first failure only
        return out


class ZonedRankineDamage(RankineDamage):
    """:class:`RankineDamage` whose points in ``elastic`` (bool mask over the local points) keep
    the elastic law (a probe: is the damage there what moves the beam's peak?)."""

    def __init__(self, *args, elastic=None):
        super().__init__(*args)
        self.elastic = np.zeros(self.n_points, bool) if elastic is None else np.asarray(elastic, bool)

    def _evaluate(self, strain, state, points):
        stress, tangent, ok, trial = super()._evaluate(strain, state, points)
        el = self.elastic[points]
        if el.any():
            stress[el] = strain[el] @ self.C.T
            tangent[el] = self.C
            trial["kappa"][el] = state["kappa"][el]
        return stress, tangent, ok, trial


def near_load_strip(centroids, beam_size, strip, distance):
    """(n,) bool: cell centroids within ``distance`` mm of the load strip (mid-span, top face) in the xz plane."""
    dx = np.maximum(np.abs(centroids[:, 0] - 0.5 * beam_size[0]) - 0.5 * strip, 0.0)
    return np.hypot(dx, beam_size[2] - centroids[:, 2]) <= distance


class KappaSwitchBand(PostPeakCrackBand):
    """:class:`PostPeakCrackBand` over a :class:`RankineDamage` continuum that also switches a
    point once its κ (largest effective principal stress / E of the RVE strain) reaches
    ``fraction`` × κ at the peak of the curve (a probe: the band then scales the last part of the
    hardening branch as well; ``fraction`` = 1 is the peak itself)."""

    def __init__(self, *args, kappa_switch=np.inf, **kw):
        super().__init__(*args, **kw)
        self.kappa_switch = float(kappa_switch)

    def _switching(self, strain, stress, D, e, ok, state, points):
        new = super()._switching(strain, stress, D, e, ok, state, points)
        if not np.isfinite(self.kappa_switch):
            return new
        kappa = equivalent_strain(e, self.concrete.C, self.concrete.E)
        return new | (~state["band"] & (kappa >= self.kappa_switch))


def equivalent_strain(strain, C, E):
    """(n,) κ-candidate of :class:`RankineDamage` for Mandel strains (n, 6): the largest principal
    value of the effective stress C ε, over E (not clipped at 0)."""
    if not len(strain):
        return np.zeros(0)
    return np.linalg.eigvalsh(mandel_to_tensor_rows(np.asarray(strain) @ C.T).reshape(-1, 3, 3))[:, -1] / E


def ligament_profile(f, x_mid, half_width, dz, rankine):
    """Mid-span section of a continuum state ``f`` (the arrays of ``peak_fields_*.npz``), binned in
    z by ``dz`` (cells within 60 mm of x_mid): per bin (z centre, mean σ_xx of the cells within
    ``half_width`` of x_mid, the opening ∫ ε_in,xx dx over the cells of the bin (ε_in = ε − C⁻¹σ
    of the macro strain, /ly),
    the same over the band cells only, and the x extent (max − min centroid x) of the cells with
    κ ≥ 0.5 and ≥ 0.9 κ at the peak of the curve); rows (n, 7)."""
    E, nu, k, fc = rankine[0], rankine[1], np.asarray(rankine[2]), np.asarray(rankine[3])
    C_inv = np.linalg.inv(isotropic_tangent(E, nu))
    kp = k[int(np.argmax(fc))]
    c, V, ly = f["centroid"], f["volume"], float(f["thickness"])
    e_in = f["strain"][:, 0] - (f["stress"] @ C_inv.T)[:, 0]
    q = f["kappa"] / kp
    rows = []
    for z0 in np.arange(0.0, c[:, 2].max() + dz, dz):
        b = (c[:, 2] >= z0) & (c[:, 2] < z0 + dz) & (np.abs(c[:, 0] - x_mid) <= 60.0)
        if not b.any():
            continue
        sec = b & (np.abs(c[:, 0] - x_mid) <= half_width)
        sxx = float(np.sum(f["stress"][sec, 0] * V[sec]) / np.sum(V[sec])) if sec.any() else np.nan
        w_all = float(np.sum(e_in[b] * V[b]) / (ly * dz))
        bb = b & f["band"]
        w_band = float(np.sum(e_in[bb] * V[bb]) / (ly * dz))
        ext = [float(np.ptp(c[b & (q >= t), 0])) if np.any(b & (q >= t)) else 0.0 for t in (0.5, 0.9)]
        rows.append((z0 + 0.5 * dz, sxx, w_all, w_band, *ext, float(np.sum(bb))))
    return np.array(rows)


def switch_kappa_ratio(state, rankine):
    """(n,) κ at the switch over κ at the peak of the curve, for the switched points of a
    :class:`RankineDamage` continuum inside :class:`PostPeakCrackBand` (< 1: switched before the
    peak of its curve, so the band also scales part of its hardening)."""
    E, nu, k, f = rankine[0], rankine[1], np.asarray(rankine[2]), np.asarray(rankine[3])
    C = isotropic_tangent(E, nu)
    band = np.asarray(state["band"], bool)
    return equivalent_strain(state["band_rve_strain"][band], C, E) / k[int(np.argmax(f))]


def nearest_cell(mm, point, comm):
    """Local indices (0 or 1 of them) of the owned cell whose centroid is nearest ``point`` (globally)."""
    x = owned_cell_vertices(mm).mean(axis=1)
    d = np.linalg.norm(x - np.asarray(point, float), axis=1)
    i = int(np.argmin(d)) if d.size else -1
    best = comm.allreduce((float(d[i]) if d.size else np.inf, comm.rank), op=MPI.MIN)
    return [i] if best[1] == comm.rank and i >= 0 else []


def setup_case(args, h, comm):
    """(macro mesh, Dirichlet conditions, loaded surface, weakened local points)."""
    if args.case in ("bending", "notched"):
        beam = (StripBeam(*args.size, span=args.span, strip=args.strip) if args.case == "bending" else
                NotchedSlab(*args.size, span=args.span, strip=args.strip, notch_depth=args.notch_depth,
                            notch_width=args.notch_width, zone=args.zone, outer_size=args.outer_size,
                            column=h if args.aligned else 0.0, tip_size=args.tip_size, tip_radius=args.tip_radius))
        mm = tag_strips(build_macro_mesh(beam, h, comm), beam)
        bcs = [Dirichlet("support_left", c) for c in range(3)] + [
            Dirichlet("support_right", 1), Dirichlet("support_right", 2), Dirichlet("load", 2, 0.0, -args.delta)]
        return mm, bcs, "load", -1.0, []
    lx, ly, lz = args.size
    mm = build_macro_mesh(Prism(lx, ly, lz), h, comm)
    bcs = [Dirichlet("bottom", c) for c in range(3)] + [Dirichlet("top", 2, 0.0, args.delta)]
    return mm, bcs, "top", 1.0, nearest_cell(mm, (lx / 2, ly / 2, lz / 2), comm)


def run_case(args, h, regularization, spec, comm, threshold=0.8):
    mm, bcs, loaded, sign, weak = setup_case(args, h, comm)
    # per Gauss point (MacroProblem's order: a cell's points consecutive): its cell's vertices
    # and a 1/ppc share of the cell's volume (the degree-2 rule has four equal weights)
    ppc = POINTS_PER_CELL[args.degree]
    vertices = owned_cell_vertices(mm, ppc)
    weak = [ppc * i + q for i in weak for q in range(ppc)]
    factors = length_scale_factors(regularization, spec.box_length, cell_sizes(vertices))
    post_peak = regularization == "crack_band_post_peak"
    lib = RVELibrary(spec)

    WeakenedRVEMaterial.dump_path = args.dump_failure

    centroids = vertices.mean(axis=1)
    vol = np.abs(np.linalg.det(vertices[:, 1:] - vertices[:, :1])) / (6.0 * ppc)
    # --point-width F: the band sees each cell shrunk by F about its centroid (widths × F)
    band_vertices = centroids[:, None, :] + args.point_width * (vertices - centroids[:, None, :])
    # --band-width oliver: each point's width from its cell's shape functions and its place in the cell
    band = {"cell_vertices": band_vertices, "box_length": spec.box_length, "band_width": args.band_width,
            "point_barycentric": point_barycentric(args.degree, vertices.shape[0] // ppc),
            "degree": args.degree} if args.band_width in ("projected", "oliver") else None
    elastic = (near_load_strip(centroids, args.size, args.strip, args.elastic_near_load)
               if args.elastic_near_load > 0.0 else None)

    def factory(n, gi):
        if args.concrete == "rankine_damage":      # the local continuum with the RVE's tensile curve
            m = continuum_material(args.rankine_crack, args.rankine, n, gi, elastic, args.shear_retention)
            if not post_peak:
                return m
            return KappaSwitchBand(m, tolerance=args.band_tolerance, switch=args.band_switch, split=args.band_split,
                                   **(band or {"cell_vertices": band_vertices, "box_length": spec.box_length}),
                                   kappa_switch=np.inf if args.switch_at_kappa is None else
                                   args.switch_at_kappa * args.kappa_peak)
        inner = WeakenedRVEMaterial(lib, n, gi, None if post_peak else factors, weak, 1.0 - args.weakening)
        ind = lib.indicator(inner.global_index)
        m = AdaptiveMaterial(inner, ind, threshold, elastic_tangent=inner.elastic_tangent)
        if not post_peak:
            return m
        if band is not None:
            return PostPeakCrackBand(m, tolerance=args.band_tolerance, switch=args.band_switch, split=args.band_split,
                                     **band)
        return PostPeakCrackBand(m, factors, tolerance=args.band_tolerance, switch=args.band_switch,
                                 split=args.band_split)

    t0 = time.perf_counter()
    beam = args.case in ("bending", "notched")
    # the strips' reaction moments about their centres (y: about the beam's width axis), per increment
    centres = ({name: (xc, 0.5 * args.size[1], z) for name, (xc, z) in
                StripBeam(*args.size, span=args.span, strip=args.strip).strips().items()} if beam else {})
    p = MacroProblem(mm, factory, bcs, reaction_surfaces=[loaded] + [n for n in centres if n != loaded],
                     degree=args.degree)
    strip_rows = []     # (u, F, Rz left, Rz right, My left, My right, My load)
    rows = [(0.0, 0.0)]
    left = [0.0]    # largest free residual an accepted increment left (N)
    at_peak = {}    # --peak-fields: the committed state of the increment with the largest load
    # --ligament-history: the cells within MM of the mid-span plane, their committed strain,
    # stress and band flag per increment
    lig = (np.flatnonzero(np.abs(centroids[:, 0] - 0.5 * args.size[0]) <= args.ligament_history)
           if args.ligament_history > 0.0 else np.zeros(0, int))
    lig_rows = []

    def on_step(rec):
        R = p.reactions()
        f = sign * R[loaded][2]
        u = sign * p.surface_displacements()[loaded][2]
        if args.peak_fields and f > max(r[1] for r in rows):
            at_peak.clear()
            at_peak.update(p.material.state(), u=u, F=f)
        if args.ligament_history > 0.0:
            st = p.material.state()
            lig_rows.append((u, f, np.array(st["Strain"])[lig], np.array(st["Stress"])[lig],
                             np.asarray(st.get("band", np.zeros(vol.size)), bool)[lig]))
        rows.append((u, f))
        if beam:
            M = p.reaction_moments(centres)
            strip_rows.append((u, f, R["support_left"][2], R["support_right"][2], M["support_left"][1],
                               M["support_right"][1], M["load"][1]))
        r_left = rec.residuals[-1] if rec.residuals else 0.0
        left[0] = max(left[0], r_left)
        if comm.rank == 0:      # the curve so far, kept if the run is stopped before its summary
            partial = {"element_size": h, "regularization": regularization, "concrete": args.concrete,
                       "band_switch": args.band_switch if post_peak else "",
                       "rankine_prepeak": args.rankine_prepeak if args.concrete == "rankine_damage" else "",
                       "rankine_crack": args.rankine_crack if args.concrete == "rankine_damage" else "",
                       "shear_retention": args.shear_retention if args.rankine_crack == "fixed" else None,
                       "band_width": args.band_width if post_peak else "",
                       "band_split": args.band_split if post_peak else "", "aligned": bool(args.aligned),
                       "degree": args.degree, "point_width": args.point_width,
                       "cells": mm.n_cells, "curve": rows,
                       "scheme": args.scheme, "max_residual_left_N": left[0],
                       "stopped": f"interrupted after λ = {rec.load_factor:.6g} (partial record)"}
            tmp = Path(args.out) / f".partial_{regularization}_h{h:g}.json"
            tmp.write_text(json.dumps(partial))
            tmp.replace(Path(args.out) / f"partial_{regularization}_h{h:g}.json")
            print(f"    [{regularization}, h = {h:g}] λ = {rec.load_factor:.4f}: u = {u:.5f} mm, F = {f:.1f} N, "
                  f"{rec.iterations} Newton, {rec.attempts} attempt(s), |R| = {r_left:.2e} N, "
                  f"{rec.wall_time:.1f} s", flush=True)

    s = IncrementalSolver(p, NewtonOptions(rtol=args.rtol, max_iterations=15, line_search=args.line_search,
                                           material_backtracks=args.material_backtracks, scheme=args.scheme,
                                           corrections=args.corrections, residual_limit=args.residual_limit),
                          StepOptions(max_cutbacks=4),
                          on_step=on_step)
    stop = ""
    try:
        s.advance_to(1.0, nominal_increment=1.0 / args.steps)
    except ConvergenceError as exc:
        stop = str(exc)
    fields = p.material.cell_fields()
    early = [0, 0]      # continuum: switched before the peak of the curve (all, within 10 mm of the load strip)
    if args.concrete == "rankine_damage" and post_peak:
        st = p.material.state()
        q = switch_kappa_ratio(st, args.rankine)
        under = near_load_strip(centroids[np.asarray(st["band"], bool)], args.size, args.strip, 10.0)
        early = [comm.allreduce(int(np.sum(q < 0.99))), comm.allreduce(int(np.sum((q < 0.99) & under)))]
    if at_peak:
        save_peak_fields(args, h, at_peak, centroids, vol, comm)
    if args.ligament_history > 0.0:
        save_ligament_history(args, h, lig_rows, vertices[lig], p.material.global_index[lig], comm)
    diss = comm.allreduce(float(np.sum(fields.get("rve_dissipation_density_MPa", np.zeros(vol.size)) * vol)))
    active = comm.allreduce(int(np.sum(fields.get("active", np.zeros(vol.size)))))
    switched = comm.allreduce(int(np.sum(fields.get("crack_band", np.zeros(vol.size)))))
    sizes = cell_sizes(vertices)
    hmin = comm.allreduce(float(sizes.min()) if vol.size else np.inf, op=MPI.MIN)
    hmax = comm.allreduce(float(sizes.max()) if vol.size else 0.0, op=MPI.MAX)
    wall = time.perf_counter() - t0
    p.destroy()
    if comm.rank == 0:
        (Path(args.out) / f"partial_{regularization}_h{h:g}.json").unlink(missing_ok=True)
    band = fields.get("crack_band_factor", np.zeros(vol.size))
    # the crack band assumption: switched cells of volume V and factor s = L/h_n carry the crack
    # area Σ V/h_n = Σ V s/L (one row of cells across a ligament of area A gives A); and their
    # spread along the beam (x extent of their centroids)
    # (beams: within 30 mm of mid-span; the others sit at the support and load strips)
    on = band > 0
    xc = centroids[:, 0]
    mid = on if args.case == "tension" else on & (np.abs(xc - 0.5 * args.size[0]) <= 30.0)
    crack_area = comm.allreduce(float(np.sum(vol[mid] * band[mid]) / spec.box_length))
    elsewhere = comm.allreduce(int(np.sum(on & ~mid)))
    x_lo = comm.allreduce(float(xc[mid].min()) if mid.any() else np.inf, op=MPI.MIN)
    x_hi = comm.allreduce(float(xc[mid].max()) if mid.any() else -np.inf, op=MPI.MAX)
    band = band[on]
    # the Rankine continuum: cells past the peak of their curve (damage beyond its peak value)
    # that never switched, i.e. that soften without the band
    unswitched = 0
    if args.concrete == "rankine_damage" and args.rankine_crack == "isotropic" and "damage" in fields:
        E, k, f = args.rankine[0], np.array(args.rankine[2]), np.array(args.rankine[3])
        d_peak = 1.0 - f.max() / (E * k[int(np.argmax(f))])
        unswitched = comm.allreduce(int(np.sum((fields["damage"] > d_peak + 1e-9) & ~on)))
    s_range = [comm.allreduce(float(band.min()) if band.size else np.inf, op=MPI.MIN),
               comm.allreduce(float(band.max()) if band.size else 0.0, op=MPI.MAX)]
    return {"element_size": h, "regularization": regularization, "concrete": args.concrete,
            "rankine_prepeak": args.rankine_prepeak if args.concrete == "rankine_damage" else "",
            "rankine_crack": args.rankine_crack if args.concrete == "rankine_damage" else "",
            "shear_retention": args.shear_retention if args.rankine_crack == "fixed" else None,
            "band_width": args.band_width if post_peak else "", "band_switch": args.band_switch if post_peak else "",
            "band_split": args.band_split if post_peak else "", "aligned": bool(args.aligned),
            "degree": args.degree, "points_per_cell": ppc, "point_width": args.point_width,
            "band_factor_range": s_range if switched else [], "cells": mm.n_cells, "cell_size_range_mm": [hmin, hmax],
            "active_rves": active, "switched_cells": switched, "increments": len(s.records), "load_factor": s.load_factor, "stopped": stop,
            "scheme": args.scheme, "max_residual_left_N": left[0], "band_crack_area_mm2": crack_area,
            "band_x_extent_mm": x_hi - x_lo if switched > elsewhere else 0.0, "switched_elsewhere": elsewhere,
            "softened_unswitched": unswitched, "switched_before_peak": early[0],
            "switched_before_peak_near_load": early[1], "elastic_near_load_mm": args.elastic_near_load,
            "switch_at_kappa": args.switch_at_kappa if args.concrete == "rankine_damage" else None,
            **curve_figures(np.array(rows)), "rve_dissipation_Nmm": diss, "wall_s": wall,
            "strip_history": strip_rows, **strip_figures(strip_rows)}


def save_peak_fields(args, h, st, centroids, vol, comm):
    """Gather the continuum's committed state at the peak load to rank 0 and write
    ``OUT/peak_fields_h{h}.npz`` (centroid, volume, macro strain and stress, κ, band, band factor;
    u and F of the peak) and print its mid-span section (:func:`ligament_profile`)."""
    n = vol.size
    local = {"centroid": centroids, "volume": vol, "strain": st["Strain"], "stress": st["Stress"],
             "kappa": st.get("concrete.kappa", st.get("kappa")), "band": np.asarray(st.get("band", np.zeros(n)), bool),
             "band_factor": st.get("band_factor", np.ones(n))}
    parts = comm.gather(local, root=0)
    if comm.rank != 0:
        return
    f = {k: np.concatenate([q[k] for q in parts]) for k in local}
    f.update(u=st["u"], F=st["F"], thickness=args.size[1], element_size=h)
    path = Path(args.out) / f"peak_fields_h{h:g}.npz"
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **f)
    tmp.replace(path)
    prof = ligament_profile(f, 0.5 * args.size[0], 9.0, 5.0, args.rankine)
    print(f"  h = {h:g}: at the peak (F = {st['F']:.1f} N, u = {st['u']:.4f} mm), mid-span section, z bins of 5 mm:\n"
          "    z (mm)  σxx within 9 mm (MPa)  opening all / band (µm)  x extent κ ≥ 0.5 / 0.9 κpk (mm)  band cells", flush=True)
    for r in prof:
        print(f"    {r[0]:6.1f}  {r[1]:9.3f}  {1e3 * r[2]:10.3f} / {1e3 * r[3]:8.3f}  {r[4]:10.1f} / {r[5]:6.1f}  {r[6]:6.0f}",
              flush=True)


def save_ligament_history(args, h, rows, vertices, global_index, comm):
    """Gather the ``--ligament-history`` record to rank 0 and write ``OUT/ligament_history_h{h}.npz``:
    per recorded cell its vertices (k, 4, 3) and global index, per accepted increment u, F and the
    committed macro strain, stress (T, k, 6) and band flag (T, k) of every cell."""
    local = {"vertices": vertices, "global_index": np.asarray(global_index),
             "strain": np.array([r[2] for r in rows]).reshape(len(rows), -1, 6),
             "stress": np.array([r[3] for r in rows]).reshape(len(rows), -1, 6),
             "band": np.array([r[4] for r in rows]).reshape(len(rows), -1)}
    parts = comm.gather(local, root=0)
    if comm.rank != 0:
        return
    axis = {"vertices": 0, "global_index": 0, "strain": 1, "stress": 1, "band": 1}
    f = {k: np.concatenate([q[k] for q in parts], axis=axis[k]) for k in local}
    order = np.argsort(f["global_index"])           # partition-independent order
    f = {k: np.take(v, order, axis=axis[k]) for k, v in f.items()}
    f.update(u=np.array([r[0] for r in rows]), F=np.array([r[1] for r in rows]), thickness=args.size[1],
             window=args.ligament_history, x_mid=0.5 * args.size[0], element_size=h, concrete=args.concrete)
    path = Path(args.out) / f"ligament_history_h{h:g}.npz"
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **f)
    tmp.replace(path)


def continuum_material(crack, rankine, n, global_index, elastic=None, shear_retention=1.0):
    """The local continuum with the RVE's tension curve ``rankine`` (E, ν, strains, stresses):
    ``crack = "isotropic"`` the Rankine damage (:class:`ZonedRankineDamage`, ``elastic`` its cells
    kept elastic), ``"fixed"`` the fixed smeared crack with shear retention ``shear_retention``
    (:class:`~hcg_fe2.fe2.analytic_materials.FixedSmearedCrack`), ``"microplane"`` damage on 21
    directions matched to the curve's peak (:class:`~hcg_fe2.fe2.analytic_materials.MicroplaneDamage`)."""
    if crack == "microplane":
        return MicroplaneDamage.matched(*rankine, n, global_index)
    if crack == "fixed":
        return FixedSmearedCrack(*rankine, n, global_index, shear_retention=shear_retention)
    return ZonedRankineDamage(*rankine, n, global_index, elastic=elastic)


def replay_continuum(record, rankine, box_length, tolerance, switch, crack="isotropic", split=BAND_SPLIT,
                     shear_retention=1.0):
    """Drive the Rankine continuum (``crack``: :func:`continuum_material`) in its post-peak band
    (:class:`KappaSwitchBand`, the cells' own vertices for the projected band width) through the
    committed macro strains of a ``--ligament-history`` record, increment by increment; returns
    (stress (T, k, 6), band (T, k)) — what the continuum answers to the same strain histories."""
    verts = np.asarray(record["vertices"], float)
    k = verts.shape[0]
    m = KappaSwitchBand(continuum_material(crack, rankine, k, np.asarray(record["global_index"]),
                                           shear_retention=shear_retention),
                        tolerance=tolerance, cell_vertices=verts, box_length=box_length, switch=switch, split=split)
    stress, band = [], []
    for e in np.asarray(record["strain"], float):
        r = m.update(e)
        if not np.all(r.ok):
            raise SystemExit(f"--replay: the continuum failed at {int(np.sum(~np.asarray(r.ok)))} cell(s) "
                             f"in increment {len(stress) + 1}")
        m.advance()
        stress.append(np.array(r.stress))
        band.append(np.asarray(m.state()["band"], bool).copy())
    return np.array(stress), np.array(band)


def section_resultants(record, stress):
    """(T, 2): normal force N = Σ σxx V / w (N) and moment M = −Σ σxx z V / w (N·mm, positive
    when the bottom is in tension) of the recorded cells (window w = 2 × the recorded half-width,
    V the cell volume), per increment: the mid-span section smeared over the window, an estimate
    biased alike for any stresses on the same cells, so two materials compare through it."""
    v = np.asarray(record["vertices"], float)
    V = np.abs(np.linalg.det(v[:, 1:] - v[:, :1])) / 6.0
    z = v.mean(axis=1)[:, 2]
    w = 2.0 * float(record["window"])
    sxx = np.asarray(stress)[..., 0]
    return np.stack([sxx @ V / w, -(sxx @ (z * V)) / w], axis=-1)


def replay(args, spec):
    """``--replay FILE``: the continuum along the recorded strains of an FE² run; prints per
    increment the load, the section moment of the recorded cells from the FE² stresses and
    from the continuum's, their ratio and both band counts."""
    rankine = rankine_parameters(spec, prepeak=args.rankine_prepeak)
    for path in args.replay:
        rec = dict(np.load(path))
        cont, band = replay_continuum(rec, rankine, spec.box_length, args.band_tolerance, args.band_switch,
                                      args.rankine_crack, args.band_split, args.shear_retention)
        a, b = section_resultants(rec, rec["stress"]), section_resultants(rec, cont)
        k = int(np.argmax(rec["F"]))
        print(f"{path}: {rec['strain'].shape[1]} cells within {float(rec['window']):g} mm of mid-span, "
              f"{rec['strain'].shape[0]} increments, recorded peak {rec['F'][k]:.1f} N at u = {rec['u'][k]:.4f} mm\n"
              "      u (mm)    F (N)   M recorded   M continuum (N·mm)   ratio   band cells recorded / continuum", flush=True)
        for j in range(rec["u"].size):
            if j % 4 == 3 or j == k:
                print(f"    {rec['u'][j]:8.4f} {rec['F'][j]:8.1f} {a[j, 1]:12.1f} {b[j, 1]:12.1f} {b[j, 1] / a[j, 1]:10.3f}"
                      f"   {int(rec['band'][j].sum()):6d} / {int(band[j].sum()):d}" + ("   (peak)" if j == k else ""),
                      flush=True)
        out = Path(path).with_name(Path(path).stem + "_replay.npz")
        tmp = out.with_suffix(".tmp.npz")
        np.savez(tmp, stress=cont, band=band, moment_recorded=a[:, 1], moment_continuum=b[:, 1])
        tmp.replace(out)


def rankine_parameters(spec, max_strain=1.2e-3, increments=240, prepeak="rve"):
    """(E, ν, strains, stresses) of :class:`RankineDamage` from the RVE of ``spec``: its uniaxial
    tension curve along x (other stresses zero), E the initial slope of that curve, ν = −S₁₂/S₁₁
    of the condensed elastic tangent (mean over the three axis pairs). ``prepeak``: ``"rve"`` the
    curve as it is; ``"linear"`` the curve rises linearly to its peak stress f_t at f_t/E, and
    its falling branch follows, shifted to start there (the RVE's falling branch at the same
    stresses, without the pre-peak inelastic strain); ``"bilinear"`` the curve is elastic to the
    last point where the RVE's is (damage < 1e-3) and then straight to the RVE's peak (the same
    peak strain and stress, so the same pre-peak inelastic strain, with a constant hardening
    slope instead of the RVE's flattening one), the falling branch unchanged."""
    real = RVELibrary(spec).realization(spec.seed)
    r = rve_response(spec.mix, spec.material, spec.box_length, spec.seed,
                     History("uniaxial_tension", max_strain, increments, stop_after_peak=None),
                     spec.solver, operators=real.ops)
    if not r.completed:
        raise SystemExit(f"rankine_damage: the RVE tension path stopped: {r.reason}")
    S = np.linalg.inv(real.elastic.tangent)
    nu = -float(np.mean([S[0, 1] / S[0, 0], S[0, 2] / S[0, 0], S[1, 2] / S[1, 1]]))
    k, f = r.strain[:, 0], r.stress[:, 0]
    E = float(f[0] / k[0])
    k, f = prepeak_variant(E, k, f, prepeak)
    return E, nu, k.tolist(), f.tolist()


def prepeak_variant(E, k, f, prepeak):
    """The uniaxial curve (k, f) (from (0, 0), not repeated) with its pre-peak branch as
    ``prepeak`` says (:func:`rankine_parameters`)."""
    k, f = np.asarray(k, float), np.asarray(f, float)
    j = int(np.argmax(f))
    if prepeak == "bilinear":
        i = int(np.flatnonzero(f[:j] >= (1.0 - 1e-3) * E * k[:j])[-1])
        return np.concatenate([k[:i + 1], k[j:]]), np.concatenate([f[:i + 1], f[j:]])
    if prepeak == "linear":
        return np.concatenate([[f[j] / E], k[j + 1:] - (k[j] - f[j] / E)]), np.concatenate([[f[j]], f[j + 1:]])
    return k, f


def strip_figures(strip_rows):
    """At the increment of the peak load: the support strips' clamping moments and the load
    strip's moment (about their centres, N·mm), from the rows (u, F, Rz left, Rz right, My left,
    My right, My load)."""
    if not strip_rows:
        return {}
    a = np.array(strip_rows)
    k = int(np.argmax(a[:, 1]))
    return {"peak_support_moments_Nmm": [float(a[k, 4]), float(a[k, 5])], "peak_load_strip_moment_Nmm": float(a[k, 6])}


def curve_figures(c):
    """Peak, last point and external work ∫F du of a (u, F) curve (n, 2)."""
    k = int(np.argmax(c[:, 1]))
    return {"peak_N": float(c[k, 1]), "deflection_at_peak_mm": float(c[k, 0]), "last_deflection_mm": float(c[-1, 0]),
            "last_load_N": float(c[-1, 1]), "external_work_Nmm": work_until(c, float(c[-1, 0])), "curve": c.tolist()}


def plot(results, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    sizes = sorted({r["element_size"] for r in results}, reverse=True)
    colors = dict(zip(sizes, plt.cm.viridis(np.linspace(0.0, 0.8, len(sizes)))))
    continuum = any(_concrete(r) == "rankine_damage" for r in results)
    for r in results:
        c = np.array(r["curve"])
        rk = _concrete(r) == "rankine_damage"
        linear = rk and r.get("rankine_prepeak") == "linear"
        style = (":" if linear else "-.") if rk else LINE_STYLES.get(r["regularization"], "-")
        ax.plot(c[:, 0], c[:, 1] / 1e3, style, color=colors[r["element_size"]],
                marker="x" if r.get("aligned") else (None if rk else "."),
                markevery=max(1, len(c) // 20) if r.get("aligned") else 1,
                lw=1.0 if rk else 1.5,
                label=f"h = {r['element_size']:g} mm ({r['cells']} cells), {r['regularization']}"
                      + (", forward Euler" if r.get("scheme") == "forward_euler" else "")
                      + (", bifurcation switch" if r.get("band_switch") == "bifurcation" else "")
                      + (", secant split" if r.get("band_split") == "secant" else "")
                      + (", aligned mesh" if r.get("aligned") else "")
                      + (", P2" if r.get("degree") == 2 else "")
                      + (", Oliver width" if r.get("band_width") == "oliver" else "")
                      + (f", point width {r['point_width']:.3g} h" if (r.get("point_width") or 1.0) != 1.0 else "")
                      + ((f", fixed-crack continuum (β = {r.get('shear_retention') or 1.0:g})"
                          if r.get("rankine_crack") == "fixed" else
                          ", microplane continuum" if r.get("rankine_crack") == "microplane" else ", Rankine continuum")
                         if rk else "")
                      + (f", {r['rankine_prepeak']} pre-peak" if rk and r.get("rankine_prepeak") not in (None, "", "rve")
                         else ""))
    ax.set_xlabel("displacement of the loaded face u [mm]")
    ax.set_ylabel("load F [kN]")
    ax.set_title(f"FE² {title}: mesh refinement\nnone (dashed), crack_band (solid), post-peak (dotted)"
                 + (",\nRankine continuum (dash-dot; linear pre-peak: dotted without markers)" if continuum else "")
                 + ("; aligned meshes: × markers" if any(r.get("aligned") for r in results) else ""),
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def merge(args):
    """Plot the runs of several output folders (e.g. one process per regularization) on one PNG."""
    results, case = [], None
    for d in args.merge:
        f = Path(d) / "summary.json"
        parts = sorted(Path(d).glob("partial_*.json"))          # runs stopped before their summary
        if not f.is_file() and not parts:
            raise SystemExit(f"--merge: no {f} and no partial_*.json in {d}")
        if f.is_file():
            s = json.loads(f.read_text())
            if case not in (None, s["args"]["case"]):
                raise SystemExit(f"--merge: {f} is case {s['args']['case']!r}, the others {case!r}")
            case = s["args"]["case"]
            results += [{"aligned": bool(s["args"].get("aligned", False)), **r} for r in s["results"]]
        for part in parts:
            r = json.loads(part.read_text())
            results.append({**r, **curve_figures(np.array(r["curve"])), "rve_dissipation_Nmm": float("nan")})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results.sort(key=lambda r: (-r["element_size"], r["regularization"]))
    (out / "summary.json").write_text(json.dumps({"merged": args.merge, "results": results}, indent=1))
    plot(results, out / "curves.png", TITLES[case])
    for r in results:
        print(f"h = {r['element_size']:g} mm ({r['cells']} cells), {r['regularization']}: peak {r['peak_N']:.1f} N, "
              f"∫F du = {r['external_work_Nmm']:.3f} N·mm, RVE dissipation {r['rve_dissipation_Nmm']:.3f} N·mm to "
              f"u = {r['last_deflection_mm']:.4f} mm (F = {r['last_load_N']:.1f} N)"
              + (f"; stopped: {r['stopped']}" if r["stopped"] else ""))
    # the mesh spread per regularization: peaks, and the work ∫F du up to the smallest final
    # displacement of its runs (runs that stopped early are compared where they all got to)
    for key in sorted({_variant(r) for r in results}):
        mat, reg, switch, pre, crack, beta, split, aligned, degree, width, oliver = key
        pre = ", ".join(x for x in (pre, f"fixed crack, β = {beta:g}" if crack == "fixed" else "",
                                    "microplane" if crack == "microplane" else "",
                                    "secant split" if split == "secant" else "", "aligned" if aligned else "",
                                    "P2" if degree == 2 else "", "Oliver width" if oliver else "",
                                    f"point width {width:.3g} h" if width != 1.0 else "") if x)
        rs = [r for r in results if _variant(r) == key]
        u_common = min(r["last_deflection_mm"] for r in rs)
        peaks = [r["peak_N"] for r in rs]
        works = [work_until(np.array(r["curve"]), u_common) for r in rs]
        print(f"{reg}" + (f", {switch} switch" if switch else "") + (f" ({mat}{', ' + pre if pre else ''})"
                                                                    if mat != "rve" or pre else "") + ": peaks " + " / ".join(f"{x:.1f}" for x in peaks) + f" N (spread max/min − 1 = "
              f"{100 * (max(peaks) / min(peaks) - 1):.1f} %); ∫F du to u = {u_common:.4f} mm: "
              + " / ".join(f"{x:.2f}" for x in works) + f" N·mm (spread {100 * (max(works) / min(works) - 1):.1f} %)"
              + " for h = " + " / ".join(f"{r['element_size']:g}" for r in rs) + " mm")
    print(f"wrote {out / 'curves.png'}")


def _concrete(r) -> str:
    """The cells' material of a run record (records written before ``--concrete`` are RVE runs)."""
    return r.get("concrete", "rve")


def _variant(r) -> tuple:
    """(concrete, regularization, band switch, Rankine pre-peak, crack model, shear retention, band
    split, aligned mesh, displacement degree, point width, Oliver band width) of a run record: the
    runs whose mesh spread is compared."""
    return (_concrete(r), r["regularization"], r.get("band_switch") or "", r.get("rankine_prepeak") or "",
            r.get("rankine_crack") or "", float(r.get("shear_retention") or 1.0), r.get("band_split") or "",
            bool(r.get("aligned")), int(r.get("degree") or 1), float(r.get("point_width") or 1.0),
            r.get("band_width") == "oliver")


def work_until(curve, u_end):
    """∫F du of a (u, F) curve from 0 to ``u_end`` (trapezoids, the last one cut at u_end)."""
    u, f = curve[:, 0], curve[:, 1]
    keep = u <= u_end
    uu, ff = u[keep], f[keep]
    if uu[-1] < u_end:
        uu, ff = np.append(uu, u_end), np.append(ff, np.interp(u_end, u, f))
    return float(np.sum(0.5 * (ff[1:] + ff[:-1]) * np.diff(uu)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=tuple(TITLES), default="tension")
    ap.add_argument("--element-sizes", type=float, nargs="+", default=[50.0, 25.0, 12.5])
    ap.add_argument("--regularizations", nargs="+", default=["none", "crack_band", "crack_band_post_peak"],
                    choices=REGULARIZATIONS)
    ap.add_argument("--size", type=float, nargs=3, default=None,
                    help="x y z extent, mm (tension: 12.5 12.5 100; bending: 300 50 75; notched: 440 10 100)")
    ap.add_argument("--band-width", choices=BAND_WIDTHS, default="volume",
                    help="crack_band_post_peak runs: [material] crack_band_width (projected: the cell's width along "
                         "the crack normal; oliver: each Gauss point's width from its cell's shape functions, "
                         "Oliver 1989); the other regularizations ignore it")
    ap.add_argument("--band-switch", choices=BAND_SWITCHES, default=BAND_SWITCH,
                    help="crack_band_post_peak runs: [material] crack_band_switch (bifurcation, the default: also "
                         "switch a cell once its tangent loses ellipticity; softening: at Δσ:Δε < 0 only, the "
                         "default before 2026-12-21, which the studies recorded without this option used)")
    ap.add_argument("--band-split", choices=BAND_SPLITS, default=BAND_SPLIT,
                    help="crack_band_post_peak runs: [material] crack_band_split (elastic, the default: the strain "
                         "C⁻¹σ of the undamaged tangent is not scaled; secant: the strain of the point's scalar "
                         "secant at its switch is not scaled either)")
    ap.add_argument("--max-cuts", type=int, default=6,
                    help="[material.rve.solver] max_cuts: bisections of an RVE increment (the strain concentration at "
                         "the notch corners drives its RVEs far past their peak in one increment)")
    ap.add_argument("--stagnation-tolerance", type=float, default=1e-5,
                    help="[material.rve.solver] stagnation_tolerance: accept an RVE state whose stress has settled to "
                         "this fraction of max(|σ|, σt) when its iterations stagnate (flagged approximate)")
    ap.add_argument("--band-tolerance", type=float, default=1e-6,
                    help="crack_band_post_peak: local tolerance |r| ≤ tol·max(|e|, |ε|) (keep it above the relative "
                         "stress error of approximate RVE states, see --stagnation-tolerance)")
    ap.add_argument("--no-keep-factorization", action="store_true",
                    help="[material.rve.solver] keep_factorization = false: no LU kept per RVE (3-6x less memory "
                         "per active RVE; the finer notched meshes need it on a 24 GB machine)")
    ap.add_argument("--newton-retry", action="store_true",
                    help="[material.rve.solver] newton_retry: retry a failed RVE sub-increment with Newton before "
                         "bisecting it")
    ap.add_argument("--dump-failure", type=Path, default=None, metavar="FILE",
                    help="pickle the committed state and target strain of the first RVE that fails (debugging)")
    ap.add_argument("--notch-depth", type=float, default=50.0, help="notched: notch depth, mm (0: an unnotched slab)")
    ap.add_argument("--notch-width", type=float, default=2.0, help="notched: notch width, mm")
    ap.add_argument("--zone", type=float, default=60.0, help="notched: width of the mid-span zone meshed at h, mm")
    ap.add_argument("--outer-size", type=float, default=12.5,
                    help="notched: element size outside the zone, mm (if larger than h)")
    ap.add_argument("--degree", type=int, choices=(1, 2), default=1,
                    help="polynomial degree of the macro displacement: 1 (P1, one Gauss point per cell) or 2 (P2, "
                         "four; a band cell can then open its crack linearly along the crack)")
    ap.add_argument("--point-width", type=float, default=1.0, metavar="F",
                    help="--band-width projected: a point's band width is F × its cell's width along the crack "
                         "normal (default 1; with --degree 2, 4^(-1/3) = 0.63 is the width of one Gauss point's "
                         "share of the cell)")
    ap.add_argument("--aligned", action="store_true",
                    help="notched: mesh the ligament as a column of cells h wide whose sides are mesh faces (the "
                         "crack band runs along the mesh instead of zigzagging through it)")
    ap.add_argument("--tip-size", type=float, default=0.0, metavar="MM",
                    help="notched: element size at the notch roof on every mesh (0: h; > 0: at most h, the same "
                         "notch-tip resolution on all meshes)")
    ap.add_argument("--tip-radius", type=float, default=3.0, metavar="MM",
                    help="notched: distance from the notch roof meshed at --tip-size, mm")
    ap.add_argument("--weakening", type=float, default=0.02, help="tension: relative strength loss of the centre cell")
    ap.add_argument("--span", type=float, default=None, help="support distance, mm (bending 250, notched 400)")
    ap.add_argument("--strip", type=float, default=10.0, help="width of the support/load strips, mm")
    ap.add_argument("--delta", type=float, default=None, help="final displacement of the loaded face, mm "
                    "(tension 0.2, bending 0.3)")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--box-length", type=float, default=48.0, help="RVE edge L, mm (≥ 4 da = 48 mm)")
    ap.add_argument("--out", default="results/bench_fe2_regularization")
    ap.add_argument("--log-level", default="WARNING", choices=("DEBUG", "INFO", "WARNING"))
    ap.add_argument("--line-search", type=int, default=3, help="[newton] line_search: halvings of a correction that increases the residual")
    ap.add_argument("--material-backtracks", type=int, default=0,
                    help="[newton] material_backtracks: halvings of a correction whose iterate an RVE cannot reach")
    ap.add_argument("--rtol", type=float, default=1e-4, help="[newton] rtol: macro residual relative to |F_int|")
    ap.add_argument("--scheme", default="newton", choices=("newton", "forward_euler"),
                    help="[newton] scheme: Newton iterations, or one forward-Euler correction per increment "
                         "(use many small increments; the residual each leaves is printed)")
    ap.add_argument("--corrections", type=int, default=1,
                    help="[newton] corrections: forward Euler, corrections per increment (fewer once |R| <= rtol |F_int|)")
    ap.add_argument("--residual-limit", type=float, default=None,
                    help="[newton] residual_limit: forward Euler, cut back an increment that leaves |R| above "
                         "this × |F_int|")
    ap.add_argument("--concrete", choices=("rve", "rankine_damage"), default="rve",
                    help="the material of the cells: an RVE per cell, or the local Rankine damage continuum whose "
                         "uniaxial curve is the RVE's tension curve along x (no RVE solves; notched and bending "
                         "cases; regularizations none and crack_band_post_peak)")
    ap.add_argument("--elastic-near-load", type=float, default=0.0, metavar="MM",
                    help="rankine_damage: cells whose centroid lies within MM of the load strip stay elastic (a probe)")
    ap.add_argument("--switch-at-kappa", type=float, default=None, metavar="Q",
                    help="rankine_damage with crack_band_post_peak: also switch a cell once its κ reaches Q × κ at "
                         "the peak of the curve (0 < Q ≤ 1; a probe: the band then scales the end of the hardening)")
    ap.add_argument("--peak-fields", action="store_true",
                    help="rankine_damage: write the state at the peak load (OUT/peak_fields_h*.npz) and print the "
                         "mid-span section (stress, opening, extent of the damaged zone per height)")
    ap.add_argument("--rankine-crack", choices=("isotropic", "fixed", "microplane"), default="isotropic",
                    help="rankine_damage (and --replay): isotropic damage; a fixed smeared crack with the same "
                         "curve that keeps the stiffness along and across its plane (full shear retention: a "
                         "stress-locking probe); or damage on 21 microplanes matched to the curve's peak (cracks in "
                         "every direction the strain opens, keeps the rest)")
    ap.add_argument("--shear-retention", type=float, default=1.0, metavar="BETA",
                    help="--rankine-crack fixed: the crack's shear retention factor β in (0, 1] (a cracked point keeps "
                         "β G across its crack; default 1, full retention)")
    ap.add_argument("--ligament-history", type=float, default=0.0, metavar="MM",
                    help="notched/bending: record the committed strain, stress and band flag of the cells whose "
                         "centroid lies within MM of the mid-span plane, per increment (OUT/ligament_history_h*.npz)")
    ap.add_argument("--replay", nargs="+", default=None, type=Path, metavar="FILE",
                    help="no runs: drive the Rankine continuum (--rankine-prepeak, --band-switch, --band-tolerance) "
                         "through the recorded strains of these --ligament-history files and compare the section "
                         "moments (writes FILE's stem + _replay.npz)")
    ap.add_argument("--rankine-prepeak", choices=("rve", "linear", "bilinear"), default="rve",
                    help="rankine_damage: the RVE's curve as it is; linear up to its peak stress (the post-peak "
                         "branch moved to start there, i.e. no inelastic strain before the peak); or bilinear (elastic, "
                         "then straight to the RVE's peak: the same peak strain, a constant hardening slope)")
    ap.add_argument("--merge", nargs="+", default=None, metavar="DIR",
                    help="no runs: plot the summary.json of these output folders together into --out")
    args = ap.parse_args(argv)
    if args.merge:
        return merge(args)
    if args.size is None:
        args.size = {"tension": [12.5, 12.5, 100.0], "bending": [300.0, 50.0, 75.0],
                     "notched": [440.0, 10.0, 100.0]}[args.case]
    if args.span is None:
        args.span = 400.0 if args.case == "notched" else 250.0
    if args.delta is None:
        args.delta = {"tension": 0.2, "bending": 0.3, "notched": 0.3}[args.case]
    if not args.elastic_near_load >= 0.0 or (args.elastic_near_load > 0.0 and args.concrete != "rankine_damage"):
        ap.error(f"--elastic-near-load = {args.elastic_near_load:g}: must be ≥ 0 mm, and > 0 only with "
                 f"--concrete rankine_damage")
    if args.case == "notched" and not (0.0 <= args.notch_depth < args.size[2] and 0.0 < args.notch_width < args.zone):
        ap.error(f"--notch-depth = {args.notch_depth:g}, --notch-width = {args.notch_width:g}: the depth must lie in "
                 f"[0, {args.size[2]:g}) mm (0: no notch) and the width in (0, --zone = {args.zone:g}) mm")
    if not (args.tip_size >= 0.0 and args.tip_radius >= 0.0) or (
            args.tip_size > 0.0 and (args.case != "notched" or args.notch_depth == 0.0)):
        ap.error(f"--tip-size = {args.tip_size:g}, --tip-radius = {args.tip_radius:g}: must be ≥ 0 mm, and "
                 f"--tip-size > 0 only with --case notched and a notch (--notch-depth > 0)")
    if args.switch_at_kappa is not None and not (0.0 < args.switch_at_kappa <= 1.0 and args.concrete == "rankine_damage"):
        ap.error(f"--switch-at-kappa = {args.switch_at_kappa:g}: must lie in (0, 1], and only with --concrete "
                 f"rankine_damage")
    if args.peak_fields and args.concrete != "rankine_damage":
        ap.error("--peak-fields: only with --concrete rankine_damage")
    if args.rankine_crack != "isotropic" and not ((args.concrete == "rankine_damage" or args.replay) and
                                                  not args.peak_fields and args.elastic_near_load == 0.0):
        ap.error(f"--rankine-crack {args.rankine_crack}: only with --concrete rankine_damage or --replay, and "
                 f"without --peak-fields and --elastic-near-load")
    if not (0.0 < args.shear_retention <= 1.0) or (args.shear_retention != 1.0 and args.rankine_crack != "fixed"):
        ap.error(f"--shear-retention = {args.shear_retention:g}: must lie in (0, 1], and differ from 1 only with "
                 f"--rankine-crack fixed")
    if args.concrete == "rankine_damage" and (args.case == "tension" or "crack_band" in args.regularizations):
        ap.error("--concrete rankine_damage: only --case notched/bending with --regularizations none "
                 "and/or crack_band_post_peak")
    if not args.ligament_history >= 0.0 or (args.ligament_history > 0.0 and args.case == "tension"):
        ap.error(f"--ligament-history = {args.ligament_history:g}: must be ≥ 0 mm, and > 0 only with --case "
                 f"notched or bending")
    if not (0.0 < args.point_width <= 1.0) or (args.point_width != 1.0 and args.band_width != "projected"):
        ap.error(f"--point-width = {args.point_width:g}: must lie in (0, 1], and differ from 1 only with "
                 f"--band-width projected")
    if args.degree == 2 and (args.peak_fields or args.ligament_history > 0.0 or args.replay):
        ap.error("--degree 2: not with --peak-fields, --ligament-history or --replay (they record one point per cell)")
    for f in args.replay or ():
        if not f.is_file():
            ap.error(f"--replay: no file {f}")
    comm = MPI.COMM_WORLD
    setup_logging(args.log_level, comm)
    spec = RVESpec(mix=get_mix("benchmark"), material=get_material("A"), box_length=args.box_length, seed=1,
                   realizations=1, solver={"backend": "superlu", "max_cuts": args.max_cuts,
                                                     "stagnation_tolerance": args.stagnation_tolerance,
                                                     "newton_retry": args.newton_retry,
                                                     "keep_factorization": not args.no_keep_factorization})
    RVELibrary(spec).realization(spec.seed)
    if args.replay:
        return replay(args, spec)
    if args.concrete == "rankine_damage":
        args.rankine = rankine_parameters(spec, prepeak=args.rankine_prepeak)
        args.kappa_peak = float(args.rankine[2][int(np.argmax(args.rankine[3]))])
        if comm.rank == 0:
            E, nu, k, f = args.rankine[0], args.rankine[1], np.array(args.rankine[2]), np.array(args.rankine[3])
            print(f"rankine_damage: E = {E:.0f} MPa, nu = {nu:.3f}, RVE tension curve to ε = {k[-1]:.2e}: peak "
                  f"{f.max():.3f} MPa at ε = {k[int(np.argmax(f))]:.2e}, σ = {f[-1]:.3f} MPa at the end", flush=True)
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    results = []
    for h in args.element_sizes:
        for reg in args.regularizations:
            r = run_case(args, h, reg, spec, comm)
            results.append(r)
            if comm.rank == 0:
                print(f"h = {h:g} mm ({r['cells']} cells, cell sizes {r['cell_size_range_mm'][0]:.1f}–"
                      f"{r['cell_size_range_mm'][1]:.1f} mm), {reg}: {r['active_rves']} active RVEs, "
                      f"{r['switched_cells']} switched {'cells' if r['points_per_cell'] == 1 else 'Gauss points'} "
                      f"({r['switched_elsewhere']} beyond 30 mm of mid-span; "
                      f"within it crack area Σ V s/L = {r['band_crack_area_mm2']:.0f} mm², x extent of the centroids "
                      f"{r['band_x_extent_mm']:.1f} mm; {r['softened_unswitched']} softened without switching"
                      + (f", {r['switched_before_peak']} switched before the peak of their curve, "
                         f"{r['switched_before_peak_near_load']} of them within 10 mm of the load strip"
                         if args.concrete == "rankine_damage" and reg == "crack_band_post_peak" else "") + "), "
                      f"{r['increments']} increments to δ = {r['last_deflection_mm']:.4f} mm (F = {r['last_load_N']:.0f} N); "
                      f"peak {r['peak_N']:.0f} N at δ = {r['deflection_at_peak_mm']:.4f} mm; "
                      f"∫F dδ = {r['external_work_Nmm']:.2f} N·mm, RVE dissipation {r['rve_dissipation_Nmm']:.2f} N·mm; "
                      f"{r['wall_s']:.0f} s" + (f"; stopped: {r['stopped']}" if r["stopped"] else ""), flush=True)
                if "peak_support_moments_Nmm" in r:
                    ml, mr = r["peak_support_moments_Nmm"]
                    print(f"  at the peak: support strips' moments about their centres {ml:.0f} / {mr:.0f} N·mm "
                          f"(F S/4 = {r['peak_N'] * args.span / 4:.0f} N·mm), load strip's {r['peak_load_strip_moment_Nmm']:.0f} N·mm",
                          flush=True)
                (out / "summary.json").write_text(json.dumps({"args": vars(args), "results": results}, indent=1))
                plot(results, out / "curves.png", TITLES[args.case])


if __name__ == "__main__":
    main()
