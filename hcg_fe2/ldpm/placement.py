# SPDX-License-Identifier: MIT
"""Aggregate placement: try-and-reject, largest first, in a specimen shape or a periodic cube.

Owns :func:`place_particles` (specimen with zero-radius surface nodes, docs/ldpm_geometry.md,
'Particle placement') and :func:`place_particles_periodic` (periodic cube with minimum-image distances,
docs/ldpm_geometry.md, 'Periodic RVE geometry', step 1). Does not sample diameters
(``hcg_fe2.geometry.mix``) or make surface nodes. No dolfinx, no MPI.

Rules for a candidate centre x of a particle of radius r = d/2 (d0 = minimum diameter):

* overlap: ``|x - x_j| >= r + r_j + gap_factor·d0`` for every placed particle j
  (minimum-image distance in the periodic cube);
* surface: ``|x - s| >= r + surface_clearance_factor·d0`` for every surface node s;
* inside: ``signed_distance(shape, x) <= -r`` (the whole sphere lies inside the shape);
* obstacles (steel bars, sampled as points o with radius ρ_o): ``|x - o| >= r + ρ_o + gap_o``.

Candidates are uniform in the bounding box shrunk by r (spheres not inside that box cannot be
inside the shape, so the accepted distribution is the same as for the full box), or uniform in
[0, L)³ for the periodic cube. All randomness comes from the ``numpy.random.Generator`` passed in:
Python draws candidate batches ``rng.random((batch, 3))`` and the Numba kernel consumes them,
so the same seed gives the same placement. Neighbour searches use uniform-grid cell lists
(linked lists, cell size >= the largest interaction range), so the cost per candidate is
independent of the number of particles.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.ldpm.signed_distance import signed_distance

#: Smallest / largest number of candidate points drawn at once.
MIN_BATCH = 1024
MAX_BATCH = 1 << 18
#: Upper bound on the number of grid cells (the cell size grows if the grid would be larger).
MAX_CELLS = 1 << 24


class PlacementError(InputError):
    """A particle could not be placed: the aggregate fraction is too high for the shape."""


@dataclass
class PlacementResult:
    """Placed particles (mm).

    Attributes:
        centres: (n, 3) particle centres, mm, in placement order (largest first).
        diameters: (n,) diameters, mm, descending (the order of ``centres``).
        target_volume: Σ π d³/6 of the diameters asked for, mm³.
        placed_volume: Σ π d³/6 of the placed particles, mm³ (= target_volume on success).
        attempts: total number of candidate centres tried.
        elapsed_s: wall time of the placement, s.
    """

    centres: np.ndarray
    diameters: np.ndarray
    target_volume: float
    placed_volume: float
    attempts: int
    elapsed_s: float = 0.0

    @property
    def n_particles(self) -> int:
        return int(self.diameters.shape[0])


# --- Numba kernels ---------------------------------------------------------------------------------
@numba.njit(cache=True)
def _cell_index(x, origin, h, n):
    """Cell index of coordinate x on an axis with ``n`` cells of size ``h`` from ``origin`` (clamped)."""
    f = (x - origin) / h
    if f < 0.0:
        return 0
    if f >= n:
        return n - 1
    return int(f)


@numba.njit(cache=True)
def _build_cell_list(points, origin, h, n):
    """Linked-list cell grid of ``points`` (m, 3): returns ``head`` (cells,) and ``nxt`` (m,)."""
    head = np.full(n[0] * n[1] * n[2], -1, np.int64)
    nxt = np.full(points.shape[0], -1, np.int64)
    for i in range(points.shape[0]):
        cx = _cell_index(points[i, 0], origin[0], h[0], n[0])
        cy = _cell_index(points[i, 1], origin[1], h[1], n[1])
        cz = _cell_index(points[i, 2], origin[2], h[2], n[2])
        c = (cx * n[1] + cy) * n[2] + cz
        nxt[i] = head[c]
        head[c] = i
    return head, nxt


@numba.njit(cache=True)
def _clear_of_nodes(x, y, z, min_dist, nodes, head, nxt, cx, cy, cz, n):
    """True if every node in the 27 cells around (cx, cy, cz) is >= ``min_dist`` from (x, y, z)."""
    d2 = min_dist * min_dist
    for ix in range(max(cx - 1, 0), min(cx + 2, n[0])):
        for iy in range(max(cy - 1, 0), min(cy + 2, n[1])):
            for iz in range(max(cz - 1, 0), min(cz + 2, n[2])):
                j = head[(ix * n[1] + iy) * n[2] + iz]
                while j >= 0:
                    dx = x - nodes[j, 0]
                    dy = y - nodes[j, 1]
                    dz = z - nodes[j, 2]
                    if dx * dx + dy * dy + dz * dz < d2:
                        return False
                    j = nxt[j]
    return True


@numba.njit(cache=True)
def _clear_of_particles(x, y, z, r, gap, centres, radii, head, nxt, cx, cy, cz, n):
    """True if (x, y, z) with radius r keeps ``r + r_j + gap`` from every placed particle j nearby."""
    for ix in range(max(cx - 1, 0), min(cx + 2, n[0])):
        for iy in range(max(cy - 1, 0), min(cy + 2, n[1])):
            for iz in range(max(cz - 1, 0), min(cz + 2, n[2])):
                j = head[(ix * n[1] + iy) * n[2] + iz]
                while j >= 0:
                    dx = x - centres[j, 0]
                    dy = y - centres[j, 1]
                    dz = z - centres[j, 2]
                    s = r + radii[j] + gap
                    if dx * dx + dy * dy + dz * dz < s * s:
                        return False
                    j = nxt[j]
    return True


@numba.njit(cache=True)
def _place_in_shape(radii, centres, start, attempts_current, candidates, code, params, lo, hi, gap,
                    clearance, nodes, s_head, s_next, p_head, p_next, h, n, max_attempts,
                    o_points, o_radii, o_gap, o_head, o_next):
    """Place particles ``start, start+1, ...`` consuming the uniform candidates (k, 3) in order.

    Modifies ``centres``, ``p_head`` and ``p_next`` in place. Returns ``(next particle, candidates
    used, status, attempts on the current particle)``; status 0 = buffer exhausted or all placed,
    1 = particle ``next`` exceeded ``max_attempts``.
    """
    n_part = radii.shape[0]
    i = start
    att = attempts_current
    used = 0
    n_cand = candidates.shape[0]
    while i < n_part and used < n_cand:
        r = radii[i]
        x = lo[0] + r + candidates[used, 0] * (hi[0] - lo[0] - 2.0 * r)
        y = lo[1] + r + candidates[used, 1] * (hi[1] - lo[1] - 2.0 * r)
        z = lo[2] + r + candidates[used, 2] * (hi[2] - lo[2] - 2.0 * r)
        used += 1
        att += 1
        ok = signed_distance(code, params, x, y, z) <= -r
        if ok:
            cx = _cell_index(x, lo[0], h[0], n[0])
            cy = _cell_index(y, lo[1], h[1], n[1])
            cz = _cell_index(z, lo[2], h[2], n[2])
            ok = _clear_of_nodes(x, y, z, r + clearance, nodes, s_head, s_next, cx, cy, cz, n)
            if ok:
                ok = _clear_of_particles(x, y, z, r, gap, centres, radii, p_head, p_next, cx, cy, cz, n)
            if ok and o_points.shape[0] > 0:
                ok = _clear_of_particles(x, y, z, r, o_gap, o_points, o_radii, o_head, o_next, cx, cy, cz, n)
            if ok:
                centres[i, 0] = x
                centres[i, 1] = y
                centres[i, 2] = z
                c = (cx * n[1] + cy) * n[2] + cz
                p_next[i] = p_head[c]
                p_head[c] = i
                i += 1
                att = 0
                continue
        if att >= max_attempts:
            return i, used, 1, att
    return i, used, 0, att


@numba.njit(cache=True)
def _wrap_neighbours(c, n, out):
    """Write the periodic neighbour cells of cell c (axis with n cells) into ``out``; return count."""
    if n >= 3:
        out[0] = (c - 1 + n) % n
        out[1] = c
        out[2] = (c + 1) % n
        return 3
    for k in range(n):
        out[k] = k
    return n


@numba.njit(cache=True)
def _place_periodic(radii, centres, start, attempts_current, candidates, box, gap, p_head, p_next, n,
                    max_attempts):
    """Periodic-cube twin of :func:`_place_in_shape` (minimum-image distances, centres in [0, L))."""
    n_part = radii.shape[0]
    hc = box / n
    half = 0.5 * box
    i = start
    att = attempts_current
    used = 0
    n_cand = candidates.shape[0]
    nbx = np.empty(3, np.int64)
    nby = np.empty(3, np.int64)
    nbz = np.empty(3, np.int64)
    while i < n_part and used < n_cand:
        r = radii[i]
        x = candidates[used, 0] * box
        y = candidates[used, 1] * box
        z = candidates[used, 2] * box
        if x >= box:
            x -= box
        if y >= box:
            y -= box
        if z >= box:
            z -= box
        used += 1
        att += 1
        cx = _cell_index(x, 0.0, hc, n)
        cy = _cell_index(y, 0.0, hc, n)
        cz = _cell_index(z, 0.0, hc, n)
        kx = _wrap_neighbours(cx, n, nbx)
        ky = _wrap_neighbours(cy, n, nby)
        kz = _wrap_neighbours(cz, n, nbz)
        ok = True
        for a in range(kx):
            for b in range(ky):
                for e in range(kz):
                    j = p_head[(nbx[a] * n + nby[b]) * n + nbz[e]]
                    while j >= 0:
                        dx = x - centres[j, 0]
                        dy = y - centres[j, 1]
                        dz = z - centres[j, 2]
                        if dx > half:
                            dx -= box
                        elif dx < -half:
                            dx += box
                        if dy > half:
                            dy -= box
                        elif dy < -half:
                            dy += box
                        if dz > half:
                            dz -= box
                        elif dz < -half:
                            dz += box
                        s = r + radii[j] + gap
                        if dx * dx + dy * dy + dz * dz < s * s:
                            ok = False
                            break
                        j = p_next[j]
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            centres[i, 0] = x
            centres[i, 1] = y
            centres[i, 2] = z
            c = (cx * n + cy) * n + cz
            p_next[i] = p_head[c]
            p_head[c] = i
            i += 1
            att = 0
            continue
        if att >= max_attempts:
            return i, used, 1, att
    return i, used, 0, att


# --- Python drivers --------------------------------------------------------------------------------
def next_batch_size(previous: int, placed_in_call: int, remaining: int) -> int:
    """Number of candidates to draw next (deterministic; doubles while no particle gets placed)."""
    if previous <= 0 or placed_in_call > 0:
        return int(min(max(8 * remaining, MIN_BATCH), MAX_BATCH))
    return int(min(2 * previous, MAX_BATCH))


def _check_diameters(diameters) -> np.ndarray:
    d = np.asarray(diameters, dtype=np.float64)
    if d.ndim != 1:
        raise InputError(f"diameters must be a 1-D array (mm), got shape {d.shape}")
    if d.size and (not np.all(np.isfinite(d)) or d.min() <= 0.0):
        raise InputError(f"diameters must be finite and > 0 mm; got min {d.min() if d.size else None!r}")
    return d[np.argsort(-d, kind="stable")].copy()


def _check_rng(rng):
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng = {rng!r} must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed))")


def _check_common(d0, gap_factor, max_attempts_per_particle):
    d0 = require_positive("d0 (min_aggregate_diameter)", d0, "mm")
    gap_factor = require_range("gap_factor", gap_factor, 0.0, 10.0)
    if not isinstance(max_attempts_per_particle, (int, np.integer)) or max_attempts_per_particle < 1:
        raise InputError(f"max_attempts_per_particle = {max_attempts_per_particle!r} must be an integer >= 1")
    return d0, gap_factor, int(max_attempts_per_particle)


def _failure(i, d, attempts, max_attempts, where, volume):
    placed = float(np.pi / 6.0 * np.sum(d[:i] ** 3))
    target = float(np.pi / 6.0 * np.sum(d ** 3))
    return PlacementError(
        f"could not place particle {i + 1} of {d.size} (diameter {d[i]:.4g} mm) in {where} after "
        f"{max_attempts} attempts; {i} particles placed ({placed:.6g} of {target:.6g} mm³, i.e. "
        f"{placed / volume:.3f} of the volume {volume:.6g} mm³, target fraction {target / volume:.3f}): "
        f"the aggregate fraction is too high for the shape — enlarge the specimen, lower the "
        f"aggregate fraction, reduce gap_factor, or raise max_attempts_per_particle (total attempts {attempts})")


def _grid(span: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells per axis and cell sizes (>= reach) covering ``span`` (3,) mm."""
    h = max(reach, 1e-12)
    while True:
        n = np.maximum(1, np.floor(span / h)).astype(np.int64)
        if int(np.prod(n)) <= MAX_CELLS:
            return n, np.where(n > 1, span / n, np.maximum(span, h))
        h *= 1.25


def place_particles(diameters, shape, surface_nodes, d0, rng, *, gap_factor=0.2, surface_clearance_factor=0.55,
                    max_attempts_per_particle=100_000, obstacles=None, obstacle_gap=None) -> PlacementResult:
    """Place spheres in ``shape`` by try-and-reject, largest first (docs/ldpm_geometry.md,
    'Particle placement').

    Args:
        diameters: (n,) particle diameters, mm (placed in descending order).
        shape: a shape of ``hcg_fe2.geometry.shapes`` (``code()``, ``bounds()``, ``volume()``).
        surface_nodes: (S, 3) zero-radius surface nodes, mm (may be empty or None).
        d0: minimum aggregate diameter, mm; sets the gap and the surface clearance.
        rng: the only source of randomness.
        gap_factor: particle–particle surface gap / d0 (WB: 0.2).
        surface_clearance_factor: extra clearance to surface nodes / d0 (WB: 0.55, i.e. a
            fictitious surface-node diameter 1.1·d0).
        max_attempts_per_particle: candidates tried for one particle before giving up.
        obstacles: optional ``(points (m, 3), radii (m,))`` that particles keep clear of (bars
            sampled densely enough, see :func:`obstacle_sample_spacing`), mm.
        obstacle_gap: surface gap between a particle and an obstacle, mm (default the particle gap).

    Returns:
        :class:`PlacementResult` with centres (n, 3) in placement order.

    Raises:
        InputError: bad arguments (before any work).
        PlacementError: a particle could not be placed within ``max_attempts_per_particle``.
    """
    t0 = time.perf_counter()
    _check_rng(rng)
    d0, gap_factor, max_att = _check_common(d0, gap_factor, max_attempts_per_particle)
    clear_f = require_range("surface_clearance_factor", surface_clearance_factor, 0.0, 10.0)
    d = _check_diameters(diameters)
    nodes = np.zeros((0, 3)) if surface_nodes is None else np.ascontiguousarray(surface_nodes, dtype=np.float64)
    if nodes.size == 0:
        nodes = np.zeros((0, 3))
    if nodes.ndim != 2 or nodes.shape[1] != 3:
        raise InputError(f"surface_nodes must have shape (S, 3) (mm), got {nodes.shape}")
    if not np.all(np.isfinite(nodes)):
        raise InputError("surface_nodes must be finite")
    code, params = shape.code()
    params = np.ascontiguousarray(params, dtype=np.float64)
    lo, hi = (np.asarray(b, dtype=np.float64).copy() for b in shape.bounds())
    target = float(np.pi / 6.0 * np.sum(d**3))
    if d.size == 0:
        return PlacementResult(np.zeros((0, 3)), d, 0.0, 0.0, 0, time.perf_counter() - t0)
    span = hi - lo
    if d[0] > span.min():
        raise PlacementError(f"particle diameter {d[0]:g} mm exceeds the smallest bounding-box size "
                             f"{span.min():g} mm of the shape: it cannot be placed")
    gap = gap_factor * d0
    clearance = clear_f * d0
    radii = 0.5 * d
    if obstacles is None:
        o_pts, o_rad = np.zeros((0, 3)), np.zeros(0)
    else:
        o_pts = np.ascontiguousarray(obstacles[0], dtype=np.float64).reshape(-1, 3)
        o_rad = np.ascontiguousarray(obstacles[1], dtype=np.float64).reshape(-1)
        if o_rad.shape[0] != o_pts.shape[0] or not (np.all(np.isfinite(o_pts)) and np.all(o_rad >= 0.0)):
            raise InputError("obstacles must be finite points (m, 3) with radii (m,) >= 0 (mm)")
    o_gap = gap if obstacle_gap is None else require_range("obstacle_gap", obstacle_gap, 0.0, math.inf, unit="mm")
    reach = max(2.0 * radii[0] + gap, radii[0] + clearance,
                radii[0] + (float(o_rad.max()) if o_rad.size else 0.0) + o_gap)
    n, h = _grid(span, reach)
    s_head, s_next = _build_cell_list(nodes, lo, h, n)
    o_head, o_next = _build_cell_list(o_pts, lo, h, n)
    p_head = np.full(int(np.prod(n)), -1, np.int64)
    p_next = np.full(d.size, -1, np.int64)
    centres = np.zeros((d.size, 3))
    i, att, attempts, batch, placed_in_call = 0, 0, 0, 0, 0
    while i < d.size:
        batch = next_batch_size(batch, placed_in_call, d.size - i)
        cand = rng.random((batch, 3))
        i_new, used, status, att = _place_in_shape(radii, centres, i, att, cand, code, params, lo, hi, gap,
                                                   clearance, nodes, s_head, s_next, p_head, p_next, h, n,
                                                   max_att, o_pts, o_rad, o_gap, o_head, o_next)
        attempts += int(used)
        placed_in_call = i_new - i
        i = int(i_new)
        if status == 1:
            raise _failure(i, d, attempts, max_att, f"the {getattr(shape, 'kind', 'shape')}", shape.volume())
    return PlacementResult(centres, d, target, target, attempts, time.perf_counter() - t0)


def obstacle_sample_spacing(min_particle_radius: float, min_obstacle_radius: float, gap: float) -> float:
    """Largest spacing of points along a bar that still keeps every particle off the bar.

    A particle kept ``D = r + ρ + g`` from two sample points a spacing s apart can come as close
    as ``sqrt(D² − s²/4)`` to the bar axis between them; requiring that to be ≥ r + ρ gives
    s ≤ 2·sqrt(g·(2(r + ρ) + g)), smallest for the smallest particle and bar.
    """
    rr = min_particle_radius + min_obstacle_radius
    return 2.0 * math.sqrt(max(gap, 0.0) * (2.0 * rr + gap)) if gap > 0.0 else 0.25 * rr


def place_particles_periodic(diameters, box_length, d0, rng, *, gap_factor=0.2,
                             max_attempts_per_particle=100_000) -> PlacementResult:
    """Place spheres in the periodic cube [0, L)³ with minimum-image distances (no surface nodes).

    Particles may straddle the cube faces (their periodic images represent them).

    Args:
        diameters: (n,) diameters, mm (placed in descending order).
        box_length: cube edge L, mm; must be >= 2·da (da = largest diameter).
        d0: minimum aggregate diameter, mm; sets the gap ``gap_factor·d0``.
        rng: the only source of randomness.
        gap_factor: particle–particle surface gap / d0.
        max_attempts_per_particle: candidates tried for one particle before giving up.

    Returns:
        :class:`PlacementResult`, centres in [0, L)³.

    Raises:
        InputError: bad arguments or a box smaller than 2·da.
        PlacementError: a particle could not be placed.
    """
    t0 = time.perf_counter()
    _check_rng(rng)
    d0, gap_factor, max_att = _check_common(d0, gap_factor, max_attempts_per_particle)
    box = require_positive("box_length", box_length, "mm")
    d = _check_diameters(diameters)
    da = float(d[0]) if d.size else d0
    if box < 2.0 * da:
        raise InputError(f"box_length = {box:g} mm is too small: it must be >= 2·da = {2 * da:g} mm "
                         f"(da = largest diameter {da:g} mm)")
    target = float(np.pi / 6.0 * np.sum(d**3))
    if d.size == 0:
        return PlacementResult(np.zeros((0, 3)), d, 0.0, 0.0, 0, time.perf_counter() - t0)
    gap = gap_factor * d0
    radii = 0.5 * d
    reach = 2.0 * radii[0] + gap
    n = max(1, int(math.floor(box / reach)))
    while n**3 > MAX_CELLS:
        n -= 1
    p_head = np.full(n**3, -1, np.int64)
    p_next = np.full(d.size, -1, np.int64)
    centres = np.zeros((d.size, 3))
    i, att, attempts, batch, placed_in_call = 0, 0, 0, 0, 0
    while i < d.size:
        batch = next_batch_size(batch, placed_in_call, d.size - i)
        cand = rng.random((batch, 3))
        i_new, used, status, att = _place_periodic(radii, centres, i, att, cand, box, gap, p_head, p_next, n,
                                                   max_att)
        attempts += int(used)
        placed_in_call = i_new - i
        i = int(i_new)
        if status == 1:
            raise _failure(i, d, attempts, max_att, f"the periodic cube of edge {box:g} mm", box**3)
    return PlacementResult(centres, d, target, target, attempts, time.perf_counter() - t0)
