# SPDX-License-Identifier: MIT
"""Gauss-point materials of FE² given by a formula: elasticity and a small damage model.

Implementations of the contract of ``hcg_fe2.fe2.material``: :class:`IsotropicElastic`,
:class:`LDPMHomogenizedElastic` (a constant 6 × 6 tensor, e.g. the condensed elastic tangent of a
periodic RVE: :func:`hcg_fe2.fe2.rve_material.homogenized_elastic_material`) and
:class:`DamageHardening` (a small history-dependent test model with a consistent non-symmetric
tangent, used where an RVE would be too slow for a unit test). Mandel notation
(``hcg_fe2.ldpm.mandel``).
"""
from __future__ import annotations

import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.fe2.material import GaussPointMaterial

__all__ = ["isotropic_tangent", "IsotropicElastic", "LDPMHomogenizedElastic", "DamageHardening"]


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
