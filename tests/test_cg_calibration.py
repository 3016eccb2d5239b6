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
                             initial={"tensile_strength": 1.1 * 3.44, "tensile_characteristic_length": 0.85 * 500.0},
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


# ---------------------------------------------------------------------------------------------
# synthetic two-parameter case: CG targets with known parameters
# ---------------------------------------------------------------------------------------------

#: A tiny FS mix (benchmark grading with d0 = 7.5 mm: ~70 particles in a 5·da box) and its CG
#: version n = 1.25 in the 5·n·da = 75 mm box (the same ~70 particles).
TINY = MIX.__class__.from_dict({**MIX.to_dict(), "name": "tiny", "min_aggregate_diameter": 7.5})
TINY_N, TINY_L = 1.25, 75.0
TENSION_12 = History("uniaxial_tension", 4.0e-4, 12, stop_after_peak=0.25)
#: the "unknown" CG parameters: σt and ℓt away from the FS values (3.44 MPa, 500 mm)
TRUE = {"tensile_strength": 0.9 * 3.44, "tensile_characteristic_length": 1.3 * 500.0}


@pytest.mark.slow
def test_synthetic_cg_targets_recover_known_parameters():
    """Targets made by the CG RVE itself with known (σt, ℓt); the calibration started at the FS
    values must return them to 1e-3 (Φ = 0 exactly there: same CG seed, common random numbers).
    The optimizer stops once a step changes the parameters by < 1e-4 (relative); with the
    default 1e-6 it takes ~8 more evaluations to reach ~1e-8 (measured: 33 evaluations)."""
    coarse = TINY.coarsened(TINY_N)
    truth = MATERIAL.replace(**TRUE)
    targets = compute_targets(coarse, truth, TINY_L, [7], [TENSION_12])
    setup = CalibrationSetup(TINY, MATERIAL, TINY_N, TINY_L, [TENSION_12], fs_seeds=(7,), cg_seeds=(7,),
                             parameters=tuple(TRUE), max_evaluations=40, parameter_tolerance=1e-4)
    r = calibrate(setup, targets)
    err = {p: r.parameters[p] / v - 1.0 for p, v in TRUE.items()}
    print(f"synthetic CG case ({targets.responses[0].n} increments): " + ", ".join(
        f"{p} {r.parameters[p]:.5g} (true {v:.5g}, rel. error {err[p]:+.1e})" for p, v in TRUE.items())
        + f"; Φ {r.initial_objective:.3e} → {r.objective:.3e} in {len(r.iterations)} evaluations, {r.wall_time:.0f} s")
    assert r.optimizer_status > 0                     # converged, not capped
    for p, v in TRUE.items():
        assert r.parameters[p] == pytest.approx(v, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# critical size from a response that did not snap back (docs/hcg_calibration.md, 'Size rules')
# ---------------------------------------------------------------------------------------------

E_SYN, FT_SYN, GF_SYN, L0_SYN = 30000.0, 3.0, 0.09, 100.0      # MPa, MPa, N/mm, mm
L_CH_SYN = E_SYN * GF_SYN / FT_SYN ** 2                        # 300 mm


def _synthetic_tension(opening, d_eps, n_post):
    """Strain-controlled uniaxial response of a crack band of size L0: linear to f_t, then
    ε = σ/E + w(σ)/L0 (``opening`` = w(σ), decreasing in σ), sampled every ``d_eps``."""
    from scipy.optimize import brentq

    from hcg_fe2.cg.calibration import RVEResponse

    eps_peak = FT_SYN / E_SYN
    n_pre = 6
    eps = np.concatenate([eps_peak * np.arange(1, n_pre + 1) / n_pre, eps_peak + d_eps * np.arange(1, n_post + 1)])
    sig = [E_SYN * e if e <= eps_peak * (1 + 1e-12) else
           brentq(lambda s, e=e: s / E_SYN + opening(s) / L0_SYN - e, 1e-9 * FT_SYN, FT_SYN, xtol=1e-15, rtol=1e-15)
           for e in eps]
    strain, stress = np.zeros((eps.size, 6)), np.zeros((eps.size, 6))
    strain[:, 0], stress[:, 0] = eps, sig
    return RVEResponse(strain, stress, True)


def test_critical_size_of_exponential_and_linear_softening():
    """Exponential w = (G_F/f_t)·ln(f_t/σ): l_cr = l_ch = E·G_F/f_t² (at the peak); the secant of
    the first post-peak increment over-estimates it by about Δσ/(2 f_t). Linear w = w_c(1 − σ/f_t):
    l_cr = 2·l_ch, exact."""
    from hcg_fe2.cg.calibration import critical_size_estimate

    errors = []
    for d_eps in (4e-6, 1e-6):
        r = _synthetic_tension(lambda s: GF_SYN / FT_SYN * np.log(FT_SYN / s), d_eps, 40)
        est = critical_size_estimate(r, L0_SYN)
        s1 = r.stress[6, 0]                                   # first post-peak increment
        x = (FT_SYN - s1) / FT_SYN
        errors.append(est.length / L_CH_SYN - 1.0)
        print(f"exponential, Δε = {d_eps:g}: l_cr {est.length:.3f} mm (analytic {L_CH_SYN:g}), rel. error "
              f"{errors[-1]:.2e}, first drop Δσ/f_t = {x:.2e}")
        assert est.young_modulus == pytest.approx(E_SYN, rel=1e-12)
        # the secant of the first interval is the tangent at the log-mean stress: exactly
        assert est.length == pytest.approx(L_CH_SYN * np.log(FT_SYN / s1) / x, rel=1e-9)
        assert 0.0 < errors[-1] <= x / 2 + x * x
    assert errors[1] < 0.3 * errors[0]                         # first order in the increment
    w_c = 2 * GF_SYN / FT_SYN
    lin = critical_size_estimate(_synthetic_tension(lambda s: w_c * (1 - s / FT_SYN), 2e-6, 20), L0_SYN, E=E_SYN)
    assert lin.length == pytest.approx(2 * L_CH_SYN, rel=1e-9) and lin.intervals == 20


def test_coarse_graining_limit_refuses_with_numbers():
    from hcg_fe2.cg.calibration import characteristic_length_a_priori, coarse_graining_limit

    c30 = get_mix("C30")
    r = _synthetic_tension(lambda s: GF_SYN / FT_SYN * np.log(FT_SYN / s), 1e-6, 40)
    ok = coarse_graining_limit(c30, MATERIAL, 2.5, response=r, box_length=L0_SYN)
    assert ok.admissible and not ok.rough and ok.max_factor == pytest.approx(ok.critical_size / 100.0)
    bad = coarse_graining_limit(c30, MATERIAL, 5.0, response=r, box_length=L0_SYN)
    assert not bad.admissible and bad.min_box_length == 500.0
    with pytest.raises(InputError, match=r"n = 5 for mix C30 \(da = 20 mm\) needs L ≥ 5·n·da = 500 mm, but l_cr ≈ "
                                         r"30\d\.\d mm from the FS tension response at L0 = 100 mm.*largest "
                                         r"admissible n is l_cr/\(5·da\) = 3\.0"):
        bad.require()
    guide = coarse_graining_limit(c30, get_material("C30"))
    assert guide.rough and guide.critical_size == pytest.approx(300.0 * 2.75 / 8.5)   # ℓt·E/(2·E0)
    assert guide.critical_size == pytest.approx(characteristic_length_a_priori(get_material("C30")))


def test_critical_size_of_the_set_a_target(targets):
    """A response that softened without snap-back at L0 has l_cr ≥ L0 (s ≤ 0)."""
    from hcg_fe2.cg.calibration import critical_size_estimate

    est = critical_size_estimate(targets.responses[0], 60.0)
    print(f"set A, L0 = 60 mm: l_cr ≈ {est.length:.1f} mm at σ̄11 = {est.stress:.2f} MPa "
          f"(peak {est.peak_stress:.2f}), {est.intervals} softening intervals, a-priori l_ch "
          f"{MATERIAL.macroscopic_young_modulus * MATERIAL.fracture_energy / MATERIAL.tensile_strength ** 2:.1f} mm")
    assert est.length >= 60.0 and est.intervals >= 3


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
