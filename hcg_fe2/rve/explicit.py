# SPDX-License-Identifier: MIT
"""Quasi-static explicit increments of the periodic RVE (``SolverOptions.method = "explicit"``).

Owns :class:`ExplicitIncrement`: one RVE increment E_n → E_n+1 computed as damped pseudo-dynamics
of the fluctuations (docs/homogenization.md, 'Explicit quasi-static increments'):

    M q̈ + c M q̇ + r(q; E(t)) = 0,     E_p(t) linear in t over the increment,

central differences with the lumped particle masses and rotational inertias of the tessellation,
mass-proportional damping c = 2 ξ ω₁ with ω₁ = 2π/L · √(μ/ρ) the lowest shear-wave frequency of
the periodic cell (μ the smallest elastic shear modulus of C_el, ρ the density), and a loading
rate of at most ``explicit_strain_per_period`` of macro strain per period 2π/ω₁ (an increment
takes max(1, max|ΔE|/rate) periods; ΔE of stress-controlled components estimated with C_el⁻¹). The stress-controlled macro strains E_u follow
σ_u(q, E) = σ*_u at every step (one correction with the elastic affine stiffness K_MM/V per step,
Broyden-polished at the end of the increment to ``stress_tolerance``).

Why: near the peak of an RVE close to its critical size the static equilibrium path turns back
(snap-back) or becomes nearly vertical; the implicit solver then needs many factorizations or
cannot follow it at all. Pseudo-dynamics passes such points the way an explicit LDPM run of a
specimen does, at a fixed cost per increment. The price: no consistent tangent (stresses only, as
the HCG calibration needs) and a small rate effect, controlled by ``explicit_strain_per_period`` (measured
in docs/results.md).

No fluctuation DOF is fixed here: a uniform translation of the periodic fluctuation field does not
strain any facet, the internal forces sum to zero, and the mean translational velocity is removed
at every step (the static solver pins the translations of one particle instead, which only shifts
q by a constant). Units: mm, N, s, t; Mandel order (11, 22, 33, 23, 13, 12).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.facet_law import FacetState
from hcg_fe2.ldpm.mandel import mandel_from_tensor
from hcg_fe2.rve.facet_update import update_rve_facets


@dataclass(frozen=True)
class ExplicitSetup:
    """Time-integration constants of one RVE geometry and material.

    Attributes:
        time_step: central-difference step Δt = safety · 2/ω_max (Gershgorin bound of M^-½ K_el M^-½), s.
        omega_max: the Gershgorin bound of the highest frequency, rad/s.
        omega_1: lowest shear-wave frequency 2π/L · √(μ/ρ), rad/s.
        damping: mass-proportional damping coefficient c = 2 ξ ω₁, 1/s.
        steps_per_period: 2π/ω₁ / Δt.
        affine_stiffness: (6, 6) elastic K_MM / V (stiffness of σ in E at fixed q), MPa.
    """

    time_step: float
    omega_max: float
    omega_1: float
    damping: float
    steps_per_period: float
    affine_stiffness: np.ndarray


class ExplicitIncrement:
    """Quasi-static explicit increments of one RVE (see the module docstring).

    Args:
        ops: ``RVEOperators``.
        params: facet-law parameter array (``FacetMaterial.to_array()``).
        elastic_tangent: (6, 6) C_el, MPa.
        e0, alpha: facet normal modulus (MPa) and shear–normal coupling α.
        options: ``SolverOptions`` (``explicit_strain_per_period``, ``damping_ratio``, ``time_step_safety``,
            ``stress_tolerance``, ``max_iterations``).
        stress_ref: σt, MPa (scale of the stress tolerance).
        buffers: two ``FacetState`` scratch states of the RVE's facets (the solver's own), or None.
        workspace: the solver's ``Workspace`` (a private one if None).
    """

    def __init__(self, ops, params, elastic_tangent, e0: float, alpha: float, options, stress_ref: float,
                 buffers=None, workspace=None):
        self.ops = ops
        self.params = params
        self.options = options
        self.stress_ref = float(stress_ref)
        rve = ops.rve
        n = ops.n_nodes
        cells = rve.cells
        mass = np.empty((n, 6))
        mass[:, :3] = np.asarray(cells.mass, dtype=np.float64)[:, None]
        mass[:, 3:] = np.asarray(cells.rotational_inertia, dtype=np.float64)
        self.mass = np.ascontiguousarray(mass.ravel())
        if not np.all(self.mass > 0.0):
            raise InputError("explicit RVE increments need positive particle masses and inertias")
        self.node_mass = np.ascontiguousarray(mass[:, 0])
        self.pattern = ops.free_pattern()
        ws = ops.workspace() if workspace is None else workspace
        self.ws = ws
        nf = ops.n_facets
        ops.kinematics(np.zeros(ops.n_dofs), np.zeros(6), ws)
        ops.assemble(np.zeros((nf, 3)), ops.elastic_facet_tangent(e0, alpha), np.zeros((nf, 3)), ws, True, True,
                     self.pattern)
        k = ops.csc(ws.k_data.copy())
        s = 1.0 / np.sqrt(self.mass)
        rows = (abs(k) @ s) * s                      # Σ_j |K_ij| / √(m_i m_j)
        omega_max = math.sqrt(float(np.max(rows)))
        safety = float(options.time_step_safety)
        dt = safety * 2.0 / omega_max
        c = np.asarray(elastic_tangent, dtype=np.float64)
        mu = 0.5 * float(min(c[3, 3], c[4, 4], c[5, 5]))   # Mandel shear entries are 2μ
        if not mu > 0.0:
            raise InputError("explicit RVE increments need a positive elastic shear modulus")
        omega_1 = 2.0 * math.pi / ops.box_length * math.sqrt(mu / float(rve.density))
        self.compliance = np.linalg.inv(c)
        self.setup = ExplicitSetup(time_step=dt, omega_max=omega_max, omega_1=omega_1,
                                   damping=2.0 * float(options.damping_ratio) * omega_1,
                                   steps_per_period=2.0 * math.pi / omega_1 / dt,
                                   affine_stiffness=ws.k_mm.copy() / ops.volume)
        self.buffers = buffers if buffers is not None else (FacetState.zeros(nf), FacetState.zeros(nf))

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, q, e, start: FacetState, out: FacetState) -> np.ndarray:
        """Facets from ``start`` into ``out`` at (q, E); internal forces into ws.residual; returns σ."""
        ops, ws = self.ops, self.ws
        ops.kinematics(q, e, ws, derivatives=False)
        update_rve_facets(self.params, ws.strain, ws.eps_v, ops.length, ops.area, start, out)
        ops.assemble(out.stress, ws.tangent, ws.dstress_dvol, ws, False, False, self.pattern)
        return mandel_from_tensor(0.5 * (ws.sigma_full + ws.sigma_full.T)) / ops.volume

    # ------------------------------------------------------------------ one increment
    def steps(self, committed, e_new, ctrl) -> int:
        """Time steps of an increment: its largest strain change (stress-controlled components
        estimated elastically) at ``explicit_strain_per_period``, at least one period."""
        d_e = np.asarray(e_new, dtype=np.float64) - committed.macro_strain
        if ctrl is not None:
            u = ctrl[0]
            d_s = np.zeros(6)
            d_s[u] = ctrl[1][u] - committed.stress[u]
            d_e = np.where(u, self.compliance @ d_s, d_e)
        periods = max(1.0, float(np.max(np.abs(d_e))) / float(self.options.explicit_strain_per_period))
        return max(1, int(math.ceil(periods * self.setup.steps_per_period - 1e-9)))

    def run(self, committed, e_new, ctrl):
        """One increment from the committed state (read only).

        Args:
            committed: ``RVEState`` (``velocity`` None means at rest).
            e_new: (6,) target macro strain (stress-controlled entries ignored).
            ctrl: None or (mask, σ*) of the stress-controlled components.

        Returns:
            (q, velocity, E, facets, stress, info): the end state (``facets`` is one of the
            internal buffers) and a dict with ``steps``, ``kinetic_energy``, ``damping_work``,
            ``external_work`` (∫ V σ·dE, trapezoidal per step; N·mm), ``stress_error`` (MPa) and ``reason`` ("" if the stress targets were met).
        """
        st, opt = self.setup, self.options
        dt, c = st.time_step, st.damping
        m = self.mass
        q = committed.q.copy()
        v = np.zeros_like(q) if committed.velocity is None else committed.velocity.copy()
        e0 = committed.macro_strain.copy()
        e = e0.copy()
        u = None if ctrl is None else ctrl[0]
        p = np.ones(6, dtype=bool) if u is None else ~u
        s0 = committed.stress.copy()
        if u is not None:
            s_uu = np.linalg.inv(st.affine_stiffness[np.ix_(u, u)])
            s_up = st.affine_stiffness[np.ix_(u, p)]
        start, out = committed.facets, self.buffers[0]
        prev_start = start
        n = self.steps(committed, e_new, ctrl)
        a_damp = (1.0 - 0.5 * c * dt) / (1.0 + 0.5 * c * dt)
        b_damp = dt / (1.0 + 0.5 * c * dt)
        damping_work = external_work = 0.0
        vol = self.ops.volume
        sigma = s0
        for k in range(1, n + 1):
            lam = k / n
            q += dt * v
            e_old = e.copy()
            de_p = e0[p] + lam * (e_new[p] - e0[p]) - e[p]
            e[p] += de_p
            if u is not None:
                # σ_u back on target to first order with the affine (fixed-q) stiffness: the
                # response to the E_p step plus the error left by the previous step
                target = s0[u] + lam * (ctrl[1][u] - s0[u])
                e[u] -= s_uu @ (s_up @ de_p + sigma[u] - target)
            sigma_old = sigma
            sigma = self._evaluate(q, e, start, out)
            external_work += 0.5 * vol * float((sigma_old + sigma) @ (e - e_old))
            if not np.all(np.isfinite(sigma)):
                return q, v, e, out, sigma, dict(steps=k, kinetic_energy=math.nan, damping_work=math.nan,
                                                external_work=math.nan, stress_error=math.nan, reason=f"non-finite stress at step {k}")
            v_old = v
            v = a_damp * v - (b_damp / m) * self.ws.residual
            vt = v.reshape(-1, 6)[:, :3]                     # no mean translation (periodic cell)
            vt -= (self.node_mass @ vt) / float(np.sum(self.node_mass))
            v_mid = 0.5 * (v + v_old)
            damping_work += c * dt * float(np.dot(m * v_mid, v_mid))
            prev_start = start
            start, out = out, (self.buffers[1] if out is self.buffers[0] else self.buffers[0])
        facets = start                                     # the state of the last step
        err, reason = 0.0, ""
        if u is not None:
            e_old, sigma_old = e.copy(), sigma
            err, sigma, reason = self._polish(q, e, u, ctrl[1][u], s_uu, prev_start, facets, sigma)
            external_work += 0.5 * vol * float((sigma_old + sigma) @ (e - e_old))
        kinetic = 0.5 * float(np.dot(m * v, v))
        return q, v, e, facets, sigma, dict(steps=n, kinetic_energy=kinetic, damping_work=damping_work,
                                            external_work=external_work, stress_error=err, reason=reason)

    def _polish(self, q, e, u, target, s_uu, step_start, final, sigma):
        """Broyden iterations on E_u at fixed q until |σ_u − σ*_u| ≤ stress_tolerance · max(σt, |σ|).

        The last step is re-integrated from its start state ``step_start`` into ``final``."""
        opt = self.options
        f = sigma[u] - target
        err = float(np.max(np.abs(f)))
        if err <= opt.stress_tolerance * max(self.stress_ref, float(np.max(np.abs(sigma)))):
            return err, sigma, ""
        h = s_uu.copy()
        for _ in range(opt.max_iterations):
            de = -h @ f
            e[u] += de
            sigma = self._evaluate(q, e, step_start, final)
            f_new = sigma[u] - target
            err = float(np.max(np.abs(f_new)))
            if err <= opt.stress_tolerance * max(self.stress_ref, float(np.max(np.abs(sigma)))):
                return err, sigma, ""
            hdf = h @ (f_new - f)
            den = float(de @ hdf)
            if den != 0.0:                                 # Broyden update of the inverse
                h += np.outer(de - hdf, de @ h) / den
            f = f_new
        return err, sigma, (f"stress targets not met after {opt.max_iterations} corrections at the end "
                            f"of the explicit increment: error {err:.3e} MPa")
