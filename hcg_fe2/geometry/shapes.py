# SPDX-License-Identifier: MIT
"""Specimen shapes: exact volume, bounding box, signed distance (for placement) and gmsh CAD.

Owns the geometric definition of every specimen type. Does not mesh (see ``gmsh_mesh``) and
does not place particles (see ``hcg_fe2.ldpm.placement``).

Each shape is a frozen dataclass with dimensions in mm. For particle placement the shape is
reduced to plain data, ``(shape_code, shape_params)``, read by the Numba function
:func:`hcg_fe2.ldpm.signed_distance.signed_distance` (negative inside, distance in mm; for composite shapes a conservative
bound: ``-signed_distance(x) <= true distance to the boundary``).

Coordinate conventions (match the benchmark meshes of ``tests/data/ldpm-benchmarks``):

* ``Prism(lx, ly, lz)``: ``[0,lx]×[0,ly]×[0,lz]``.
* ``Cylinder(diameter, height)``: axis z through x = y = 0, ``z ∈ [0, height]``.
* ``NotchedBeam(length, thickness, depth, notch_width, notch_depth)``: ``x ∈ [0,length]`` (span),
  ``y ∈ [0,thickness]``, ``z ∈ [0,depth]``; a notch of width ``notch_width`` centred at
  ``x = length/2`` rises from ``z = 0`` through the whole thickness; its straight part ends at
  ``z = notch_depth - notch_width/2`` and a semicircular tip reaches ``z = notch_depth``.
* ``DogBone(width, thickness, length, neck_width, neck_length)``: ``x ∈ [0,width]``,
  ``y ∈ [0,thickness]``, ``z ∈ [0,length]`` (load axis z); each side of the neck is two quarter
  circles of radius (width − neck_width)/2 joined by a straight part of length neck_length.
* ``DeepBeam(length, depth, width)``: plain-concrete box ``x ∈ [0,length]``, ``y ∈ [0,width]``,
  ``z ∈ [0,depth]`` with the outer geometry of the Kosa beams (``DEEP_BEAMS``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.ldpm.signed_distance import (SHAPE_BOX, SHAPE_CYLINDER, SHAPE_DOGBONE, SHAPE_NOTCHED_BEAM,
                                         signed_distance_many)

@dataclass(frozen=True)
class Prism:
    """Rectangular prism ``[0,lx]×[0,ly]×[0,lz]`` (mm)."""

    lx: float
    ly: float
    lz: float
    kind: str = field(default="prism", init=False)
    convex: bool = field(default=True, init=False)

    def __post_init__(self):
        for name in ("lx", "ly", "lz"):
            require_positive(f"prism size {name}", getattr(self, name), "mm")

    def volume(self) -> float:
        """Volume (mm³)."""
        return self.lx * self.ly * self.lz

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (lower, upper corners, mm)."""
        return np.zeros(3), np.array([self.lx, self.ly, self.lz], float)

    def min_feature(self) -> float:
        """Smallest dimension that must hold several aggregates (mm)."""
        return min(self.lx, self.ly, self.lz)

    def code(self) -> tuple[int, np.ndarray]:
        return SHAPE_BOX, np.array([0.0, 0.0, 0.0, self.lx, self.ly, self.lz])

    def add_to_occ(self, occ) -> int:
        """Create the solid in a gmsh OCC model; return its volume tag."""
        return occ.addBox(0, 0, 0, self.lx, self.ly, self.lz)

    def describe(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DeepBeam(Prism):
    """Plain-concrete deep beam (outer geometry only): length (x), width (y), depth (z), mm."""

    kind: str = field(default="deep_beam", init=False)

    @classmethod
    def from_dimensions(cls, length: float, depth: float, width: float) -> "DeepBeam":
        return cls(length, width, depth)


#: Outer geometry of the Kosa deep beams (Lale et al. 2018; docs/hcg_calibration.md, 'Mix presets
#: of the paper'): length, depth, width (mm).
DEEP_BEAMS = {
    "B2": (1100.0, 475.0, 240.0),
    "B8": (1500.0, 475.0, 240.0),
    "B10": (1900.0, 475.0, 240.0),
    "B11": (1900.0, 475.0, 240.0),
    "B12": (1900.0, 475.0, 240.0),
    "B13": (3800.0, 905.0, 480.0),
}


@dataclass(frozen=True)
class Cylinder:
    """Circular cylinder, axis z through the origin, ``z ∈ [0, height]`` (mm)."""

    diameter: float
    height: float
    kind: str = field(default="cylinder", init=False)
    convex: bool = field(default=True, init=False)

    def __post_init__(self):
        require_positive("cylinder diameter", self.diameter, "mm")
        require_positive("cylinder height", self.height, "mm")

    def volume(self) -> float:
        return math.pi * self.diameter**2 / 4.0 * self.height

    def bounds(self):
        r = self.diameter / 2
        return np.array([-r, -r, 0.0]), np.array([r, r, self.height])

    def min_feature(self) -> float:
        return min(self.diameter, self.height)

    def code(self):
        return SHAPE_CYLINDER, np.array([self.diameter / 2, self.height])

    def add_to_occ(self, occ) -> int:
        return occ.addCylinder(0, 0, 0, 0, 0, self.height, self.diameter / 2)

    def describe(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class NotchedBeam:
    """Notched beam for three-point bending (see module docstring for the layout, mm)."""

    length: float
    thickness: float
    depth: float
    notch_width: float = 5.0
    notch_depth: float = 102.5
    kind: str = field(default="notched_beam", init=False)
    convex: bool = field(default=False, init=False)

    def __post_init__(self):
        for name in ("length", "thickness", "depth", "notch_width", "notch_depth"):
            require_positive(f"notched beam {name}", getattr(self, name), "mm")
        if self.notch_width >= self.length:
            raise InputError(f"notch_width = {self.notch_width} must be < beam length = {self.length} mm")
        if not (self.notch_width / 2 < self.notch_depth < self.depth):
            raise InputError(
                f"notch_depth = {self.notch_depth} must lie in ({self.notch_width / 2}, {self.depth}) mm "
                "(between the tip radius and the beam depth)")

    def volume(self) -> float:
        w, r = self.notch_width, self.notch_width / 2
        straight = self.notch_depth - r
        notch_area = w * straight + 0.5 * math.pi * r * r
        return (self.length * self.depth - notch_area) * self.thickness

    def bounds(self):
        return np.zeros(3), np.array([self.length, self.thickness, self.depth], float)

    def min_feature(self) -> float:
        return min((self.length - self.notch_width) / 2, self.thickness, self.depth - self.notch_depth)

    def code(self):
        return SHAPE_NOTCHED_BEAM, np.array([
            self.length, self.thickness, self.depth, self.notch_width, self.notch_depth])

    def add_to_occ(self, occ) -> int:
        r = self.notch_width / 2
        straight = self.notch_depth - r
        box = occ.addBox(0, 0, 0, self.length, self.thickness, self.depth)
        slot = occ.addBox(self.length / 2 - r, 0, 0, self.notch_width, self.thickness, straight)
        tip = occ.addCylinder(self.length / 2, 0, straight, 0, self.thickness, 0, r)
        out, _ = occ.cut([(3, box)], [(3, slot), (3, tip)])
        return out[0][1]

    def describe(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DogBone:
    """Dog-bone tension specimen (see module docstring, mm).

    Each side of the neck is cut by a capsule of radius ``R = (width − neck_width)/2`` around the
    segment ``x = 0`` (resp. ``x = width``), ``|z − length/2| ≤ neck_length/2``: two quarter circles
    joined by a straight neck of length ``neck_length``. The defaults reproduce the benchmark
    dog-bone of ``data/ldpm-benchmarks`` (R = 45 mm centred at z = 70 and 80, fitted to its
    surface nodes to 3e-6 mm).
    """

    width: float = 150.0
    thickness: float = 50.0
    length: float = 150.0
    neck_width: float = 60.0
    neck_length: float = 10.0
    kind: str = field(default="dogbone", init=False)
    convex: bool = field(default=False, init=False)

    def __post_init__(self):
        for name in ("width", "thickness", "length", "neck_width"):
            require_positive(f"dogbone {name}", getattr(self, name), "mm")
        if not self.neck_length >= 0:
            raise InputError(f"dogbone neck_length = {self.neck_length} must be >= 0 mm")
        if not self.neck_width < self.width:
            raise InputError(f"dogbone neck_width = {self.neck_width} must be < width = {self.width} mm")
        if self.fillet_radius() + self.neck_length / 2 >= self.length / 2:
            raise InputError(
                f"dogbone (width − neck_width)/2 + neck_length/2 = {self.fillet_radius() + self.neck_length / 2} mm "
                f"must be < length/2 = {self.length / 2} mm (the shoulders need room)")

    def fillet_radius(self) -> float:
        """Radius R of the neck fillets, mm."""
        return (self.width - self.neck_width) / 2

    def volume(self) -> float:
        r = self.fillet_radius()
        cut = 0.5 * math.pi * r * r + r * self.neck_length
        return (self.width * self.length - 2 * cut) * self.thickness

    def bounds(self):
        return np.zeros(3), np.array([self.width, self.thickness, self.length], float)

    def min_feature(self) -> float:
        return min(self.neck_width, self.thickness)

    def code(self):
        return SHAPE_DOGBONE, np.array([self.width, self.thickness, self.length, self.fillet_radius(),
                                        self.neck_length])

    def add_to_occ(self, occ) -> int:
        r = self.fillet_radius()
        z0 = self.length / 2 - self.neck_length / 2
        box = occ.addBox(0, 0, 0, self.width, self.thickness, self.length)
        tools = []
        for x in (0.0, self.width):
            tools.append((3, occ.addCylinder(x, 0, z0, 0, self.thickness, 0, r)))
            tools.append((3, occ.addCylinder(x, 0, z0 + self.neck_length, 0, self.thickness, 0, r)))
            if self.neck_length > 0:
                tools.append((3, occ.addBox(x - r, 0, z0, 2 * r, self.thickness, self.neck_length)))
        out, _ = occ.cut([(3, box)], tools)
        return out[0][1]

    def describe(self) -> dict:
        return asdict(self)


SHAPES = ("prism", "cylinder", "notched_beam", "dogbone", "deep_beam")


def make_shape(kind: str, size=None):
    """Build a shape from a name and a list of dimensions (mm), with defaults per shape.

    * ``prism``: ``lx ly lz``
    * ``cylinder``: ``diameter height``
    * ``notched_beam``: ``length thickness depth [notch_width notch_depth]``
    * ``dogbone``: ``width thickness length [neck_width neck_length]``
    * ``deep_beam``: ``length depth width``, or a Kosa beam name via :data:`DEEP_BEAMS`
    """
    kind = kind.replace("-", "_")
    if kind == "box":
        kind = "prism"
    if kind not in SHAPES:
        raise InputError(f"shape = {kind!r} is unknown; allowed: {', '.join(SHAPES)}")
    size = [] if size is None else list(size)
    expected = {"prism": (3, 3), "cylinder": (2, 2), "notched_beam": (3, 5), "dogbone": (0, 5),
                "deep_beam": (0, 3)}[kind]
    if isinstance(size, (list, tuple)) and len(size) == 1 and isinstance(size[0], str):
        if kind != "deep_beam" or size[0] not in DEEP_BEAMS:
            raise InputError(f"size = {size[0]!r}: named sizes exist only for deep_beam: {', '.join(DEEP_BEAMS)}")
        return DeepBeam.from_dimensions(*DEEP_BEAMS[size[0]])
    if not expected[0] <= len(size) <= expected[1] or (kind == "deep_beam" and len(size) not in (0, 3)):
        raise InputError(f"size for shape {kind!r} takes {expected[0]}–{expected[1]} numbers (mm), got {len(size)}")
    try:
        size = [float(s) for s in size]
    except (TypeError, ValueError):
        raise InputError(f"size for shape {kind!r} = {size!r} must be numbers (mm)") from None
    if kind == "prism":
        return Prism(*size)
    if kind == "cylinder":
        return Cylinder(*size)
    if kind == "notched_beam":
        return NotchedBeam(*size)
    if kind == "dogbone":
        return DogBone(*size)
    return DeepBeam.from_dimensions(*(size or DEEP_BEAMS["B2"]))


def shape_signed_distance(shape, points) -> np.ndarray:
    """Signed distance (mm, negative inside) of ``points`` (n, 3) to ``shape``'s boundary.

    Calls the kernel :func:`hcg_fe2.ldpm.signed_distance.signed_distance_many` on
    ``shape.code()``.
    """
    code, params = shape.code()
    return signed_distance_many(code, params, np.ascontiguousarray(points, dtype=np.float64))
