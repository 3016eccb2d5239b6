# SPDX-License-Identifier: MIT
"""LDPM facet material parameters: one validated record, its flat kernel vector and the presets.

Owns the parameter set of the current LDPM facet law (docs/facet_law.md, 'Parameters and state'), its
validation, the derived macroscopic constants ('Elastic behaviour', 'Fracture (tension and shear)') and the named parameter sets A–E of
docs/facet_law.md, 'Parameter presets', incl. the C30/C35/C40 mixes of Lale et al. 2018, and the
registry of coarse-grained (CG) presets read lazily from calibration reports
(``hcg_fe2/data/cg_materials/NAME/calibration.json``, docs/hcg_calibration.md, 'Coarse-grained
material presets'; plain JSON reading, nothing above ldpm is imported). Does not own the law
itself (``hcg_fe2.ldpm.facet_law``).

Legend (literature symbol → field name; units mm, N, MPa, s, tonne):

==============  ==========================================  =================================
symbol          field                                        kernel index
==============  ==========================================  =================================
ρ               ``density`` (t/mm³)                          ``P_DENSITY``
E0              ``normal_modulus`` (MPa)                     ``P_E0``
α               ``shear_normal_coupling`` (–)                ``P_ALPHA``
σt              ``tensile_strength`` (MPa)                   ``P_SIGMA_T``
ℓt              ``tensile_characteristic_length`` (mm)       ``P_LT``
r_st = σs/σt    ``shear_tensile_strength_ratio`` (–)         ``P_R_ST``
nt              ``softening_exponent`` (–)                   ``P_NT``
σc0             ``compressive_yield_stress`` (MPa)           ``P_SIGMA_C0``
Hc0/E0          ``initial_hardening_ratio`` (–)              ``P_HC0_RATIO``
Hc1/E0          ``final_hardening_ratio`` (–)                ``P_HC1_RATIO``
κc0             ``transitional_strain_ratio`` (–)            ``P_KC0``
κc1             ``deviatoric_strain_threshold_ratio`` (–)    ``P_KC1``
κc2             ``deviatoric_damage_parameter`` (–)          ``P_KC2``
κc3 = εV0/εc0   ``volumetric_strain_ratio`` (–)              ``P_KC3``
β               ``volumetric_deviatoric_coupling`` (–)       ``P_BETA``
Ed/E0           ``densification_ratio`` (–)                  ``P_ED_RATIO``
μ0              ``initial_friction`` (–)                     ``P_MU0``
μ∞              ``asymptotic_friction`` (–)                  ``P_MU_INF``
σN0             ``transitional_normal_stress`` (MPa)         ``P_SIGMA_N0``
kt              ``tensile_unloading`` (–)                    ``P_KT``
r_Hs = Hs/E0    ``shear_softening_ratio`` (–)                ``P_R_HS``
==============  ==========================================  =================================

Derived: σs = r_st σt, E_T = α E0, εc0 = σc0/E0, G_t = ℓt σt²/(2 E0) (N/mm),
E = E0 (2 + 3α)/(4 + α), ν = (1 − α)/(4 + α).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range

# ----------------------------------------------------------------------------------------------
# flat parameter vector layout (used by every kernel; never index with bare numbers)
# ----------------------------------------------------------------------------------------------

P_E0 = 0
P_ALPHA = 1
P_SIGMA_T = 2
P_LT = 3
P_R_ST = 4
P_NT = 5
P_SIGMA_C0 = 6
P_HC0_RATIO = 7
P_HC1_RATIO = 8
P_KC0 = 9
P_KC1 = 10
P_KC2 = 11
P_KC3 = 12
P_BETA = 13
P_ED_RATIO = 14
P_MU0 = 15
P_MU_INF = 16
P_SIGMA_N0 = 17
P_KT = 18
P_R_HS = 19
P_DENSITY = 20
#: Length of the flat parameter vector returned by :meth:`FacetMaterial.to_array`.
N_PARAMS = 21

#: Field name stored at each index of the flat parameter vector.
PARAM_FIELDS = {
    P_E0: "normal_modulus",
    P_ALPHA: "shear_normal_coupling",
    P_SIGMA_T: "tensile_strength",
    P_LT: "tensile_characteristic_length",
    P_R_ST: "shear_tensile_strength_ratio",
    P_NT: "softening_exponent",
    P_SIGMA_C0: "compressive_yield_stress",
    P_HC0_RATIO: "initial_hardening_ratio",
    P_HC1_RATIO: "final_hardening_ratio",
    P_KC0: "transitional_strain_ratio",
    P_KC1: "deviatoric_strain_threshold_ratio",
    P_KC2: "deviatoric_damage_parameter",
    P_KC3: "volumetric_strain_ratio",
    P_BETA: "volumetric_deviatoric_coupling",
    P_ED_RATIO: "densification_ratio",
    P_MU0: "initial_friction",
    P_MU_INF: "asymptotic_friction",
    P_SIGMA_N0: "transitional_normal_stress",
    P_KT: "tensile_unloading",
    P_R_HS: "shear_softening_ratio",
    P_DENSITY: "density",
}
assert sorted(PARAM_FIELDS) == list(range(N_PARAMS))

#: χ of the large-edge guard (docs/facet_law.md, 'Large edges'): for ℓ ≥ χ ℓt, H_t = 2 E0 χ/(1 −
#: χ), σt_eff = σt √(χ ℓt/ℓ).
TENSILE_LENGTH_GUARD = 0.99


@dataclass(frozen=True, kw_only=True)
class FacetMaterial:
    """Parameters of the LDPM facet law (docs/facet_law.md, 'Parameters and state'). Keyword-only, validated.

    Attributes:
        density: ρ, mass density, t/mm³ (2.338e-9 t/mm³ = 2338 kg/m³), > 0.
        normal_modulus: E0, effective normal modulus of the facets, MPa, > 0.
        shear_normal_coupling: α, ratio E_T/E_N of the shear to normal facet stiffness, in (0, 1].
        tensile_strength: σt, meso-scale tensile strength, MPa, > 0.
        tensile_characteristic_length: ℓt = 2 E0 G_t/σt², mm, > 0.
        shear_tensile_strength_ratio: r_st = σs/σt, > 0.
        softening_exponent: nt, exponent of the mode-mixity interpolation of H0(ω), > 0.
        compressive_yield_stress: σc0, facet compressive yield stress, MPa, > 0.
        initial_hardening_ratio: Hc0/E0 (pore-collapse hardening at high confinement), > 0.
        final_hardening_ratio: Hc1/E0 (hardening at low confinement), in [0, Hc0/E0].
        transitional_strain_ratio: κc0 = εc1/εc0 (onset of rehardening), ≥ 1.
        deviatoric_strain_threshold_ratio: κc1, threshold of r_DV in H_c, ≥ 0.
        deviatoric_damage_parameter: κc2, decay rate of H_c with r_DV, ≥ 0.
        volumetric_strain_ratio: κc3 = εV0/εc0 (regularisation of r_DV), > 0; default 0.1.
        volumetric_deviatoric_coupling: β in ε_DV = ε_V + β ε_D, in [0, 1]; default 0.
        densification_ratio: Ed/E0, normal unloading modulus ratio once σN ≤ −σc0, > 0;
            default 1.
        initial_friction: μ0, friction coefficient at σN = 0, ≥ 0.
        asymptotic_friction: μ∞, friction coefficient for |σN| ≫ σN0, in [0, μ0]; default 0.
        transitional_normal_stress: σN0, MPa, > 0; default 600.
        tensile_unloading: kt, fraction of the inelastic effective strain below which the
            tensile boundary vanishes, in [0, 1]; default 0 (always set explicitly).
        shear_softening_ratio: r_Hs = Hs/E0, shear softening modulus ratio, ≥ 0; default 0.
    """

    density: float
    normal_modulus: float
    shear_normal_coupling: float
    tensile_strength: float
    tensile_characteristic_length: float
    shear_tensile_strength_ratio: float
    softening_exponent: float
    compressive_yield_stress: float
    initial_hardening_ratio: float
    final_hardening_ratio: float
    transitional_strain_ratio: float
    deviatoric_strain_threshold_ratio: float
    deviatoric_damage_parameter: float
    initial_friction: float
    volumetric_strain_ratio: float = 0.1
    volumetric_deviatoric_coupling: float = 0.0
    densification_ratio: float = 1.0
    asymptotic_friction: float = 0.0
    transitional_normal_stress: float = 600.0
    tensile_unloading: float = 0.0
    shear_softening_ratio: float = 0.0

    def __post_init__(self):
        def setf(name, value):
            object.__setattr__(self, name, value)

        inf = math.inf
        setf("density", require_positive("density (ρ)", self.density, "t/mm³"))
        setf("normal_modulus", require_positive("normal_modulus (E0)", self.normal_modulus, "MPa"))
        setf("shear_normal_coupling", require_range("shear_normal_coupling (α)",
                                                    self.shear_normal_coupling, 0.0, 1.0,
                                                    low_open=True))
        setf("tensile_strength", require_positive("tensile_strength (σt)", self.tensile_strength,
                                                  "MPa"))
        setf("tensile_characteristic_length",
             require_positive("tensile_characteristic_length (ℓt)",
                              self.tensile_characteristic_length, "mm"))
        setf("shear_tensile_strength_ratio",
             require_positive("shear_tensile_strength_ratio (r_st = σs/σt)",
                              self.shear_tensile_strength_ratio))
        setf("softening_exponent", require_positive("softening_exponent (nt)",
                                                    self.softening_exponent))
        setf("compressive_yield_stress", require_positive("compressive_yield_stress (σc0)",
                                                          self.compressive_yield_stress, "MPa"))
        setf("initial_hardening_ratio", require_positive("initial_hardening_ratio (Hc0/E0)",
                                                         self.initial_hardening_ratio))
        setf("final_hardening_ratio", require_range("final_hardening_ratio (Hc1/E0)",
                                                    self.final_hardening_ratio, 0.0,
                                                    self.initial_hardening_ratio))
        setf("transitional_strain_ratio", require_range("transitional_strain_ratio (κc0)",
                                                        self.transitional_strain_ratio, 1.0, inf,
                                                        high_open=True))
        setf("deviatoric_strain_threshold_ratio",
             require_range("deviatoric_strain_threshold_ratio (κc1)",
                           self.deviatoric_strain_threshold_ratio, 0.0, inf, high_open=True))
        setf("deviatoric_damage_parameter", require_range("deviatoric_damage_parameter (κc2)",
                                                          self.deviatoric_damage_parameter, 0.0,
                                                          inf, high_open=True))
        setf("volumetric_strain_ratio", require_positive("volumetric_strain_ratio (κc3)",
                                                         self.volumetric_strain_ratio))
        setf("volumetric_deviatoric_coupling",
             require_range("volumetric_deviatoric_coupling (β)",
                           self.volumetric_deviatoric_coupling, 0.0, 1.0))
        setf("densification_ratio", require_positive("densification_ratio (Ed/E0)",
                                                     self.densification_ratio))
        setf("initial_friction", require_range("initial_friction (μ0)", self.initial_friction,
                                               0.0, inf, high_open=True))
        setf("asymptotic_friction", require_range("asymptotic_friction (μ∞)",
                                                  self.asymptotic_friction, 0.0,
                                                  self.initial_friction))
        setf("transitional_normal_stress", require_positive("transitional_normal_stress (σN0)",
                                                            self.transitional_normal_stress,
                                                            "MPa"))
        setf("tensile_unloading", require_range("tensile_unloading (kt)", self.tensile_unloading,
                                                0.0, 1.0))
        setf("shear_softening_ratio", require_range("shear_softening_ratio (r_Hs = Hs/E0)",
                                                    self.shear_softening_ratio, 0.0, inf,
                                                    high_open=True))

    # ------------------------------------------------------------------ derived quantities
    @property
    def shear_strength(self) -> float:
        """σs = r_st σt, MPa."""
        return self.shear_tensile_strength_ratio * self.tensile_strength

    @property
    def shear_modulus(self) -> float:
        """E_T = α E0, facet shear modulus, MPa."""
        return self.shear_normal_coupling * self.normal_modulus

    @property
    def compressive_yield_strain(self) -> float:
        """εc0 = σc0/E0, magnitude of the volumetric strain at the onset of pore collapse."""
        return self.compressive_yield_stress / self.normal_modulus

    @property
    def macroscopic_young_modulus(self) -> float:
        """E = E0 (2 + 3α)/(4 + α), MPa (isotropic-lattice estimate, docs/facet_law.md, 'Elastic
        behaviour')."""
        a = self.shear_normal_coupling
        return self.normal_modulus * (2.0 + 3.0 * a) / (4.0 + a)

    @property
    def macroscopic_poisson_ratio(self) -> float:
        """ν = (1 − α)/(4 + α) (docs/facet_law.md, 'Elastic behaviour')."""
        a = self.shear_normal_coupling
        return (1.0 - a) / (4.0 + a)

    @property
    def fracture_energy(self) -> float:
        """G_t = ℓt σt²/(2 E0), meso-scale mode-I fracture energy, N/mm."""
        return (self.tensile_characteristic_length * self.tensile_strength ** 2
                / (2.0 * self.normal_modulus))

    @property
    def wave_speed(self) -> float:
        """c = √(E0/ρ), mm/s: wave speed of the normal facet springs (upper bound of the
        macroscopic P-wave speed; use for stable time-step estimates)."""
        return math.sqrt(self.normal_modulus / self.density)

    def tensile_softening_modulus(self, length):
        """H_t(ℓ) = 2 E0/(ℓt/ℓ − 1), MPa, with the large-edge guard 2 E0 χ/(1 − χ) for ℓ ≥ χ ℓt.

        Args:
            length: facet edge length(s) ℓ, mm (scalar or array).

        Returns:
            H_t, MPa, same shape as ``length``.
        """
        ell = np.asarray(length, dtype=np.float64)
        chi = TENSILE_LENGTH_GUARD
        lt = self.tensile_characteristic_length
        e0 = self.normal_modulus
        with np.errstate(divide="ignore"):
            ht = np.where(ell < chi * lt, 2.0 * e0 / (lt / ell - 1.0), 2.0 * e0 * chi / (1.0 - chi))
        return ht if ht.ndim else float(ht)

    # ------------------------------------------------------------------ conversions
    def to_array(self) -> np.ndarray:
        """(N_PARAMS,) float64 flat parameter vector for the kernels (layout: the ``P_*``
        constants of this module; ratios are stored as ratios, e.g. Hc0/E0)."""
        p = np.empty(N_PARAMS, dtype=np.float64)
        for idx, name in PARAM_FIELDS.items():
            p[idx] = getattr(self, name)
        return p

    @classmethod
    def from_array(cls, params) -> "FacetMaterial":
        """Inverse of :meth:`to_array` (validates)."""
        p = np.asarray(params, dtype=np.float64)
        if p.shape != (N_PARAMS,):
            raise InputError(f"material parameter vector must have shape ({N_PARAMS},), "
                             f"got {p.shape}")
        return cls(**{name: float(p[idx]) for idx, name in PARAM_FIELDS.items()})

    def to_dict(self) -> dict:
        """Field name → float value (all fields)."""
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def field_names(cls) -> tuple:
        """All field names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, values: dict) -> "FacetMaterial":
        """Build from a mapping of field names; unknown or missing keys raise InputError."""
        allowed = cls.field_names()
        unknown = sorted(set(values) - set(allowed))
        if unknown:
            raise InputError(f"unknown FacetMaterial key(s) {', '.join(unknown)}; allowed: "
                             f"{', '.join(allowed)}")
        required = [f.name for f in dataclasses.fields(cls)
                    if f.default is dataclasses.MISSING]
        missing = [k for k in required if k not in values]
        if missing:
            raise InputError(f"missing FacetMaterial key(s) {', '.join(missing)}")
        return cls(**{k: values[k] for k in values})

    def replace(self, **changes) -> "FacetMaterial":
        """Copy with some fields changed (validated); unknown names raise InputError."""
        allowed = self.field_names()
        unknown = sorted(set(changes) - set(allowed))
        if unknown:
            raise InputError(f"unknown FacetMaterial key(s) {', '.join(unknown)}; allowed: "
                             f"{', '.join(allowed)}")
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------------------------
# presets (docs/facet_law.md, 'Parameter presets')
# ----------------------------------------------------------------------------------------------

_SET_A = dict(
    density=2.338e-9, normal_modulus=60273.0, shear_normal_coupling=0.25, tensile_strength=3.44,
    tensile_characteristic_length=500.0, shear_tensile_strength_ratio=2.6,
    softening_exponent=0.4, compressive_yield_stress=150.0, initial_hardening_ratio=0.4,
    final_hardening_ratio=0.1, transitional_strain_ratio=4.0,
    deviatoric_strain_threshold_ratio=1.0, deviatoric_damage_parameter=5.0,
    volumetric_strain_ratio=0.1, volumetric_deviatoric_coupling=0.0, densification_ratio=1.0,
    initial_friction=0.4, asymptotic_friction=0.0, transitional_normal_stress=600.0,
    tensile_unloading=0.0, shear_softening_ratio=0.0)


def _wb_set(density, e0, st, lt, rst, sc0, hc0, kc0, kc1, mu0, ed):
    """Sets B–D of docs/facet_law.md, 'Parameter presets' (common: α 0.25, nt 0.2, Hc1/E0 0.1, κc2
    5, μ∞ 0, σN0 600)."""
    return dict(_SET_A, density=density, normal_modulus=e0, tensile_strength=st,
                tensile_characteristic_length=lt, shear_tensile_strength_ratio=rst,
                softening_exponent=0.2, compressive_yield_stress=sc0,
                initial_hardening_ratio=hc0, final_hardening_ratio=0.1,
                transitional_strain_ratio=kc0, deviatoric_strain_threshold_ratio=kc1,
                deviatoric_damage_parameter=5.0, initial_friction=mu0, asymptotic_friction=0.0,
                transitional_normal_stress=600.0, densification_ratio=ed)


_PRESET_VALUES = {
    # A: benchmark set of Lale et al. 2026 (cross-code benchmark); the recommended default.
    "A": _SET_A,
    # B–D: as labelled in the Chrono Workbench, "Cusatis et al. 2011b Sect. 3 / 4 / 5.1".
    "B": _wb_set(2.37e-9, 43748.0, 4.03, 120.0, 2.7, 150.0, 0.4, 2.0, 1.0, 0.2, 1.0),
    "C": _wb_set(2.4e-9, 46260.0, 3.04, 100.0, 5.75, 35.0, 0.1, 4.0, 1.0, 0.05, 1.0),
    "D": _wb_set(2.29e-9, 38636.0, 4.16, 100.0, 2.7, 120.0, 0.67, 3.8, 1.2, 0.4, 1.81),
    # E: single-tetrahedron verification set of the cross-code benchmark (Lale et al. 2026).
    "E": dict(_SET_A, density=2.4e-9, normal_modulus=30000.0, shear_normal_coupling=0.2,
              tensile_strength=3.0, tensile_characteristic_length=250.0,
              shear_tensile_strength_ratio=2.5, softening_exponent=0.2,
              compressive_yield_stress=120.0, initial_hardening_ratio=0.33,
              final_hardening_ratio=0.1, transitional_strain_ratio=3.0,
              deviatoric_strain_threshold_ratio=0.5, deviatoric_damage_parameter=5.0,
              initial_friction=0.4, asymptotic_friction=0.0, transitional_normal_stress=600.0,
              densification_ratio=1.0, volumetric_deviatoric_coupling=0.0,
              tensile_unloading=0.0),
    # Lale et al. 2018, Table 1 (HCG paper); other parameters = set A.
    "C30": dict(_SET_A, normal_modulus=38580.0, tensile_strength=2.5,
                tensile_characteristic_length=300.0, shear_tensile_strength_ratio=4.1,
                compressive_yield_stress=100.0),
    "C35": dict(_SET_A, normal_modulus=38580.0, tensile_strength=2.9,
                tensile_characteristic_length=300.0, shear_tensile_strength_ratio=4.1,
                compressive_yield_stress=100.0),
    "C40": dict(_SET_A, normal_modulus=49958.0, tensile_strength=2.5,
                tensile_characteristic_length=175.0, shear_tensile_strength_ratio=5.4,
                compressive_yield_stress=150.0),
}

#: Named parameter sets (docs/facet_law.md, 'Parameter presets': A–E, C30/C35/C40).
MATERIAL_PRESETS = {name: FacetMaterial(**values) for name, values in _PRESET_VALUES.items()}
MATERIAL_PRESETS["benchmark"] = MATERIAL_PRESETS["A"]


def get_material(name: str) -> FacetMaterial:
    """Preset by name (case-insensitive): "A"/"benchmark", "B", "C", "D", "E", "C30", "C35",
    "C40", or a coarse-grained (CG) preset such as "C30-CG2.5" (:func:`cg_presets`); unknown
    names raise InputError listing the presets."""
    if isinstance(name, str):
        for key, mat in MATERIAL_PRESETS.items():
            if key.lower() == name.strip().lower():
                return mat
        preset = find_cg_preset(name)
        if preset is not None:
            return preset.material()
    raise InputError(f"material preset {name!r} is unknown; allowed: "
                     f"{', '.join(list(MATERIAL_PRESETS) + list(cg_presets()))}")


# ----------------------------------------------------------------------------------------------
# coarse-grained presets (docs/hcg_calibration.md, 'Coarse-grained material presets')
# ----------------------------------------------------------------------------------------------

#: Environment variable: extra folders (separated by ``os.pathsep``) searched for CG presets
#: before the shipped ones; a preset found there shadows a shipped one of the same name.
CG_MATERIALS_ENV = "HCG_FE2_CG_MATERIALS"
#: Folder of the shipped CG presets: one sub-folder ``NAME/`` per preset holding the report of
#: the calibration run (``calibration.json``, ``evaluations.csv``, ``fit.png``).
CG_MATERIALS_DIR = Path(__file__).resolve().parents[1] / "data" / "cg_materials"
#: The file of a preset folder that defines it (written by ``hcg-fe2 cg-calibrate``).
CG_PRESET_FILE = "calibration.json"


@dataclass(frozen=True)
class CGPreset:
    """A coarse-grained facet material identified by an HCG calibration run.

    Attributes:
        name: preset name (the folder name), e.g. ``"C30-CG2.5"``.
        base_mix: name of the fine-scale (FS) mix the CG mix was coarsened from, e.g. ``"C30"``.
        coarse_graining_factor: n.
        min_aggregate_diameter: d0 of the CG mix (n·d0 of the FS mix), mm.
        max_aggregate_diameter: da of the CG mix (n·da of the FS mix), mm.
        coarse_mix: all fields of the CG mix (``MixDesign.to_dict``).
        box_length: L of the FS and CG RVEs of the calibration, mm.
        fs_seeds, cg_seeds: seeds of the FS and CG realizations.
        parameters: identified facet parameters {name: value}.
        fine_parameters: FS values of the same parameters.
        optimizer_status, optimizer_message: how the optimizer stopped
            (``scipy.optimize.least_squares``: 0 = evaluation cap reached, > 0 = converged).
        path: the preset's ``calibration.json``.
    """

    name: str
    base_mix: str
    coarse_graining_factor: float
    min_aggregate_diameter: float
    max_aggregate_diameter: float
    coarse_mix: dict
    box_length: float
    fs_seeds: tuple
    cg_seeds: tuple
    parameters: dict
    fine_parameters: dict
    optimizer_status: int
    optimizer_message: str
    path: Path

    def material(self) -> FacetMaterial:
        """The CG :class:`FacetMaterial` (``cg_material`` of ``calibration.json``)."""
        return FacetMaterial.from_dict(_read_json(self.path)["cg_material"])

    @property
    def converged(self) -> bool:
        """The optimizer stopped on a tolerance, not on the evaluation cap."""
        return self.optimizer_status > 0


def cg_material_dirs(extra=None) -> list:
    """Folders searched for CG presets, in order: ``extra`` (a folder or a list of folders),
    the folders of ``$HCG_FE2_CG_MATERIALS``, the shipped ``hcg_fe2/data/cg_materials``."""
    out = []
    if extra is not None:
        out += [Path(extra)] if isinstance(extra, (str, os.PathLike)) else [Path(p) for p in extra]
    out += [Path(p) for p in os.environ.get(CG_MATERIALS_ENV, "").split(os.pathsep) if p]
    out.append(CG_MATERIALS_DIR)
    return out


_CG_CACHE: dict = {}   # calibration.json path → ((mtime_ns, size), CGPreset)


def _read_json(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise InputError(f"CG material preset file {path} cannot be read: {exc}") from None


def load_cg_preset(folder) -> CGPreset:
    """The :class:`CGPreset` of a preset folder (or of a calibration run folder): reads its
    ``calibration.json`` (cached while the file is unchanged)."""
    folder = Path(folder)
    path = folder / CG_PRESET_FILE
    try:
        st = path.stat()
    except OSError:
        raise InputError(f"CG material preset folder {folder} has no {CG_PRESET_FILE}") from None
    stamp = (st.st_mtime_ns, st.st_size)
    hit = _CG_CACHE.get(path)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    data = _read_json(path)
    try:
        cfg = data["config"]
        n = float(cfg["coarse_graining_factor"])
        mix = dict(data["coarse_mix"])
        FacetMaterial.from_dict(data["cg_material"])            # validates the material now
        suffix = f"-CG{n:g}"
        base = mix["name"][:-len(suffix)] if mix["name"].endswith(suffix) else mix["name"]
        preset = CGPreset(name=folder.name, base_mix=base, coarse_graining_factor=n,
                          min_aggregate_diameter=float(mix["min_aggregate_diameter"]),
                          max_aggregate_diameter=float(mix["max_aggregate_diameter"]), coarse_mix=mix,
                          box_length=float(cfg["rve"]["box_length"]), fs_seeds=tuple(data["fs_seeds"]),
                          cg_seeds=tuple(data["cg_seeds"]), parameters=dict(data["parameters"]),
                          fine_parameters=dict(data["fine_parameters"]),
                          optimizer_status=int(data["optimizer"]["status"]),
                          optimizer_message=str(data["optimizer"]["message"]), path=path)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"CG material preset file {path} is not a calibration report of hcg-fe2 "
                         f"cg-calibrate (missing or bad entry {exc})") from None
    _CG_CACHE[path] = (stamp, preset)
    return preset


def cg_presets(extra=None) -> dict:
    """Registry of the CG presets {name: :class:`CGPreset`}, read lazily from
    :func:`cg_material_dirs` (a name found in an earlier folder shadows later ones). A preset
    whose name is also a fine-scale preset raises InputError."""
    out = {}
    builtin = {k.lower() for k in MATERIAL_PRESETS}
    for d in cg_material_dirs(extra):
        if not d.is_dir():
            continue
        for sub in sorted(d.iterdir()):
            if (sub.name.startswith(".") or not (sub / CG_PRESET_FILE).is_file()
                    or sub.name.lower() in {k.lower() for k in out}):
                continue
            if sub.name.lower() in builtin:
                raise InputError(f"CG material preset folder {sub} is named like the fine-scale preset "
                                 f"{sub.name!r}; rename it (e.g. C30-CG2.5)")
            out[sub.name] = load_cg_preset(sub)
    return out


def find_cg_preset(name, extra=None) -> CGPreset | None:
    """The CG preset called ``name`` (case-insensitive), or None (also for fine-scale names)."""
    if not isinstance(name, str) or name.strip().lower() in {k.lower() for k in MATERIAL_PRESETS}:
        return None
    for key, preset in cg_presets(extra).items():
        if key.lower() == name.strip().lower():
            return preset
    return None


def material_from_config(table, default_preset: str | None = None) -> FacetMaterial:
    """A facet material from a configuration table (TOML ``[material]`` and the like).

    Args:
        table: a preset name, or a dict with an optional ``preset`` and any
            :class:`FacetMaterial` fields (mm, N, MPa, t) overriding it; without a preset (and
            without ``default_preset``) every required field must be given.
        default_preset: preset used when the table names none (None: no default).
    """
    if isinstance(table, str):
        return get_material(table)
    if not isinstance(table, dict):
        raise InputError(f"material must be a preset name or a table of FacetMaterial fields, got {table!r}")
    values = dict(table)
    preset = values.pop("preset", default_preset)
    if preset is None:
        return FacetMaterial.from_dict(values)
    base = get_material(preset)
    return base.replace(**values) if values else base
