# SPDX-License-Identifier: MIT
"""Embedded reinforcement: the bars integrated along their lines inside the macro cells
(docs/fe2.md, "Embedded steel in P2 cells").

Smearing a bar's steel over the Gauss points of the cells it crosses (``hcg_fe2.fe2.reinforcement``)
is exact in P1 cells, whose strain is constant. In P2 cells the strain varies inside a cell, and
steel spread over the four points lets the displacement go around the bar. Here each bar is
integrated along its line instead (embedded reinforcement, Elwi & Hrudey 1989), with the same
1D J2 law and perfect bond:

* :func:`embed_bars` → :class:`LineSteel`: every straight piece of a bar inside a cell (the
  segment clipped by the cell, :func:`~hcg_fe2.fe2.reinforcement.segment_tet_intervals`) gets two
  Gauss–Legendre points x_p with weights W_p = A_s ℓ/2 (mm³), exact for the elastic integrand,
  which is quadratic along the line in a P2 cell;
* :class:`EmbeddedSteelMaterial` — the Gauss-point material contract around a concrete material.

The line points are not quadrature points of the macro forms. In an affine cell with P2
displacements, though, the strain is linear in x, so at any point of the cell
``ε(x) = Σ_q ψ_q(x) ε_q`` with ψ_q the linear functions that are 1 at Gauss point q and 0 at
the cell's other Gauss points (``ψ_q = 1`` with one point per cell). A line point's axial strain
is thus ``ε_p = d_p·(Σ_q ψ_q(x_p) ε_q)·d_p``. The steel's virtual work
``Σ_p W_p σ_p d_p⊗d_p : ε(v)(x_p)`` is exactly that of the extra Gauss-point stresses

    S_q = Σ_p W_p ψ_q(x_p) σ_p d_p⊗d_p / V_q       (V_q: the volume weight of point q),

and its consistent tangent couples the points of a cell:

    M_qr = Σ_p W_p E_t,p ψ_q(x_p) ψ_r(x_p) (d_p⊗d_p)⊗(d_p⊗d_p).

The diagonal blocks M_qq / V_q are added to the points' tangents; the others (q ≠ r) are given
by :meth:`EmbeddedSteelMaterial.cell_coupling` and assembled by the macro problem
(:class:`hcg_fe2.fe2.problem.MacroProblem`). With one point per cell (P1) this is the smeared
steel of ``hcg_fe2.fe2.reinforcement`` (``concrete_fraction = "embedded"`` or ``"mixture"``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.material import GaussPointMaterial, MaterialWrapper
from hcg_fe2.fe2.problem import POINTS_PER_CELL, point_barycentric, quadrature_rule
from hcg_fe2.fe2.reinforcement import (STEEL_STATE, SteelState, owned_cell_vertices, reinforcement_layout,
                                       segment_tet_intervals)
from hcg_fe2.geometry.reinforcement import steel_properties
from hcg_fe2.ldpm.mandel import mandel_dyads
from hcg_fe2.ldpm.steel import uniaxial_j2

__all__ = ["LineSteel", "embed_bars", "EmbeddedSteelMaterial", "embedded_factory", "LINE_GAUSS"]

#: Gauss–Legendre abscissae on [0, 1] of the two points of every in-cell piece of a bar.
LINE_GAUSS = (0.5 - 0.5 / math.sqrt(3.0), 0.5 + 0.5 / math.sqrt(3.0))


@dataclass
class LineSteel:
    """The line points of the bars in n cells with ``points_per_cell`` Gauss points each.

    Line point j of a cell (in the order of the bars, their segments and the two Gauss points)
    keeps its state at the cell's Gauss point ``j mod points_per_cell`` (``host``), column
    ``j div points_per_cell`` (``slot``) of the (n_points, K) state arrays, so that a checkpoint
    holds every point's own line points and does not depend on the partition.

    Attributes:
        n_cells, points_per_cell: the cells and their Gauss points (point q of cell c is
            ``points_per_cell · c + q``).
        cell: (m,) cell of each line point.
        psi: (m, points_per_cell) ψ_q(x_p): weights of the cell's Gauss-point strains at x_p.
        weight: (m,) W_p = A_s × line weight, mm³.
        direction: (m, 3) unit bar direction d_p.
        youngs_modulus, hardening_modulus, yield_stress: (m,) E_s, H, f_y, MPa.
        point_volume: (n_points,) volume weight V_q of every Gauss point, mm³.
        cell_fraction: (n_cells,) steel volume fraction Σ A_s ℓ / V_cell.
        position: (m, 3) coordinates of the line points, mm (output).
    """

    n_cells: int
    points_per_cell: int
    cell: np.ndarray
    psi: np.ndarray
    weight: np.ndarray
    direction: np.ndarray
    youngs_modulus: np.ndarray
    hardening_modulus: np.ndarray
    yield_stress: np.ndarray
    point_volume: np.ndarray
    cell_fraction: np.ndarray
    position: np.ndarray

    def __post_init__(self):
        m = int(np.asarray(self.cell).shape[0])
        ppc = int(self.points_per_cell)
        self.cell = np.asarray(self.cell, np.int64)
        self.psi = np.asarray(self.psi, float).reshape(m, ppc)
        self.weight = np.asarray(self.weight, float)
        self.direction = np.asarray(self.direction, float).reshape(m, 3)
        for k in ("youngs_modulus", "hardening_modulus", "yield_stress"):
            setattr(self, k, np.broadcast_to(np.asarray(getattr(self, k), float), (m,)).copy())
        self.mandel = mandel_dyads(self.direction)   # (m, 6) d⊗d
        j = np.zeros(m, np.int64)                     # rank of the line point within its cell
        for i in range(1, m):
            if self.cell[i] < self.cell[i - 1]:
                raise ValueError("LineSteel: line points must be sorted by cell")
            j[i] = j[i - 1] + 1 if self.cell[i] == self.cell[i - 1] else 0
        self.host = ppc * self.cell + j % ppc
        self.slot = j // ppc
        self.count = np.bincount(self.host, minlength=self.n_points).astype(np.int64)

    @property
    def n_points(self) -> int:
        return int(self.n_cells) * int(self.points_per_cell)

    @property
    def n_line_points(self) -> int:
        return int(self.cell.shape[0])

    @property
    def n_slots(self) -> int:
        return int(self.count.max(initial=0))


def _barycentric(X, x) -> np.ndarray:
    """(k, 4) barycentric coordinates of points x (k, 3) in tetrahedra X (k, 4, 3)."""
    T = np.transpose(X[:, 1:] - X[:, :1], (0, 2, 1))
    lam = np.linalg.solve(T, (x - X[:, 0])[..., None])[..., 0]
    return np.column_stack([1.0 - lam.sum(axis=1), lam])


def embed_bars(bars, cell_vertices, degree: int, steel: dict | None = None) -> LineSteel:
    """Line points of the bars in the cells (docs/fe2.md, "Embedded steel in P2 cells").

    Args:
        bars: list of :class:`hcg_fe2.geometry.reinforcement.Bar`.
        cell_vertices: (n, 4, 3) vertices of the n cells, mm.
        degree: displacement degree of the cells, 1 or 2 (their Gauss points:
            :func:`hcg_fe2.fe2.problem.quadrature_rule`).
        steel: the ``steel`` properties (``youngs_modulus``, ``hardening_modulus``); default
            reinforcing steel.

    Returns:
        :class:`LineSteel`.
    """
    if degree not in POINTS_PER_CELL:
        raise ValueError(f"embed_bars: degree must be one of {sorted(POINTS_PER_CELL)}, got {degree!r}")
    X = np.asarray(cell_vertices, float).reshape(-1, 4, 3)
    n = X.shape[0]
    ppc = POINTS_PER_CELL[degree]
    props = steel_properties({}) if steel is None else dict(steel)
    d = X[:, 1:] - X[:, :1]
    vol = np.abs(np.einsum("ki,ki->k", d[:, 0], np.cross(d[:, 1], d[:, 2]))) / 6.0
    if n and vol.min() <= 0.0:
        raise InputError("embed_bars: a macro cell has zero volume")
    _, w_ref = quadrature_rule(degree)
    point_volume = (6.0 * vol[:, None] * np.asarray(w_ref, float)[None, :]).ravel()
    lam_q = point_barycentric(degree)                     # (ppc, 4) barycentric of the Gauss points
    box_lo, box_hi = X.min(axis=1), X.max(axis=1)
    pad = 1e-9 * max(1.0, float(np.abs(X).max(initial=0.0)))
    rows = []    # (cell, order, position, weight, direction, fy)
    order = 0
    for bar in bars:
        p = np.vstack([bar.points, bar.points[:1]]) if bar.closed else np.asarray(bar.points, float)
        for a, b in zip(p[:-1], p[1:]):
            seg = b - a
            length = float(np.linalg.norm(seg))
            if length <= 0.0:
                continue
            lo, hi = np.minimum(a, b) - pad, np.maximum(a, b) + pad
            cand = np.flatnonzero(np.all(box_hi >= lo, axis=1) & np.all(box_lo <= hi, axis=1))
            if cand.size == 0:
                continue
            s0, s1 = segment_tet_intervals(a, b, X[cand])
            for c, t0, t1 in zip(cand, s0, s1):
                if t1 <= t0:
                    continue
                ell = (t1 - t0) * length
                for g in LINE_GAUSS:
                    rows.append((int(c), order, a + (t0 + g * (t1 - t0)) * seg, 0.5 * bar.area * ell,
                                 seg / length, float(bar.yield_stress)))
                    order += 1
    rows.sort(key=lambda r: (r[0], r[1]))
    m = len(rows)
    cell = np.array([r[0] for r in rows], np.int64)
    pos = np.array([r[2] for r in rows], float).reshape(m, 3)
    weight = np.array([r[3] for r in rows], float)
    direction = np.array([r[4] for r in rows], float).reshape(m, 3)
    fy = np.array([r[5] for r in rows], float)
    if ppc == 1:
        psi = np.ones((m, 1))
    else:   # Σ_q ψ_q λ_q = λ(x): the linear functions on the Gauss points
        psi = np.linalg.solve(lam_q.T[None], _barycentric(X[cell], pos)[..., None])[..., 0] if m else np.zeros((0, ppc))
    fraction = np.bincount(cell, weights=weight, minlength=n) / np.where(vol > 0, vol, 1.0)
    return LineSteel(n, ppc, cell, psi, weight, direction, float(props["youngs_modulus"]),
                     float(props["hardening_modulus"]), fy, point_volume, fraction, pos)


class EmbeddedSteelMaterial(SteelState, MaterialWrapper):
    """Concrete material plus bars integrated along their lines, perfect bond (module docstring).

    ``σ_q = c σ_c(ε_q) + S_q`` and the tangent ``c C_c + M_qq / V_q`` at every Gauss point; the
    couplings M_qr (q ≠ r) of the last evaluation are :meth:`cell_coupling`. The concrete
    fraction c of a cell's points is ``1 − Σ A_s ℓ / V_cell`` (``"mixture"``) or 1
    (``"embedded"``), as for smeared steel.

    The points of a cell are evaluated together (the steel of a cell depends on all of them):
    an ``update`` with ``points`` must hold every point of each cell with steel that it touches.

    State: per Gauss point the (n, K) arrays :data:`~hcg_fe2.fe2.reinforcement.STEEL_STATE`
    of the line points it hosts (:class:`LineSteel`); :meth:`state` adds the concrete's under
    ``"concrete.<name>"``.

    Args:
        concrete: a :class:`GaussPointMaterial` over the cells' points.
        steel: :class:`LineSteel` of those cells.
        concrete_fraction: ``"mixture"`` (default) or ``"embedded"``.
    """

    def __init__(self, concrete: GaussPointMaterial, steel: LineSteel, concrete_fraction: str = "mixture"):
        if steel.n_points != concrete.n_points:
            raise InputError(f"embedded steel has {steel.n_points} points, the concrete material {concrete.n_points}")
        self.steel = steel
        ppc = steel.points_per_cell
        self._set_concrete_fraction(concrete_fraction, np.repeat(steel.cell_fraction, ppc),
                                    np.asarray(concrete.global_index) // ppc)
        self.name = f"embedded_{concrete.name}"
        self._steel_cells = np.unique(steel.cell)
        self._coupling = None
        super().__init__(concrete)

    def _evaluate(self, strain, state, points):
        r = self.concrete.update(strain, points)
        k = strain.shape[0]
        st, ppc = self.steel, self.steel.points_per_cell
        trial = {name: state[name].copy() for name in STEEL_STATE}
        self._coupling = None
        pos = np.full(self.n_points, -1, np.int64)
        pos[points] = np.arange(k)
        lay = np.flatnonzero(pos[st.host] >= 0)
        if lay.size == 0:
            return r.stress, r.tangent.reshape(k, 6, 6), r.ok, trial
        cells = st.cell[lay]
        rows_q = pos[ppc * cells[:, None] + np.arange(ppc)]            # (l, ppc) rows of the cell's points
        if np.any(rows_q < 0):
            raise ValueError("EmbeddedSteelMaterial: evaluate all points of a cell with steel together")
        stress, tangent = self._concrete_part(r, points, np.unique(rows_q))
        P, psi, W = st.mandel[lay], st.psi[lay], st.weight[lay]
        host, slot = pos[st.host[lay]], st.slot[lay]
        eps_d = np.einsum("li,lq,lqi->l", P, psi, strain[rows_q])
        sig, ep, al, et = uniaxial_j2(eps_d, state["steel_plastic_strain"][host, slot],
                                      state["steel_hardening"][host, slot], st.youngs_modulus[lay],
                                      st.hardening_modulus[lay], st.yield_stress[lay])
        PP = np.einsum("li,lj->lij", P, P)
        vq = st.point_volume[points[rows_q]]                           # (l, ppc)
        for q in range(ppc):
            np.add.at(stress, rows_q[:, q], (W * psi[:, q] * sig / vq[:, q])[:, None] * P)
            np.add.at(tangent, rows_q[:, q], (W * psi[:, q] ** 2 * et / vq[:, q])[:, None, None] * PP)
        if ppc > 1:
            ucells, inv = np.unique(cells, return_inverse=True)
            M = np.zeros((ucells.size, ppc, ppc, 6, 6))
            coef = (W * et)[:, None, None] * psi[:, :, None] * psi[:, None, :]
            np.add.at(M, inv, coef[..., None, None] * PP[:, None, None])
            self._coupling = (ucells, M)
        for name, v in zip(STEEL_STATE, (eps_d, sig, ep, al)):
            trial[name][host, slot] = v
        return stress, tangent, r.ok, trial

    def cell_coupling(self):
        """Couplings of the last evaluation between the Gauss points of the cells with steel:
        ``(cells (u,), M (u, q, q, 6, 6))`` (Mandel, MPa·mm³; block (q, r) multiplies ε_r in the
        virtual work at ε_q, the diagonal q = r is already in the points' tangents), or None
        (one point per cell, or no steel among the evaluated points)."""
        return self._coupling

    # ------------------------------------------------------------------ properties and output
    @property
    def elastic_tangent(self):
        """(n, 6, 6) the points' elastic tangents: c C_c + M_qq / V_q with E_s (the couplings
        q ≠ r are not in it)."""
        C = self.concrete.elastic_tangent
        if C is None:
            return None
        st, ppc = self.steel, self.steel.points_per_cell
        out = self.fraction_c[:, None, None] * np.broadcast_to(np.asarray(C, float), (self.n_points, 6, 6))
        PP = np.einsum("li,lj->lij", st.mandel, st.mandel)
        for q in range(ppc):
            rows = ppc * st.cell + q
            k = st.weight * st.psi[:, q] ** 2 * st.youngs_modulus / st.point_volume[rows]
            np.add.at(out, rows, k[:, None, None] * PP)
        return out

    def _cell_extreme(self, name: str) -> np.ndarray:
        """(n,) per point: the signed value of the line point of its cell with the largest |value|."""
        st, ppc = self.steel, self.steel.points_per_cell
        v = self._state[name][st.host, st.slot]
        best = np.zeros(st.n_cells)
        mag = np.full(st.n_cells, -1.0)
        for i in range(v.size):    # few line points; deterministic ties (first wins)
            c = st.cell[i]
            if abs(v[i]) > mag[c]:
                mag[c], best[c] = abs(v[i]), v[i]
        return np.repeat(best, ppc)

    def cell_fields(self) -> dict:
        """Concrete fields plus ``steel_stress_MPa`` and ``steel_plastic_strain`` (signed value of the
        cell's line point with the largest magnitude, at each of its points) and ``steel_fraction``."""
        out = dict(self.concrete.cell_fields())
        out["steel_stress_MPa"] = self._cell_extreme("steel_stress")
        out["steel_plastic_strain"] = self._cell_extreme("steel_plastic_strain")
        out["steel_fraction"] = np.repeat(self.steel.cell_fraction, self.steel.points_per_cell)
        return out

    def statistics(self) -> dict:
        s = super().statistics()
        s.update({"steel_cells": int(self._steel_cells.size), "steel_line_points": self.steel.n_line_points})
        return s


def embedded_factory(table: dict, concrete_factory, macro_mesh, degree: int, bounds=None):
    """``(n_points, global_index) -> EmbeddedSteelMaterial`` for an FE² ``[reinforcement]`` table
    on cells of displacement degree ``degree`` (the table as for
    :func:`hcg_fe2.fe2.reinforcement.reinforced_factory`)."""
    bars, steel, rule = reinforcement_layout(table, macro_mesh, bounds)
    verts = owned_cell_vertices(macro_mesh)

    def factory(n, gi):
        lines = embed_bars(bars, verts, degree, steel)
        if lines.n_points != n:
            raise RuntimeError("the macro mesh and the material disagree on the number of points")
        return EmbeddedSteelMaterial(concrete_factory(n, gi), lines, rule)

    return factory
