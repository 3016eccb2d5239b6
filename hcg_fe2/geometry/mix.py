# SPDX-License-Identifier: MIT
"""Concrete mix design: volume fractions, simulated aggregate volume and Fuller diameter sampling.

Owns :class:`MixDesign` (mix → aggregate volume fraction, docs/ldpm_geometry.md, 'Mix design'), the mix
presets (:data:`MIX_PRESETS`, :func:`get_mix`) and :func:`sample_fuller_diameters` (inverse-transform
sampling of the Fuller number density, docs/ldpm_geometry.md, 'Fuller sampling'). Does not place
particles (see
``hcg_fe2.ldpm.placement``).

Units: mm, tonne; densities and cement content in t/mm³ (375 kg/m³ = 3.75e-10 t/mm³).

Volume fractions per unit volume of concrete (docs/ldpm_geometry.md, 'Mix design')::

    v_c = c / rho_c,   v_w = (w/c) c / rho_w,   v_a = 1 - v_c - v_w - v_air
    v_a0 = [1 - (d0/da)^nF] v_a          (aggregate with d >= d0, simulated explicitly)
    V_a0 = v_a0 V                        (simulated particle volume of a specimen of volume V)
"""
from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, fields, replace

import numpy as np

from hcg_fe2.errors import InputError, require_positive, require_range
from hcg_fe2.ldpm.material import find_cg_preset

#: Random sequential addition with the LDPM gap cannot place a larger simulated fraction.
MAX_SIMULATED_FRACTION = 0.5


@dataclass(frozen=True)
class MixDesign:
    """A concrete mix and its aggregate grading (Fuller curve).

    Attributes:
        name: label of the mix.
        cement_content: cement mass per unit volume of concrete c, t/mm³ (375 kg/m³ = 3.75e-10).
        water_cement_ratio: water-to-cement mass ratio w/c, –.
        min_aggregate_diameter: d0, smallest simulated aggregate diameter, mm.
        max_aggregate_diameter: da, largest aggregate diameter, mm.
        fuller_exponent: nF of the Fuller curve F(d) = (d/da)^nF, in (0, 1].
        air_fraction: entrapped-air volume fraction v_air, in [0, 1).
        cement_density: rho_c, t/mm³.
        water_density: rho_w, t/mm³.
        aggregate_cement_ratio: a/c mass ratio or None; consistency information only
            (see :meth:`volume_fractions`), never used to compute v_a.
        aggregate_density: rho_ag, t/mm³, used only with a/c.
        density: concrete density used for the particle masses, t/mm³.

    Raises:
        InputError: from ``__post_init__`` for any value out of range, naming the parameter,
            its value and the allowed range.
    """

    name: str
    cement_content: float
    water_cement_ratio: float
    min_aggregate_diameter: float
    max_aggregate_diameter: float
    fuller_exponent: float
    air_fraction: float = 0.03
    cement_density: float = 3.15e-9
    water_density: float = 1.0e-9
    aggregate_cement_ratio: float | None = None
    aggregate_density: float = 2.7e-9
    density: float = 2.4e-9

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"name = {self.name!r} must be a non-empty string")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        set_("cement_content", require_positive("cement_content (c)", self.cement_content, "t/mm³"))
        set_("water_cement_ratio", require_positive("water_cement_ratio (w/c)", self.water_cement_ratio))
        d0 = require_positive("min_aggregate_diameter (d0)", self.min_aggregate_diameter, "mm")
        da = require_positive("max_aggregate_diameter (da)", self.max_aggregate_diameter, "mm")
        if not d0 < da:
            raise InputError(
                f"min_aggregate_diameter d0 = {d0:g} must be < max_aggregate_diameter da = {da:g} mm")
        set_("min_aggregate_diameter", d0)
        set_("max_aggregate_diameter", da)
        set_("fuller_exponent", require_range("fuller_exponent (nF)", self.fuller_exponent, 0.0, 1.0,
                                              low_open=True))
        set_("air_fraction", require_range("air_fraction (v_air)", self.air_fraction, 0.0, 1.0,
                                           high_open=True))
        for key in ("cement_density", "water_density", "aggregate_density", "density"):
            set_(key, require_positive(key, getattr(self, key), "t/mm³"))
        if self.aggregate_cement_ratio is not None:
            set_("aggregate_cement_ratio",
                 require_positive("aggregate_cement_ratio (a/c)", self.aggregate_cement_ratio))
        v_a = self.aggregate_volume_fraction()
        if not 0.0 < v_a < 1.0:
            hint = ""
            if self.cement_content > 1e-6:
                hint = (f" (cement_content is in t/mm³: 375 kg/m³ = 3.75e-10 t/mm³, "
                        f"got {self.cement_content:g})")
            raise InputError(
                f"aggregate volume fraction v_a = 1 - c/rho_c - (w/c)·c/rho_w - v_air = {v_a:.5g} must lie "
                f"in (0, 1): cement_content = {self.cement_content:g} t/mm³, water_cement_ratio = "
                f"{self.water_cement_ratio:g}, air_fraction = {self.air_fraction:g} leave no room for "
                f"aggregate{hint}")
        v_a0 = self.simulated_volume_fraction()
        if v_a0 > MAX_SIMULATED_FRACTION:
            raise InputError(
                f"simulated aggregate fraction v_a0 = [1 - (d0/da)^nF]·v_a = {v_a0:.5g} must lie in "
                f"(0, {MAX_SIMULATED_FRACTION}] (try-and-reject placement cannot place more): lower "
                f"max_aggregate_diameter / fuller_exponent or raise min_aggregate_diameter "
                f"(d0 = {d0:g}, da = {da:g} mm, nF = {self.fuller_exponent:g}, v_a = {v_a:.5g})")

    # --- volume fractions (docs/ldpm_geometry.md, 'Mix design') -----------------------------------
    def volume_fractions(self) -> dict:
        """Volume fractions per unit concrete volume, –.

        Returns:
            dict with ``cement``, ``water``, ``air``, ``aggregate`` (v_a, from the balance) and
            ``aggregate_simulated`` (v_a0). If a/c is given also ``aggregate_from_ac``
            (= (a/c)·c/rho_ag) and ``total_with_ac`` (= v_c + v_w + v_air + (a/c)·c/rho_ag,
            ≈ 1 for a consistent mix; reported, not enforced).
        """
        v_c = self.cement_content / self.cement_density
        v_w = self.water_cement_ratio * self.cement_content / self.water_density
        out = {"cement": v_c, "water": v_w, "air": self.air_fraction,
               "aggregate": self.aggregate_volume_fraction(),
               "aggregate_simulated": self.simulated_volume_fraction()}
        if self.aggregate_cement_ratio is not None:
            v_ac = self.aggregate_cement_ratio * self.cement_content / self.aggregate_density
            out["aggregate_from_ac"] = v_ac
            out["total_with_ac"] = v_c + v_w + self.air_fraction + v_ac
        return out

    def aggregate_volume_fraction(self) -> float:
        """Total aggregate volume fraction v_a = 1 - v_c - v_w - v_air (all sizes), –."""
        v_c = self.cement_content / self.cement_density
        v_w = self.water_cement_ratio * self.cement_content / self.water_density
        return 1.0 - v_c - v_w - self.air_fraction

    def simulated_volume_fraction(self) -> float:
        """Volume fraction of the simulated aggregate (d >= d0), v_a0 = [1 - (d0/da)^nF] v_a, –."""
        ratio = self.min_aggregate_diameter / self.max_aggregate_diameter
        return (1.0 - ratio**self.fuller_exponent) * self.aggregate_volume_fraction()

    def simulated_particle_volume(self, specimen_volume: float) -> float:
        """Target simulated particle volume V_a0 = v_a0·V, mm³, for a specimen volume V (mm³)."""
        v = require_positive("specimen_volume", specimen_volume, "mm³")
        return self.simulated_volume_fraction() * v

    def expected_particle_count(self, target_volume: float) -> float:
        """Expected number of Fuller particles with total volume ``target_volume`` (mm³), 'Fuller sampling'."""
        return 6.0 * float(target_volume) / (math.pi * _mean_cubed_diameter(self))

    # --- coarse graining (docs/hcg_calibration.md, 'Coarse-grained mix') ---------------------------
    def coarsened(self, factor: float) -> "MixDesign":
        """The coarse-grained mix: d0 and da multiplied by the coarsening factor n (≥ 1).

        Everything else (cement, w/c, air, Fuller exponent, densities) is unchanged, so v_a and
        v_a0 stay the same and the particle count drops by about n³. The CG facet parameters
        are a separate matter (identified by calibration, ``hcg_fe2.cg``).
        """
        n = require_range("coarse_graining_factor (n)", factor, 1.0, 20.0)
        if n == 1.0:
            return self
        return replace(self, name=f"{self.name}-CG{n:g}", min_aggregate_diameter=n * self.min_aggregate_diameter,
                       max_aggregate_diameter=n * self.max_aggregate_diameter)

    # --- serialisation -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain dict of all fields (JSON/YAML-serialisable)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "MixDesign":
        """Build from a dict of field values; unknown or missing keys raise InputError."""
        if not isinstance(d, dict):
            raise InputError(f"mix must be a dict of field values, got {type(d).__name__}")
        allowed = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(allowed))
        if unknown:
            raise InputError(f"mix keys {', '.join(map(str, unknown))} are unknown; allowed: {', '.join(allowed)}")
        required = [f.name for f in fields(cls) if f.default is MISSING]
        missing = [k for k in required if k not in d]
        if missing:
            raise InputError(f"mix is missing required keys: {', '.join(missing)}")
        return cls(**d)


#: Mix presets. "benchmark": the cross-code benchmark meshes (Lale et al. 2026;
#: tests/data/ldpm-benchmarks/README.md); C30/C35/C40: Lale et al. 2018, Table 1 (c converted from
#: kg/m³; a/c as consistency info), see docs/hcg_calibration.md, 'Mix presets of the paper'.
MIX_PRESETS: dict[str, MixDesign] = {
    "benchmark": MixDesign("benchmark", cement_content=3.75e-10, water_cement_ratio=0.4,
                           min_aggregate_diameter=6.0, max_aggregate_diameter=12.0, fuller_exponent=0.5,
                           air_fraction=0.03, density=2.338e-9),
    "C30": MixDesign("C30", cement_content=3.11e-10, water_cement_ratio=0.51, min_aggregate_diameter=10.0,
                     max_aggregate_diameter=20.0, fuller_exponent=0.58, aggregate_cement_ratio=6.4),
    "C35": MixDesign("C35", cement_content=3.11e-10, water_cement_ratio=0.51, min_aggregate_diameter=10.0,
                     max_aggregate_diameter=20.0, fuller_exponent=0.58, aggregate_cement_ratio=6.4),
    "C40": MixDesign("C40", cement_content=2.64e-10, water_cement_ratio=0.55, min_aggregate_diameter=5.0,
                     max_aggregate_diameter=10.0, fuller_exponent=0.50, aggregate_cement_ratio=7.1),
}


def get_mix(name: str) -> MixDesign:
    """Return the preset mix ``name`` (case-insensitive); unknown names raise InputError."""
    if isinstance(name, str):
        if name in MIX_PRESETS:
            return MIX_PRESETS[name]
        for key, mix in MIX_PRESETS.items():
            if key.lower() == name.lower():
                return mix
    raise InputError(f"mix preset = {name!r} is unknown; allowed: {', '.join(MIX_PRESETS)}")


def mix_from_config(value) -> MixDesign:
    """A mix from a configuration entry: a preset name, a ``.toml`` file, or a table.

    A table (or the file's ``[mix]`` table, or the whole file) holds :class:`MixDesign` fields,
    optionally on top of ``preset = "NAME"``, and optionally ``coarse_graining_factor = n``
    (d0 and da multiplied by n, see :meth:`MixDesign.coarsened`).
    """
    if isinstance(value, str) and value.endswith(".toml"):
        import tomllib
        from pathlib import Path

        path = Path(value)
        if not path.is_file():
            raise InputError(f"mix file {value!r} does not exist")
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        value = data.get("mix", data)
    if isinstance(value, str):
        return get_mix(value)
    if not isinstance(value, dict):
        raise InputError(f"mix must be a preset name ({', '.join(MIX_PRESETS)}), a .toml file or a table, got {value!r}")
    data = dict(value)
    factor = data.pop("coarse_graining_factor", 1.0)
    preset = data.pop("preset", None)
    if preset is not None:
        base = get_mix(preset).to_dict()
        base.update(data)
        data = base
    return MixDesign.from_dict(data).coarsened(factor)


#: Relative tolerance of :func:`check_material_mix` on the mix fields (d0 of a specimen without a
#: recorded mix: 1 %, the smallest sampled aggregate lies slightly above d0).
MIX_MATCH_RTOL = 1e-9
SPECIMEN_D0_RTOL = 1e-2


def check_material_mix(material, mix) -> None:
    """Refuse a coarse-grained (CG) material preset with a mix other than its coarse-grained mix.

    A CG preset (e.g. ``"C30-CG2.5"``, :func:`hcg_fe2.ldpm.material.cg_presets`) holds facet
    parameters identified for one CG mix: the base mix with d0 and da multiplied by its
    coarsening factor n (docs/hcg_calibration.md, 'Coarse-grained material presets'). Any other
    mix — another n, another base mix — makes the parameters meaningless.

    Args:
        material: the configuration entry of the material: a preset name, or a table with an
            optional ``preset`` (fields on top of a CG preset are allowed); anything else
            (a table without preset, a ``FacetMaterial``, None) is not checked.
        mix: a ``MixDesign``, or a specimen (anything with a ``mix`` attribute; without a
            recorded mix its ``min_diameter`` d0 and largest ``diameters`` are compared with
            the CG d0 and da), or None (not checked: e.g. a specimen on another MPI rank).

    Raises:
        InputError: one line naming the preset, its n, d0, da, and the mix given.
    """
    name = material.get("preset") if isinstance(material, dict) else material
    preset = find_cg_preset(name) if isinstance(name, str) else None
    if preset is None or mix is None:
        return
    want = MixDesign.from_dict(preset.coarse_mix)
    head = (f"material preset {preset.name!r} was calibrated for the coarse-grained mix {want.name} (mix "
            f"{preset.base_mix} coarsened by n = {preset.coarse_graining_factor:g}: d0 = {want.min_aggregate_diameter:g} "
            f"mm, da = {want.max_aggregate_diameter:g} mm)")
    use = f'use mix = {{preset = "{preset.base_mix}", coarse_graining_factor = {preset.coarse_graining_factor:g}}}'
    got = mix.mix if hasattr(mix, "mix") else mix
    if isinstance(got, MixDesign):
        differ = [k for k, v in want.to_dict().items() if k != "name" and not _same(v, getattr(got, k))]
        if not differ:
            return
        if "min_aggregate_diameter" in differ or "max_aggregate_diameter" in differ:
            n_got = got.max_aggregate_diameter / (want.max_aggregate_diameter / preset.coarse_graining_factor)
            given = (f"mix {got.name} (d0 = {got.min_aggregate_diameter:g} mm, da = {got.max_aggregate_diameter:g} mm: "
                     f"n = {n_got:.3g} relative to {preset.base_mix})")
        else:
            given = (f"mix {got.name} with the same d0, da but another mix design ("
                     + ", ".join(f"{k} {getattr(got, k)!r} instead of {getattr(want, k)!r}" for k in differ[:3]) + ")")
        raise InputError(f"{head}, but the run uses {given}: {use}")
    d = np.asarray(getattr(mix, "diameters", []), dtype=float)
    d0 = float(getattr(mix, "min_diameter", math.nan))
    da = float(d.max()) if d.size else math.nan
    if not (abs(d0 - want.min_aggregate_diameter) <= SPECIMEN_D0_RTOL * want.min_aggregate_diameter
            and da <= want.max_aggregate_diameter * (1.0 + SPECIMEN_D0_RTOL)):
        raise InputError(f"{head}, but the specimen has d0 = {d0:g} mm and largest aggregate {da:g} mm "
                         f"(n = {d0 / (want.min_aggregate_diameter / preset.coarse_graining_factor):.3g} relative "
                         f"to {preset.base_mix}): generate the specimen with {use}")


def _same(a, b) -> bool:
    if a is None or b is None or isinstance(a, str):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=MIX_MATCH_RTOL, abs_tol=0.0)


# --- Fuller sampling (docs/ldpm_geometry.md, 'Fuller sampling') ----------------------------------
def _mean_cubed_diameter(mix: MixDesign) -> float:
    """E[d³] of the Fuller number density on [d0, da], mm³."""
    d0, da, nf = mix.min_aggregate_diameter, mix.max_aggregate_diameter, mix.fuller_exponent
    q = 3.0 - nf
    return q * d0**q * (da**nf - d0**nf) / (nf * (1.0 - (d0 / da) ** q))


def fuller_inverse_cdf(mix: MixDesign, p: np.ndarray) -> np.ndarray:
    """Diameters d(P) = d0 [1 - P (1 - (d0/da)^q)]^(-1/q), q = 3 - nF, for P in [0, 1) → mm."""
    d0, da = mix.min_aggregate_diameter, mix.max_aggregate_diameter
    q = 3.0 - mix.fuller_exponent
    d = d0 * (1.0 - np.asarray(p, dtype=np.float64) * (1.0 - (d0 / da) ** q)) ** (-1.0 / q)
    return np.clip(d, d0, da)


def sample_fuller_diameters(mix: MixDesign, target_volume: float, rng: np.random.Generator) -> np.ndarray:
    """Draw Fuller-distributed diameters whose total volume is just below ``target_volume``.

    Inverse-transform sampling of the number density of docs/ldpm_geometry.md, 'Fuller sampling',
    in vectorised batches: draws
    accumulate until Σ π d³/6 >= target, trailing draws are dropped while the sum exceeds the
    target (so the final total is <= target and > target − π da³/6), and the result is sorted
    descending (placement order, largest first).

    Args:
        mix: the mix (d0, da, nF).
        target_volume: simulated particle volume V_a0, mm³ (> 0 and >= π d0³/6).
        rng: the only source of randomness; the same seed gives the same diameters.

    Returns:
        (n,) diameters in [d0, da], mm, descending. May be empty if the target is smaller than
        the first draw.

    Raises:
        InputError: target_volume <= 0 or smaller than one particle of diameter d0.
    """
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng = {rng!r} must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed))")
    target = require_positive("target_volume", target_volume, "mm³")
    d0 = mix.min_aggregate_diameter
    v_min = math.pi * d0**3 / 6.0
    if target < v_min:
        raise InputError(f"target_volume = {target:g} mm³ must be >= the volume of one d0 = {d0:g} mm "
                         f"particle, π d0³/6 = {v_min:g} mm³")
    expected = mix.expected_particle_count(target)
    chunks = []
    total = 0.0
    while True:
        remaining = max(target - total, 0.0)
        batch = int(min(max(1.05 * expected * remaining / target + 64, 64), 1 << 20))
        d = fuller_inverse_cdf(mix, rng.random(batch))
        cum = total + np.cumsum(math.pi / 6.0 * d**3)
        k = int(np.searchsorted(cum, target, side="left"))  # first index with cum >= target
        if k < batch:
            # draws 0..k reach the target; drop the trailing draw k if it overshoots
            keep = k + 1 if cum[k] <= target else k
            chunks.append(d[:keep])
            break
        chunks.append(d)
        total = float(cum[-1])
    out = np.concatenate(chunks)
    return np.sort(out)[::-1].copy()
