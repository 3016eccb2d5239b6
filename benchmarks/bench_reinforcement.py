# SPDX-License-Identifier: MIT
"""Cost of steel bars and contact plates in the explicit solver, printed from one run.

On the CG deep beam B10 (``demos/configs/deep_beam_B10_cg.toml``, generated with its seed):

1. step time of the plain concrete beam (supports and loading points as prescribed node sets),
2. the same beam with its bars and stirrups embedded and the four rigid plates in contact,
   and the overhead ratio (2)/(1), each on 1 and on 2 ranks (1 → 2 rank efficiency t1 / (2 t2)),
3. the time-step ratio (bars + plates) / plain and the projected wall time of the full CG run
   (steps of the config's duration × measured step time) on 2 ranks.

Usage: ``.venv/bin/python benchmarks/bench_reinforcement.py [--steps 300] [--beam B10]``
(the script launches ``mpirun -n 1`` and ``-n 2`` itself).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hcg_fe2.parallel import install_abort_handler

ROOT = Path(__file__).resolve().parents[1]


def beam_config(beam: str, rc: bool, specimen_file: str | None) -> dict:
    from hcg_fe2.config import load_toml
    from hcg_fe2.discrete.run import resolve_config
    from hcg_fe2.geometry.reinforcement import deep_beam_layout

    cfg = load_toml(ROOT / "demos" / "configs" / f"deep_beam_{beam}_cg.toml")
    if specimen_file:
        cfg["specimen"] = {"file": specimen_file}
    if not rc:
        lay = deep_beam_layout(beam)
        del cfg["reinforcement"], cfg["plate"]
        sets, bcs = cfg["sets"], []
        for p in lay.plates:
            x, y, z = p.centre
            half = 0.5 * p.size[0]
            sets[p.name] = {"box": [[x - half, -1.0, z - 1.0], [x + half, lay.width + 1.0, z + 1.0]]}
            uz = {"type": "velocity_ramp", "velocity": -50.0, "ramp_time": 0.005} if p.loaded else 0.0
            bcs.append({"set": p.name, "uz": uz})
        cfg["bc"] = bcs
    return resolve_config(config=cfg)


def worker(beam: str, steps: int, rc: bool, specimen_file: str) -> None:
    from mpi4py import MPI

    from hcg_fe2.discrete.run import DiscreteRun

    comm = MPI.COMM_WORLD
    r = DiscreteRun(beam_config(beam, rc, specimen_file), comm, Path(tempfile.gettempdir()))
    s = r.solver
    for _ in range(20):
        s.step()
    comm.barrier()
    t0 = time.perf_counter()
    for _ in range(steps):
        s.step()
    comm.barrier()
    wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    facets = comm.allreduce(r.part.facets.n_facets)
    if comm.rank == 0:
        print(json.dumps({"ranks": comm.size, "steps": steps, "wall_s": wall, "dt": s.dt,
                          "n_steps_full": r.n_steps, "facets": facets}))


def launch(n: int, beam: str, steps: int, rc: bool, specimen_file: str) -> dict:
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", str(n), sys.executable, "-m", "mpi4py",
           __file__, "--worker", "--beam", beam, "--steps", str(steps), "--specimen", specimen_file]
    if rc:
        cmd.append("--rc")
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])


def main(argv=None):
    install_abort_handler()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--beam", default="B10")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--rc", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--specimen", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(args.beam, args.steps, args.rc, args.specimen)
        return
    from mpi4py import MPI

    from hcg_fe2.discrete.run import _load_specimen
    from hcg_fe2.io.hdf5 import save_specimen

    with tempfile.TemporaryDirectory() as tmp:
        spec_file = str(Path(tmp) / "beam.h5")
        t0 = time.perf_counter()
        save_specimen(_load_specimen(beam_config(args.beam, True, None), MPI.COMM_SELF), spec_file)
        print(f"CG {args.beam} specimen (with the bars kept clear of the aggregates) generated in "
              f"{time.perf_counter() - t0:.1f} s")
        res = {(n, rc): launch(n, args.beam, args.steps, rc, spec_file) for rc in (False, True) for n in (1, 2)}
    for rc in (False, True):
        one, two = res[(1, rc)], res[(2, rc)]
        label = "bars + plates" if rc else "plain concrete"
        print(f"{label:15s}: {one['facets']} facets, Δt = {one['dt']:.3e} s; 1 rank {one['wall_s'] / one['steps'] * 1e3:.1f} "
              f"ms/step, 2 ranks {two['wall_s'] / two['steps'] * 1e3:.1f} ms/step "
              f"({two['steps'] / two['wall_s']:.0f} steps/s); 1→2 efficiency {100 * one['wall_s'] / (2 * two['wall_s']):.0f} %")
    for n in (1, 2):
        ratio = res[(n, True)]["wall_s"] / res[(n, False)]["wall_s"]
        print(f"overhead of bars + plates per step on {n} rank(s): ×{ratio:.3f}")
    rc2, plain2 = res[(2, True)], res[(2, False)]
    print(f"time step with bars + plates / plain: {rc2['dt'] / plain2['dt']:.3f}")
    full = rc2["n_steps_full"] * rc2["wall_s"] / rc2["steps"]
    print(f"projected CG {args.beam} run of the shipped config ({rc2['n_steps_full']} steps) on 2 ranks: "
          f"{full / 60:.1f} min (target < 20 min)")


if __name__ == "__main__":
    main()
