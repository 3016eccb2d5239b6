# SPDX-License-Identifier: MIT
"""Shared set-up of the plate-contact tests: a small elastic LDPM block on a fixed base.

The block is a generated 48 mm cube (208 nodes, 838 tets) clamped at z = 0; a plate (or a
direct displacement prescription) acts on its top face z = 48 mm. The facet law is made
elastic by very large strengths; mass-proportional damping (1e5 1/s, about 0.4 of critical
for the first axial mode) keeps the slow loading quasi-static.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hcg_fe2.discrete.boundary import Constant, DofTable, Prescription, make_node_set
from hcg_fe2.discrete.contact import PlateContact
from hcg_fe2.discrete.explicit import ExplicitSolver
from hcg_fe2.ldpm.material import get_material

SIZE = 48.0
DAMPING = 1.0e5
ELASTIC = get_material("A").replace(tensile_strength=1.0e5, compressive_yield_stress=1.0e6)


def make_block():
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import Prism
    from hcg_fe2.geometry.specimen import generate_specimen

    return generate_specimen(get_mix("benchmark"), Prism(SIZE, SIZE, SIZE), 1, surface_spacing=12.0)


@dataclass(frozen=True)
class Knots:
    """Test loading history through (time, value) knots, smoothstep between knots (zero
    velocity at every knot), constant after the last one."""

    times: tuple
    values: tuple

    def value_at(self, t: float) -> float:
        ts, vs = self.times, self.values
        if t <= ts[0]:
            return float(vs[0])
        for k in range(1, len(ts)):
            if t < ts[k]:
                s = (t - ts[k - 1]) / (ts[k] - ts[k - 1])
                return float(vs[k - 1] + (vs[k] - vs[k - 1]) * s * s * (3.0 - 2.0 * s))
        return float(vs[-1])

    def rate_at(self, t: float) -> float:
        ts, vs = self.times, self.values
        for k in range(1, len(ts)):
            if ts[k - 1] < t < ts[k]:
                s = (t - ts[k - 1]) / (ts[k] - ts[k - 1])
                return float((vs[k] - vs[k - 1]) * 6.0 * s * (1.0 - s) / (ts[k] - ts[k - 1]))
        return 0.0


@dataclass(frozen=True)
class Delayed:
    """A loading history started at ``start`` (0 before)."""

    history: object
    start: float

    def value_at(self, t: float) -> float:
        return self.history.value_at(t - self.start) if t > self.start else 0.0

    def rate_at(self, t: float) -> float:
        return self.history.rate_at(t - self.start) if t > self.start else 0.0


def block_solver(part, *, plate=None, top=None, time_step=None, damping=DAMPING):
    """Solver of the clamped block with an optional plate and/or top-face prescription {dof: history}."""
    sets = {"bottom": make_node_set(part, "bottom", {"plane": "z", "value": "min"}),
            "top": make_node_set(part, "top", {"plane": "z", "value": "max"})}
    prescriptions = [Prescription(sets["bottom"], {k: Constant(0.0) for k in range(6)})]
    if top:
        prescriptions.append(Prescription(sets["top"], dict(top)))
    attachments = [PlateContact(plate)] if plate is not None else []
    solver = ExplicitSolver(part, ELASTIC, DofTable(part, prescriptions, []), sets, time_step=time_step,
                            damping=damping, attachments=attachments)
    return solver, (attachments[0] if attachments else None)


def run(solver, plate, n_steps: int, every: int = 1) -> dict:
    """Step ``n_steps`` times; record time, top-set reaction, energies and plate history columns."""
    rows: dict = {}
    for k in range(n_steps):
        solver.step()
        if (k + 1) % every and k + 1 != n_steps:
            continue
        e = solver.energies()
        row = {"t": solver.report_time, "top_Fz": solver.set_reactions("top")[2],
               "W_ext": e.external_work, "W_int": e.internal_work, "K": e.kinetic, "W_damp": e.damping_work,
               "dissipated": e.dissipated, "energy_error": e.balance_error}
        if plate is not None:
            row.update(plate.history())
            row["friction_work"] = plate.comm.allreduce(float(np.sum(plate.state.friction_work)))
        for key, value in row.items():
            rows.setdefault(key, []).append(value)
    return {k: np.asarray(v, dtype=float) for k, v in rows.items()}


def stable_step_bound(dt_without: float, penalty_factor: float) -> float:
    """Lower bound of the step with contact when k_t = k_n: every translational row grows by
    k_n = β·R_max of its node, so no node's step shrinks by more than 1/√(1 + β)."""
    return dt_without / math.sqrt(1.0 + penalty_factor)
