# SPDX-License-Identifier: MIT
"""1 → 2 rank scaling of the FE² structural demo (deep beam B10, CG RVEs).

``.venv/bin/python benchmarks/bench_fe2_beam_scaling.py [--outdir DIR] [--ranks 1 2] [--set K=V ...]``

runs ``demos/demo_fe2_beam.py`` (no elastic reference run) under ``mpirun -n R`` for each R, one
after the other, with the same configuration (default: h = 95 mm, two increments of 0.1 mm of
plate displacement, the range where 9 % and then 36 % of the RVEs are active), and prints from
the runs' ``history.csv`` and ``run.json``:

* per increment: active fraction, wall time per rank count, speed-up ``T1/TR`` and efficiency
  ``T1/(R·TR)``, and the load balance of the RVE part (fastest / slowest rank);
* for the whole run: wall time, RVE equilibrium solves per second per core (inside the RVE
  solver and overall), and the largest difference of the reactions and displacements between
  the rank counts, relative to the largest one (round-off: the Gauss-point results do not
  depend on the partition, only the order of the sums over the ranks does).

Run it on an otherwise idle machine: the figures are wall times.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SET = ["mesh.element_size=95", "load.path=[0.2]", "load.steps=2", "output.checkpoint_every=0"]


def history(run: Path) -> list[dict]:
    with open(run / "history.csv") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def run_demo(ranks: int, outdir: Path, model: str, overrides: list[str]) -> tuple[list[dict], dict]:
    cmd = ["mpirun", "--allow-run-as-root", "-n", str(ranks), sys.executable, "-m", "mpi4py",
           str(ROOT / "demos" / "demo_fe2_beam.py"), "--model", model, "--outdir", str(outdir), "--skip-elastic"]
    for s in overrides:
        cmd += ["--set", s]
    print(f"[bench] {ranks} rank(s): {' '.join(cmd)}", flush=True)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    subprocess.run(cmd, check=True, env=env, cwd=ROOT)
    run = outdir / f"fe2_{model}"
    return history(run), json.loads((run / "run.json").read_text())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--outdir", default="results/bench_fe2_beam_scaling")
    ap.add_argument("--model", default="cg", help="cg or fs (demos/configs/fe2_beam_<model>.toml)")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                    help=f"config override (default: {' '.join(DEFAULT_SET)})")
    args = ap.parse_args(argv)
    if any(r < 1 for r in args.ranks):
        ap.error(f"--ranks must be >= 1, got {args.ranks}")
    overrides = DEFAULT_SET if args.set is None else args.set
    out = Path(args.outdir)
    runs = {r: run_demo(r, out / f"np{r}", args.model, overrides) for r in args.ranks}
    base = args.ranks[0]
    h0 = runs[base][0]
    print(f"\nFE² deep beam B10 ({args.model} RVEs), overrides: {' '.join(overrides)}")
    print("step  active   " + "  ".join(f"T{r} (s)" for r in args.ranks) + "   "
          + "  ".join(f"T{base}/T{r}  eff{r}  RVE balance{r}" for r in args.ranks if r != base))
    for i, row in enumerate(h0):
        cols = [f"{row['step']:>4}  {100 * float(row['active_fraction']):5.1f} %"]
        cols += [f"{float(runs[r][0][i]['step_wall_s']):8.2f}" for r in args.ranks]
        t_base = float(row["step_wall_s"])
        for r in args.ranks:
            if r == base:
                continue
            hr = runs[r][0][i]
            t = float(hr["step_wall_s"])
            bal = float(hr["step_material_min_s"]) / float(hr["step_material_max_s"])
            cols.append(f"{t_base / t:7.2f}  {base * t_base / (r * t):5.2f}  {bal:11.2f}")
        print("  ".join(cols))
    for r in args.ranks:
        info = runs[r][1]
        st = info["statistics"]["material"]
        wall = float(info["wall_time_s"])
        print(f"{r} rank(s): wall {wall:.1f} s (set-up {float(info['setup_time_s']):.1f} s), "
              f"{st['rve_solves']} RVE solves, {st['rve_iterations']} RVE corrections; RVE solves per second per core: "
              f"{st['rve_solves'] / st['rve_time_s']:.1f} inside the RVE solver, {st['rve_solves'] / (wall * r):.1f} overall")
    for r in args.ranks[1:]:
        wall_b, wall_r = float(runs[base][1]["wall_time_s"]), float(runs[r][1]["wall_time_s"])
        print(f"whole run {base} → {r} ranks: speed-up {wall_b / wall_r:.2f}, efficiency "
              f"{base * wall_b / (r * wall_r):.2f}; reactions and displacements differ by at most "
              f"{partition_difference(h0, runs[r][0]):.1e} of the largest one")


def partition_difference(a: list[dict], b: list[dict]) -> float:
    """Largest difference of the surface reactions (``*_N``) and displacements (``*_mm``) of two
    histories, relative to the largest reaction and displacement of the run (the near-zero
    components differ by round-off: the sums over the ranks are taken in another order)."""
    worst = 0.0
    for unit in ("_N", "_mm"):
        keys = [k for k in a[0] if "." in k and k.endswith(unit)]
        scale = max(abs(float(row[k])) for row in a + b for k in keys)
        diff = max(abs(float(x[k]) - float(y[k])) for x, y in zip(a, b) for k in keys)
        worst = max(worst, diff / scale if scale > 0 else diff)
    return worst


if __name__ == "__main__":
    main()
