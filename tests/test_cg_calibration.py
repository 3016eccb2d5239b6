# SPDX-License-Identifier: MIT
"""HCG calibration (docs/hcg_calibration.md).

The identity check: with n = 1 and the CG realizations equal to the FS ones, the CG problem is
the FS problem, Φ(p_FS) = 0 exactly, and the optimizer started from perturbed facet parameters
must return to p_FS. The tension history alone identifies σt (the peak) and ℓt (the softening);
the test uses it to stay within the suite's budget (one RVE of ~160 particles per evaluation).
"""
from __future__ import annotations

import numpy as np
import pytest

from hcg_fe2.cg.calibration import (CalibrationSetup, History, Targets, calibrate, characteristic_length_bound,
                                    check_size_rules, compute_targets)
from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.ldpm.material import get_material

MIX = get_mix("benchmark")
MATERIAL = get_material("A")
#: tension well into the softening branch (to 25 % of the peak): σt and ℓt both shape the curve
TENSION = History("uniaxial_tension", 4.0e-4, 16, stop_after_peak=0.25)


@pytest.fixture(scope="module")
def targets():
    return compute_targets(MIX, MATERIAL, 60.0, [1], [TENSION])


def test_size_rules_refuse_too_coarse_factor():
    check_size_rules(MIX, 1.0, 60.0)
    with pytest.raises(InputError, match="coarse_graining_factor n = 1.5.*L ≥ 5·n·da = 90 mm"):
        CalibrationSetup(MIX, MATERIAL, 1.5, 60.0, [TENSION])
    with pytest.raises(InputError, match="elastic parameters are not re-identified"):
        CalibrationSetup(MIX, MATERIAL, 1.0, 60.0, [TENSION], parameters=("normal_modulus",))
    with pytest.raises(InputError, match="diff_step"):
        CalibrationSetup(MIX, MATERIAL, 1.0, 60.0, [TENSION], diff_step=0.0)
    with pytest.raises(InputError, match="history type"):
        History("shear", 1e-3, 5)


def test_targets_round_trip_hdf5(targets, tmp_path):
    t = targets.responses[0]
    assert t.n >= 8 and np.max(t.stress[:, 0]) > 3.0          # a peak of ~3.8 MPa was reached
    targets.save(tmp_path / "t.h5")
    back = Targets.load(tmp_path / "t.h5")
    assert back.histories == targets.histories and back.seeds == [1]
    np.testing.assert_array_equal(back.responses[0].stress, t.stress)
    np.testing.assert_array_equal(back.responses[0].dissipated_energy, t.dissipated_energy)


def test_rve_below_critical_size_passes_and_snap_back_is_refused(targets):
    """docs/hcg_calibration.md, 'Size rules', rule 3: L < l_cr. Set A (ℓt = 500 mm) at L = 60 mm
    softens smoothly, and its l_ch
    lower bound exceeds L; with ℓt = 10 mm the same RVE snaps back and is refused."""
    bound = characteristic_length_bound(targets.responses[0], 60.0)
    print(f"set A, L = 60 mm: l_ch ≥ {bound:.1f} mm")
    assert targets.responses[0].completed and bound > 60.0
    brittle = MATERIAL.replace(tensile_characteristic_length=10.0)
    with pytest.raises(InputError, match="snap-back means L ≥ l_cr"):
        compute_targets(MIX, brittle, 60.0, [1], [TENSION])


def test_identity_calibration_recovers_fine_parameters(targets):
    setup = CalibrationSetup(MIX, MATERIAL, 1.0, 60.0, [TENSION], fs_seeds=(1,), cg_seeds=(1,),
                             parameters=("tensile_strength", "tensile_characteristic_length"),
                             initial={"tensile_strength": 1.2 * 3.44, "tensile_characteristic_length": 0.7 * 500.0},
                             max_evaluations=40)
    r = calibrate(setup, targets)
    st, lt = r.parameters["tensile_strength"], r.parameters["tensile_characteristic_length"]
    print(f"identity calibration: σt {st:.4f} (FS 3.44), ℓt {lt:.2f} (FS 500), Φ {r.initial_objective:.3e} → "
          f"{r.objective:.3e} in {len(r.iterations)} evaluations, {r.wall_time:.1f} s")
    assert r.objective < 1e-8 * r.initial_objective          # Φ(p_FS) = 0 exactly
    assert st == pytest.approx(3.44, rel=1e-3)
    assert lt == pytest.approx(500.0, rel=1e-3)


def test_runner_rejects_bad_configs():
    from pathlib import Path

    from hcg_fe2.cg.run import resolve_config

    cfg = Path(__file__).parents[1] / "demos" / "configs" / "cg_calibration.toml"
    resolve_config(cfg)
    for override, message in (("coarse_graining_factor=2.0", "L ≥ 5·n·da"),
                               ("parameters.names=['normal_modulus']", "elastic parameters"),
                               ("history.0.type='shear'", "history type"),
                               ("rve.seeds=[-1]", "rve.seeds"),
                               ("rve.cg_seeds=[]", "rve.cg_seeds"),
                               ("optimizer.diff_step=0.5", "diff_step"),
                               ("rve.mix='C99'", "mix preset"),
                               # the keys of the former style, each refused with its replacement
                               ("fine.mix='benchmark'", r"^\[fine\] is gone: put mix and material in \[rve\]"),
                               ("rve.fs_seeds=[1]", r"^rve.fs_seeds is gone: the fine-scale seeds are rve.seeds$"),
                               ("solver.compute_tangent=false", r"^\[solver\] is gone from cg-calibrate: give the "
                                                                "RVE solver options as rve.solver")):
        with pytest.raises(InputError, match=message):
            resolve_config(cfg, [override])


RUN_CONFIG = """
title = "tiny calibration"
coarse_graining_factor = 1.0
[rve]
mix = "benchmark"
material = "A"
box_length = 60.0
seeds = [1]
cg_seeds = [1]
solver = { compute_tangent = false }
[[history]]
type = "uniaxial_tension"
max_strain = 1.5e-4
increments = 5
stop_after_peak = 0.5
[parameters]
names = ["tensile_strength"]
initial = { tensile_strength = 4.0 }
[optimizer]
max_evaluations = 1
"""

#: calibration.json keys (unchanged by the move to the run lifecycle)
CALIBRATION_KEYS = {"config", "parameters", "fine_parameters", "objective", "initial_objective", "evaluations",
                    "optimizer", "coarse_mix", "fs_seeds", "cg_seeds", "cg_material", "targets", "wall_time_s",
                    "versions"}


def test_runner_outputs(tmp_path):
    """cg-calibrate end to end (a few evaluations of one 60 mm RVE): calibration.json keeps its keys,
    evaluations.csv holds the same evaluations, run.json is the lifecycle's."""
    import json
    import types

    from hcg_fe2.cg.run import cmd_calibrate
    from hcg_fe2.io.results import read_history_csv

    cfg = tmp_path / "cal.toml"
    cfg.write_text(RUN_CONFIG)
    out = tmp_path / "out"
    assert cmd_calibrate(types.SimpleNamespace(config=str(cfg), outdir=str(out), set=[])) == 0
    cal = json.loads((out / "calibration.json").read_text())
    assert set(cal) == CALIBRATION_KEYS
    assert cal["fs_seeds"] == [1] and cal["cg_seeds"] == [1]
    assert cal["config"]["rve"]["seeds"] == [1]
    ev = read_history_csv(out / "evaluations.csv")
    assert list(ev) == ["evaluation", "tensile_strength", "objective", "wall_time_s"]
    assert len(ev["evaluation"]) == len(cal["evaluations"]) >= 2
    assert np.allclose(ev["objective"], [e["objective"] for e in cal["evaluations"]], rtol=1e-12, atol=0)
    assert ev["tensile_strength"][0] == 4.0 and ev["objective"][0] == pytest.approx(cal["initial_objective"])
    info = json.loads((out / "run.json").read_text())
    assert info["command"] == "cg-calibrate" and info["seeds"] == {"fs": [1], "cg": [1]}
    assert info["evaluations"] == len(cal["evaluations"]) and info["parameters"] == cal["parameters"]
    # max_evaluations = 1 ends the optimizer on its evaluation budget (status 0): run.json says so
    assert cal["optimizer"]["status"] == 0
    assert info["status"] == "stopped" and info["reason"] == cal["optimizer"]["message"] and "versions" in info
    for name in ("cg_material.toml", "targets.h5", "fit.png", "config.resolved.json"):
        assert (out / name).is_file(), name
