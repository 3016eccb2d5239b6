# SPDX-License-Identifier: MIT
"""Shortened versions of the discrete validation runs (full runs: benchmarks/validate_discrete.py).

* elastic free vibration without damping conserves energy (drift < 1e-3 over 10⁴ steps);
* the eigenfrequencies of the benchmark prism (elastic K, lumped M, bottom fixed) match the
  cross-code free-vibration frequencies 1409 Hz and 3011 Hz within 2 %;
* the uniaxial-strain cylinder, run to ε = 0.005 with mass scaling 100 (kinetic energy checked),
  gives the reference 148 MPa within 3 % and the initial slope ≈ 40.2 GPa.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.discrete.run import read_history, resolve_config, run

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "ldpm-benchmarks"


def test_elastic_free_vibration_conserves_energy(tmp_path):
    """A pulse, then 10⁴ undamped steps: W_int + K stays equal to W_ext (relative 1e-3)."""
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import Prism
    from hcg_fe2.geometry.specimen import generate_specimen
    from hcg_fe2.io.hdf5 import save_specimen

    path = tmp_path / "p.h5"
    save_specimen(generate_specimen(get_mix("benchmark"), Prism(60.0, 60.0, 60.0), 2), path)
    cfg = {
        "specimen": {"file": str(path)},
        "material": {"preset": "A", "tensile_strength": 1000.0, "compressive_yield_stress": 1e5},
        "solver": {"time_step_factor": 0.9, "duration": 1.0},
        "sets": {"bottom": {"plane": "z", "value": "min"}, "corner": {"nearest": [60.0, 60.0, 60.0]}},
        "bc": [{"set": "bottom", **{k: 0.0 for k in ("ux", "uy", "uz", "rx", "ry", "rz")}}],
        "load": [{"set": "corner", "ux": {"type": "ramp_release", "peak": 50.0, "ramp_time": 2e-5,
                                          "release_time": 2e-5}}],
        "output": {"every": 50, "progress_every": 0},
    }
    # the automatic Δt of this specimen, from a run of zero steps
    dt = run(resolve_config(config=cfg), tmp_path / "probe", MPI.COMM_SELF, max_steps=0).time_step
    release_steps = int(np.ceil(4e-5 / dt)) + 2
    cfg["solver"]["duration"] = (release_steps + 10_000) * dt * (1 - 1e-9)
    summary = run(resolve_config(config=cfg), tmp_path / "fv", MPI.COMM_SELF)
    assert summary.steps >= release_steps + 10_000 - 1
    h = read_history(tmp_path / "fv" / "history.csv")
    after = h["time_s"] > (release_steps + 1) * dt
    w_ext = h["external_work_Nmm"][after]
    total = h["internal_work_Nmm"][after] + h["kinetic_energy_Nmm"][after]
    assert np.ptp(w_ext) <= 1e-12 * w_ext.max(), "no external work after the release"
    drift = np.ptp(total) / w_ext.max()
    assert h["kinetic_energy_Nmm"][after].max() > 0.3 * w_ext.max(), "the specimen must vibrate"
    assert drift < 1e-3, f"energy drift {drift:.2e} over 10⁴ steps"
    # the balance itself carries the O(Δt) error of the trapezoidal work of the ~40-step pulse
    assert np.abs(total - w_ext).max() / w_ext.max() < 1e-2


def test_prism_eigenfrequencies_match_the_benchmark_free_vibration():
    """Lowest modes of K φ = ω² M φ (bottom face fixed): 1409 Hz bending, 3011 Hz torsion."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    from hcg_fe2.geometry.workbench import import_workbench
    from hcg_fe2.ldpm.forces import elastic_stiffness_matrix
    from hcg_fe2.ldpm.material import get_material

    spec = import_workbench(str(DATA / "prism100x100x200" / "prism100x100x200"), d0=6.0)
    m = get_material("A")
    f = spec.facets
    k = elastic_stiffness_matrix(f.area, f.length, f.normal, f.tangent_m, f.tangent_l, f.lever_a, f.lever_b,
                                 f.node_a, f.node_b, spec.n_nodes, m.normal_modulus,
                                 m.shear_normal_coupling * m.normal_modulus)
    rho = m.density / spec.density
    mass = np.concatenate([np.repeat(spec.cells.mass[:, None], 3, axis=1), spec.cells.rotational_inertia],
                          axis=1).reshape(-1) * rho
    free = np.repeat(spec.nodes[:, 2] > 1e-9, 6)
    kf = k[free][:, free].tocsc()
    mf = sp.diags(mass[free]).tocsc()
    omega2, modes = eigsh(kf, k=3, M=mf, sigma=0.0, which="LM", tol=1e-10)
    order = np.argsort(omega2)
    freq = np.sqrt(omega2[order]) / (2 * np.pi)
    modes = modes[:, order]
    # the corner node's rotations tell the modes apart: bending (θx, θy) vs torsion (θz)
    corner = int(np.argmin(np.linalg.norm(spec.nodes - [100.0, 100.0, 200.0], axis=1)))
    full = np.zeros((mass.size, 3))
    full[free] = modes
    rot = np.abs(full.reshape(spec.n_nodes, 6, 3)[corner, 3:])
    bending, torsion = freq[:2], freq[2]
    assert np.all(rot[0:2, 2] < 0.25 * (rot[0:2, 0] + rot[0:2, 1])), f"modes 1-2 are not bending: {rot}"
    assert rot[2, 2] > 20 * (rot[2, 0] + rot[2, 1]), f"mode 3 is not torsion: {rot}"
    assert np.allclose(bending, 1409.0, rtol=0.02), f"bending {bending} Hz vs 1409 Hz"
    assert abs(torsion - 3011.0) / 3011.0 < 0.02, f"torsion {torsion} Hz vs 3011 Hz"


def test_uniaxial_strain_cylinder_to_half_a_percent(tmp_path):
    cfg = resolve_config(ROOT / "demos" / "configs" / "uniaxial_strain.toml",
                         ["solver.duration=0.0216", "solver.mass_scaling=100.0", "output.every=20",
                          f"specimen.workbench={DATA / 'cylinder100x200' / 'cylinder100x200'}"])
    run(cfg, tmp_path / "us", MPI.COMM_SELF)
    h = read_history(tmp_path / "us" / "history.csv")
    eps = -h["top.uz_mm"] / 200.0
    sig = -h["top.Fz_N"] / (np.pi * 50.0**2)
    s = float(np.interp(0.005, eps, sig))
    assert abs(s - 148.0) / 148.0 < 0.03, f"σ(ε = 0.005) = {s:.1f} MPa vs 148 MPa"
    early = (eps > 2e-4) & (eps < 1e-3)
    slope = np.polyfit(eps[early], sig[early], 1)[0]
    assert abs(slope - 40200.0) / 40200.0 < 0.03, f"initial slope {slope:.0f} MPa vs ≈ 40 200 MPa"
    ratio = h["kinetic_energy_Nmm"] / np.maximum(h["internal_work_Nmm"], 1e-300)
    assert ratio[h["time_s"] > 0.004].max() < 0.02, "mass scaling must keep the run quasi-static"


@pytest.mark.parametrize("name", ["free_vibration", "uniaxial_strain", "unconfined_compression_free",
                                  "unconfined_compression_fixed", "dogbone_tension"])
def test_shipped_configs_are_valid(name):
    cfg = resolve_config(ROOT / "demos" / "configs" / f"{name}.toml")
    assert cfg["bc"] and cfg["solver"]["duration"] > 0


def test_dogbone_nominal_stress_is_force_over_the_neck_section():
    """Dog-bone: F and F/(60·50 mm²) are reported (F/(50·74) only for comparison); the shipped
    plot divides by the neck's 3000 mm²."""
    from hcg_fe2.discrete.validation import dogbone_response

    u = np.linspace(0.0, 0.05, 11)
    force = 6000.0 * np.sin(np.pi * u / 0.06)          # peak 6000 N at u = 0.03 mm
    r = dogbone_response({"top.uz_mm": u, "top.Fz_N": force})
    assert r["peak_force_N"] == pytest.approx(6000.0, rel=1e-12)
    assert r["displacement_at_peak_mm"] == pytest.approx(0.03, rel=1e-12)
    assert r["peak_nominal_stress_MPa"] == pytest.approx(6000.0 / 3000.0, rel=1e-12)
    assert r["peak_stress_50x74_MPa"] == pytest.approx(6000.0 / 3700.0, rel=1e-12)
    cfg = resolve_config(ROOT / "demos" / "configs" / "dogbone_tension.toml")
    assert cfg["output"]["plot"]["y_scale"] == pytest.approx(1.0 / (60.0 * 50.0), rel=1e-12)
