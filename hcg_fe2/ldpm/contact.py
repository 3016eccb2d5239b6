# SPDX-License-Identifier: MIT
"""Node-to-rigid-plane penalty contact with Coulomb friction (docs/contact.md, 'Geometry and gap' and 'Contact law').

Owns, on plain arrays, the contact forces that a flat rectangular rigid face (a loading or
support plate) exerts on a set of candidate nodes, and the per-node contact state (tangential
spring force, relative position at the last update, normal force, gap, friction work, penalty
energy). Does not own the selection of candidate nodes, the penalty stiffness, the plate
motion or any communication (``hcg_fe2.discrete.contact``).

Geometry. The face passes through the point p (reference point + plate displacement), has
the unit normal n pointing from the plate into the body, in-plane unit axes a1, a2 and half
sizes h1, h2 along them. For a node at x = X + u:

* gap g = n·(x − p); in-plane coordinates ξ_k = a_k·(x − p);
* the node is in contact if g < 0 and |ξ_1| ≤ h1 and |ξ_2| ≤ h2;
* normal force on the node f_n = −k_n g ≥ 0 along +n;
* tangential slip increment Δs = P[(x − p) − r_prev], P = I − n nᵀ, r_prev = x − p at the
  previous update (relative motion of the node with respect to the plate);
* elastic predictor f_t* = f_t,old − k_t Δs; if |f_t*| ≤ μ f_n the contact sticks (f_t = f_t*),
  otherwise it slips: f_t = μ f_n f_t*/|f_t*| and the friction work grows by
  μ f_n (|f_t*| − μ f_n)/k_t (the slip part of Δs times the friction force);
* out of contact f_n = f_t = 0 (the tangential spring is reset).

Force on the node f = f_n n + f_t (the force of the plate on the body); the penalty energy
stored in the node's springs is f_n²/(2 k_n) + |f_t|²/(2 k_t).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numba
import numpy as np

from hcg_fe2.errors import InputError


@dataclass
class ContactState:
    """Contact state of nc candidate nodes of one plate; float64 arrays.

    Attributes:
        tangential_force: (nc, 3) tangential (friction) force on the node, N (in the face plane).
        relative_position: (nc, 3) x − p at the last update, mm (reference of the next slip
            increment).
        normal_force: (nc,) f_n ≥ 0, N.
        gap: (nc,) g = n·(x − p) at the last update, mm (negative = penetration).
        friction_work: (nc,) accumulated friction (slip) work, N·mm.
        penalty_energy: (nc,) energy stored in the normal and tangential penalty springs, N·mm.
        force: (nc, 3) total contact force on the node f_n n + f_t, N.
    """

    tangential_force: np.ndarray
    relative_position: np.ndarray
    normal_force: np.ndarray
    gap: np.ndarray
    friction_work: np.ndarray
    penalty_energy: np.ndarray
    force: np.ndarray

    @classmethod
    def initial(cls, relative_position) -> "ContactState":
        """Open contact (no force) with the given reference relative positions x − p (nc, 3)."""
        r = np.array(relative_position, dtype=np.float64, order="C")
        if r.ndim != 2 or r.shape[1] != 3:
            raise InputError(f"relative_position must have shape (nc, 3), got {r.shape}")
        n = r.shape[0]
        return cls(tangential_force=np.zeros((n, 3)), relative_position=r, normal_force=np.zeros(n),
                   gap=np.zeros(n), friction_work=np.zeros(n), penalty_energy=np.zeros(n),
                   force=np.zeros((n, 3)))

    @property
    def n_nodes(self) -> int:
        return int(self.normal_force.shape[0])

    def copy(self) -> "ContactState":
        return ContactState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def check(self, n: int) -> None:
        for f in fields(self):
            a = getattr(self, f.name)
            shape = (n, 3) if f.name in ("tangential_force", "relative_position", "force") else (n,)
            if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64 \
                    or not a.flags.c_contiguous:
                raise InputError(f"ContactState.{f.name} must be a C-contiguous float64 array of shape "
                                 f"{shape}, got {getattr(a, 'shape', None)} {getattr(a, 'dtype', None)}")


@numba.njit(cache=True)
def _contact_kernel(x, point, normal, axis_1, axis_2, half_1, half_2, k_n, k_t, mu,
                    ft, rel, fn, gap, work, energy, force):
    nc = x.shape[0]
    d = np.empty(3)
    ds = np.empty(3)
    trial = np.empty(3)
    for i in range(nc):
        for k in range(3):
            d[k] = x[i, k] - point[k]
        g = 0.0
        xi1 = 0.0
        xi2 = 0.0
        for k in range(3):
            g += normal[k] * d[k]
            xi1 += axis_1[k] * d[k]
            xi2 += axis_2[k] * d[k]
        # tangential slip increment relative to the plate, projected on the face plane
        for k in range(3):
            ds[k] = d[k] - rel[i, k]
        dn = normal[0] * ds[0] + normal[1] * ds[1] + normal[2] * ds[2]
        for k in range(3):
            ds[k] -= dn * normal[k]
        for k in range(3):
            rel[i, k] = d[k]
        gap[i] = g
        if g < 0.0 and abs(xi1) <= half_1 and abs(xi2) <= half_2:
            f_n = -k_n[i] * g
            for k in range(3):
                trial[k] = ft[i, k] - k_t[i] * ds[k]
            tn = normal[0] * trial[0] + normal[1] * trial[1] + normal[2] * trial[2]
            for k in range(3):
                trial[k] -= tn * normal[k]     # keep the spring force in the plane
            size = math.sqrt(trial[0] * trial[0] + trial[1] * trial[1] + trial[2] * trial[2])
            limit = mu * f_n
            if size > limit:
                scale = limit / size
                work[i] += limit * (size - limit) / k_t[i]
                for k in range(3):
                    ft[i, k] = trial[k] * scale
            else:
                for k in range(3):
                    ft[i, k] = trial[k]
            fn[i] = f_n
            t2 = ft[i, 0] * ft[i, 0] + ft[i, 1] * ft[i, 1] + ft[i, 2] * ft[i, 2]
            energy[i] = 0.5 * f_n * f_n / k_n[i] + 0.5 * t2 / k_t[i]
        else:
            fn[i] = 0.0
            energy[i] = 0.0
            for k in range(3):
                ft[i, k] = 0.0
        for k in range(3):
            force[i, k] = fn[i] * normal[k] + ft[i, k]


def _vec3(name, v) -> np.ndarray:
    a = np.ascontiguousarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be a finite 3-vector, got {v!r}")
    return a


def contact_forces(x, point, normal, axis_1, axis_2, half_size, k_n, k_t, friction,
                   state: ContactState) -> np.ndarray:
    """Update the contact state of nc nodes against a rigid rectangular face; return the forces.

    Args:
        x: (nc, 3) current node positions X + u, mm.
        point: (3,) current reference point p of the face, mm.
        normal: (3,) unit normal n from the plate into the body.
        axis_1, axis_2: (3,) in-plane unit axes (orthogonal to n and to each other).
        half_size: (2,) half sizes h1, h2 of the rectangle along axis_1, axis_2, mm (> 0).
        k_n, k_t: (nc,) normal and tangential penalty stiffnesses, N/mm (> 0).
        friction: Coulomb coefficient μ ≥ 0.
        state: :class:`ContactState`, updated in place.

    Returns:
        ``state.force``: (nc, 3) contact forces of the plate on the nodes, N.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"x must have shape (nc, 3), got {x.shape}")
    nc = x.shape[0]
    state.check(nc)
    p, n, a1, a2 = (_vec3(k, v) for k, v in (("point", point), ("normal", normal), ("axis_1", axis_1),
                                             ("axis_2", axis_2)))
    frame = np.stack([n, a1, a2])
    if float(np.abs(frame @ frame.T - np.eye(3)).max()) > 1e-10:  # (np.allclose costs ~0.1 ms a call)
        raise InputError("normal, axis_1, axis_2 must be orthonormal")
    h = np.asarray(half_size, dtype=np.float64)
    if h.shape != (2,) or not np.all(h > 0.0):
        raise InputError(f"half_size = {half_size!r} must be two sizes > 0 mm")
    kn = np.ascontiguousarray(np.broadcast_to(np.asarray(k_n, dtype=np.float64), (nc,)))
    kt = np.ascontiguousarray(np.broadcast_to(np.asarray(k_t, dtype=np.float64), (nc,)))
    if nc and not (np.all(kn > 0.0) and np.all(kt > 0.0) and np.all(np.isfinite(kn)) and np.all(np.isfinite(kt))):
        raise InputError("penalty stiffnesses k_n, k_t must be finite and > 0 N/mm")
    mu = float(friction)
    if not (math.isfinite(mu) and mu >= 0.0):
        raise InputError(f"friction = {friction!r} must be finite and >= 0")
    s = state
    _contact_kernel(x, p, n, a1, a2, float(h[0]), float(h[1]), kn, kt, mu, s.tangential_force,
                    s.relative_position, s.normal_force, s.gap, s.friction_work, s.penalty_energy, s.force)
    return s.force


def contact_stiffness_rows(normal, k_n, k_t) -> np.ndarray:
    """(nc, 3) absolute row sums of the contact stiffness k_n n nᵀ + k_t (I − n nᵀ), N/mm."""
    n = _vec3("normal", normal)
    kn = np.asarray(k_n, dtype=np.float64)[:, None, None]
    kt = np.asarray(k_t, dtype=np.float64)[:, None, None]
    nn = np.outer(n, n)[None]
    k = kn * nn + kt * (np.eye(3)[None] - nn)
    return np.abs(k).sum(axis=2)
