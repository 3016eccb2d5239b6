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
                               ("rve.fs_seeds=[-1]", "rve.fs_seeds"),
                               ("optimizer.diff_step=0.5", "diff_step"),
                               ("fine.mix='C99'", "mix preset")):
        with pytest.raises(InputError, match=message):
            resolve_config(cfg, [override])
