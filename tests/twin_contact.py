# SPDX-License-Identifier: MIT
"""Slow NumPy twin of :func:`hcg_fe2.ldpm.contact.contact_forces` (docs/contact.md, 'Geometry and gap' and 'Contact law').

Written from the equations, node by node with vector operations, sharing no code with the
Numba kernel. Returns new arrays instead of updating in place.
"""
from __future__ import annotations

import numpy as np


def twin_contact_forces(x, point, normal, axis_1, axis_2, half_size, k_n, k_t, mu, old: dict) -> dict:
    """old/new dicts with keys tangential_force, relative_position, normal_force, gap,
    friction_work, penalty_energy, force (the fields of ContactState)."""
    x = np.asarray(x, dtype=float)
    n = np.asarray(normal, dtype=float)
    proj = np.eye(3) - np.outer(n, n)
    nc = x.shape[0]
    k_n = np.broadcast_to(np.asarray(k_n, dtype=float), (nc,))
    k_t = np.broadcast_to(np.asarray(k_t, dtype=float), (nc,))
    new = {k: np.array(v, dtype=float, copy=True) for k, v in old.items()}
    for i in range(nc):
        rel = x[i] - np.asarray(point, dtype=float)
        slip = proj @ (rel - old["relative_position"][i])
        g = float(n @ rel)
        inside = abs(float(np.dot(axis_1, rel))) <= half_size[0] and abs(float(np.dot(axis_2, rel))) <= half_size[1]
        new["relative_position"][i] = rel
        new["gap"][i] = g
        if g < 0.0 and inside:
            fn = -k_n[i] * g
            trial = proj @ (old["tangential_force"][i] - k_t[i] * slip)
            size = float(np.linalg.norm(trial))
            if size > mu * fn:
                ft = mu * fn * trial / size
                new["friction_work"][i] = old["friction_work"][i] + mu * fn * (size - mu * fn) / k_t[i]
            else:
                ft = trial
            new["normal_force"][i] = fn
            new["tangential_force"][i] = ft
            new["penalty_energy"][i] = 0.5 * fn ** 2 / k_n[i] + 0.5 * float(ft @ ft) / k_t[i]
        else:
            new["normal_force"][i] = 0.0
            new["tangential_force"][i] = 0.0
            new["penalty_energy"][i] = 0.0
        new["force"][i] = new["normal_force"][i] * n + new["tangential_force"][i]
    return new
