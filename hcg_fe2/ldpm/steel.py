# SPDX-License-Identifier: MIT
"""Steel reinforcement bars: 2-node fibre beam elements with 1D J2 plasticity (Numba kernels).

Owns the steel material record (:class:`SteelMaterial`), the fibre discretisation of a bar
cross-section (:class:`FibreSection`), the plain-array element set (:class:`BarElements`), the
per-element state (:class:`SteelState`), and the kernels: internal nodal forces with the
strain-driven update of the fibres (:func:`bar_forces`), the 1D return mapping they share
with the smeared steel of FE² (:func:`j2_return_1d`, :func:`uniaxial_j2`), elastic element stiffness, lumped mass,
Gershgorin row sums and the stable explicit step of the bar DOFs. Does not own the bond of the
bars to the concrete, the time integrator or any MPI bookkeeping. Theory: ``docs/reinforcement.md``,
section "Steel beam element".

Kinematics (small displacements and rotations, frame fixed in the reference configuration).
Element e joins bar nodes i → j, length L, frame rows (e1, e2, e3), e1 = (x_j − x_i)/L,
e2 = the part of the reference vector orthogonal to e1 (normalised), e3 = e1 × e2. Nodal DOFs
are (u, θ) in global components, storage order ``6 n + (ux, uy, uz, θx, θy, θz)`` as in
``hcg_fe2.ldpm.forces``. With local components a_k = e_k · a, Δa = a_j − a_i and the mean
rotation θ̄ = (θ_i + θ_j)/2, the generalised strains at the mid-point (Timoshenko, linear
interpolation, one-point integration) are, in the order of ``SteelState.strain``::

    ε0 = Δu_1/L   κ1 = Δθ_1/L   κ2 = Δθ_2/L   κ3 = Δθ_3/L
    γ2 = Δu_2/L − θ̄_3          γ3 = Δu_3/L + θ̄_2

A rigid motion u = c + ω × x, θ = ω gives exactly zero strains. The section point (y, z), at
y e2 + z e3 from the axis, has axial strain ε_f = ε0 − y κ3 + z κ2; the conjugate resultants are
N = Σ A_f σ_f, M2 = Σ A_f σ_f z, M3 = −Σ A_f σ_f y, torsion T = G J κ1, shears V2 = G A_s γ2,
V3 = G A_s γ3 (elastic). The internal (resisting) force vector is f = L Bᵀ s, s = (N, T, M2, M3,
V2, V3), with the sign convention of ``hcg_fe2.ldpm.forces``: M q̈ = f_ext − f_int.

Fibre law: total-strain J2 return mapping from the committed state (Simo & Hughes 1998,
Computational Inelasticity, Springer, ch. 1): σ* = E(ε_f − εp_n), f = |σ*| − (f_y + H α_n);
if f > 0: Δγ = f/(E + H), σ = σ* − E Δγ sign σ*, εp = εp_n + Δγ sign σ*, α = α_n + Δγ
(consistent tangent E H/(E + H)). Plastic work increment A_f L Δγ (f_y + H(α_n + Δγ/2)): the
exact dissipation of linear hardening over the step (the mean of the flow stress at the start
and end of the step times the plastic strain increment), ≥ 0. Internal work increment
L ½(s_n + s)·(e − e_n): the trapezoidal work of the internal forces, Σ_e internal_work equals
Σ_steps ½(f_n + f)·Δq.

Explicit stability (central differences, lumped mass ρAL/2 per node, rotational inertia
ρL/2·(J e1e1 + I2 e2e2 + I3 e3e3) per node, times a user factor s ≥ 1 on the rotations):

* axial and bending modes of one element: ω = 2c/L, c = √(E/ρ), i.e. Δt ≤ L/c
  (5.05e6 mm/s for steel: L = 10 mm gives 1.98e-6 s);
* shear–rotation mode (θ_i = θ_j, u = 0, γ = −θ): ω² = G A_s /(s ρ I), i.e.
  Δt ≤ 2 √(s ρ I/(G A_s)), independent of L: for a circular bar 2 √(s ρ/(0.9·16 G)) d
  (d = 10 mm, s = 1: 1.68e-6 s). This mode governs short elements of thick bars; scaling the
  rotational inertia by s raises it by √s (common practice; report s);
* :func:`stiffness_row_sums` gives the absolute row sums for the Gershgorin bound of the
  assembled system (a lower bound of the exact critical step); :func:`bar_time_step` reports,
  for the bar DOFs alone, that bound, the element-by-element eigenvalue bound and the two
  estimates above. The plain row-sum bound is pessimistic for short elements: the shear
  coupling G A_s/2 (N/rad) adds to the translational rows, e.g. 8 elements of L = 10 mm,
  d = 10 mm: Gershgorin 1.14e-6 s, element bound 1.59e-6 s, exact 1.71e-6 s, L/c = 1.98e-6 s;
* :func:`required_rotational_inertia_scaling` returns the factor s that lifts the rotational
  rows of the Gershgorin bound to a target step (the translational rows do not depend on s).

Kernels use ``error_model="numpy"``; all per-element old state is read before new state is
written, so ``state_new`` may be ``state_old`` (in-place update in the explicit loop).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.ldpm.forces import StableTimeStep, stable_time_step

# ----------------------------------------------------------------------------------------------
# per-element parameter array layout (BarElements.params[:, S_*])
# ----------------------------------------------------------------------------------------------

S_E = 0      # Young's modulus E, MPa
S_G = 1      # shear modulus G = E/(2(1 + ν)), MPa
S_FY = 2     # yield stress f_y, MPa
S_H = 3      # linear isotropic hardening modulus H, MPa
S_RHO = 4    # density ρ, t/mm³
#: Number of columns of ``BarElements.params``.
N_STEEL_PARAMS = 5

# generalised strain / stress components (SteelState.strain columns)
G_AXIAL = 0    # ε0 ↔ N
G_TWIST = 1    # κ1 ↔ T
G_KAPPA2 = 2   # κ2 ↔ M2
G_KAPPA3 = 3   # κ3 ↔ M3
G_GAMMA2 = 4   # γ2 ↔ V2
G_GAMMA3 = 5   # γ3 ↔ V3
#: Names of the generalised strain components, in storage order.
STRAIN_NAMES = ("axial", "twist", "kappa2", "kappa3", "gamma2", "gamma3")


@dataclass(frozen=True)
class SteelMaterial:
    """Reinforcing steel (units MPa, t/mm³); validated on construction.

    Attributes:
        youngs_modulus: E, MPa, finite > 0 (default 200 GPa).
        poisson_ratio: ν, in (−1, 0.5) (default 0.3); G = E/(2(1 + ν)).
        yield_stress: f_y, MPa, finite > 0.
        hardening_modulus: H, linear isotropic hardening modulus, MPa, finite ≥ 0
            (default 1500 MPa; 0 = perfect plasticity).
        density: ρ, t/mm³, finite > 0 (default 7.85e-9 = 7850 kg/m³).
    """

    youngs_modulus: float = 2.0e5
    poisson_ratio: float = 0.3
    yield_stress: float = 376.0
    hardening_modulus: float = 1500.0
    density: float = 7.85e-9

    def __post_init__(self):
        def setf(name, value):
            object.__setattr__(self, name, value)

        setf("youngs_modulus", require_positive("youngs_modulus (E_s)", self.youngs_modulus,
                                                "MPa"))
        setf("poisson_ratio", require_range("poisson_ratio (ν)", self.poisson_ratio, -1.0, 0.5,
                                            low_open=True, high_open=True))
        setf("yield_stress", require_positive("yield_stress (f_y)", self.yield_stress, "MPa"))
        setf("hardening_modulus", require_range("hardening_modulus (H)", self.hardening_modulus,
                                                0.0, math.inf, high_open=True, unit="MPa"))
        setf("density", require_positive("density (ρ)", self.density, "t/mm³"))

    @property
    def shear_modulus(self) -> float:
        """G = E/(2(1 + ν)), MPa."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def tangent_modulus(self) -> float:
        """Elasto-plastic (consistent) tangent E H/(E + H), MPa."""
        e, h = self.youngs_modulus, self.hardening_modulus
        return e * h / (e + h)

    @property
    def yield_strain(self) -> float:
        """ε_y = f_y/E."""
        return self.yield_stress / self.youngs_modulus

    @property
    def wave_speed(self) -> float:
        """Bar wave speed c = √(E/ρ), mm/s."""
        return math.sqrt(self.youngs_modulus / self.density)

    def to_array(self) -> np.ndarray:
        """(N_STEEL_PARAMS,) kernel vector, indices ``S_*``."""
        p = np.zeros(N_STEEL_PARAMS)
        p[S_E] = self.youngs_modulus
        p[S_G] = self.shear_modulus
        p[S_FY] = self.yield_stress
        p[S_H] = self.hardening_modulus
        p[S_RHO] = self.density
        return p


def _as_1d(name, a):
    try:
        v = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a 1-D array of numbers") from None
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be a non-empty finite 1-D array, got shape {v.shape}")
    return v


@dataclass
class FibreSection:
    """Fibre discretisation of a bar cross-section (mm, mm², mm⁴).

    Attributes:
        fibre_y, fibre_z: (nf,) fibre positions along e2, e3 from the bar axis, mm.
        fibre_area: (nf,) fibre areas, mm², ≥ 0 (Σ > 0).
        area: A, mm² (= Σ fibre_area for :meth:`circular`).
        inertia_2: I2 = Σ A_f z², second moment for bending with κ2, mm⁴.
        inertia_3: I3 = Σ A_f y², second moment for bending with κ3, mm⁴.
        torsion_constant: J, mm⁴ (2I for a circle).
        shear_area: A_s, mm² (0.9 A unless given).
        diameter: d, mm, of a circular bar (NaN otherwise).
    """

    fibre_y: np.ndarray
    fibre_z: np.ndarray
    fibre_area: np.ndarray
    area: float
    inertia_2: float
    inertia_3: float
    torsion_constant: float
    shear_area: float
    diameter: float = math.nan

    def __post_init__(self):
        self.fibre_y = _as_1d("fibre_y", self.fibre_y)
        self.fibre_z = _as_1d("fibre_z", self.fibre_z)
        self.fibre_area = _as_1d("fibre_area", self.fibre_area)
        nf = self.fibre_y.size
        if self.fibre_z.size != nf or self.fibre_area.size != nf:
            raise InputError(f"fibre_y, fibre_z, fibre_area must have equal lengths, got "
                             f"{nf}, {self.fibre_z.size}, {self.fibre_area.size}")
        if np.any(self.fibre_area < 0.0) or not np.sum(self.fibre_area) > 0.0:
            raise InputError("fibre_area must be >= 0 with a positive sum")
        self.area = require_positive("area (A)", self.area, "mm²")
        self.inertia_2 = require_positive("inertia_2 (I2)", self.inertia_2, "mm⁴")
        self.inertia_3 = require_positive("inertia_3 (I3)", self.inertia_3, "mm⁴")
        self.torsion_constant = require_positive("torsion_constant (J)", self.torsion_constant,
                                                 "mm⁴")
        self.shear_area = require_positive("shear_area (A_s)", self.shear_area, "mm²")

    @property
    def n_fibres(self) -> int:
        return int(self.fibre_y.size)

    @classmethod
    def circular(cls, *, diameter=None, area=None, n_rings: int = 2, n_per_ring: int = 8,
                 shear_area=None, shear_factor: float = 0.9) -> "FibreSection":
        """Circular bar of diameter d (or area A = π d²/4): ``n_rings`` equal-area annuli of
        ``n_per_ring`` equal fibres each.

        Ring k (1-based) of the annulus between R√((k−1)/n_r) and R√(k/n_r) sits at the
        annulus' radius of gyration r_k = R √((2k − 1)/(2 n_r)), so that
        Σ A_f r_f² = ∫ r² dA = π d⁴/32 exactly; fibres at the staggered angles
        φ = 2π(m + o_k)/n_per_ring, o_k = ¼ on odd and ½ on even rings, give
        Σ A_f y² = Σ A_f z² = I = π d⁴/64 exactly (to round-off),
        Σ A_f y = Σ A_f z = Σ A_f y z = 0 (n_per_ring ≥ 3). J = 2I, A_s = shear_factor·A unless
        ``shear_area`` is given.
        """
        if (diameter is None) == (area is None):
            raise InputError("FibreSection.circular: give exactly one of diameter or area")
        if diameter is not None:
            d = require_positive("diameter (d)", diameter, "mm")
        else:
            d = math.sqrt(4.0 * require_positive("area (A)", area, "mm²") / math.pi)
        if isinstance(n_rings, bool) or int(n_rings) != n_rings or n_rings < 1:
            raise InputError(f"n_rings = {n_rings!r} must be an integer >= 1")
        if isinstance(n_per_ring, bool) or int(n_per_ring) != n_per_ring or n_per_ring < 3:
            raise InputError(f"n_per_ring = {n_per_ring!r} must be an integer >= 3")
        n_rings = int(n_rings)
        n_per_ring = int(n_per_ring)
        big_r = 0.5 * d
        a_tot = math.pi * d * d / 4.0
        inertia = math.pi * d ** 4 / 64.0
        fa = a_tot / (n_rings * n_per_ring)
        ys, zs = [], []
        for k in range(1, n_rings + 1):
            r = big_r * math.sqrt((2.0 * k - 1.0) / (2.0 * n_rings))
            shift = 0.5 if k % 2 == 1 else 1.0
            for m in range(n_per_ring):
                phi = 2.0 * math.pi * (m + 0.5 * shift) / n_per_ring
                ys.append(r * math.cos(phi))
                zs.append(r * math.sin(phi))
        if shear_area is None:
            a_s = require_range("shear_factor", shear_factor, 0.0, 1.0, low_open=True) * a_tot
        else:
            a_s = require_positive("shear_area (A_s)", shear_area, "mm²")
        return cls(fibre_y=np.array(ys), fibre_z=np.array(zs),
                   fibre_area=np.full(n_rings * n_per_ring, fa), area=a_tot,
                   inertia_2=inertia, inertia_3=inertia, torsion_constant=2.0 * inertia,
                   shear_area=a_s, diameter=d)

    def plastic_moment(self, yield_stress: float, axis: int = 3) -> float:
        """Fully plastic moment of the fibre section Σ A_f |y| f_y (axis 3) or Σ A_f |z| f_y
        (axis 2), N·mm (H = 0)."""
        c = self.fibre_y if axis == 3 else self.fibre_z
        return float(np.sum(self.fibre_area * np.abs(c)) * yield_stress)


@dataclass
class BarElements:
    """ne 2-node steel beam elements over nb bar nodes (plain arrays, float64 / int64).

    Attributes:
        node_i, node_j: (ne,) bar-node indices of the two ends.
        length: (ne,) L, mm.
        frame: (ne, 3, 3) rows e1 (along i → j), e2, e3 (right-handed, orthonormal).
        fibre_y, fibre_z, fibre_area: (ne, nf) fibre positions (mm) and areas (mm²); sections
            with fewer fibres are padded with zero-area fibres.
        area, inertia_2, inertia_3, torsion_constant, shear_area: (ne,) section constants
            (mm², mm⁴); ``inertia_2``/``inertia_3`` are the fibre sums Σ A_f z², Σ A_f y².
        params: (ne, N_STEEL_PARAMS) material columns ``S_E, S_G, S_FY, S_H, S_RHO``.
        n_nodes: nb.
    """

    node_i: np.ndarray
    node_j: np.ndarray
    length: np.ndarray
    frame: np.ndarray
    fibre_y: np.ndarray
    fibre_z: np.ndarray
    fibre_area: np.ndarray
    area: np.ndarray
    inertia_2: np.ndarray
    inertia_3: np.ndarray
    torsion_constant: np.ndarray
    shear_area: np.ndarray
    params: np.ndarray
    n_nodes: int

    @property
    def n_elements(self) -> int:
        return int(self.node_i.shape[0])

    @property
    def n_fibres(self) -> int:
        return int(self.fibre_area.shape[1])

    @classmethod
    def from_nodes(cls, x, connectivity, sections, materials, element_section=None,
                   element_material=None, reference_vector=None) -> "BarElements":
        """Build elements from bar-node coordinates.

        Args:
            x: (nb, 3) bar-node coordinates, mm.
            connectivity: (ne, 2) node indices (i, j), i ≠ j.
            sections: one FibreSection or a list of them.
            materials: one SteelMaterial or a list of them.
            element_section, element_material: (ne,) indices into the lists (default 0).
            reference_vector: (3,) or (ne, 3) vector in the e1–e2 plane; default global z,
                or global x for elements within ~25° of z.
        """
        xx = np.ascontiguousarray(x, dtype=np.float64)
        if xx.ndim != 2 or xx.shape[1] != 3 or not np.all(np.isfinite(xx)):
            raise InputError(f"x must be a finite (nb, 3) array, got shape {xx.shape}")
        nb = xx.shape[0]
        conn = np.asarray(connectivity)
        if conn.ndim != 2 or conn.shape[1] != 2 or conn.shape[0] == 0 \
                or not np.issubdtype(conn.dtype, np.integer):
            raise InputError(f"connectivity must be a non-empty integer (ne, 2) array, got "
                             f"shape {conn.shape} dtype {conn.dtype}")
        conn = conn.astype(np.int64)
        ne = conn.shape[0]
        if conn.min() < 0 or conn.max() >= nb:
            raise InputError(f"connectivity entries must lie in [0, {nb - 1}]")
        if np.any(conn[:, 0] == conn[:, 1]):
            raise InputError("connectivity: an element joins a node to itself")
        secs = [sections] if isinstance(sections, FibreSection) else list(sections)
        mats = [materials] if isinstance(materials, SteelMaterial) else list(materials)
        if not secs or not all(isinstance(s, FibreSection) for s in secs):
            raise InputError("sections must be a FibreSection or a non-empty list of them")
        if not mats or not all(isinstance(m, SteelMaterial) for m in mats):
            raise InputError("materials must be a SteelMaterial or a non-empty list of them")

        def index(name, idx, n):
            if idx is None:
                if n != 1:
                    raise InputError(f"{name} is required when {n} choices are given")
                return np.zeros(ne, dtype=np.int64)
            a = np.asarray(idx)
            if a.shape != (ne,) or not np.issubdtype(a.dtype, np.integer) \
                    or a.min() < 0 or a.max() >= n:
                raise InputError(f"{name} must be an integer (ne,) array in [0, {n - 1}]")
            return a.astype(np.int64)

        isec = index("element_section", element_section, len(secs))
        imat = index("element_material", element_material, len(mats))

        d = xx[conn[:, 1]] - xx[conn[:, 0]]
        length = np.linalg.norm(d, axis=1)
        if not np.all(length > 0.0):
            k = int(np.argmin(length))
            raise InputError(f"element {k} has zero length (coincident nodes)")
        e1 = d / length[:, None]
        if reference_vector is None:
            ref = np.where((np.abs(e1[:, 2]) < 0.9)[:, None], np.array([0.0, 0.0, 1.0]),
                           np.array([1.0, 0.0, 0.0]))
        else:
            ref = np.asarray(reference_vector, dtype=np.float64)
            if ref.shape == (3,):
                ref = np.broadcast_to(ref, (ne, 3))
            if ref.shape != (ne, 3) or not np.all(np.isfinite(ref)):
                raise InputError("reference_vector must be a finite (3,) or (ne, 3) array")
        v = ref - np.sum(ref * e1, axis=1)[:, None] * e1
        nv = np.linalg.norm(v, axis=1)
        nref = np.linalg.norm(ref, axis=1)
        bad = ~(nv > 1e-6 * nref)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise InputError(f"reference_vector of element {k} is zero or parallel to the bar")
        e2 = v / nv[:, None]
        e3 = np.cross(e1, e2)
        frame = np.ascontiguousarray(np.stack([e1, e2, e3], axis=1))

        nf = max(s.n_fibres for s in secs)
        fy = np.zeros((ne, nf))
        fz = np.zeros((ne, nf))
        fa = np.zeros((ne, nf))
        for k, s in enumerate(secs):
            sel = isec == k
            fy[sel, :s.n_fibres] = s.fibre_y
            fz[sel, :s.n_fibres] = s.fibre_z
            fa[sel, :s.n_fibres] = s.fibre_area

        def sec_attr(name):
            return np.array([getattr(s, name) for s in secs])[isec]

        params = np.ascontiguousarray(np.stack([m.to_array() for m in mats])[imat])
        return cls(node_i=np.ascontiguousarray(conn[:, 0]), node_j=np.ascontiguousarray(conn[:, 1]),
                   length=length, frame=frame, fibre_y=fy, fibre_z=fz, fibre_area=fa,
                   area=np.sum(fa, axis=1), inertia_2=np.sum(fa * fz * fz, axis=1),
                   inertia_3=np.sum(fa * fy * fy, axis=1),
                   torsion_constant=sec_attr("torsion_constant"),
                   shear_area=sec_attr("shear_area"), params=params, n_nodes=nb)


@dataclass
class SteelState:
    """State of ne bar elements with nf fibres each (one mid-point section per element).

    Attributes:
        fibre_stress: (ne, nf) σ_f, MPa.
        fibre_plastic_strain: (ne, nf) εp_f (signed).
        fibre_hardening: (ne, nf) α_f = accumulated |Δεp| (≥ 0).
        strain: (ne, 6) generalised strains (ε0, κ1, κ2, κ3, γ2, γ3), columns ``G_*``
            (–, 1/mm, –).
        axial_force: (ne,) N, N.
        moments: (ne, 3) (T, M2, M3), N·mm.
        shear_force: (ne, 2) (V2, V3), N.
        internal_work: (ne,) accumulated L ½(s_n + s)·Δe, N·mm.
        plastic_work: (ne,) accumulated Σ_f A_f L Δγ (f_y + H(α_n + Δγ/2)), N·mm (≥ 0).
    """

    fibre_stress: np.ndarray
    fibre_plastic_strain: np.ndarray
    fibre_hardening: np.ndarray
    strain: np.ndarray
    axial_force: np.ndarray
    moments: np.ndarray
    shear_force: np.ndarray
    internal_work: np.ndarray
    plastic_work: np.ndarray

    @classmethod
    def zeros(cls, ne: int, nf: int) -> "SteelState":
        ne = int(ne)
        nf = int(nf)
        if ne < 0 or nf < 1:
            raise InputError(f"SteelState.zeros: ne = {ne} must be >= 0 and nf = {nf} >= 1")
        return cls(fibre_stress=np.zeros((ne, nf)), fibre_plastic_strain=np.zeros((ne, nf)),
                   fibre_hardening=np.zeros((ne, nf)), strain=np.zeros((ne, 6)),
                   axial_force=np.zeros(ne), moments=np.zeros((ne, 3)),
                   shear_force=np.zeros((ne, 2)), internal_work=np.zeros(ne),
                   plastic_work=np.zeros(ne))

    @classmethod
    def for_elements(cls, elements: BarElements) -> "SteelState":
        """Virgin state sized for ``elements``."""
        return cls.zeros(elements.n_elements, elements.n_fibres)

    def copy(self) -> "SteelState":
        return SteelState(**{k: getattr(self, k).copy() for k in _STATE_FIELDS})

    def copy_from(self, other: "SteelState") -> None:
        """Overwrite in place with ``other`` (commit/revert)."""
        for k in _STATE_FIELDS:
            np.copyto(getattr(self, k), getattr(other, k))

    def check(self, ne: int, nf: int) -> None:
        """Raise InputError unless every array is C-contiguous float64 of the right shape."""
        shapes = {"fibre_stress": (ne, nf), "fibre_plastic_strain": (ne, nf),
                  "fibre_hardening": (ne, nf), "strain": (ne, 6), "axial_force": (ne,),
                  "moments": (ne, 3), "shear_force": (ne, 2), "internal_work": (ne,),
                  "plastic_work": (ne,)}
        for k, shape in shapes.items():
            a = getattr(self, k)
            if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64 \
                    or not a.flags.c_contiguous:
                raise InputError(f"SteelState.{k} must be a C-contiguous float64 array of shape "
                                 f"{shape}, got {getattr(a, 'shape', None)}")


_STATE_FIELDS = ("fibre_stress", "fibre_plastic_strain", "fibre_hardening", "strain",
                 "axial_force", "moments", "shear_force", "internal_work", "plastic_work")


# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------

@numba.njit(cache=True, error_model="numpy", inline="always")
def j2_return_1d(emod, hmod, fy, inv_eh, eps, ep_n, alpha_n):
    """1D J2 return mapping with linear isotropic hardening (docs/reinforcement.md, "Steel law").

    Total-strain update from the committed state: σ* = E(ε − εp_n), φ = |σ*| − (f_y + H α_n);
    if φ > 0: Δγ = φ/(E + H), σ = σ* − E Δγ sign σ*, εp = εp_n + Δγ sign σ*, α = α_n + Δγ.
    The consistent tangent is E if Δγ = 0 and E H/(E + H) otherwise. Shared by the fibres of the
    bar elements and the smeared steel of FE² (:func:`uniaxial_j2_kernel`).

    Args:
        emod, hmod, fy: E, H, f_y (MPa); inv_eh: 1/(E + H).
        eps, ep_n, alpha_n: total strain, committed plastic strain and hardening variable.

    Returns:
        (σ, εp, α, Δγ).
    """
    sig = emod * (eps - ep_n)
    phi = abs(sig) - (fy + hmod * alpha_n)
    if phi > 0.0:
        dg = phi * inv_eh
        sgn = 1.0 if sig > 0.0 else -1.0
        return sig - emod * dg * sgn, ep_n + dg * sgn, alpha_n + dg, dg
    return sig, ep_n, alpha_n, 0.0


@numba.njit(cache=True, error_model="numpy")
def uniaxial_j2_kernel(eps, ep_n, alpha_n, emod, hmod, fy, o_sig, o_ep, o_alpha, o_tangent):
    """Vectorised :func:`j2_return_1d` over m independent 1D points (smeared steel layers).

    Args:
        eps, ep_n, alpha_n: (m,) total strain, committed plastic strain and hardening variable.
        emod, hmod, fy: (m,) E, H, f_y, MPa.
        o_sig, o_ep, o_alpha, o_tangent: (m,) outputs: stress (MPa), trial εp, trial α and the
            consistent tangent dσ/dε (MPa).
    """
    for k in range(eps.shape[0]):
        e = emod[k]
        h = hmod[k]
        sig, ep, al, dg = j2_return_1d(e, h, fy[k], 1.0 / (e + h), eps[k], ep_n[k], alpha_n[k])
        o_sig[k] = sig
        o_ep[k] = ep
        o_alpha[k] = al
        o_tangent[k] = e * h / (e + h) if dg > 0.0 else e


def uniaxial_j2(strain, plastic_strain, hardening, youngs_modulus, hardening_modulus, yield_stress):
    """1D J2 plasticity with linear isotropic hardening at m points (no state is modified).

    The law of the bar fibres (docs/reinforcement.md, "Steel law: J2 return mapping").

    Args:
        strain: (m,) total strain.
        plastic_strain, hardening: (m,) committed εp and α (α ≥ 0).
        youngs_modulus, hardening_modulus, yield_stress: (m,) or scalars E, H, f_y (MPa).

    Returns:
        (stress, plastic_strain, hardening, tangent): (m,) arrays; the trial state of the step
        and the consistent tangent dσ/dε (E elastic, E H/(E + H) plastic).
    """
    eps = np.ascontiguousarray(strain, dtype=np.float64).reshape(-1)
    m = eps.shape[0]

    def col(name, a):
        v = np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), (m,)))
        if not np.all(np.isfinite(v)):
            raise InputError(f"uniaxial_j2: {name} must be finite")
        return v

    ep, al = col("plastic_strain", plastic_strain), col("hardening", hardening)
    e, h, fy = col("youngs_modulus", youngs_modulus), col("hardening_modulus", hardening_modulus), \
        col("yield_stress", yield_stress)
    out = [np.empty(m) for _ in range(4)]
    uniaxial_j2_kernel(eps, ep, al, e, h, fy, *out)
    return tuple(out)


@numba.njit(cache=True, error_model="numpy")
def _strains(e, u, theta, node_i, node_j, length, frame):
    """Generalised strains (ε0, κ1, κ2, κ3, γ2, γ3) of element e."""
    i = node_i[e]
    j = node_j[e]
    inv_l = 1.0 / length[e]
    du1 = 0.0
    du2 = 0.0
    du3 = 0.0
    dt1 = 0.0
    dt2 = 0.0
    dt3 = 0.0
    mt2 = 0.0
    mt3 = 0.0
    for c in range(3):
        du = u[j, c] - u[i, c]
        dt = theta[j, c] - theta[i, c]
        mt = 0.5 * (theta[j, c] + theta[i, c])
        du1 += frame[e, 0, c] * du
        du2 += frame[e, 1, c] * du
        du3 += frame[e, 2, c] * du
        dt1 += frame[e, 0, c] * dt
        dt2 += frame[e, 1, c] * dt
        dt3 += frame[e, 2, c] * dt
        mt2 += frame[e, 1, c] * mt
        mt3 += frame[e, 2, c] * mt
    return (du1 * inv_l, dt1 * inv_l, dt2 * inv_l, dt3 * inv_l,
            du2 * inv_l - mt3, du3 * inv_l + mt2)


@numba.njit(cache=True, error_model="numpy")
def _bar_forces_kernel(u, theta, node_i, node_j, length, frame, fibre_y, fibre_z, fibre_area,
                       torsion_constant, shear_area, params,
                       o_sig, o_ep, o_alpha, o_strain, o_n, o_m, o_v, o_work, o_wp,
                       n_sig, n_ep, n_alpha, n_strain, n_n, n_m, n_v, n_work, n_wp, out):
    ne = node_i.shape[0]
    nf = fibre_area.shape[1]
    for e in range(ne):
        eps0, k1, k2, k3, g2, g3 = _strains(e, u, theta, node_i, node_j, length, frame)
        ell = length[e]
        emod = params[e, S_E]
        gmod = params[e, S_G]
        fy = params[e, S_FY]
        hmod = params[e, S_H]
        inv_eh = 1.0 / (emod + hmod)
        # old resultants and strains (read before any write: in-place safe)
        s0_o = o_n[e]
        s1_o = o_m[e, 0]
        s2_o = o_m[e, 1]
        s3_o = o_m[e, 2]
        s4_o = o_v[e, 0]
        s5_o = o_v[e, 1]
        e0_o = o_strain[e, 0]
        e1_o = o_strain[e, 1]
        e2_o = o_strain[e, 2]
        e3_o = o_strain[e, 3]
        e4_o = o_strain[e, 4]
        e5_o = o_strain[e, 5]
        work_o = o_work[e]
        wp = o_wp[e]
        nn = 0.0
        m2 = 0.0
        m3 = 0.0
        for f in range(nf):
            a = fibre_area[e, f]
            y = fibre_y[e, f]
            z = fibre_z[e, f]
            ep = o_ep[e, f]
            al = o_alpha[e, f]
            ef = eps0 - y * k3 + z * k2
            sig, ep, al_new, dg = j2_return_1d(emod, hmod, fy, inv_eh, ef, ep, al)
            if dg > 0.0:
                wp += a * ell * dg * (fy + hmod * (al + 0.5 * dg))
            al = al_new
            n_sig[e, f] = sig
            n_ep[e, f] = ep
            n_alpha[e, f] = al
            nn += a * sig
            m2 += a * sig * z
            m3 -= a * sig * y
        tt = gmod * torsion_constant[e] * k1
        v2 = gmod * shear_area[e] * g2
        v3 = gmod * shear_area[e] * g3
        work = work_o + 0.5 * ell * ((s0_o + nn) * (eps0 - e0_o) + (s1_o + tt) * (k1 - e1_o)
                                     + (s2_o + m2) * (k2 - e2_o) + (s3_o + m3) * (k3 - e3_o)
                                     + (s4_o + v2) * (g2 - e4_o) + (s5_o + v3) * (g3 - e5_o))
        n_strain[e, 0] = eps0
        n_strain[e, 1] = k1
        n_strain[e, 2] = k2
        n_strain[e, 3] = k3
        n_strain[e, 4] = g2
        n_strain[e, 5] = g3
        n_n[e] = nn
        n_m[e, 0] = tt
        n_m[e, 1] = m2
        n_m[e, 2] = m3
        n_v[e, 0] = v2
        n_v[e, 1] = v3
        n_work[e] = work
        n_wp[e] = wp
        # nodal forces f = L Bᵀ s in local components, then to global
        hl = 0.5 * ell
        fu1 = nn
        fu2 = v2
        fu3 = v3
        mi1 = -tt
        mi2 = -m2 + hl * v3
        mi3 = -m3 - hl * v2
        mj1 = tt
        mj2 = m2 + hl * v3
        mj3 = m3 - hl * v2
        i = node_i[e]
        j = node_j[e]
        for c in range(3):
            a1 = frame[e, 0, c]
            a2 = frame[e, 1, c]
            a3 = frame[e, 2, c]
            fu = a1 * fu1 + a2 * fu2 + a3 * fu3
            out[i, c] -= fu
            out[j, c] += fu
            out[i, 3 + c] += a1 * mi1 + a2 * mi2 + a3 * mi3
            out[j, 3 + c] += a1 * mj1 + a2 * mj2 + a3 * mj3


@numba.njit(cache=True, error_model="numpy")
def _local_stiffness(e, length, fibre_y, fibre_z, fibre_area, torsion_constant, shear_area,
                     params, kl):
    """Elastic 12 × 12 stiffness of element e in local components, L Bᵀ D B, into ``kl``."""
    ell = length[e]
    emod = params[e, S_E]
    gmod = params[e, S_G]
    # D (6 × 6) in the order (ε0, κ1, κ2, κ3, γ2, γ3)
    d = np.zeros((6, 6))
    for f in range(fibre_area.shape[1]):
        a = emod * fibre_area[e, f]
        y = fibre_y[e, f]
        z = fibre_z[e, f]
        # ε_f = ε0 + z κ2 − y κ3
        c0 = 1.0
        c2 = z
        c3 = -y
        d[0, 0] += a * c0 * c0
        d[0, 2] += a * c0 * c2
        d[0, 3] += a * c0 * c3
        d[2, 2] += a * c2 * c2
        d[2, 3] += a * c2 * c3
        d[3, 3] += a * c3 * c3
    d[2, 0] = d[0, 2]
    d[3, 0] = d[0, 3]
    d[3, 2] = d[2, 3]
    d[1, 1] = gmod * torsion_constant[e]
    d[4, 4] = gmod * shear_area[e]
    d[5, 5] = gmod * shear_area[e]
    # B (6 × 12), local DOFs (u_i, θ_i, u_j, θ_j)
    b = np.zeros((6, 12))
    inv_l = 1.0 / ell
    b[0, 0] = -inv_l
    b[0, 6] = inv_l
    b[1, 3] = -inv_l
    b[1, 9] = inv_l
    b[2, 4] = -inv_l
    b[2, 10] = inv_l
    b[3, 5] = -inv_l
    b[3, 11] = inv_l
    b[4, 1] = -inv_l
    b[4, 7] = inv_l
    b[4, 5] = -0.5
    b[4, 11] = -0.5
    b[5, 2] = -inv_l
    b[5, 8] = inv_l
    b[5, 4] = 0.5
    b[5, 10] = 0.5
    db = d @ b
    for r in range(12):
        for c in range(12):
            s = 0.0
            for k in range(6):
                s += b[k, r] * db[k, c]
            kl[r, c] = ell * s


@numba.njit(cache=True, error_model="numpy")
def _element_stiffness_kernel(length, frame, fibre_y, fibre_z, fibre_area, torsion_constant,
                              shear_area, params, out):
    ne = length.shape[0]
    kl = np.zeros((12, 12))
    t = np.zeros((12, 12))
    for e in range(ne):
        _local_stiffness(e, length, fibre_y, fibre_z, fibre_area, torsion_constant, shear_area,
                         params, kl)
        for blk in range(4):
            for r in range(3):
                for c in range(3):
                    t[3 * blk + r, 3 * blk + c] = frame[e, r, c]
        out[e] = t.T @ kl @ t


# ----------------------------------------------------------------------------------------------
# Python wrappers
# ----------------------------------------------------------------------------------------------

def _check_nodal(name, a, nb):
    if not isinstance(a, np.ndarray) or a.shape != (nb, 3) or a.dtype != np.float64:
        raise InputError(f"{name} must be a float64 array of shape ({nb}, 3), got "
                         f"{getattr(a, 'shape', None)} {getattr(a, 'dtype', None)}")


def bar_forces(u, theta, elements: BarElements, state_old: SteelState, state_new: SteelState,
               out) -> None:
    """Add the internal (resisting) nodal forces and moments of all bar elements to ``out``.

    Args:
        u: (nb, 3) float64 bar-node displacements, mm.
        theta: (nb, 3) float64 bar-node rotations, rad.
        elements: the bar elements.
        state_old: committed state (read only).
        state_new: updated state (written; may be ``state_old`` for an in-place update).
        out: (nb, 6) float64; forces (N) in columns 0–2 and moments (N·mm) in 3–5 are ADDED.
    """
    nb = elements.n_nodes
    ne, nf = elements.n_elements, elements.n_fibres
    _check_nodal("u", u, nb)
    _check_nodal("theta", theta, nb)
    if not isinstance(out, np.ndarray) or out.shape != (nb, 6) or out.dtype != np.float64:
        raise InputError(f"out must be a float64 array of shape ({nb}, 6)")
    state_old.check(ne, nf)
    if state_new is not state_old:
        state_new.check(ne, nf)
    el = elements
    so, sn = state_old, state_new
    _bar_forces_kernel(u, theta, el.node_i, el.node_j, el.length, el.frame, el.fibre_y,
                       el.fibre_z, el.fibre_area, el.torsion_constant, el.shear_area, el.params,
                       so.fibre_stress, so.fibre_plastic_strain, so.fibre_hardening, so.strain,
                       so.axial_force, so.moments, so.shear_force, so.internal_work,
                       so.plastic_work,
                       sn.fibre_stress, sn.fibre_plastic_strain, sn.fibre_hardening, sn.strain,
                       sn.axial_force, sn.moments, sn.shear_force, sn.internal_work,
                       sn.plastic_work, out)


def element_strains(u, theta, elements: BarElements) -> np.ndarray:
    """(ne, 6) generalised strains (ε0, κ1, κ2, κ3, γ2, γ3) of the displacement field."""
    nb = elements.n_nodes
    _check_nodal("u", u, nb)
    _check_nodal("theta", theta, nb)
    u_l = u[elements.node_j] - u[elements.node_i]
    dth = theta[elements.node_j] - theta[elements.node_i]
    mth = 0.5 * (theta[elements.node_j] + theta[elements.node_i])
    fr = elements.frame
    du = np.einsum("eac,ec->ea", fr, u_l) / elements.length[:, None]
    dt = np.einsum("eac,ec->ea", fr, dth) / elements.length[:, None]
    mt = np.einsum("eac,ec->ea", fr, mth)
    return np.stack([du[:, 0], dt[:, 0], dt[:, 1], dt[:, 2], du[:, 1] - mt[:, 2],
                     du[:, 2] + mt[:, 1]], axis=1)


def element_stiffness(elements: BarElements) -> np.ndarray:
    """(ne, 12, 12) elastic element stiffness in global DOFs (u_i, θ_i, u_j, θ_j)."""
    el = elements
    out = np.zeros((el.n_elements, 12, 12))
    _element_stiffness_kernel(el.length, el.frame, el.fibre_y, el.fibre_z, el.fibre_area,
                              el.torsion_constant, el.shear_area, el.params, out)
    return out


def _check_scaling(rotational_inertia_scaling):
    s = require_positive("rotational_inertia_scaling", rotational_inertia_scaling)
    if s < 1.0:
        raise InputError(f"rotational_inertia_scaling = {rotational_inertia_scaling!r} must "
                         f"be >= 1")
    return s


def lumped_mass(elements: BarElements, n_nodes: int | None = None,
                rotational_inertia_scaling: float = 1.0):
    """Lumped translational mass (nb,) ρAL/2 per node (t) and rotational inertia (nb, 3), the
    diagonal global components of s·ρL/2·(J e1e1 + I2 e2e2 + I3 e3e3) (t·mm²), s = the
    rotational inertia scaling (≥ 1, default 1)."""
    nb = elements.n_nodes if n_nodes is None else int(n_nodes)
    if nb < elements.n_nodes:
        raise InputError(f"n_nodes = {nb} must be >= the number of bar nodes "
                         f"{elements.n_nodes}")
    s = _check_scaling(rotational_inertia_scaling)
    el = elements
    rho = el.params[:, S_RHO]
    half = 0.5 * rho * el.length
    m_e = half * el.area
    fr = el.frame
    j_e = s * half[:, None] * (el.torsion_constant[:, None] * fr[:, 0, :] ** 2
                               + el.inertia_2[:, None] * fr[:, 1, :] ** 2
                               + el.inertia_3[:, None] * fr[:, 2, :] ** 2)
    mass = np.zeros(nb)
    rot = np.zeros((nb, 3))
    np.add.at(mass, el.node_i, m_e)
    np.add.at(mass, el.node_j, m_e)
    np.add.at(rot, el.node_i, j_e)
    np.add.at(rot, el.node_j, j_e)
    return mass, rot


def stiffness_row_sums(elements: BarElements, n_nodes: int | None = None) -> np.ndarray:
    """(nb, 6) absolute row sums Σ_c |K_rc| of the assembled elastic stiffness (Gershgorin).

    Computed from the element matrices without assembling; as an upper bound of the assembled
    row sums it keeps the Gershgorin estimate conservative (exact unless entries of two
    elements cancel)."""
    nb = elements.n_nodes if n_nodes is None else int(n_nodes)
    if nb < elements.n_nodes:
        raise InputError(f"n_nodes = {nb} must be >= the number of bar nodes "
                         f"{elements.n_nodes}")
    ke = element_stiffness(elements)
    rs_e = np.abs(ke).sum(axis=2)          # (ne, 12)
    out = np.zeros((nb, 6))
    np.add.at(out, elements.node_i, rs_e[:, :6])
    np.add.at(out, elements.node_j, rs_e[:, 6:])
    return out


@dataclass
class BarTimeStep:
    """Explicit stability of the bar DOFs alone.

    Attributes:
        gershgorin: :class:`StableTimeStep` from the bar row sums and lumped masses
            (Σ_c |K_rc|/M_rr: conservative, and for short elements pessimistic, because the
            shear coupling K_uθ ~ G A_s/2 enters the translational rows in N/rad).
        dt_element: min_e 2/√λ_max(M_e⁻¹ K_e) of each free element with its own lumped mass,
            s; a lower bound of the critical step of the assembled bars (the largest
            eigenvalue of an assembly is at most the largest element eigenvalue).
        dt_axial: min_e L/√(E/ρ), s (axial and bending modes of one element).
        dt_shear_rotation: min_e 2√(s ρ I/(G A_s)), I = max(I2, I3), s (shear–rotation
            estimate; the exact element mode couples with the element's rotation).
        rotational_inertia_scaling: s applied to the rotational inertia.
        governing_element: element of ``dt_element``.
    """

    gershgorin: StableTimeStep
    dt_element: float
    dt_axial: float
    dt_shear_rotation: float
    rotational_inertia_scaling: float
    governing_element: int


def bar_time_step(elements: BarElements, rotational_inertia_scaling: float = 1.0,
                  safety: float = 0.9) -> BarTimeStep:
    """Stable central-difference step of the bar DOFs alone (see the module docstring)."""
    s = _check_scaling(rotational_inertia_scaling)
    mass, rot = lumped_mass(elements, rotational_inertia_scaling=s)
    rs = stiffness_row_sums(elements)
    g = stable_time_step(rs, mass, rot, safety=safety)
    el = elements
    rho_half = 0.5 * el.params[:, S_RHO] * el.length
    fr = el.frame
    j_e = s * rho_half[:, None] * (el.torsion_constant[:, None] * fr[:, 0, :] ** 2
                                   + el.inertia_2[:, None] * fr[:, 1, :] ** 2
                                   + el.inertia_3[:, None] * fr[:, 2, :] ** 2)
    m_t = np.repeat((rho_half * el.area)[:, None], 3, axis=1)
    w = 1.0 / np.sqrt(np.concatenate([m_t, j_e, m_t, j_e], axis=1))     # (ne, 12)
    ke = element_stiffness(el)
    lam = np.linalg.eigvalsh(w[:, :, None] * ke * w[:, None, :])[:, -1]
    ge = int(np.argmax(lam))
    dt_el = 2.0 / math.sqrt(lam[ge])
    p = elements.params
    c = np.sqrt(p[:, S_E] / p[:, S_RHO])
    dt_ax = float(np.min(elements.length / c))
    inertia = np.maximum(elements.inertia_2, elements.inertia_3)
    dt_sr = float(np.min(2.0 * np.sqrt(s * p[:, S_RHO] * inertia
                                       / (p[:, S_G] * elements.shear_area))))
    return BarTimeStep(gershgorin=g, dt_element=dt_el, dt_axial=dt_ax, dt_shear_rotation=dt_sr,
                       rotational_inertia_scaling=s, governing_element=ge)


def required_rotational_inertia_scaling(elements: BarElements, dt: float) -> float:
    """Smallest s ≥ 1 such that no rotational row of the bar Gershgorin bound limits the step
    below ``dt`` (s). Translational rows do not depend on s; check them with
    :func:`bar_time_step`."""
    dt = require_positive("dt", dt, "s")
    _, rot = lumped_mass(elements)
    rs = stiffness_row_sums(elements)[:, 3:]
    act = rs > 0.0
    need = np.max(rs[act] / rot[act]) * (0.5 * dt) ** 2
    return float(max(1.0, need))


@dataclass
class SteelReport:
    """Per-element summary of a steel state.

    Attributes:
        axial_stress: (ne,) N/A, MPa.
        max_fibre_stress: (ne,) max_f |σ_f|, MPa.
        max_plastic_strain: (ne,) max_f |εp_f|.
        yielded: (ne,) bool, some fibre has α_f > 0.
    """

    axial_stress: np.ndarray
    max_fibre_stress: np.ndarray
    max_plastic_strain: np.ndarray
    yielded: np.ndarray


def steel_report(elements: BarElements, state: SteelState) -> SteelReport:
    """Summary per element; zero-area padding fibres are ignored."""
    live = elements.fibre_area > 0.0
    return SteelReport(axial_stress=state.axial_force / elements.area,
                       max_fibre_stress=np.max(np.abs(state.fibre_stress) * live, axis=1),
                       max_plastic_strain=np.max(np.abs(state.fibre_plastic_strain) * live,
                                                 axis=1),
                       yielded=np.any((state.fibre_hardening > 0.0) & live, axis=1))
