# SPDX-License-Identifier: MIT
"""HDF5 storage of specimens and periodic RVEs (layout documented in README.md, "HDF5 layout").

Owns the file layout. Files are written atomically (temporary file + rename), so a reader never
sees a half-written specimen. Does not own the geometry objects themselves.
"""
from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from hcg_fe2 import __version__
from hcg_fe2.errors import InputError
from hcg_fe2.geometry import shapes
from hcg_fe2.geometry.mix import MixDesign
from hcg_fe2.geometry.periodic import PeriodicRVE
from hcg_fe2.geometry.specimen import Specimen
from hcg_fe2.ldpm.tessellation import CellData, FacetData

FORMAT_NAME = "hcg_fe2-specimen"
FORMAT_VERSION = 1


def _describe(obj):
    """JSON-able description of a mix/shape dataclass (or None)."""
    if obj is None:
        return None
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    return str(obj)


def _write_group(group, obj):
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, np.ndarray):
            group.create_dataset(f.name, data=value)


def _read_group(group, cls):
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in group:
            kwargs[f.name] = group[f.name][()]
    return cls(**kwargs)


def save_specimen(specimen, path) -> Path:
    """Write a :class:`~hcg_fe2.geometry.specimen.Specimen` (or ``PeriodicRVE``) to HDF5.

    Datasets: ``/nodes/x`` (N,3), ``/nodes/diameter`` (N,), ``/tets`` (T,4), ``/facets/<field>``
    for every array of ``FacetData`` (``node_a, node_b, tet, area, length, volume, centroid,
    normal, ...``), ``/cells/<field>`` for every array of ``CellData`` (``volume, mass, ...``),
    ``/surface/triangles`` when known; periodic RVEs add ``/tets_shift`` and
    ``/facets/shift_a``, ``/facets/shift_b``. Root attributes: format, package version, seed,
    d0, density, source, mix and shape (JSON), and periodic box length.

    Returns:
        The path written.
    """
    path = Path(path)
    if path.suffix not in (".h5", ".hdf5"):
        raise InputError(f"output file {str(path)!r} must end in .h5 or .hdf5")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as h5:
            h5.attrs["format"] = FORMAT_NAME
            h5.attrs["format_version"] = FORMAT_VERSION
            h5.attrs["package_version"] = __version__
            h5.attrs["seed"] = -1 if specimen.seed is None else int(specimen.seed)
            h5.attrs["min_diameter"] = float(specimen.min_diameter)
            h5.attrs["density"] = float(specimen.density)
            h5.attrs["source"] = str(getattr(specimen, "source", "generated"))
            h5.attrs["target_particle_volume"] = float(getattr(specimen, "target_particle_volume", np.nan))
            h5.attrs["mix"] = json.dumps(_describe(getattr(specimen, "mix", None)))
            h5.attrs["shape"] = json.dumps(_describe(getattr(specimen, "shape", None)))
            box = getattr(specimen, "box_length", None)
            h5.attrs["periodic"] = box is not None
            if box is not None:
                h5.attrs["box_length"] = float(box)
            g = h5.create_group("nodes")
            g.create_dataset("x", data=specimen.nodes)
            g.create_dataset("diameter", data=specimen.diameters)
            h5.create_dataset("tets", data=specimen.tets)
            _write_group(h5.create_group("facets"), specimen.facets)
            _write_group(h5.create_group("cells"), specimen.cells)
            tri = getattr(specimen, "surface_triangles", None)
            if tri is not None:
                h5.create_group("surface").create_dataset("triangles", data=tri)
            if box is not None:
                h5.create_dataset("tets_shift", data=specimen.tet_shifts)
                h5["facets"].create_dataset("shift_a", data=specimen.facet_shift_a)
                h5["facets"].create_dataset("shift_b", data=specimen.facet_shift_b)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


_VECTOR_FIELDS = ("centroid", "normal", "tangent_m", "tangent_l", "lever_a", "lever_b", "inertia_a", "inertia_b")


class _Reader:
    """Reads datasets of one file and checks presence, shape and finiteness (InputError naming both)."""

    def __init__(self, h5, path: Path):
        self.h5, self.path = h5, path

    def fail(self, name: str, what: str) -> InputError:
        return InputError(f"specimen file {str(self.path)!r}: dataset /{name} {what}")

    def read(self, name: str, shape: tuple, integer: bool = False) -> np.ndarray:
        """Dataset ``name`` with ``shape`` (None = any extent), finite (floats) or integer."""
        if name not in self.h5 or not isinstance(self.h5[name], h5py.Dataset):
            raise self.fail(name, "is missing")
        arr = self.h5[name][()]
        if arr.ndim != len(shape) or any(e is not None and e != n for e, n in zip(shape, arr.shape)):
            want = "(" + ", ".join("*" if e is None else str(e) for e in shape) + ")"
            raise self.fail(name, f"has shape {arr.shape}, expected {want}")
        if integer:
            if not np.issubdtype(arr.dtype, np.integer):
                raise self.fail(name, f"has type {arr.dtype}, expected integers")
        elif not np.issubdtype(arr.dtype, np.number):
            raise self.fail(name, f"has type {arr.dtype}, expected numbers")
        elif not np.all(np.isfinite(arr)):
            bad = int(np.count_nonzero(~np.isfinite(arr)))
            raise self.fail(name, f"holds {bad} NaN/inf value(s)")
        return arr

    def index(self, name: str, shape: tuple, upper: int) -> np.ndarray:
        arr = self.read(name, shape, integer=True)
        if arr.size and (arr.min() < 0 or arr.max() >= upper):
            raise self.fail(name, f"holds ids outside [0, {upper - 1}]")
        return arr

    def attr(self, name: str, kind=float):
        if name not in self.h5.attrs:
            raise InputError(f"specimen file {str(self.path)!r}: root attribute {name!r} is missing")
        try:
            value = kind(self.h5.attrs[name])
        except (TypeError, ValueError):
            raise InputError(f"specimen file {str(self.path)!r}: root attribute {name!r} = "
                             f"{self.h5.attrs[name]!r} is not a {kind.__name__}") from None
        if kind is float and name != "target_particle_volume" and not np.isfinite(value):
            raise InputError(f"specimen file {str(self.path)!r}: root attribute {name!r} = {value!r} must be finite")
        return value


def load_specimen(path):
    """Read a file written by :func:`save_specimen`; returns a ``Specimen`` or ``PeriodicRVE``.

    Every required dataset is checked for presence, shape, type and finiteness, and node/tet ids
    for their range; an unreadable (e.g. truncated) file or a bad dataset raises InputError naming
    the file and the dataset. Mix and shape are restored as plain dicts when their classes cannot
    be rebuilt.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"specimen file {str(path)!r} does not exist")
    try:
        h5 = h5py.File(path, "r")
    except OSError as err:
        raise InputError(f"specimen file {str(path)!r} is not a readable HDF5 file (truncated or corrupt): "
                         f"{err}") from None
    try:
        with h5:
            return _load(h5, path)
    except (OSError, KeyError, RuntimeError) as err:   # h5py's errors of damaged files
        raise InputError(f"specimen file {str(path)!r} is damaged: {err}") from None


def _load(h5, path: Path):
    if h5.attrs.get("format") != FORMAT_NAME:
        raise InputError(f"{str(path)!r} is not an hcg_fe2 specimen file (attribute 'format' missing)")
    r = _Reader(h5, path)
    nodes = r.read("nodes/x", (None, 3))
    n = nodes.shape[0]
    diameters = r.read("nodes/diameter", (n,))
    tets = r.index("tets", (None, 4), n)
    periodic = bool(h5.attrs.get("periodic", False))
    if "facets" not in h5:
        raise r.fail("facets", "is missing")
    if "facets/area" not in h5:
        raise r.fail("facets/area", "is missing")
    n_f = int(h5["facets/area"].shape[0]) if h5["facets/area"].ndim else -1
    if not periodic and n_f != 12 * tets.shape[0]:
        raise r.fail("facets/area", f"has {n_f} rows, expected 12 per tet = {12 * tets.shape[0]}")
    facet_kwargs = {}
    for f in dataclasses.fields(FacetData):
        name = f"facets/{f.name}"
        if f.name in ("node_a", "node_b"):
            facet_kwargs[f.name] = r.index(name, (n_f,), n)
        elif f.name == "tet":
            facet_kwargs[f.name] = r.index(name, (n_f,), tets.shape[0])
        elif f.name == "vertices":
            facet_kwargs[f.name] = r.read(name, (n_f, 3, 3))
        elif f.name in _VECTOR_FIELDS:
            facet_kwargs[f.name] = r.read(name, (n_f, 3))
        elif name in h5:
            arr = h5[name][()]
            if arr.shape[:1] != (n_f,):
                raise r.fail(name, f"has {arr.shape[0] if arr.ndim else 0} rows, expected {n_f}")
            if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
                raise r.fail(name, f"holds {int(np.count_nonzero(~np.isfinite(arr)))} NaN/inf value(s)")
            facet_kwargs[f.name] = arr
        else:
            raise r.fail(name, "is missing")
    facets = FacetData(**facet_kwargs)
    cells = CellData(**{f.name: r.read(f"cells/{f.name}", (n, 3) if f.name == "rotational_inertia" else (n,))
                        for f in dataclasses.fields(CellData)})
    seed = r.attr("seed", int)
    mix = _restore_mix(json.loads(h5.attrs.get("mix", "null")))
    shape = _restore_shape(json.loads(h5.attrs.get("shape", "null")))
    common = dict(nodes=nodes, diameters=diameters, tets=tets,
                  facets=facets, cells=cells, min_diameter=r.attr("min_diameter"),
                  density=r.attr("density"), mix=mix, seed=None if seed < 0 else seed,
                  target_particle_volume=float(h5.attrs.get("target_particle_volume", np.nan)))
    if periodic:
        names = {f.name for f in dataclasses.fields(PeriodicRVE)}
        extra = dict(box_length=r.attr("box_length"), tet_shifts=r.read("tets_shift", (tets.shape[0], 4, 3)),
                     facet_shift_a=r.read("facets/shift_a", (n_f, 3)), facet_shift_b=r.read("facets/shift_b", (n_f, 3)))
        return PeriodicRVE(**{k: v for k, v in {**common, **extra}.items() if k in names})
    tri = r.index("surface/triangles", (None, 3), n) if "surface" in h5 else None
    return Specimen(**common, surface_triangles=tri, shape=shape, source=f"hdf5:{path}")


def _restore_mix(d):
    if d is None:
        return None
    try:
        return MixDesign.from_dict(d)
    except Exception:  # an older/foreign description: keep the dict
        return d


def _restore_shape(d):
    if d is None:
        return None
    classes = {"prism": shapes.Prism, "deep_beam": shapes.DeepBeam, "cylinder": shapes.Cylinder,
               "notched_beam": shapes.NotchedBeam, "dogbone": shapes.DogBone}
    kind = d.get("kind")
    cls = classes.get(kind)
    if cls is None:
        return d
    return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls) if f.init and f.name in d})
