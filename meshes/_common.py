# SPDX-License-Identifier: MIT
"""Shared command line of the specimen scripts in meshes/ (each script only defines its shape)."""
from __future__ import annotations

import argparse
import time


def main(shape_factory, default_size, description, argv=None):
    """Parse ``--size --mix --seed -o --vtk``, generate the specimen, save HDF5, print the summary."""
    from hcg_fe2.cli import main as cli_main

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--size", nargs="*", default=[str(s) for s in default_size], help="dimensions (mm)")
    p.add_argument("--mix", default="benchmark")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("-o", "--output", default=None)
    p.add_argument("--vtk", default=None)
    args = p.parse_args(argv)
    cmd = ["generate", "--shape", shape_factory, "--mix", args.mix, "--seed", str(args.seed),
           "--size", *args.size]
    if args.output:
        cmd += ["-o", args.output]
    if args.vtk:
        cmd += ["--vtk", args.vtk]
    t0 = time.perf_counter()
    status = cli_main(cmd)
    if status:
        raise SystemExit(status)
    return time.perf_counter() - t0
