# SPDX-License-Identifier: MIT
"""Many periodic RVEs on one geometry realization, each with its own state, updated in one call.

Owns :class:`BatchRVE`, the object an FE² Gauss-point loop calls (docs/homogenization.md,
'Per-point contract';
docs/fe2.md, 'Newton with cut-backs'): all RVEs share the geometry operators (G, P, ε_V kinematics,
sparsity pattern), the
elastic factorization and elastic tangent, and one scratch workspace; each keeps its own
committed/trial state (fluctuations, facet history, tangent, factorization). ``update(E)`` is
pure per RVE; ``advance``/``revert`` commit or drop the trial states (all, or a subset).

RVEs are updated one after the other on the calling thread (so "per core" figures of
``benchmarks/bench_rve.py`` are what a rank achieves); an elastic RVE costs one facet pass.
Does not own the solver (``hcg_fe2.rve.solver``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.rve.operators import RVEOperators
from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions


@dataclass
class BatchResponse:
    """Result of :meth:`BatchRVE.update` (row i = RVE i).

    Attributes:
        stress: (n, 6) σ (Mandel), MPa; the committed stress where not converged.
        tangent: (n, 6, 6) consistent tangents, MPa (row-major per RVE).
        converged: (n,) bool.
        iterations: (n,) RVE corrections.
        factorizations: (n,) sparse factorizations done.
        skew_ratio: (n,) |skew σ|/|σ|.
        status: list of ``RVEStatus`` (reasons of failures).
    """

    stress: np.ndarray
    tangent: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    factorizations: np.ndarray
    skew_ratio: np.ndarray
    status: list

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


class BatchRVE:
    """``n`` RVEs on one geometry (one ``PeriodicRVE``) and one material.

    Args:
        rve: ``PeriodicRVE`` or :class:`~hcg_fe2.rve.operators.RVEOperators`.
        material: ``FacetMaterial``.
        n: number of RVEs (Gauss points), ≥ 1.
        options: :class:`~hcg_fe2.rve.solver.SolverOptions` shared by all (default options).
            ``keep_factorization=False`` saves the L + U storage of every damaged RVE (a
            damaged RVE's increment then starts with Newton corrections).
    """

    def __init__(self, rve, material, n: int, options: SolverOptions | None = None):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"n = {n!r} must be an integer >= 1 (number of RVEs)")
        self.ops = rve if isinstance(rve, RVEOperators) else RVEOperators(rve)
        self.options = SolverOptions() if options is None else options
        self.workspace = self.ops.workspace()
        self.rves = [PeriodicRVESolver(self.ops, material, self.options, workspace=self.workspace)
                     for _ in range(int(n))]
        self._pending: dict = {}            # RVE index → converged, since the last advance/revert

    def __len__(self) -> int:
        return len(self.rves)

    @property
    def elastic_tangent(self) -> np.ndarray:
        """(6, 6) elastic homogenized tangent (shared), MPa."""
        return self.rves[0].elastic_tangent

    @property
    def committed_stress(self) -> np.ndarray:
        """(n, 6) committed σ, MPa."""
        return np.array([r.committed.stress for r in self.rves])

    @property
    def committed_strain(self) -> np.ndarray:
        """(n, 6) committed E."""
        return np.array([r.committed.macro_strain for r in self.rves])

    def _indices(self, which):
        if which is None:
            return range(len(self.rves))
        idx = np.asarray(which)
        if idx.dtype == bool:
            if idx.shape != (len(self.rves),):
                raise InputError(f"mask must have shape ({len(self.rves)},), got {idx.shape}")
            return np.nonzero(idx)[0]
        if idx.ndim != 1 or (idx.size and (idx.min() < 0 or idx.max() >= len(self.rves))):
            raise InputError(f"RVE indices must lie in [0, {len(self.rves) - 1}]")
        return idx

    def update(self, strains, which=None) -> BatchResponse:
        """Update every RVE (or those in ``which``) to its macro strain.

        Args:
            strains: (n, 6) macro strains E (Mandel), one row per RVE.
            which: optional bool mask (n,) or index array; other rows return their committed
                stress and tangent, with ``converged`` True and 0 iterations.

        Returns:
            :class:`BatchResponse`.
        """
        e = np.asarray(strains, dtype=np.float64)
        n = len(self.rves)
        if e.shape != (n, 6) or not np.all(np.isfinite(e)):
            raise InputError(f"strains must be a finite ({n}, 6) array, got shape {e.shape}")
        stress = np.empty((n, 6))
        tangent = np.empty((n, 6, 6))
        conv = np.ones(n, dtype=bool)
        its = np.zeros(n, dtype=np.int64)
        facs = np.zeros(n, dtype=np.int64)
        skew = np.zeros(n)
        status = [None] * n
        active = set(int(i) for i in self._indices(which))
        for i, r in enumerate(self.rves):
            if i not in active:
                stress[i] = r.committed.stress
                tangent[i] = r.committed.tangent
                continue
            res = r.update(e[i])
            self._pending[i] = res.converged
            stress[i] = res.stress
            tangent[i] = res.tangent
            conv[i] = res.converged
            its[i] = res.status.iterations
            facs[i] = res.status.factorizations
            skew[i] = res.skew_ratio
            status[i] = res.status
        return BatchResponse(stress=stress, tangent=tangent, converged=conv, iterations=its, factorizations=facs,
                             skew_ratio=skew, status=status)

    def advance(self, which=None) -> None:
        """Commit the trial states of the RVEs updated since the last advance/revert (or of
        ``which``); nothing is committed if any of them failed.

        Raises:
            InputError: an RVE to commit has no converged trial state (a failed update).
        """
        idx = sorted(self._pending) if which is None else [int(i) for i in self._indices(which)]
        failed = [i for i in idx if self.rves[i].trial is None]
        if failed:
            raise InputError(f"advance(): RVE(s) {failed[:10]} have no converged trial state; revert() and cut "
                             f"the macro step instead")
        for i in idx:
            self.rves[i].advance()
            self._pending.pop(i, None)

    def revert(self, which=None) -> None:
        """Drop the trial states (all, or ``which``); the committed states are unchanged."""
        for i in self._indices(which):
            self.rves[int(i)].revert()
            self._pending.pop(int(i), None)
