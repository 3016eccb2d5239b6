# SPDX-License-Identifier: MIT
"""The Gauss-point material contract of FE².

Owns the interface between the macro problem (``hcg_fe2.fe2.problem``) and whatever computes
the stress at a quadrature point (docs/fe2.md, 'Gauss-point material contract' and 'Adaptive
activation'), in the vocabulary of
dolfinx_materials:

* **gradients**: ``"Strain"``, the Mandel strain (n, 6) in the order (11, 22, 33, 23, 13, 12)
  with √2 on the shear terms (so that ``σ_M · ε_M = σ : ε``);
* **fluxes**: ``"Stress"``, the Mandel stress (n, 6), MPa;
* **tangent**: ``dStress/dStrain`` (n, 36), row-major (``C[i, j]`` at ``36 p + 6 i + j``),
  possibly non-symmetric, MPa;
* **named state**: a dict of per-point arrays (``state()`` / ``set_state()``), committed values.

Protocol (the call is a *trial*: a pure function of the strain and of the committed state):

* ``update(strain, points=None) -> MaterialResponse(stress, tangent, ok)``. With ``points``
  (indices into the material's points) only those points are evaluated; the trial state of
  every other point is its committed state. Each call discards the previous trial.
* ``advance()`` commits the last trial (called once the macro step has converged);
* ``revert()`` discards it (cut-back); the committed state is untouched by ``update``.

A material holds the points of its rank only (owned cells, one Gauss point per cell, or four
with P2 displacements) and knows their global point indices (``global_index``: the cell's for one
point per cell), from which per-point random seeds are derived
(``hcg_fe2.rve.spec.point_seed``), so that results do not depend on the number of ranks. Every material
counts its evaluations per point (``evaluations``, and ``inner_evaluations`` of the RVEs behind
an :class:`AdaptiveMaterial`).

Implementations: ``hcg_fe2.fe2.analytic_materials`` (:class:`IsotropicElastic`,
:class:`LDPMHomogenizedElastic` (a constant 6 × 6 tensor, e.g. the condensed elastic tangent of a
periodic RVE), :class:`DamageHardening` (a small history-dependent test model with a consistent
non-symmetric tangent, used where an RVE would be too slow for a unit test)),
``hcg_fe2.fe2.adaptive`` (:class:`AdaptiveMaterial`: elastic tangent until an indicator computed
from the macro strain says the point may leave the elastic range, then the inner, expensive
material) and ``hcg_fe2.fe2.rve_material`` (the RVE-backed materials).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError

__all__ = ["MaterialResponse", "GaussPointMaterial", "MaterialWrapper"]


@dataclass
class MaterialResponse:
    """Result of a trial evaluation on the evaluated points.

    Attributes:
        stress: (k, 6) Mandel stress, MPa.
        tangent: (k, 36) row-major consistent tangent dσ/dε, MPa.
        ok: (k,) bool, False where the point failed (e.g. its RVE did not converge).
    """

    stress: np.ndarray
    tangent: np.ndarray
    ok: np.ndarray


class GaussPointMaterial:
    """Base class: trial/commit bookkeeping, counters and the named state.

    Subclasses implement :meth:`_evaluate` and, if they have internal variables,
    :meth:`_initial_state`. The state always contains ``"Strain"`` and ``"Stress"`` (committed
    Mandel strain and stress, (n, 6)).

    Args:
        n_points: number of Gauss points held by this rank.
        global_index: (n,) global cell index of every point (default ``arange(n)``).

    Attributes:
        gradients: ``{"Strain": 6}``; fluxes: ``{"Stress": 6}``; tangent_blocks:
            ``{("Stress", "Strain"): (6, 6)}`` (dolfinx_materials vocabulary).
        evaluations: (n,) int64 number of trial evaluations per point.
        update_time: wall time spent in :meth:`update` (s).
    """

    gradients = {"Strain": 6}
    fluxes = {"Stress": 6}
    tangent_blocks = {("Stress", "Strain"): (6, 6)}
    name = "material"
    #: Why the last evaluation failed on this rank ("" if it did not); materials that can fail
    #: set it, wrappers (adaptive activation, smeared steel) forward their inner material's.
    last_failure = ""

    def __init__(self, n_points: int, global_index=None):
        self.n_points = int(n_points)
        gi = np.arange(self.n_points) if global_index is None else np.asarray(global_index, np.int64)
        if gi.shape != (self.n_points,):
            raise InputError(f"global_index has shape {gi.shape}, expected ({self.n_points},)")
        self.global_index = gi
        self.evaluations = np.zeros(self.n_points, np.int64)
        self.update_time = 0.0
        self._state = {"Strain": np.zeros((self.n_points, 6)), "Stress": np.zeros((self.n_points, 6))}
        self._state.update(self._initial_state(self.n_points))
        self._trial: dict | None = None

    # ------------------------------------------------------------------ to implement
    def _initial_state(self, n: int) -> dict:
        """Internal variables of ``n`` virgin points: {name: (n, ...) array}."""
        return {}

    def _evaluate(self, strain, state: dict, points) -> tuple:
        """Trial response at ``points``.

        Args:
            strain: (k, 6) Mandel strain.
            state: committed state restricted to ``points`` ({name: (k, ...)}; read only).
            points: (k,) indices of the evaluated points.

        Returns:
            ``(stress (k, 6), tangent (k, 6, 6), ok (k,), trial_state {name: (k, ...)})``; the
            trial state holds the internal variables only (not Strain/Stress).
        """
        raise NotImplementedError

    # ------------------------------------------------------------------ protocol
    def update(self, strain, points=None) -> MaterialResponse:
        """Trial evaluation (pure in the committed state); see the module docstring.

        Args:
            strain: (k, 6) Mandel strain at ``points`` (k = n without ``points``).
            points: optional (k,) int indices of the evaluated points.

        Returns:
            :class:`MaterialResponse` for the evaluated points.
        """
        t0 = time.perf_counter()
        strain = np.ascontiguousarray(strain, dtype=np.float64).reshape(-1, 6)
        pts = np.arange(self.n_points) if points is None else np.asarray(points, np.int64)
        if strain.shape[0] != pts.shape[0]:
            raise ValueError(f"strain has {strain.shape[0]} rows for {pts.shape[0]} points")
        committed = {k: v[pts] for k, v in self._state.items()}
        stress, tangent, ok, trial = self._evaluate(strain, committed, pts)
        stress = np.ascontiguousarray(stress, dtype=np.float64).reshape(-1, 6)
        tangent = np.ascontiguousarray(tangent, dtype=np.float64).reshape(-1, 36)
        ok = np.asarray(ok, dtype=bool).reshape(-1)
        self._trial = {"points": pts, "Strain": strain.copy(), "Stress": stress.copy(),
                       **{k: np.array(v, copy=True) for k, v in trial.items()}}
        self.evaluations[pts] += 1
        self.update_time += time.perf_counter() - t0
        return MaterialResponse(stress, tangent, ok)

    def advance(self) -> None:
        """Commit the last trial evaluation (only its points change)."""
        if self._trial is None:
            return
        pts = self._trial["points"]
        for k, v in self._trial.items():
            if k != "points":
                self._state[k][pts] = v
        self._trial = None

    def revert(self) -> None:
        """Discard the last trial evaluation; the committed state is unchanged."""
        self._trial = None

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        """Committed named state {name: (n, ...) array} (copies)."""
        return {k: v.copy() for k, v in self._state.items()}

    def set_state(self, state: dict) -> None:
        """Replace the committed state (restart); keys and shapes must match."""
        for k, v in self._state.items():
            if k not in state:
                raise InputError(f"state entry {k!r} missing (material {self.name})")
            arr = np.asarray(state[k], dtype=v.dtype)
            if arr.shape != v.shape:
                raise InputError(f"state entry {k!r} has shape {arr.shape}, expected {v.shape}")
            v[...] = arr
        self._trial = None

    def checkpoint_points(self) -> list:
        """Committed state of every point as a list of picklable dicts (checkpoints)."""
        return [{"state": {k: v[p].copy() for k, v in self._state.items()}, "extra": self._extra(p)}
                for p in range(self.n_points)]

    def restore_points(self, items) -> None:
        """Inverse of :meth:`checkpoint_points` (same point order)."""
        if len(items) != self.n_points:
            raise InputError(f"checkpoint holds {len(items)} points, the material {self.n_points}")
        for p, item in enumerate(items):
            for k, v in self._state.items():
                v[p] = item["state"][k]
            self._restore_extra(p, item["extra"])
        self._trial = None

    def _extra(self, p: int):
        """Point data beyond the named state (e.g. an RVE), or None."""
        return None

    def _restore_extra(self, p: int, data) -> None:
        pass

    @property
    def elastic_tangent(self) -> np.ndarray | None:
        """(6, 6) or (n, 6, 6) initial elastic tangent (MPa), if the model has one."""
        return None

    def cell_fields(self) -> dict:
        """Committed per-point scalars for output ({name: (n,) array}); by default the secant
        damage ``1 − σ·ε / (ε·C_el·ε)`` (0 for elastic points) when ``elastic_tangent`` exists."""
        C = self.elastic_tangent
        if C is None:
            return {}
        e, s = self._state["Strain"], self._state["Stress"]
        ce = np.einsum("nij,nj->ni", np.broadcast_to(C, (self.n_points, 6, 6)), e)
        w = np.einsum("ni,ni->n", e, ce)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(w > 1e-300, 1.0 - np.einsum("ni,ni->n", e, s) / w, 0.0)
        return {"secant_damage": np.clip(d, 0.0, 1.0)}

    def statistics(self) -> dict:
        """Counters of this rank: points, evaluations, wall time in update."""
        return {"points": self.n_points, "evaluations": int(self.evaluations.sum()),
                "update_time_s": self.update_time}


class MaterialWrapper(GaussPointMaterial):
    """A material layered over the concrete material of the same points (smeared steel, the
    post-peak crack band): its own named state plus the concrete's.

    Commits and discards both together; :meth:`state` adds the concrete's entries under
    ``"concrete.<name>"``; checkpoints hold, per point, the wrapper's state and the concrete's
    checkpoint item; the activation and localization queries of an adaptive concrete
    (``active_fraction``, ``max_indicator``, ``min_acoustic_ratio``) are forwarded. Subclasses implement :meth:`_evaluate` (calling
    ``self.concrete.update``) and :meth:`_initial_state`.

    Args:
        concrete: a :class:`GaussPointMaterial` over the same points.
    """

    def __init__(self, concrete: GaussPointMaterial):
        self.concrete = concrete
        super().__init__(concrete.n_points, concrete.global_index)
        for attr in ("active_fraction", "max_indicator", "min_acoustic_ratio"):
            if hasattr(concrete, attr):
                setattr(self, attr, getattr(concrete, attr))

    def advance(self) -> None:
        super().advance()
        self.concrete.advance()

    def revert(self) -> None:
        super().revert()
        self.concrete.revert()

    def state(self) -> dict:
        out = super().state()
        out.update({f"concrete.{k}": v for k, v in self.concrete.state().items()})
        return out

    def set_state(self, state: dict) -> None:
        super().set_state({k: v for k, v in state.items() if not k.startswith("concrete.")})
        self.concrete.set_state({k[len("concrete."):]: v for k, v in state.items() if k.startswith("concrete.")})

    def checkpoint_points(self) -> list:
        conc = self.concrete.checkpoint_points()
        return [{"state": self._point_state(p), "extra": conc[p]} for p in range(self.n_points)]

    def restore_points(self, items) -> None:
        if len(items) != self.n_points:
            raise InputError(f"checkpoint holds {len(items)} points, the material {self.n_points}")
        self.concrete.restore_points([it["extra"] for it in items])
        for p, item in enumerate(items):
            for k in self._state:
                if k not in item["state"]:
                    raise InputError(f"checkpoint: state entry {k!r} missing (material {self.name}): restart "
                                     "with the configuration the run was started with")
            self._restore_point_state(p, item["state"])
        self._trial = None

    def _point_state(self, p: int) -> dict:
        """The wrapper's committed state of point p for a checkpoint."""
        return {k: v[p].copy() for k, v in self._state.items()}

    def _restore_point_state(self, p: int, data: dict) -> None:
        for k, v in self._state.items():
            v[p] = data[k]

    @property
    def elastic_tangent(self):
        return self.concrete.elastic_tangent

    def statistics(self) -> dict:
        """The concrete's counters (and those of the RVEs behind an adaptive concrete)."""
        s = dict(self.concrete.statistics())
        inner = getattr(self.concrete, "inner", None)
        if inner is not None:
            for k, v in inner.statistics().items():
                s.setdefault(k, v)
        return s
