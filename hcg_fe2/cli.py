# SPDX-License-Identifier: MIT
"""The ``hcg-fe2`` command line: generate, import-workbench, info, export-vtk, run, rve, fe2, cg-calibrate.

Owns argument parsing, the printed summaries and how a command fails; the work is done by
library functions. Every subcommand validates its input before any work. A failure prints one
line ``hcg-fe2 COMMAND: error: ...`` (no traceback unless ``--debug``) and exits with status 2
for bad input (:class:`~hcg_fe2.errors.InputError`) or 1 for any other failure; an output folder
the command created is removed. Under MPI an error on some ranks only aborts the whole job
(:mod:`hcg_fe2.parallel`).
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
import traceback
from pathlib import Path

from hcg_fe2 import parallel, __version__
from hcg_fe2.cg import run as cg_run
from hcg_fe2.discrete import run as discrete_run
from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.fe2 import run as fe2_run
from hcg_fe2.geometry.mix import mix_from_config
from hcg_fe2.geometry.periodic import generate_periodic_rve
from hcg_fe2.geometry.reinforcement import bars_from_config
from hcg_fe2.geometry.shapes import make_shape
from hcg_fe2.geometry.specimen import check_generation_size, generate_specimen
from hcg_fe2.geometry.workbench import import_workbench
from hcg_fe2.io.hdf5 import load_specimen, save_specimen
from hcg_fe2.io.lifecycle import check_output_folder
from hcg_fe2.io.vtk import write_cells_vtu, write_facets_vtu, write_particles_vtu
from hcg_fe2.log import setup_logging
from hcg_fe2.rve import run as rve_run

#: Accepted ``--log-level`` values (case-insensitive).
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def _load_mix(value: str):
    return mix_from_config(value)


def _print_summary(spec, wall: float, out: Path | None) -> None:
    s = spec.summary()
    if "nodes" in s:
        lines = [f"particles: {s['particles']}", f"nodes: {s['nodes']} ({s['surface_nodes']} surface)"]
    else:  # periodic RVE: every node is a particle
        lines = [f"periodic RVE: L = {s['box_length_mm']:g} mm", f"particles: {s['particles']}",
                 f"nodes: {s['particles']} (0 surface)"]
    lines += [f"tets: {s['tets']}", f"facets: {s['facets']}"]
    target = s["target_particle_volume_mm3"]
    placed = s["placed_particle_volume_mm3"]
    if target == target:  # not NaN
        lines.append(f"particle volume: placed {placed:.1f} mm³ / target {target:.1f} mm³ "
                     f"({100 * placed / target:.3f} %)")
    else:
        lines.append(f"particle volume: {placed:.1f} mm³")
    lines.append(f"tetrahedra volume: {s['tet_volume_mm3']:.6g} mm³")
    if s.get("seed") is not None:
        lines.append(f"seed: {s['seed']}")
    lines.append(f"wall time: {wall:.2f} s")
    if out is not None:
        lines.append(f"written: {out}")
    print("\n".join(lines))


def _check_output(path: str | None) -> None:
    """Validate an output path before any work: .h5 suffix, parent folder creatable."""
    if path is None:
        return
    if Path(path).suffix not in (".h5", ".hdf5"):
        raise InputError(f"-o/--output = {path!r} must end in .h5 or .hdf5")
    if Path(path).is_dir():
        raise InputError(f"-o/--output = {path!r} is a folder, not a file")

    check_output_folder(Path(path).absolute().parent, f"-o/--output {path!r}: folder")


def _cmd_generate(args) -> int:
    _check_output(args.output)
    if args.seed < 0:
        raise InputError(f"--seed = {args.seed} must be an integer >= 0")
    if args.vtk:
        check_output_folder(args.vtk, "--vtk")

    mix = _load_mix(args.mix)
    t0 = time.perf_counter()
    if args.shape.replace("-", "_") in ("periodic", "periodic_rve", "rve"):
        if not args.size or len(args.size) != 1:
            raise InputError("--size for a periodic RVE takes one number: the box length L (mm)")
        box = require_positive("--size (box length L)", args.size[0], "mm")
        check_generation_size(mix, box**3, 0.0, force=args.force)
        spec = generate_periodic_rve(mix, box, args.seed)
    else:
        shape = make_shape(args.shape, args.size)
        bars = None
        if args.reinforcement:
            bars = bars_from_config({"preset": args.reinforcement}, shape.bounds())
        spec = generate_specimen(mix, shape, args.seed, surface_spacing=args.surface_spacing, force=args.force,
                                 bars=bars)
    out = save_specimen(spec, args.output) if args.output else None
    if args.vtk:
        _export_vtk(spec, Path(args.vtk))
    _print_summary(spec, time.perf_counter() - t0, out)
    return 0


def _cmd_import(args) -> int:
    _check_output(args.output)
    if args.vtk:
        check_output_folder(args.vtk, "--vtk")
    if args.d0 is not None and args.d0 <= 0:
        raise InputError(f"--d0 = {args.d0} must be > 0 mm")
    t0 = time.perf_counter()
    kwargs = {} if args.density is None else {"density": args.density}
    spec = import_workbench(args.prefix, d0=args.d0, **kwargs)
    out = save_specimen(spec, args.output) if args.output else None
    if args.vtk:
        _export_vtk(spec, Path(args.vtk))
    _print_summary(spec, time.perf_counter() - t0, out)
    return 0


def _cmd_info(args) -> int:
    spec = load_specimen(args.file)
    print(json.dumps(spec.summary(), indent=2))
    return 0


def _export_vtk(spec, outdir: Path) -> None:
    outdir.mkdir(parents=True, exist_ok=True)
    particles = spec.diameters > 0
    write_particles_vtu(outdir / "particles.vtu", spec.nodes[particles], spec.diameters[particles])
    f = spec.facets
    write_facets_vtu(outdir / "facets.vtu", f.vertices,
                     {"area": f.area, "length": f.length, "volume": f.volume, "normal": f.normal})
    write_cells_vtu(outdir / "cells.vtu", f.vertices, f.node_a, f.node_b, spec.cells.volume)


def _cmd_export(args) -> int:
    check_output_folder(args.outdir)
    spec = load_specimen(args.file)
    _export_vtk(spec, Path(args.outdir))
    print(f"written: {args.outdir}/particles.vtu, facets.vtu, cells.vtu")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hcg-fe2", description="Multiscale LDPM for concrete (mm, N, MPa, s, t).")
    p.add_argument("--version", action="version", version=f"hcg_fe2 {__version__}")
    p.add_argument("--log-level", default="WARNING", type=str.upper, choices=LOG_LEVELS,
                   help="logging level (DEBUG, INFO, WARNING, ERROR)")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of a failure")
    sub = p.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="generate a specimen or a periodic RVE and save it as HDF5")
    g.add_argument("--mix", default="benchmark",
                   help="mix preset (benchmark, C30, C35, C40) or a TOML file with MixDesign fields")
    g.add_argument("--shape", default="prism",
                   help="prism, cylinder, notched_beam, dogbone, deep_beam or periodic (RVE)")
    g.add_argument("--size", nargs="*", default=None,
                   help="dimensions in mm (prism: lx ly lz; cylinder: D H; notched_beam: L T D [w a]; "
                        "dogbone: W T L [neck_width neck_length]; deep_beam: L D W or B2|B8|B10|B11|B12|B13; periodic: L)")
    g.add_argument("--seed", type=int, default=0, help="seed of the particle placement (recorded), >= 0")
    g.add_argument("--surface-spacing", type=float, default=None,
                   help="surface-node spacing in mm, within [d0, 2·d0] (default 1.5·d0)")
    g.add_argument("-o", "--output", default=None, help="output HDF5 file (.h5)")
    g.add_argument("--vtk", default=None, help="also write particles/facets/cells VTU files into this folder")
    g.add_argument("--reinforcement", default=None, metavar="PRESET",
                   help="keep the aggregates clear of the bars of a deep-beam layout (B2, B8, B10–B13)")
    g.add_argument("--force", action="store_true",
                   help="generate even beyond the size limit (estimated particles or memory)")
    g.set_defaults(func=_cmd_generate)

    w = sub.add_parser("import-workbench", help="import Chrono Workbench files <prefix>-data-*.dat")
    w.add_argument("prefix", help="path prefix, e.g. data/prism/prism100x100x200")
    w.add_argument("--d0", type=float, default=None, help="minimum aggregate diameter d0 in mm (default: inferred)")
    w.add_argument("--density", type=float, default=None, help="concrete density in t/mm³ (default 2.338e-9)")
    w.add_argument("-o", "--output", default=None, help="output HDF5 file (.h5)")
    w.add_argument("--vtk", default=None, help="also write VTU files into this folder")
    w.set_defaults(func=_cmd_import)

    for add_cli in (discrete_run.add_cli, rve_run.add_cli, fe2_run.add_cli, cg_run.add_cli):
        add_cli(sub)

    i = sub.add_parser("info", help="print the summary of a specimen HDF5 file")
    i.add_argument("file")
    i.set_defaults(func=_cmd_info)

    e = sub.add_parser("export-vtk", help="write particles/facets/cells VTU files of a specimen HDF5 file")
    e.add_argument("file")
    e.add_argument("--outdir", required=True)
    e.set_defaults(func=_cmd_export)
    return p


def _created_folders(args, comm) -> list:
    """Output folders this command would create (they do not exist yet): removed on failure."""
    names = []
    if not getattr(args, "restart", None):
        names += [getattr(args, "outdir", None)]
    names += [getattr(args, "vtk", None)]
    missing = [n for n in names if n and not Path(n).exists()]
    return comm.bcast(missing, root=0) if comm is not None else missing


def _remove_folders(folders) -> None:
    for name in folders:
        shutil.rmtree(name, ignore_errors=True)


def main(argv=None) -> int:
    """Run ``hcg-fe2`` with ``argv``; returns the exit status (0 ok, 1 failure, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    world = parallel.install_abort_handler()   # None on one rank
    comm = world
    long_run = args.command in ("run", "rve", "fe2", "cg-calibrate")
    if long_run and comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    created = _created_folders(args, world)
    # long runs report progress (INFO, rank 0) unless a level is given explicitly
    setup_logging("INFO" if long_run and args.log_level == "WARNING" else args.log_level, comm)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        _remove_folders(created)
        raise
    except Exception as err:  # noqa: BLE001 - every failure ends in one line and an exit status
        bad_input = isinstance(err, InputError)
        text = str(err) if bad_input else f"{type(err).__name__}: {err}"
        message = f"hcg-fe2 {args.command}: error: {text}"
        if args.debug:
            traceback.print_exc()
        if world is not None and not (bad_input and parallel.all_ranks_failed()):
            # an error on some ranks only: the others wait in a collective; end the whole job
            _remove_folders(created)
            parallel.abort(2 if bad_input else 1, message)
        if world is None or world.rank == 0:
            _remove_folders(created)
            print(message, file=sys.stderr)
        return 2 if bad_input else 1


if __name__ == "__main__":
    sys.exit(main())
