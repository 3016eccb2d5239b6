# SPDX-License-Identifier: MIT
"""The periodic LDPM RVE: implicit equilibrium, homogenized stress and tangent, trial/commit state.

Owns :class:`PeriodicRVESolver` (the per-Gauss-point contract of docs/homogenization.md, 'Per-point
contract'), its options, state, status and response records:

* ``update(E_new)`` is a pure function of (E_new, committed state): it never writes the
  committed state and returns σ (6, Mandel, symmetrized; the skew part is reported), the
  consistent tangent C (6 × 6, static condensation, docs/homogenization.md, 'Condensed tangent'), a
  status record and the trial state;
  ``advance()`` commits the trial of the last successful update, ``revert()`` drops it.
  ``update(E, stress_control=(mask, σ*))`` solves for the stress-controlled strains too
  (fluctuation system bordered by the macro rows), which is what mixed control uses.
* Equilibrium ``r(q; E) = Σ A ℓ Gᵀ t(ε(q, E), ε_V(q, E); hⁿ) = 0`` (docs/homogenization.md, 'The
RVE problem') is solved with the
  consistent tangent (including ∂σ/∂ε_V · ∂ε_V/∂q) by Newton with a backtracking line search,
  preceded by Anderson-accelerated iterations that reuse the committed factorization (or the
  elastic one, shared by all RVEs of the geometry), and with elastic iterations as the
  fallback; facets are always re-integrated from the committed history
  (``hcg_fe2.rve.facet_update`` splits increments at ε_N = 0 and holds facets that toggle
  across a jump of the law).
* Increments are split automatically: by ``max_strain_increment`` up front, and by bisection
  whenever a sub-increment does not converge (sub-states are committed locally, never to the
  solver's committed state). When even the smallest sub-increment fails, the response carries
  ``status.converged = False`` and a reason instead of a wrong answer.

Units: mm, N, MPa; macro strain/stress in Mandel order (11, 22, 33, 23, 13, 12) with √2 on the
shear components. Does not own the geometry operators (``hcg_fe2.rve.operators``), batching
(``hcg_fe2.rve.batch``) or loading paths (``hcg_fe2.rve.mixed``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from hcg_fe2.config import options_from_table
from hcg_fe2.errors import InputError, require_choice, require_positive
from hcg_fe2.ldpm.facet_law import FacetState
from hcg_fe2.ldpm.mandel import mandel_from_tensor
from hcg_fe2.ldpm.material import FacetMaterial
from hcg_fe2.rve.explicit import ExplicitIncrement
from hcg_fe2.rve.facet_update import _subset, branch_jump, update_rve_facets
from hcg_fe2.rve.linear_solvers import make_factorization
from hcg_fe2.rve.operators import RVEOperators

#: The last Newton factorization is reused for the condensed tangent if the converged K_ff
#: differs from the factorized one by at most this fraction of max |K_ij| (the error of C is then
#: of the same relative order); otherwise K_ff is refactorized at convergence.
TANGENT_REUSE_TOLERANCE = 1e-8

#: A state is elastic (C = C_el, modes = elastic modes) if every facet tangent equals the elastic
#: one to this fraction of E0 (round-off of the tensile-branch formula).
ELASTIC_TOLERANCE = 1e-10

#: A kind of iteration stagnates if its last STALL_WINDOW residuals are all above half the best
#: residual before them: Newton/reuse iterations then fall back to elastic ones, elastic ones
#: give up (and the increment is bisected).
STALL_WINDOW = 8
#: Method "auto": the first elastic iterations of a sub-increment switch to Newton when the
#: residual fell by less than ELASTIC_SLOW_CONTRACTION per iteration over the last
#: ELASTIC_WINDOW iterations, or stagnates.
ELASTIC_WINDOW = 5
ELASTIC_SLOW_CONTRACTION = 0.7

#: A facet that leaves the compressive branch and comes back this many times during the
#: iterations of one sub-increment is held on it (see ``facet_update.update_rve_facets``).
HOLD_AFTER_TOGGLES = 2

#: ... provided the law jumps there by more than this fraction of σt (elastic facets do not).
HOLD_JUMP_TOLERANCE = 1e-6

#: After a bisection, the sub-increment is doubled again (up to its initial size) once this many
#: successive sub-increments have converged: a hard spot of the path (a facet reaching its peak,
#: a snap of the law) needs small steps, the path after it usually does not.
REGROW_AFTER = 2

#: Methods of :class:`SolverOptions`.
METHODS = ("auto", "newton", "initial_stiffness", "explicit")


@dataclass
class SolverOptions:
    """Options of :class:`PeriodicRVESolver`.

    Attributes:
        method: ``"newton"`` — consistent-tangent Newton from the first iteration (elastic
            iterations if a Newton direction finds no descent, see ``_equilibrate``);
            ``"initial_stiffness"`` — Anderson-accelerated iterations with the elastic
            factorization (one per geometry and material, shared by all RVEs), then one
            factorization at convergence for the tangent (none if the state is elastic);
            ``"auto"`` (default) — the same with the factorization of the committed tangent
            (elastic while the committed state is elastic), switching to Newton when the
            iterations contract by less than ``contraction`` (and, like ``"newton"``, to
            elastic iterations if Newton finds no descent; with ``newton_retry`` a
            sub-increment that fails this way is solved once more with Newton from its
            predictor before it is bisected);
            ``"explicit"`` — damped pseudo-dynamics of the fluctuations over each increment
            (``hcg_fe2.rve.explicit``): stresses only (needs ``compute_tangent = false``), a
            fixed cost per increment, and it passes snap-backs of the static path at the peak.
        tolerance: convergence when ‖r‖ ≤ tolerance · ‖Σ A ℓ |G|ᵀ|t|‖ (moments scaled by the
            mean edge length), i.e. relative to the magnitude of the balanced facet forces.
        max_iterations: corrections per (sub-)increment (all kinds together).
        contraction: ``"auto"`` switches to Newton when ‖r_k+1‖ > contraction · ‖r_k‖ in two
            successive reuse iterations (or the residual grows above the predictor's).
        anderson_depth: depth of the Anderson mixing of the reuse iterations (0: plain).
        line_search: backtracking (Armijo on ‖r‖) for the Newton corrections.
        max_line_search: halvings of a Newton correction.
        max_cuts: bisections of a failing increment (the smallest sub-increment is
            ``2^-max_cuts`` of it); after ``REGROW_AFTER`` converged sub-increments the
            sub-increment is doubled again, up to its initial size.
        stress_tolerance: under stress control, |σ_i − σ*_i| ≤ stress_tolerance · max(σt, |σ|)
            is required as well.
        stagnation_tolerance: if the elastic iterations stagnate while the homogenized stress
            of the last iterates varies by at most this fraction of max(|σ|, σt), the best
            iterate is accepted and the status flagged ``approximate`` (a last resort: the LDPM
            law jumps where a facet that slid in compression re-enters the tensile branch, and
            facets toggling across such jumps are normally held, see ``HOLD_AFTER_TOGGLES``);
            None: such increments fail (and are bisected).
        max_strain_increment: if set, increments with max |ΔE_i| above it are split up front
            into equal sub-increments (–).
        compute_tangent: compute the condensed tangent (else C = the committed one, and the
            trial keeps no modes).
        keep_factorization: keep the factorization of the converged tangent in the state and
            use it as the iteration matrix of the next increment (memory: L + U of K_ff per
            RVE); otherwise an increment from a damaged state starts with consistent-tangent
            (Newton) corrections, one factorization each, and from an elastic state with the
            shared elastic factorization.
        newton_retry: method ``"auto"``: a sub-increment that began with the reused or
            elastic factorization and failed is solved once more with Newton from its
            predictor before it is bisected (off by default: past the peak the retry can land
            on another equilibrium than the bisected path, which changes the responses the CG
            calibration fits).
        backend: sparse LU backend, ``"auto"`` (MUMPS if petsc4py has it, else SuperLU),
            ``"superlu"`` or ``"mumps"``.
        explicit_strain_per_period: ``"explicit"`` only: loading rate, the largest change of a
            macro strain component per period 2π/ω₁ of the lowest shear wave of the cell
            (smaller is closer to static; an increment takes at least one period).
        damping_ratio: ``"explicit"`` only: ξ of the mass-proportional damping c = 2 ξ ω₁.
        time_step_safety: ``"explicit"`` only: Δt = safety · 2/ω_max (Gershgorin), in (0, 1].
    """

    method: str = "auto"
    tolerance: float = 1e-10
    max_iterations: int = 100
    contraction: float = 0.5
    anderson_depth: int = 5
    line_search: bool = True
    max_line_search: int = 6
    max_cuts: int = 6
    stress_tolerance: float = 1e-7
    stagnation_tolerance: float | None = 1e-5
    max_strain_increment: float | None = None
    compute_tangent: bool = True
    keep_factorization: bool = True
    newton_retry: bool = False
    backend: str = "auto"
    explicit_strain_per_period: float = 1e-5
    damping_ratio: float = 1.0
    time_step_safety: float = 0.8

    def __post_init__(self):
        require_choice("method", self.method, METHODS)
        require_choice("backend", self.backend, ("auto", "superlu", "mumps"))
        require_positive("tolerance", self.tolerance)
        require_positive("stress_tolerance", self.stress_tolerance)
        for name in ("max_iterations", "max_line_search", "max_cuts", "anderson_depth"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InputError(f"{name} = {v!r} must be an integer >= 0")
        if self.max_iterations < 1:
            raise InputError(f"max_iterations = {self.max_iterations!r} must be >= 1")
        if not 0.0 < float(self.contraction) < 1.0:
            raise InputError(f"contraction = {self.contraction!r} must lie in (0, 1)")
        if self.max_strain_increment is not None:
            require_positive("max_strain_increment", self.max_strain_increment)
        if self.stagnation_tolerance is not None:
            require_positive("stagnation_tolerance", self.stagnation_tolerance)
        require_positive("explicit_strain_per_period", self.explicit_strain_per_period)
        require_positive("damping_ratio", self.damping_ratio)
        if not 0.0 < float(self.time_step_safety) <= 1.0:
            raise InputError(f"time_step_safety = {self.time_step_safety!r} must lie in (0, 1]")
        if self.method == "explicit" and self.compute_tangent:
            raise InputError("method = 'explicit' gives stresses only: set compute_tangent = false")

    @classmethod
    def from_dict(cls, values: dict) -> "SolverOptions":
        """Build from a mapping of field names (unknown keys raise InputError)."""
        return options_from_table(cls, values, "RVE solver options")


def _copy_optional(target, source):
    """``source`` copied into ``target`` in place where possible (either may be None)."""
    if source is None:
        return None
    if target is None or target.shape != source.shape:
        return source.copy()
    np.copyto(target, source)
    return target


@dataclass
class RVEState:
    """Mechanical state of one RVE (committed or trial).

    Attributes:
        macro_strain: (6,) E, Mandel.
        q: (6 N,) fluctuation DOFs (w, φ) per master particle, mm / rad.
        facets: ``FacetState`` of all facets (strain, stress, history, energies).
        stress: (6,) σ = Mandel(sym σ), MPa.
        stress_full: (3, 3) full σ_ij = (1/V) Σ A ℓ t_i n_j, MPa (skew part ≈ 0 at equilibrium).
        tangent: (6, 6) consistent tangent dσ/dE, MPa (row-major, σ_i = C_ij E_j).
        modes: (6 N, 6) dq/dE at this state (predictor of the next increment), or None.
        factorization: LU of K_ff at this state (iteration matrix), or None (use elastic).
        elastic: True if every facet is on its elastic branch (D = D_el, ∂σ/∂ε_V = 0).
        substeps: sub-increments the state was reached in (from the committed state).
        k_mf: (6, 6 N) K_Mf = ∂(Vσ)/∂q at this state (bordered mixed-control corrections).
        velocity: (6 N,) dq/dt of the explicit method (mm/s, rad/s), None = at rest.
    """

    macro_strain: np.ndarray
    q: np.ndarray
    facets: FacetState
    stress: np.ndarray
    stress_full: np.ndarray
    tangent: np.ndarray
    modes: np.ndarray | None
    factorization: object = None
    elastic: bool = True
    substeps: int = 1
    k_mf: np.ndarray | None = None
    velocity: np.ndarray | None = None

    def copy(self) -> "RVEState":
        """Deep copy of the arrays (the factorization is shared: it is never modified)."""
        return RVEState(macro_strain=self.macro_strain.copy(), q=self.q.copy(), facets=self.facets.copy(),
                        stress=self.stress.copy(), stress_full=self.stress_full.copy(),
                        tangent=self.tangent.copy(), modes=None if self.modes is None else self.modes.copy(),
                        factorization=self.factorization, elastic=self.elastic, substeps=self.substeps,
                        k_mf=None if self.k_mf is None else self.k_mf.copy(),
                        velocity=None if self.velocity is None else self.velocity.copy())

    def copy_from(self, other: "RVEState") -> None:
        """Overwrite in place with ``other`` (commit)."""
        np.copyto(self.macro_strain, other.macro_strain)
        np.copyto(self.q, other.q)
        self.facets.copy_from(other.facets)
        np.copyto(self.stress, other.stress)
        np.copyto(self.stress_full, other.stress_full)
        np.copyto(self.tangent, other.tangent)
        self.modes = _copy_optional(self.modes, other.modes)
        self.factorization = other.factorization
        self.elastic = other.elastic
        self.substeps = other.substeps
        self.k_mf = _copy_optional(self.k_mf, other.k_mf)
        self.velocity = _copy_optional(self.velocity, other.velocity)

    @property
    def dissipated_energy(self) -> float:
        """Σ facet dissipated energy, N·mm."""
        return float(np.sum(self.facets.dissipated_energy))

    @property
    def internal_work(self) -> float:
        """Σ facet internal work, N·mm."""
        return float(np.sum(self.facets.internal_work))


@dataclass
class RVEStatus:
    """Outcome of one :meth:`PeriodicRVESolver.update`.

    Attributes:
        converged: True if equilibrium was reached for the full increment.
        iterations: corrections (linear solves) over all sub-increments.
        residual_history: relative residual norms ‖r‖/‖f‖ of each sub-increment (list of
            lists), starting with the predictor; under stress control the merit
            √((‖r‖/‖f‖)² + (max|σ_u − σ*_u|/max(σt, |σ|))²).
        substeps: sub-increments solved (1 without splitting).
        cuts: bisections done after failures.
        newton_retries: failed sub-increments retried with Newton corrections from the start
            (method ``"auto"``, when the failed attempt began with the committed or elastic matrix).
        line_search_steps: backtracking halvings.
        factorizations: sparse LU factorizations done.
        reason: why it failed ("" when converged).
        corrections: kind of each correction per sub-increment ("R" reused factorization,
            "N" Newton, "E" elastic factorization).
        approximate: True if a sub-increment was accepted at stagnation (see
            ``SolverOptions.stagnation_tolerance``); then ``stress_spread`` (MPa) is the range of
            the homogenized stress over the last iterates and ``accepted_residual`` the relative
            residual accepted.
        held_facets: facets held on the compressive branch (most in one sub-increment; see
            ``hcg_fe2.rve.facet_update.update_rve_facets``).
        time_steps: explicit method: time steps of the increment (``iterations`` counts them too).
        kinetic_energy: explicit method: kinetic energy at the end of the increment, N·mm.
        damping_work: explicit method: work of the damping forces over the increment, N·mm.
        external_work: explicit method: macro work ∫ V σ·dE of the increment, N·mm (balance:
            Σ external = Σ facet internal work + kinetic energy + Σ damping work).
    """

    converged: bool = False
    iterations: int = 0
    residual_history: list = field(default_factory=list)
    substeps: int = 0
    cuts: int = 0
    newton_retries: int = 0
    line_search_steps: int = 0
    factorizations: int = 0
    reason: str = ""
    corrections: list = field(default_factory=list)
    approximate: bool = False
    stress_spread: float = 0.0
    accepted_residual: float = 0.0
    held_facets: int = 0
    time_steps: int = 0
    kinetic_energy: float = 0.0
    damping_work: float = 0.0
    external_work: float = 0.0

    @property
    def rates(self) -> list:
        """Convergence-order estimates log(e_k+1/e_k)/log(e_k/e_k-1) of the last sub-increment."""
        return convergence_rates(self.residual_history[-1] if self.residual_history else [])


@dataclass
class RVEResponse:
    """What :meth:`PeriodicRVESolver.update` returns.

    Attributes:
        stress: (6,) σ (Mandel, symmetrized), MPa; the committed stress if not converged.
        tangent: (6, 6) consistent tangent C = dσ/dE (Mandel, row-major), MPa.
        status: :class:`RVEStatus`.
        trial: trial :class:`RVEState` (None if not converged); valid until the next update.
        skew: (3,) axial vector of the skew part of σ, MPa.
        skew_ratio: |skew σ| / |σ| (Frobenius norms; 0 for σ = 0).
        strain: (6,) macro strain of the solution (differs from the input where stress-controlled).
    """

    stress: np.ndarray
    tangent: np.ndarray
    status: RVEStatus
    trial: RVEState | None
    skew: np.ndarray
    skew_ratio: float
    strain: np.ndarray | None = None

    @property
    def converged(self) -> bool:
        return self.status.converged

    @property
    def iterations(self) -> int:
        return self.status.iterations


def convergence_rates(history) -> list:
    """Order estimates p_k = log(e_k+1/e_k) / log(e_k/e_k-1) of a residual sequence (> 0 entries)."""
    e = [float(v) for v in history if v > 0.0 and math.isfinite(v)]
    out = []
    for k in range(1, len(e) - 1):
        den = math.log(e[k] / e[k - 1])
        if den != 0.0:
            out.append(math.log(e[k + 1] / e[k]) / den)
    return out


@numba.njit(cache=True)
def _is_elastic(tangent, dstress_dvol, e0, et, rtol):
    """True if |D − diag(E0, E_T, E_T)| ≤ rtol·E0 and |∂σ/∂ε_V| ≤ rtol·E0 on every facet."""
    tol = rtol * e0
    for f in range(tangent.shape[0]):
        for a in range(3):
            if abs(dstress_dvol[f, a]) > tol:
                return False
            for b in range(3):
                ref = 0.0
                if a == b:
                    ref = e0 if a == 0 else et
                if abs(tangent[f, a, b] - ref) > tol:
                    return False
    return True


def _skew(stress_full):
    s = 0.5 * (stress_full - stress_full.T)
    axial = np.array([s[2, 1], s[0, 2], s[1, 0]])
    n = np.linalg.norm(stress_full)
    return axial, (float(np.linalg.norm(s) / n) if n > 0.0 else 0.0)


class PeriodicRVESolver:
    """One periodic LDPM RVE with committed/trial state (docs/homogenization.md, 'Per-point contract').

    Args:
        rve: ``PeriodicRVE`` or prebuilt :class:`~hcg_fe2.rve.operators.RVEOperators` (share
            one operators object among all RVEs of a geometry: it caches the elastic
            factorization).
        material: ``FacetMaterial``.
        options: :class:`SolverOptions` (default options if None).
        workspace: scratch arrays to use (shared by RVEs updated one after the other, e.g. by
            :class:`~hcg_fe2.rve.batch.BatchRVE`); a private one if None.

    Example:
        >>> solver = PeriodicRVESolver(rve, get_material("A"))
        >>> r = solver.update(np.array([1e-4, 0, 0, 0, 0, 0]))
        >>> if r.converged: solver.advance()
    """

    def __init__(self, rve, material, options: SolverOptions | None = None, workspace=None):
        if not isinstance(material, FacetMaterial):
            raise InputError(f"material must be a FacetMaterial, got {type(material).__name__}")
        self.ops = rve if isinstance(rve, RVEOperators) else RVEOperators(rve)
        self.material = material
        self.params = material.to_array()
        self.options = SolverOptions() if options is None else options
        if not isinstance(self.options, SolverOptions):
            raise InputError("options must be a SolverOptions")
        ops = self.ops
        self.elastic_ops = ops.elastic(material, self.options.backend)
        self.ws = ops.workspace() if workspace is None else workspace
        self._e0 = float(material.normal_modulus)
        self._et = float(material.shear_normal_coupling * material.normal_modulus)
        self._stress_ref = float(material.tensile_strength)
        lbar = float(np.mean(ops.length))
        self._dof_scale = np.tile(np.array([1.0, 1.0, 1.0, 1.0 / lbar, 1.0 / lbar, 1.0 / lbar]), ops.n_nodes)
        nf = ops.n_facets
        el = self.elastic_ops
        self.committed = RVEState(macro_strain=np.zeros(6), q=np.zeros(ops.n_dofs), facets=FacetState.zeros(nf),
                                  stress=np.zeros(6), stress_full=np.zeros((3, 3)), tangent=el.tangent.copy(),
                                  modes=el.modes.copy(), factorization=None, elastic=True, k_mf=el.k_mf.copy())
        self._buffers = (FacetState.zeros(nf), FacetState.zeros(nf))
        self._toggles = self._branch = self._hold = None
        self._macro_assembled = False        # the last _evaluate assembled the macro blocks
        self._trial: RVEState | None = None
        self._explicit = None
        if self.options.method == "explicit":
            self._explicit = ExplicitIncrement(ops, self.params, el.tangent, self._e0,
                                               float(material.shear_normal_coupling), self.options,
                                               self._stress_ref, buffers=self._buffers,
                                               workspace=self.ws)
        self.stats = {"updates": 0, "iterations": 0, "factorizations": 0}

    # ------------------------------------------------------------------ public API
    @property
    def trial(self) -> RVEState | None:
        """Trial state of the last successful :meth:`update` (None after advance/revert)."""
        return self._trial

    @property
    def explicit_setup(self):
        """Time-integration constants of the explicit method (``ExplicitSetup``), or None."""
        return None if self._explicit is None else self._explicit.setup

    @property
    def elastic_tangent(self) -> np.ndarray:
        """(6, 6) elastic homogenized tangent C_el, MPa."""
        return self.elastic_ops.tangent

    def update(self, macro_strain, stress_control=None) -> RVEResponse:
        """Equilibrate the RVE at the macro strain E_new from the committed state.

        Facets are always integrated from the committed history; the fluctuation DOFs start
        from the committed ones plus the committed modes times ΔE.

        Args:
            macro_strain: (6,) E_new (Mandel). Components that are stress-controlled are
                unknowns (their values here are ignored).
            stress_control: optional ``(mask, stress)``: (6,) bool mask of stress-controlled
                components and (6,) prescribed stresses (MPa, used where mask). Their strains
                are solved for together with the fluctuations (one Newton system bordered by
                the macro rows, the K_Mf/K_fM/K_MM blocks), so σ_i = stress_i within
                ``options.stress_tolerance``. Used by :class:`~hcg_fe2.rve.mixed.MixedControl`.

        Returns:
            :class:`RVEResponse` (``strain`` holds the solved E). The committed state is never
            modified.
        """
        e_new = np.asarray(macro_strain, dtype=np.float64)
        if e_new.shape != (6,) or not np.all(np.isfinite(e_new)):
            raise InputError(f"macro_strain must be 6 finite Mandel components, got {macro_strain!r}")
        ctrl = None
        if stress_control is not None:
            mask, target = stress_control
            mask = np.asarray(mask, dtype=bool).reshape(6)
            target = np.asarray(target, dtype=np.float64).reshape(6)
            if np.any(mask):
                if not np.all(np.isfinite(target[mask])):
                    raise InputError("stress_control targets must be finite")
                ctrl = (mask, target)
        opt = self.options
        c = self.committed
        status = RVEStatus()
        self.stats["updates"] += 1
        self._trial = None
        if self._explicit is not None:
            return self._update_explicit(e_new, ctrl, status)
        p = np.ones(6, dtype=bool) if ctrl is None else ~ctrl[0]
        d_e = np.where(p, e_new - c.macro_strain, 0.0)
        n_split = 1
        if opt.max_strain_increment is not None:
            n_split = max(1, int(math.ceil(float(np.max(np.abs(d_e))) / opt.max_strain_increment - 1e-12)))
        step = 1.0 / n_split
        min_step = step / 2 ** opt.max_cuts
        base_step = step
        done = 0.0
        streak = 0                      # successive converged sub-increments since the last cut
        start, q_start, e_start, s_start = c.facets, c.q, c.macro_strain, c.stress
        result = None
        while done < 1.0 - 1e-14:
            frac = 1.0 if done + step >= 1.0 - 1e-12 else done + step
            e_target = c.macro_strain + frac * d_e
            sub_ctrl = None
            if ctrl is not None:
                u = ctrl[0]
                sigma_target = c.stress + frac * (ctrl[1] - c.stress)
                sub_ctrl = (u, sigma_target)
                e_target = self._predict(e_target, e_start, s_start, u, sigma_target)
            out = self._buffers[0] if start is not self._buffers[0] else self._buffers[1]
            q0 = q_start + c.modes @ (e_target - e_start) if c.modes is not None else q_start.copy()
            result = self._equilibrate(start, q0, e_target, out, status, sub_ctrl)
            if (not result.ok and opt.newton_retry and opt.method == "auto"
                    and self._start_mode() in ("reuse", "elastic")):
                # the iterations that began with the committed (or elastic) matrix ended in a
                # state from which no correction descends (past the peak, a reuse start can
                # wander into facet branches the consistent tangent cannot leave): the same
                # sub-increment once more with Newton corrections from its predictor, before
                # it is bisected
                status.newton_retries += 1
                result = self._equilibrate(start, q0, e_target, out, status, sub_ctrl, first_mode="newton")
            self._toggles = self._branch = self._hold = None
            if result.ok:
                status.substeps += 1
                done = frac
                result.start = start
                start, q_start, e_start = out, result.q, result.e
                s_start = mandel_from_tensor(0.5 * (self.ws.sigma_full + self.ws.sigma_full.T)) / self.ops.volume
                streak += 1
                if streak >= REGROW_AFTER and step < base_step:
                    step, streak = min(2.0 * step, base_step), 0
                continue
            step *= 0.5
            streak = 0
            status.cuts += 1
            if step < min_step * (1.0 - 1e-12):
                status.reason = (f"no convergence with the smallest sub-increment ({min_step:.3g} of the "
                                 f"increment, max_cuts = {opt.max_cuts}, {status.cuts} bisections): "
                                 f"{result.reason}")
                self.stats["iterations"] += status.iterations
                self.stats["factorizations"] += status.factorizations
                skew, ratio = _skew(c.stress_full)
                return RVEResponse(stress=c.stress.copy(), tangent=c.tangent.copy(), status=status,
                                   trial=None, skew=skew, skew_ratio=ratio, strain=c.macro_strain.copy())
        trial = self._finish(result, start, result.e, status)
        trial.substeps = status.substeps
        status.converged = True
        self.stats["iterations"] += status.iterations
        self.stats["factorizations"] += status.factorizations
        self._trial = trial
        skew, ratio = _skew(trial.stress_full)
        return RVEResponse(stress=trial.stress.copy(), tangent=trial.tangent.copy(), status=status, trial=trial,
                           skew=skew, skew_ratio=ratio, strain=trial.macro_strain.copy())

    def _update_explicit(self, e_new, ctrl, status) -> RVEResponse:
        """One increment by quasi-static explicit time stepping (``method = "explicit"``)."""
        c = self.committed
        q, v, e, facets, stress, info = self._explicit.run(c, e_new, ctrl)
        status.time_steps = status.iterations = int(info["steps"])
        status.kinetic_energy = float(info["kinetic_energy"])
        status.damping_work = float(info["damping_work"])
        status.external_work = float(info["external_work"])
        status.substeps = 1
        self.stats["iterations"] += status.iterations
        if info["reason"]:
            status.reason = info["reason"]
            skew, ratio = _skew(c.stress_full)
            return RVEResponse(stress=c.stress.copy(), tangent=c.tangent.copy(), status=status, trial=None,
                               skew=skew, skew_ratio=ratio, strain=c.macro_strain.copy())
        status.converged = True
        stress_full = self._explicit.ws.sigma_full / self.ops.volume
        trial = RVEState(macro_strain=e, q=q, facets=facets, stress=stress, stress_full=stress_full.copy(),
                         tangent=c.tangent.copy(), modes=None, factorization=None, elastic=False, k_mf=None,
                         velocity=v)
        self._trial = trial
        skew, ratio = _skew(trial.stress_full)
        return RVEResponse(stress=stress.copy(), tangent=trial.tangent.copy(), status=status, trial=trial,
                           skew=skew, skew_ratio=ratio, strain=e.copy())

    def advance(self) -> None:
        """Commit the trial state of the last successful update."""
        if self._trial is None:
            raise InputError("advance(): no converged trial state (call update() first; a failed update "
                             "cannot be committed)")
        self.committed.copy_from(self._trial)
        self._trial = None

    def revert(self) -> None:
        """Drop the trial state; the committed state is unchanged."""
        self._trial = None

    # ------------------------------------------------------------------ internals
    def _predict(self, e, e_start, s_start, u, sigma_target):
        """Stress-controlled strains extrapolated with the committed tangent."""
        c = self.committed.tangent
        p = ~u
        out = e.copy()
        rhs = (sigma_target[u] - s_start[u]) - c[np.ix_(u, p)] @ (e[p] - e_start[p])
        try:
            out[u] = e_start[u] + np.linalg.solve(c[np.ix_(u, u)], rhs)
        except np.linalg.LinAlgError:
            out[u] = e_start[u]
        return out

    def _evaluate(self, q, e, start: FacetState, out: FacetState, want_k: bool, want_macro: bool = False,
                  track: bool = True):
        """Facet update from ``start`` into ``out`` and assembly; returns scaled (‖r‖, ‖f‖).

        With ``track``, facets whose branch (ε_N > 0 or not) flips between tracked evaluations
        are counted; after ``HOLD_AFTER_TOGGLES`` flips a facet is held on the compressive
        branch for the rest of the sub-increment (``facet_update.update_rve_facets``)."""
        ops, ws = self.ops, self.ws
        t = want_k or want_macro
        ops.kinematics(q, e, ws, derivatives=t)
        update_rve_facets(self.params, ws.strain, ws.eps_v, ops.length, ops.area, start, out,
                          ws.tangent if t else None, ws.dstress_dvol if t else None, self._hold)
        ops.assemble(out.stress, ws.tangent, ws.dstress_dvol, ws, want_k, want_macro)
        self._macro_assembled = want_macro       # ws holds K_fM, K_Mf, K_MM of this state
        if track and self._toggles is not None:
            branch = ws.strain[:, 0] > 0.0
            if self._branch is not None:
                flipped = branch != self._branch
                self._toggles += flipped
                new = np.nonzero(flipped & (self._toggles == HOLD_AFTER_TOGGLES))[0]
                if new.size:                 # hold those whose law really jumps at ε_N = 0
                    jump = branch_jump(self.params, _subset(start, new), ws.strain[new], ws.eps_v[new],
                                       ops.length[new], ops.area[new])
                    new = new[jump > HOLD_JUMP_TOLERANCE * self._stress_ref]
                    if new.size:
                        if self._hold is None:
                            self._hold = np.zeros(ops.n_facets, dtype=bool)
                        self._hold[new] = True
            self._branch = branch
        s = self._dof_scale
        return float(np.linalg.norm(ws.residual * s)), float(np.linalg.norm(ws.force_scale * s))

    def _factor(self, status):
        status.factorizations += 1
        return make_factorization(self.ops.csc(self.ws.k_data), self.options.backend)

    def _measure(self, rn, fn, ctrl):
        """(merit, relative residual, stress error, stress scale) of the current evaluation."""
        rel = rn / fn if fn > 0.0 else (0.0 if rn == 0.0 else math.inf)
        if ctrl is None:
            return rel, rel, 0.0, 1.0
        sig = mandel_from_tensor(0.5 * (self.ws.sigma_full + self.ws.sigma_full.T)) / self.ops.volume
        scale = max(self._stress_ref, float(np.max(np.abs(sig))))
        err = float(np.max(np.abs(sig[ctrl[0]] - ctrl[1][ctrl[0]])))
        return math.hypot(rel, err / scale), rel, err, scale

    def _stress_residual(self, ctrl):
        """V (σ_u − σ*_u), N·mm."""
        ws, v = self.ws, self.ops.volume
        sig = mandel_from_tensor(0.5 * (ws.sigma_full + ws.sigma_full.T)) / v
        u = ctrl[0]
        return v * (sig[u] - ctrl[1][u])

    def _correction(self, lu, ctrl, modes, c_ref, k_mf):
        """(dq, dE_u) from the bordered system with the given factorization and macro blocks.

        ``modes`` (= −K⁻¹K_fM), ``c_ref`` (C) and ``k_mf`` (K_Mf) belong to the same matrix as
        ``lu`` (the consistent one for Newton, a reference state otherwise)."""
        ws = self.ws
        dq0 = -lu.solve(ws.residual)
        if ctrl is None:
            return dq0, None
        u = ctrl[0]
        xu = modes[:, u]
        s = self.ops.volume * c_ref[np.ix_(u, u)]
        rhs = -self._stress_residual(ctrl) - k_mf[u, :] @ dq0
        de = np.linalg.solve(s, rhs)
        return dq0 + xu @ de, de

    def _equilibrate(self, start, q0, e0, out, status, ctrl=None, first_mode=None) -> "_Equilibrium":
        """Solve one (sub-)increment from the facet state ``start`` into ``out``.

        Unknowns: the fluctuations q and, under ``ctrl``, the stress-controlled strains E_u.
        Three kinds of corrections (see :class:`SolverOptions` for when each is used):

        * ``reuse``: the committed factorization and macro blocks, Anderson-mixed;
        * ``newton``: the consistent K_ff (and K_fM, K_Mf, K_MM), backtracking step (Armijo);
        * ``elastic``: as ``reuse`` with the elastic operators. The LDPM facet law is only
          piecewise smooth (its stress jumps where a damaged facet crosses ε_N = 0, and where
          a sliding facet re-enters the tensile branch), so Newton can cycle; the elastic
          matrix bounds every secant stiffness, and its iterations are the robust fallback.
        """
        opt = self.options
        it = self._begin(start, q0, e0, out, status, ctrl, first_mode)
        for k in range(opt.max_iterations + 1):
            merit, rel, err, scale = self._measure(it.rn, it.fn, ctrl)
            it.history.append(merit)
            if not math.isfinite(merit):
                return _Equilibrium(False, it.q, it.e, None, None, False, "non-finite residual")
            stress_ok = ctrl is None or err <= opt.stress_tolerance * scale
            if (it.rn <= opt.tolerance * it.fn or it.rn == 0.0) and stress_ok:
                return self._done(_Equilibrium(True, it.q, it.e, it.lu, it.lu_data, it.have_k, ""), status)
            if k == opt.max_iterations:
                break
            it.remember(_Iterate(merit, it.q, it.e, self.ws.sigma_full / self.ops.volume, err))
            if it.stagnating():
                if it.mode == "elastic" and it.newton_switch:
                    it.mode, it.newton_switch = "newton", False
                    it.seg_start = len(it.history) - 1
                elif it.mode == "elastic":
                    return self._stagnated(it, rel, status)
                it.fall_back(len(it.history) - 1)    # stagnating Newton or reuse iterations
            self._choose_mode(it)
            if it.mode == "newton":
                self._newton_step(it, merit, status)
            else:
                self._fixed_point_step(it, status)
        return _Equilibrium(False, it.q, it.e, None, None, False,
                            f"{opt.max_iterations} iterations, relative residual {it.history[-1]:.3e} > "
                            f"tolerance {opt.tolerance:.1e}")

    def _start_mode(self) -> str:
        """First kind of correction of a sub-increment from the committed state."""
        opt = self.options
        if opt.method == "newton":
            return "newton"
        if opt.method == "initial_stiffness" or (self.committed.factorization is None and self.committed.elastic):
            return "elastic"
        if self.committed.factorization is None:
            # a damaged committed state without its factorization (keep_factorization = False, or
            # restored from a checkpoint): elastic iterations contract too slowly once facets
            # soften (they stagnate past the peak), so start with consistent-tangent corrections
            return "newton"
        return "reuse"

    def _begin(self, start, q0, e0, out, status, ctrl, first_mode=None) -> "_Iteration":
        """Loop state of a sub-increment: first kind of correction (:meth:`_start_mode`, or
        ``first_mode``) and the predictor's residual."""
        opt = self.options
        mode = self._start_mode() if first_mode is None else first_mode
        self._toggles = np.zeros(self.ops.n_facets, dtype=np.int64)
        self._branch = None
        self._hold = None
        # method "auto": elastic iterations that contract too slowly (an increment from the elastic
        # state far into the softening, e.g. an RVE activated late in FE²) switch to Newton once
        it = _Iteration(start=start, out=out, ctrl=ctrl, q=np.array(q0, dtype=np.float64),
                        e=np.array(e0, dtype=np.float64), mode=mode, mixer=_Anderson(opt.anderson_depth),
                        newton_switch=opt.method == "auto" and mode == "elastic")
        status.residual_history.append(it.history)
        status.corrections.append(it.kinds)
        it.have_k = mode == "newton"
        it.rn, it.fn = self._evaluate(it.q, it.e, start, out, want_k=it.have_k,
                                      want_macro=it.have_k and it.want_macro)
        return it

    def _stagnated(self, it: "_Iteration", rel: float, status) -> "_Equilibrium":
        """Elastic iterations stagnate: accept the best recent iterate if the homogenized stress
        has settled (``SolverOptions.stagnation_tolerance``), else fail the sub-increment."""
        opt = self.options
        sig = np.array([r.stress for r in it.recent])
        spread = float(np.max(np.ptp(sig, axis=0)))
        sc = max(float(np.max(np.abs(sig))), self._stress_ref)
        best = min(it.recent, key=lambda r: r.merit)
        if (opt.stagnation_tolerance is not None and spread <= opt.stagnation_tolerance * sc
                and best.stress_error <= 2.0 * spread + opt.stress_tolerance * sc):
            rn, fn = self._evaluate(best.q, best.e, it.start, it.out, want_k=False, track=False)
            it.history.append(self._measure(rn, fn, it.ctrl)[0])
            status.approximate = True
            status.stress_spread = max(status.stress_spread, spread)
            status.accepted_residual = max(status.accepted_residual, rn / fn if fn > 0 else 0.0)
            return self._done(_Equilibrium(True, best.q, best.e, None, None, False, ""), status)
        return _Equilibrium(False, it.q, it.e, None, None, False,
                            f"stagnation at relative residual {rel:.3e} (tolerance {opt.tolerance:.1e}); "
                            f"homogenized stress spread {spread:.3e} MPa")

    def _choose_mode(self, it: "_Iteration") -> None:
        """Reuse/elastic iterations: count slow contractions, restart the mixing when the
        residual grew, and switch reuse iterations to Newton when they contract too slowly."""
        hist = it.history
        if it.mode == "newton" or len(hist) < 2:
            return
        it.slow = it.slow + 1 if hist[-1] > self.options.contraction * hist[-2] else 0
        if hist[-1] > hist[-2]:       # the mixing made it worse: restart it
            it.mixer.reset()
        if it.mode == "reuse" and (it.slow >= 2 or hist[-1] > hist[0]):
            it.mode = "newton"
        elif (it.mode == "elastic" and it.newton_switch and len(hist) > ELASTIC_WINDOW
              and hist[-1] > ELASTIC_SLOW_CONTRACTION ** ELASTIC_WINDOW * hist[-1 - ELASTIC_WINDOW]):
            it.mode = "newton"
            it.newton_switch = False

    def _newton_step(self, it: "_Iteration", merit: float, status) -> None:
        """One consistent-tangent correction with backtracking (Armijo on the merit); without
        descent the iterate is kept and the iterations fall back to elastic ones."""
        opt = self.options
        ctrl, want_macro = it.ctrl, it.want_macro
        if not it.have_k:
            it.rn, it.fn = self._evaluate(it.q, it.e, it.start, it.out, want_k=True, want_macro=want_macro,
                                          track=False)
        it.lu = self._factor(status)
        it.lu_data = self.ws.k_data.copy()
        if ctrl is None:
            dq, de = self._correction(it.lu, None, None, None, None)
        else:
            ws = self.ws
            modes = -it.lu.solve(ws.k_fm)
            c_now = (ws.k_mm + ws.k_mf @ modes) / self.ops.volume
            dq, de = self._correction(it.lu, ctrl, modes, c_now, ws.k_mf)
        status.iterations += 1
        it.kinds.append("N")
        q_old, e_old = it.q, it.e

        def trial(sv, with_k):
            q_t = q_old + sv * dq
            e_t = e_old.copy()
            if de is not None:
                e_t[ctrl[0]] += sv * de
            rn_t, fn_t = self._evaluate(q_t, e_t, it.start, it.out, want_k=with_k,
                                        want_macro=with_k and want_macro, track=with_k)
            return q_t, e_t, rn_t, fn_t

        q, e, rn_new, fn_new = trial(1.0, True)
        it.have_k = True
        m_new = self._measure(rn_new, fn_new, ctrl)[0]
        accept = math.isfinite(m_new) and (m_new <= (1.0 - 1e-4) * merit or rn_new <= opt.tolerance * fn_new)
        if not accept and opt.line_search:
            sv = 1.0
            for _ in range(opt.max_line_search):
                sv *= 0.5
                status.line_search_steps += 1
                _, _, rs, fs = trial(sv, False)
                ms = self._measure(rs, fs, ctrl)[0]
                if math.isfinite(ms) and ms <= (1.0 - 1e-4 * sv) * merit:
                    accept = True
                    break
            if accept:
                q, e, rn_new, fn_new = trial(sv, True)
        if not accept:           # no descent along the Newton direction: fall back
            it.q, it.e = q_old, e_old
            it.rn, it.fn = self._evaluate(it.q, it.e, it.start, it.out, want_k=False, track=False)
            it.have_k = False
            it.fall_back(len(it.history))
            return
        it.q, it.e, it.rn, it.fn = q, e, rn_new, fn_new

    def _fixed_point_step(self, it: "_Iteration", status) -> None:
        """One Anderson-mixed correction with the committed (reuse) or elastic factorization."""
        c, el = self.committed, self.elastic_ops
        if it.mode == "reuse":
            dq, de = self._correction(c.factorization, it.ctrl, c.modes, c.tangent, c.k_mf)
        else:
            dq, de = self._correction(el.factorization, it.ctrl, el.modes, el.tangent, el.k_mf)
        status.iterations += 1
        it.kinds.append("R" if it.mode == "reuse" else "E")
        z = it.pack(it.q, it.e)
        f = dq if de is None else np.concatenate([dq, de])
        it.q, it.e = it.unpack(z + it.mixer.step(z, f))
        it.rn, it.fn = self._evaluate(it.q, it.e, it.start, it.out, want_k=False)
        it.have_k = False

    def _done(self, result: "_Equilibrium", status) -> "_Equilibrium":
        """Record the held facets of a converged sub-increment (needed to re-run the law)."""
        result.hold = self._hold
        if self._hold is not None:
            status.held_facets = max(status.held_facets, int(np.count_nonzero(self._hold)))
        self._toggles = self._branch = self._hold = None
        return result

    def _finish(self, result: "_Equilibrium", facets: FacetState, e, status) -> RVEState:
        """Stress, tangent and modes at the converged state; returns the trial state.

        The workspace holds the kinematics and the residual assembly at the converged (q, E)
        (the last evaluation). If it has no facet tangents yet, the facet law is re-run from the
        sub-increment start (bitwise the same trial state) with tangents. An all-elastic state
        reuses C_el and the elastic modes; otherwise K_ff and the macro blocks are assembled
        (unless the last evaluation, a Newton one under stress control, has assembled them) and
        K_ff is factorized, unless the last Newton factorization is of the same matrix.
        """
        opt, ops, ws = self.options, self.ops, self.ws
        q = result.q
        stress_full = ws.sigma_full / ops.volume
        stress = mandel_from_tensor(0.5 * (stress_full + stress_full.T))
        common = dict(macro_strain=np.array(e, dtype=np.float64), q=q, facets=facets, stress=stress,
                      stress_full=stress_full)
        if not opt.compute_tangent:
            c = self.committed
            return RVEState(**common, tangent=c.tangent.copy(), modes=None, factorization=None, elastic=False,
                            k_mf=None)
        start = result.start
        if not result.have_k:
            ops.kinematics(q, e, ws, derivatives=True)
            update_rve_facets(self.params, ws.strain, ws.eps_v, ops.length, ops.area, start, facets,
                              ws.tangent, ws.dstress_dvol, result.hold)
        if _is_elastic(ws.tangent, ws.dstress_dvol, self._e0, self._et, ELASTIC_TOLERANCE):
            el = self.elastic_ops
            return RVEState(**common, tangent=el.tangent.copy(), modes=el.modes.copy(), factorization=None,
                            elastic=True, k_mf=el.k_mf.copy())
        if not (result.have_k and self._macro_assembled):
            # (a converged Newton solve under stress control has assembled everything already)
            ops.assemble(facets.stress, ws.tangent, ws.dstress_dvol, ws, not result.have_k, True)
        lu = None
        if result.have_k and result.lu is not None and result.lu_data is not None:
            scale = float(np.max(np.abs(ws.k_data)))
            if float(np.max(np.abs(ws.k_data - result.lu_data))) <= TANGENT_REUSE_TOLERANCE * scale:
                lu = result.lu       # the last Newton matrix is (to round-off) the converged one
        if lu is None:
            lu = self._factor(status)
        modes = -lu.solve(ws.k_fm)
        tangent = (ws.k_mm + ws.k_mf @ modes) / ops.volume
        return RVEState(**common, tangent=tangent, modes=np.ascontiguousarray(modes),
                        factorization=lu if opt.keep_factorization else None, elastic=False,
                        k_mf=ws.k_mf.copy())


@dataclass
class _Equilibrium:
    """Result of one sub-increment solve (internal)."""

    ok: bool
    q: np.ndarray
    e: np.ndarray
    lu: object
    lu_data: np.ndarray | None
    have_k: bool
    reason: str
    start: FacetState | None = None
    hold: np.ndarray | None = None


@dataclass
class _Iterate:
    """An iterate kept for the stagnation test of :meth:`PeriodicRVESolver._equilibrate`."""

    merit: float                 # relative residual (merit under stress control)
    q: np.ndarray                # fluctuation DOFs
    e: np.ndarray                # macro strain (Mandel)
    stress: np.ndarray           # (3, 3) full homogenized stress, MPa
    stress_error: float          # max |σ_u − σ*_u| under stress control, MPa (0 otherwise)


@dataclass
class _Iteration:
    """Loop state of one sub-increment solve (:meth:`PeriodicRVESolver._equilibrate`)."""

    start: FacetState            # facet state at the start of the sub-increment (read only)
    out: FacetState              # trial facet state (overwritten by every evaluation)
    ctrl: tuple | None           # (mask, σ*) of the stress-controlled components, or None
    q: np.ndarray                # current fluctuation DOFs
    e: np.ndarray                # current macro strain (stress-controlled components solved for)
    mode: str                    # kind of the next correction: "reuse", "newton" or "elastic"
    mixer: "_Anderson"
    rn: float = 0.0              # scaled residual norm ‖r‖ of the current iterate
    fn: float = 0.0              # scaled force magnitude ‖f‖ of the current iterate
    have_k: bool = False         # the workspace holds K_ff of the current iterate
    lu: object = None            # last Newton factorization
    lu_data: np.ndarray | None = None    # CSC data of the factorized K_ff
    newton_switch: bool = False  # slow elastic iterations may still switch to Newton (once)
    slow: int = 0                # successive slowly contracting reuse/elastic iterations
    seg_start: int = 0           # first residual of the current kind of iteration
    history: list = field(default_factory=list)   # merits, starting with the predictor
    kinds: list = field(default_factory=list)     # kind of every correction ("R", "N", "E")
    recent: list = field(default_factory=list)    # the last STALL_WINDOW _Iterate records

    @property
    def want_macro(self) -> bool:
        """Newton assembles the macro blocks under stress control (bordered system)."""
        return self.ctrl is not None

    def remember(self, iterate: _Iterate) -> None:
        self.recent.append(iterate)
        if len(self.recent) > STALL_WINDOW:
            self.recent.pop(0)

    def stagnating(self) -> bool:
        """The last STALL_WINDOW merits of this kind of iteration all exceed half the best before."""
        seg = self.history[self.seg_start:]
        return len(seg) > STALL_WINDOW and min(seg[-STALL_WINDOW:]) > 0.5 * min(seg[:-STALL_WINDOW])

    def fall_back(self, seg_start: int) -> None:
        """Switch to elastic iterations; the stagnation test restarts at ``seg_start``."""
        self.mode = "elastic"
        self.newton_switch = False           # (a fall-back: no switch back to Newton)
        self.mixer.reset()
        self.slow = 0
        self.seg_start = seg_start

    def pack(self, q, e) -> np.ndarray:
        """Unknowns (q, E_u) as one vector."""
        return q if self.ctrl is None else np.concatenate([q, e[self.ctrl[0]]])

    def unpack(self, z):
        """Inverse of :meth:`pack` (the prescribed components of E are the current ones)."""
        if self.ctrl is None:
            return z, self.e
        e = self.e.copy()
        e[self.ctrl[0]] = z[self.q.size:]
        return z[:self.q.size], e


class _Anderson:
    """Anderson mixing (type II) of the fixed-point iteration q ← q + f(q), f = −M⁻¹ r(q)."""

    def __init__(self, depth: int):
        self.depth = int(depth)
        self.reset()

    def reset(self) -> None:
        self.d_q, self.d_f = [], []
        self.q_prev = self.f_prev = None

    def step(self, q, f) -> np.ndarray:
        """The mixed correction for the current iterate q and its plain correction f."""
        out = f
        if self.depth > 0 and self.f_prev is not None:
            self.d_q.append(q - self.q_prev)
            self.d_f.append(f - self.f_prev)
            if len(self.d_q) > self.depth:
                self.d_q.pop(0)
                self.d_f.pop(0)
            d_f = np.column_stack(self.d_f)
            d_q = np.column_stack(self.d_q)
            gamma = np.linalg.lstsq(d_f, f, rcond=1e-12)[0]
            out = f - (d_q + d_f) @ gamma
        self.q_prev, self.f_prev = q, f
        return out
