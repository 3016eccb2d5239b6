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
* ``dogbone_tension`` — ``demos/configs/dogbone_tension.toml`` (dog-bone, 1 mm/s); reports the
  peak force F and the nominal stress F/(60·50 mm²) of the neck (and F/(50·74 mm²), the area one
  reference implementation uses); no reference values are shipped, the case passes on the energy
  balance (< 1 %). ``--duration`` shortens it (config: 0.1 s).

Each case writes ``<outdir>/<case>/report.json`` and ``report.md`` (measured next to reference)
and ``validation.png``; the run outputs (history.csv, run.json, ...) are in the same folder.
Works under ``mpirun -n 2 python -m mpi4py benchmarks/validate_discrete.py``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from mpi4py import MPI

from hcg_fe2.discrete.validation import evaluate_case, markdown, run_case
from hcg_fe2.parallel import install_abort_handler


def main(argv=None):
    from hcg_fe2.log import setup_logging

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", choices=["free_vibration", "uniaxial_strain", "dogbone_tension", "all"], default="all")
    p.add_argument("--outdir", default="results/validation")
    p.add_argument("--mass-scaling", type=float, default=100.0, help="uniaxial strain only (>= 1)")
    p.add_argument("--duration", type=float, default=None,
                   help="free vibration (config: 0.1 = 0.01 s ramp + 0.09 s free) and dog-bone (config: 0.1 s): "
                        "run length in s")
    p.add_argument("--report-only", action="store_true", help="re-evaluate finished runs in --outdir")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    setup_logging("INFO", comm)
    cases = ["free_vibration", "uniaxial_strain"] if args.case == "all" else [args.case]
    for case in cases:
        overrides = [f"solver.mass_scaling={args.mass_scaling}"] if case == "uniaxial_strain" else []
        if case == "free_vibration" and args.duration is not None:
            if not args.duration > 0.0101:
                raise SystemExit(f"--duration = {args.duration} s must exceed the 0.01 s ramp + 4e-5 s release")
            overrides.append(f"solver.duration={args.duration}")
        if case == "dogbone_tension" and args.duration is not None:
            overrides.append(f"solver.duration={args.duration}")
        if args.report_only:
            r = evaluate_case(case, Path(args.outdir) / case) if comm.rank == 0 else None
        else:
            r = run_case(case, Path(args.outdir) / case, overrides, comm)
        if comm.rank == 0:
            print(markdown(r))


if __name__ == "__main__":
    install_abort_handler()   # an error on one rank ends the whole mpirun job
    main()
