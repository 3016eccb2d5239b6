# SPDX-License-Identifier: MIT
"""Every demo in ``demos/`` runs in its reduced mode (``--quick``) and gives a physical result.

Each case is one entry of :data:`CASES`: the script, its extra arguments, and a check that reads
the demo's output folder and asserts a physical quantity with a stated tolerance. The demos run
as subprocesses with this interpreter on one rank (no mpirun). Adding a demo = adding an entry.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from hcg_fe2.discrete.run import read_history as read_discrete_history
from hcg_fe2.fe2.run import read_history as read_fe2_history
from hcg_fe2.ldpm.material import FacetMaterial, get_material

ROOT = Path(__file__).resolve().parents[1]
SET_A = get_material("A")


@dataclass
class DemoCase:
    script: str
    check: Callable[[Path], None]
    args: list = field(default_factory=list)
    timeout_s: float = 300.0


def check_geometry(out: Path) -> None:
    """Placed/target particle volume ≈ 1 (just below, by construction), the facet volumes tile
    the specimen, and the periodic RVE's tetrahedra tile its cell."""
    report = json.loads((out / "run.json").read_text())
    for name, s in report["specimens"].items():
        ratio = s["placed_particle_volume_mm3"] / s["target_particle_volume_mm3"]
        print(f"{name}: placed/target particle volume {ratio:.5f}")
        assert 0.99 <= ratio <= 1.0, f"{name}: placed/target particle volume {ratio:.5f} not in [0.99, 1]"
        if name == "periodic_rve":
            assert abs(s["tet_volume_mm3"] / s["volume_mm3"] - 1.0) < 1e-12
            assert 0.0 < s["max_edge_length_mm"] < 0.5 * s["box_length_mm"]
        else:
            assert s["sum_A_l_over_3_rel_error"] < 1e-6, f"{name}: Σ A ℓ/3 ≠ V"


def check_fe2_prism(out: Path) -> None:
    """FE² prism in tension: the first-increment secant modulus is the LDPM macroscopic modulus
    E = E0(2 + 3α)/(4 + α) within 10 % (the relaxed RVE is a few per cent softer, the fixed ends
    slightly stiffer), and at the end of the quick path (ε = 1.5e-4, pre-peak) the stress is
    in the tensile-strength band 0.7–1.3 σt and clearly below the elastic line (the RVEs crack).
    The discrete LDPM prism over the same displacement lands in the same band."""
    e_mod = SET_A.macroscopic_young_modulus
    st = SET_A.tensile_strength
    h = read_fe2_history(out / "fe2_tension" / "history.csv")
    eps = h["top.uz_mm"] / 100.0
    sig = h["top.Fz_N"] / 2500.0
    secant = sig[0] / eps[0]
    print(f"FE²: secant modulus {secant:.0f} MPa (E = {e_mod:.0f}), σ = {sig[-1]:.3f} MPa at ε = {eps[-1]:.2e} "
          f"(σt = {st}, elastic line {e_mod * eps[-1]:.2f} MPa)")
    assert abs(secant - e_mod) / e_mod < 0.10
    assert 0.7 * st <= sig[-1] <= 1.3 * st
    assert sig[-1] < 0.8 * e_mod * eps[-1]
    assert h["min_acoustic_ratio"][-1] < 1.0 - 1e-3     # cracked RVEs: no longer the elastic tangent
    d = read_discrete_history(out / "discrete_tension" / "history.csv")
    s_d = float(np.max(d["top.Fz_N"])) / 2500.0
    ratio = float(np.max(d["kinetic_energy_Nmm"][d["time_s"] > 0.002] /
                         np.maximum(d["internal_work_Nmm"][d["time_s"] > 0.002], 1e-300)))
    print(f"discrete: largest σ = {s_d:.3f} MPa, kinetic/internal ≤ {ratio:.2e}")
    assert 0.7 * st <= s_d <= 1.3 * st
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["quick"] is True


def check_discrete_benchmarks(out: Path) -> None:
    """Uniaxial strain of the benchmark cylinder to ε ≈ 0.001: initial slope dσ/dε within 3 % of the
    cross-code ≈ 40.2 GPa, quasi-static (kinetic/internal energy < 2 %), energy-balance error < 1 %."""
    report = json.loads((out / "uniaxial_strain" / "report.json").read_text())
    slope = report["initial_slope_MPa"]
    print(f"uniaxial strain: initial slope {slope:.0f} MPa (reference ≈ 40 200), kinetic/internal "
          f"≤ {report['max_kinetic_to_internal_ratio_after_ramp']:.2e}, energy error ≤ {report['max_energy_error']:.2e}")
    assert abs(slope - 40200.0) / 40200.0 < 0.03
    assert report["max_kinetic_to_internal_ratio_after_ramp"] < 0.02
    assert report["max_energy_error"] < 0.01


def check_deep_beam(out: Path) -> None:
    """B2 CG over the first 3 ms: the supports carry the plates' load (quasi-static, 5 %), the
    energy balance holds (1e-3), the bars are stressed but elastic this early."""
    m = json.loads((out / "summary.json").read_text())["models"]["cg"]
    assert m["finished"] and m["final_load_kN"] > 10.0
    assert abs(m["final_support_reaction_kN"] / m["final_load_kN"] - 1.0) < 0.05
    assert m["final_energy_error"] < 1e-3
    assert 0.0 < m["steel_max_stress_MPa"] < 376.0
    assert (out / "load_deflection.png").stat().st_size > 0


def check_cg_verification(out: Path) -> None:
    """CG cylinder (C30, n = 2.5) to ε ≈ 6e-4 between two rigid plates: the plates carry the same
    load (quasi-static, 1 %), kinetic/internal energy stays below 1 % after the ramp, the energy
    balance holds (1e-3), and the elastic slope of nominal stress vs strain lies in 0.80–1.00 of
    the macroscopic modulus E = E0(2 + 3α)/(4 + α) of the run's material: E is the affine
    (uniform-strain) estimate, an upper bound for the random assembly, which relaxes below it
    (the periodic FE² RVE gives ≈ 0.90 E); this 60-particle specimen, loaded through 15 plate
    contact nodes, is softer still."""
    s = json.loads((out / "summary.json").read_text())
    (name, r), = s["tests"]["cylinder"]["runs"].items()
    info = json.loads((out / name / "run.json").read_text())
    e_mod = FacetMaterial.from_dict(info["material"]).macroscopic_young_modulus
    print(f"CG cylinder: elastic slope {r['elastic_slope_MPa']:.0f} MPa = {r['elastic_slope_MPa'] / e_mod:.3f} E "
          f"(E = {e_mod:.0f}), plate balance {r['support_balance_final']:.2e}, kinetic/internal ≤ "
          f"{r['kinetic_to_internal_max_after_ramp']:.2e}, energy error {r['final_energy_error']:.2e}")
    assert r["finished"] and s["quick"] is True
    assert abs(r["support_balance_final"]) < 0.01
    assert r["kinetic_to_internal_max_after_ramp"] < 0.01
    assert r["final_energy_error"] < 1e-3
    assert 0.80 <= r["elastic_slope_MPa"] / e_mod <= 1.00
    assert (out / "cylinder.png").stat().st_size > 0


def check_fe2_beam(out: Path) -> None:
    """FE² of the deep beam B10 in the elastic range (h = 95 mm, plate displacement 0.04 mm in 2
    increments): no RVE is active and none was solved, the largest activation indicator grows
    linearly with the load (ratio 2 between the increments, 1e-9) and stays below the threshold
    (measured 0.723 < 0.8); the load–deflection curve is linear (secant slopes equal, 1e-9) and
    equals the FE² solution with the RVE's homogenized elastic tangent at every point (1e-9,
    measured 2e-13). The slope is 1.45 × the Timoshenko stiffness of the transformed section with
    E = 1/S₁₁ of the RVE tangent: the macro model is stiffer than beam theory by the P1 elements
    (5 over the depth), by the 100 mm bilateral support strips (+16–18 % measured, docs/fe2.md
    "Partial surfaces") and by the deep-beam effects beam theory leaves out; the band 1.2–1.7
    checks that the slope is this beam's (modulus, section, span, steel), not a bound."""
    s = json.loads((out / "summary.json").read_text())
    h = read_fe2_history(out / "fe2_cg" / "history.csv")
    load = h["support_left.Fz_N"] + h["support_right.Fz_N"]
    defl = -h["midspan.uz_mm"]
    ref = read_fe2_history(out / "elastic_reference" / "history.csv")
    ref_load = ref["support_left.Fz_N"] + ref["support_right.Fz_N"]
    print(f"B10 FE² quick: loads {load / 1e3} kN at {defl} mm, max indicator {h['max_indicator']}, "
          f"FE²/elastic {load / ref_load}, slope/Timoshenko {s['slope_over_timoshenko']:.3f}")
    assert s["quick"] is True and s["completed"] and s["steps"] == 2
    assert np.all(h["active_fraction"] == 0.0) and s["rve_solves"] == 0
    assert np.all(h["min_acoustic_ratio"] == 1.0)        # no RVE: elastic, elliptic
    assert np.all(h["max_indicator"] < s["threshold"])
    assert abs(h["max_indicator"][1] / h["max_indicator"][0] - 2.0) < 1e-9
    secant = load / defl
    assert abs(secant[1] / secant[0] - 1.0) < 1e-9
    assert np.all(np.abs(load / ref_load - 1.0) < 1e-9)
    assert 1.2 < s["slope_over_timoshenko"] < 1.7
    assert (out / "load_deflection.png").stat().st_size > 0
    assert (out / "fe2_cg" / "fields.xdmf").is_file()
    # the damage map reads the last frame back from the XDMF file: no cell active, no damage
    m = s["damage_map"]
    assert m["load_factor"] == pytest.approx(0.04, abs=1e-12) and m["active_cells"] == 0
    assert m["max_damage"] == 0.0 and (out / "damage_map.png").stat().st_size > 0
    assert m["band_cells"] == (0 if s["regularization"] == "crack_band_post_peak" else None)


CASES = {
    "geometry": DemoCase("demo_geometry.py", check_geometry),
    "fe2_prism": DemoCase("demo_fe2_prism.py", check_fe2_prism),
    "discrete_benchmarks": DemoCase("demo_discrete_benchmarks.py", check_discrete_benchmarks),
    "deep_beam": DemoCase("demo_deep_beam.py", check_deep_beam),
    "cg_verification": DemoCase("demo_cg_verification.py", check_cg_verification),
    "fe2_beam": DemoCase("demo_fe2_beam.py", check_fe2_beam),
}


@pytest.mark.parametrize("name", list(CASES))
def test_demo_quick(name, tmp_path):
    case = CASES[name]
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    out = tmp_path / name
    cmd = [sys.executable, str(ROOT / "demos" / case.script), "--quick", "--outdir", str(out), *case.args]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=case.timeout_s)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    case.check(out)


@pytest.mark.parametrize("script, option, message", [
    ("demo_fe2_beam.py", ["--compare", "results"], "--compare 'results': expected LABEL=RUN_FOLDER"),
    ("demo_fe2_beam.py", ["--compare", "other=/nonexistent/run"],
     "--compare 'other=/nonexistent/run': no history.csv in /nonexistent/run nor in /nonexistent/run/fe2_*/"),
    ("demo_fe2_prism.py", ["--discrete-scale", "0.5"], "--discrete-scale 0.5: must be in [1, 4]"),
    ("demo_fe2_prism.py", ["--discrete-scale", "nan"], "--discrete-scale nan: must be in [1, 4]"),
])
def test_bad_demo_option_is_refused_before_any_work(script, option, message, tmp_path):
    """A bad option value of a demo: one line naming it, exit status ≠ 0, nothing written."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(ROOT / "demos" / script), "--quick", "--outdir", str(out), *option],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert proc.stderr.strip() == message and "Traceback" not in proc.stderr
    assert not out.exists()
