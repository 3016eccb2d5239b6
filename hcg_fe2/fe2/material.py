# SPDX-License-Identifier: MIT
"""The Gauss-point material contract of FE² and the materials that need no RVE.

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

A material holds the points of its rank only (owned cells, one Gauss point per cell) and knows
their global cell indices (``global_index``), from which per-point random seeds are derived
(:func:`point_seed`), so that results do not depend on the number of ranks. Every material
counts its evaluations per point (``evaluations``, and ``inner_evaluations`` of the RVEs behind
an :class:`AdaptiveMaterial`).

Implementations here: :class:`IsotropicElastic`, :class:`LDPMHomogenizedElastic` (a constant
6 × 6 tensor, e.g. the condensed elastic tangent of a periodic RVE), :class:`DamageHardening`
(a small history-dependent test model with a consistent non-symmetric tangent, used where an
RVE would be too slow for a unit test) and :class:`AdaptiveMaterial` (elastic tangent until an
indicator computed from the macro strain says the point may leave the elastic range, then the
inner, expensive material). The RVE-backed materials live in ``hcg_fe2.fe2.materials``.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range

log = logging.getLogger(__name__)

__all__ = ["MaterialResponse", "GaussPointMaterial", "IsotropicElastic", "LDPMHomogenizedElastic",
           "DamageHardening", "AdaptiveMaterial", "StrainNormIndicator", "FacetStressIndicator",
           "isotropic_tangent", "point_seed", "mandel_to_voigt_tangent"]

SQRT2 = math.sqrt(2.0)
#: Names of the Mandel components, in order.
MANDEL_COMPONENTS = ("11", "22", "33", "23", "13", "12")


def isotropic_tangent(E: float, nu: float) -> np.ndarray:
    """(6, 6) Mandel stiffness of isotropic elasticity, MPa.

    Args:
        E: Young's modulus, MPa (> 0).
        nu: Poisson's ratio, in (-1, 0.5).
    """
    E = require_positive("E (Young's modulus)", E, "MPa")
    nu = require_range("nu (Poisson's ratio)", nu, -1.0, 0.5, low_open=True, high_open=True)
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    C = np.zeros((6, 6))
    C[:3, :3] = lam
    C += 2 * mu * np.eye(6)
    return C


def mandel_to_voigt_tangent(C) -> np.ndarray:
    """Voigt stiffness (engineering shear strains) of a Mandel stiffness: ``W⁻¹ C W⁻¹``."""
    w = np.array([1, 1, 1, SQRT2, SQRT2, SQRT2])
    return np.asarray(C, float) / np.outer(w, w)


def point_seed(seed: int, global_cell: int) -> int:
    """Random seed of the RVE at a macro cell: ``SeedSequence(seed, spawn_key=(global_cell,))``.

    Depends only on the run seed and the *global* (partition-independent) cell index, so a
    point gets the same RVE on any number of ranks. Returns a non-negative int < 2³¹.
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(global_cell),))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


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


# ----------------------------------------------------------------------------------------------
# elastic materials
# ----------------------------------------------------------------------------------------------

class _ConstantTangent(GaussPointMaterial):
    def __init__(self, C, n_points: int, global_index=None):
        C = np.array(C, dtype=np.float64)
        if C.shape != (6, 6) or not np.all(np.isfinite(C)):
            raise InputError(f"the elastic tangent must be a finite 6 × 6 (Mandel) array, got shape {C.shape}")
        self.C = C
        super().__init__(n_points, global_index)

    def _evaluate(self, strain, state, points):
        k = strain.shape[0]
        return strain @ self.C.T, np.broadcast_to(self.C, (k, 6, 6)), np.ones(k, bool), {}

    @property
    def elastic_tangent(self):
        return self.C


class IsotropicElastic(_ConstantTangent):
    """Isotropic linear elasticity (E in MPa, nu) at every point."""

    name = "isotropic_elastic"

    def __init__(self, E: float, nu: float, n_points: int, global_index=None):
        self.E, self.nu = float(E), float(nu)
        super().__init__(isotropic_tangent(E, nu), n_points, global_index)


class LDPMHomogenizedElastic(_ConstantTangent):
    """Linear elasticity with a constant (6, 6) Mandel tensor: the RVE's condensed tangent.

    The tensor is computed once per RVE geometry (``C = (K_MM − K_Mf K_ff⁻¹ K_fM)/V``,
    docs/homogenization.md, 'Condensed tangent') and shared by all points. Build it with
    :meth:`hcg_fe2.fe2.materials.homogenized_elastic` from an RVE, or pass the array.

    Args:
        C: (6, 6) Mandel stiffness, MPa (symmetric for an elastic RVE; not required).
        n_points, global_index: see :class:`GaussPointMaterial`.
    """

    name = "ldpm_homogenized_elastic"

    @classmethod
    def from_rve(cls, spec, n_points: int, global_index=None) -> "LDPMHomogenizedElastic":
        """The condensed elastic tangent of the RVE of ``spec`` (an ``RVESpec``; shared geometry
        with ``spec.seed``), computed once per process and geometry."""
        from hcg_fe2.fe2.materials import homogenized_elastic

        return cls(homogenized_elastic(spec), n_points, global_index)


# ----------------------------------------------------------------------------------------------
# a hardening material-point model (tests; stands in for an RVE where one would be too slow)
# ----------------------------------------------------------------------------------------------

class DamageHardening(GaussPointMaterial):
    """Isotropic damage with a hardening branch and its consistent (non-symmetric) tangent.

    ``σ = (1 − D(κ)) C ε``, ``κ = max(κ_n, |ε|)`` (Mandel norm), ``D = 1 − (k0/κ)^p`` for
    κ > k0, p < 1 (no softening). On loading the tangent is
    ``(1 − D) C − D'(κ) (C ε) ⊗ ε/|ε|`` (docs/fe2.md, 'Gauss-point material contract').

    To exercise cut-backs, ``max_strain_increment`` makes a point *fail* (``ok = False``)
    when ``|ε − ε_n|`` exceeds it, as an RVE Newton solve fails for too large a step.

    Args:
        E, nu: elastic constants (MPa, –).
        k0: damage threshold of the Mandel strain norm (–, > 0).
        p: hardening exponent in (0, 1).
        n_points, global_index: see :class:`GaussPointMaterial`.
        max_strain_increment: optional failure threshold (–).
    """

    name = "damage_hardening"

    def __init__(self, E: float, nu: float, k0: float, p: float, n_points: int, global_index=None,
                 max_strain_increment: float | None = None):
        self.C = isotropic_tangent(E, nu)
        self.k0 = require_positive("k0 (damage threshold strain)", k0)
        self.p = require_range("p (hardening exponent)", p, 0.0, 1.0, low_open=True, high_open=True)
        self.max_strain_increment = (None if max_strain_increment is None else
                                     require_positive("max_strain_increment", max_strain_increment))
        super().__init__(n_points, global_index)

    def _initial_state(self, n):
        return {"kappa": np.zeros(n)}

    def _evaluate(self, strain, state, points):
        k_old = state["kappa"]
        eeq = np.sqrt(np.einsum("ij,ij->i", strain, strain))
        loading = (eeq > k_old) & (eeq > self.k0)
        kappa = np.where(loading, eeq, k_old)
        kk = np.maximum(kappa, self.k0)
        D = np.where(kappa > self.k0, 1.0 - (self.k0 / kk) ** self.p, 0.0)
        dD = np.where(kappa > self.k0, self.p * self.k0 ** self.p * kk ** (-self.p - 1.0), 0.0)
        ce = strain @ self.C.T
        stress = (1.0 - D)[:, None] * ce
        tangent = (1.0 - D)[:, None, None] * self.C[None]
        n = np.where(eeq > 0, eeq, 1.0)
        corr = (dD * loading)[:, None, None] * np.einsum("ia,ib->iab", ce, strain / n[:, None])
        tangent = tangent - corr
        ok = np.ones(strain.shape[0], bool)
        if self.max_strain_increment is not None:
            inc = np.sqrt(np.einsum("ij,ij->i", strain - state["Strain"], strain - state["Strain"]))
            ok = inc <= self.max_strain_increment
        return stress, tangent, ok, {"kappa": kappa}

    @property
    def elastic_tangent(self):
        return self.C

    def cell_fields(self):
        k = self._state["kappa"]
        kk = np.maximum(k, self.k0)
        return {"damage": np.where(k > self.k0, 1.0 - (self.k0 / kk) ** self.p, 0.0)}


# ----------------------------------------------------------------------------------------------
# adaptive activation
# ----------------------------------------------------------------------------------------------

class StrainNormIndicator:
    """Indicator ``|ε|/k`` (Mandel norm over a reference strain k), for isotropic test models."""

    def __init__(self, reference_strain: float):
        self.reference_strain = require_positive("reference strain of the indicator", reference_strain)

    def __call__(self, strain, points) -> np.ndarray:
        return np.sqrt(np.einsum("ij,ij->i", strain, strain)) / self.reference_strain


class FacetStressIndicator:
    """Largest elastic facet stress of an RVE relative to the facet strength, from E (linear map).

    The elastic RVE response is linear in the macro strain: the facet tractions are
    ``t_f = S_f E`` with ``S_f = D_f (P_f + G_f X)`` (3 × 6), X the elastic fluctuation modes
    ``−K_ff⁻¹ K_fM`` and D_f = diag(E0, α E0, α E0). The indicator of a point is::

        max_f max( sqrt(⟨t_N⟩² / σt_f² + t_T² / σs²),  ⟨−t_N⟩ / σc0 )

    with t_T = |(t_M, t_L)|, σs = r_st σt and σt_f the tensile strength after the large-edge guard
    of the facet law. Shear strength gained by friction under compression is ignored, so the
    indicator is conservative (≥ the ratio of the true elastic limit). A point whose indicator
    exceeds the threshold (≤ 1) may leave the elastic range.

    Args:
        stress_map: (F, 3, 6) S_f (MPa per unit Mandel strain), shared by all points, or a
            callable ``points -> (F, 3, 6)`` for per-point geometries.
        tensile_strength: σt (scalar or (F,)), MPa.
        shear_strength: σs (scalar or (F,)), MPa.
        compressive_strength: σc0, MPa.
        chunk: points per vectorised block.
    """

    def __init__(self, stress_map, tensile_strength, shear_strength, compressive_strength, chunk: int = 64):
        self.stress_map = stress_map
        self.st = np.asarray(tensile_strength, float)
        self.ss = np.asarray(shear_strength, float)
        self.sc = float(compressive_strength)
        self.chunk = int(chunk)

    @staticmethod
    def facet_ratio(t, st, ss, sc) -> np.ndarray:
        """Strength ratio of facet tractions t (..., F, 3)."""
        tn = t[..., 0]
        tt2 = t[..., 1] ** 2 + t[..., 2] ** 2
        r_t = np.sqrt(np.maximum(tn, 0.0) ** 2 / st ** 2 + tt2 / ss ** 2)
        r_c = np.maximum(-tn, 0.0) / sc
        return np.maximum(r_t, r_c)

    def __call__(self, strain, points) -> np.ndarray:
        out = np.zeros(strain.shape[0])
        if callable(self.stress_map):
            for i, p in enumerate(points):
                t = np.einsum("fac,c->fa", self.stress_map(int(p)), strain[i])
                out[i] = self.facet_ratio(t, self.st, self.ss, self.sc).max()
            return out
        S = self.stress_map.reshape(-1, 6)
        for a in range(0, strain.shape[0], self.chunk):
            t = (strain[a:a + self.chunk] @ S.T).reshape(-1, S.shape[0] // 3, 3)
            out[a:a + self.chunk] = self.facet_ratio(t, self.st, self.ss, self.sc).max(axis=1)
        return out


class AdaptiveMaterial(GaussPointMaterial):
    """Elastic tangent until an indicator says "may be inelastic", then the inner material.

    Each point is *inactive* (``σ = C_el ε``, tangent ``C_el``, no inner evaluation) until
    ``indicator(ε) > threshold``; from then on it is *active* and the inner material (its RVE)
    computes the response. Activation is part of the trial state: it is committed with the
    step, undone by a cut-back, and never reverted once committed. The inner material of a
    newly active point starts from its virgin committed state (an RVE warm-starts its
    fluctuations from the elastic ones, ``q = X E``).

    Args:
        inner: the expensive :class:`GaussPointMaterial` over the same points (evaluated with
            ``points`` = the active points only).
        indicator: callable ``(strain (k, 6), points (k,)) -> (k,)``.
        threshold: activation threshold of the indicator (e.g. 0.8; ``-inf`` activates all).
        elastic_tangent: (6, 6) or (n, 6, 6) C_el; default ``inner.elastic_tangent``.

    Attributes:
        inner_evaluations: (n,) int64, evaluations of the inner material per point.
    """

    name = "adaptive"

    def __init__(self, inner: GaussPointMaterial, indicator, threshold: float, elastic_tangent=None):
        self.inner = inner
        self.indicator = indicator
        self.threshold = float(threshold)
        C = inner.elastic_tangent if elastic_tangent is None else elastic_tangent
        if C is None:
            raise InputError("AdaptiveMaterial needs the elastic tangent of the inner material")
        self.C_el = np.asarray(C, float)
        if self.C_el.shape not in ((6, 6), (inner.n_points, 6, 6)):
            raise InputError(f"elastic tangent shape {self.C_el.shape} is neither (6, 6) nor (n, 6, 6)")
        super().__init__(inner.n_points, inner.global_index)

    def _initial_state(self, n):
        return {"active": np.zeros(n, bool), "indicator": np.zeros(n)}

    @property
    def inner_evaluations(self) -> np.ndarray:
        return self.inner.evaluations

    def _evaluate(self, strain, state, points):
        k = strain.shape[0]
        ind = np.asarray(self.indicator(strain, points), float)
        active = state["active"] | (ind > self.threshold)
        C = self.C_el if self.C_el.ndim == 2 else self.C_el[points]
        Cb = np.broadcast_to(C, (k, 6, 6))
        stress = np.einsum("nij,nj->ni", Cb, strain)
        tangent = np.array(Cb)
        ok = np.ones(k, bool)
        idx = np.flatnonzero(active)
        r = self.inner.update(strain[idx], points=points[idx])
        stress[idx] = r.stress
        tangent[idx] = r.tangent.reshape(-1, 6, 6)
        ok[idx] = r.ok
        return stress, tangent, ok, {"active": active, "indicator": np.maximum(state["indicator"], ind)}

    def advance(self) -> None:
        super().advance()
        self.inner.advance()

    def revert(self) -> None:
        super().revert()
        self.inner.revert()

    def _extra(self, p):
        return {"state": {k: v[p].copy() for k, v in self.inner._state.items()}, "extra": self.inner._extra(p)}

    def _restore_extra(self, p, data):
        for k, v in self.inner._state.items():
            v[p] = data["state"][k]
        self.inner._restore_extra(p, data["extra"])
        self.inner._trial = None

    @property
    def elastic_tangent(self):
        return self.C_el

    def active_fraction(self, comm=None) -> float:
        """Fraction of committed active points (over all ranks when ``comm`` is given)."""
        a = np.array([self._state["active"].sum(), self.n_points], float)
        if comm is not None:
            from mpi4py import MPI

            a = comm.allreduce(a, op=MPI.SUM)
        return float(a[0] / a[1]) if a[1] > 0 else 0.0

    def cell_fields(self) -> dict:
        out = dict(self.inner.cell_fields())
        out["active"] = self._state["active"].astype(float)
        out["indicator"] = self._state["indicator"].copy()
        if "secant_damage" not in out:
            out.update(GaussPointMaterial.cell_fields(self))
        return out

    def statistics(self) -> dict:
        s = super().statistics()
        s.update({"active_points": int(self._state["active"].sum()),
                  "inner_evaluations": int(self.inner.evaluations.sum()),
                  "inner_update_time_s": self.inner.update_time})
        return s
