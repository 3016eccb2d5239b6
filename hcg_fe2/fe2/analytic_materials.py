# SPDX-License-Identifier: MIT
"""Gauss-point materials of FE² given by a formula: elasticity and two damage models.

Implementations of the contract of ``hcg_fe2.fe2.material``: :class:`IsotropicElastic`,
:class:`LDPMHomogenizedElastic` (a constant 6 × 6 tensor, e.g. the condensed elastic tangent of a
periodic RVE: :func:`hcg_fe2.fe2.rve_material.homogenized_elastic_material`),
:class:`DamageHardening` (a small history-dependent test model with a consistent non-symmetric
tangent, used where an RVE would be too slow for a unit test), :class:`RankineDamage` (a local
softening continuum with a tabulated uniaxial curve, e.g. an RVE's: the reference against which
the macro mesh and the crack band are checked without RVE solves), :class:`FixedSmearedCrack`
(the same curve as a fixed smeared crack that keeps the stiffness along and across its plane)
and :class:`MicroplaneDamage` (the same curve as damage on 21 directions: a crack in every
direction the strain opens, the rest of the stiffness kept).
Mandel notation (``hcg_fe2.ldpm.mandel``).
"""
from __future__ import annotations

import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.fe2.material import GaussPointMaterial
from hcg_fe2.ldpm.mandel import mandel_dyads, mandel_to_tensor_rows

__all__ = ["isotropic_tangent", "crack_shear_projectors", "microplane_directions", "uniaxial_stress_path",
           "IsotropicElastic", "LDPMHomogenizedElastic", "DamageHardening", "RankineDamage", "FixedSmearedCrack",
           "MicroplaneDamage"]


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
    :func:`hcg_fe2.fe2.rve_material.homogenized_elastic_material` from an RVE, or pass the array.

    Args:
        C: (6, 6) Mandel stiffness, MPa (symmetric for an elastic RVE; not required).
        n_points, global_index: see :class:`GaussPointMaterial`.
    """

    name = "ldpm_homogenized_elastic"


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
# a local softening continuum: Rankine damage with a tabulated uniaxial curve
# ----------------------------------------------------------------------------------------------

class RankineDamage(GaussPointMaterial):
    """Isotropic damage driven by the largest principal effective stress, with a given uniaxial curve.

    ``σ = (1 − D(κ)) C ε`` with ``κ = max(κ_n, ε̃)``, ``ε̃ = max(σ̄₁, 0)/E`` (σ̄₁: largest principal
    value of the effective stress ``σ̄ = C ε``). ``D(κ) = 1 − f(κ)/(E κ)``, where ``f`` is the
    stress–strain curve in uniaxial tension: piecewise linear through the table
    ``(curve_strain, curve_stress)`` and, beyond its last point, exponential with the slope of the
    last segment, so that the material softens to zero stress. In uniaxial stress along any axis
    ``σ₁₁ = f(ε₁₁)`` exactly (for an isotropic C; docs/fe2.md, "A local continuum reference").

    The table is typically the uniaxial tension curve of a periodic RVE of edge L: the material is
    then a local continuum with the RVE's tensile curve, which dissipates G_F/L per unit volume,
    and the crack band (:class:`~hcg_fe2.fe2.regularization.PostPeakCrackBand` with
    ``box_length = L``) regularizes it as it does the RVE. It has no shear or compressive failure.

    The tangent on loading is ``(1 − D) C − D'(κ) (C ε) ⊗ (Cᵀ N / E)``, N the Mandel vector of
    n ⊗ n (n: the principal direction of σ̄₁); on unloading the secant ``(1 − D) C``.

    Args:
        E, nu: isotropic elastic constants (MPa, –).
        curve_strain, curve_stress: the uniaxial curve from (0, 0) (not repeated): strains
            increasing, ``f(κ) ≤ E κ``, secant ``f/κ`` not increasing (damage does not heal), the
            last segment falling with f > 0.
        n_points, global_index: see :class:`GaussPointMaterial`.
    """

    name = "rankine_damage"

    def __init__(self, E: float, nu: float, curve_strain, curve_stress, n_points: int, global_index=None):
        self.C = isotropic_tangent(E, nu)
        self.E = float(E)
        k = np.concatenate([[0.0], np.asarray(curve_strain, float).reshape(-1)])
        f = np.concatenate([[0.0], np.asarray(curve_stress, float).reshape(-1)])
        if k.size != f.size or k.size < 3 or not (np.all(np.isfinite(k)) and np.all(np.isfinite(f))):
            raise InputError("rankine_damage: curve_strain and curve_stress must be finite and of one length ≥ 2")
        if not np.all(np.diff(k) > 0):
            raise InputError("rankine_damage: curve_strain must increase from 0")
        secant = f[1:] / k[1:]
        if np.any(secant > self.E * (1.0 + 1e-12)):
            j = int(np.argmax(secant > self.E * (1.0 + 1e-12)))
            raise InputError(f"rankine_damage: curve point {j} lies above the elastic line (f/ε = {secant[j]:.6g} "
                             f"> E = {self.E:.6g} MPa)")
        if np.any(np.diff(secant) > 1e-12 * self.E):
            j = int(np.argmax(np.diff(secant) > 1e-12 * self.E)) + 1
            raise InputError(f"rankine_damage: the secant f/ε rises at curve point {j} (damage would heal)")
        slope = (f[-1] - f[-2]) / (k[-1] - k[-2])
        if not (f[-1] > 0 and slope < 0):
            raise InputError("rankine_damage: the curve must end on a falling segment with stress > 0")
        self.curve_strain, self.curve_stress = k, f
        self.tail_strain = -f[-1] / slope          # f = f_n exp(−(κ − κ_n)/tail_strain) beyond the table
        super().__init__(n_points, global_index)

    def curve(self, kappa):
        """``(f(κ), f'(κ))`` of the uniaxial curve (MPa, MPa)."""
        kap = np.asarray(kappa, float)
        k, f = self.curve_strain, self.curve_stress
        j = np.clip(np.searchsorted(k, kap, side="right") - 1, 0, k.size - 2)
        slope = (f[j + 1] - f[j]) / (k[j + 1] - k[j])
        val = f[j] + slope * (kap - k[j])
        tail = kap > k[-1]
        ft = f[-1] * np.exp(-(kap - k[-1]) / self.tail_strain)
        return np.where(tail, ft, val), np.where(tail, -ft / self.tail_strain, slope)

    def fracture_energy_density(self) -> float:
        """∫ f dκ over the whole curve (MPa = N·mm/mm³): the energy a point dissipates per unit volume."""
        k, f = self.curve_strain, self.curve_stress
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(k)) + f[-1] * self.tail_strain)

    def _damage(self, kappa):
        kk = np.where(kappa > 0, kappa, 1.0)
        f, df = self.curve(kappa)
        D = np.where(kappa > 0, 1.0 - f / (self.E * kk), 0.0)
        dD = np.where(kappa > 0, (f - df * kk) / (self.E * kk * kk), 0.0)
        return np.clip(D, 0.0, 1.0), dD

    def _initial_state(self, n):
        return {"kappa": np.zeros(n)}

    def _evaluate(self, strain, state, points):
        ce = strain @ self.C.T
        w, v = np.linalg.eigh(mandel_to_tensor_rows(ce).reshape(-1, 3, 3))
        s1, n1 = w[:, -1], v[:, :, -1]
        eeq = np.maximum(s1, 0.0) / self.E
        loading = eeq > state["kappa"]
        kappa = np.where(loading, eeq, state["kappa"])
        D, dD = self._damage(kappa)
        N = mandel_dyads(n1)
        stress = (1.0 - D)[:, None] * ce
        tangent = (1.0 - D)[:, None, None] * self.C[None] - (dD * loading)[:, None, None] * np.einsum(
            "ia,ib->iab", ce, N @ self.C / self.E)
        return stress, tangent, np.ones(strain.shape[0], bool), {"kappa": kappa}

    @property
    def elastic_tangent(self):
        return self.C

    def cell_fields(self):
        return {"damage": self._damage(self._state["kappa"])[0]}


def crack_shear_projectors(normals) -> np.ndarray:
    """(k, 6, 6) projectors Σ_s T_s ⊗ T_s on the two unit Mandel shear modes
    ``T_s = (n ⊗ s + s ⊗ n)/√2`` of the planes with unit normals n (s: an orthonormal pair ⟂ n;
    the sum does not depend on which), from ``(n + s) ⊗ (n + s) − (n − s) ⊗ (n − s) = 2 (n ⊗ s + s ⊗ n)``."""
    n = np.asarray(normals, float).reshape(-1, 3)
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    s1 = np.cross(n, helper)
    s1 /= np.linalg.norm(s1, axis=1)[:, None]
    s2 = np.cross(n, s1)
    P = np.zeros((n.shape[0], 6, 6))
    for s in (s1, s2):
        T = (mandel_dyads(n + s) - mandel_dyads(n - s)) / (2.0 * np.sqrt(2.0))
        P += np.einsum("ia,ib->iab", T, T)
    return P


class FixedSmearedCrack(RankineDamage):
    """A fixed smeared crack with the uniaxial curve of :class:`RankineDamage` (Rots 1988).

    Uncracked, the point is elastic. It cracks once the largest principal effective stress
    ``σ̄₁`` of ``σ̄ = C ε`` reaches the curve's elastic limit ``f_el`` (the stress of its last
    point on the elastic line); the normal n of the crack is then the principal direction of σ̄₁
    and stays fixed. A cracked point carries the crack strain ``e n ⊗ n`` (e ≥ 0, the opening over
    the point's length):

        ``σ = C (ε − e N)``, N the Mandel vector of n ⊗ n, with ``N · σ = t(e)`` on loading,

    where the traction–crack-strain law t is the uniaxial curve written against its inelastic
    strain, ``e = κ − f(κ)/E`` (``t(0) = f_el``; beyond the table the curve's exponential tail,
    :meth:`traction`). Closing and reopening below the largest crack strain reached follow the
    secant ``t(e_max)/e_max``; a crack in compression closes (e = 0). In uniaxial stress along n
    ``σ_nn = f(ε_nn)`` exactly, as for :class:`RankineDamage`, and a point dissipates ``∫ t de``,
    the same ``∫ f dκ`` (:meth:`RankineDamage.fracture_energy_density`). Unlike the isotropic
    damage of :class:`RankineDamage`, the crack leaves the stiffness along its plane and the
    shear stiffness across it untouched (full shear
    retention), the way a crack in an RVE leaves the facets parallel to it intact: a probe of the
    stress locking such a material shows in a band of P1 cells whose opening varies along the
    crack (docs/fe2.md, "What the RVE's crack keeps and the continuum's does not").

    Tangent: ``C − (C N) ⊗ (N C)/(N·C·N + k)`` with k = t'(e) on loading, the secant on
    unloading; C while the crack is closed or absent.

    ``shear_retention`` β < 1 gives the crack an elastic shear strain as well (the constant
    shear retention factor of Rots 1988): a cracked point keeps β G across its crack, open or
    closed. With the isotropic C the crack's shear decouples from its opening, so the stress is
    ``σ − (1 − β) 2G P ε`` and the tangent loses ``(1 − β) 2G P``, P the projector on the two
    Mandel shear modes ``sym(n ⊗ s)·√2`` of the crack (s ⟂ n). The crack forms where the normal
    is a principal direction of ε, so the stress is continuous at cracking. The shear crack
    strain is reversible and dissipates nothing.

    Args: those of :class:`RankineDamage` (its checks of the curve make ``κ − f/E``
        non-decreasing), and ``shear_retention`` β in (0, 1] (1: full retention, the default).
    """

    name = "fixed_smeared_crack"

    def __init__(self, E: float, nu: float, curve_strain, curve_stress, n_points: int, global_index=None,
                 shear_retention: float = 1.0):
        super().__init__(E, nu, curve_strain, curve_stress, n_points, global_index)
        beta = float(shear_retention)
        if not (0.0 < beta <= 1.0):
            raise InputError(f"fixed_smeared_crack: shear_retention = {shear_retention!r} must be in (0, 1]")
        self.shear_retention = beta
        k, f = self.curve_strain, self.curve_stress
        e = np.maximum(k - f / self.E, 0.0)       # does not fall: the secant f/κ ≤ E does not rise
        tiny = 1e-9 * float(k[-1])
        i0 = int(np.flatnonzero(e <= tiny)[-1])            # the last point on the elastic line
        self.crack_strain, self.crack_stress = np.concatenate([[0.0], e[i0 + 1:]]), f[i0:].copy()
        if self.crack_strain.size < 2:
            raise InputError("fixed_smeared_crack: the curve has no point off the elastic line")
        self.crack_strain = np.maximum.accumulate(self.crack_strain)
        self.elastic_limit = float(f[i0])

    def traction(self, e):
        """``(t(e), t'(e))`` of the crack law (MPa, MPa), e ≥ 0: the curve f at the κ whose
        inelastic strain κ − f(κ)/E is e (piecewise linear in e within the table; beyond it the
        curve's exponential tail, κ found by Newton), so that t(κ − f/E) = f(κ) everywhere."""
        e = np.asarray(e, float)
        x, t = self.crack_strain, self.crack_stress
        j = np.clip(np.searchsorted(x, e, side="right") - 1, 0, x.size - 2)
        dx = np.maximum(x[j + 1] - x[j], 1e-300)
        slope = (t[j + 1] - t[j]) / dx
        val = t[j] + slope * (e - x[j])
        tail = e > x[-1]
        if not np.any(tail):
            return val, slope
        kn, fn, tau = self.curve_strain[-1], self.curve_stress[-1], self.tail_strain
        et = np.atleast_1d(e)[np.atleast_1d(tail)]
        kap = kn + (et - x[-1])                     # g(κ) = κ − f(κ)/E − e ≥ 0 here, g' > 0
        for _ in range(60):
            ex = fn * np.exp(-(kap - kn) / tau) / self.E
            step = (kap - ex - et) / (1.0 + ex / tau)
            kap = kap - step
            if np.all(np.abs(step) <= 1e-15 * kap):
                break
        ft = fn * np.exp(-(kap - kn) / tau)
        dft = -ft / tau
        val, slope = np.atleast_1d(val).copy(), np.atleast_1d(slope).copy()
        val[np.atleast_1d(tail)] = ft
        slope[np.atleast_1d(tail)] = dft / (1.0 - dft / self.E)
        return val.reshape(e.shape), slope.reshape(e.shape)

    def _initial_state(self, n):
        return {"crack_normal": np.zeros((n, 3)), "crack_strain": np.zeros(n)}

    def _evaluate(self, strain, state, points):
        k = strain.shape[0]
        C = self.C
        ce = strain @ C.T
        normal = np.array(state["crack_normal"], float)
        emax = np.array(state["crack_strain"], float)
        cracked = np.any(normal != 0.0, axis=1)
        fresh = ~cracked
        if fresh.any():
            w, v = np.linalg.eigh(mandel_to_tensor_rows(ce[fresh]).reshape(-1, 3, 3))
            onset = w[:, -1] >= self.elastic_limit
            idx = np.flatnonzero(fresh)[onset]
            normal[idx] = v[onset, :, -1]
            cracked[idx] = True
        N = mandel_dyads(normal)                              # zero rows where uncracked
        a = np.einsum("ij,ij->i", N, ce)                      # N·C ε
        CN = N @ C.T
        b = np.einsum("ij,ij->i", N, CN)                      # N·C·N
        e = np.zeros(k)
        stiff = np.full(k, np.inf)                            # the crack's k in the tangent (inf: closed)
        t0 = self.traction(emax)[0]
        has = cracked & (emax > 0.0)
        ks = np.where(has, t0 / np.where(has, emax, 1.0), np.inf)
        # unloading / reloading on the secant, or closed
        sec = has & (a > 0.0)
        e[sec] = a[sec] / (b[sec] + ks[sec])
        stiff[sec] = ks[sec]
        loading = cracked & (np.where(has, e > emax, a > t0))
        if loading.any():
            i = np.flatnonzero(loading)
            lo, hi = emax[i].copy(), a[i] / b[i]              # h(lo) > 0 ≥ h(hi), h(e) = a − b e − t(e)
            x = np.maximum(lo, 0.5 * (lo + hi))
            for _ in range(100):
                t, dt = self.traction(x)
                h = a[i] - b[i] * x - t
                lo = np.where(h > 0, x, lo)
                hi = np.where(h > 0, hi, x)
                den = b[i] + dt
                xn = x + h / np.where(den > 0, den, np.inf)
                bad = ~((xn > lo) & (xn < hi)) | (den <= 0)
                xn = np.where(bad, 0.5 * (lo + hi), xn)
                if np.all(np.abs(xn - x) <= 1e-14 * np.maximum(np.abs(x), 1e-12)):
                    x = xn
                    break
                x = xn
            e[i] = x
            stiff[i] = self.traction(x)[1]
            emax[i] = x
        stress = ce - e[:, None] * CN
        open_ = np.isfinite(stiff)
        tangent = np.broadcast_to(C, (k, 6, 6)).copy()
        if open_.any():
            tangent[open_] -= np.einsum("ia,ib->iab", CN[open_], CN[open_]) / (b[open_] + stiff[open_])[:, None, None]
        if self.shear_retention < 1.0 and cracked.any():
            i = np.flatnonzero(cracked)
            P = crack_shear_projectors(normal[i])
            loss = (1.0 - self.shear_retention) * C[3, 3] * P          # C[3, 3] = 2G (Mandel)
            stress[i] -= np.einsum("iab,ib->ia", loss, strain[i])
            tangent[i] -= loss
        return stress, tangent, np.ones(k, bool), {"crack_normal": normal, "crack_strain": emax}

    def cell_fields(self):
        return {"crack_strain": self._state["crack_strain"]}


# ----------------------------------------------------------------------------------------------
# damage on many directions: a microplane continuum with the same curve
# ----------------------------------------------------------------------------------------------

def microplane_directions() -> tuple[np.ndarray, np.ndarray]:
    """(21, 3) unit normals and (21,) weights (sum 1) of the 21-direction formula of Bažant & Oh
    (1986) on the half sphere: the 3 axes, the 6 face diagonals and 12 directions (±a, ±a, b) and
    their permutations, b = √(1 − 2a²). ``Σ w g(n)`` is the mean of g over the sphere, exact for
    the polynomials of degree ≤ 9 that are even in n (``tests/test_microplane_damage.py``)."""
    a = 0.3879073040668077
    b = np.sqrt(1.0 - 2.0 * a * a)
    axes = np.eye(3)
    diag = np.array([[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]]) / np.sqrt(2.0)
    third = np.array([np.insert(np.array([a * s1, a * s2]), pos, b)
                      for pos in range(3) for s1 in (1.0, -1.0) for s2 in (1.0, -1.0)])
    normals = np.vstack([axes, diag, third])
    w = 2.0 * np.concatenate([np.full(3, 0.02652142440931876), np.full(6, 0.01993014763119927),
                              np.full(12, 0.02507123674873734)])
    return normals, w


class MicroplaneDamage(RankineDamage):
    """Damage on 21 directions with the uniaxial curve of :class:`RankineDamage`: a microplane
    continuum with the kinematic constraint and one scalar damage per direction (Carol, Jirásek &
    Bažant 2001; Kuhl, Ramm & de Borst 2000).

    The normal and tangential strains of the plane with unit normal n are ``ε_N = N·ε`` (N the
    Mandel vector of n ⊗ n) and ``ε_T = ε n − ε_N n``; the plane's effective stress is
    ``s = C_n ε`` with ``C_n = E_N N ⊗ N + ½ E_T P_n`` (P_n: :func:`crack_shear_projectors`,
    ``ε·P_n·ε = 2 |ε_T|²``), and

        ``σ = 3 Σ_k w_k (1 − d_k) C_{n_k} ε``        (virtual work over the half sphere),

    over the directions and weights of :func:`microplane_directions`. ``E_N = E/(1 − 2ν)`` and
    ``E_T = (10 G − 2 E_N)/3`` give the isotropic C of (E, ν) exactly (so ν ≤ 1/4). A plane
    damages in tension only: ``κ_k = max(κ_k, ε_N)``, ``d_k = D(κ_k / b)`` with D the damage of
    :class:`RankineDamage` for the same curve, and ``b`` (``strain_scale``) the factor that gives
    the uniaxial-stress path the curve's peak stress (:meth:`matched`). Damage reduces the plane's
    normal and shear stiffness alike, and a point unloads along its secant.

    Loaded in one direction, the planes facing it crack; the others keep their stiffness. So the
    point keeps much of its stiffness along the crack plane and some across it in shear, as a
    cracked RVE does, but unlike :class:`FixedSmearedCrack` it goes on cracking in whatever
    direction the strain opens next (docs/fe2.md, "A crack in every direction").

    Tangent on loading: ``3 Σ_k w_k [(1 − d_k) C_k − d_k' (C_k ε) ⊗ N_k]`` (d_k' = dd/dκ on the
    planes whose κ grows), non-symmetric.

    Args: those of :class:`RankineDamage` (ν in (−1, 1/4]), and ``strain_scale`` b > 0.
    """

    name = "microplane_damage"

    def __init__(self, E: float, nu: float, curve_strain, curve_stress, n_points: int, global_index=None,
                 strain_scale: float = 1.0):
        super().__init__(E, nu, curve_strain, curve_stress, n_points, global_index)
        if not nu <= 0.25:
            raise InputError(f"microplane_damage: nu = {nu:g} must be ≤ 0.25 (the tangential plane stiffness "
                             f"E_T = E (1 − 4ν)/((1 + ν)(1 − 2ν)) would be negative)")
        self.strain_scale = require_positive("microplane_damage: strain_scale", strain_scale)
        self.normals, self.weights = microplane_directions()
        G = self.E / (2.0 * (1.0 + nu))
        self.E_N = self.E / (1.0 - 2.0 * nu)
        self.E_T = (10.0 * G - 2.0 * self.E_N) / 3.0
        self.N = mandel_dyads(self.normals)                                   # (21, 6)
        self.C_planes = (self.E_N * np.einsum("ka,kb->kab", self.N, self.N)
                         + 0.5 * self.E_T * crack_shear_projectors(self.normals))  # (21, 6, 6)
        self.C = 3.0 * np.einsum("k,kab->ab", self.weights, self.C_planes)

    @classmethod
    def matched(cls, E, nu, curve_strain, curve_stress, n_points, global_index=None, increments=400):
        """The material whose uniaxial-stress path peaks at the curve's peak stress (b by
        bisection to 1e-6 of the peak; :func:`uniaxial_stress_path` with ``increments`` steps
        to 1.5 × the curve's peak strain)."""
        k, f = np.asarray(curve_strain, float), np.asarray(curve_stress, float)
        target, kp = float(f.max()), float(k[int(np.argmax(f))])
        strains = np.linspace(0.0, 1.5 * kp, increments + 1)[1:]

        def peak(b):
            m = cls(E, nu, k, f, 1, strain_scale=b)
            return float(uniaxial_stress_path(m, strains)[0].max())

        lo, hi = 0.25, 4.0
        if not (peak(lo) < target < peak(hi)):
            raise InputError("microplane_damage: no strain_scale in [0.25, 4] matches the curve's peak stress")
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pm = peak(mid)
            if abs(pm - target) <= 1e-6 * target:
                break
            lo, hi = (mid, hi) if pm < target else (lo, mid)
        return cls(E, nu, k, f, n_points, global_index, strain_scale=mid)

    def _initial_state(self, n):
        return {"plane_kappa": np.zeros((n, 21))}

    def _evaluate(self, strain, state, points):
        eN = strain @ self.N.T                                                # (k, 21)
        old = state["plane_kappa"]
        loading = eN > old
        kappa = np.where(loading, eN, old)
        b = self.strain_scale
        d, dd = self._damage(kappa / b)
        dd = dd / b
        s = np.einsum("pab,ib->ipa", self.C_planes, strain)                   # (k, 21, 6) plane stresses
        w3 = 3.0 * self.weights
        intact = w3 * (1.0 - d)                                               # (k, 21)
        stress = np.einsum("ip,ipa->ia", intact, s)
        tangent = (intact @ self.C_planes.reshape(21, 36)).reshape(-1, 6, 6) - np.matmul(
            ((w3 * dd * loading)[:, :, None] * s).transpose(0, 2, 1), self.N)
        return stress, tangent, np.ones(strain.shape[0], bool), {"plane_kappa": kappa}

    def cell_fields(self):
        d = self._damage(self._state["plane_kappa"] / self.strain_scale)[0]
        return {"damage": d.max(axis=1)}


def uniaxial_stress_path(material: GaussPointMaterial, strains, tolerance: float = 1e-10, iterations: int = 25):
    """σ₁₁ (n,) and the lateral strains (n, 2) of a one-point ``material`` driven through the
    axial strains ``strains`` (n,) along x with the other stresses zero (Newton on ε₂₂, ε₃₃ per
    step, the shear strains held at 0; each step committed). Raises InputError if a step does
    not converge to ``tolerance`` × the axial stress."""
    lateral = np.zeros(2)
    s11, lat = [], []
    for e in np.asarray(strains, float):
        eps = np.zeros((1, 6))
        for _ in range(iterations):
            eps[0, 0], eps[0, 1:3] = e, lateral
            r = material.update(eps)
            st, D = r.stress[0], r.tangent[0].reshape(6, 6)
            if np.max(np.abs(st[1:3])) <= tolerance * max(abs(st[0]), 1e-12):
                break
            lateral = lateral - np.linalg.solve(D[1:3, 1:3], st[1:3])
        else:
            raise InputError(f"uniaxial_stress_path: no lateral equilibrium at strain {e:.6g}")
        material.advance()
        s11.append(st[0])
        lat.append(lateral.copy())
    return np.array(s11), np.array(lat)
