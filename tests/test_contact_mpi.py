# SPDX-License-Identifier: MIT
"""Plate contact on a distributed block: 1 vs 2 ranks give the same plate history; the
attachment checkpoint is partition independent and restores exactly.

Runs serially (pytest) and under ``mpirun -n 2 ... -m pytest -m mpi``: the COMM_WORLD run is
compared with a COMM_SELF run of the same problem on rank 0.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.discrete.boundary import VelocityRamp
from hcg_fe2.discrete.contact import RigidPlate
from hcg_fe2.discrete.partition import distribute_specimen
from tests.contact_setup import SIZE, Delayed, Knots, block_solver, make_block, run

pytestmark = pytest.mark.mpi

N_STEPS = 300


def _plate():
    motion = {2: Knots((0.0, 5.0e-5), (0.0, -2.0e-3)), 0: Delayed(VelocityRamp(100.0, 2.0e-5), 5.0e-5)}
    return RigidPlate("load", centre=(SIZE / 2, SIZE / 2, SIZE), normal=(0.0, 0.0, -1.0), half_size=(30.0, 30.0),
                      motion=motion, friction=0.5)


@pytest.fixture(scope="module")
def runs():
    comm = MPI.COMM_WORLD
    spec = make_block() if comm.rank == 0 else None
    part = distribute_specimen(spec, comm)
    solver, plate = block_solver(part, plate=_plate())
    h = run(solver, plate, N_STEPS)
    saved = plate.checkpoint()
    serial = None
    if comm.rank == 0:
        s1, p1 = block_solver(distribute_specimen(spec, MPI.COMM_SELF), plate=_plate(), time_step=solver.dt)
        serial = (run(s1, p1, N_STEPS), p1.checkpoint())
    return part, solver, plate, h, saved, serial


#: Relative agreement of 1- and 2-rank runs. The partitions sum facet forces in different orders;
#: the stiff penalty springs and the stick/slip switches amplify that round-off over the 300 steps
#: to ~4e-11 of the force scale (measured; DOLFINx partitions differ between calls), hence 1e-9.
ROUND_OFF = 1e-9


def _close(a, b, key, bitwise=False, scale=None) -> list:
    """[] if a and b agree (to ROUND_OFF of the scale — default b's — or bitwise), else [a message]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return [f"{key}: shapes {a.shape} != {b.shape}"]
    diff = float(np.abs(a - b).max()) if a.size else 0.0
    if scale is None:
        scale = float(np.abs(b).max()) if b.size else 0.0
    tol = 0.0 if bitwise else ROUND_OFF * max(scale, 1e-300)
    return [] if diff <= tol else [f"{key}: max difference {diff:.3e} > {tol:.3e}"]


def test_one_and_two_ranks_give_the_same_plate_history(runs):
    part, solver, plate, h, saved, serial = runs
    problems = []
    if part.comm.rank == 0:
        h1, _ = serial
        if not (np.abs(h1["load.Fz_N"]).max() > 1000.0 and np.abs(h1["load.Fx_N"]).max() > 100.0):
            problems.append("the plate must press and drag the block")
        force_scale = max(np.abs(h1[f"load.F{c}_N"]).max() for c in "xyz")
        for key in ("load.Fx_N", "load.Fy_N", "load.Fz_N"):
            problems += _close(h[key], h1[key], key, scale=force_scale)
        for key in ("load.uz_mm", "load.max_penetration_mm", "friction_work", "W_ext", "W_int"):
            problems += _close(h[key], h1[key], key)
        problems += _close(h["load.contact_nodes"], h1["load.contact_nodes"], "contact_nodes", bitwise=True)
    problems = part.comm.bcast(problems, root=0)      # every rank fails together (no hang)
    assert not problems, problems


def test_checkpoint_is_partition_independent_and_restores_exactly(runs):
    part, solver, plate, h, saved, serial = runs
    comm = part.comm
    problems = []
    if comm.rank == 0:
        _, saved1 = serial
        if saved.keys() != saved1.keys():
            problems.append(f"keys {sorted(saved)} != {sorted(saved1)}")
        else:
            problems += _close(saved["node_id"], saved1["node_id"], "node_id", bitwise=True)
            for key in saved:
                problems += _close(saved[key], saved1[key], key)
    problems = comm.bcast(problems, root=0)
    assert not problems, problems
    # the serial checkpoint restored on this partition is written back unchanged
    arrays = comm.bcast(serial[1] if comm.rank == 0 else None, root=0)
    plate.restore(arrays)
    again = plate.checkpoint()
    problems = [m for key in arrays for m in _close(again[key], arrays[key], key, bitwise=True)]
    assert not problems, problems
