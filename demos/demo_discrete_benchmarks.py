# SPDX-License-Identifier: MIT
# # Discrete LDPM against the cross-code benchmarks (run with mpirun -n 2)
#
# Two tests of the multi-code LDPM benchmark (Lale et al. 2026; meshes in
# tests/data/ldpm-benchmarks), run with the discrete solver on a DOLFINx-partitioned mesh:
#
# * free vibration of the 100 × 100 × 200 prism after a 50 N corner pulse: the dominant
#   frequencies of the corner response are compared with 1409 Hz (bending) and 3011 Hz (θ_z);
# * uniaxial strain of the Ø100 × 200 cylinder at 50 mm/s (mass scaling 100, kinetic energy
#   reported): σ(ε) compared with the reference stresses at ε = 0.005 … 0.0499.
#
# ``mpirun --allow-run-as-root -n 2 .venv/bin/python -m mpi4py demos/demo_discrete_benchmarks.py``
# writes results/demo_discrete/<case>/{history.csv, run.json, report.md, validation.png, ...}.
# ``--quick`` runs only the uniaxial-strain case, to ε ≈ 0.001 (initial slope vs ≈ 40.2 GPa; under a
# minute on one core; the free vibration needs its full 0.1 s to resolve the frequencies).
from __future__ import annotations

import argparse
from pathlib import Path

from mpi4py import MPI

from hcg_fe2.discrete.validation import markdown, run_case
from hcg_fe2.log import setup_logging
from hcg_fe2.parallel import install_abort_handler


def main(argv=None):
    p = argparse.ArgumentParser(description="discrete LDPM: free vibration and uniaxial strain vs references")
    p.add_argument("--outdir", default="results/demo_discrete")
    p.add_argument("--quick", action="store_true", help="uniaxial strain only, to ε ≈ 0.001")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    setup_logging("INFO", comm)
    cases = {"uniaxial_strain": ["solver.mass_scaling=100.0", "solver.duration=0.0065", "output.every=20"]} if args.quick \
        else {"free_vibration": [], "uniaxial_strain": ["solver.mass_scaling=100.0"]}
    for case, overrides in cases.items():
        report = run_case(case, Path(args.outdir) / case, overrides, comm)
        if comm.rank == 0:
            print(markdown(report))
    if comm.rank == 0:
        print("plots: " + ", ".join(f"{args.outdir}/{case}/validation.png" for case in cases))


if __name__ == "__main__":
    install_abort_handler()   # an error on one rank ends the whole mpirun job
    main()
