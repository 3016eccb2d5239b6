# SPDX-License-Identifier: MIT
"""Reader of Chrono Workbench (chrono-preprocessor) LDPM meshes: nodes, particles and tets files.

Owns parsing and consistency checking of ``<prefix>-data-nodes.dat`` (``x y z``),
``<prefix>-data-particles.dat`` (``n x y z d``, d = 0 marks a surface node) and
``<prefix>-data-tets.dat`` (four zero-based node ids), docs/ldpm_geometry.md, 'Workbench files',
and the import of such a
mesh as a :class:`~hcg_fe2.geometry.specimen.Specimen`. Does not read the facet files: the
tessellation is recomputed (``hcg_fe2.ldpm.tessellation``).

Format tolerance: comment lines start with ``//`` (Workbench) or ``#`` (older "LDPM Mesh
Generation Tool"), blank lines are skipped, CRLF and LF line ends are both accepted.
Node coordinates are taken from the nodes file (what every consumer of these files reads); the
particles file must agree with it to 1e-6 × (largest coordinate magnitude, at least 1 mm) — the
two files store the same float32 surface coordinates with different numbers of printed digits.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hcg_fe2.errors import InputError, require_positive
from hcg_fe2.geometry.specimen import tessellate_specimen

log = logging.getLogger(__name__)

#: Relative tolerance (× max(1, max |x|), mm) for the node coordinates of the particles file.
COORDINATE_TOLERANCE = 1e-6


@dataclass
class WorkbenchData:
    """Raw content of a Workbench mesh (mm).

    Attributes:
        nodes: (N, 3) node coordinates, mm (from the nodes file).
        diameters: (N,) particle diameters, mm; 0 marks a surface node.
        tets: (T, 4) int64 zero-based node ids, as stored (orientation not changed).
        files: paths read, keys ``"nodes"``, ``"particles"``, ``"tets"``.
    """

    nodes: np.ndarray
    diameters: np.ndarray
    tets: np.ndarray
    files: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])


def workbench_files(prefix) -> dict:
    """Paths of the three files of a Workbench mesh ``<prefix>-data-{nodes,particles,tets}.dat``."""
    p = str(prefix)
    return {k: Path(f"{p}-data-{k}.dat") for k in ("nodes", "particles", "tets")}


def _read_table(path: Path, ncols: int, dtype, what: str) -> np.ndarray:
    """Read the data lines of a whitespace-separated file into a (rows, ncols) array."""
    if not path.is_file():
        raise InputError(f"{what} file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read {what} file {path}: {exc}") from None
    tokens = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("//") or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) != ncols:
            raise InputError(f"{path}: line {lineno}: expected {ncols} columns, got {len(parts)}: {s[:80]!r}")
        tokens.extend(parts)
    if not tokens:
        raise InputError(f"{path}: no data lines in the {what} file")
    try:
        arr = np.array(tokens, dtype=dtype)
    except (ValueError, OverflowError):
        bad = next(tok for tok in tokens if not _parses(tok, dtype))
        raise InputError(f"{path}: {what} file contains a non-{np.dtype(dtype).name} entry {bad!r}") from None
    return arr.reshape(-1, ncols)


def _parses(tok: str, dtype) -> bool:
    try:
        np.array([tok], dtype=dtype)
    except (ValueError, OverflowError):
        return False
    return True


def read_workbench(prefix) -> WorkbenchData:
    """Read and check a Workbench mesh ``<prefix>-data-{nodes,particles,tets}.dat``.

    Args:
        prefix: path prefix, e.g. ``".../prism100x100x200/prism100x100x200"`` (str or Path).

    Returns:
        :class:`WorkbenchData` (tets as stored, zero-based).

    Raises:
        InputError: a file is missing or unreadable, a line has the wrong number of columns or a
            non-numeric entry, the node counts differ, particle ids are not a permutation of
            0..N−1, particle coordinates differ from the nodes file, a diameter is negative or
            not finite, a tet id is outside [0, N−1] or a tet repeats a node, a node belongs to no
            tet, or tets are missing (a truncated tets file). The message names the offending file.
    """
    files = workbench_files(prefix)
    for what, path in files.items():
        if not path.is_file():
            raise InputError(f"Workbench {what} file not found: {path}")
    nodes = _read_table(files["nodes"], 3, np.float64, "nodes")
    parts = _read_table(files["particles"], 5, np.float64, "particles")
    tets = _read_table(files["tets"], 4, np.int64, "tets")

    n = nodes.shape[0]
    if not np.all(np.isfinite(nodes)):
        raise InputError(f"{files['nodes']}: node coordinates must be finite")
    if n < 4:
        raise InputError(f"{files['nodes']}: {n} nodes; at least 4 are needed")
    if parts.shape[0] != n:
        raise InputError(f"{files['particles']}: {parts.shape[0]} particle lines, but the nodes file "
                         f"{files['nodes']} has {n} nodes")
    ids = parts[:, 0]
    if not np.all(ids == np.round(ids)):
        raise InputError(f"{files['particles']}: node ids (column 1) must be integers")
    ids = ids.astype(np.int64)
    if ids.min() < 0 or ids.max() >= n or np.unique(ids).size != n:
        raise InputError(f"{files['particles']}: node ids must be a permutation of 0..{n - 1}")
    order = np.argsort(ids, kind="stable")
    parts = parts[order]
    if not np.all(np.isfinite(parts[:, 1:])):
        raise InputError(f"{files['particles']}: coordinates and diameters must be finite")
    tol = COORDINATE_TOLERANCE * max(1.0, float(np.max(np.abs(nodes))))
    dev = np.max(np.abs(parts[:, 1:4] - nodes), axis=1)
    if np.any(dev > tol):
        i = int(np.argmax(dev))
        raise InputError(f"{files['particles']}: node {i} at {parts[i, 1:4].tolist()} differs from the nodes file "
                         f"{files['nodes']} ({nodes[i].tolist()}) by {dev[i]:.3g} mm > {tol:.3g} mm")
    diameters = np.ascontiguousarray(parts[:, 4])
    if np.any(diameters < 0.0):
        i = int(np.argmin(diameters))
        raise InputError(f"{files['particles']}: diameter of node {i} = {diameters[i]} must be >= 0 mm")

    if tets.min() < 0 or tets.max() >= n:
        raise InputError(f"{files['tets']}: tet node ids must lie in [0, {n - 1}] (zero-based), "
                         f"found [{int(tets.min())}, {int(tets.max())}]")
    s = np.sort(tets, axis=1)
    rep = np.any(s[:, 1:] == s[:, :-1], axis=1)
    if np.any(rep):
        t = int(np.argmax(rep))
        raise InputError(f"{files['tets']}: tet {t} {tets[t].tolist()} repeats a node")
    unused = n - np.unique(tets).size
    if unused:
        raise InputError(f"{files['tets']}: {unused} of {n} nodes belong to no tet (truncated or incomplete "
                         "tets file?)")
    _check_closed(tets, diameters, files["tets"])
    return WorkbenchData(nodes=np.ascontiguousarray(nodes), diameters=diameters,
                         tets=np.ascontiguousarray(tets), files={k: str(v) for k, v in files.items()})


def _check_closed(tets: np.ndarray, diameters: np.ndarray, path) -> None:
    """Refuse a tet set that is not a complete tiling of a specimen (e.g. a truncated tets file).

    Every triangle must belong to one or two tets. In a Workbench specimen the particles lie
    inside and the boundary triangles join surface nodes only; a boundary that also has
    triangles made of particle nodes alone is a tiling with tets missing. (Small test meshes
    whose boundary has no surface-only triangle are not checked.)
    """
    t = np.sort(tets, axis=1)
    faces = np.concatenate([t[:, [1, 2, 3]], t[:, [0, 2, 3]], t[:, [0, 1, 3]], t[:, [0, 1, 2]]])
    unique, count = np.unique(faces, axis=0, return_counts=True)
    if count.max() > 2:
        f = unique[int(np.argmax(count))]
        raise InputError(f"{path}: triangle {f.tolist()} belongs to {int(count.max())} tets (at most 2 allowed)")
    boundary = unique[count == 1]
    particle = diameters[boundary] > 0.0
    surface_only = ~np.any(particle, axis=1)
    inner = np.all(particle, axis=1)
    if np.any(surface_only) and np.any(inner):
        f = boundary[int(np.argmax(inner))]
        raise InputError(f"{path}: {int(np.count_nonzero(inner))} boundary triangles (e.g. {f.tolist()}) join "
                         "particle nodes only: tets are missing (truncated or incomplete tets file?)")


#: Allowed d0 relative to the smallest aggregate diameter d_min of the file: [d_min/2, d_min·(1 + 1e-3)].
D0_RANGE = (0.5, 1.0 + 1e-3)


def import_workbench(prefix, d0: float | None = None, density: float = 2.338e-9):
    """Import a Workbench mesh as a tessellated :class:`~hcg_fe2.geometry.specimen.Specimen`.

    Args:
        prefix: path prefix of the three files (see :func:`read_workbench`).
        d0: minimum aggregate size used for the fictitious surface-node diameter 1.1·d0, mm (> 0).
            If None it is inferred as the **smallest aggregate diameter in the particles file**
            (for a Fuller sieve curve this is d0 up to sampling: the benchmark meshes with
            d0 = 6 mm give 6.0–6.01 mm); pass the generation value when known.
        density: concrete density, t/mm³ (> 0); default parameter set A.

    Returns:
        The :class:`Specimen` (``source = "workbench:<prefix>"``); degenerate tets are removed and
        the others oriented positively by ``tessellate_specimen``.

    Raises:
        InputError: bad d0/density (d0 must lie in [d_min/2, d_min·(1 + 1e-3)] of the smallest
            aggregate diameter d_min of the file), or any error of :func:`read_workbench`; d0
            None with no aggregate in the file.
    """
    if d0 is not None:
        d0 = require_positive("d0 (min_diameter)", d0, "mm")
    density = require_positive("density", density, "t/mm³")
    data = read_workbench(prefix)
    if d0 is None:
        agg = data.diameters[data.diameters > 0.0]
        if agg.size == 0:
            raise InputError(f"d0 = None cannot be inferred: {data.files['particles']} has no aggregate "
                             "(all diameters are 0); pass d0 > 0 mm")
        d0 = float(agg.min())
        log.info("d0 inferred as the smallest aggregate diameter: %.6g mm", d0)
    elif np.any(data.diameters > 0.0):
        d_min = float(data.diameters[data.diameters > 0.0].min())
        lo, hi = D0_RANGE[0] * d_min, D0_RANGE[1] * d_min
        if not lo <= d0 <= hi:
            raise InputError(f"d0 = {d0:g} mm is inconsistent with {data.files['particles']}: its smallest aggregate "
                             f"is {d_min:.6g} mm, so d0 must lie in [{lo:.6g}, {hi:.6g}] mm (omit d0 to infer it)")
    return tessellate_specimen(data.nodes, data.diameters, data.tets, d0, density,
                               source=f"workbench:{prefix}")
