# SPDX-License-Identifier: MIT
"""Tests of hcg_fe2.geometry.workbench: parsing, format tolerance, consistency errors, import."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.workbench import import_workbench, read_workbench, workbench_files

DATA = Path(__file__).parent / "data" / "ldpm-benchmarks"

NODES = [[1.0, 0.0, 0.0], [2.0, 1.5, 3.0], [-1.0, 0.5, 0.0], [0.5, 2.0, 1.0], [0.2, 0.3, 0.4]]
DIAM = [0.6, 0.9, 1.0, 1.2, 0.0]
TETS = [[0, 1, 2, 3], [0, 1, 3, 4]]


def prefix(name: str) -> str:
    return str(DATA / name / name)


def write_mesh(tmp_path, name, *, comment="//", newline="\n", nodes=NODES, diam=DIAM, tets=TETS,
               ids=None, blank=False, extra_particle_line=None):
    """Write a small Workbench mesh; return its prefix."""
    pre = tmp_path / name
    ids = list(range(len(nodes))) if ids is None else ids
    gap = [""] if blank else []

    def write(kind, header, rows):
        lines = [f"{comment} {h}" for h in header] + gap
        for r in rows:
            lines.append("  ".join(repr(v) if isinstance(v, float) else str(v) for v in r))
            lines += gap
        Path(f"{pre}-data-{kind}.dat").write_bytes((newline.join(lines) + newline).encode())

    write("nodes", ["Node Data File", "X Y Z"], nodes)
    prow = [[i, *x, d] for i, x, d in zip(ids, nodes, diam)]
    if extra_particle_line is not None:
        prow.append(extra_particle_line)
    write("particles", ["Particle Data File", "n x y z d", f"Number of Nodes: {len(nodes)}"], prow)
    write("tets", ["Tetrahedra Data File", "Node 1 Node 2 Node 3 Node 4"], tets)
    return str(pre)


def test_read_benchmark_prism_counts():
    w = read_workbench(prefix("prism100x100x200"))
    assert (w.n_nodes, w.n_tets) == (2533, 12637)
    assert int(np.count_nonzero(w.diameters > 0)) == 1466
    assert w.nodes.dtype == np.float64 and w.tets.dtype == np.int64 and w.tets.shape == (12637, 4)
    assert np.all(w.diameters[:2533 - 1466] == 0.0)  # surface nodes first
    assert set(w.files) == {"nodes", "particles", "tets"}
    assert w.files["tets"].endswith("prism100x100x200-data-tets.dat")
    lo, hi = w.nodes.min(axis=0), w.nodes.max(axis=0)
    np.testing.assert_allclose(lo, 0.0, atol=1e-12)
    np.testing.assert_allclose(hi, [100.0, 100.0, 200.0])


def test_read_crlf_benchmark_dogbone():
    raw = Path(prefix("dogbone") + "-data-nodes.dat").read_bytes()
    assert b"\r\n" in raw  # this benchmark file has CRLF line ends
    w = read_workbench(prefix("dogbone"))
    assert (w.n_nodes, w.n_tets) == (1273, 5542) and int(np.count_nonzero(w.diameters > 0)) == 539


def test_crlf_hash_comments_parse_identically(tmp_path):
    a = read_workbench(write_mesh(tmp_path, "slash", comment="//", newline="\n"))
    b = read_workbench(write_mesh(tmp_path, "hash", comment="#", newline="\r\n", blank=True))
    assert np.array_equal(a.nodes, b.nodes) and np.array_equal(a.diameters, b.diameters)
    assert np.array_equal(a.tets, b.tets)
    np.testing.assert_array_equal(a.nodes, NODES)
    np.testing.assert_array_equal(a.diameters, DIAM)
    np.testing.assert_array_equal(a.tets, TETS)


def test_particle_ids_may_be_permuted(tmp_path):
    order = [3, 1, 4, 0, 2]
    pre = tmp_path / "perm"
    ref = read_workbench(write_mesh(tmp_path, "perm"))
    lines = [f"{i} {' '.join(map(repr, NODES[i]))} {DIAM[i]!r}" for i in order]
    Path(f"{pre}-data-particles.dat").write_text("# n x y z d\n" + "\n".join(lines) + "\n")
    w = read_workbench(str(pre))
    np.testing.assert_array_equal(w.diameters, ref.diameters)


def test_missing_file_names_path(tmp_path):
    pre = write_mesh(tmp_path, "m")
    Path(pre + "-data-tets.dat").unlink()
    with pytest.raises(InputError, match="m-data-tets.dat"):
        read_workbench(pre)
    with pytest.raises(InputError, match="nothere-data-nodes.dat"):
        read_workbench(tmp_path / "nothere")
    with pytest.raises(InputError, match="not found"):
        import_workbench(tmp_path / "nothere")


@pytest.mark.parametrize("case, kwargs, file, pattern", [
    ("count", dict(extra_particle_line=[5, 0.0, 0.0, 0.0, 1.0]), "particles", "5 nodes"),
    ("coords", dict(diam=DIAM, ids=None), "particles", "differs from the nodes file"),
    ("tet_range", dict(tets=[[0, 1, 2, 3], [0, 1, 3, 5]]), "tets", r"\[0, 4\]"),
    ("tet_repeat", dict(tets=[[0, 1, 2, 3], [0, 1, 3, 3]]), "tets", "repeats a node"),
    ("ids", dict(ids=[0, 1, 2, 3, 3]), "particles", "permutation"),
    ("negative_d", dict(diam=[0.6, -0.9, 1.0, 1.2, 0.0]), "particles", "must be >= 0"),
])
def test_inconsistent_files_raise_naming_file(tmp_path, case, kwargs, file, pattern):
    pre = write_mesh(tmp_path, case, **kwargs)
    if case == "coords":  # move node 2 in the particles file only
        p = Path(pre + "-data-particles.dat")
        p.write_text(p.read_text().replace("-1.0  0.5  0.0  1.0", "-1.0  0.6  0.0  1.0"))
    with pytest.raises(InputError) as exc:
        read_workbench(pre)
    msg = str(exc.value)
    assert f"{case}-data-{file}.dat" in msg and re.search(pattern, msg), msg


def test_bad_lines_raise_naming_file(tmp_path):
    pre = write_mesh(tmp_path, "cols")
    p = Path(pre + "-data-nodes.dat")
    p.write_text(p.read_text() + "1.0 2.0\n")
    with pytest.raises(InputError, match=r"cols-data-nodes.dat: line \d+: expected 3 columns"):
        read_workbench(pre)
    pre = write_mesh(tmp_path, "num")
    p = Path(pre + "-data-tets.dat")
    p.write_text(p.read_text().replace("0  1  3  4", "0  1  3  x4"))
    with pytest.raises(InputError, match="num-data-tets.dat.*'x4'"):
        read_workbench(pre)
    pre = write_mesh(tmp_path, "empty")
    Path(pre + "-data-tets.dat").write_text("// nothing\n\n")
    with pytest.raises(InputError, match="empty-data-tets.dat: no data lines"):
        read_workbench(pre)


def test_workbench_files_paths():
    f = workbench_files("/a/b/mesh")
    assert str(f["particles"]) == "/a/b/mesh-data-particles.dat"


def test_import_infers_d0_and_records_source():
    spec = import_workbench(prefix("dogbone"))
    w = read_workbench(prefix("dogbone"))
    d_min = float(w.diameters[w.diameters > 0].min())
    assert spec.min_diameter == d_min and 6.0 <= d_min < 6.01
    assert spec.source == f"workbench:{prefix('dogbone')}"
    assert spec.n_facets == 12 * spec.n_tets == 12 * 5542
    assert spec.density == 2.338e-9
    # the fictitious surface diameter 1.1·d0 is used by the tessellation
    np.testing.assert_allclose(spec.tessellation_diameters()[spec.is_surface], 1.1 * d_min)
    s6 = import_workbench(prefix("dogbone"), d0=6.0, density=2.4e-9)
    assert s6.min_diameter == 6.0 and s6.density == 2.4e-9
    assert abs(s6.cells.mass.sum() / (2.4e-9 * s6.facets.volume.sum()) - 1) < 1e-12


def test_import_validates_d0_and_density(tmp_path):
    for bad in (0.0, -6.0, float("nan"), "six"):
        with pytest.raises(InputError, match="d0"):
            import_workbench(prefix("tet-regular"), d0=bad)
    with pytest.raises(InputError, match="density"):
        import_workbench(prefix("tet-regular"), density=0.0)
    pre = write_mesh(tmp_path, "nod0", diam=[0.0] * 5)
    with pytest.raises(InputError, match="nod0-data-particles.dat has no aggregate"):
        import_workbench(pre)
    spec = import_workbench(pre, d0=1.0)  # all surface nodes: 1.1·d0 everywhere
    assert spec.n_tets == 2 and spec.n_particles == 0
