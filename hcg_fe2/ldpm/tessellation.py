# SPDX-License-Identifier: MIT
"""LDPM tessellation: the 12 facets of each Delaunay tetrahedron, their geometry and the cell masses.

Owns the facet construction of docs/ldpm_geometry.md, 'Tessellation' (edge, face and tet points
from the particle
radii; facet order of 'The 12 facets'; projected area, normal/tangent frame, centroid, lever arms, cone
volumes) and the lumped cell mass and rotational inertia of 'Masses and inertias'. Does not own the Delaunay
meshing (``hcg_fe2.geometry``), the choice of the fictitious surface-node diameter 1.1·d0
(the caller passes the tessellation diameters) or any file format.

Conventions (units mm, t):

* Facet ``k`` of tet ``t`` is row ``12 t + k``; ``(a, b) = FACET_PAIRS[k]`` are *local* node
  indices with ``a < b`` and the facet uses the face point of face ``FACET_FACES[k]`` (face ``j`` is
  the face opposite local node ``j``).
* Vertices ``P1 = T`` (tet point), ``P2 = F`` (face point), ``P3 = E_ab`` (edge point), with
  ``P2``/``P3`` swapped when needed so that ``(P2 - P1) × (P3 - P1)`` points along ``a → b``.
* The model normal is the edge direction ``n = (x_b - x_a)/ℓ``; the area is the projection of
  the facet on the plane ⊥ ``n``.
* Cone volumes ``V_a = s·vol(x_a, P1, P2, P3)``, ``V_b = −s·vol(x_b, P1, P2, P3)``: both are
  positive when the facet plane separates ``a`` and ``b`` and the facet is not *folded*.
  ``s = FacetData.orientation`` is +1 except for folded facets (s = −1): facets whose triangle
  (T, F, E), oriented as the boundary of the cell of ``a`` (the combinatorial orientation of
  :data:`FACET_REFERENCE_SIGN` times the tet orientation), points from ``b`` to ``a``, i.e. the
  triangle seen along the edge is inverted. This happens in tets whose nodes are closer than the
  sum of their radii (overlapping spheres, ℓ < r_a + r_b): the 12 folded facets of the 158 964 of
  the notched-core benchmark lie in four tets of surface nodes 3.5–5.1 mm apart at the notch tip,
  where the fictitious surface radii sum to 6.6 mm; the prism, cylinder and dog-bone meshes have
  none. With this sign the cone volumes partition every tet exactly: Σ over its facets of
  ``V_a + V_b`` = |tet volume|, and ``V_a + V_b = s A ℓ / 3``.
  The reference codes use ``|V_a| + |V_b|`` (docs/ldpm_geometry.md, 'Facet geometry'), kept as
  ``FacetData.volume``; it overcounts by ~1e-7–1e-5 where facets fold or cones invert.

All coordinates are taken from per-tet point arrays ``(T, 4, 3)`` so that a periodic RVE can
pass unwrapped image coordinates; node ids only label the facets.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from hcg_fe2.errors import InputError, require_range

#: (12, 2) local node pair (a, b), a < b, of facet k of a tet (docs/ldpm_geometry.md, 'The 12 facets').
FACET_PAIRS = np.array([[0, 1], [0, 1], [0, 2], [0, 2], [0, 3], [0, 3],
                        [1, 2], [1, 2], [1, 3], [1, 3], [2, 3], [2, 3]], dtype=np.int64)
#: (12,) face whose face point is vertex P2 of facet k; face j is opposite local node j.
FACET_FACES = np.array([2, 3, 1, 3, 1, 2, 0, 3, 0, 2, 0, 1], dtype=np.int64)

#: (6, 2) the tet edges (local), numbered (0,1),(0,2),(0,3),(1,2),(1,3),(2,3).
_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], dtype=np.int64)
#: (4, 4) edge number of local pair (i, j), i ≠ j (-1 on the diagonal).
_EDGE_OF = np.array([[-1, 0, 1, 2], [0, -1, 3, 4], [1, 3, -1, 5], [2, 4, 5, -1]], dtype=np.int64)
#: (12,) edge number of facet k.
_FACET_EDGE = np.array([0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5], dtype=np.int64)
#: (12,) sign of ((F − T) × (E_ab − T)) · (x_b − x_a) in a positively oriented tet with zero radii
#: (points at edge midpoints, face and tet centroids): the combinatorial orientation of facet k.
FACET_REFERENCE_SIGN = np.array([1, -1, -1, 1, 1, -1, 1, -1, -1, 1, 1, -1], dtype=np.int64)


@dataclass
class FacetData:
    """Geometry of all facets, row ``12 t + k`` = facet k of tet t (mm, reference configuration).

    Attributes:
        tet: (F,) int64 tet id.
        node_a: (F,) int64 global id of node a (lower local index).
        node_b: (F,) int64 global id of node b.
        vertices: (F, 3, 3) P1 = tet point, P2 = face point, P3 = edge point, mm, ordered so
            that (P2 − P1) × (P3 − P1) points along a → b.
        centroid: (F, 3) mean of the three vertices (unprojected facet), mm.
        normal: (F, 3) unit edge direction a → b.
        tangent_m: (F, 3) unit tangent ⊥ normal (deterministic: normal × e_k, k = axis of the
            smallest |normal_k|, normalised).
        tangent_l: (F, 3) normal × tangent_m.
        area: (F,) projected area A = A_f |n_f · n|, mm².
        length: (F,) edge length ℓ = |x_b − x_a|, mm.
        volume: (F,) |V_a| + |V_b| (reference-code convention), mm³.
        volume_signed: (F,) V_a + V_b = orientation · A ℓ / 3, mm³ (sums to the tet volume).
        cone_volume_a: (F,) signed cone volume V_a from node a, mm³.
        cone_volume_b: (F,) signed cone volume V_b from node b, mm³.
        lever_a: (F, 3) centroid − x_a, mm.
        lever_b: (F, 3) centroid − x_b, mm.
        inertia_a: (F, 3) diagonal of J = tr(Π) I − Π of cone a about x_a per unit density
            (computed with |V_a|), mm⁵.
        inertia_b: (F, 3) same for cone b about x_b, mm⁵.
        orientation: (F,) int8, +1, or −1 for a folded facet (see the module docstring).
    """

    tet: np.ndarray
    node_a: np.ndarray
    node_b: np.ndarray
    vertices: np.ndarray
    centroid: np.ndarray
    normal: np.ndarray
    tangent_m: np.ndarray
    tangent_l: np.ndarray
    area: np.ndarray
    length: np.ndarray
    volume: np.ndarray
    volume_signed: np.ndarray
    cone_volume_a: np.ndarray
    cone_volume_b: np.ndarray
    lever_a: np.ndarray
    lever_b: np.ndarray
    inertia_a: np.ndarray
    inertia_b: np.ndarray
    orientation: np.ndarray

    @property
    def n_facets(self) -> int:
        """Number of facets F = 12 T."""
        return int(self.area.shape[0])


@dataclass
class CellData:
    """Per-node cell volume, lumped mass and rotational inertia (docs/ldpm_geometry.md, 'Masses and
    inertias').

    Attributes:
        volume: (N,) Σ |cone volume| over the incident facets (reference convention), mm³.
        volume_signed: (N,) Σ signed cone volumes; Σ_i equals the total tet volume, mm³.
        mass: (N,) density · volume, t.
        rotational_inertia: (N, 3) density · Σ J diagonal about the node, t·mm².
    """

    volume: np.ndarray
    volume_signed: np.ndarray
    mass: np.ndarray
    rotational_inertia: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.volume.shape[0])


# ----------------------------------------------------------------------------------------------
# tetrahedra
# ----------------------------------------------------------------------------------------------

def _as_nodes_tets(nodes, tets):
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    if nodes.ndim != 2 or nodes.shape[1] != 3:
        raise InputError(f"nodes must have shape (N, 3), got {nodes.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4:
        raise InputError(f"tets must have shape (T, 4), got {tets.shape}")
    if tets.size and (tets.min() < 0 or tets.max() >= nodes.shape[0]):
        raise InputError(f"tet node ids must lie in [0, {nodes.shape[0] - 1}]")
    return nodes, tets


def tet_volumes(nodes, tets) -> np.ndarray:
    """Signed tet volumes det[x1−x0, x2−x0, x3−x0]/6.

    Args:
        nodes: (N, 3) coordinates, mm.
        tets: (T, 4) node ids.

    Returns:
        (T,) signed volumes, mm³ (positive for positively oriented tets).
    """
    nodes, tets = _as_nodes_tets(nodes, tets)
    x = nodes[tets]
    a = x[:, 1] - x[:, 0]
    b = x[:, 2] - x[:, 0]
    c = x[:, 3] - x[:, 0]
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def clean_tets(nodes, tets, rel_tol: float = 1e-10):
    """Remove degenerate tets and orient the others positively (docs/ldpm_geometry.md, 'Tetrahedralization').

    A tet is degenerate if |V| < rel_tol · ℓ̄³ with ℓ̄ the mean of its six edge lengths.
    Negatively oriented tets get their local nodes 2 and 3 swapped.

    Args:
        nodes: (N, 3) coordinates, mm.
        tets: (T, 4) node ids.
        rel_tol: relative volume threshold, in [0, 1).

    Returns:
        ``(tets_clean, n_removed)``: (T', 4) int64 positively oriented tets and the number removed.
    """
    rel_tol = require_range("rel_tol", rel_tol, 0.0, 1.0, high_open=True)
    nodes, tets = _as_nodes_tets(nodes, tets)
    x = nodes[tets]
    vol = np.einsum("ij,ij->i", x[:, 1] - x[:, 0], np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 0])) / 6.0
    mean_edge = np.zeros(tets.shape[0])
    for i, j in _EDGES:
        mean_edge += np.linalg.norm(x[:, j] - x[:, i], axis=1)
    mean_edge /= 6.0
    keep = np.abs(vol) >= rel_tol * mean_edge**3
    keep &= np.abs(vol) > 0.0
    out = tets[keep].copy()
    neg = vol[keep] < 0.0
    out[neg, 2], out[neg, 3] = tets[keep][neg, 3], tets[keep][neg, 2]
    return np.ascontiguousarray(out, dtype=np.int64), int(tets.shape[0] - out.shape[0])


# ----------------------------------------------------------------------------------------------
# kernel
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _gap_mid(px, py, pz, xk, yk, zk, rk):
    """G(p, k): midpoint between p and the surface of particle k (centre xk, radius rk)."""
    dx = xk - px
    dy = yk - py
    dz = zk - pz
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    s = 0.5 * (d - rk) / d
    return px + s * dx, py + s * dy, pz + s * dz


@numba.njit(cache=True)
def _cone_inertia(ax, ay, az, bx, by, bz, cx, cy, cz, vabs):
    """Diagonal of J = tr(Π) I − Π for the tet (0, a, b, c) of volume vabs (per unit density)."""
    sx = ax + bx + cx
    sy = ay + by + cy
    sz = az + bz + cz
    f = vabs / 20.0
    pxx = f * (ax * ax + bx * bx + cx * cx + sx * sx)
    pyy = f * (ay * ay + by * by + cy * cy + sy * sy)
    pzz = f * (az * az + bz * bz + cz * cz + sz * sz)
    return pyy + pzz, pxx + pzz, pxx + pyy


@numba.njit(cache=True)
def tessellate_kernel(tet_points, tet_radii):
    """Facet geometry of every tet (docs/ldpm_geometry.md, 'Tessellation', 'Masses and inertias');
    row 12 t + k = facet k of tet t.

    Args:
        tet_points: (T, 4, 3) float64 coordinates of the four nodes of each tet, mm.
        tet_radii: (T, 4) float64 tessellation radii of the four nodes, mm.

    Returns:
        Tuple, in this order (F = 12 T): vertices (F, 3, 3), centroid (F, 3), normal (F, 3),
        tangent_m (F, 3), tangent_l (F, 3), area (F,), length (F,), volume_abs (F,),
        volume_signed (F,), cone_volume_a (F,), cone_volume_b (F,), lever_a (F, 3),
        lever_b (F, 3), inertia_a (F, 3), inertia_b (F, 3), orientation (F,) int8.
        Internal: use :func:`build_facets`, which wraps it into :class:`FacetData`.
    """
    nt = tet_points.shape[0]
    nf = 12 * nt
    vertices = np.empty((nf, 3, 3))
    centroid = np.empty((nf, 3))
    normal = np.empty((nf, 3))
    tan_m = np.empty((nf, 3))
    tan_l = np.empty((nf, 3))
    area = np.empty(nf)
    length = np.empty(nf)
    vol_abs = np.empty(nf)
    vol_signed = np.empty(nf)
    cone_a = np.empty(nf)
    cone_b = np.empty(nf)
    lever_a = np.empty((nf, 3))
    lever_b = np.empty((nf, 3))
    inertia_a = np.empty((nf, 3))
    inertia_b = np.empty((nf, 3))
    orient = np.empty(nf, dtype=np.int8)

    ep = np.empty((6, 3))  # edge points
    fp = np.empty((4, 3))  # face points
    for t in range(nt):
        x = tet_points[t]
        r = tet_radii[t]
        # orientation of the tet: sign of det[x1 − x0, x2 − x0, x3 − x0] (+1 if degenerate)
        ux = x[1, 0] - x[0, 0]
        uy = x[1, 1] - x[0, 1]
        uz = x[1, 2] - x[0, 2]
        vx = x[2, 0] - x[0, 0]
        vy = x[2, 1] - x[0, 1]
        vz = x[2, 2] - x[0, 2]
        wx = x[3, 0] - x[0, 0]
        wy = x[3, 1] - x[0, 1]
        wz = x[3, 2] - x[0, 2]
        det = ux * (vy * wz - vz * wy) + uy * (vz * wx - vx * wz) + uz * (vx * wy - vy * wx)
        tet_sign = -1 if det < 0.0 else 1
        # edge points: midpoint of the inter-particle gap on the edge
        for e in range(6):
            a = _EDGES[e, 0]
            b = _EDGES[e, 1]
            dx = x[b, 0] - x[a, 0]
            dy = x[b, 1] - x[a, 1]
            dz = x[b, 2] - x[a, 2]
            ell = np.sqrt(dx * dx + dy * dy + dz * dz)
            s = (r[a] + 0.5 * (ell - r[a] - r[b])) / ell
            ep[e, 0] = x[a, 0] + s * dx
            ep[e, 1] = x[a, 1] + s * dy
            ep[e, 2] = x[a, 2] + s * dz
        # face points: face k (opposite node k) = mean over its vertices j of G(E_opposite, j)
        for k in range(4):
            sx = 0.0
            sy = 0.0
            sz = 0.0
            for j in range(4):
                if j == k:
                    continue
                # the two face vertices other than j
                o1 = -1
                o2 = -1
                for i in range(4):
                    if i != k and i != j:
                        if o1 < 0:
                            o1 = i
                        else:
                            o2 = i
                e = _EDGE_OF[o1, o2]
                gx, gy, gz = _gap_mid(ep[e, 0], ep[e, 1], ep[e, 2], x[j, 0], x[j, 1], x[j, 2], r[j])
                sx += gx
                sy += gy
                sz += gz
            fp[k, 0] = sx / 3.0
            fp[k, 1] = sy / 3.0
            fp[k, 2] = sz / 3.0
        # tet point
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for k in range(4):
            gx, gy, gz = _gap_mid(fp[k, 0], fp[k, 1], fp[k, 2], x[k, 0], x[k, 1], x[k, 2], r[k])
            tx += gx
            ty += gy
            tz += gz
        tx *= 0.25
        ty *= 0.25
        tz *= 0.25

        for k in range(12):
            row = 12 * t + k
            a = FACET_PAIRS[k, 0]
            b = FACET_PAIRS[k, 1]
            fc = FACET_FACES[k]
            e = _FACET_EDGE[k]
            # edge direction
            dx = x[b, 0] - x[a, 0]
            dy = x[b, 1] - x[a, 1]
            dz = x[b, 2] - x[a, 2]
            ell = np.sqrt(dx * dx + dy * dy + dz * dz)
            nx = dx / ell
            ny = dy / ell
            nz = dz / ell
            # vertices
            p2x = fp[fc, 0]
            p2y = fp[fc, 1]
            p2z = fp[fc, 2]
            p3x = ep[e, 0]
            p3y = ep[e, 1]
            p3z = ep[e, 2]
            ux = p2x - tx
            uy = p2y - ty
            uz = p2z - tz
            vx = p3x - tx
            vy = p3y - ty
            vz = p3z - tz
            cx = uy * vz - uz * vy
            cy = uz * vx - ux * vz
            cz = ux * vy - uy * vx
            dot = cx * nx + cy * ny + cz * nz
            sgn = tet_sign * FACET_REFERENCE_SIGN[k]
            if dot < 0.0:
                sgn = -sgn
                p2x, p3x = p3x, p2x
                p2y, p3y = p3y, p2y
                p2z, p3z = p3z, p2z
                cx = -cx
                cy = -cy
                cz = -cz
                dot = -dot
            orient[row] = sgn
            vertices[row, 0, 0] = tx
            vertices[row, 0, 1] = ty
            vertices[row, 0, 2] = tz
            vertices[row, 1, 0] = p2x
            vertices[row, 1, 1] = p2y
            vertices[row, 1, 2] = p2z
            vertices[row, 2, 0] = p3x
            vertices[row, 2, 1] = p3y
            vertices[row, 2, 2] = p3z
            gx = (tx + p2x + p3x) / 3.0
            gy = (ty + p2y + p3y) / 3.0
            gz = (tz + p2z + p3z) / 3.0
            centroid[row, 0] = gx
            centroid[row, 1] = gy
            centroid[row, 2] = gz
            normal[row, 0] = nx
            normal[row, 1] = ny
            normal[row, 2] = nz
            # tangent m = normalize(n × e_k), k = axis of the smallest |n_k|
            ax_ = abs(nx)
            ay_ = abs(ny)
            az_ = abs(nz)
            if ax_ <= ay_ and ax_ <= az_:
                mx, my, mz = 0.0, nz, -ny
            elif ay_ <= az_:
                mx, my, mz = -nz, 0.0, nx
            else:
                mx, my, mz = ny, -nx, 0.0
            mn = np.sqrt(mx * mx + my * my + mz * mz)
            mx /= mn
            my /= mn
            mz /= mn
            tan_m[row, 0] = mx
            tan_m[row, 1] = my
            tan_m[row, 2] = mz
            tan_l[row, 0] = ny * mz - nz * my
            tan_l[row, 1] = nz * mx - nx * mz
            tan_l[row, 2] = nx * my - ny * mx
            # projected area A = A_f |n_f · n| = |ñ · n| / 2
            area[row] = 0.5 * dot
            length[row] = ell
            # cone volumes along a → b: (1/6) (P1 − x_a)·ñ and (1/6) (x_b − P1)·ñ, ñ along a → b;
            # signed by the facet orientation so that they partition the tet
            va = ((tx - x[a, 0]) * cx + (ty - x[a, 1]) * cy + (tz - x[a, 2]) * cz) / 6.0
            vb = ((x[b, 0] - tx) * cx + (x[b, 1] - ty) * cy + (x[b, 2] - tz) * cz) / 6.0
            cone_a[row] = sgn * va
            cone_b[row] = sgn * vb
            vol_signed[row] = sgn * (va + vb)
            vol_abs[row] = abs(va) + abs(vb)
            lever_a[row, 0] = gx - x[a, 0]
            lever_a[row, 1] = gy - x[a, 1]
            lever_a[row, 2] = gz - x[a, 2]
            lever_b[row, 0] = gx - x[b, 0]
            lever_b[row, 1] = gy - x[b, 1]
            lever_b[row, 2] = gz - x[b, 2]
            # rotational inertia of the cones about their node
            for side in range(2):
                nd = a if side == 0 else b
                ox = x[nd, 0]
                oy = x[nd, 1]
                oz = x[nd, 2]
                jx, jy, jz = _cone_inertia(tx - ox, ty - oy, tz - oz, p2x - ox, p2y - oy, p2z - oz,
                                           p3x - ox, p3y - oy, p3z - oz, abs(va) if side == 0 else abs(vb))
                if side == 0:
                    inertia_a[row, 0] = jx
                    inertia_a[row, 1] = jy
                    inertia_a[row, 2] = jz
                else:
                    inertia_b[row, 0] = jx
                    inertia_b[row, 1] = jy
                    inertia_b[row, 2] = jz
    return (vertices, centroid, normal, tan_m, tan_l, area, length, vol_abs, vol_signed,
            cone_a, cone_b, lever_a, lever_b, inertia_a, inertia_b, orient)


# ----------------------------------------------------------------------------------------------
# public wrappers
# ----------------------------------------------------------------------------------------------

def build_facets(nodes, tessellation_diameters, tets, *, tet_points=None) -> FacetData:
    """Build the 12 facets of every tet (docs/ldpm_geometry.md, 'Tessellation').

    Args:
        nodes: (N, 3) node coordinates, mm (ignored for geometry if ``tet_points`` is given).
        tessellation_diameters: (N,) diameters used by the tessellation, mm (> 0; surface nodes
            already carry their fictitious 1.1·d0, docs/ldpm_geometry.md, 'Tessellation'). Radius =
            diameter / 2.
        tets: (T, 4) node ids (should be positively oriented, see :func:`clean_tets`; the facet
            geometry itself does not depend on the orientation).
        tet_points: optional (T, 4, 3) coordinates of the tet nodes, mm — e.g. unwrapped periodic
            images; node ids are still taken from ``tets``.

    Returns:
        :class:`FacetData` with F = 12 T rows.
    """
    nodes, tets = _as_nodes_tets(nodes, tets)
    d = np.ascontiguousarray(tessellation_diameters, dtype=np.float64)
    if d.shape != (nodes.shape[0],):
        raise InputError(f"tessellation_diameters must have shape ({nodes.shape[0]},), got {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise InputError("tessellation_diameters must be finite and >= 0 mm")
    if tet_points is None:
        pts = nodes[tets]
    else:
        pts = np.ascontiguousarray(tet_points, dtype=np.float64)
        if pts.shape != (tets.shape[0], 4, 3):
            raise InputError(f"tet_points must have shape ({tets.shape[0]}, 4, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("tet coordinates must be finite")
    radii = np.ascontiguousarray(0.5 * d[tets])
    (vertices, centroid, normal, tan_m, tan_l, area, length, vol_abs, vol_signed,
     cone_a, cone_b, lever_a, lever_b, inertia_a, inertia_b, orient) = tessellate_kernel(pts, radii)
    nt = tets.shape[0]
    return FacetData(
        tet=np.repeat(np.arange(nt, dtype=np.int64), 12),
        node_a=np.ascontiguousarray(tets[:, FACET_PAIRS[:, 0]].reshape(-1)),
        node_b=np.ascontiguousarray(tets[:, FACET_PAIRS[:, 1]].reshape(-1)),
        vertices=vertices, centroid=centroid, normal=normal, tangent_m=tan_m, tangent_l=tan_l,
        area=area, length=length, volume=vol_abs, volume_signed=vol_signed,
        cone_volume_a=cone_a, cone_volume_b=cone_b, lever_a=lever_a, lever_b=lever_b,
        inertia_a=inertia_a, inertia_b=inertia_b, orientation=orient)


def cell_properties(facets: FacetData, n_nodes: int, density: float) -> CellData:
    """Cell volumes, lumped masses and rotational inertias of the nodes (docs/ldpm_geometry.md,
    'Masses and inertias').

    Args:
        facets: the :class:`FacetData` of the specimen.
        n_nodes: number of nodes N (ids in ``facets.node_a/node_b`` must be < N).
        density: concrete density ρ, t/mm³ (> 0).

    Returns:
        :class:`CellData`; masses in t, inertias in t·mm² (diagonal, about the node).
    """
    n_nodes = int(n_nodes)
    if n_nodes < 1:
        raise InputError(f"n_nodes = {n_nodes} must be >= 1")
    rho = float(density)
    if not np.isfinite(rho) or rho <= 0.0:
        raise InputError(f"density = {density!r} must be finite and > 0 t/mm³")
    na, nb = facets.node_a, facets.node_b
    if na.size and max(int(na.max()), int(nb.max())) >= n_nodes:
        raise InputError(f"facet node ids exceed n_nodes - 1 = {n_nodes - 1}")

    def acc(wa, wb):
        return np.bincount(na, weights=wa, minlength=n_nodes) + np.bincount(nb, weights=wb, minlength=n_nodes)

    volume = acc(np.abs(facets.cone_volume_a), np.abs(facets.cone_volume_b))
    volume_signed = acc(facets.cone_volume_a, facets.cone_volume_b)
    inertia = np.empty((n_nodes, 3))
    for c in range(3):
        inertia[:, c] = acc(facets.inertia_a[:, c], facets.inertia_b[:, c])
    return CellData(volume=volume, volume_signed=volume_signed, mass=rho * volume,
                    rotational_inertia=rho * inertia)
