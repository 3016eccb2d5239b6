# SPDX-License-Identifier: MIT
"""Replay single FE² RVEs from a checkpoint: committed state → k × committed macro strain.

``.venv/bin/python benchmarks/bench_rve_from_checkpoint.py RUN_FOLDER CONFIG --cells 599 727 [--set K=V ...]
[--factors 1.25 1.5 1.75 2] [--max-cuts 6 10]``

``RUN_FOLDER`` is the ``fe2_<model>`` folder of an FE² run with a checkpoint, ``CONFIG`` (with the
``--set`` overrides) the configuration that made it (the mesh, RVE and crack-band factors must
match). For every cell, bisection limit and factor, the cell's RVE is set to its checkpointed
committed state and driven to ``factor × E_committed`` in one increment (a proportional stand-in
for the next macro strain, which the checkpoint does not hold), and the script prints whether it
converged, the halvings, sub-increments, corrections, factorizations and the time. One rank.

This is how the B10 step-3 failures were diagnosed (docs/results.md, "FE² structures"): the
failing RVEs converge once their sub-increments are small enough.
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.mesh import build_macro_mesh
from hcg_fe2.fe2.run import build_material_factory, resolve_config
from hcg_fe2.geometry.shapes import make_shape
from hcg_fe2.io.checkpoint import unpickled


def rve_material(material):
    """The RVEMaterial inside the wrappers (steel, adaptive activation) of a ``model = "rve"`` config."""
    m = material
    for name in ("concrete", "inner"):
        m = getattr(m, name, m)
    return m


def rve_data(item):
    """The committed RVE data of a checkpointed point (the wrappers nest it under "extra")."""
    d = item
    while isinstance(d, dict) and "macro_strain" not in d:
        d = d.get("extra")
    return d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_folder")
    ap.add_argument("config")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cells", type=int, nargs="+", required=True, help="global macro cell numbers")
    ap.add_argument("--factors", type=float, nargs="+", default=[1.25, 1.5, 1.75, 2.0])
    ap.add_argument("--max-cuts", type=int, nargs="+", default=[6, 10])
    args = ap.parse_args(argv)
    ckpt = Path(args.run_folder) / "checkpoint" / "checkpoint.npz"
    if not ckpt.is_file():
        ap.error(f"no checkpoint {ckpt}")
    if any(c < 0 for c in args.max_cuts):
        ap.error(f"--max-cuts must be >= 0, got {args.max_cuts}")
    try:
        cfg = resolve_config(args.config, args.set)
    except InputError as exc:
        ap.error(str(exc))
    if cfg["material"].get("model") != "rve":
        ap.error(f"{args.config}: material.model = {cfg['material'].get('model')!r}, this needs 'rve' (periodic RVEs)")
    m = cfg["mesh"]
    mesh = build_macro_mesh(make_shape(m.get("shape", "prism"), m.get("size")), float(m["element_size"]), MPI.COMM_SELF)
    with np.load(ckpt, allow_pickle=False) as z:
        points = unpickled(z["points"])
    if len(points) != mesh.n_cells:
        ap.error(f"checkpoint {ckpt} has {len(points)} cells, the configured mesh {mesh.n_cells}")
    bad = [c for c in args.cells if not 0 <= c < mesh.n_cells]
    if bad:
        ap.error(f"--cells {bad}: allowed 0 … {mesh.n_cells - 1}")
    rves = rve_material(build_material_factory(cfg, mesh)(mesh.n_cells, np.arange(mesh.n_cells)))
    for c in args.cells:
        saved = rve_data(points[c])
        if saved is None:
            print(f"cell {c}: no RVE in the checkpoint (inactive point)")
            continue
        for cuts in args.max_cuts:
            for f in args.factors:
                rves._restore_extra(c, saved)
                s = rves.solver(c)
                s.options = dataclasses.replace(s.options, max_cuts=cuts)
                t0 = time.perf_counter()
                st = s.update(s.committed.macro_strain * f).status
                print(f"cell {c} (ℓt × {rves.length_scale[c]:.3f}) max_cuts {cuts:2d} × {f:4.2f}: "
                      f"{'converged' if st.converged else 'FAILED'}, {st.cuts} halvings, {st.substeps} sub-increments, "
                      f"{st.iterations} corrections, {st.factorizations} factorizations, "
                      f"{time.perf_counter() - t0:.1f} s{'' if st.converged else ' — ' + st.reason}", flush=True)


if __name__ == "__main__":
    main()
