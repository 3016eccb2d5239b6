# SPDX-License-Identifier: MIT
"""File formats of run folders: history CSV, JSON, PNG (the lifecycle around them is
``hcg_fe2.io.lifecycle``).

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
from hcg_fe2.io.checkpoint import json_default
from hcg_fe2.errors import InputError
from hcg_fe2.io.atomic import atomic_open, atomic_path

__all__ = ["versions", "json_default", "write_json", "write_history_csv", "read_history_csv", "save_figure",
           "plot_history_columns"]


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
