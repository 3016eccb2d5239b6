# SPDX-License-Identifier: MIT
"""Tests of the VTU ParaView exports and of the atomic file writes."""
from __future__ import annotations

import base64
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import hcg_fe2.io.vtk as vtk
from hcg_fe2.errors import InputError
from hcg_fe2.io.atomic import atomic_open, atomic_path, atomic_write_bytes, atomic_write_text
from hcg_fe2.io.vtk import write_cells_vtu, write_facets_vtu, write_particles_vtu, write_tets_vtu

_NP = {"Float64": "<f8", "Float32": "<f4", "Int64": "<i8", "Int32": "<i4", "UInt8": "u1"}


def _decode(da: ET.Element) -> np.ndarray:
    """Values of a DataArray (ascii or base64 inline binary with UInt64 header)."""
    dtype = np.dtype(_NP[da.get("type")])
    text = (da.text or "").strip()
    if da.get("format") == "ascii":
        return np.array(text.split(), dtype=float).astype(dtype)
    nbytes = int(np.frombuffer(base64.b64decode(text[:12]), "<u8")[0])
    raw = base64.b64decode(text[12:])
    assert len(raw) == nbytes
    return np.frombuffer(raw, dtype)


def _read(path):
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "UnstructuredGrid"
    assert root.get("header_type") == "UInt64" and root.get("byte_order") == "LittleEndian"
    piece = root.find("UnstructuredGrid/Piece")
    n, c = int(piece.get("NumberOfPoints")), int(piece.get("NumberOfCells"))
    out = {"n": n, "c": c, "point": {}, "cell": {}}
    pts = piece.find("Points/DataArray")
    out["points"] = _decode(pts).reshape(-1, 3)
    for da in piece.find("Cells"):
        out[da.get("Name")] = _decode(da)
    for key, tag in (("point", "PointData"), ("cell", "CellData")):
        node = piece.find(tag)
        for da in ([] if node is None else node):
            v = _decode(da)
            k = int(da.get("NumberOfComponents", "1"))
            out[key][da.get("Name")] = v.reshape(-1, k) if k > 1 else v
    return out


def _no_temp_files(folder):
    return [p for p in os.listdir(folder) if p.endswith(".tmp")] == []


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_particles(tmp_path, encoding):
    rng = np.random.default_rng(1)
    x, d = rng.uniform(0, 100, (7, 3)), rng.uniform(6, 12, 7)
    u = rng.normal(size=(7, 3))
    path = tmp_path / "particles.vtu"
    write_particles_vtu(path, x, d, {"displacement": u}, encoding=encoding)
    g = _read(path)
    assert g["n"] == 7 and g["c"] == 7
    assert np.array_equal(g["points"], x)
    assert np.array_equal(g["point"]["diameter"], d)
    assert np.array_equal(g["point"]["displacement"], u)
    assert np.all(g["types"] == vtk.VTK_VERTEX)
    assert np.array_equal(g["connectivity"], np.arange(7)) and np.array_equal(g["offsets"], np.arange(1, 8))
    assert _no_temp_files(tmp_path)


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_facets(tmp_path, encoding):
    rng = np.random.default_rng(2)
    v = rng.uniform(0, 10, (5, 3, 3))
    damage, opening = rng.uniform(size=5), rng.normal(size=(5, 3))
    path = tmp_path / "facets.vtu"
    write_facets_vtu(path, v, {"damage": damage, "crack_opening": opening, "cracked": damage > 0.5},
                     encoding=encoding)
    g = _read(path)
    assert g["n"] == 15 and g["c"] == 5
    assert np.all(g["types"] == vtk.VTK_TRIANGLE)
    tri = g["connectivity"].reshape(-1, 3)
    assert np.array_equal(g["points"][tri], v)
    assert np.array_equal(g["cell"]["damage"], damage)
    assert np.array_equal(g["cell"]["crack_opening"], opening)
    assert np.array_equal(g["cell"]["cracked"], (damage > 0.5).astype(np.uint8))


def test_cells(tmp_path):
    rng = np.random.default_rng(3)
    v = rng.uniform(0, 10, (4, 3, 3))
    a, b = np.array([0, 0, 1, 2]), np.array([1, 2, 2, 3])
    cell_volume = np.array([10.0, 20.0, 30.0, 40.0])
    path = tmp_path / "cells.vtu"
    write_cells_vtu(path, v, a, b, cell_volume)
    g = _read(path)
    assert g["n"] == 12 and g["c"] == 8
    assert np.array_equal(g["cell"]["node"], np.concatenate([a, b]))
    assert np.array_equal(g["cell"]["cell_volume"], cell_volume[np.concatenate([a, b])])
    tri = g["connectivity"].reshape(-1, 3)
    # node 2's cell: facets 1, 2 (as node_b) and 3 (as node_a)
    sel = g["cell"]["node"] == 2
    assert sel.sum() == 3
    got = {tuple(map(tuple, t)) for t in g["points"][tri[sel]].tolist()}
    assert got == {tuple(map(tuple, v[k])) for k in (1, 2, 3)}
    with pytest.raises(InputError):
        write_cells_vtu(path, v, a, b + 10, cell_volume)


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_tets(tmp_path, encoding):
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    tets = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    path = tmp_path / "tets.vtu"
    write_tets_vtu(path, nodes, tets, point_data={"id": np.arange(5)}, cell_data={"vol": np.ones(2)},
                   encoding=encoding)
    g = _read(path)
    assert g["n"] == 5 and g["c"] == 2
    assert np.all(g["types"] == vtk.VTK_TETRA)
    assert np.array_equal(g["connectivity"], tets.ravel()) and np.array_equal(g["offsets"], [4, 8])
    assert np.array_equal(g["point"]["id"], np.arange(5))
    assert np.array_equal(g["cell"]["vol"], np.ones(2))
    with pytest.raises(InputError):
        write_tets_vtu(path, nodes, np.array([[0, 1, 2, 9]]))
    with pytest.raises(InputError):
        write_tets_vtu(path, nodes, tets, cell_data={"vol": np.ones(3)})
    with pytest.raises(InputError):
        write_tets_vtu(path, nodes, tets, encoding="zip")


def test_empty_grid(tmp_path):
    path = tmp_path / "empty.vtu"
    write_particles_vtu(path, np.zeros((0, 3)), np.zeros(0))
    g = _read(path)
    assert g["n"] == 0 and g["c"] == 0


def test_writer_failure_leaves_old_file(tmp_path, monkeypatch):
    path = tmp_path / "tets.vtu"
    path.write_text("old")
    calls = {"n": 0}
    real = vtk._data_array

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(vtk, "_data_array", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        write_tets_vtu(path, np.eye(4, 3), np.array([[0, 1, 2, 3]]))
    assert path.read_text() == "old"
    assert _no_temp_files(tmp_path)


def test_atomic_write_and_failure(tmp_path):
    target = tmp_path / "data.bin"
    atomic_write_bytes(target, b"first")
    assert target.read_bytes() == b"first"
    atomic_write_text(target, "second ü")
    assert target.read_text(encoding="utf-8") == "second ü"
    with pytest.raises(ZeroDivisionError):
        with atomic_open(target, "wb") as f:
            f.write(b"partial")
            1 / 0
    assert target.read_text(encoding="utf-8") == "second ü"
    assert sorted(os.listdir(tmp_path)) == ["data.bin"]
    # a new file that fails is never created
    with pytest.raises(KeyError):
        with atomic_open(tmp_path / "new.txt") as f:
            f.write("x")
            raise KeyError("boom")
    assert sorted(os.listdir(tmp_path)) == ["data.bin"]


def test_atomic_path_and_modes(tmp_path):
    target = tmp_path / "x.h5"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        tmp.write_bytes(b"abc")
        assert not target.exists()
    assert target.read_bytes() == b"abc"
    assert sorted(os.listdir(tmp_path)) == ["x.h5"]
    umask = os.umask(0)
    os.umask(umask)
    assert (target.stat().st_mode & 0o777) == (0o666 & ~umask)
    with pytest.raises(ValueError):
        with atomic_open(target, "a"):
            pass
    with pytest.raises(FileNotFoundError):
        atomic_write_bytes(tmp_path / "missing" / "f", b"")
