# SPDX-License-Identifier: MIT
"""HCG calibration: identify coarse-grained facet parameters from fine-scale RVE responses.

Implements docs/hcg_calibration.md (Lale et al. 2018) on the periodic RVE of ``hcg_fe2.rve``:

* a **loading history** (:class:`History`) is a mixed-control path of the RVE — uniaxial
  tension (k = 1) or unconfined compression (k = 2) — discretized in N_s increments;
* the **fine-scale (FS) targets** are the responses of N_FS FS realizations (seeded particle
  placements) averaged increment by increment; they are computed once
  (:func:`compute_targets`) and can be stored and reused (:meth:`Targets.save`, HDF5);
* the **CG response** for a parameter vector p_CG is the average over N_CG CG realizations
  with the same seeds at every evaluation (common random numbers);
* the **objective** Φ = Σ_k w_k Σ_j ‖σ̄_CG,k(t_j) − σ̄_FS,k(t_j)‖² / S_k² (stresses only,
  w_σ = 1, S_k = the peak |σ| of the FS target of history k) is minimized with
  ``scipy.optimize.least_squares`` (bounded trust-region reflective) over the chosen facet
  parameters — by default p_CG = (σt, σs/σt, ℓt), the setting of the paper for reinforced
  concrete; elastic parameters are never re-identified;
* a history that stops (no equilibrium past a softening peak) is compared over the
  increments both the target and the CG response reached (docs/hcg_calibration.md, 'Targets and objective').

Size rules (docs/hcg_calibration.md, 'Size rules') are checked before any work: the CG RVE has the
FS RVE's size L, and
5·n·da ≤ L (elastic/hardening response independent of the placement). The upper bound L < l_cr
(critical size of the snap-back) is estimated from an FS tension response that softens
smoothly (:func:`critical_size_estimate`, crack-band argument) or, as a rough guide only, from the
facet parameters (:func:`characteristic_length_a_priori`); :func:`coarse_graining_limit` turns
either into the largest admissible n = l_cr/(5·da).

Units: mm, MPa. Stresses are Mandel components (11, 22, 33, 23, 13, 12).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.geometry.periodic import generate_periodic_rve
from hcg_fe2.io.atomic import atomic_path
from hcg_fe2.rve import mixed
from hcg_fe2.rve.mixed import run_path
from hcg_fe2.rve.operators import RVEOperators
from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions

log = logging.getLogger(__name__)

__all__ = ["History", "RVEResponse", "Targets", "CalibrationSetup", "CalibrationResult", "rve_response",
           "average_responses", "compute_targets", "calibrate", "check_size_rules", "characteristic_length_bound",
           "CriticalSize", "critical_size_estimate", "characteristic_length_a_priori", "SizeLimit",
           "coarse_graining_limit", "DEFAULT_PARAMETERS"]

#: Facet parameters identified by default (docs/hcg_calibration.md, 'Loading histories':
#: reinforced-concrete setting).
DEFAULT_PARAMETERS = ("tensile_strength", "shear_tensile_strength_ratio", "tensile_characteristic_length")
#: Loading histories the calibration knows (name → builder in ``hcg_fe2.rve.mixed``).
HISTORY_TYPES = ("uniaxial_tension", "unconfined_compression", "pure_shear")


@dataclass(frozen=True)
class History:
    """One loading history k of the RVE.

    Attributes:
        type: ``"uniaxial_tension"``, ``"unconfined_compression"`` or ``"pure_shear"`` (ε̄12,
            other stresses 0: not a calibration history of the RC setting, used to check a CG
            material on a history it was not fitted to).
        max_strain: magnitude of the controlled strain at the end of the path (–).
        increments: N_s, equal increments of the controlled strain.
        weight: w_k (normalized over the histories by the calibration).
        stop_after_peak: stop the path once |σ| falls below this fraction of its peak (None:
            follow the whole path).
    """

    type: str
    max_strain: float
    increments: int
    weight: float = 1.0
    stop_after_peak: float | None = 0.3

    def __post_init__(self):
        if self.type not in HISTORY_TYPES:
            raise InputError(f"history type = {self.type!r} is unknown; allowed: {', '.join(HISTORY_TYPES)}")
        require_positive("history max_strain", self.max_strain)
        if isinstance(self.increments, bool) or not isinstance(self.increments, int) or self.increments < 1:
            raise InputError(f"history increments = {self.increments!r} must be an integer >= 1")
        require_positive("history weight", self.weight)
        if self.stop_after_peak is not None and not 0.0 < self.stop_after_peak < 1.0:
            raise InputError(f"history stop_after_peak = {self.stop_after_peak!r} must lie in (0, 1) or be None")

    def path(self):
        builder = getattr(mixed, self.type)
        return builder(self.max_strain, self.increments)


@dataclass
class RVEResponse:
    """Response of one RVE (or an average) along a history, at the grid points λ_j = j/N_s.

    Attributes:
        strain: (n, 6) Mandel macro strain at the converged grid points j = 1..n (n ≤ N_s).
        stress: (n, 6) Mandel stress, MPa.
        completed: the whole path was followed (or its stop-after-peak rule ended it).
        reason: why it stopped (empty if completed).
        wall_time: s.
        dissipated_energy: (n,) energy dissipated per unit RVE volume, N·mm/mm³ = MPa.
    """

    strain: np.ndarray
    stress: np.ndarray
    completed: bool
    reason: str = ""
    wall_time: float = 0.0
    dissipated_energy: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n(self) -> int:
        return int(self.stress.shape[0])


def rve_response(mix, material, box_length: float, seed: int, history: History,
                 solver_options: dict | None = None, operators=None) -> RVEResponse:
    """Run one periodic RVE (geometry from ``mix``, ``box_length``, ``seed``) along ``history``.

    ``operators`` may pass a prebuilt ``RVEOperators`` of that geometry (reused across
    parameter evaluations: the geometry does not depend on the facet parameters).
    """
    t0 = time.perf_counter()
    ops = operators if operators is not None else _operators(mix, box_length, seed)
    solver = PeriodicRVESolver(ops, material, SolverOptions.from_dict(dict(solver_options or {})))
    result = run_path(solver, history.path(), stop_after_peak=history.stop_after_peak)
    n_s = history.increments
    strains, stresses, dissipated = [], [], []
    for r in result.records:                       # keep the grid points (bisections add others)
        j = r.lam * n_s
        if abs(j - round(j)) < 1e-9 and round(j) == len(stresses) + 1:
            strains.append(r.strain.copy())
            stresses.append(r.stress.copy())
            dissipated.append(float(r.dissipated_energy))
    return RVEResponse(np.array(strains).reshape(-1, 6), np.array(stresses).reshape(-1, 6),
                       bool(result.completed), "" if result.completed else str(result.reason),
                       time.perf_counter() - t0, np.array(dissipated))


def _operators(mix, box_length, seed):
    return RVEOperators(generate_periodic_rve(mix, float(box_length), int(seed)))


def average_responses(responses) -> RVEResponse:
    """Increment-by-increment average over realizations, on the grid points all of them reached."""
    n = min(r.n for r in responses)
    if n == 0:
        return RVEResponse(np.zeros((0, 6)), np.zeros((0, 6)), False, "a realization converged no increment")
    strain = np.mean([r.strain[:n] for r in responses], axis=0)
    stress = np.mean([r.stress[:n] for r in responses], axis=0)
    dissipated = np.mean([r.dissipated_energy[:n] for r in responses], axis=0)
    reasons = "; ".join(r.reason for r in responses if r.reason)
    return RVEResponse(strain, stress, all(r.completed for r in responses), reasons,
                       float(sum(r.wall_time for r in responses)), dissipated)


@dataclass
class Targets:
    """FS target responses (one averaged :class:`RVEResponse` per history) and their provenance."""

    histories: list
    responses: list
    seeds: list
    parameters: dict
    mix: dict
    box_length: float

    def save(self, path) -> None:
        """HDF5 file (atomic): /history_k/{strain, stress} and the provenance as attributes."""
        import json

        import h5py

        with atomic_path(path) as tmp:
            with h5py.File(tmp, "w") as h5:
                h5.attrs["format"] = "hcg_fe2 HCG targets"
                h5.attrs["seeds"] = json.dumps(self.seeds)
                h5.attrs["parameters"] = json.dumps(self.parameters)
                h5.attrs["mix"] = json.dumps(self.mix)
                h5.attrs["box_length"] = self.box_length
                for k, (h, r) in enumerate(zip(self.histories, self.responses)):
                    g = h5.create_group(f"history_{k}")
                    g.attrs["definition"] = json.dumps(h.__dict__)
                    g.attrs["completed"] = r.completed
                    g.attrs["reason"] = r.reason
                    g["strain"] = r.strain
                    g["stress"] = r.stress
                    g["dissipated_energy"] = r.dissipated_energy

    @classmethod
    def load(cls, path) -> "Targets":
        import json

        import h5py

        with h5py.File(path, "r") as h5:
            if h5.attrs.get("format") != "hcg_fe2 HCG targets":
                raise InputError(f"{path}: not an hcg_fe2 HCG target file")
            histories, responses = [], []
            k = 0
            while f"history_{k}" in h5:
                g = h5[f"history_{k}"]
                histories.append(History(**json.loads(g.attrs["definition"])))
                responses.append(RVEResponse(g["strain"][()], g["stress"][()], bool(g.attrs["completed"]),
                                             str(g.attrs["reason"]), 0.0, g["dissipated_energy"][()]))
                k += 1
            return cls(histories, responses, json.loads(h5.attrs["seeds"]), json.loads(h5.attrs["parameters"]),
                       json.loads(h5.attrs["mix"]), float(h5.attrs["box_length"]))


def characteristic_length_bound(response: RVEResponse, box_length: float) -> float:
    """Lower bound of the macroscopic characteristic length l_ch = E·G_F/f_t² (mm) from a tension response.

    E is the secant modulus of the first increment, f_t the peak σ̄11, and G_F ≥ W·L with W the
    energy dissipated per unit volume at the last increment (a crack through the RVE: energy
    per unit area W·L³/L²). The path stops before the crack is fully open, so G_F — and l_ch —
    are underestimated.
    """
    if response.n == 0 or response.dissipated_energy.size == 0:
        return 0.0
    e_mod = response.stress[0, 0] / response.strain[0, 0]
    f_t = float(np.max(response.stress[:, 0]))
    g_f = float(response.dissipated_energy[-1]) * float(box_length)
    return float(e_mod * g_f / (f_t * f_t)) if f_t > 0.0 else 0.0


@dataclass
class CriticalSize:
    """Estimate of the critical RVE size l_cr from one tension response (docs/hcg_calibration.md,
    'Critical size from a fine-scale response').

    Attributes:
        length: l_cr = L0·(1 − E·s) at the steepest softening interval, mm.
        box_length: L0, the size of the RVE that gave the response, mm.
        young_modulus: E used, MPa.
        slope: s = Δε̄11/Δσ̄11 of the steepest softening interval (< 0 while the branch softens
            without snap-back), 1/MPa.
        stress: mean σ̄11 of that interval, MPa.
        peak_stress: peak σ̄11, MPa.
        intervals: number of softening intervals (Δσ̄11 < 0 after the peak) examined.
    """

    length: float
    box_length: float
    young_modulus: float
    slope: float
    stress: float
    peak_stress: float
    intervals: int


def critical_size_estimate(response: RVEResponse, box_length: float, E: float | None = None) -> CriticalSize:
    """l_cr from a uniaxial tension response of an RVE of size L0 that softened without snap-back.

    Crack band: past the peak ε̄ = σ̄/E + w(σ̄)/L, so the measured s = dε̄/dσ̄ at L0 gives
    w'(σ̄) = L0·(s − 1/E), and an RVE of size L drops vertically (dε̄/dσ̄ = 0) where
    L = −E·w' = L0·(1 − E·s); the smallest such L over the softening branch — where the branch is
    steepest — is l_cr (docs/hcg_calibration.md, 'Critical size from a fine-scale response').
    s is the secant slope between consecutive converged increments after the peak, so l_cr is
    resolved to about the stress drop of one increment (exact for linear softening; for
    exponential softening the first interval over-estimates l_cr by about Δσ/(2 f_t)).

    Args:
        response: tension :class:`RVEResponse` (σ̄11, ε̄11 are used).
        box_length: L0, mm.
        E: macroscopic Young modulus, MPa (default: the secant σ̄11/ε̄11 of the first increment).

    Raises:
        InputError: no softening interval after the peak (follow the path further).
    """
    l0 = require_positive("box_length (L0)", box_length, "mm")
    if response.n < 2:
        raise InputError(f"critical_size_estimate needs a tension response with a softening branch; got {response.n} "
                         "increment(s)")
    sig, eps = response.stress[:, 0], response.strain[:, 0]
    e_mod = float(sig[0] / eps[0]) if E is None else require_positive("E (macroscopic Young modulus)", E, "MPa")
    j_peak = int(np.argmax(sig))
    d_sig, d_eps = np.diff(sig[j_peak:]), np.diff(eps[j_peak:])
    soft = d_sig < 0.0
    if not np.any(soft):
        raise InputError(f"critical_size_estimate: the tension response has no softening increment after its peak "
                         f"(increment {j_peak + 1} of {response.n}); follow the path further past the peak")
    s = d_eps[soft] / d_sig[soft]
    lengths = l0 * (1.0 - e_mod * s)
    k = int(np.argmin(lengths))
    mid = 0.5 * (sig[j_peak:-1] + sig[j_peak + 1:])[soft]
    return CriticalSize(float(lengths[k]), l0, e_mod, float(s[k]), float(mid[k]), float(sig[j_peak]),
                        int(np.count_nonzero(soft)))


def characteristic_length_a_priori(material) -> float:
    """Rough guide only: l_ch = E·G_t/σt² (mm) from the facet parameters, with E the
    isotropic-lattice Young modulus and G_t, σt the meso-scale (facet) fracture energy and
    strength; equals ℓt·E/(2·E0). The macroscopic G_F and f_t of an RVE differ from the facet
    values (crack tortuosity, shear), so this is an order of magnitude, not a bound
    (docs/hcg_calibration.md, 'Size rules')."""
    return float(material.macroscopic_young_modulus * material.fracture_energy / material.tensile_strength ** 2)


@dataclass
class SizeLimit:
    """The size rules 5·n·da ≤ L < l_cr for one mix (docs/hcg_calibration.md, 'Size rules').

    Attributes:
        critical_size: l_cr used, mm.
        source: where l_cr comes from (text).
        rough: l_cr is the a-priori guide l_ch of the facet parameters, not a measurement.
        max_aggregate_diameter: da of the FS mix, mm.
        max_factor: largest admissible coarsening factor n = l_cr/(5·da).
        factor: the n asked about (None: none).
        min_box_length: 5·n·da for that n, mm (None without n).
        admissible: some L satisfies 5·n·da ≤ L < l_cr (True without n).
        message: the refusal (or, for a rough estimate, the warning) text; empty if admissible.
    """

    critical_size: float
    source: str
    rough: bool
    max_aggregate_diameter: float
    max_factor: float
    factor: float | None
    min_box_length: float | None
    admissible: bool
    message: str

    def require(self) -> None:
        """Raise InputError with :attr:`message` unless admissible."""
        if not self.admissible:
            raise InputError(self.message)


def coarse_graining_limit(fine_mix, material, factor: float | None = None, *, response: RVEResponse | None = None,
                          box_length: float | None = None, critical_size: float | None = None) -> SizeLimit:
    """Largest admissible coarsening factor n = l_cr/(5·da) for a mix and material, and whether
    ``factor`` is admissible (some L with 5·n·da ≤ L < l_cr exists).

    l_cr comes from, in this order: ``response`` (an FS uniaxial tension response of an RVE of
    size ``box_length`` that did not snap back, :func:`critical_size_estimate`), ``critical_size``
    (mm, e.g. a previous estimate), or the a-priori guide l_ch of the facet parameters
    (:func:`characteristic_length_a_priori`; flagged ``rough``: for exponential softening
    l_cr ≈ l_ch, but the macroscopic l_ch of LDPM can differ a lot from the facet value).
    """
    da = float(fine_mix.max_aggregate_diameter)
    if response is not None:
        if box_length is None:
            raise InputError("coarse_graining_limit: a response needs its box_length (mm)")
        est = critical_size_estimate(response, box_length)
        l_cr, rough = est.length, False
        source = (f"l_cr ≈ {l_cr:.4g} mm from the FS tension response at L0 = {est.box_length:g} mm "
                  f"(steepest softening at σ̄11 = {est.stress:.3g} MPa)")
    elif critical_size is not None:
        l_cr, rough = require_positive("critical_size (l_cr)", critical_size, "mm"), False
        source = f"l_cr ≈ {l_cr:.4g} mm (given)"
    else:
        l_cr, rough = characteristic_length_a_priori(material), True
        source = (f"l_cr ≈ l_ch = E·G_t/σt² = {l_cr:.4g} mm from the facet parameters (rough a-priori guide, "
                  "not a measurement)")
    n_max = l_cr / (5.0 * da)
    n = None if factor is None else require_range("coarse_graining_factor (n)", factor, 1.0, 20.0)
    need = None if n is None else 5.0 * n * da
    ok = n is None or need < l_cr
    msg = "" if ok else (
        f"coarse_graining_factor n = {n:g} for mix {fine_mix.name} (da = {da:g} mm) needs L ≥ 5·n·da = {need:g} mm, "
        f"but {source}: no RVE size satisfies 5·n·da ≤ L < l_cr; the largest admissible n is l_cr/(5·da) = "
        f"{n_max:.3g}")
    return SizeLimit(float(l_cr), source, rough, da, float(n_max), n, need, bool(ok), msg)


def compute_targets(mix, material, box_length: float, seeds, histories, solver_options=None) -> Targets:
    """FS targets: every history on every FS realization, averaged (docs/hcg_calibration.md,
    'Targets and objective').

    Refuses (InputError) an RVE whose FS tension response cannot be followed past the peak —
    the snap-back of an RVE at or above the critical size l_cr (docs/hcg_calibration.md, 'Size
    rules', rule 3).
    """
    responses = []
    ops = {s: _operators(mix, box_length, s) for s in seeds}
    for h in histories:
        rs = [rve_response(mix, material, box_length, s, h, solver_options, ops[s]) for s in seeds]
        if h.type == "uniaxial_tension":
            for s, r in zip(seeds, rs):
                if not r.completed:
                    raise InputError(
                        f"the fine-scale tension response of RVE seed {s} (L = {box_length:g} mm) cannot be "
                        f"followed past increment {r.n} of {h.increments} ({r.reason}): a snap-back means "
                        f"L ≥ l_cr, the critical RVE size (docs/hcg_calibration.md, 'Size rules'); l_ch ≥ "
                        f"{characteristic_length_bound(r, box_length):.3g} mm from the converged part. Use a "
                        "smaller box_length (and so a smaller coarse_graining_factor) or smaller increments")
        avg = average_responses(rs)
        log.info("FS target %s: %d/%d increments, peak |σ| %.3f MPa (%.1f s, %d realizations)", h.type, avg.n,
                 h.increments, _peak(avg), avg.wall_time, len(seeds))
        if h.type == "uniaxial_tension":
            _log_critical_size(avg, mix, box_length)
        responses.append(avg)
    return Targets(list(histories), responses, [int(s) for s in seeds], material.to_dict(), mix.to_dict(),
                   float(box_length))


def _log_critical_size(target: RVEResponse, mix, box_length) -> None:
    try:
        est = critical_size_estimate(target, box_length)
    except InputError as exc:
        log.info("critical size: not estimated (%s)", exc)
        return
    log.info("critical size from the FS tension target: l_cr ≈ %.4g mm (L0 = %g mm), so n ≤ l_cr/(5·da) = %.3g",
             est.length, box_length, est.length / (5.0 * mix.max_aggregate_diameter))


def _peak(r: RVEResponse) -> float:
    return float(np.max(np.abs(r.stress))) if r.n else 0.0


def check_size_rules(fine_mix, factor: float, box_length: float) -> None:
    """docs/hcg_calibration.md, 'Size rules': the CG RVE has the FS size L and 5·n·da ≤ L (raises
    InputError)."""
    da = float(fine_mix.max_aggregate_diameter)
    n = float(factor)
    if not 5.0 * n * da <= float(box_length) * (1.0 + 1e-12):
        raise InputError(f"coarse_graining_factor n = {n:g} is too large for box_length L = {box_length:g} mm: "
                         f"the CG RVE needs L ≥ 5·n·da = {5 * n * da:g} mm (da = {da:g} mm), i.e. n ≤ "
                         f"{box_length / (5 * da):.3g}")


@dataclass
class CalibrationSetup:
    """What to calibrate.

    Attributes:
        fine_mix: FS ``MixDesign``; the CG mix is ``fine_mix.coarsened(coarse_graining_factor)``.
        fine_material: FS ``FacetMaterial`` (also the starting point and the fixed parameters).
        coarse_graining_factor: n ≥ 1.
        box_length: L of both RVEs, mm.
        histories: list of :class:`History`.
        fs_seeds: FS realizations (N_FS = 2 in the paper).
        cg_seeds: CG realizations (N_CG = 3), the same at every evaluation.
        parameters: names of the ``FacetMaterial`` fields identified.
        bounds: {name: (low, high)}; default (0.3, 3) × the FS value.
        initial: {name: value}; default the FS value.
        solver_options: RVE ``SolverOptions`` fields.
        max_evaluations: cap on the optimizer's objective evaluations (``least_squares``
            max_nfev; the finite-difference Jacobian evaluations come on top).
        diff_step: relative step of the finite-difference Jacobian. The RVE response moves in
            small jumps as facets cross branches, so the step must be much larger than
            round-off (a few per cent).
        parameter_tolerance: stop when a step changes the parameters by less than this
            fraction (``least_squares`` xtol).
    """

    fine_mix: object
    fine_material: object
    coarse_graining_factor: float
    box_length: float
    histories: list
    fs_seeds: tuple = (1, 2)
    cg_seeds: tuple = (11, 12, 13)
    parameters: tuple = DEFAULT_PARAMETERS
    bounds: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)
    solver_options: dict = field(default_factory=dict)
    max_evaluations: int = 60
    diff_step: float = 0.02
    parameter_tolerance: float = 1e-6

    def __post_init__(self):
        if not self.histories:
            raise InputError("calibration needs at least one loading history")
        allowed = self.fine_material.field_names()
        for p in self.parameters:
            if p not in allowed:
                raise InputError(f"calibration parameter {p!r} is not a FacetMaterial field; allowed: {', '.join(allowed)}")
            if p in ("normal_modulus", "shear_normal_coupling", "density"):
                raise InputError(f"calibration parameter {p!r}: elastic parameters are not re-identified "
                                 "(docs/hcg_calibration.md, 'Coarse-grained mix')")
        for name in list(self.bounds) + list(self.initial):
            if name not in self.parameters:
                raise InputError(f"bounds/initial name {name!r} is not among the calibrated parameters "
                                 f"{', '.join(self.parameters)}")
        for name, (lo, hi) in self.bounds.items():
            if not 0.0 < float(lo) < float(hi):
                raise InputError(f"bounds[{name!r}] = ({lo}, {hi}) must satisfy 0 < low < high")
        if not self.fs_seeds or not self.cg_seeds:
            raise InputError("fs_seeds and cg_seeds must each list at least one seed")
        if not 1e-15 < float(self.parameter_tolerance) < 0.1:
            raise InputError(f"parameter_tolerance = {self.parameter_tolerance!r} must lie in (1e-15, 0.1)")
        if not 1e-6 <= float(self.diff_step) <= 0.2:
            raise InputError(f"diff_step = {self.diff_step!r} must lie in [1e-6, 0.2]")
        if self.max_evaluations < 1:
            raise InputError(f"max_evaluations = {self.max_evaluations!r} must be >= 1")
        check_size_rules(self.fine_mix, self.coarse_graining_factor, self.box_length)
        self.coarse_mix = self.fine_mix.coarsened(self.coarse_graining_factor)

    def bounds_of(self, name: str) -> tuple:
        v = float(getattr(self.fine_material, name))
        lo, hi = self.bounds.get(name, (0.3 * v, 3.0 * v))
        return float(lo), float(hi)

    def start(self) -> np.ndarray:
        x = []
        for p in self.parameters:
            lo, hi = self.bounds_of(p)
            v = float(self.initial.get(p, getattr(self.fine_material, p)))
            if not lo <= v <= hi:
                raise InputError(f"initial {p} = {v:g} lies outside its bounds [{lo:g}, {hi:g}]")
            x.append(v)
        return np.array(x)


@dataclass
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Attributes:
        parameters: {name: identified value}.
        material: the CG ``FacetMaterial`` (FS material with the identified values).
        objective: Φ at the optimum; initial_objective: Φ at the start.
        iterations: one dict per objective evaluation (x, Φ, wall time).
        cg_responses: the averaged CG responses at the optimum, per history.
        start_responses: the same at the starting parameters.
        targets: the FS :class:`Targets`.
        optimizer_status, optimizer_message: from ``least_squares``.
        wall_time: s.
    """

    parameters: dict
    material: object
    objective: float
    initial_objective: float
    iterations: list
    cg_responses: list
    start_responses: list
    targets: Targets
    optimizer_status: int
    optimizer_message: str
    wall_time: float


class _Objective:
    """Stacked residual r(x) with Φ = ‖r‖², and the CG responses of the last evaluation."""

    def __init__(self, setup: CalibrationSetup, targets: Targets, on_evaluation=None):
        self.setup, self.targets, self.on_evaluation = setup, targets, on_evaluation
        self.ops = {s: _operators(setup.coarse_mix, setup.box_length, s) for s in setup.cg_seeds}
        weights = np.array([h.weight for h in setup.histories], float)
        self.weights = weights / weights.sum()
        self.scales = [max(_peak(t), 1e-12) for t in targets.responses]
        self.log: list = []
        self.cache: dict = {}

    def material(self, x):
        return self.setup.fine_material.replace(**{p: float(v) for p, v in zip(self.setup.parameters, x)})

    def responses(self, x) -> list:
        """Averaged CG responses per history at parameters x (the last x is cached)."""
        key = tuple(np.asarray(x, float).tolist())
        self.last_was_cached = key in self.cache
        if not self.last_was_cached:
            mat = self.material(x)
            self.cache = {key: [average_responses([rve_response(self.setup.coarse_mix, mat, self.setup.box_length, s, h,
                                                                self.setup.solver_options, self.ops[s])
                                                   for s in self.setup.cg_seeds])
                                for h in self.setup.histories]}
        return self.cache[key]

    def __call__(self, x) -> np.ndarray:
        t0 = time.perf_counter()
        parts = []
        for k, (cg, fs) in enumerate(zip(self.responses(x), self.targets.responses)):
            n = min(cg.n, fs.n)                   # common converged part
            r = np.zeros((fs.n, 6))
            r[:n] = (cg.stress[:n] - fs.stress[:n]) / self.scales[k]
            parts.append(np.sqrt(self.weights[k]) * r.ravel())
        res = np.concatenate(parts)
        phi = float(res @ res)
        if self.last_was_cached:         # the optimizer asked again for the last point
            return res
        self.log.append({"x": [float(v) for v in x], "objective": phi, "wall_time_s": time.perf_counter() - t0})
        log.debug("CG evaluation %d: %s → Φ = %.4e", len(self.log),
                  ", ".join(f"{p} = {v:.5g}" for p, v in zip(self.setup.parameters, x)), phi)
        if self.on_evaluation is not None:
            self.on_evaluation(len(self.log), self.log[-1])
        return res


def calibrate(setup: CalibrationSetup, targets: Targets | None = None, on_evaluation=None) -> CalibrationResult:
    """Identify the CG parameters (nonlinear least squares, bounded; docs/hcg_calibration.md,
    'Targets and objective').

    Args:
        setup: :class:`CalibrationSetup` (validated on construction).
        targets: precomputed FS targets (must match the setup's histories); computed if None.
        on_evaluation: ``on_evaluation(k, entry)`` after the k-th (1-based) new objective
            evaluation; ``entry`` = {x, objective, wall_time_s} (the item of ``iterations``).
    """
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    if targets is None:
        targets = compute_targets(setup.fine_mix, setup.fine_material, setup.box_length, setup.fs_seeds,
                                  setup.histories, setup.solver_options)
    elif [h.__dict__ for h in targets.histories] != [h.__dict__ for h in setup.histories]:
        raise InputError("the FS targets were computed for other loading histories than the setup's")
    for h, t in zip(setup.histories, targets.responses):
        if t.n == 0:
            raise InputError(f"the FS target of history {h.type!r} has no converged increment")
    obj = _Objective(setup, targets, on_evaluation)
    x0 = setup.start()
    lo = np.array([setup.bounds_of(p)[0] for p in setup.parameters])
    hi = np.array([setup.bounds_of(p)[1] for p in setup.parameters])
    r0 = obj(x0)
    start = obj.responses(x0)
    sol = least_squares(obj, x0, bounds=(lo, hi), x_scale=np.abs(x0), diff_step=setup.diff_step,
                        xtol=setup.parameter_tolerance, max_nfev=setup.max_evaluations, method="trf")
    best = sol.x
    material = obj.material(best)
    cg = obj.responses(best)
    res = obj(best)
    return CalibrationResult(parameters={p: float(v) for p, v in zip(setup.parameters, best)}, material=material,
                             objective=float(res @ res), initial_objective=float(r0 @ r0), iterations=obj.log,
                             cg_responses=cg, start_responses=start, targets=targets, optimizer_status=int(sol.status),
                             optimizer_message=str(sol.message), wall_time=time.perf_counter() - t0)
