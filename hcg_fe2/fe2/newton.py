# SPDX-License-Identifier: MIT
"""Macro Newton of FE² with the homogenized tangent, cut-backs and commit-on-convergence.

Owns the nonlinear solution strategy of docs/fe2.md, 'Newton with cut-backs', on a
:class:`hcg_fe2.fe2.problem.MacroProblem`:

* :func:`newton_solve` — Newton iterations at fixed load factor: material trial update at the
  current u (all points, owner rank only), assembly, convergence test, MUMPS correction.
  Converged when the free-DOF residual ``|R| ≤ max(atol, rtol·|F_int|)`` (|F_int| = norm of the
  internal-force vector, reactions included), the prescribed DOFs sit on their values, and —
  after the second correction — the last correction is small relative to the step's
  displacement increment (``|du| ≤ stol·|u − u_n|``). Any Gauss-point failure on any rank (the
  flag is reduced over ranks), a non-finite or diverging residual, a failed linear solve or
  too many iterations end the attempt. Observed convergence orders
  ``log(r_{k+1}/r_k)/log(r_k/r_{k−1})`` are recorded.
  With ``scheme = "forward_euler"`` the attempt takes a fixed number of corrections (the first
  with the committed tangent and out-of-balance force) and is accepted after them unless
  further corrections left it further out of balance than it started; the residual left is
  carried into the next increment.
* :class:`IncrementalSolver` — load stepping: a failed attempt restores the committed state
  (``problem.restore()``: material ``revert()`` and u back) and retries with the increment
  multiplied by ``cutback_factor``; after easy steps the increment grows back towards the
  nominal one; the material state is committed (``advance()``) only after convergence.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hcg_fe2.config import options_from_table
from hcg_fe2.errors import InputError, require_positive, require_range

log = logging.getLogger(__name__)

__all__ = ["NewtonOptions", "NewtonResult", "StepOptions", "StepRecord", "IncrementalSolver",
           "newton_solve", "convergence_orders", "ConvergenceError"]


#: Nonlinear schemes of the macro increment (NewtonOptions.scheme).
SCHEMES = ("newton", "forward_euler")


class ConvergenceError(RuntimeError):
    """The load path could not be continued (too many cut-backs)."""


@dataclass(frozen=True)
class NewtonOptions:
    """Newton tolerances.

    Attributes:
        rtol: residual tolerance relative to |F_int| (–).
        atol: absolute residual tolerance, N.
        stol: last correction relative to the step's displacement increment (–), checked
            from the second correction on.
        max_iterations: corrections per attempt.
        divergence_factor: an attempt fails when |R| grows above this factor × its first
            post-predictor value.
        rate_floor: residuals below ``rate_floor · |F_int|`` (round-off) are not used for the
            convergence orders; the first residual (the predictor's, with the prescribed-DOF
            jump lifted into it) is never used.
        material_backtracks: when the material fails at the iterate after a correction
            (a Gauss point cannot reach its trial strain), halve that correction and evaluate
            again, at most this many times, before the attempt fails (and the increment is
            cut back). 0 (default): fail at once. With ``"forward_euler"`` a halved first
            correction leaves part of the prescribed-DOF jump to the next correction (BC rows
            are u − g), so it needs ``corrections`` ≥ 2; a last correction that leaves the
            prescribed values unreached fails the attempt.
        line_search: when the free residual after a correction exceeds the one before it
            (from the second correction on), halve that correction and evaluate again, at most
            this many times; the first halving with a smaller residual is kept, else the best
            of the tried iterates (a halving where a Gauss point fails counts as the worst).
            It breaks the two-cycles of Newton on the piecewise-smooth RVE response (facets
            switching between loading and unloading). 0 (default): full corrections.
        scheme: ``"newton"`` (default): iterate to the tolerances above. ``"forward_euler"``:
            ``corrections`` corrections per increment, the first with the tangent of the
            committed state and the committed state's out-of-balance force in the right-hand
            side (forward Euler with equilibrium correction), the others Newton corrections;
            the increment is accepted after them (earlier once the residual is within
            rtol/atol; stol is not used) when every Gauss point reaches its strain and, with
            more than one correction, the residual left is not above the one the increment
            started from (else "diverged": the increment is cut back), and the
            residual left is recorded and carried into the next increment (docs/fe2.md,
            "Forward Euler with equilibrium correction").
            max_iterations and line_search are not used.
        corrections: corrections per increment of the ``"forward_euler"`` scheme (≥ 1).
        residual_limit: ``"forward_euler"`` only: an increment whose corrections leave a free
            residual above ``residual_limit · |F_int|`` is cut back ("residual above limit"), which
            bounds the out-of-balance force carried into the next increment. None (default): no
            bound.
    """

    rtol: float = 1e-8
    atol: float = 1e-8
    stol: float = 1e-3
    max_iterations: int = 12
    divergence_factor: float = 1e6
    rate_floor: float = 1e-13
    material_backtracks: int = 0
    line_search: int = 0
    scheme: str = "newton"
    corrections: int = 1
    residual_limit: float | None = None

    @classmethod
    def from_dict(cls, d: dict) -> "NewtonOptions":
        o = options_from_table(cls, d, "newton")
        require_positive("newton.rtol", o.rtol)
        require_positive("newton.atol", o.atol, "N")
        require_positive("newton.stol", o.stol)
        if not (isinstance(o.max_iterations, int) and o.max_iterations >= 1):
            raise InputError(f"newton.max_iterations = {o.max_iterations!r} must be an integer >= 1")
        if not (isinstance(o.material_backtracks, int) and 0 <= o.material_backtracks <= 20):
            raise InputError(f"newton.material_backtracks = {o.material_backtracks!r} must be an integer in [0, 20]")
        if not (isinstance(o.line_search, int) and 0 <= o.line_search <= 20):
            raise InputError(f"newton.line_search = {o.line_search!r} must be an integer in [0, 20]")
        if o.scheme not in SCHEMES:
            raise InputError(f"newton.scheme = {o.scheme!r} must be one of {', '.join(SCHEMES)}")
        if not (isinstance(o.corrections, int) and 1 <= o.corrections <= 100):
            raise InputError(f"newton.corrections = {o.corrections!r} must be an integer in [1, 100]")
        if o.residual_limit is not None:
            require_positive("newton.residual_limit", o.residual_limit)
        return o


@dataclass
class NewtonResult:
    """Outcome of one Newton attempt.

    Attributes:
        converged: True on convergence.
        iterations: number of corrections (linear solves).
        residuals: free-DOF residual norms (N), one per material evaluation.
        increments: |du| of every correction (mm).
        rates: observed convergence orders.
        reason: "converged", "accepted" (forward Euler, after its corrections), "material
            failure", "max iterations", "diverged", "non-finite residual", "linear solve
            failed", "prescribed values not reached" or "residual above limit" (forward Euler).
        failed_points: Gauss points that failed (all ranks), at the last evaluation.
    """

    converged: bool
    iterations: int
    residuals: list
    increments: list
    rates: list
    reason: str
    failed_points: int = 0


def convergence_orders(residuals, floor: float = 0.0) -> list:
    """Observed orders ``log(r_{k+1}/r_k)/log(r_k/r_{k−1})`` of a residual sequence.

    Only triples whose members exceed ``floor`` (round-off level) and decrease are used.
    """
    r = [float(x) for x in residuals]
    out = []
    for k in range(1, len(r) - 1):
        a, b, c = r[k - 1], r[k], r[k + 1]
        if min(a, b, c) > floor and a > b > c and abs(math.log(b / a)) > 1e-12:
            out.append(math.log(c / b) / math.log(b / a))
    return out


def newton_solve(problem, options: NewtonOptions = NewtonOptions()) -> NewtonResult:
    """Newton iterations at the problem's current load factor, starting from the current u.

    Leaves the *trial* state in the material (the caller commits or restores).
    """
    u0 = problem.u.x.array.copy()
    residuals, increments = [], []
    r_first = None
    du = None
    euler = options.scheme == "forward_euler"
    n_iter = options.corrections if euler else options.max_iterations
    for k in range(n_iter + 1):
        ok, failed = problem.update_material()
        halvings = 0
        while not ok and du is not None and halvings < options.material_backtracks:
            halvings += 1          # u_k = u_{k-1} − du/2^h: take back half of what is left
            problem.backtrack(0.5 ** halvings)
            du *= 0.5
            increments[-1] = du
            ok, failed = problem.update_material()
        if halvings:
            log.info("    correction %d halved %d time(s) for the material: %s", k, halvings,
                     "evaluated" if ok else "still failing")
        if not ok:
            return NewtonResult(False, k, residuals, increments, convergence_orders(residuals),
                                "material failure", failed)
        norms = problem.assemble()
        r = norms["free"]
        searched, frac, full = 0, 1.0, (increments[-1] if increments else 0.0)
        best_r, best_frac = (r if math.isfinite(r) else math.inf), 1.0
        while not euler and searched < options.line_search and k >= 2 and not r < residuals[-1]:
            searched += 1          # u_k = u_{k-1} − frac·du with frac = 2^-searched
            problem.backtrack(0.5 * frac)
            frac *= 0.5
            ok, failed = problem.update_material()
            norms = problem.assemble() if ok else None
            r = norms["free"] if ok else math.inf
            if math.isfinite(r) and r < best_r:
                best_r, best_frac = r, frac
        if searched and not r < residuals[-1] and best_frac != frac:
            problem.backtrack(frac - best_frac)      # no halving got below: back to the best iterate
            frac = best_frac
            ok, failed = problem.update_material()
            if not ok:
                return NewtonResult(False, k, residuals, increments, convergence_orders(residuals),
                                    "material failure", failed)
            norms = problem.assemble()
            r = norms["free"]
        if searched:
            du = increments[-1] = full * frac
            log.info("    correction %d scaled by %g (line search, %d halving(s)): |R| = %.3e after %.3e", k, frac,
                     searched, r, residuals[-1])
        residuals.append(r)
        if not math.isfinite(r) or not math.isfinite(norms["bc"]):
            return NewtonResult(False, k, residuals, increments, [], "non-finite residual")
        f_ref = float(problem.b_int.norm())
        tol_r = max(options.atol, options.rtol * f_ref)
        step_inc = 0.0
        if k >= 2:
            n = problem.n_owned_dofs
            step_inc = math.sqrt(problem.comm.allreduce(
                float(np.sum((problem.u.x.array[:n] - u0[:n]) ** 2))))
        bc_ok = norms["bc"] <= 1e-12 * max(problem.norm_u(), 1e-300) or norms["bc"] == 0.0
        inc_ok = k <= 1 or euler or du <= options.stol * max(step_inc, 1e-300)
        log.debug("    newton %d: |R| = %.3e (tol %.3e), |u-g|_bc = %.2e, |du| = %s", k, r, tol_r,
                  norms["bc"], "-" if du is None else f"{du:.2e}")
        if r <= tol_r and bc_ok and inc_ok:
            return NewtonResult(True, k, residuals, increments,
                                convergence_orders(residuals[1:], floor=options.rate_floor * f_ref), "converged")
        if euler and k == options.corrections:
            if not bc_ok:
                return NewtonResult(False, k, residuals, increments, [], "prescribed values not reached")
            if k >= 2 and not r <= residuals[0]:
                # the further (Newton) corrections left the increment further out of balance than
                # it started (load increment and carried residual): diverged, cut back
                return NewtonResult(False, k, residuals, increments, [], "diverged")
            if options.residual_limit is not None and r > options.residual_limit * f_ref:
                return NewtonResult(False, k, residuals, increments, [], "residual above limit")
            return NewtonResult(True, k, residuals, increments, [], "accepted")
        if k == n_iter:
            break
        if k == 1:
            r_first = r
        if r_first is not None and r > options.divergence_factor * max(r_first, tol_r):
            return NewtonResult(False, k, residuals, increments, convergence_orders(residuals[1:]), "diverged")
        try:
            du = problem.solve_correction()
        except Exception as exc:  # PETSc/MUMPS errors are raised collectively
            log.warning("macro linear solve failed: %s", exc)
            return NewtonResult(False, k, residuals, increments, [], "linear solve failed")
        increments.append(du)
    return NewtonResult(False, n_iter, residuals, increments,
                        convergence_orders(residuals[1:]), "max iterations")


@dataclass(frozen=True)
class StepOptions:
    """Load-stepping controls.

    Attributes:
        max_cutbacks: largest number of successive cut-backs of one increment.
        cutback_factor: increment multiplier after a failed attempt, in (0, 1).
        grow_factor: increment multiplier after an easy step (≤ ``easy_iterations``), ≥ 1,
            never beyond the nominal increment.
        easy_iterations: corrections counted as an easy step.
    """

    max_cutbacks: int = 6
    cutback_factor: float = 0.5
    grow_factor: float = 2.0
    easy_iterations: int = 4

    @classmethod
    def from_dict(cls, d: dict) -> "StepOptions":
        o = options_from_table(cls, d, "load (step control)")
        require_range("load.cutback_factor", o.cutback_factor, 0.0, 1.0, low_open=True, high_open=True)
        if not o.grow_factor >= 1.0:
            raise InputError(f"load.grow_factor = {o.grow_factor!r} must be >= 1")
        if not (isinstance(o.max_cutbacks, int) and o.max_cutbacks >= 0):
            raise InputError(f"load.max_cutbacks = {o.max_cutbacks!r} must be an integer >= 0")
        return o


@dataclass
class StepRecord:
    """One converged load increment.

    Attributes:
        step: number of converged increments so far (1-based).
        load_factor: λ after the increment.
        iterations: Newton corrections of the converged attempt.
        attempts: attempts of this increment (1 + cut-backs).
        residuals, rates: of the converged attempt.
        active_fraction: fraction of Gauss points with an active RVE (NaN if not adaptive).
        wall_time: wall time of the increment, all attempts (s).
        evaluations: Gauss-point evaluations of the increment (all ranks).
    """

    step: int
    load_factor: float
    iterations: int
    attempts: int
    residuals: list
    rates: list
    active_fraction: float
    wall_time: float
    evaluations: int
    failures: list = field(default_factory=list)


class IncrementalSolver:
    """Follow the load factor with cut-backs; commit after convergence only.

    Args:
        problem: :class:`hcg_fe2.fe2.problem.MacroProblem`.
        newton: :class:`NewtonOptions`.
        steps: :class:`StepOptions`.
        on_step: optional callback ``(record)`` after every converged increment (collective).
    """

    def __init__(self, problem, newton: NewtonOptions = NewtonOptions(), steps: StepOptions = StepOptions(),
                 on_step=None):
        self.problem, self.newton, self.steps, self.on_step = problem, newton, steps, on_step
        self.records: list = []
        self.load_factor = 0.0
        self.increment = None
        self.total_attempts = 0
        self.total_cutbacks = 0

    def _active_fraction(self) -> float:
        m = self.problem.material
        if hasattr(m, "active_fraction"):
            return m.active_fraction(self.problem.comm)
        return float("nan")

    def _evaluations(self) -> int:
        return int(self.problem.comm.allreduce(int(self.problem.material.evaluations.sum())))

    def advance_to(self, target: float, nominal_increment: float | None = None,
                   interrupt: Callable[[], bool] | None = None) -> list:
        """Advance the committed load factor to ``target`` (collective).

        Args:
            target: load factor to reach.
            nominal_increment: largest increment (default: target − current).
            interrupt: asked (collectively) after every converged increment that leaves
                ``target`` unreached; True returns at once, with the committed state and the
                carried increment as they are, so that a later call with the same ``target``
                continues the same path.

        Returns:
            The :class:`StepRecord` of every converged increment on the way.

        Raises:
            ConvergenceError: an increment failed after ``max_cutbacks`` cut-backs (the
                committed state is the last converged one).
        """
        p = self.problem
        span = target - self.load_factor
        nominal = abs(span) if nominal_increment is None else abs(float(nominal_increment))
        if nominal == 0.0 or span == 0.0:
            return []
        sign = 1.0 if span > 0 else -1.0
        # inc: the increment carried from step to step (cut back, grown, never above nominal);
        # step: this step's, inc capped at the target. A step capped at the target (a point of
        # the load path) does not shrink the increments after it.
        inc = nominal if self.increment is None else min(abs(self.increment), nominal)
        out = []
        while sign * (target - self.load_factor) > 1e-14 * max(abs(target), 1.0):
            step = min(inc, sign * (target - self.load_factor))
            capped = step < inc
            t0 = time.perf_counter()
            ev0 = self._evaluations()
            attempts, failures = 0, []
            while True:
                attempts += 1
                self.total_attempts += 1
                lam = self.load_factor + sign * step
                if sign * (target - lam) < 1e-12 * max(abs(target), 1.0):
                    lam = target
                p.set_load(lam)
                res = newton_solve(p, self.newton)
                if res.converged:
                    break
                failures.append(res.reason)
                p.restore()
                self.total_cutbacks += 1
                log.info("  λ = %.6g: %s after %d correction(s) (residuals %s); cut-back %d",
                         lam, res.reason, res.iterations, " ".join(f"{r:.1e}" for r in res.residuals),
                         attempts)
                if attempts > self.steps.max_cutbacks:
                    p.set_load(self.load_factor)
                    raise ConvergenceError(
                        f"no convergence from λ = {self.load_factor:.6g} after {self.steps.max_cutbacks} "
                        f"cut-backs (last: {res.reason}, increment {step:.3e})")
                step *= self.steps.cutback_factor
                inc, capped = step, False
            p.commit()
            self.load_factor = lam
            rec = StepRecord(step=len(self.records) + 1, load_factor=lam, iterations=res.iterations,
                             attempts=attempts, residuals=res.residuals, rates=res.rates,
                             active_fraction=self._active_fraction(), wall_time=time.perf_counter() - t0,
                             evaluations=self._evaluations() - ev0, failures=failures)
            if attempts == 1 and res.iterations <= self.steps.easy_iterations and not capped:
                inc = min(nominal, inc * self.steps.grow_factor)
            self.increment = inc          # before on_step: a checkpoint taken there holds it
            self.records.append(rec)
            out.append(rec)
            if self.on_step is not None:
                self.on_step(rec)
            if interrupt is not None and sign * (target - self.load_factor) > 1e-14 * max(abs(target), 1.0) \
                    and interrupt():
                break
        return out
