# SPDX-License-Identifier: MIT
"""Cross-code validation of the discrete solver: free vibration, uniaxial strain, dog-bone tension.

Owns the reference values of the cross-code benchmark (Lale et al. 2026; docs/explicit_dynamics.md,
'Benchmarks'), the post-processing that turns a run history into the compared quantities
(dominant frequencies, stresses at given strains, the dog-bone's peak force and nominal stress),
the reports (``report.json``, ``report.md``) and the validation plots. Used by
``benchmarks/validate_discrete.py`` (full runs) and ``demos/demo_discrete_benchmarks.py``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from hcg_fe2.discrete.run import read_history, resolve_config, run

ROOT = Path(__file__).resolve().parents[2]
FREQUENCY_REFERENCE = {"ux": 1409.0, "uy": 1409.0, "uz": 1409.0, "rx": 1409.0, "ry": 1409.0, "rz": 3011.0}
STRESS_REFERENCE = [(0.005, 148.0), (0.01, 196.0), (0.02, 279.0), (0.03, 357.0), (0.04, 441.0), (0.0499, 540.0)]

#: Dog-bone neck cross-section, mm²: 60 mm wide × 50 mm thick; nominal stress = F / DOGBONE_AREA.
DOGBONE_AREA = 60.0 * 50.0
#: The area one reference implementation divides by (50 × 74 mm²); reported only for comparison.
DOGBONE_AREA_ALTERNATIVE = 50.0 * 74.0


#: Frequency band of the structural modes searched for the dominant peak, Hz. The rotations of
#: the tiny corner cell also carry local rotational modes near 34–35 kHz (far above the
#: structural modes of the prism), which are excluded.
STRUCTURAL_BAND = (200.0, 5000.0)


def spectrum(t: np.ndarray, y: np.ndarray):
    """Amplitude spectrum of ``y(t)``: Hann window, ×32 zero padding. Returns (freq Hz, amplitude)."""
    y = np.asarray(y, float) - np.mean(y)
    dt = float(np.mean(np.diff(t)))
    n = y.size
    nfft = 32 * int(2 ** np.ceil(np.log2(n)))
    return np.fft.rfftfreq(nfft, dt), np.abs(np.fft.rfft(y * np.hanning(n), nfft))


def dominant_frequency(t: np.ndarray, y: np.ndarray, band=STRUCTURAL_BAND) -> float:
    """Frequency (Hz) of the largest spectral peak of ``y(t)`` inside ``band``.

    Parabolic fit of the log-magnitude around the peak (accurate to a small fraction of the
    1/T bin for a dominant mode).
    """
    freq, spec = spectrum(t, y)
    spec = np.where((freq >= band[0]) & (freq <= band[1]), spec, 0.0)
    k = int(np.argmax(spec))
    if 0 < k < spec.size - 1:
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        shift = 0.5 * (a - c) / (a - 2 * b + c)
    else:
        shift = 0.0
    return float((k + shift) * (freq[1] - freq[0]))


def run_case(case: str, outdir: Path, overrides: list[str], comm) -> dict:
    """Run ``demos/configs/<case>.toml`` (with overrides) and compare with the references (rank 0)."""
    config = ROOT / "demos" / "configs" / f"{case}.toml"
    cfg = resolve_config(config, overrides)
    cfg["specimen"] = {k: (str(ROOT / v) if k == "workbench" else v) for k, v in cfg["specimen"].items()}
    summary = run(cfg, outdir, comm)
    report = {"case": case, "config": str(config.relative_to(ROOT)), "overrides": overrides,
              "ranks": comm.size, "steps": summary.steps, "time_step_s": summary.time_step,
              "wall_time_s": summary.wall_time, "final_energy_error": summary.energy_error}
    if comm.rank != 0:
        return report
    return evaluate_case(case, outdir, report)


def dogbone_response(h: dict) -> dict:
    """Peak of the dog-bone tension history ``h`` (columns of history.csv).

    F = ``top.Fz_N`` (reaction on the top nodes, N, positive in tension), u = ``top.uz_mm``.
    Returns the peak force, the top displacement at the peak and the peak nominal stress
    F/(60·50 mm²) (MPa); ``peak_stress_50x74_MPa`` = F/(50·74 mm²) only to compare with the
    reference implementation that uses that area.
    """
    force = np.asarray(h["top.Fz_N"], float)
    k = int(np.argmax(force))
    f_max = float(force[k])
    return {"peak_force_N": f_max, "displacement_at_peak_mm": float(h["top.uz_mm"][k]),
            "neck_area_mm2": DOGBONE_AREA, "peak_nominal_stress_MPa": f_max / DOGBONE_AREA,
            "peak_stress_50x74_MPa": f_max / DOGBONE_AREA_ALTERNATIVE}


def evaluate_case(case: str, outdir: Path, report: dict | None = None) -> dict:
    """Compare the history in ``outdir`` with the references; write report.json/.md and the PNG.

    Without ``report`` the run information is read back from ``outdir/report.json`` (to
    re-evaluate a finished run).
    """
    outdir = Path(outdir)
    if report is None:
        report = json.loads((outdir / "report.json").read_text())
    h = read_history(outdir / "history.csv")
    report["max_energy_error"] = float(np.max(h["energy_error"][len(h["energy_error"]) // 10:]))
    if case == "free_vibration":
        release = 0.01 + 4e-5
        sel = h["time_s"] > release + 1e-4
        t = h["time_s"][sel]
        rows = {}
        for dof, ref in FREQUENCY_REFERENCE.items():
            unit = "_mm" if dof[0] == "u" else "_rad"
            y = h[f"corner.{dof}{unit}"][sel]
            f = dominant_frequency(t, y)
            freq, amp = spectrum(t, y)
            band = (freq >= STRUCTURAL_BAND[0]) & (freq <= STRUCTURAL_BAND[1])
            near = band & (np.abs(freq - ref) <= 0.05 * ref)
            rows[dof] = {"measured_Hz": f, "reference_Hz": ref, "relative_error": (f - ref) / ref,
                         "pass_2pct": abs(f - ref) / ref <= 0.02,
                         "peak_near_reference_Hz": float(freq[near][np.argmax(amp[near])]),
                         "peak_near_reference_relative_amplitude": float(amp[near].max() / amp[band].max())}
        report["frequencies"] = rows
        w = h["external_work_Nmm"][sel]
        report["energy_drift_after_release"] = float(
            (np.max(h["internal_work_Nmm"][sel] + h["kinetic_energy_Nmm"][sel])
             - np.min(h["internal_work_Nmm"][sel] + h["kinetic_energy_Nmm"][sel])) / max(np.max(w), 1e-300))
        report["passed"] = all(r["pass_2pct"] for r in rows.values())
        _plot_free_vibration(h, outdir / "validation.png", rows)
    elif case == "dogbone_tension":
        # no reference values are shipped: report the measured peak (force and nominal stress)
        report["dogbone"] = dogbone_response(h)
        report["passed"] = bool(report["max_energy_error"] < 0.01)
        _plot_dogbone(h, outdir / "validation.png")
    else:
        eps = -h["top.uz_mm"] / 200.0
        sig = -h["top.Fz_N"] / (np.pi * 50.0**2)
        rows = []
        for e_ref, s_ref in STRESS_REFERENCE:
            if e_ref > eps.max():
                continue  # a shortened run did not reach this strain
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
    (outdir / "report.md").write_text(markdown(report))
    return report


def markdown(r: dict) -> str:
    lines = [f"# Validation: {r['case']}", "",
             f"config `{r['config']}` {' '.join(r['overrides'])}; {r['ranks']} rank(s), {r['steps']} steps of "
             f"{r['time_step_s']:.3e} s, wall time {r['wall_time_s']:.0f} s, final energy error "
             f"{r['final_energy_error']:.2e}", ""]
    if "frequencies" in r:
        lines += [f"dominant peak of the corner-node response in {STRUCTURAL_BAND[0]:.0f}–{STRUCTURAL_BAND[1]:.0f} Hz, "
                  "and the strongest peak within ±5 % of the reference (amplitude relative to the dominant one)", "",
                  "| response | dominant [Hz] | reference [Hz] | error | within 2 % | peak near reference |",
                  "|---|---|---|---|---|---|"]
        for dof, x in r["frequencies"].items():
            lines.append(f"| {dof} | {x['measured_Hz']:.1f} | {x['reference_Hz']:.0f} | "
                         f"{100 * x['relative_error']:+.2f} % | {'yes' if x['pass_2pct'] else 'NO'} | "
                         f"{x['peak_near_reference_Hz']:.0f} Hz ({x['peak_near_reference_relative_amplitude']:.2f}) |")
        lines += ["", f"energy drift after release (relative to W_ext): {r['energy_drift_after_release']:.2e}"]
    elif "dogbone" in r:
        d = r["dogbone"]
        lines += [f"peak force {d['peak_force_N']:.1f} N at top displacement {d['displacement_at_peak_mm']:.4f} mm; "
                  f"nominal stress F/(60·50 mm²) = {d['peak_nominal_stress_MPa']:.3f} MPa "
                  f"(F/(50·74 mm²) = {d['peak_stress_50x74_MPa']:.3f} MPa, for comparison with codes using that "
                  f"area); largest energy-balance error {r['max_energy_error']:.2e} (passes below 1 %)"]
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


def _plot_dogbone(h, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(h["top.uz_mm"], h["top.Fz_N"] * 1e-3)
    ax.set_xlabel("top displacement u [mm]")
    ax.set_ylabel("force F [kN]")
    right = ax.secondary_yaxis("right", functions=(lambda f: 1e3 * f / DOGBONE_AREA,
                                                   lambda s: 1e-3 * s * DOGBONE_AREA))
    right.set_ylabel("nominal stress F/(60·50) [MPa]")
    ax.grid(alpha=0.3)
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


