# SPDX-License-Identifier: MIT
"""Objective softening of RVE-backed macro cells: energy regularization by the cell size.

``[material] regularization = "crack_band"`` (docs/fe2.md, "Objective softening"): the RVE of a
macro cell of characteristic size h dissipates per unit macro volume what one crack through the
cell would, G_F/h, instead of G_F/L (L = RVE box length). It is done by scaling the facet
tensile characteristic length of that cell's RVE,

    ℓt(cell) = ℓt · L / h,

which scales the facet mode-I fracture energy G_t = ℓt σt²/(2 E0) at fixed strength and
stiffness (crack band model, Bažant & Oh 1983, Materials and Structures 16:155–177). The
elastic operators of the RVE depend only on E0 and α and stay shared.

* :func:`cell_sizes` — h = (6√2 V)^{1/3} of tetrahedra (edge of the regular tetrahedron of
  the cell's volume);
* :func:`length_scale_factors` — L/h per point (1 for ``"none"``);
* :func:`check_scaled_length` — InputError if a scaled ℓt would reach the facet law's
  large-edge guard (χ ℓt ≤ longest facet edge: softening modulus no longer finite and
  positive, strength reduced), i.e. h ≥ h_max = χ ℓt L / ℓ_max.
"""
from __future__ import annotations

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.material import TENSILE_LENGTH_GUARD

__all__ = ["REGULARIZATIONS", "cell_sizes", "length_scale_factors", "max_cell_size", "check_scaled_length",
           "check_regularization"]

#: Values of ``[material] regularization``.
REGULARIZATIONS = ("none", "crack_band")


def check_regularization(value) -> str:
    """The ``[material] regularization`` value, checked (InputError otherwise)."""
    if value not in REGULARIZATIONS:
        raise InputError(f"material.regularization = {value!r} is unknown; allowed: {', '.join(REGULARIZATIONS)}")
    return str(value)


def cell_sizes(vertices) -> np.ndarray:
    """(n,) characteristic size h = (6√2 V)^{1/3} of tetrahedra with (n, 4, 3) vertex coordinates, mm.

    h is the edge of the regular tetrahedron of the cell's volume V (for a regular cell the
    crack band width across it; the cube root of V would be 0.49 h). Choice and alternatives:
    docs/fe2.md, "Objective softening".
    """
    x = np.asarray(vertices, float)
    if x.ndim != 3 or x.shape[1:] != (4, 3):
        raise ValueError(f"cell_sizes: vertices must have shape (n, 4, 3), got {x.shape}")
    d = x[:, 1:, :] - x[:, :1, :]
    vol = np.abs(np.linalg.det(d)) / 6.0
    return np.cbrt(6.0 * np.sqrt(2.0) * vol)


def length_scale_factors(regularization: str, box_length: float, sizes) -> np.ndarray:
    """(n,) factors s = ℓt(cell)/ℓt: L/h for ``"crack_band"``, 1 for ``"none"``."""
    check_regularization(regularization)
    h = np.asarray(sizes, float)
    if regularization == "none":
        return np.ones(h.shape)
    if not np.all(h > 0):
        raise InputError(f"material.regularization = 'crack_band' needs cells of positive size, "
                         f"got min h = {h.min():g} mm")
    return float(box_length) / h


def max_cell_size(tensile_characteristic_length: float, box_length: float, max_edge: float) -> float:
    """h_max = χ ℓt L / ℓ_max (mm): the largest cell whose scaled ℓt keeps every facet edge of the RVE
    (longest ℓ_max) below the large-edge guard χ ℓt of the facet law."""
    return TENSILE_LENGTH_GUARD * float(tensile_characteristic_length) * float(box_length) / float(max_edge)


def check_scaled_length(tensile_characteristic_length: float, factor, box_length: float, max_edge: float,
                        global_cell=None) -> None:
    """InputError (one line with the numbers) if ℓt·s of a cell reaches the large-edge guard χ·ℓt·s ≤ ℓ_max.

    Below the guard the facet softening modulus H_t = 2E0/(ℓt/ℓ − 1) is finite and positive for
    every facet and the facet strengths are unchanged, so the pre-peak facet law is untouched.
    """
    s = np.atleast_1d(np.asarray(factor, float))
    lt = float(tensile_characteristic_length) * s
    bad = np.nonzero(TENSILE_LENGTH_GUARD * lt <= float(max_edge))[0]
    if bad.size:
        i = int(bad[np.argmin(s[bad])])
        cell = "" if global_cell is None else f" of cell {int(np.atleast_1d(global_cell)[i])}"
        h = float(box_length) / s[i]
        raise InputError(
            f"material.regularization = 'crack_band': the RVE{cell} (h = {h:.4g} mm) would get ℓt = "
            f"{lt[i]:.4g} mm ≤ ℓ_max/χ = {max_edge / TENSILE_LENGTH_GUARD:.4g} mm (longest facet edge "
            f"{max_edge:.4g} mm): refine the macro mesh to h < h_max = "
            f"{max_cell_size(tensile_characteristic_length, box_length, max_edge):.4g} mm")
