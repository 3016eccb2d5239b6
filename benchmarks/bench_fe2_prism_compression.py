# SPDX-License-Identifier: MIT
"""Study: why FE² and discrete LDPM differ on the compressed 50 × 50 × 100 mm prism.

The prism demo (``demos/demo_fe2_prism.py``) compares, in unconfined compression with fixed
ends, an FE² model (one periodic RVE of L = 50 mm per Gauss point) with a discrete LDPM prism
loaded by a velocity ramp. This script measures the candidate causes of their difference, one
at a time, from one run:

1. **the RVE alone**: the periodic RVE of the FE² run (L = 50 mm) and a larger one
   (``--rve-box``) in unconfined compression (lateral stresses zero) and in compression with
   the lateral strains held at zero, the two limits of the end restraint, along ``--rve-axis``
   (x by default; the prism is loaded along z);
2. **loading rate** of the discrete prism: the demo's ramp (0.3 mm in 0.02 s, 15 mm/s) and
   slower ones (``--rate-factors``: the duration multiplied by each factor);
3. **specimen size / surface layer**: a discrete prism scaled by ``--scale`` (same mix, same
   strain rate), whose cut surface holds a smaller share of the particles;
4. **end restraint**: ``--ends frictionless`` runs the discrete prisms with frictionless ends
   (the demo's case ``compression_frictionless``: end nodes free to slide in x and y and to
   rotate), the loading under which the macro state is uniform and FE² reduces to the
   laterally free RVE of item 1; ``--ends frictionless_flat`` also holds the end nodes'
   rotations θ_x, θ_y (the flat platens of the LDPM benchmark's frictionless test);
   ``--ends fixed_translations`` holds the end nodes' translations and leaves their rotations
   free (fixed ends without the glued cells' rotational restraint).

5. **where the discrete prism dissipates** (``--facet-profile STEPS``): facet frames every STEPS
   steps and the facets' dissipated energy per volume by distance from the lateral surface and
   from the end faces (``--reprofile DIR ...`` recomputes it from stored runs and averages
   the runs of each prism size); ``--height-factor H`` makes the prisms H times taller at the
   same section, to tell the end zones from the section.

A further candidate, the FE² macro mesh, is measured with ``hcg-fe2 fe2`` runs of the demo's configs
at several ``mesh.element_size`` (docs/fe2.md, "The prism in compression").

Printed: the nominal stress at ε = 3e-3 (the demo's comparison point), the peak and its strain, the wall time
and, for the discrete runs, the largest kinetic / external work ratio (over the run, and beyond
ε = 1e-4 where the start of the velocity ramp is excluded).

Usage (one rank: the runs are small; the discrete prisms also run under
``mpirun -n 2 … -m mpi4py``, rank 0 printing and writing the summary)::

    .venv/bin/python benchmarks/bench_fe2_prism_compression.py [--rate-factors 1 2 4]
        [--scale 2] [--rve-box 100] [--rve-axis x] [--ends fixed] [--seed 0] [--set KEY=VALUE]
        [--facet-profile 2000] [--height-factor 2] [--outdir results/prism_compression_study]
    .venv/bin/python benchmarks/bench_fe2_prism_compression.py --reprofile DIR [DIR ...]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "demos"))

#: Strain at which the demo compares the two models.
EPS_COMPARE = 3e-3


def at_strain(eps, sig, target=EPS_COMPARE) -> float:
    """Stress at ``target`` on a curve (linear interpolation; the last value if the curve ends
    within 2 % short of it, as the discrete history does at its last output; NaN if earlier)."""
    eps, sig = np.asarray(eps), np.asarray(sig)
    if eps.size == 0 or eps.max() < 0.98 * target:
        return float("nan")
    if eps.max() < target:
        return float(sig[np.argmax(eps)])
    return float(np.interp(target, eps, sig))


#: End conditions of the discrete prisms (``--ends``, keys of the demo's ``END_DOFS``) and the
#: demo's load case of each.
ENDS = {"fixed": "compression", "fixed_translations": "compression", "frictionless": "compression_frictionless",
        "frictionless_flat": "compression_frictionless"}


def discrete(case_dir: Path, seed: int, factor: float, scale: float, ends: str = "fixed", overrides=(),
             profile_every: int = 0, height_factor: float = 1.0) -> dict:
    """Discrete compression prism of the demo, duration × ``factor``, size × ``scale``, with
    ``ends`` (a key of :data:`ENDS`) and ``overrides`` (``key=value`` of the discrete run
    configuration, e.g. ``material.tensile_characteristic_length=2000``); with
    ``profile_every`` > 0 facet frames every that many steps and :func:`facet_profile`;
    ``height_factor`` multiplies the height alone (same section, same strain rate)."""
    import demo_fe2_prism as demo
    from hcg_fe2.discrete.run import read_history, resolve_config, run

    cfg = demo.discrete_config(ENDS[ends], seed, scale=scale, ends=ends)
    size = cfg["specimen"]["generate"]["size"]
    top = next(b for b in cfg["bc"] if b["set"] == "top")
    if height_factor != 1.0:        # a taller or squatter prism: top plane, centre node and velocity follow
        size[2] *= height_factor
        cfg["sets"]["top"]["value"] = size[2]
        if "top_centre" in cfg["sets"]:
            cfg["sets"]["top_centre"]["nearest"][2] = size[2]
        top["uz"]["velocity"] *= height_factor
        cfg["title"] = f"discrete LDPM prism {'x'.join(f'{d:g}' for d in size)}, {ENDS[ends]}"
    top["uz"]["velocity"] /= factor               # same strain, duration × factor
    top["uz"]["ramp_time"] *= factor
    cfg["solver"]["duration"] *= factor
    cfg["output"]["every"] = int(100 * factor * scale)
    if profile_every:
        cfg["output"].update(fields_every=int(profile_every), xdmf=False)
    from mpi4py import MPI

    t0 = time.perf_counter()
    s = run(resolve_config(config=cfg, overrides=list(overrides)), case_dir)
    MPI.COMM_WORLD.barrier()        # under mpirun rank 0 writes history.csv; the others wait for it
    wall = time.perf_counter() - t0
    h = read_history(case_dir / "history.csv")
    eps = -h["top.uz_mm"] / size[2]
    sig = -h["top.Fz_N"] / (size[0] * size[1])
    return {"rate_mm_per_s": abs(top["uz"]["velocity"]), "strain_rate_per_s": abs(top["uz"]["velocity"]) / size[2],
            "size_mm": size, "ends": ends, "overrides": list(overrides), "sigma_at_3e-3_MPa": at_strain(eps, sig), "peak_MPa": float(np.max(sig)),
            "strain_at_peak": float(eps[np.argmax(sig)]),
            "steps": s.steps, "wall_s": wall, **quasi_static(h, size),
            "case_dir": case_dir.name,
            "facet_profile": facet_profile(case_dir, size) if profile_every and MPI.COMM_WORLD.rank == 0 else None}


def quasi_static(h: dict, size) -> dict:
    """How static a discrete run was, from its history ``h``: the largest kinetic / external work
    ratio over the run (its first row excluded) and beyond ε = 1e-4 (the start of the velocity
    ramp excluded), and the relative difference of the bottom and top reactions at the peak stress."""
    eps = -h["top.uz_mm"] / size[2]
    ke, work = h.get("kinetic_energy_Nmm"), h.get("external_work_Nmm")

    def largest_ratio(rows) -> float:
        if ke is None or work is None or not rows.any():
            return float("nan")
        return float(np.max(ke[rows] / np.maximum(np.abs(work[rows]), 1e-30)))

    k = int(np.argmax(-h["top.Fz_N"]))
    return {"max_kinetic_over_work": largest_ratio(np.arange(eps.size) > 0),
            "max_kinetic_over_work_beyond_1e-4": largest_ratio(eps > 1e-4),
            "reaction_mismatch_at_peak": float(abs(h["top.Fz_N"][k] + h["bottom.Fz_N"][k]) / abs(h["top.Fz_N"][k]))}


#: Allowed ``--height-factor`` range (a squat prism below 0.5: about one aggregate layer per end zone).
HEIGHT_FACTORS = (0.5, 4.0)

#: Edges (mm) of the layers by distance from the prism's lateral surface in ``--facet-profile``.
LAYER_EDGES = (0.0, 10.0, 25.0, 50.0, 75.0)
#: Edges (mm) of the zones by distance from the nearer end face in ``--facet-profile``.
END_EDGES = (0.0, 10.0, 20.0)


def _edges(base, half) -> np.ndarray:
    return np.array([e for e in base if e < half] + [half])


def facet_profile(case_dir: Path, size, strains=(3.75e-4, 7.5e-4, 1.125e-3, 1.5e-3)) -> list:
    """Where the discrete prism dissipates: the facets' dissipated energy per unit volume in
    layers by the distance d = min(x, a − x, y, b − y) of the facet centroid from the lateral
    surface (edges :data:`LAYER_EDGES`, cut at the prism's half width) and zones by its distance
    from the nearer end face (edges :data:`END_EDGES`, cut at half the height), at each of
    ``strains`` and at the peak stress, interpolated linearly in the strain between the two facet
    frames around it (the run's ``facets.pvd``; frames every ``output.fields_every`` steps).

    Each entry holds the energies of the (layer, zone) bins (``dissipated_Nmm``) and three
    per-volume profiles (mJ/cm³): ``lateral`` (all heights), ``lateral_mid`` (only the zones
    beyond the first 20 mm from the ends, free of their effect) and ``ends`` (all layers). A cut
    surface that cracks first dissipates more per volume in its outer layers."""
    from hcg_fe2.discrete.run import read_history
    from hcg_fe2.io.vtk import read_pvd, read_vtu

    h = read_history(case_dir / "history.csv")
    eps_h = -h["top.uz_mm"] / size[2]
    sig_h = -h["top.Fz_N"] / (size[0] * size[1])
    frames = read_pvd(case_dir / "facets.pvd")
    eps_f = np.interp([t for t, _ in frames], h["time_s"], eps_h)
    lat = _edges(LAYER_EDGES, 0.5 * min(size[0], size[1]))
    end = _edges(END_EDGES, 0.5 * size[2])
    ring = (size[0] - 2 * lat[:-1]) * (size[1] - 2 * lat[:-1]) - (size[0] - 2 * lat[1:]) * (size[1] - 2 * lat[1:])
    vol = ring[:, None] * (2 * np.diff(end))[None, :]          # (layer, zone) bin volumes, mm³
    nl, nz = vol.shape
    cache = {}

    def bins(k):          # dissipated energy per (layer, zone) bin in frame k, N·mm
        if k not in cache:
            v = read_vtu(case_dir / frames[k][1])
            c = v["points"].reshape(-1, 3, 3).mean(axis=1)
            d = np.minimum.reduce([c[:, 0], size[0] - c[:, 0], c[:, 1], size[1] - c[:, 1]])
            dz = np.minimum(c[:, 2], size[2] - c[:, 2])
            il = np.clip(np.searchsorted(lat, d, side="right") - 1, 0, nl - 1)
            iz = np.clip(np.searchsorted(end, dz, side="right") - 1, 0, nz - 1)
            cache[k] = np.bincount(il * nz + iz, weights=v["cell_data"]["dissipated_energy_Nmm"],
                                   minlength=nl * nz).reshape(nl, nz)
        return cache[k]

    peak = int(np.argmax(sig_h))
    mid = end[:-1] >= END_EDGES[-1]
    out = []
    for label, target in [(f"{e:g}", e) for e in strains] + [("peak", float(eps_h[peak]))]:
        k = int(np.clip(np.searchsorted(eps_f, target) - 1, 0, len(frames) - 2))
        w = float(np.clip((target - eps_f[k]) / (eps_f[k + 1] - eps_f[k]), 0.0, 1.0))
        e = (1 - w) * bins(k) + w * bins(k + 1)
        out.append({"at": label, "strain": float((1 - w) * eps_f[k] + w * eps_f[k + 1]),
                    "stress_MPa": float(np.interp(target, eps_h, sig_h)) if label != "peak" else float(sig_h[peak]),
                    "layer_edges_mm": lat.tolist(), "end_edges_mm": end.tolist(), "dissipated_Nmm": e.tolist(),
                    "lateral": (e.sum(1) / vol.sum(1) * 1e3).tolist(),
                    "lateral_mid": (e[:, mid].sum(1) / vol[:, mid].sum(1) * 1e3).tolist(),
                    "ends": (e.sum(0) / vol.sum(0) * 1e3).tolist(),
                    "total": float(e.sum() / vol.sum() * 1e3)})
    return out


def reprofile(dirs) -> int:
    """``--reprofile``: :func:`facet_profile` of the discrete runs stored under each of ``dirs``
    (their ``summary.json`` updated), without running anything."""
    from hcg_fe2.io.atomic import atomic_write_text

    from hcg_fe2.discrete.run import read_history

    runs = {}
    for top in map(Path, dirs):
        summary = json.loads((top / "summary.json").read_text())
        for r in summary["discrete"]:
            case = top / r["case_dir"] if "case_dir" in r else next(
                c for c in sorted(top.glob("discrete_*")) if json.loads((c / "run.json").read_text())
                ["config"]["specimen"]["generate"]["size"] == r["size_mm"])
            r["case_dir"] = case.name
            r.update(quasi_static(read_history(case / "history.csv"), r["size_mm"]))
            r["facet_profile"] = facet_profile(case, r["size_mm"])
            print(f"{case}: peak {r['peak_MPa']:.2f} MPa, max KE/W beyond ε = 1e-4 "
                  f"{r['max_kinetic_over_work_beyond_1e-4']:.2g}, |bottom + top reaction| / top at the peak "
                  f"{r['reaction_mismatch_at_peak']:.2g}")
            print_profile(print, r)
            runs.setdefault(tuple(r["size_mm"]), []).append(r)
        atomic_write_text(top / "summary.json", json.dumps(summary, indent=2))
    for size, rs in runs.items():       # the mean over the runs of each prism size (e.g. the seeds)
        if len(rs) > 1:
            mean = [{**row, **{key: np.mean([q["facet_profile"][i][key] for q in rs], axis=0).tolist()
                               for key in ("strain", "stress_MPa", "lateral", "lateral_mid", "ends", "total")}}
                    for i, row in enumerate(rs[0]["facet_profile"])]
            print(f"mean of {len(rs)} runs, prism {' x '.join(f'{v:g}' for v in size)} mm: peak "
                  f"{np.mean([q['peak_MPa'] for q in rs]):.2f} MPa")
            print_profile(print, {"facet_profile": mean})
            sd = [{**row, **{key: np.std([q["facet_profile"][i][key] for q in rs], axis=0, ddof=1).tolist()
                             for key in ("stress_MPa", "lateral", "lateral_mid", "ends", "total")}}
                  for i, row in enumerate(mean)]
            print("  their standard deviations:")
            print_profile(print, {"facet_profile": sd}, sd=True)
    return 0


#: Axes of the RVE compression (``--rve-axis``); the prism is loaded along z.
AXES = {"x": 0, "y": 1, "z": 2}


def rve(box: float, seed: int, confined: bool, increments: int, axis: str = "x") -> dict:
    """The periodic RVE of the FE² run in compression along ``axis`` (implicit solver, as in
    FE²). One realization is not isotropic: its response depends on the axis by a few per cent."""
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.periodic import generate_periodic_rve
    from hcg_fe2.ldpm.material import get_material
    from hcg_fe2.rve import mixed
    from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions

    r = generate_periodic_rve(get_mix("benchmark"), box, seed)
    solver = PeriodicRVESolver(r, get_material("A"), SolverOptions(compute_tangent=False))
    strain = 1.2 * EPS_COMPARE
    k = AXES[axis]
    if confined:   # all strains prescribed: E_kk = −λ ε, the others 0
        d = np.zeros(6)
        d[k] = -strain
        path = mixed.LoadPath("confined", [mixed.LoadPhase("c", increments, np.ones(6, bool), d, np.zeros(6))], k)
    else:
        path = mixed.unconfined_compression(strain, increments, axis=k)
    t0 = time.perf_counter()
    res = mixed.run_path(solver, path)
    wall = time.perf_counter() - t0
    eps = np.r_[0.0, -res.column("strain", k)]
    sig = np.r_[0.0, -res.column("stress", k)]
    return {"box_mm": box, "particles": int(r.n_particles), "axis": axis,
            "lateral": "strain 0" if confined else "stress 0",
            "sigma_at_3e-3_MPa": at_strain(eps, sig), "peak_MPa": float(np.max(sig)),
            "strain_at_peak": float(eps[np.argmax(sig)]), "increments": len(res.records), "completed": res.completed, "wall_s": wall}


def print_profile(say, r: dict, sd: bool = False) -> None:
    """The rows of :func:`facet_profile` of one discrete run (``sd``: rows of standard deviations)."""
    if not r.get("facet_profile"):
        return
    first = r["facet_profile"][0]
    lat, end = first["layer_edges_mm"], first["end_edges_mm"]
    if not sd:
        say("  dissipated energy per volume (mJ/cm³) by distance from the lateral surface (layers "
            + " ".join(f"{a:g}–{b:g}" for a, b in zip(lat[:-1], lat[1:])) + " mm; all heights, then beyond "
            f"{END_EDGES[-1]:g} mm from the ends), by distance from the ends ("
            + " ".join(f"{a:g}–{b:g}" for a, b in zip(end[:-1], end[1:])) + " mm), and over the prism:")
    for row in r["facet_profile"]:
        say(f"  ε {row['strain']:.3e}, σ {'±' if sd else ''}{row['stress_MPa']:.2f} MPa: "
            + " ".join(f"{v:.4g}" for v in row["lateral"]) + " | "
            + " ".join(f"{v:.4g}" for v in row["lateral_mid"]) + " | "
            + " ".join(f"{v:.4g}" for v in row["ends"]) + f" | {row['total']:.4g}", flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rate-factors", type=float, nargs="*", default=[1.0, 2.0, 4.0])
    p.add_argument("--scale", type=float, nargs="*", default=[2.0], help="larger discrete prisms (size factors)")
    p.add_argument("--rve-box", type=float, nargs="*", default=[50.0, 100.0])
    p.add_argument("--rve-increments", type=int, default=36)
    p.add_argument("--rve-axis", choices=list(AXES), default="x", help="axis of the RVE compression")
    p.add_argument("--ends", choices=list(ENDS), default="fixed", help="end conditions of the discrete prisms")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override of the discrete prisms' run configuration (repeatable), "
                        "e.g. material.tensile_characteristic_length=2000; not applied to the RVEs")
    p.add_argument("--facet-profile", type=int, default=0, metavar="STEPS",
                   help="discrete prisms: facet frames every STEPS steps and the dissipation per volume by distance "
                        "from the lateral surface at ε = 3.75e-4 … 1.5e-3 and at the peak (printed, in summary.json)")
    p.add_argument("--height-factor", type=float, default=1.0, metavar="H",
                   help=f"discrete prisms H times taller (or squatter), same section and strain rate "
                        f"({HEIGHT_FACTORS[0]:g} ≤ H ≤ {HEIGHT_FACTORS[1]:g}): the ends' share of the height / H")
    p.add_argument("--reprofile", nargs="+", default=None, metavar="DIR",
                   help="no runs: the facet profile of the discrete runs stored under these --outdir folders "
                        "(run with --facet-profile), their summary.json updated")
    p.add_argument("--outdir", default="results/prism_compression_study")
    a = p.parse_args(argv)
    if a.reprofile:
        for d in map(Path, a.reprofile):      # refused before any work: a folder without a profiled run
            if not (d / "summary.json").is_file() or not any(d.glob("discrete_*/facets.pvd")):
                p.error(f"--reprofile {d}: no summary.json with a discrete run written with --facet-profile there")
        return reprofile(a.reprofile)
    import demo_fe2_prism as demo
    from mpi4py import MPI

    from hcg_fe2.discrete.run import resolve_config
    from hcg_fe2.errors import InputError
    from hcg_fe2.log import setup_logging

    if not HEIGHT_FACTORS[0] <= a.height_factor <= HEIGHT_FACTORS[1]:      # (also refuses NaN)
        p.error(f"--height-factor {a.height_factor:g}: allowed {HEIGHT_FACTORS[0]:g} ≤ H ≤ {HEIGHT_FACTORS[1]:g}")
    if a.facet_profile < 0:
        p.error(f"--facet-profile: {a.facet_profile} steps; allowed: 0 (off) or a positive number of steps")
    try:        # a bad --set is refused before any run
        resolve_config(config=demo.discrete_config(ENDS[a.ends], a.seed, ends=a.ends), overrides=a.set)
    except InputError as err:
        p.error(str(err))

    setup_logging("WARNING")
    root = MPI.COMM_WORLD.rank == 0
    say = print if root else (lambda *args, **kw: None)
    out = Path(a.outdir)
    rows = {"discrete": [], "rve": []}
    for box in a.rve_box:
        for confined in (False, True):
            r = rve(box, a.seed, confined, a.rve_increments, a.rve_axis)
            rows["rve"].append(r)
            say(f"RVE L = {box:g} mm ({r['particles']} particles), along {a.rve_axis}, lateral {r['lateral']}: σ(3e-3) "
                f"{r['sigma_at_3e-3_MPa']:.2f} MPa, peak {r['peak_MPa']:.2f} MPa at ε {r['strain_at_peak']:.3g}, {r['wall_s']:.0f} s", flush=True)
    runs = [(f"discrete_x{f:g}", f, 1.0, "") for f in a.rate_factors]
    runs += [(f"discrete_size{s:g}", 1.0, s, " (same strain rate)") for s in a.scale]
    for name, factor, scale, note in runs:
        r = discrete(out / name, a.seed, factor, scale, a.ends, a.set, a.facet_profile, a.height_factor)
        rows["discrete"].append(r)
        say(f"discrete {'x'.join(f'{d:g}' for d in r['size_mm'])}, {a.ends} ends, rate {r['rate_mm_per_s']:.3g} mm/s{note}: "
            f"σ(3e-3) {r['sigma_at_3e-3_MPa']:.2f} MPa, peak {r['peak_MPa']:.2f} MPa at ε {r['strain_at_peak']:.3g}, "
            f"max KE/W {r['max_kinetic_over_work']:.3g} ({r['max_kinetic_over_work_beyond_1e-4']:.2g} beyond ε = 1e-4), "
            f"{r['wall_s']:.0f} s", flush=True)
        print_profile(say, r)
    out.mkdir(parents=True, exist_ok=True)
    from hcg_fe2.io.atomic import atomic_write_text

    if root:
        atomic_write_text(out / "summary.json", json.dumps({**rows, "argv": sys.argv[1:]}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
