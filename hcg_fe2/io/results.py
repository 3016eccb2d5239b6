# SPDX-License-Identifier: MIT
"""Run-folder outputs shared by ``hcg-fe2 run``, ``rve`` and ``fe2``.

History CSV files (a ``#`` comment line with units, a header row, one row per record), the
``run.json`` writer with the package versions, and atomic PNG plots. Every file is written
atomically (a temporary file moved onto the target), so a killed run never leaves a
half-written result.
"""
from __future__ import annotations

import csv
import json
import platform
from pathlib import Path

import numpy as np

from hcg_fe2 import __version__
from hcg_fe2.io.checkpoint import CHECKPOINT_FOLDER, has_checkpoint, json_default, remove_stale_temporaries
from hcg_fe2.errors import InputError
from hcg_fe2.io.atomic import atomic_open, atomic_path

__all__ = ["versions", "json_default", "write_json", "write_history_csv", "read_history_csv", "prepare_run_folder",
           "check_output_folder", "config_changes", "save_figure", "plot_history_columns"]


def versions() -> dict:
    """Versions of the package and of the numerical stack it runs on (for run.json)."""
    import numba
    import scipy

    out = {"hcg_fe2": __version__, "python": platform.python_version(), "numpy": np.__version__,
           "scipy": scipy.__version__, "numba": numba.__version__}
    for name in ("dolfinx", "petsc4py", "mpi4py"):
        try:
            out[name] = __import__(name).__version__
        except ImportError:  # pragma: no cover - part of the Debian stack
            pass
    return out


def write_json(path, info: dict) -> None:
    """Write ``info`` as indented JSON, atomically."""
    with atomic_open(Path(path), "w") as fh:
        json.dump(info, fh, indent=2, default=json_default)


def write_history_csv(path, comment: str, columns, rows, trailer: str | None = None) -> None:
    """Write a history CSV atomically.

    Args:
        path: target file.
        comment: first line (without the ``#``): what the file is and its units.
        columns: header row.
        rows: records; floats are written with 13 significant digits, other values as they are.
        trailer: optional last comment line (e.g. why a run stopped).
    """
    with atomic_open(Path(path), "w", newline="") as fh:
        fh.write(f"# {comment}\n")
        w = csv.writer(fh)
        w.writerow(list(columns))
        for r in rows:
            w.writerow([f"{v:.12e}" if isinstance(v, (float, np.floating)) else v for v in r])
        if trailer:
            fh.write(f"# {trailer}\n")


def read_history_csv(path) -> dict:
    """Read a history CSV into {column: array}: numeric columns as float, others as str."""
    lines = [ln for ln in Path(path).read_text().splitlines() if not ln.startswith("#")]
    reader = csv.reader(lines)
    header = next(reader)
    data = list(reader)
    out = {}
    for i, h in enumerate(header):
        col = [row[i] for row in data]
        try:
            out[h] = np.array([float(v) for v in col])
        except ValueError:
            out[h] = np.array(col)
    return out


def save_figure(fig, path) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def plot_history_columns(path, columns, rows, spec: dict, default_keys, title: str,
                         from_origin: bool = False, style: str = "-") -> None:
    """PNG of one history column against another (the ``[output.plot]`` table of a config).

    Args:
        path: PNG file.
        columns: history column names; rows: the records (numbers).
        spec: ``{x, y, x_scale, y_scale, x_label, y_label}`` (all optional).
        default_keys: (x, y) columns used when ``spec`` names none.
        title: plot title.
        from_origin: prepend the unloaded point (0, 0).
        style: matplotlib line style.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xkey, ykey = spec.get("x"), spec.get("y")
    if xkey is None or ykey is None:
        xkey, ykey = default_keys
    cols = {c: i for i, c in enumerate(columns)}
    for key in (xkey, ykey):
        if key not in cols:
            raise InputError(f"output.plot key {key!r} is not a history column; columns: {', '.join(columns)}")
    data = np.array([[float(v) for v in r] for r in rows])
    x, y = data[:, cols[xkey]], data[:, cols[ykey]]
    if from_origin:
        x, y = np.concatenate([[0.0], x]), np.concatenate([[0.0], y])
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(x * float(spec.get("x_scale", 1.0)), y * float(spec.get("y_scale", 1.0)), style, ms=3)
    ax.set_xlabel(spec.get("x_label", xkey))
    ax.set_ylabel(spec.get("y_label", ykey))
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


#: Entries a restart may change without ``--force``: they do not change the physics.
RESTART_ALLOWED_CHANGES = ("title", "output", "solver.duration")


def _flatten(value, prefix: str = "") -> dict:
    """{dotted key: leaf value} of nested dicts/lists (list items by index)."""
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        items = ((str(i), v) for i, v in enumerate(value))
    else:
        return {prefix: value}
    out = {}
    for k, v in items:
        out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def config_changes(old: dict, new: dict, allowed=RESTART_ALLOWED_CHANGES) -> list:
    """Dotted keys whose values differ between two resolved configurations, except ``allowed``
    (a key is allowed if it equals an entry or lies below it)."""
    a, b = _flatten(json.loads(json.dumps(old, default=json_default))), \
        _flatten(json.loads(json.dumps(new, default=json_default)))
    changed = sorted(k for k in set(a) | set(b) if a.get(k, "<unset>") != b.get(k, "<unset>"))
    return [k for k in changed if not any(k == p or k.startswith(p + ".") for p in allowed)]


def check_output_folder(outdir, option: str = "--outdir") -> Path:
    """Refuse an output folder that is a file, lies below a file or cannot be written (InputError).

    Creates nothing: the nearest existing ancestor must be a writable folder.
    """
    import os

    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise InputError(f"{option} {str(outdir)!r} is a file, not a folder")
    probe = outdir.absolute()
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{option} {str(outdir)!r}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{option} {str(outdir)!r}: {probe} is not writable")
    return outdir


def prepare_run_folder(args, resolve_config, command: str, comm=None):
    """Configuration and output folder of a ``hcg-fe2 COMMAND`` call with ``--restart`` support.

    A new run resolves ``args.config`` with the ``--set`` overrides and saves the result as
    ``DIR/config.resolved.json`` (rank 0, atomically); ``--restart DIR`` re-uses that file (or
    ``args.config`` if given), requires ``DIR/checkpoint/checkpoint.npz``, removes temporary files
    left by a killed write, and refuses overrides that change the physics — anything but
    :data:`RESTART_ALLOWED_CHANGES` — unless ``args.force``. Everything is checked before any
    work starts.

    Args:
        args: parsed arguments with ``config``, ``outdir``, ``set`` and (optionally) ``restart``, ``force``.
        resolve_config: ``(path=None, overrides=None, config=None) -> dict`` of the command.
        command: the subcommand name, for the messages.
        comm: MPI communicator (rank 0 writes), or None for a serial command.

    Returns:
        (outdir Path, resolved configuration dict).
    """

    restart = getattr(args, "restart", None)
    if restart:
        outdir = Path(restart)
        if not outdir.is_dir():
            raise InputError(f"--restart {restart!r} is not a folder")
        saved = outdir / "config.resolved.json"
        if not saved.is_file():
            raise InputError(f"--restart {restart!r}: {saved} not found (not a folder written by hcg-fe2 {command})")
        try:
            previous = json.loads(saved.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise InputError(f"--restart {restart!r}: {saved} is unreadable: {err}") from None
        if args.config is None:
            cfg = resolve_config(config=previous, overrides=args.set)
        else:
            cfg = resolve_config(args.config, args.set)
        if not has_checkpoint(outdir):
            raise InputError(f"--restart {restart!r}: no checkpoint in {outdir / CHECKPOINT_FOLDER} "
                             "(set output.checkpoint_every)")
        changed = config_changes(previous, cfg)
        if changed and not getattr(args, "force", False):
            shown = ", ".join(changed[:6]) + (", ..." if len(changed) > 6 else "")
            raise InputError(f"--restart {restart!r}: the configuration differs from the run's in {shown}; a restart "
                             f"may change only {', '.join(RESTART_ALLOWED_CHANGES)} (pass --force to continue anyway)")
        if comm is None or comm.rank == 0:
            remove_stale_temporaries(outdir)
            remove_stale_temporaries(outdir / CHECKPOINT_FOLDER)
        if comm is not None:
            comm.barrier()
        return outdir, cfg
    if args.config is None or args.outdir is None:
        raise InputError(f"hcg-fe2 {command} needs CONFIG.toml and --outdir DIR"
                         + (" (or --restart DIR)" if hasattr(args, "restart") else ""))
    outdir = check_output_folder(args.outdir)
    cfg = resolve_config(args.config, args.set)
    if comm is None or comm.rank == 0:
        outdir.mkdir(parents=True, exist_ok=True)
        write_json(outdir / "config.resolved.json", cfg)
    if comm is not None:
        comm.barrier()
    return outdir, cfg
