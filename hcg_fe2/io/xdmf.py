# SPDX-License-Identifier: MIT
"""The XDMF + HDF5 field files of the runs (``fields.xdmf``): writing frame by frame, reading back.

* :class:`XdmfFieldWriter` — DOLFINx's ``XDMFFile``, opened for each frame in append mode and
  closed after it. Under MPI the HDF5 file is complete on disk only once it is closed, so a file
  kept open for the whole run is unreadable after a kill; this one holds every frame written
  before the kill. Used by the discrete and FE² runs.
* :func:`read_xdmf_frame` — one field at one stored time, with the mesh, without DOLFINx or MPI:
  the XDMF text names, per field and time, the HDF5 dataset that holds the values; the mesh grid
  names the geometry (node coordinates) and topology (cell → nodes) datasets. Used for plots made
  after a run (e.g. the FE² crack map of ``demos/demo_fe2_beam.py``).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from hcg_fe2.errors import InputError

__all__ = ["XdmfFieldWriter", "XdmfFrame", "fields_path", "read_xdmf_frame", "xdmf_times"]

_XI = "{http://www.w3.org/2001/XInclude}"


def fields_path(outdir, restart: bool, comm=None) -> Path:
    """``outdir/fields.xdmf``; for a restart next to an existing one, the first free
    ``fields_restart<k>.xdmf`` (k = 1, 2, …), so that the frames before the restart are kept.
    With ``comm`` (collective) rank 0 chooses and every rank gets its choice: a rank that looked
    after another had created the file would choose the next name."""
    outdir = Path(outdir)
    path = outdir / "fields.xdmf"
    if comm is None or comm.rank == 0:
        if restart and path.is_file():
            k = 1
            while (outdir / f"fields_restart{k}.xdmf").exists():
                k += 1
            path = outdir / f"fields_restart{k}.xdmf"
    return Path(comm.bcast(str(path), root=0)) if comm is not None else path


class XdmfFieldWriter:
    """Fields of a DOLFINx mesh in ``path`` (collective: construct and write on every rank).

    Args:
        comm: the mesh's communicator.
        path: the ``.xdmf`` file (its ``.h5`` sits next to it); created anew with the mesh.
        mesh: the DOLFINx mesh the functions live on.
    """

    def __init__(self, comm, path, mesh):
        from dolfinx.io import XDMFFile

        self.comm, self.path = comm, Path(path)
        with XDMFFile(comm, str(self.path), "w") as f:
            f.write_mesh(mesh)

    def write(self, functions, t: float) -> None:
        """Append one frame: every function of ``functions`` at time ``t``; the files are closed after."""
        from dolfinx.io import XDMFFile

        with XDMFFile(self.comm, str(self.path), "a") as f:
            for fn in functions:
                f.write_function(fn, float(t))


@dataclass(frozen=True)
class XdmfFrame:
    """One field at one time of an XDMF file.

    Attributes:
        name: field name.
        time: the frame's time value (the FE² runs write the load factor).
        center: ``"Cell"`` (DG0: one row per cell) or ``"Node"`` (P1: one row per node).
        values: (n_cells or n_nodes, n_components) array.
        points: (n_nodes, 3) node coordinates of the mesh.
        cells: (n_cells, nodes per cell) node indices.
    """

    name: str
    time: float
    center: str
    values: np.ndarray
    points: np.ndarray
    cells: np.ndarray

    def cell_centroids(self) -> np.ndarray:
        """(n_cells, 3) mean of each cell's node coordinates."""
        return self.points[self.cells].mean(axis=1)


def _dataset(path: Path, item) -> np.ndarray:
    """The array an HDF ``DataItem`` (``file.h5:/group/dataset``) names, relative to ``path``."""
    ref = (item.text or "").strip()
    if item.get("Format") != "HDF" or ":" not in ref:
        raise InputError(f"{path}: DataItem {ref!r} is not an HDF5 reference")
    fname, dset = ref.split(":", 1)
    h5 = path.parent / fname
    if not h5.is_file():
        raise InputError(f"{path}: its data file {h5} does not exist")
    try:
        f = h5py.File(h5, "r")
    except OSError as e:   # e.g. an MPI-IO file that was never closed (a killed run's)
        raise InputError(f"{h5}: unreadable HDF5 file ({e}), named by {path}") from None
    with f:
        if dset not in f:
            raise InputError(f"{h5}: no dataset {dset} (named by {path})")
        return np.asarray(f[dset])


def _parse(path) -> tuple[Path, ET.Element]:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"XDMF file {path} does not exist")
    try:
        return path, ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InputError(f"XDMF file {path} is not valid XML ({e})") from None


def _frames(root, name: str) -> list[tuple[float, ET.Element]]:
    """(time, Grid) of each frame of the temporal collection ``name``."""
    for grid in root.iter("Grid"):
        if grid.get("GridType") == "Collection" and grid.get("Name") == name:
            out = []
            for g in grid.findall("Grid"):
                t = g.find("Time")
                out.append((float(t.get("Value")) if t is not None else 0.0, g))
            return out
    return []


def xdmf_times(path, name: str) -> list[float]:
    """Times at which field ``name`` is stored in the XDMF file ``path``."""
    _, root = _parse(path)
    return [t for t, _ in _frames(root, name)]


def read_xdmf_frame(path, name: str, frame: int = -1) -> XdmfFrame:
    """Field ``name`` at its ``frame``-th stored time (default: the last) with the mesh.

    Raises :class:`hcg_fe2.errors.InputError` naming the file and what is missing.
    """
    path, root = _parse(path)
    frames = _frames(root, name)
    if not frames:
        names = sorted({g.get("Name") for g in root.iter("Grid") if g.get("GridType") == "Collection"})
        raise InputError(f"{path}: no field {name!r} (fields: {', '.join(names)})")
    if not -len(frames) <= frame < len(frames):
        raise InputError(f"{path}: frame {frame} of {name!r} out of range (it has {len(frames)})")
    time, grid = frames[frame]
    attr = grid.find("Attribute")
    mesh = next((g for g in root.iter("Grid") if g.get("GridType") == "Uniform"
                 and g.find("Topology") is not None), None)
    if attr is None or mesh is None:
        raise InputError(f"{path}: frame {frame} of {name!r} has no attribute or the file no mesh grid")
    values = _dataset(path, attr.find("DataItem"))
    points = _dataset(path, mesh.find("Geometry").find("DataItem"))
    cells = _dataset(path, mesh.find("Topology").find("DataItem")).astype(np.int64)
    values = values.reshape(values.shape[0], -1)
    return XdmfFrame(name=name, time=time, center=attr.get("Center", "Node"), values=values,
                     points=points, cells=cells)
