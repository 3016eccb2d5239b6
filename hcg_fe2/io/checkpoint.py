# SPDX-License-Identifier: MIT
"""Checkpoints of runs as one atomic unit: ``DIR/checkpoint/checkpoint.npz``.

Owns the checkpoint file of ``hcg-fe2 run`` and ``hcg-fe2 fe2``: named arrays and a JSON
manifest (step, history rows, ...) in **one** ``.npz`` written to a temporary file and renamed
onto the target, so a kill at any moment leaves either the previous complete checkpoint or the
new one — never a state of one step with the manifest of another. Stale temporary files left by
a kill during a write are removed by the next write or restart. Reading checks the file (zip
CRCs, the manifest) and raises :class:`~hcg_fe2.errors.InputError` naming the file.

Callers own what the arrays mean; arbitrary Python objects go in as ``pickled(obj)`` arrays.
"""
from __future__ import annotations

import json
import logging
import pickle
import zipfile
from pathlib import Path

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.io.atomic import atomic_path

log = logging.getLogger(__name__)

__all__ = ["CHECKPOINT_FOLDER", "CHECKPOINT_FILE", "checkpoint_file", "has_checkpoint", "write_checkpoint",
           "read_checkpoint", "remove_stale_temporaries", "pickled", "unpickled"]

CHECKPOINT_FOLDER = "checkpoint"
CHECKPOINT_FILE = "checkpoint.npz"
_MANIFEST = "__manifest__"


def json_default(obj):
    """``json.dump`` fallback: NumPy scalars and arrays as Python numbers and lists."""
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def checkpoint_file(outdir) -> Path:
    """``outdir/checkpoint/checkpoint.npz``."""
    return Path(outdir) / CHECKPOINT_FOLDER / CHECKPOINT_FILE


def has_checkpoint(outdir) -> bool:
    """True if the run folder holds a checkpoint file."""
    return checkpoint_file(outdir).is_file()


def remove_stale_temporaries(folder) -> list:
    """Delete ``.*.tmp`` files left in ``folder`` by an interrupted atomic write; returns them."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    stale = sorted(p for p in folder.glob(".*.tmp") if p.is_file())
    for p in stale:
        try:
            p.unlink()
        except FileNotFoundError:
            pass
    if stale:
        log.info("removed %d stale temporary file(s) in %s", len(stale), folder)
    return stale


def pickled(obj) -> np.ndarray:
    """A Python object as a uint8 array (for :func:`write_checkpoint`)."""
    return np.frombuffer(pickle.dumps(obj, protocol=4), dtype=np.uint8)


def unpickled(arr: np.ndarray):
    """Inverse of :func:`pickled`."""
    return pickle.loads(np.asarray(arr, dtype=np.uint8).tobytes())


def write_checkpoint(outdir, arrays: dict, manifest: dict) -> Path:
    """Write named arrays and a JSON manifest as one file, atomically (call on one rank).

    Args:
        outdir: run folder; the file is ``outdir/checkpoint/checkpoint.npz``.
        arrays: ``{name: ndarray}``; names must not start with ``__``.
        manifest: JSON-able dict (NumPy scalars allowed).

    Returns:
        The path written.
    """
    path = checkpoint_file(outdir)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path.parent)
    bad = [k for k in arrays if k.startswith("__")]
    if bad:
        raise ValueError(f"checkpoint array names may not start with '__': {bad}")
    text = json.dumps(manifest, default=json_default)
    payload = {**{k: np.asarray(v) for k, v in arrays.items()},
               _MANIFEST: np.frombuffer(text.encode("utf-8"), dtype=np.uint8)}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **payload)
    return path


def read_checkpoint(outdir, required_arrays=(), required_keys=()) -> tuple:
    """Read and check a checkpoint written by :func:`write_checkpoint`.

    Args:
        outdir: run folder.
        required_arrays: array names that must be present.
        required_keys: manifest keys that must be present.

    Returns:
        ``(arrays, manifest)``: dict of arrays (loaded into memory) and the manifest dict.

    Raises:
        InputError: missing, truncated or corrupt file, or a required entry missing — naming the
            file and the entry.
    """
    path = checkpoint_file(outdir)
    remove_stale_temporaries(path.parent)
    if not path.is_file():
        legacy = [p.name for p in (path.parent / "manifest.json", path.parent / "state.npz",
                                   path.parent / "state.pkl") if p.is_file()]
        extra = f" (found {', '.join(legacy)} of an older format: restart is not possible)" if legacy else ""
        raise InputError(f"no checkpoint {path}{extra}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as err:
        raise InputError(f"checkpoint {path} is unreadable (truncated or corrupt): {err}") from None
    if _MANIFEST not in arrays:
        raise InputError(f"checkpoint {path} has no manifest (not written by hcg_fe2)")
    try:
        manifest = json.loads(arrays.pop(_MANIFEST).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"checkpoint {path}: corrupt manifest: {err}") from None
    if not isinstance(manifest, dict):
        raise InputError(f"checkpoint {path}: corrupt manifest (not a table)")
    for name in required_arrays:
        if name not in arrays:
            raise InputError(f"checkpoint {path} lacks the array {name!r}")
    for key in required_keys:
        if key not in manifest:
            raise InputError(f"checkpoint {path}: manifest lacks {key!r}")
    rows = manifest.get("rows")
    if rows is not None and "history_rows" in manifest and len(rows) != int(manifest["history_rows"]):
        raise InputError(f"checkpoint {path}: {len(rows)} history rows, the manifest says "
                         f"{manifest['history_rows']}: refusing to restart from an inconsistent checkpoint")
    return arrays, manifest


def read_checked_collectively(comm, read):
    """``read()`` → (arrays, manifest) on rank 0 first; an InputError there is raised on every
    rank with the same message (one clean refusal, no rank left waiting), else every other rank
    reads too."""
    error, result = None, None
    if comm.rank == 0:
        try:
            result = read()
        except InputError as err:
            error = str(err)
    error = comm.bcast(error, root=0)
    if error is not None:
        raise InputError(error)
    return result if comm.rank == 0 else read()
