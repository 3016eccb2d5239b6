# SPDX-License-Identifier: MIT
"""One RVE table style: the same table means the same RVE in hcg-fe2 rve ([rve]), fe2
([material.rve]) and cg-calibrate ([rve]); the keys of the former styles are refused with the
name of their replacement. Configuration checks only (no geometry is built)."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest

from hcg_fe2.cg.run import build_setup
from hcg_fe2.cg.run import resolve_config as resolve_cg
from hcg_fe2.errors import InputError
from hcg_fe2.fe2.run import build_material_factory
from hcg_fe2.fe2.run import resolve_config as resolve_fe2
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.ldpm.material import get_material
from hcg_fe2.rve.run import resolve_config as resolve_rve
from hcg_fe2.rve.run import rve_spec
from hcg_fe2.rve.spec import RVESpec

CONFIGS = Path(__file__).parents[1] / "demos" / "configs"

#: one RVE table: a coarse-grained C40 mix (da = 2·10 mm), a material table on top of a
#: preset, solver options; L = 100 mm = 5·n·da passes the calibration's size rule too
TABLE = {"mix": {"preset": "C40", "coarse_graining_factor": 2.0}, "box_length": 100.0,
         "material": {"preset": "C40", "tensile_strength": 2.2}, "solver": {"compute_tangent": False}}


def _rve_cfg(table):
    return {"rve": {"seed": 4, **copy.deepcopy(table)},
            "path": {"type": "uniaxial_tension", "max_strain": 1e-4, "increments": 3}}


def _fe2_cfg(table):
    cfg = resolve_fe2(CONFIGS / "fe2_prism_tension.toml")
    cfg["material"]["rve"] = {"seed": 4, "realizations": 1, **copy.deepcopy(table)}
    return cfg


def _cg_cfg(table):
    cfg = resolve_cg(CONFIGS / "cg_calibration.toml")
    cfg["coarse_graining_factor"] = 1.0
    cfg["rve"] = {"seeds": [4], "cg_seeds": [5], **copy.deepcopy(table)}
    return cfg


def test_the_same_table_is_the_same_rve_in_the_three_commands():
    a = rve_spec(resolve_rve(config=_rve_cfg(TABLE)))
    fe2_cfg = resolve_fe2(config=_fe2_cfg(TABLE))
    from hcg_fe2.fe2.run import _rve_spec

    b = _rve_spec(fe2_cfg["material"])
    c = build_setup(resolve_cg(config=_cg_cfg(TABLE)))
    mix = get_mix("C40").coarsened(2.0)
    material = get_material("C40").replace(tensile_strength=2.2)
    for spec in (a, b):
        assert spec == RVESpec(mix=mix, material=material, box_length=100.0, seed=4, solver={"compute_tangent": False})
    assert (c.fine_mix, c.fine_material, c.box_length, c.solver_options) == (mix, material, 100.0,
                                                                              {"compute_tangent": False})
    assert c.fs_seeds == (4,) and c.cg_seeds == (5,)
    assert callable(build_material_factory(fe2_cfg))   # the FE² material is built from that spec


@pytest.mark.parametrize("change, message", [
    ({"box_length": 60.0}, r"box_length = 60.0 mm must be ≥ 4·da = 80 mm"),
    ({"box_length": None}, r"missing {where}.box_length \(mm\)"),
    ({"material": None}, r"missing {where}.material: the facet material"),
    ({"material": "Z"}, r"unknown|preset"),
    ({"mix": "C99"}, r"mix preset"),
    ({"solver": {"method": "bfgs"}}, r"method"),
    ({"box_lenght": 100.0}, r"unknown key 'box_lenght' in {where}"),
    ({"facet": {"preset": "A"}}, r"^{where}.facet is gone: give the facet material as {where}.material"),
    ({"fs_seeds": [1]}, r"^{where}.fs_seeds is gone: the fine-scale seeds are {where}.seeds$"),
])
def test_bad_or_former_keys_are_refused_alike(change, message):
    table = {k: v for k, v in {**TABLE, **change}.items() if v is not None}
    for where, build in (("rve", lambda t: resolve_rve(config=_rve_cfg(t))),
                         ("material.rve", lambda t: resolve_fe2(config=_fe2_cfg(t))),
                         ("rve", lambda t: resolve_cg(config=_cg_cfg(t)))):
        with pytest.raises(InputError, match=message.format(where=where.replace(".", r"\."))):
            build(table)


def test_per_command_keys():
    with pytest.raises(InputError, match="unknown key 'realizations' in rve"):
        resolve_rve(config=_rve_cfg({**TABLE, "realizations": 2}))
    with pytest.raises(InputError, match="unknown key 'seeds' in material.rve"):
        resolve_fe2(config=_fe2_cfg({**TABLE, "seeds": [1]}))
    with pytest.raises(InputError, match="rve.seeds = \\[\\] must be a non-empty list"):
        resolve_cg(config=_cg_cfg({**TABLE, "seeds": []}))
    with pytest.raises(InputError, match="material.rve.realizations = 0 must be"):
        RVESpec.from_table({**TABLE, "realizations": 0}, "material.rve", keys=("seed", "realizations"))
