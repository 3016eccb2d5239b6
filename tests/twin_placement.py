# SPDX-License-Identifier: MIT
"""Slow NumPy twin of ``hcg_fe2.ldpm.placement``: brute-force checks and a brute-force placer.

Owns the independent checks used by ``tests/test_placement.py``: all-pairs gaps (direct and
minimum-image), clearance to every surface node, containment (independent formulas per shape),
simple surface-node generators for the test shapes, and O(n) per-candidate placers that consume
the random candidates exactly like the Numba kernels (so both must give identical centres).
"""
from __future__ import annotations

import math

import numpy as np

from hcg_fe2.ldpm.signed_distance import signed_distance
from hcg_fe2.ldpm.placement import next_batch_size


# --- brute-force checks -------------------------------------------------------------------------
def min_pair_gap(centres, diameters, box_length=None, chunk=512) -> float:
    """Smallest surface-to-surface gap over all pairs, mm (minimum image if ``box_length``)."""
    c = np.asarray(centres, float)
    r = 0.5 * np.asarray(diameters, float)
    n = c.shape[0]
    best = math.inf
    for a in range(0, n, chunk):
        diff = c[a:a + chunk, None, :] - c[None, :, :]  # (k, n, 3)
        if box_length is not None:
            diff -= box_length * np.round(diff / box_length)
        dist = np.sqrt(np.sum(diff**2, axis=2))
        gap = dist - r[a:a + chunk, None] - r[None, :]
        idx = np.arange(a, min(a + chunk, n))
        gap[idx - a, idx] = np.inf  # self pairs
        best = min(best, float(gap.min()))
    return best


def min_surface_margin(centres, diameters, nodes, chunk=512) -> float:
    """min over particles and surface nodes of |x - s| - r, mm (+inf without nodes)."""
    nodes = np.asarray(nodes, float)
    if nodes.size == 0:
        return math.inf
    c = np.asarray(centres, float)
    r = 0.5 * np.asarray(diameters, float)
    best = math.inf
    for a in range(0, c.shape[0], chunk):
        dist = np.sqrt(np.sum((c[a:a + chunk, None, :] - nodes[None, :, :]) ** 2, axis=2))
        best = min(best, float((dist - r[a:a + chunk, None]).min()))
    return best


def inside_margin(shape, centres, diameters) -> np.ndarray:
    """(n,) distance from each sphere surface to the shape boundary, mm (>= 0: inside), per shape.

    Independent closed-form formulas (not the Numba signed distance) for Prism, Cylinder and
    NotchedBeam.
    """
    c = np.asarray(centres, float)
    r = 0.5 * np.asarray(diameters, float)
    x, y, z = c[:, 0], c[:, 1], c[:, 2]
    kind = shape.kind
    if kind in ("prism", "deep_beam"):
        lx, ly, lz = shape.lx, shape.ly, shape.lz
        return np.min(np.stack([x, lx - x, y, ly - y, z, lz - z]), axis=0) - r
    if kind == "cylinder":
        rad = shape.diameter / 2
        return np.min(np.stack([rad - np.hypot(x, y), z, shape.height - z]), axis=0) - r
    if kind == "notched_beam":
        box = np.min(np.stack([x, shape.length - x, y, shape.thickness - y, z, shape.depth - z]), axis=0)
        rn = shape.notch_width / 2
        straight = shape.notch_depth - rn
        cx = shape.length / 2
        # distance (x-z plane) to the slot rectangle |x-cx| <= rn, z <= straight, and to the tip disc
        ox = np.maximum(np.abs(x - cx) - rn, 0.0)
        oz = np.maximum(z - straight, 0.0)
        d_slot = np.where((ox == 0) & (oz == 0), -1.0, np.hypot(ox, oz))
        d_tip = np.hypot(x - cx, z - straight) - rn
        return np.minimum(box, np.minimum(d_slot, d_tip)) - r
    raise ValueError(f"no independent inside test for shape {kind!r}")


# --- surface nodes for the test shapes ----------------------------------------------------------
def _axis(length, spacing):
    return np.linspace(0.0, length, max(2, int(math.ceil(length / spacing)) + 1))


def prism_surface_nodes(lx, ly, lz, spacing) -> np.ndarray:
    """Regular grid of nodes (spacing ≈ ``spacing`` mm) on the six faces of [0,lx]×[0,ly]×[0,lz]."""
    ax, ay, az = _axis(lx, spacing), _axis(ly, spacing), _axis(lz, spacing)
    pts = []
    for fixed, (u, v), (iu, iv, iw) in (
            ((0.0, lx), (ay, az), (1, 2, 0)), ((0.0, ly), (ax, az), (0, 2, 1)), ((0.0, lz), (ax, ay), (0, 1, 2))):
        uu, vv = np.meshgrid(u, v, indexing="ij")
        for w in fixed:
            p = np.zeros((uu.size, 3))
            p[:, iu], p[:, iv], p[:, iw] = uu.ravel(), vv.ravel(), w
            pts.append(p)
    return np.unique(np.round(np.vstack(pts), 9), axis=0)


def cylinder_surface_nodes(diameter, height, spacing) -> np.ndarray:
    """Rings of nodes on the lateral surface and concentric rings on both end discs."""
    rad = diameter / 2
    pts = []
    n_theta = int(math.ceil(2 * math.pi * rad / spacing))
    th = 2 * math.pi * np.arange(n_theta) / n_theta
    for z in _axis(height, spacing):
        pts.append(np.column_stack([rad * np.cos(th), rad * np.sin(th), np.full(n_theta, z)]))
    n_rings = int(math.ceil(rad / spacing))
    for zc in (0.0, height):
        pts.append(np.array([[0.0, 0.0, zc]]))
        for k in range(1, n_rings):
            rk = rad * k / n_rings
            m = int(math.ceil(2 * math.pi * rk / spacing))
            t = 2 * math.pi * np.arange(m) / m
            pts.append(np.column_stack([rk * np.cos(t), rk * np.sin(t), np.full(m, zc)]))
    return np.vstack(pts)


def notched_beam_surface_nodes(beam, spacing) -> np.ndarray:
    """Box-face grid (without the notch mouth) plus nodes on the notch walls and tip."""
    box = prism_surface_nodes(beam.length, beam.thickness, beam.depth, spacing)
    cx, rn = beam.length / 2, beam.notch_width / 2
    straight = beam.notch_depth - rn
    mouth = (np.abs(box[:, 0] - cx) < rn) & (box[:, 2] == 0.0)
    pts = [box[~mouth]]
    ay = _axis(beam.thickness, spacing)
    for xw in (cx - rn, cx + rn):
        zz, yy = np.meshgrid(_axis(straight, spacing), ay, indexing="ij")
        pts.append(np.column_stack([np.full(zz.size, xw), yy.ravel(), zz.ravel()]))
    th = np.linspace(0.0, math.pi, max(3, int(math.ceil(math.pi * rn / spacing)) + 1))
    for y in ay:
        pts.append(np.column_stack([cx + rn * np.cos(th), np.full(th.size, y), straight + rn * np.sin(th)]))
    return np.vstack(pts)


# --- brute-force placers (same candidate stream as the Numba kernels) -----------------------------
def place_brute_force(diameters, shape, nodes, d0, rng, gap_factor=0.2, clearance_factor=0.55,
                      max_attempts=100_000):
    """O(n) per candidate twin of ``place_particles``; returns (centres, diameters, attempts)."""
    d = np.asarray(diameters, float)
    d = d[np.argsort(-d, kind="stable")]
    r = 0.5 * d
    nodes = np.zeros((0, 3)) if nodes is None else np.asarray(nodes, float).reshape(-1, 3)
    code, params = shape.code()
    sdf = signed_distance.py_func
    lo, hi = (np.asarray(b, float) for b in shape.bounds())
    gap, clear = gap_factor * d0, clearance_factor * d0
    centres = np.zeros((d.size, 3))
    i, att, attempts, batch, placed = 0, 0, 0, 0, 0
    while i < d.size:
        batch = next_batch_size(batch, placed, d.size - i)
        cand = rng.random((batch, 3))
        start = i
        k = 0
        while i < d.size and k < batch:
            u = cand[k]
            k += 1
            att += 1
            x = lo[0] + r[i] + u[0] * (hi[0] - lo[0] - 2.0 * r[i])
            y = lo[1] + r[i] + u[1] * (hi[1] - lo[1] - 2.0 * r[i])
            z = lo[2] + r[i] + u[2] * (hi[2] - lo[2] - 2.0 * r[i])
            ok = sdf(code, params, x, y, z) <= -r[i]
            if ok and nodes.shape[0]:
                dn = (x - nodes[:, 0]) ** 2 + (y - nodes[:, 1]) ** 2 + (z - nodes[:, 2]) ** 2
                ok = bool(np.all(dn >= (r[i] + clear) ** 2))
            if ok and i:
                dp = (x - centres[:i, 0]) ** 2 + (y - centres[:i, 1]) ** 2 + (z - centres[:i, 2]) ** 2
                ok = bool(np.all(dp >= (r[i] + r[:i] + gap) ** 2))
            if ok:
                centres[i] = (x, y, z)
                i += 1
                att = 0
            elif att >= max_attempts:
                raise RuntimeError(f"twin: particle {i} not placed")
        attempts += k
        placed = i - start
    return centres, d, attempts


def place_brute_force_periodic(diameters, box, d0, rng, gap_factor=0.2, max_attempts=100_000):
    """O(n) per candidate twin of ``place_particles_periodic``; returns (centres, diameters, attempts)."""
    d = np.asarray(diameters, float)
    d = d[np.argsort(-d, kind="stable")]
    r = 0.5 * d
    gap = gap_factor * d0
    half = 0.5 * box
    centres = np.zeros((d.size, 3))
    i, att, attempts, batch, placed = 0, 0, 0, 0, 0
    while i < d.size:
        batch = next_batch_size(batch, placed, d.size - i)
        cand = rng.random((batch, 3))
        start = i
        k = 0
        while i < d.size and k < batch:
            p = cand[k] * box
            p[p >= box] -= box
            k += 1
            att += 1
            ok = True
            if i:
                diff = p[None, :] - centres[:i]
                diff = np.where(diff > half, diff - box, np.where(diff < -half, diff + box, diff))
                ok = bool(np.all(np.sum(diff**2, axis=1) >= (r[i] + r[:i] + gap) ** 2))
            if ok:
                centres[i] = p
                i += 1
                att = 0
            elif att >= max_attempts:
                raise RuntimeError(f"twin: particle {i} not placed")
        attempts += k
        placed = i - start
    return centres, d, attempts
