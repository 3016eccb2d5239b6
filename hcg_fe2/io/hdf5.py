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


def load_specimen(path):
    """Read a file written by :func:`save_specimen`; returns a ``Specimen`` or ``PeriodicRVE``.

    Mix and shape are restored as plain dicts when their classes cannot be rebuilt.
    """
    from hcg_fe2.geometry.specimen import Specimen
    from hcg_fe2.ldpm.tessellation import CellData, FacetData

    path = Path(path)
    if not path.is_file():
        raise InputError(f"specimen file {str(path)!r} does not exist")
    with h5py.File(path, "r") as h5:
        if h5.attrs.get("format") != FORMAT_NAME:
            raise InputError(f"{str(path)!r} is not an hcg_fe2 specimen file (attribute 'format' missing)")
        facets = _read_group(h5["facets"], FacetData)
        cells = _read_group(h5["cells"], CellData)
        seed = int(h5.attrs["seed"])
        mix = _restore_mix(json.loads(h5.attrs["mix"]))
        shape = _restore_shape(json.loads(h5.attrs["shape"]))
        common = dict(nodes=h5["nodes/x"][()], diameters=h5["nodes/diameter"][()], tets=h5["tets"][()],
                      facets=facets, cells=cells, min_diameter=float(h5.attrs["min_diameter"]),
                      density=float(h5.attrs["density"]), mix=mix, seed=None if seed < 0 else seed,
                      target_particle_volume=float(h5.attrs["target_particle_volume"]))
        if bool(h5.attrs.get("periodic", False)):
            from hcg_fe2.geometry.periodic import PeriodicRVE
            names = {f.name for f in dataclasses.fields(PeriodicRVE)}
            extra = dict(box_length=float(h5.attrs["box_length"]), tet_shifts=h5["tets_shift"][()],
                         facet_shift_a=h5["facets/shift_a"][()], facet_shift_b=h5["facets/shift_b"][()])
            return PeriodicRVE(**{k: v for k, v in {**common, **extra}.items() if k in names})
        tri = h5["surface/triangles"][()] if "surface" in h5 else None
        return Specimen(**common, surface_triangles=tri, shape=shape, source=f"hdf5:{path}")


def _restore_mix(d):
    if d is None:
        return None
    try:
        from hcg_fe2.geometry.mix import MixDesign
        return MixDesign.from_dict(d)
    except Exception:  # an older/foreign description: keep the dict
        return d


def _restore_shape(d):
    if d is None:
        return None
    from hcg_fe2.geometry import shapes
    classes = {"prism": shapes.Prism, "deep_beam": shapes.DeepBeam, "cylinder": shapes.Cylinder,
               "notched_beam": shapes.NotchedBeam, "dogbone": shapes.DogBone}
    kind = d.get("kind")
    cls = classes.get(kind)
    if cls is None:
        return d
    return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls) if f.init and f.name in d})
