# SPDX-License-Identifier: MIT
"""hcg_fe2.io.xdmf reads back what DOLFINx's XDMFFile wrote: DG0 and P1 values in the order of
the file's own cells and nodes (also on 2 ranks, where the file is written collectively); the
frame-by-frame writer leaves a complete file after every frame, while the run still goes on."""
import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.errors import InputError
from hcg_fe2.io.xdmf import XdmfFieldWriter, read_xdmf_frame, xdmf_times

WORLD = MPI.COMM_WORLD


def _functions(comm):
    from dolfinx import fem, mesh

    msh = mesh.create_box(comm, [np.zeros(3), np.array([3.0, 2.0, 1.0])], [3, 2, 2],
                          mesh.CellType.tetrahedron)
    c = fem.Function(fem.FunctionSpace(msh, ("DG", 0)), name="centroid_x")
    u = fem.Function(fem.VectorFunctionSpace(msh, ("CG", 1)), name="u")
    return msh, c, u


def _set(c, u, t):
    # DG0: t × (x + 2 y + 3 z) at the cell centroid; P1: t × (x, y, z)
    c.interpolate(lambda x: t * (x[0] + 2 * x[1] + 3 * x[2]))
    u.interpolate(lambda x: t * x)


def _write(path, comm):
    """Both frames through DOLFINx's XDMFFile kept open (the file complete only at its close)."""
    from dolfinx.io import XDMFFile

    msh, c, u = _functions(comm)
    with XDMFFile(comm, str(path), "w") as f:
        f.write_mesh(msh)
        for t in (0.5, 1.0):
            _set(c, u, t)
            f.write_function(c, t)
            f.write_function(u, t)


def _check(path):
    assert xdmf_times(path, "centroid_x") == [0.5, 1.0]
    for frame, t in ((0, 0.5), (-1, 1.0)):
        dg = read_xdmf_frame(path, "centroid_x", frame)
        assert dg.center == "Cell" and dg.time == t
        assert dg.values.shape == (dg.cells.shape[0], 1) and dg.cells.shape == (3 * 2 * 2 * 6, 4)
        xc = dg.cell_centroids()
        np.testing.assert_allclose(dg.values[:, 0], t * (xc @ [1.0, 2.0, 3.0]), rtol=0, atol=1e-12)
        p1 = read_xdmf_frame(path, "u", frame)
        assert p1.center == "Node" and p1.values.shape == p1.points.shape == (4 * 3 * 3, 3)
        np.testing.assert_allclose(p1.values, t * p1.points, rtol=0, atol=1e-12)


def test_dg0_and_p1_round_trip(tmp_path):
    path = tmp_path / "f.xdmf"
    _write(path, MPI.COMM_SELF)
    _check(path)


def test_bad_names_are_refused(tmp_path):
    path = tmp_path / "f.xdmf"
    _write(path, MPI.COMM_SELF)
    with pytest.raises(InputError, match="no field 'damage'.*centroid_x"):
        read_xdmf_frame(path, "damage")
    with pytest.raises(InputError, match="frame 2 of 'u' out of range"):
        read_xdmf_frame(path, "u", 2)
    with pytest.raises(InputError, match="does not exist"):
        read_xdmf_frame(tmp_path / "none.xdmf", "u")
    (tmp_path / "f.h5").write_bytes(b"not an HDF5 file")
    with pytest.raises(InputError, match="f.h5: unreadable HDF5 file"):
        read_xdmf_frame(path, "u")


def _writer_frames(path, comm):
    """The frames through XdmfFieldWriter, reading the file back after the first one while the
    writer is still in use (as a plot or a kill between two increments of a run would)."""
    msh, c, u = _functions(comm)
    w = XdmfFieldWriter(comm, path, msh)
    _set(c, u, 0.5)
    w.write([c, u], 0.5)
    comm.barrier()
    if comm.rank == 0:
        f = read_xdmf_frame(path, "centroid_x")
        assert f.time == 0.5 and xdmf_times(path, "u") == [0.5]
        np.testing.assert_allclose(f.values[:, 0], 0.5 * (f.cell_centroids() @ [1.0, 2.0, 3.0]), atol=1e-12)
    comm.barrier()
    _set(c, u, 1.0)
    w.write([c, u], 1.0)
    comm.barrier()


def test_writer_file_complete_after_each_frame(tmp_path):
    path = tmp_path / "w.xdmf"
    _writer_frames(path, MPI.COMM_SELF)
    _check(path)


@pytest.mark.mpi
def test_round_trip_written_on_all_ranks(tmp_path):
    base = WORLD.bcast(str(tmp_path) if WORLD.rank == 0 else None, root=0)
    _write(f"{base}/world.xdmf", WORLD)
    _writer_frames(f"{base}/writer.xdmf", WORLD)
    if WORLD.rank == 0:
        _check(f"{base}/world.xdmf")
        _check(f"{base}/writer.xdmf")
    WORLD.barrier()
