# SPDX-License-Identifier: MIT
"""ParaView exports: VTK XML unstructured grids (``.vtu``) of particles, facets, cells and tets.

Owns the VTU writer. Files are written atomically (:mod:`hcg_fe2.io.atomic`), as ASCII or
inline base64 binary (``encoding="binary"``, the default: little-endian, ``UInt64`` byte-count
headers, no compression — the layout ParaView and meshio read).

What each export is for:

* :func:`write_particles_vtu` — one VTK vertex per particle with point data ``diameter``
  (mm). In ParaView: *Glyph*, glyph type *Sphere* (radius 0.5), *Scale Array* = ``diameter``,
  scale factor 1, to see the aggregates at true size.
* :func:`write_facets_vtu` — one triangle per facet, cell data such as crack opening or
  damage; threshold on a damage array to see cracks.
* :func:`write_cells_vtu` — the polyhedral LDPM cells: each facet triangle is written twice,
  once for each of its two nodes, with cell data ``node`` and ``cell_volume``; *Threshold* on
  ``node`` shows a single closed cell.
* :func:`write_tets_vtu` — the Delaunay tetrahedra over all nodes.

All coordinates in mm; data arrays are written in the units the caller gives.
"""
from __future__ import annotations

import base64
import os
import xml.etree.ElementTree as ET
from typing import Mapping
from xml.sax.saxutils import quoteattr

import numpy as np

from hcg_fe2.errors import InputError, require_choice
from hcg_fe2.io.atomic import atomic_open

__all__ = ["write_particles_vtu", "write_facets_vtu", "write_cells_vtu", "write_tets_vtu",
           "write_vtu", "VTK_VERTEX", "VTK_TRIANGLE", "VTK_TETRA"]

VTK_VERTEX = 1
VTK_TRIANGLE = 5
VTK_TETRA = 10

_ENCODINGS = ("ascii", "binary")
_VTK_TYPES = {
    np.dtype("<f8"): "Float64",
    np.dtype("<f4"): "Float32",
    np.dtype("<i8"): "Int64",
    np.dtype("<i4"): "Int32",
    np.dtype("u1"): "UInt8",
}


def _as_vtk_array(name: str, values, n: int, where: str) -> np.ndarray:
    """Validate a data array of ``n`` tuples and convert it to a little-endian VTK dtype."""
    a = np.asarray(values)
    if a.ndim not in (1, 2) or a.shape[0] != n:
        raise InputError(f"{where} array {name!r} must have shape ({n},) or ({n}, k), got {a.shape}")
    if a.dtype == bool:
        a = a.astype("u1")
    elif np.issubdtype(a.dtype, np.floating):
        a = a.astype("<f4" if a.dtype == np.float32 else "<f8", copy=False)
    elif np.issubdtype(a.dtype, np.integer):
        a = a.astype("u1" if a.dtype == np.uint8 else "<i8", copy=False)
    else:
        raise InputError(f"{where} array {name!r} has unsupported dtype {a.dtype}")
    return np.ascontiguousarray(a)


def _data_array(f, name: str | None, a: np.ndarray, encoding: str, indent: str) -> None:
    """Write one ``<DataArray>`` (``name=None`` for the Points array)."""
    attrs = f'type="{_VTK_TYPES[a.dtype]}"'
    if name is not None:
        attrs += f" Name={quoteattr(name)}"
    if a.ndim == 2:
        attrs += f' NumberOfComponents="{a.shape[1]}"'
    f.write(f'{indent}<DataArray {attrs} format="{encoding}">\n')
    if encoding == "binary":
        raw = a.tobytes()
        header = np.array([len(raw)], dtype="<u8").tobytes()
        # header and payload base64-encoded separately (VTK's "inline binary" layout)
        f.write(indent + "  " + base64.b64encode(header).decode("ascii") + base64.b64encode(raw).decode("ascii"))
    elif a.dtype.kind == "f":
        f.write(indent + "  " + " ".join(repr(v) for v in a.ravel().tolist()))
    else:
        f.write(indent + "  " + " ".join(str(v) for v in a.ravel().tolist()))
    f.write(f"\n{indent}</DataArray>\n")


def write_vtu(path, points, connectivity, offsets, types, point_data: Mapping | None = None,
              cell_data: Mapping | None = None, encoding: str = "binary") -> None:
    """Write a generic VTK XML unstructured grid atomically.

    Args:
        path: output file (``.vtu``); its directory must exist.
        points: (N, 3) coordinates (mm).
        connectivity: (M,) point ids of all cells, concatenated.
        offsets: (C,) end offset of each cell in ``connectivity``.
        types: (C,) VTK cell type ids (e.g. :data:`VTK_TETRA`).
        point_data: name → (N,) or (N, k) array.
        cell_data: name → (C,) or (C, k) array.
        encoding: ``"binary"`` (base64) or ``"ascii"``.
    """
    require_choice("encoding", encoding, _ENCODINGS)
    pts = np.asarray(points, dtype="<f8")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"points must have shape (N, 3), got {pts.shape}")
    n = pts.shape[0]
    conn = np.ascontiguousarray(np.asarray(connectivity, dtype="<i8").ravel())
    offs = np.ascontiguousarray(np.asarray(offsets, dtype="<i8").ravel())
    typ = np.ascontiguousarray(np.asarray(types, dtype="u1").ravel())
    c = offs.size
    if typ.size != c:
        raise InputError(f"types has {typ.size} entries, offsets {c}: one per cell is required")
    if c and (offs[-1] != conn.size or np.any(np.diff(offs) <= 0) or offs[0] <= 0):
        raise InputError("offsets must be increasing and end at len(connectivity)")
    if conn.size and (conn.min() < 0 or conn.max() >= n):
        raise InputError(f"connectivity references points outside 0..{n - 1}")
    pdata = {k: _as_vtk_array(k, v, n, "point_data") for k, v in (point_data or {}).items()}
    cdata = {k: _as_vtk_array(k, v, c, "cell_data") for k, v in (cell_data or {}).items()}

    with atomic_open(path, "w", encoding="ascii", newline="\n") as f:
        f.write('<?xml version="1.0"?>\n')
        f.write('<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
                'header_type="UInt64">\n')
        f.write("  <UnstructuredGrid>\n")
        f.write(f'    <Piece NumberOfPoints="{n}" NumberOfCells="{c}">\n')
        for tag, data in (("PointData", pdata), ("CellData", cdata)):
            if data:
                f.write(f"      <{tag}>\n")
                for name, arr in data.items():
                    _data_array(f, name, arr, encoding, "        ")
                f.write(f"      </{tag}>\n")
        f.write("      <Points>\n")
        _data_array(f, None, np.ascontiguousarray(pts), encoding, "        ")
        f.write("      </Points>\n")
        f.write("      <Cells>\n")
        _data_array(f, "connectivity", conn, encoding, "        ")
        _data_array(f, "offsets", offs, encoding, "        ")
        _data_array(f, "types", typ, encoding, "        ")
        f.write("      </Cells>\n")
        f.write("    </Piece>\n")
        f.write("  </UnstructuredGrid>\n")
        f.write("</VTKFile>\n")


def _triangles(vertices, what: str) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 3 or v.shape[1:] != (3, 3):
        raise InputError(f"{what} vertices must have shape (F, 3, 3), got {v.shape}")
    return v


def write_particles_vtu(path: str | os.PathLike, centres, diameters, point_data: Mapping | None = None,
                        encoding: str = "binary") -> None:
    """Write particles as VTK vertices with point data ``diameter`` (use a sphere glyph).

    Args:
        path: output ``.vtu`` file.
        centres: (n, 3) particle centres (mm).
        diameters: (n,) diameters (mm; 0 for surface nodes).
        point_data: extra name → (n,) or (n, k) arrays (e.g. displacement).
        encoding: ``"binary"`` or ``"ascii"``.
    """
    x = np.asarray(centres, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"centres must have shape (n, 3), got {x.shape}")
    n = x.shape[0]
    d = np.asarray(diameters, dtype=float)
    if d.shape != (n,):
        raise InputError(f"diameters must have shape ({n},), got {d.shape}")
    data = {"diameter": d}
    for k, v in (point_data or {}).items():
        if k == "diameter":
            raise InputError("point_data must not repeat 'diameter'")
        data[k] = v
    ids = np.arange(n, dtype=np.int64)
    write_vtu(path, x, ids, ids + 1, np.full(n, VTK_VERTEX), point_data=data, encoding=encoding)


def write_facets_vtu(path: str | os.PathLike, vertices, cell_data: Mapping | None = None,
                     encoding: str = "binary") -> None:
    """Write one triangle per facet (points not shared between facets).

    Args:
        path: output ``.vtu`` file.
        vertices: (F, 3, 3) facet corner coordinates (mm): facet, corner, xyz.
        cell_data: name → (F,) or (F, 3) arrays, e.g. ``crack_opening``, ``damage``.
        encoding: ``"binary"`` or ``"ascii"``.
    """
    v = _triangles(vertices, "facet")
    nf = v.shape[0]
    conn = np.arange(3 * nf, dtype=np.int64)
    write_vtu(path, v.reshape(-1, 3), conn, 3 * np.arange(1, nf + 1), np.full(nf, VTK_TRIANGLE),
              cell_data=cell_data, encoding=encoding)


def write_cells_vtu(path: str | os.PathLike, vertices, node_a, node_b, cell_volume,
                    encoding: str = "binary") -> None:
    """Write the polyhedral LDPM cells: every facet once for each of its two nodes.

    The file has ``3F`` points and ``2F`` triangles: triangles ``0..F-1`` carry
    ``node = node_a``, triangles ``F..2F-1`` carry ``node = node_b``; cell data
    ``cell_volume`` is ``cell_volume[node]`` (mm³). Thresholding ``node`` to one value shows
    the closed boundary of that node's cell.

    Args:
        path: output ``.vtu`` file.
        vertices: (F, 3, 3) facet corner coordinates (mm).
        node_a, node_b: (F,) the two nodes sharing each facet.
        cell_volume: (N,) cell volume per node (mm³).
        encoding: ``"binary"`` or ``"ascii"``.
    """
    v = _triangles(vertices, "facet")
    nf = v.shape[0]
    a = np.asarray(node_a)
    b = np.asarray(node_b)
    vol = np.asarray(cell_volume, dtype=float)
    if a.shape != (nf,) or b.shape != (nf,):
        raise InputError(f"node_a and node_b must have shape ({nf},), got {a.shape} and {b.shape}")
    if not (np.issubdtype(a.dtype, np.integer) and np.issubdtype(b.dtype, np.integer)):
        raise InputError("node_a and node_b must be integer node ids")
    if vol.ndim != 1:
        raise InputError(f"cell_volume must have shape (N,), got {vol.shape}")
    nodes = np.concatenate([a, b]).astype(np.int64)
    if nodes.size and (nodes.min() < 0 or nodes.max() >= vol.size):
        raise InputError(f"node ids must lie in 0..{vol.size - 1} (len(cell_volume) = {vol.size})")
    conn = np.concatenate([np.arange(3 * nf), np.arange(3 * nf)]).astype(np.int64)
    write_vtu(path, v.reshape(-1, 3), conn, 3 * np.arange(1, 2 * nf + 1), np.full(2 * nf, VTK_TRIANGLE),
              cell_data={"node": nodes, "cell_volume": vol[nodes]}, encoding=encoding)


def write_tets_vtu(path: str | os.PathLike, nodes, tets, point_data: Mapping | None = None,
                   cell_data: Mapping | None = None, encoding: str = "binary") -> None:
    """Write a tetrahedral mesh.

    Args:
        path: output ``.vtu`` file.
        nodes: (N, 3) node coordinates (mm).
        tets: (T, 4) node ids.
        point_data: name → (N,) or (N, k) arrays.
        cell_data: name → (T,) or (T, k) arrays.
        encoding: ``"binary"`` or ``"ascii"``.
    """
    t = np.asarray(tets)
    if t.ndim != 2 or t.shape[1] != 4 or not np.issubdtype(t.dtype, np.integer):
        raise InputError(f"tets must be an integer array of shape (T, 4), got {t.shape} {t.dtype}")
    nt = t.shape[0]
    write_vtu(path, nodes, t.ravel(), 4 * np.arange(1, nt + 1), np.full(nt, VTK_TETRA),
              point_data=point_data, cell_data=cell_data, encoding=encoding)


_NUMPY_TYPES = {v: k for k, v in _VTK_TYPES.items()}


def read_vtu(path) -> dict:
    """Read a ``.vtu`` written by :func:`write_vtu` (ascii or inline binary).

    Returns:
        ``{"points": (N, 3), "connectivity", "offsets", "types", "point_data": {...},
        "cell_data": {...}}``.
    """
    def values(da):
        dtype = _NUMPY_TYPES[da.get("type")]
        text = (da.text or "").strip()
        if da.get("format") == "ascii":
            a = np.array(text.split(), dtype=float).astype(dtype)
        else:
            a = np.frombuffer(base64.b64decode(text[12:]), dtype)
        k = int(da.get("NumberOfComponents", "1"))
        return a.reshape(-1, k) if k > 1 else a

    try:
        piece = ET.parse(path).getroot().find("UnstructuredGrid/Piece")
    except (OSError, ET.ParseError) as err:
        raise InputError(f"cannot read VTU file {path}: {err}") from None
    out = {"points": values(piece.find("Points/DataArray")).reshape(-1, 3)}
    out.update({da.get("Name"): values(da) for da in piece.find("Cells")})
    for key, tag in (("point_data", "PointData"), ("cell_data", "CellData")):
        node = piece.find(tag)
        out[key] = {da.get("Name"): values(da) for da in ([] if node is None else node)}
    return out


def write_pvd(path: str | os.PathLike, frames) -> None:
    """ParaView collection (``.pvd``) of ``(time, file relative to the collection)`` frames,
    written atomically."""
    with atomic_open(path, "w") as fh:
        fh.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n<Collection>\n')
        for t, fn in frames:
            fh.write(f'<DataSet timestep="{t:.9e}" file="{fn}"/>\n')
        fh.write("</Collection>\n</VTKFile>\n")


def read_pvd(path: str | os.PathLike, until: float = float("inf")) -> list:
    """The ``(time, relative file)`` frames of a collection written by :func:`write_pvd` up to
    time ``until`` (relative round-off allowed); [] when there is no such file."""
    from pathlib import Path

    if not Path(path).is_file():
        return []
    try:
        frames = [(float(d.get("timestep")), d.get("file")) for d in ET.parse(path).getroot().iter("DataSet")]
    except ET.ParseError as err:
        raise InputError(f"cannot read ParaView collection {path}: {err}") from None
    return [(t, f) for t, f in frames if t <= until * (1 + 1e-8)]
