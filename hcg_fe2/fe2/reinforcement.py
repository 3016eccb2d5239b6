# SPDX-License-Identifier: MIT
"""Smeared reinforcement at the Gauss points of FE² (docs/fe2.md, "Reinforcement in FE²").

Owns the map from a reinforcement layout (the bars of ``hcg_fe2.geometry.reinforcement``, the
same ``[reinforcement]`` table as the discrete runs) to steel *layers* of the macro cells, and
the Gauss-point material that adds them to a concrete material:

* :func:`segment_tet_intervals` / :func:`segment_tet_lengths` — the part of a segment inside each
  of a set of tetrahedra, as a parameter interval / a length (the segment clipped by the tet's
  four half-spaces; a segment lying in a face or along an edge shared by several tets is given
  to exactly one of them by a fixed symbolic perturbation);
* :func:`smear_bars` → :class:`SmearedSteel` — per macro cell the layers crossing it: volume
  fraction ρ = A_s ℓ_in / V_cell, unit direction d and the steel constants; parallel segments of
  the same steel in a cell are merged (their responses are identical under perfect bond);
* :class:`ReinforcedMaterial` — the contract of ``hcg_fe2.fe2.material`` around a concrete
  material: σ = (1 − Σρ) σ_c + Σ ρ σ_s(d·ε·d) d⊗d, with the 1D J2 law of the bar fibres
  (:func:`hcg_fe2.ldpm.steel.uniaxial_j2`) and the consistent tangent
  (1 − Σρ) C_c + Σ ρ E_t (d⊗d)⊗(d⊗d) (Mandel, ``hcg_fe2.ldpm.mandel``). Points without steel
  pass the concrete response through untouched;
* :class:`SteelState` — checkpoints and history columns of the steel state, shared with the
  embedded steel of P2 cells (``hcg_fe2.fe2.embedded_steel``);
* :func:`owned_cell_vertices`, :func:`reinforcement_layout` and :func:`reinforced_factory` (the
  ``[reinforcement]`` table of an FE² configuration).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.material import GaussPointMaterial, MaterialWrapper
from hcg_fe2.geometry.reinforcement import bars_from_config, steel_properties
from hcg_fe2.ldpm.mandel import mandel_dyads
from hcg_fe2.ldpm.steel import uniaxial_j2

__all__ = ["PERTURBATION", "segment_tet_lengths", "segment_tet_intervals", "SmearedSteel", "smear_bars",
           "ReinforcedMaterial", "SteelState", "owned_cell_vertices", "reinforcement_layout", "reinforced_factory",
           "check_table", "STEEL_STATE", "CONCRETE_FRACTIONS"]

#: Direction of the symbolic perturbation that assigns a segment lying in a shared face or edge
#: to exactly one tet (generic: no mesh face of an axis-aligned or regular mesh contains it).
PERTURBATION = np.array([1.0, math.sqrt(2.0), math.sqrt(3.0)]) / math.sqrt(6.0)
#: Names of the per-layer state arrays of :class:`ReinforcedMaterial` ((n, K) each).
STEEL_STATE = ("steel_strain", "steel_stress", "steel_plastic_strain", "steel_hardening")
#: Concrete fractions of :class:`ReinforcedMaterial` (``[reinforcement] concrete_fraction``).
CONCRETE_FRACTIONS = ("mixture", "embedded")
_TOL = 1e-12  # barycentric tolerance (scale free)


# ----------------------------------------------------------------------------------------------
# geometry: segment ∩ tetrahedron
# ----------------------------------------------------------------------------------------------

def segment_tet_lengths(a, b, tets) -> np.ndarray:
    """Length of the segment [a, b] inside each tetrahedron (mm): (hi − lo)·|b − a| with the
    parameter interval of :func:`segment_tet_intervals`.

    Args:
        a, b: (3,) end points, mm.
        tets: (k, 4, 3) vertex coordinates of k tetrahedra, mm.

    Returns:
        (k,) lengths ℓ_in ≥ 0.
    """
    lo, hi = segment_tet_intervals(a, b, tets)
    return (hi - lo) * float(np.linalg.norm(np.asarray(b, float) - np.asarray(a, float)))


def segment_tet_intervals(a, b, tets) -> tuple[np.ndarray, np.ndarray]:
    """Parameter interval [lo, hi] ⊂ [0, 1] of the part of p(s) = a + s (b − a) inside each
    tetrahedron (lo = hi = 0 where the segment misses it).

    With the barycentric coordinates λ_i(s) = A_i + s B_i (i = 0..3) of p(s) = a + s (b − a), the
    part inside the tet is the interval of s ∈ [0, 1] where all λ_i ≥ 0 (the four half-spaces).
    A segment lying in the plane of a face (|A_i|, |B_i| ≤ 1e-12) is inside that half-space iff
    the perturbation :data:`PERTURBATION` points into the tet (∇λ_i · g > 0): of two tets sharing
    the face (or of all tets around a shared edge) exactly one takes the segment, so the lengths
    over a conforming mesh sum to the length of the segment inside the mesh.

    Args:
        a, b: (3,) end points, mm.
        tets: (k, 4, 3) vertex coordinates of k tetrahedra, mm.

    Returns:
        (lo, hi): (k,) each, lo ≤ hi.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    X = np.asarray(tets, float).reshape(-1, 4, 3)
    if X.shape[0] == 0:
        return np.zeros(0), np.zeros(0)
    T = np.transpose(X[:, 1:] - X[:, :1], (0, 2, 1))  # columns x_i − x_0
    Tinv = np.linalg.inv(T)  # rows ∇λ_1..3
    la = np.einsum("kij,kj->ki", Tinv, a - X[:, 0])
    lb = np.einsum("kij,kj->ki", Tinv, b - X[:, 0])
    A = np.column_stack([1.0 - la.sum(axis=1), la])
    B = np.column_stack([1.0 - lb.sum(axis=1), lb]) - A
    grad = np.concatenate([-Tinv.sum(axis=1, keepdims=True), Tinv], axis=1)  # (k, 4, 3)
    gdot = grad @ PERTURBATION
    par = np.abs(B) <= _TOL
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(par, 0.0, -A / np.where(par, 1.0, B))
    lo = np.max(np.where(~par & (B > 0), s, -np.inf), axis=1, initial=0.0)
    hi = np.min(np.where(~par & (B < 0), s, np.inf), axis=1, initial=1.0)
    on_plane = par & (np.abs(A) <= _TOL)
    outside = (par & (A < -_TOL)) | (on_plane & (gdot <= 0.0))
    empty = outside.any(axis=1) | (hi <= lo)
    return np.where(empty, 0.0, lo), np.where(empty, 0.0, hi)


def _tet_volumes(X) -> np.ndarray:
    d = X[:, 1:] - X[:, :1]
    return np.abs(np.einsum("ki,ki->k", d[:, 0], np.cross(d[:, 1], d[:, 2]))) / 6.0


# ----------------------------------------------------------------------------------------------
# layers per cell
# ----------------------------------------------------------------------------------------------

@dataclass
class SmearedSteel:
    """Steel layers of n Gauss points (one per macro cell), m layers in all.

    A layer is one steel direction in one cell; its response depends on the axial strain
    ε_d = d·ε·d only. Layers are sorted by point; ``slot`` is the layer's column in the (n, K)
    state arrays of :class:`ReinforcedMaterial` (K = :attr:`n_slots`).

    Attributes:
        n_points: number of points (cells).
        point: (m,) point of each layer.
        slot: (m,) position of the layer among the layers of its point.
        fraction: (m,) volume fraction ρ = Σ A_s ℓ_in / V_cell of the merged segments.
        direction: (m, 3) unit direction d (sign irrelevant: only d⊗d enters).
        youngs_modulus, hardening_modulus, yield_stress: (m,) E_s, H, f_y, MPa.
    """

    n_points: int
    point: np.ndarray
    slot: np.ndarray
    fraction: np.ndarray
    direction: np.ndarray
    youngs_modulus: np.ndarray
    hardening_modulus: np.ndarray
    yield_stress: np.ndarray

    def __post_init__(self):
        self.point = np.asarray(self.point, np.int64)
        m = self.point.shape[0]
        self.slot = np.asarray(self.slot, np.int64)
        self.fraction = np.asarray(self.fraction, float)
        self.direction = np.asarray(self.direction, float).reshape(m, 3)
        for k in ("youngs_modulus", "hardening_modulus", "yield_stress"):
            setattr(self, k, np.broadcast_to(np.asarray(getattr(self, k), float), (m,)).copy())
        if m and (self.point.min() < 0 or self.point.max() >= self.n_points):
            raise InputError(f"SmearedSteel: layer points must lie in [0, {self.n_points})")
        if np.any(self.fraction < 0.0) or not np.all(np.isfinite(self.fraction)):
            raise InputError("SmearedSteel: the volume fractions must be finite and >= 0")
        norm = np.linalg.norm(self.direction, axis=1)
        if m and np.abs(norm - 1.0).max() > 1e-9:
            raise InputError("SmearedSteel: the layer directions must be unit vectors")
        self.mandel = mandel_dyads(self.direction)  # (m, 6) d⊗d
        self.count = np.bincount(self.point, minlength=self.n_points).astype(np.int64)

    @classmethod
    def uniform(cls, n_points: int, fraction: float, direction, youngs_modulus: float = 2.0e5,
                hardening_modulus: float = 1500.0, yield_stress: float = 376.0) -> "SmearedSteel":
        """One layer of the same ρ and direction at every point (tests, homogeneous members)."""
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        n = int(n_points)
        return cls(n, np.arange(n), np.zeros(n, np.int64), np.full(n, float(fraction)), np.tile(d, (n, 1)),
                   youngs_modulus, hardening_modulus, yield_stress)

    @property
    def n_layers(self) -> int:
        return int(self.point.shape[0])

    @property
    def n_slots(self) -> int:
        """Largest number of layers of one point (0 without steel)."""
        return int(self.count.max(initial=0))

    def total_fraction(self) -> np.ndarray:
        """(n,) Σρ of every point."""
        return np.bincount(self.point, weights=self.fraction, minlength=self.n_points)

    def steel_points(self) -> np.ndarray:
        """Indices of the points with at least one layer."""
        return np.flatnonzero(self.count > 0)


def smear_bars(bars, cell_vertices, steel: dict | None = None) -> SmearedSteel:
    """Steel layers of the cells crossed by bars (docs/fe2.md, "Reinforcement in FE²").

    For every straight segment of every bar (closed polylines included) the length inside each
    cell is :func:`segment_tet_lengths`; the layer gets ρ = A_s ℓ_in / V_cell and d = the
    segment's direction. Layers of one cell with parallel directions (|d·d'| ≥ 1 − 1e-12) and the
    same steel are merged (ρ summed): under perfect bond they share ε_d and hence the state.

    Args:
        bars: list of :class:`hcg_fe2.geometry.reinforcement.Bar`.
        cell_vertices: (n, 4, 3) vertices of the n cells (the Gauss points), mm.
        steel: the ``steel`` properties (:func:`hcg_fe2.geometry.reinforcement.steel_properties`:
            ``youngs_modulus``, ``hardening_modulus``); default reinforcing steel.

    Returns:
        :class:`SmearedSteel`.
    """
    X = np.asarray(cell_vertices, float).reshape(-1, 4, 3)
    n = X.shape[0]
    props = steel_properties({}) if steel is None else dict(steel)
    E, H = float(props["youngs_modulus"]), float(props["hardening_modulus"])
    vol = _tet_volumes(X)
    if n and vol.min() <= 0.0:
        raise InputError("smear_bars: a macro cell has zero volume")
    box_lo, box_hi = X.min(axis=1), X.max(axis=1)
    pad = 1e-9 * max(1.0, float(np.abs(X).max(initial=0.0)))
    raw = []  # (cell, rho, direction, fy)
    for bar in bars:
        p = np.vstack([bar.points, bar.points[:1]]) if bar.closed else np.asarray(bar.points, float)
        for a, b in zip(p[:-1], p[1:]):
            seg = b - a
            length = float(np.linalg.norm(seg))
            if length <= 0.0:
                continue
            d = seg / length
            lo, hi = np.minimum(a, b) - pad, np.maximum(a, b) + pad
            cand = np.flatnonzero(np.all(box_hi >= lo, axis=1) & np.all(box_lo <= hi, axis=1))
            if cand.size == 0:
                continue
            ell = segment_tet_lengths(a, b, X[cand])
            hit = ell > 0.0
            for c, rho in zip(cand[hit], bar.area * ell[hit] / vol[cand[hit]]):
                raw.append((int(c), float(rho), d, float(bar.yield_stress)))
    raw.sort(key=lambda r: r[0])
    point, frac, dirs, fys = [], [], [], []
    for c, rho, d, fy in raw:
        j = len(point) - 1  # merge within the cell (the layers of c are the last ones)
        while j >= 0 and point[j] == c and not (fys[j] == fy and abs(float(dirs[j] @ d)) >= 1.0 - 1e-12):
            j -= 1
        if j >= 0 and point[j] == c:
            frac[j] += rho
            continue
        k = int(np.argmax(np.abs(d)))
        point.append(c)
        frac.append(rho)
        dirs.append(d if d[k] > 0 else -d)
        fys.append(fy)
    point = np.asarray(point, np.int64)
    slot = np.zeros(point.shape[0], np.int64)
    for i in range(1, point.shape[0]):
        slot[i] = slot[i - 1] + 1 if point[i] == point[i - 1] else 0
    return SmearedSteel(n, point, slot, np.asarray(frac, float), np.asarray(dirs, float).reshape(-1, 3), E, H,
                        np.asarray(fys, float))


# ----------------------------------------------------------------------------------------------
# the Gauss-point material
# ----------------------------------------------------------------------------------------------

class SteelState:
    """Checkpoints and history columns of the steel state of :class:`ReinforcedMaterial` and
    ``hcg_fe2.fe2.embedded_steel.EmbeddedSteelMaterial``: (n, K) arrays :data:`STEEL_STATE`
    whose first ``self.steel.count[p]`` columns belong to point p; the concrete fraction c of
    every point; the concrete's failure message."""

    def _set_concrete_fraction(self, rule: str, total, cell_ids) -> None:
        """``fraction_c`` (n,): ``1 − total`` (``"mixture"``; InputError where the steel fraction
        ``total`` of a point is ≥ 1, naming the macro cell ``cell_ids[p]``) or 1 (``"embedded"``)."""
        if rule not in CONCRETE_FRACTIONS:
            raise InputError(f"reinforcement.concrete_fraction = {rule!r}; allowed: {', '.join(CONCRETE_FRACTIONS)}")
        total = np.asarray(total, float)
        if rule == "mixture":
            bad = np.flatnonzero(total >= 1.0)
            if bad.size:
                p = int(bad[np.argmax(total[bad])])
                raise InputError(f"reinforcement: steel volume fraction {total[p]:.3g} >= 1 in macro cell "
                                 f"{int(cell_ids[p])}: the bars need macro cells much larger than the bars "
                                 "(coarser mesh.element_size)")
            self.fraction_c = 1.0 - total
        else:
            self.fraction_c = np.ones(total.shape[0])
        self.concrete_fraction_rule = rule

    def _concrete_part(self, r, points, rows) -> tuple[np.ndarray, np.ndarray]:
        """(k, 6) stress and (k, 6, 6) tangent of the concrete response ``r`` at the evaluated
        ``points`` (copies), scaled by the concrete fraction at ``rows`` (the rows with steel)."""
        stress = np.array(r.stress, dtype=float, copy=True)
        tangent = np.array(r.tangent, dtype=float, copy=True).reshape(len(points), 6, 6)
        c = self.fraction_c[points[rows]]
        stress[rows] *= c[:, None]
        tangent[rows] *= c[:, None, None]
        return stress, tangent

    @property
    def last_failure(self) -> str:
        return self.concrete.last_failure

    def _initial_state(self, n):
        K = self.steel.n_slots
        return {k: np.zeros((n, K)) for k in STEEL_STATE}

    def _point_state(self, p: int) -> dict:
        """Each point's own steel entries only, so that checkpoints do not depend on the partition."""
        n_l = int(self.steel.count[p])
        return {k: (v[p, :n_l] if k in STEEL_STATE else v[p]).copy() for k, v in self._state.items()}

    def _restore_point_state(self, p: int, data: dict) -> None:
        n_l = int(self.steel.count[p])
        for k, v in self._state.items():
            if k in STEEL_STATE:
                a = np.asarray(data[k], float)
                if a.shape != (n_l,):
                    raise InputError(f"checkpoint: Gauss point {int(self.global_index[p])} has {a.shape[0]} steel "
                                     f"entries, the reinforcement {n_l}: keep the same configuration")
                v[p] = 0.0
                v[p, :n_l] = a
            else:
                v[p] = data[k]

    def steel_history(self, comm=None) -> dict:
        """``steel.max_stress_MPa`` and ``steel.max_plastic_strain`` (max |·| over the steel, and over
        ranks with ``comm``; collective then), as the discrete runs' history columns."""
        vals = np.array([np.abs(self._state["steel_stress"]).max(initial=0.0),
                         np.abs(self._state["steel_plastic_strain"]).max(initial=0.0)])
        if comm is not None:
            from mpi4py import MPI

            out = np.empty_like(vals)
            comm.Allreduce(vals, out, op=MPI.MAX)   # element-wise (the pickled allreduce cannot max arrays)
            vals = out
        return {"steel.max_stress_MPa": float(vals[0]), "steel.max_plastic_strain": float(vals[1])}


class ReinforcedMaterial(SteelState, MaterialWrapper):
    """Concrete material plus smeared steel layers, perfect bond (docs/fe2.md, "Reinforcement in FE²").

    ``σ = c σ_c(ε) + Σ_l ρ_l σ_s(ε_l) d_l⊗d_l`` with ``ε_l = d_l·ε·d_l`` and the consistent tangent
    ``c C_c + Σ_l ρ_l E_t,l (d_l⊗d_l)⊗(d_l⊗d_l)`` (E_t = E_s elastic, E_s H/(E_s + H) plastic).
    The concrete fraction c is ``1 − Σρ`` (``concrete_fraction="mixture"``, the strict rule of
    mixtures: the steel replaces the concrete it occupies) or 1 (``"embedded"``, steel overlapping
    the concrete as in the discrete embedding, about ρ E_c stiffer along the bars).

    State: the committed steel strain, stress, plastic strain and hardening variable of every
    layer, (n, K) arrays named :data:`STEEL_STATE` (columns beyond a point's layer count are 0),
    committed on :meth:`advance`, discarded on :meth:`revert`; :meth:`state` adds the concrete's
    state under ``"concrete.<name>"``. Checkpoints hold each point's own layers only, so they do
    not depend on the partition.

    Args:
        concrete: a :class:`GaussPointMaterial` over the same points.
        steel: :class:`SmearedSteel` of those points.
        concrete_fraction: ``"mixture"`` (default) or ``"embedded"``.
    """

    def __init__(self, concrete: GaussPointMaterial, steel: SmearedSteel, concrete_fraction: str = "mixture"):
        if steel.n_points != concrete.n_points:
            raise InputError(f"smeared steel has {steel.n_points} points, the concrete material {concrete.n_points}")
        self.steel = steel
        self._set_concrete_fraction(concrete_fraction, steel.total_fraction(), concrete.global_index)
        self.name = f"reinforced_{concrete.name}"
        self._steel_pts = steel.steel_points()
        super().__init__(concrete)

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, strain, state, points):
        r = self.concrete.update(strain, points)
        k = strain.shape[0]
        st = self.steel
        trial = {name: state[name].copy() for name in STEEL_STATE}
        if st.n_layers == 0:
            return r.stress, r.tangent.reshape(k, 6, 6), r.ok, trial
        if k == self.n_points and np.array_equal(points, np.arange(self.n_points)):
            lay = np.arange(st.n_layers)
            rows = st.point
            spts = self._steel_pts
        else:
            pos = np.full(self.n_points, -1, np.int64)
            pos[points] = np.arange(k)
            lay = np.flatnonzero(pos[st.point] >= 0)
            rows = pos[st.point[lay]]
            spts = np.unique(rows)
        if lay.size == 0:
            return r.stress, r.tangent.reshape(k, 6, 6), r.ok, trial
        stress, tangent = self._concrete_part(r, points, spts)
        P = st.mandel[lay]
        slot = st.slot[lay]
        eps_d = np.einsum("li,li->l", P, strain[rows])
        sig, ep, al, et = uniaxial_j2(eps_d, state["steel_plastic_strain"][rows, slot],
                                      state["steel_hardening"][rows, slot], st.youngs_modulus[lay],
                                      st.hardening_modulus[lay], st.yield_stress[lay])
        rho = st.fraction[lay]
        np.add.at(stress, rows, (rho * sig)[:, None] * P)
        np.add.at(tangent, rows, (rho * et)[:, None, None] * np.einsum("li,lj->lij", P, P))
        for name, v in zip(STEEL_STATE, (eps_d, sig, ep, al)):
            trial[name][rows, slot] = v
        return stress, tangent, r.ok, trial

    # ------------------------------------------------------------------ properties and output
    @property
    def elastic_tangent(self):
        C = self.concrete.elastic_tangent
        if C is None:
            return None
        out = self.fraction_c[:, None, None] * np.broadcast_to(np.asarray(C, float), (self.n_points, 6, 6))
        st = self.steel
        np.add.at(out, st.point, (st.fraction * st.youngs_modulus)[:, None, None]
                  * np.einsum("li,lj->lij", st.mandel, st.mandel))
        return out

    def _extreme(self, name: str) -> np.ndarray:
        """(n,) signed value of the layer with the largest |value| (0 without steel)."""
        v = self._state[name]
        if v.shape[1] == 0:
            return np.zeros(self.n_points)
        j = np.argmax(np.abs(v), axis=1)
        return v[np.arange(self.n_points), j]

    def cell_fields(self) -> dict:
        """Concrete fields plus ``steel_stress_MPa`` and ``steel_plastic_strain`` (signed value of the
        layer with the largest magnitude) and ``steel_fraction`` (Σρ)."""
        out = dict(self.concrete.cell_fields())
        out["steel_stress_MPa"] = self._extreme("steel_stress")
        out["steel_plastic_strain"] = self._extreme("steel_plastic_strain")
        out["steel_fraction"] = self.steel.total_fraction()
        return out

    def statistics(self) -> dict:
        s = super().statistics()
        s.update({"steel_points": int(self._steel_pts.size), "steel_layers": self.steel.n_layers})
        return s


# ----------------------------------------------------------------------------------------------
# FE² configuration
# ----------------------------------------------------------------------------------------------

def owned_cell_vertices(macro_mesh, points_per_cell: int = 1) -> np.ndarray:
    """(n_owned × points_per_cell, 4, 3) vertex coordinates of the cell of each Gauss point of the
    owned cells of a macro mesh, in point order (points_per_cell · cell + q)."""
    msh = macro_mesh.mesh
    n_own = msh.topology.index_map(msh.topology.dim).size_local
    gd = msh.geometry.dofmap.array.reshape(-1, 4)[:n_own]
    return np.repeat(np.asarray(msh.geometry.x[gd], float), int(points_per_cell), axis=0)


def _split(table: dict) -> tuple[dict, str]:
    """The layout table of the discrete runs and the FE²-only key ``concrete_fraction``."""
    layout = {k: v for k, v in table.items() if k != "concrete_fraction"}
    return layout, table.get("concrete_fraction", "mixture")


def check_table(table: dict, bounds) -> None:
    """Validate an FE² ``[reinforcement]`` table (no mesh needed): bars, steel, concrete fraction.

    The table is that of the discrete runs (``hcg_fe2.geometry.reinforcement``) plus the optional
    ``concrete_fraction`` (``"mixture"``, default, or ``"embedded"``).
    """
    layout, rule = _split(table)
    if not bars_from_config(layout, bounds):
        raise InputError("[reinforcement] lists no bar (use bar, layer, stirrups or preset)")
    steel_properties(layout)
    if rule not in CONCRETE_FRACTIONS:
        raise InputError(f"reinforcement.concrete_fraction = {rule!r}; allowed: {', '.join(CONCRETE_FRACTIONS)}")


def reinforcement_layout(table: dict, macro_mesh, bounds=None) -> tuple[list, dict, str]:
    """(bars, steel properties, concrete fraction rule) of a checked FE² ``[reinforcement]``
    table; ``bounds`` (specimen box for layers and stirrups) default to the mesh's (collective)."""
    if bounds is None:
        x = macro_mesh.mesh.geometry.x
        comm = macro_mesh.mesh.comm
        from mpi4py import MPI

        lo = comm.allreduce(x.min(axis=0) if x.size else np.full(3, np.inf), op=MPI.MIN)
        hi = comm.allreduce(x.max(axis=0) if x.size else np.full(3, -np.inf), op=MPI.MAX)
        bounds = (lo, hi)
    check_table(table, bounds)
    layout, rule = _split(table)
    return bars_from_config(layout, bounds), steel_properties(layout), rule


def reinforced_factory(table: dict, concrete_factory, macro_mesh, bounds=None):
    """``(n_points, global_index) -> ReinforcedMaterial`` for an FE² ``[reinforcement]`` table.

    Args:
        table: the ``[reinforcement]`` table (format of the discrete runs, docs/reinforcement.md,
            plus ``concrete_fraction``, see :func:`check_table`).
        concrete_factory: ``(n, global_index) -> GaussPointMaterial`` of the concrete.
        macro_mesh: :class:`hcg_fe2.fe2.mesh.MacroMesh` (its owned cells are the points).
        bounds: specimen bounding box ``(lo, hi)`` for layers/stirrups (default: the mesh's).
    """
    bars, steel, rule = reinforcement_layout(table, macro_mesh, bounds)
    verts = owned_cell_vertices(macro_mesh)

    def factory(n, gi):
        layers = smear_bars(bars, verts, steel)
        if layers.n_points != n:
            raise RuntimeError("the macro mesh and the material disagree on the number of points")
        return ReinforcedMaterial(concrete_factory(n, gi), layers, rule)

    return factory
