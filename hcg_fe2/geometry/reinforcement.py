# SPDX-License-Identifier: MIT
"""Reinforcement layouts: straight bars, bar layers and closed stirrups as polylines, their
discretization into 2-node beam elements, and the layouts of the Kosa deep beams.

Owns the geometry of steel (where bars are, their cross-section and yield stress) and the
``[reinforcement]`` configuration table. Does not own the steel element (``hcg_fe2.ldpm.steel``)
or its coupling to the concrete (``hcg_fe2.discrete.reinforcement``). The choices made where
the beam tests leave details open (cover, bar diameters and positions, stirrup legs, plate
sizes) are listed in docs/reinforcement.md, "Deep beams".

Coordinates follow the prism/deep-beam shapes: x along the span, y across the width, z up
(the beam occupies [0, L] × [0, W] × [0, D]), mm.

Configuration (all lengths mm, stresses MPa)::

    [reinforcement]
    preset = "B10"                 # optional: a Kosa deep-beam layout (bars, stirrups, plates)
    element_length = 20.0          # target beam-element length (default: 1.5·d0 of the mix)
    aggregates_clear_of_bars = true   # generated specimens: no aggregate overlaps a bar
    steel = {youngs_modulus = 2e5, hardening_modulus = 1500, density = 7.85e-9}
    [[reinforcement.bar]]          # a straight bar (or polyline with `points`)
    name = "tie"; start = [0, 50, 50]; end = [300, 50, 50]; diameter = 12 (or area = 113); yield_stress = 500
    [[reinforcement.layer]]        # `count` bars along x at height z, evenly across y
    name = "bottom"; count = 3; area = 380; yield_stress = 376; z = 50; y_cover = 45; x_cover = 20
    [[reinforcement.stirrups]]     # closed rectangular stirrups in y–z planes
    name = "shear"; spacing = 75; area = 79; yield_stress = 376; x_range = [300, 900]; cover = 28
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.config import ANY, check_schema
from hcg_fe2.errors import InputError, require_positive, require_range

STEEL_KEYS = ("youngs_modulus", "poisson_ratio", "hardening_modulus", "density")


@dataclass(frozen=True)
class Bar:
    """One steel bar: a polyline (open, or closed for a stirrup) of circular cross-section.

    Attributes:
        name: group name (bars of one ``[[reinforcement.*]]`` table share it).
        points: (k, 3) polyline vertices, mm.
        diameter: bar diameter, mm (area π d²/4).
        yield_stress: f_y, MPa.
        closed: the last vertex connects back to the first (stirrup).
    """

    name: str
    points: np.ndarray
    diameter: float
    yield_stress: float
    closed: bool = False

    @property
    def area(self) -> float:
        return math.pi * self.diameter ** 2 / 4.0

    @property
    def length(self) -> float:
        p = np.vstack([self.points, self.points[:1]]) if self.closed else self.points
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


@dataclass
class BarMesh:
    """Bars discretized into 2-node beam elements (nodes are not shared between bars).

    Attributes:
        nodes: (nb, 3) bar-node coordinates, mm.
        elements: (ne, 2) node ids of each element.
        element_bar: (ne,) index of the element's bar in :attr:`bars`.
        bars: the bars.
        group_names: distinct bar-group names, in order of appearance.
    """

    nodes: np.ndarray
    elements: np.ndarray
    element_bar: np.ndarray
    bars: list
    group_names: list = field(default_factory=list)

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.elements.shape[0])

    def element_group(self) -> np.ndarray:
        """(ne,) index into :attr:`group_names` of each element."""
        index = {g: i for i, g in enumerate(self.group_names)}
        return np.array([index[self.bars[b].name] for b in self.element_bar], dtype=np.int64)

    def reference_vectors(self) -> np.ndarray:
        """(ne, 3) a vector not parallel to each element, for its local frame (z, or y if vertical)."""
        d = self.nodes[self.elements[:, 1]] - self.nodes[self.elements[:, 0]]
        d /= np.linalg.norm(d, axis=1)[:, None]
        ref = np.tile([0.0, 0.0, 1.0], (d.shape[0], 1))
        ref[np.abs(d[:, 2]) > 0.9] = [0.0, 1.0, 0.0]
        return ref

    def sample_points(self, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Points along every bar no farther apart than ``spacing`` (mm) and the bar radius at each."""
        pts, rad = [], []
        for bar in self.bars:
            p = np.vstack([bar.points, bar.points[:1]]) if bar.closed else bar.points
            for a, b in zip(p[:-1], p[1:]):
                k = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
                s = np.linspace(0.0, 1.0, k + 1)[:, None]
                pts.append(a + s * (b - a))
                rad.append(np.full(k + 1, 0.5 * bar.diameter))
        if not pts:
            return np.zeros((0, 3)), np.zeros(0)
        return np.vstack(pts), np.concatenate(rad)


def discretize(bars, element_length: float) -> BarMesh:
    """Split each bar's segments into elements of length ≤ ``element_length`` (mm)."""
    h = require_positive("reinforcement.element_length", element_length, "mm")
    nodes, elements, owner, groups = [], [], [], []
    n = 0
    for ib, bar in enumerate(bars):
        if bar.name not in groups:
            groups.append(bar.name)
        p = np.vstack([bar.points, bar.points[:1]]) if bar.closed else bar.points
        start = n
        for a, b in zip(p[:-1], p[1:]):
            k = max(1, int(math.ceil(np.linalg.norm(b - a) / h - 1e-9)))
            s = np.linspace(0.0, 1.0, k + 1)[:-1, None]
            nodes.append(a + s * (b - a))
            n += k
        if not bar.closed:
            nodes.append(p[-1:])
            n += 1
        ids = np.arange(start, n)
        pairs = np.column_stack([ids[:-1], ids[1:]])
        if bar.closed:
            pairs = np.vstack([pairs, [[ids[-1], ids[0]]]])
        elements.append(pairs)
        owner.append(np.full(pairs.shape[0], ib))
    if not bars:
        return BarMesh(np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64), [], [])
    return BarMesh(np.vstack(nodes), np.vstack(elements).astype(np.int64), np.concatenate(owner).astype(np.int64),
                   list(bars), groups)


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------

_BAR = {"name": None, "start": None, "end": None, "points": None, "diameter": None, "area": None,
        "yield_stress": None}
_LAYER = {"name": None, "count": None, "diameter": None, "area": None, "yield_stress": None, "z": None,
          "y_cover": None, "x_cover": None, "y": None}
_STIRRUPS = {"name": None, "spacing": None, "diameter": None, "area": None, "yield_stress": None,
             "x_range": None, "cover": None, "first": None}
SCHEMA = {k: ANY for k in ("preset", "element_length", "steel", "rotational_inertia_scaling", "bar",
                            "layer", "stirrups", "aggregates_clear_of_bars")}


def _schema(keys: dict) -> dict:
    return {k: ANY for k in keys}


def _diameter(t: dict, where: str) -> float:
    if ("diameter" in t) == ("area" in t):
        raise InputError(f"{where} needs exactly one of diameter (mm) or area (mm²)")
    if "diameter" in t:
        return require_positive(f"{where}.diameter", t["diameter"], "mm")
    return math.sqrt(4.0 * require_positive(f"{where}.area", t["area"], "mm²") / math.pi)


def _point(v, where: str) -> np.ndarray:
    try:
        p = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where} = {v!r} must be [x, y, z] in mm") from None
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"{where} = {v!r} must be [x, y, z] in mm (3 finite numbers)")
    return p


def _fy(t: dict, where: str) -> float:
    if "yield_stress" not in t:
        raise InputError(f"{where}.yield_stress (MPa) is required")
    return require_positive(f"{where}.yield_stress", t["yield_stress"], "MPa")


def bars_from_config(table: dict, bounds=None) -> list:
    """The bars of a ``[reinforcement]`` table (preset layout first, then explicit tables).

    Args:
        table: the ``[reinforcement]`` table.
        bounds: ``(lo, hi)`` corners of the specimen's bounding box, mm (they give the default x
            extent of layers and the y–z extent of stirrups); required for ``layer`` and
            ``stirrups`` tables.
    """
    check_schema(table, SCHEMA, "reinforcement")
    bars = []
    if "preset" in table:
        bars += deep_beam_layout(table["preset"]).bars
    lo, hi = (None, None) if bounds is None else (np.asarray(b, dtype=float) for b in bounds)
    for i, t in enumerate(table.get("bar", [])):
        where = f"reinforcement.bar[{i}]"
        check_schema(t, _schema(_BAR), where)
        if "points" in t:
            pts = np.array([_point(p, f"{where}.points") for p in t["points"]])
        else:
            if "start" not in t or "end" not in t:
                raise InputError(f"{where} needs start and end ([x, y, z], mm) or points")
            pts = np.array([_point(t["start"], f"{where}.start"), _point(t["end"], f"{where}.end")])
        if pts.shape[0] < 2 or np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) <= 0.0):
            raise InputError(f"{where}: the bar needs at least two distinct points")
        bars.append(Bar(str(t.get("name", f"bar{i}")), pts, _diameter(t, where), _fy(t, where)))
    for i, t in enumerate(table.get("layer", [])):
        where = f"reinforcement.layer[{i}]"
        check_schema(t, _schema(_LAYER), where)
        if bounds is None:
            raise InputError(f"{where} needs the specimen's bounds (use explicit bars otherwise)")
        count = t.get("count")
        if not isinstance(count, int) or count < 1:
            raise InputError(f"{where}.count = {count!r} must be an integer >= 1")
        d = _diameter(t, where)
        z = require_range(f"{where}.z", t.get("z", math.nan), lo[2] + d / 2, hi[2] - d / 2, unit="mm")
        xc = require_range(f"{where}.x_cover", t.get("x_cover", 20.0), 0.0, 0.5 * (hi[0] - lo[0]), unit="mm")
        if "y" in t:
            ys = [require_range(f"{where}.y", y, lo[1] + d / 2, hi[1] - d / 2, unit="mm") for y in t["y"]]
            if len(ys) != count:
                raise InputError(f"{where}.y lists {len(ys)} positions but count = {count}")
        else:
            yc = require_range(f"{where}.y_cover", t.get("y_cover", 40.0), d / 2, 0.5 * (hi[1] - lo[1]), unit="mm")
            ys = [0.5 * (lo[1] + hi[1])] if count == 1 else list(np.linspace(lo[1] + yc, hi[1] - yc, count))
        fy = _fy(t, where)
        for k, y in enumerate(ys):
            bars.append(Bar(str(t.get("name", f"layer{i}")), np.array([[lo[0] + xc, y, z], [hi[0] - xc, y, z]]), d, fy))
    for i, t in enumerate(table.get("stirrups", [])):
        where = f"reinforcement.stirrups[{i}]"
        check_schema(t, _schema(_STIRRUPS), where)
        if bounds is None:
            raise InputError(f"{where} needs the specimen's bounds")
        d = _diameter(t, where)
        s = require_positive(f"{where}.spacing", t.get("spacing", math.nan), "mm")
        c = require_range(f"{where}.cover", t.get("cover", 28.0), d / 2, 0.5 * min(hi[1] - lo[1], hi[2] - lo[2]) - d,
                          unit="mm")
        xr = t.get("x_range", [lo[0], hi[0]])
        if not (isinstance(xr, (list, tuple)) and len(xr) == 2):
            raise InputError(f"{where}.x_range = {xr!r} must be [x_start, x_end] in mm")
        x0 = require_range(f"{where}.x_range[0]", xr[0], lo[0] + d / 2, hi[0] - d / 2, unit="mm")
        x1 = require_range(f"{where}.x_range[1]", xr[1], x0, hi[0] - d / 2, unit="mm")
        first = float(t.get("first", x0))
        fy = _fy(t, where)
        xs = np.arange(first, x1 + 1e-9, s)
        if xs.size == 0:
            raise InputError(f"{where}: no stirrup between x = {x0} and {x1} mm with spacing {s} mm")
        y0, y1, z0, z1 = lo[1] + c, hi[1] - c, lo[2] + c, hi[2] - c
        for x in xs:
            pts = np.array([[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]])
            bars.append(Bar(str(t.get("name", f"stirrups{i}")), pts, d, fy, closed=True))
    return bars


def steel_properties(table: dict) -> dict:
    """The ``steel`` sub-table (E, ν, H, ρ), validated, with the defaults of reinforcing steel."""
    t = dict(table.get("steel", {}))
    unknown = set(t) - set(STEEL_KEYS)
    if unknown:
        raise InputError(f"reinforcement.steel: unknown key(s) {', '.join(sorted(unknown))}; allowed: "
                         f"{', '.join(STEEL_KEYS)}")
    out = {"youngs_modulus": 2.0e5, "poisson_ratio": 0.3, "hardening_modulus": 1500.0, "density": 7.85e-9}
    if "preset" in table:
        out.update(deep_beam_layout(table["preset"]).steel)
    out.update({k: float(v) for k, v in t.items()})
    require_positive("reinforcement.steel.youngs_modulus", out["youngs_modulus"], "MPa")
    require_range("reinforcement.steel.poisson_ratio", out["poisson_ratio"], 0.0, 0.5, high_open=True)
    require_range("reinforcement.steel.hardening_modulus", out["hardening_modulus"], 0.0, out["youngs_modulus"],
                  unit="MPa")
    require_positive("reinforcement.steel.density", out["density"], "t/mm³")
    return out


# ----------------------------------------------------------------------------------------------
# Kosa deep beams (four-point bending)
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlateLayout:
    """A loading or support plate of a beam test: footprint centre on the face, size (x, y), mm."""

    name: str
    centre: tuple
    size: tuple
    normal: str
    loaded: bool


@dataclass
class DeepBeamLayout:
    """Reinforcement and plates of one Kosa deep beam (see docs/reinforcement.md, "Deep beams").

    Attributes:
        name: beam name (B2 … B13).
        length, depth, width: outer dimensions, mm (x, z, y).
        shear_span: a, support centre to the nearest loading point, mm.
        load_distance: distance between the two loading points, mm.
        bars: longitudinal bars and stirrups.
        plates: two support and two loading plates.
        steel: steel properties common to all bars.
        mix, coarse_graining_factor: the mix preset of the test and the paper's CG factor n.
    """

    name: str
    length: float
    depth: float
    width: float
    shear_span: float
    load_distance: float
    bars: list
    plates: list
    steel: dict
    mix: str
    coarse_graining_factor: float

    @property
    def span(self) -> float:
        return 2.0 * self.shear_span + self.load_distance

    def support_x(self) -> tuple[float, float]:
        c = 0.5 * self.length
        return c - 0.5 * self.span, c + 0.5 * self.span

    def load_x(self) -> tuple[float, float]:
        c = 0.5 * self.length
        return c - 0.5 * self.load_distance, c + 0.5 * self.load_distance


#: name: (L, D, W, d, a/d, loading-point distance, mix, n, tension (count, area, fy),
#:        compression (count, area, fy), shear-span stirrups (spacing, area, fy) or None)
KOSA_BEAMS = {
    "B2": (1100.0, 475.0, 240.0, 400.0, 0.5, 100.0, "C35", 2.5, (5, 380.0, 376.0), (2, 79.0, 376.0), None),
    "B8": (1500.0, 475.0, 240.0, 400.0, 1.0, 100.0, "C35", 2.5, (5, 380.0, 376.0), (2, 79.0, 376.0),
           (75.0, 79.0, 376.0)),
    "B10": (1900.0, 475.0, 240.0, 400.0, 1.5, 100.0, "C30", 2.5, (5, 380.0, 376.0), (2, 79.0, 376.0), None),
    "B11": (1900.0, 475.0, 240.0, 400.0, 1.5, 100.0, "C30", 2.5, (5, 380.0, 376.0), (2, 79.0, 376.0),
            (65.0, 29.0, 376.0)),
    "B12": (1900.0, 475.0, 240.0, 400.0, 1.5, 100.0, "C30", 2.5, (5, 380.0, 376.0), (2, 79.0, 376.0),
            (75.0, 79.0, 376.0)),
    "B13": (3800.0, 905.0, 480.0, 800.0, 1.5, 200.0, "C30", 5.0, (10, 804.0, 398.0), (2, 133.0, 398.0), None),
}


def deep_beam_layout(name: str) -> DeepBeamLayout:
    """Bars, stirrups and plates of a Kosa deep beam (choices in docs/reinforcement.md)."""
    if name not in KOSA_BEAMS:
        raise InputError(f"reinforcement.preset = {name!r} is unknown; allowed: {', '.join(KOSA_BEAMS)}")
    L, D, W, d, a_d, dist, mix, n, (nt, at, fyt), (nc, ac, fyc), shear = KOSA_BEAMS[name]
    a = a_d * d
    big = D > 600.0
    scale = 2.0 if big else 1.0
    x_cover = 20.0 * scale
    dt = math.sqrt(4.0 * at / math.pi)
    dc = math.sqrt(4.0 * ac / math.pi)
    # tension steel: two layers (the lower one holds the larger half) whose centroid lies at
    # D − d above the bottom face; compression steel 40 mm (×2 for B13) below the top
    centroid = D - d
    n_low = (nt + 1) // 2
    n_up = nt - n_low
    z_low = 1.5 * dt + 17.0
    z_up = (nt * centroid - n_low * z_low) / n_up
    y_cover = 45.0 * scale
    bars = []

    def layer(count, z, diam, fy, group):
        for y in np.linspace(y_cover, W - y_cover, count):
            bars.append(Bar(group, np.array([[x_cover, y, z], [L - x_cover, y, z]]), diam, fy))

    layer(n_low, z_low, dt, fyt, "tension")
    layer(n_up, z_up, dt, fyt, "tension")
    layer(nc, D - 40.0 * scale, dc, fyc, "compression")
    # stirrups (area 79 mm², fy of the tension steel) @75 over the supports — from the beam end to
    # 50 mm (×2) past the support centre — and between the loading points; in the shear spans
    # only where the test has them
    cover = 28.0 * scale
    ds_main = math.sqrt(4.0 * 79.0 / math.pi)
    c = 0.5 * L
    x_support = c - 0.5 * (2 * a + dist)
    xs_support = np.arange(x_cover + 10.0, x_support + 50.0 * scale + 1e-9, 75.0)
    m = int(dist // 75.0) + 1
    xs_centre = c + 75.0 * (np.arange(m) - 0.5 * (m - 1))
    regions = [("stirrups_support", xs_support, ds_main, fyt), ("stirrups_support", L - xs_support, ds_main, fyt),
               ("stirrups_centre", xs_centre, ds_main, fyt)]
    if shear is not None:
        s, area, fy = shear
        ds = math.sqrt(4.0 * area / math.pi)
        left = np.arange(x_support + 50.0 * scale + s, c - 0.5 * dist - 0.5 * s + 1e-9, s)
        regions += [("stirrups_shear", left, ds, fy), ("stirrups_shear", L - left, ds, fy)]
    for group, xs, ds, fy in regions:
        for x in np.sort(xs):
            y0, y1, z0, z1 = cover, W - cover, cover, D - cover
            bars.append(Bar(group, np.array([[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]]), ds, fy,
                            closed=True))
    xs0, xs1 = c - 0.5 * (2 * a + dist), c + 0.5 * (2 * a + dist)
    xl0, xl1 = c - 0.5 * dist, c + 0.5 * dist
    ws, wl = 100.0 * scale, 75.0 * scale
    plates = [PlateLayout("support_left", (xs0, 0.5 * W, 0.0), (ws, W), "+z", False),
              PlateLayout("support_right", (xs1, 0.5 * W, 0.0), (ws, W), "+z", False),
              PlateLayout("load_left", (xl0, 0.5 * W, D), (wl, W), "-z", True),
              PlateLayout("load_right", (xl1, 0.5 * W, D), (wl, W), "-z", True)]
    steel = {"youngs_modulus": 2.0e5, "poisson_ratio": 0.3, "hardening_modulus": 1500.0, "density": 7.85e-9}
    return DeepBeamLayout(name, L, D, W, a, dist, bars, plates, steel, mix, n)
