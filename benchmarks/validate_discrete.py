# SPDX-License-Identifier: MIT
"""Full-length validation of the discrete LDPM solver against the cross-code benchmark values.

Runs (``--case``):

* ``free_vibration`` — ``demos/configs/free_vibration.toml`` (prism, 50 N corner pulse); the
  dominant frequencies of the corner-node response after release are compared with 1409 Hz
  (u_x, u_y, u_z, θ_x, θ_y) and 3011 Hz (θ_z), tolerance 2 %.
* ``uniaxial_strain`` — ``demos/configs/uniaxial_strain.toml`` (cylinder, 50 mm/s); the stresses
  at ε = 0.005 … 0.0499 are compared with 148 / 196 / 279 / 357 / 441 / 540 MPa, tolerance 3 %.
  Mass scaling (``--mass-scaling``, default 100) shortens the run; the report gives the largest
  kinetic-to-internal energy ratio so the quasi-static assumption can be judged.

Each case writes ``<outdir>/<case>/report.json`` and ``report.md`` (measured next to reference)
and a PNG; the run outputs (history.csv, run.json, ...) are in the same folder. Works under
``mpirun -n 2 python -m mpi4py benchmarks/validate_discrete.py``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
FREQUENCY_REFERENCE = {"ux": 1409.0, "uy": 1409.0, "uz": 1409.0, "rx": 1409.0, "ry": 1409.0, "rz": 3011.0}
STRESS_REFERENCE = [(0.005, 148.0), (0.01, 196.0), (0.02, 279.0), (0.03, 357.0), (0.04, 441.0), (0.0499, 540.0)]


def dominant_frequency(t: np.ndarray, y: np.ndarray, f_min: float = 200.0) -> float:
    """Frequency (Hz) of the largest spectral peak of ``y(t)`` above ``f_min``.

    Hann window, ×32 zero padding and a parabolic fit of the log-magnitude around the peak
    (accurate to a small fraction of the 1/T bin for a dominant mode).
    """
    y = np.asarray(y, float) - np.mean(y)
    dt = float(np.mean(np.diff(t)))
    n = y.size
    w = np.hanning(n)
    nfft = 32 * int(2 ** np.ceil(np.log2(n)))
    spec = np.abs(np.fft.rfft(y * w, nfft))
    freq = np.fft.rfftfreq(nfft, dt)
    spec[freq < f_min] = 0.0
    k = int(np.argmax(spec))
    if 0 < k < spec.size - 1:
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        shift = 0.5 * (a - c) / (a - 2 * b + c)
    else:
        shift = 0.0
    return float((k + shift) * (freq[1] - freq[0]))


def run_case(case: str, outdir: Path, overrides: list[str], comm) -> dict:
    from hcg_fe2.discrete.run import read_history, resolve_config, run

    config = ROOT / "demos" / "configs" / f"{case}.toml"
    cfg = resolve_config(config, overrides)
    cfg["specimen"] = {k: (str(ROOT / v) if k == "workbench" else v) for k, v in cfg["specimen"].items()}
    summary = run(cfg, outdir, comm)
    report = {"case": case, "config": str(config.relative_to(ROOT)), "overrides": overrides,
              "ranks": comm.size, "steps": summary.steps, "time_step_s": summary.time_step,
              "wall_time_s": summary.wall_time, "final_energy_error": summary.energy_error}
    if comm.rank != 0:
        return report
    h = read_history(outdir / "history.csv")
    report["max_energy_error"] = float(np.max(h["energy_error"][len(h["energy_error"]) // 10:]))
    if case == "free_vibration":
        release = 0.01 + 4e-5
        sel = h["time_s"] > release + 1e-4
        t = h["time_s"][sel]
        rows = {}
        for dof, ref in FREQUENCY_REFERENCE.items():
            unit = "_mm" if dof[0] == "u" else "_rad"
            f = dominant_frequency(t, h[f"corner.{dof}{unit}"][sel])
            rows[dof] = {"measured_Hz": f, "reference_Hz": ref, "relative_error": (f - ref) / ref,
                         "pass_2pct": abs(f - ref) / ref <= 0.02}
        report["frequencies"] = rows
        w = h["external_work_Nmm"][sel]
        report["energy_drift_after_release"] = float(
            (np.max(h["internal_work_Nmm"][sel] + h["kinetic_energy_Nmm"][sel])
             - np.min(h["internal_work_Nmm"][sel] + h["kinetic_energy_Nmm"][sel])) / max(np.max(w), 1e-300))
        report["passed"] = all(r["pass_2pct"] for r in rows.values())
        _plot_free_vibration(h, outdir / "validation.png", rows)
    else:
        eps = -h["top.uz_mm"] / 200.0
        sig = -h["top.Fz_N"] / (np.pi * 50.0**2)
        rows = []
        for e_ref, s_ref in STRESS_REFERENCE:
            s = float(np.interp(e_ref, eps, sig))
            rows.append({"strain": e_ref, "measured_MPa": s, "reference_MPa": s_ref,
                         "relative_error": (s - s_ref) / s_ref, "pass_3pct": abs(s - s_ref) / s_ref <= 0.03})
        report["stresses"] = rows
        early = (eps > 2e-4) & (eps < 1e-3)
        report["initial_slope_MPa"] = float(np.polyfit(eps[early], sig[early], 1)[0]) if early.sum() > 2 else None
        report["initial_slope_reference_MPa"] = 40200.0
        loaded = h["internal_work_Nmm"] > 0
        report["max_kinetic_to_internal_ratio_after_ramp"] = float(np.max(
            (h["kinetic_energy_Nmm"] / np.maximum(h["internal_work_Nmm"], 1e-300))[loaded & (h["time_s"] > 0.004)]))
        report["passed"] = all(r["pass_3pct"] for r in rows)
        _plot_uniaxial(eps, sig, outdir / "validation.png")
    (outdir / "report.json").write_text(json.dumps(report, indent=2, default=float))
    (outdir / "report.md").write_text(_markdown(report))
    return report


def _markdown(r: dict) -> str:
    lines = [f"# Validation: {r['case']}", "",
             f"config `{r['config']}` {' '.join(r['overrides'])}; {r['ranks']} rank(s), {r['steps']} steps of "
             f"{r['time_step_s']:.3e} s, wall time {r['wall_time_s']:.0f} s, final energy error "
             f"{r['final_energy_error']:.2e}", ""]
    if "frequencies" in r:
        lines += ["| response | measured [Hz] | reference [Hz] | error | within 2 % |", "|---|---|---|---|---|"]
        for dof, x in r["frequencies"].items():
            lines.append(f"| {dof} | {x['measured_Hz']:.1f} | {x['reference_Hz']:.0f} | "
                         f"{100 * x['relative_error']:+.2f} % | {'yes' if x['pass_2pct'] else 'NO'} |")
        lines += ["", f"energy drift after release (relative to W_ext): {r['energy_drift_after_release']:.2e}"]
    else:
        lines += ["| strain | measured [MPa] | reference [MPa] | error | within 3 % |", "|---|---|---|---|---|"]
        for x in r["stresses"]:
            lines.append(f"| {x['strain']} | {x['measured_MPa']:.1f} | {x['reference_MPa']:.0f} | "
                         f"{100 * x['relative_error']:+.2f} % | {'yes' if x['pass_3pct'] else 'NO'} |")
        lines += ["", f"initial slope {r['initial_slope_MPa']:.0f} MPa (reference ≈ 40 200 MPa); largest kinetic / "
                  f"internal energy after the ramp: {r['max_kinetic_to_internal_ratio_after_ramp']:.2e}"]
    lines += ["", f"**{'PASSED' if r['passed'] else 'FAILED'}**", ""]
    return "\n".join(lines)


def _plot_free_vibration(h, path, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    axes[0].plot(h["time_s"] * 1e3, h["corner.ux_mm"] * 1e3)
    axes[0].set_ylabel("corner u_x [µm]")
    axes[0].set_title(f"free vibration: u_x {rows['ux']['measured_Hz']:.0f} Hz (ref. 1409), "
                      f"θ_z {rows['rz']['measured_Hz']:.0f} Hz (ref. 3011)", fontsize=9)
    axes[1].plot(h["time_s"] * 1e3, h["corner.rz_rad"] * 1e6)
    axes[1].set_ylabel("corner θ_z [µrad]")
    axes[1].set_xlabel("time [ms]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_uniaxial(eps, sig, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(eps, sig, label="hcg_fe2")
    e, s = zip(*STRESS_REFERENCE)
    ax.plot(e, s, "o", label="cross-code reference")
    ax.set_xlabel("strain ε = −u/200")
    ax.set_ylabel("stress σ = −F/(π·50²) [MPa]")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    from hcg_fe2.log import setup_logging

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", choices=["free_vibration", "uniaxial_strain", "all"], default="all")
    p.add_argument("--outdir", default="results/validation")
    p.add_argument("--mass-scaling", type=float, default=100.0, help="uniaxial strain only (>= 1)")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    setup_logging("INFO", comm)
    cases = ["free_vibration", "uniaxial_strain"] if args.case == "all" else [args.case]
    for case in cases:
        overrides = [f"solver.mass_scaling={args.mass_scaling}"] if case == "uniaxial_strain" else []
        r = run_case(case, Path(args.outdir) / case, overrides, comm)
        if comm.rank == 0:
            print(_markdown(r))


if __name__ == "__main__":
    main()
