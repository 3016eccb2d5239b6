# SPDX-License-Identifier: MIT
"""What a periodic RVE is, and the one configuration table that says it.

The same table style is used wherever an RVE appears in a configuration (schema in
docs/configuration.md, "The RVE table"):

* ``[rve]`` of ``hcg-fe2 rve`` — ``mix``, ``box_length``, ``seed``, ``material``, ``solver``;
* ``[material.rve]`` of ``hcg-fe2 fe2`` — the same plus ``realizations``;
* ``[rve]`` of ``hcg-fe2 cg-calibrate`` — ``mix``, ``box_length``, ``material`` (the fine-scale
  ones), ``seeds`` (the FS realizations), ``solver``, and the calibration's ``cg_seeds``.

Keys: ``mix`` — a mix preset name, a ``.toml`` file or a table (default ``"benchmark"``);
``box_length`` — cube edge L in mm, ≥ 4·da (required); ``material`` — the facet material, a
preset name or a table like every ``[material]`` (required); ``seed`` / ``seeds`` — geometry
seed(s) ≥ 0; ``realizations`` — 1, K > 1 or ``"per_point"``; ``solver`` — the options of
``PeriodicRVESolver``. :meth:`RVESpec.from_table` parses and checks the table (InputError
naming the key); keys of the former styles (``facet``, ``fs_seeds``) are refused with the name
of their replacement.

Also the seeds of RVE realizations (:func:`point_seed`, :func:`realization_seed`): an RVE's
geometry depends only on the run seed and a global index, never on the number of ranks.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hcg_fe2.config import ANY, check_schema, Gone
from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.geometry.mix import check_material_mix, mix_from_config
from hcg_fe2.geometry.periodic import min_box_length
from hcg_fe2.ldpm.material import material_from_config
from hcg_fe2.rve.solver import SolverOptions

__all__ = ["RVESpec", "RVE_KEYS", "point_seed", "realization_seed"]

#: Keys of every RVE table; a command adds the optional ones it uses (``seed``, ``seeds``,
#: ``realizations``) and its own (e.g. ``cg_seeds``).
RVE_KEYS = ("mix", "box_length", "material", "solver")
_OPTIONAL_KEYS = ("seed", "seeds", "realizations")


def point_seed(seed: int, global_cell: int) -> int:
    """Random seed of the RVE at a macro cell: ``SeedSequence(seed, spawn_key=(global_cell,))``.

    Depends only on the run seed and the *global* (partition-independent) cell index, so a
    point gets the same RVE on any number of ranks. Returns a non-negative int < 2³¹.
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(global_cell),))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


def realization_seed(seed: int, j: int) -> int:
    """Geometry seed of realization j of a pool (``SeedSequence(seed, spawn_key=(j, 1))``)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(j), 1))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


def _seed_ok(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, np.integer)) and v >= 0


@dataclass(frozen=True)
class RVESpec:
    """Definition of a periodic RVE (or a family of realizations of it).

    Attributes:
        mix: ``MixDesign`` (fine-scale or coarse-grained).
        material: ``FacetMaterial`` of the facets.
        box_length: cube edge L, mm (≥ 4 da).
        seed: run seed (≥ 0).
        realizations: 1 (one shared geometry), K > 1 (a pool) or ``"per_point"`` (FE²).
        solver: options of ``PeriodicRVESolver`` ({name: value}, see ``SolverOptions``).
        seeds: explicit geometry seeds of several realizations (the FS RVEs of a calibration).
        where: the table it came from, for messages (``rve``, ``material.rve``).
    """

    mix: object
    material: object
    box_length: float = 50.0
    seed: int = 0
    realizations: object = 1
    solver: dict = field(default_factory=dict)
    seeds: tuple = ()
    where: str = field(default="rve", compare=False, repr=False)

    def __post_init__(self):
        w = self.where
        require_positive(f"{w}.box_length", self.box_length, "mm")
        if not _seed_ok(self.seed):
            raise InputError(f"{w}.seed = {self.seed!r} must be an integer >= 0")
        r = self.realizations
        if r != "per_point" and (isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1):
            raise InputError(f"{w}.realizations = {r!r} must be an integer >= 1 or 'per_point'")
        if not all(_seed_ok(v) for v in self.seeds):
            raise InputError(f"{w}.seeds = {list(self.seeds)!r} must be a list of integers >= 0")
        SolverOptions.from_dict(dict(self.solver))  # validates

    @classmethod
    def from_table(cls, table, where: str = "rve", *, keys=("seed",), extra=()) -> "RVESpec":
        """Parse and check an RVE table (no geometry is built).

        Args:
            table: the configuration table (dict).
            where: its place in the configuration, for messages (``rve``, ``material.rve``).
            keys: which of the optional keys ``seed``, ``seeds``, ``realizations`` the command
                uses (others are refused as unknown).
            extra: further keys the command reads itself from the same table (allowed here,
                not parsed).

        Raises:
            InputError: an unknown or removed key, a missing ``box_length`` or ``material``, a
                value out of range — one line naming ``where.key``.
        """
        if not isinstance(table, dict):
            raise InputError(f"[{where}] must be a table (mix, box_length, material, ...)")
        bad = [k for k in keys if k not in _OPTIONAL_KEYS]
        if bad:
            raise ValueError(f"RVESpec.from_table: unknown optional keys {bad}")
        schema = {k: ANY for k in (*RVE_KEYS, *keys, *extra)}
        schema.setdefault("facet", Gone(f"{where}.facet is gone: give the facet material as {where}.material "
                                        "(a preset name or a table like [material])"))
        schema.setdefault("fs_seeds", Gone(f"{where}.fs_seeds is gone: the fine-scale seeds are {where}.seeds"))
        check_schema(table, schema, where)
        if "box_length" not in table:
            raise InputError(f"missing {where}.box_length (mm)")
        if "material" not in table:
            raise InputError(f"missing {where}.material: the facet material, a preset name (e.g. 'A') or a table "
                             "like [material]")
        mix = mix_from_config(table.get("mix", "benchmark"))
        material = material_from_config(table["material"])
        check_material_mix(table["material"], mix)   # a CG preset needs its own coarse-grained mix
        box = table["box_length"]
        if isinstance(box, bool) or not isinstance(box, (int, float)) or not box >= min_box_length(mix):
            raise InputError(f"{where}.box_length = {box!r} mm must be ≥ 4·da = {min_box_length(mix):g} mm")
        solver = table.get("solver", {})
        if not isinstance(solver, dict):
            raise InputError(f"{where}.solver must be a table of RVE solver options, got {solver!r}")
        seeds = table.get("seeds", ())
        if not isinstance(seeds, (list, tuple)) or ("seeds" in table and not seeds):
            raise InputError(f"{where}.seeds = {seeds!r} must be a non-empty list of integers >= 0")
        return cls(mix=mix, material=material, box_length=float(box), seed=table.get("seed", 0),
                   realizations=table.get("realizations", 1), solver=dict(solver), seeds=tuple(seeds), where=where)

    def solver_options(self) -> SolverOptions:
        """The ``SolverOptions`` of :attr:`solver`."""
        return SolverOptions.from_dict(dict(self.solver))

    def geometry_key(self, global_cell: int):
        """(geometry seed) of the RVE at a global cell."""
        if self.realizations == "per_point":
            return point_seed(self.seed, global_cell)
        if self.realizations == 1:
            return int(self.seed)
        return realization_seed(self.seed, point_seed(self.seed, global_cell) % int(self.realizations))

    def describe(self) -> dict:
        out = {"mix": self.mix.to_dict() if hasattr(self.mix, "to_dict") else str(self.mix),
               "material": self.material.to_dict() if hasattr(self.material, "to_dict") else str(self.material),
               "box_length_mm": float(self.box_length), "seed": int(self.seed),
               "realizations": self.realizations, "solver": dict(self.solver)}
        if self.seeds:
            out["seeds"] = list(self.seeds)
        return out
