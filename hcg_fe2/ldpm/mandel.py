# SPDX-License-Identifier: MIT
"""Mandel notation of symmetric second- and fourth-order tensors (plain NumPy).

One convention for the whole package: a symmetric tensor ``a`` is the vector
``[a11, a22, a33, √2 a23, √2 a13, √2 a12]`` (components in the order 11, 22, 33, 23, 13, 12),
so that ``σ_M · ε_M = σ : ε`` and a stiffness is a (6, 6) matrix ``C`` with ``σ_M = C ε_M``.
Used by the RVE (macro strain and homogenized stress), the FE² material contract and the macro
problem.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["SQRT2", "MANDEL_COMPONENTS", "MANDEL_PAIRS", "MANDEL_WEIGHTS", "mandel_from_tensor",
           "mandel_to_tensor", "mandel_to_tensor_rows", "mandel_dyads", "mandel_basis", "mandel_to_voigt_tangent"]

#: √2, the Mandel factor of the shear components.
SQRT2 = math.sqrt(2.0)
#: Names of the Mandel components, in order.
MANDEL_COMPONENTS = ("11", "22", "33", "23", "13", "12")
#: Mandel index pairs (i, j) of components 11, 22, 33, 23, 13, 12.
MANDEL_PAIRS = np.array([[0, 0], [1, 1], [2, 2], [1, 2], [0, 2], [0, 1]], dtype=np.int64)
#: Factor of each component on the tensor entry: (1, 1, 1, √2, √2, √2).
MANDEL_WEIGHTS = np.array([1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2])


def mandel_from_tensor(eps) -> np.ndarray:
    """(6,) Mandel vector ``[e11, e22, e33, √2 e23, √2 e13, √2 e12]`` of a symmetric (3, 3) tensor."""
    e = np.asarray(eps, dtype=np.float64)
    return np.array([e[0, 0], e[1, 1], e[2, 2], SQRT2 * e[1, 2], SQRT2 * e[0, 2], SQRT2 * e[0, 1]])


def mandel_to_tensor(e) -> np.ndarray:
    """(3, 3) symmetric tensor of a Mandel vector ``[e11, e22, e33, √2 e23, √2 e13, √2 e12]``."""
    v = np.asarray(e, dtype=np.float64)
    s = 1.0 / SQRT2
    return np.array([[v[0], s * v[5], s * v[4]], [s * v[5], v[1], s * v[3]], [s * v[4], s * v[3], v[2]]])


def mandel_to_tensor_rows(m) -> np.ndarray:
    """(k, 9) row-major 3 × 3 symmetric tensors of (k, 6) Mandel vectors."""
    m = np.asarray(m, float)
    s = 1.0 / SQRT2
    t = np.empty((m.shape[0], 3, 3))
    t[:, 0, 0], t[:, 1, 1], t[:, 2, 2] = m[:, 0], m[:, 1], m[:, 2]
    t[:, 1, 2] = t[:, 2, 1] = s * m[:, 3]
    t[:, 0, 2] = t[:, 2, 0] = s * m[:, 4]
    t[:, 0, 1] = t[:, 1, 0] = s * m[:, 5]
    return t.reshape(-1, 9)


def mandel_dyads(d) -> np.ndarray:
    """(k, 6) Mandel vectors of the dyads d ⊗ d of (k, 3) vectors (e.g. bar directions, principal axes)."""
    d = np.asarray(d, float).reshape(-1, 3)
    return np.column_stack([d[:, 0] ** 2, d[:, 1] ** 2, d[:, 2] ** 2, SQRT2 * d[:, 1] * d[:, 2],
                            SQRT2 * d[:, 0] * d[:, 2], SQRT2 * d[:, 0] * d[:, 1]])


def mandel_basis() -> np.ndarray:
    """(6, 3, 3) tensors dH/dE_c of the Mandel components (so that H = Σ_c E_c basis[c])."""
    b = np.zeros((6, 3, 3))
    for c, (i, j) in enumerate(MANDEL_PAIRS):
        if i == j:
            b[c, i, i] = 1.0
        else:
            b[c, i, j] = b[c, j, i] = 1.0 / SQRT2
    return b


def mandel_to_voigt_tangent(C) -> np.ndarray:
    """Voigt stiffness (engineering shear strains) of a Mandel stiffness: ``W⁻¹ C W⁻¹``."""
    return np.asarray(C, float) / np.outer(MANDEL_WEIGHTS, MANDEL_WEIGHTS)
