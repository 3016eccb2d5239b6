# SPDX-License-Identifier: MIT
"""Mixed strain/stress control of a periodic RVE and the ready-made loading paths.

Owns (docs/homogenization.md, 'Mixed control and loading paths'):

* :class:`MixedControl` — prescribe any subset of the six macro strain components (Mandel) and
  the complementary stress components; the unknown strains are Newton unknowns of the RVE
  solve itself (fluctuation system bordered by the macro rows), one pure ``update`` of the
  RVE from its committed state per increment;
* :class:`LoadPhase` / :class:`LoadPath` — piecewise-linear loading programs, and the paths
  :func:`uniaxial_tension`, :func:`unconfined_compression`, :func:`pure_shear`, :func:`hydrostatic` and
  :func:`triaxial` (hydrostatic to the confinement, then axial compression at constant
  lateral stress), compression negative;
* :func:`run_path` — follows a path increment by increment, bisecting increments that fail and
  stopping (with the reason recorded) when one cannot be solved, as past a snap-back.

Units: strains (–), stresses MPa, Mandel order (11, 22, 33, 23, 13, 12) with √2 on shears.
Does not own the RVE (``hcg_fe2.rve.solver``) or the file outputs (``hcg_fe2.rve.run``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.errors import InputError, require_positive


def _axis(axis) -> int:
    if isinstance(axis, str):
        names = {"x": 0, "y": 1, "z": 2, "1": 0, "2": 1, "3": 2}
        if axis.lower() not in names:
            raise InputError(f"axis = {axis!r} must be one of x, y, z (or 0, 1, 2)")
        return names[axis.lower()]
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or not 0 <= axis <= 2:
        raise InputError(f"axis = {axis!r} must be 0, 1 or 2 (x, y, z)")
    return int(axis)


@dataclass
class MixedTarget:
    """Target of one increment under mixed control.

    Attributes:
        strain_mask: (6,) bool; True where the strain is prescribed, False where the stress is.
        strain: (6,) prescribed strains (used where ``strain_mask``).
        stress: (6,) prescribed stresses, MPa (used elsewhere).
    """

    strain_mask: np.ndarray
    strain: np.ndarray
    stress: np.ndarray

    def __post_init__(self):
        self.strain_mask = np.asarray(self.strain_mask, dtype=bool).reshape(6)
        self.strain = np.asarray(self.strain, dtype=np.float64).reshape(6)
        self.stress = np.asarray(self.stress, dtype=np.float64).reshape(6)
        if not (np.all(np.isfinite(self.strain[self.strain_mask]))
                and np.all(np.isfinite(self.stress[~self.strain_mask]))):
            raise InputError("mixed-control targets must be finite")


@dataclass
class MixedResponse:
    """Result of :meth:`MixedControl.solve`.

    Attributes:
        converged: True if the RVE converged and the stress targets are met.
        strain: (6,) macro strain E of the (trial) solution.
        stress: (6,) σ, MPa.
        tangent: (6, 6) dσ/dE of the RVE at the solution, MPa.
        rve_iterations: RVE corrections.
        stress_error: max |σ_u − σ*_u| over the stress-controlled components, MPa.
        rve_status: ``RVEStatus`` of the RVE update.
        reason: why it failed ("" when converged).
        skew_ratio: |skew σ|/|σ| of the solution.
    """

    converged: bool
    strain: np.ndarray
    stress: np.ndarray
    tangent: np.ndarray
    rve_iterations: int
    stress_error: float
    rve_status: object
    reason: str = ""
    skew_ratio: float = 0.0


class MixedControl:
    """Mixed strain/stress control of a :class:`PeriodicRVESolver`.

    The stress-controlled strains are solved for inside the RVE Newton iteration (the
    fluctuation system bordered by the macro rows K_fM, K_Mf, K_MM; see
    ``PeriodicRVESolver.update(stress_control=...)``), so one RVE solve meets both the
    equilibrium and the stress targets. (A nested outer Newton on E_u with the condensed
    tangent C_uu gives the same solution, but the LDPM law makes σ(E) piecewise smooth only,
    with the branch of a few facets depending on the iteration history, and the outer loop then
    stalls at that noise.)

    Args:
        solver: ``PeriodicRVESolver``.
        tolerance: the stress targets are met when max |σ_u − σ*_u| ≤ tolerance · max(σt, |σ|)
            (sets ``solver.options.stress_tolerance``).
    """

    def __init__(self, solver, tolerance: float | None = None):
        self.solver = solver
        if tolerance is not None:
            solver.options.stress_tolerance = require_positive("tolerance", tolerance)

    def solve(self, target: MixedTarget) -> MixedResponse:
        """Find E with E_p = E*_p and σ_u(E) = σ*_u from the committed state (nothing committed).

        On success the solver's trial state is the solution: call ``solver.advance()``.
        """
        s = self.solver
        u = ~target.strain_mask
        e = s.committed.macro_strain.copy()
        e[target.strain_mask] = target.strain[target.strain_mask]
        r = s.update(e, stress_control=(u, target.stress) if np.any(u) else None)
        err = float(np.max(np.abs(r.stress[u] - target.stress[u]))) if np.any(u) else 0.0
        return MixedResponse(r.converged, r.strain, r.stress, r.tangent, r.status.iterations, err, r.status,
                             "" if r.converged else f"RVE did not converge: {r.status.reason}", r.skew_ratio)


# ----------------------------------------------------------------------------------------------
# loading paths
# ----------------------------------------------------------------------------------------------

@dataclass
class LoadPhase:
    """A linear segment of a loading program.

    Within the phase, increment j of n has λ = j/n. Strain-controlled components go from their
    value E0 at the start of the phase to ``E0 + λ·strain`` (``relative``) or to
    ``E0 + λ·(strain − E0)``; stress-controlled ones from σ0 to ``σ0 + λ·(stress − σ0)``.

    Attributes:
        name: label recorded in the history.
        increments: n ≥ 1.
        strain_mask: (6,) bool, True = strain prescribed.
        strain: (6,) strain change (relative) or end value, used where ``strain_mask``.
        stress: (6,) end stresses, MPa, used elsewhere.
        relative: see above.
    """

    name: str
    increments: int
    strain_mask: np.ndarray
    strain: np.ndarray
    stress: np.ndarray
    relative: bool = True

    def __post_init__(self):
        if isinstance(self.increments, bool) or not isinstance(self.increments, (int, np.integer)) \
                or self.increments < 1:
            raise InputError(f"phase {self.name!r}: increments = {self.increments!r} must be an integer >= 1")
        self.strain_mask = np.asarray(self.strain_mask, dtype=bool).reshape(6)
        self.strain = np.asarray(self.strain, dtype=np.float64).reshape(6)
        self.stress = np.asarray(self.stress, dtype=np.float64).reshape(6)

    def target(self, lam: float, strain0, stress0) -> MixedTarget:
        """Target at λ ∈ [0, 1] given the strain and stress at the start of the phase."""
        e = self.strain_mask
        strain = strain0 + lam * (self.strain if self.relative else self.strain - strain0)
        stress = stress0 + lam * (self.stress - stress0)
        return MixedTarget(e, np.where(e, strain, 0.0), np.where(e, 0.0, stress))


@dataclass
class LoadPath:
    """A named loading program: phases run one after the other.

    Attributes:
        name: e.g. "uniaxial_tension".
        phases: list of :class:`LoadPhase`.
        monitor: Mandel component whose stress–strain curve is plotted and used to detect the
            peak (the loading axis).
    """

    name: str
    phases: list
    monitor: int = 0

    @property
    def increments(self) -> int:
        return int(sum(p.increments for p in self.phases))


def _mask(*strained) -> np.ndarray:
    m = np.zeros(6, dtype=bool)
    m[list(strained)] = True
    return m


def uniaxial_tension(max_strain: float, increments: int, axis=0) -> LoadPath:
    """ε̄_aa = λ max_strain, all other stresses 0 (docs/hcg_calibration.md, 'Loading histories')."""
    a = _axis(axis)
    d = np.zeros(6)
    d[a] = require_positive("max_strain", max_strain)
    return LoadPath("uniaxial_tension", [LoadPhase("tension", increments, _mask(a), d, np.zeros(6))], a)


def unconfined_compression(max_strain: float, increments: int, axis=0) -> LoadPath:
    """ε̄_aa = −λ max_strain, all other stresses 0 (k = 2); ``max_strain`` > 0 is a magnitude."""
    a = _axis(axis)
    d = np.zeros(6)
    d[a] = -require_positive("max_strain", max_strain)
    return LoadPath("unconfined_compression",
                    [LoadPhase("compression", increments, _mask(a), d, np.zeros(6))], a)


def pure_shear(max_strain: float, increments: int, plane: str = "xy") -> LoadPath:
    """Shear strain ε̄_ab = λ max_strain (tensor component; Mandel E = √2 ε̄_ab) in the plane
    ``plane`` (xy, yz or xz), all other stresses 0. Monitored: the Mandel component √2 σ̄_ab."""
    comps = {"yz": 3, "zy": 3, "xz": 4, "zx": 4, "xy": 5, "yx": 5}
    if not isinstance(plane, str) or plane.lower() not in comps:
        raise InputError(f"plane = {plane!r} must be one of xy, yz, xz")
    k = comps[plane.lower()]
    d = np.zeros(6)
    d[k] = np.sqrt(2.0) * require_positive("max_strain", max_strain)
    return LoadPath("pure_shear", [LoadPhase("shear", increments, _mask(k), d, np.zeros(6))], k)


def hydrostatic(increments: int, max_pressure: float | None = None,
                max_strain: float | None = None) -> LoadPath:
    """Hydrostatic compression, by stress or by strain (give exactly one).

    * ``max_pressure`` p (MPa, > 0): σ̄11 = σ̄22 = σ̄33 = −λ p, shear stresses 0 (all stresses
      controlled);
    * ``max_strain`` ε (> 0): Ē11 = Ē22 = Ē33 = −λ ε, shear stresses 0.
    """
    if (max_pressure is None) == (max_strain is None):
        raise InputError("hydrostatic path: give exactly one of max_pressure (MPa) or max_strain")
    if max_pressure is not None:
        p = require_positive("max_pressure", max_pressure, "MPa")
        phase = LoadPhase("hydrostatic", increments, np.zeros(6, bool), np.zeros(6),
                          np.array([-p, -p, -p, 0.0, 0.0, 0.0]))
    else:
        e = require_positive("max_strain", max_strain)
        phase = LoadPhase("hydrostatic", increments, _mask(0, 1, 2), np.array([-e, -e, -e, 0, 0, 0.0]),
                          np.zeros(6))
    return LoadPath("hydrostatic", [phase], 0)


def triaxial(confinement: float, max_axial_strain: float, increments_hydrostatic: int,
             increments_axial: int, axis=0) -> LoadPath:
    """Hydrostatic (stress) path to the confinement p_c, then ε̄_aa decreasing by
    ``max_axial_strain`` while the lateral stresses stay −p_c and the shear stresses 0."""
    a = _axis(axis)
    p = require_positive("confinement", confinement, "MPa")
    d = np.zeros(6)
    d[a] = -require_positive("max_axial_strain", max_axial_strain)
    lateral = np.array([-p, -p, -p, 0.0, 0.0, 0.0])
    return LoadPath("triaxial", [
        LoadPhase("hydrostatic", increments_hydrostatic, np.zeros(6, bool), np.zeros(6), lateral),
        LoadPhase("axial", increments_axial, _mask(a), d, lateral)], a)


PATHS = {"uniaxial_tension": uniaxial_tension, "unconfined_compression": unconfined_compression,
         "pure_shear": pure_shear, "hydrostatic": hydrostatic, "triaxial": triaxial}


# ----------------------------------------------------------------------------------------------
# path driver
# ----------------------------------------------------------------------------------------------

@dataclass
class PathRecord:
    """One converged (committed) increment of a path.

    Attributes:
        increment: running index (1, 2, …; bisected sub-increments count too).
        phase: phase name.
        lam: λ of the phase reached.
        strain, stress: (6,) E and σ (MPa) after the increment.
        rve_iterations: RVE corrections of the increment (all tries).
        substeps, cuts, factorizations: RVE counters of the accepted solve.
        path_cuts: bisections of the path increment.
        wall_time: s.
        dissipated_energy: Σ facet dissipated energy / V, N·mm/mm³ = MPa.
        skew_ratio: |skew σ|/|σ| of the accepted solution.
        rates: convergence-order estimates of the accepted RVE solve (last sub-increment).
        residuals: its residual history.
        corrections: kinds of its corrections ("R", "N", "E").
        approximate: the RVE solve was accepted at stagnation (``RVEStatus.approximate``).
        held_facets: facets held on the compressive branch (``RVEStatus.held_facets``).
        external_work, damping_work, kinetic_energy: explicit method (``RVEStatus``), N·mm.
    """

    increment: int
    phase: str
    lam: float
    strain: np.ndarray
    stress: np.ndarray
    rve_iterations: int
    substeps: int
    cuts: int
    factorizations: int
    path_cuts: int
    wall_time: float
    dissipated_energy: float
    skew_ratio: float
    rates: list = field(default_factory=list)
    residuals: list = field(default_factory=list)
    corrections: str = ""
    approximate: bool = False
    held_facets: int = 0
    external_work: float = 0.0
    damping_work: float = 0.0
    kinetic_energy: float = 0.0


@dataclass
class PathResult:
    """Outcome of :func:`run_path`.

    Attributes:
        path: the :class:`LoadPath`.
        records: committed increments (:class:`PathRecord`).
        completed: True if every phase was completed (or a stop rule ended it early).
        reason: why the path stopped early ("" if completed).
        stopped_by_rule: True if ``stop_after_peak`` ended it.
    """

    path: LoadPath
    records: list
    completed: bool
    reason: str = ""
    stopped_by_rule: bool = False

    def column(self, name: str, component: int | None = None) -> np.ndarray:
        """Array of a record field over the increments (component of strain/stress if given)."""
        vals = [getattr(r, name) for r in self.records]
        if component is not None:
            return np.array([v[component] for v in vals])
        return np.array(vals)


def run_path(solver, path: LoadPath, *, mixed: MixedControl | None = None, max_cuts: int = 4,
             stop_after_peak: float | None = None, callback=None) -> PathResult:
    """Follow a loading path, committing each converged increment.

    Args:
        solver: ``PeriodicRVESolver``.
        path: :class:`LoadPath`.
        mixed: controller (default ``MixedControl(solver)``).
        max_cuts: bisections of a failing path increment before the path stops.
        stop_after_peak: if set (in (0, 1)), stop once the monitored |σ| has fallen below this
            fraction of its peak after the peak.
        callback: called with each :class:`PathRecord`.

    Returns:
        :class:`PathResult`.
    """
    if mixed is None:
        mixed = MixedControl(solver)
    if stop_after_peak is not None and not 0.0 < float(stop_after_peak) < 1.0:
        raise InputError(f"stop_after_peak = {stop_after_peak!r} must lie in (0, 1)")
    records: list = []
    k = 0
    peak = 0.0
    mon = path.monitor
    ve = solver.ops.volume
    for phase in path.phases:
        e0 = solver.committed.macro_strain.copy()
        s0 = solver.committed.stress.copy()
        lam_done = 0.0
        for j in range(1, phase.increments + 1):
            lam_target = j / phase.increments
            cuts = 0
            rve = 0
            t0 = time.perf_counter()
            while lam_done < lam_target - 1e-15:
                dlam = (lam_target - lam_done) / 2 ** cuts
                lam = lam_target if cuts == 0 else lam_done + dlam
                res = mixed.solve(phase.target(lam, e0, s0))
                rve += res.rve_iterations
                if not res.converged:
                    solver.revert()
                    cuts += 1
                    if cuts > max_cuts:
                        return PathResult(path, records, False,
                                          f"phase {phase.name!r}, λ = {lam_done:.6g} → {lam_target:.6g}: no "
                                          f"converged increment after {max_cuts} bisections ({res.reason})")
                    continue
                solver.advance()
                lam_done = lam
                k += 1
                st = res.rve_status
                rec = PathRecord(increment=k, phase=phase.name, lam=lam, strain=res.strain.copy(),
                                 stress=res.stress.copy(), rve_iterations=rve,
                                 substeps=st.substeps, cuts=st.cuts, factorizations=st.factorizations,
                                 path_cuts=cuts, wall_time=time.perf_counter() - t0,
                                 dissipated_energy=solver.committed.dissipated_energy / ve,
                                 skew_ratio=res.skew_ratio, rates=st.rates,
                                 residuals=list(st.residual_history[-1]) if st.residual_history else [],
                                 corrections="".join(st.corrections[-1]) if st.corrections else "",
                                 approximate=st.approximate, held_facets=st.held_facets,
                                 external_work=st.external_work, damping_work=st.damping_work,
                                 kinetic_energy=st.kinetic_energy)
                records.append(rec)
                if callback is not None:
                    callback(rec)
                rve = 0
                t0 = time.perf_counter()
                cuts = max(cuts - 1, 0)
                sm = abs(float(rec.stress[mon]))
                peak = max(peak, sm)
                if stop_after_peak is not None and peak > 0.0 and sm < stop_after_peak * peak:
                    return PathResult(path, records, True, "", True)
    return PathResult(path, records, True)
