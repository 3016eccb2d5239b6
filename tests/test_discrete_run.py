# SPDX-License-Identifier: MIT
"""Discrete runs as a user runs them: configs, energy balance, restart, partition independence.

The MPI-marked tests also run under ``mpirun -n 2``: there the 2-rank history is compared with
a 1-rank (COMM_SELF) run of the same configuration on rank 0.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.discrete.run import read_history, resolve_config, run
from hcg_fe2.errors import InputError

DATA = Path(__file__).parent / "data" / "ldpm-benchmarks"


def small_compression_config(specimen_file: str) -> dict:
    """Unconfined compression of a small generated prism, loaded fast (nonlinear facets)."""
    return {
        "title": "small compression",
        "specimen": {"file": specimen_file},
        "material": {"preset": "A"},
        "solver": {"duration": 2.0e-4, "time_step_factor": 0.9},
        "sets": {"bottom": {"plane": "z", "value": "min"}, "top": {"plane": "z", "value": "max"}},
        "bc": [{"set": "bottom", "ux": 0.0, "uy": 0.0, "uz": 0.0, "rx": 0.0, "ry": 0.0, "rz": 0.0},
               {"set": "top", "ux": 0.0, "uy": 0.0, "rx": 0.0, "ry": 0.0, "rz": 0.0,
                "uz": {"type": "velocity_ramp", "velocity": -2000.0, "ramp_time": 5.0e-5}}],
        "output": {"every": 10, "progress_every": 0, "fields_every": 0},
    }


@pytest.fixture(scope="module")
def specimen_file(tmp_path_factory):
    comm = MPI.COMM_WORLD
    path = None
    if comm.rank == 0:
        from hcg_fe2.geometry.mix import get_mix
        from hcg_fe2.geometry.shapes import Prism
        from hcg_fe2.geometry.specimen import generate_specimen
        from hcg_fe2.io.hdf5 import save_specimen

        path = str(tmp_path_factory.mktemp("spec") / "prism.h5")
        save_specimen(generate_specimen(get_mix("benchmark"), Prism(60.0, 60.0, 60.0), 0), path)
    return comm.bcast(path, root=0)


def _shared_dir(tmp_path):
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path) if MPI.COMM_WORLD.rank == 0 else None, root=0))


@pytest.mark.mpi
def test_one_rank_and_two_ranks_give_the_same_reactions(specimen_file, tmp_path):
    comm = MPI.COMM_WORLD
    out = _shared_dir(tmp_path)
    cfg = resolve_config(config=small_compression_config(specimen_file))
    with_fields = copy.deepcopy(cfg)
    with_fields["output"]["fields_every"] = 250
    run(with_fields, out / "world", comm)
    if comm.rank == 0:
        run(copy.deepcopy(cfg), out / "self", MPI.COMM_SELF)
        _check_field_files(out / "world")
        a = read_history(out / "world" / "history.csv")
        b = read_history(out / "self" / "history.csv")
        force = a["top.Fz_N"]
        assert np.abs(force).max() > 1.0, "the test must load the specimen"
        scale = np.abs(force).max()
        for key in ("top.Fz_N", "bottom.Fz_N", "top.uz_mm", "internal_work_Nmm", "kinetic_energy_Nmm"):
            assert np.allclose(a[key], b[key], rtol=0, atol=1e-10 * max(np.abs(b[key]).max(), 1e-300)), key
        assert np.abs(a["top.Fx_N"] - b["top.Fx_N"]).max() <= 1e-10 * scale
    comm.barrier()


def _check_field_files(folder: Path) -> None:
    """XDMF (displacement, rotation) and facet VTU frames (crack opening, damage) are readable."""
    import xml.etree.ElementTree as ET

    xdmf = ET.parse(folder / "fields.xdmf").getroot()
    names = {g.get("Name") for g in xdmf.iter("Grid")}
    assert {"displacement_mm", "rotation_rad"} <= names, names
    frames = ET.parse(folder / "facets.pvd").getroot().findall(".//DataSet")
    assert len(frames) >= 2
    vtu = ET.parse(folder / frames[-1].get("file")).getroot()
    arrays = {a.get("Name") for a in vtu.iter("DataArray")}
    assert {"crack_opening_mm", "damage", "stress_MPa", "dissipated_energy_Nmm"} <= arrays, arrays


@pytest.mark.mpi
def test_restart_gives_the_uninterrupted_history(specimen_file, tmp_path):
    comm = MPI.COMM_WORLD
    out = _shared_dir(tmp_path)
    base = small_compression_config(specimen_file)
    base["output"].update(checkpoint_every=200, fields_every=100)
    cfg = resolve_config(config=base)
    full = run(cfg, out / "full", comm)
    # stopped at step 250, 50 steps after its last checkpoint (and with a frame at 250, written at
    # the stop): the restart goes on from step 200
    run(cfg, out / "split", comm, max_steps=250)
    resumed = run(cfg, out / "split", comm, restart=True)
    assert resumed.steps == full.steps
    if comm.rank == 0:
        # the frames before the restart are kept: the facet series is the uninterrupted one, the
        # XDMF frames are in fields.xdmf up to the restart time and in fields_restart1.xdmf after
        import xml.etree.ElementTree as ET

        from hcg_fe2.io.xdmf import xdmf_times

        def pvd(folder):
            return [(d.get("timestep"), d.get("file")) for d in ET.parse(folder / "facets.pvd").getroot().iter("DataSet")]

        assert pvd(out / "split") == pvd(out / "full") and len(pvd(out / "full")) >= 3
        t_full = xdmf_times(out / "full" / "fields.xdmf", "displacement_mm")
        t_restart = xdmf_times(out / "split" / "fields_restart1.xdmf", "displacement_mm")
        t_first = xdmf_times(out / "split" / "fields.xdmf", "displacement_mm")   # up to the stop (250)
        n = len(t_full) - len(t_restart)
        assert 1 <= n < len(t_full) and np.allclose(t_restart, t_full[n:], rtol=1e-12, atol=0)
        assert np.allclose(t_first[:n], t_full[:n], rtol=1e-12, atol=0) and t_first[n] < t_restart[0]
        a = read_history(out / "full" / "history.csv")
        b = read_history(out / "split" / "history.csv")
        assert a.keys() == b.keys()
        # DOLFINx re-partitions on restart (its partitioner is not reproducible between calls),
        # so under MPI the continued history agrees to round-off; serially it is bitwise equal
        for key in a:
            if comm.size == 1:
                assert np.array_equal(a[key], b[key]), key
            else:
                assert np.allclose(a[key], b[key], rtol=0, atol=1e-10 * max(np.abs(a[key]).max(), 1e-300)), key
    comm.barrier()


def test_energy_balance_of_a_damaging_compression(specimen_file, tmp_path):
    summary = run(resolve_config(config=small_compression_config(specimen_file)), tmp_path / "r", MPI.COMM_SELF)
    h = read_history(tmp_path / "r" / "history.csv")
    assert h["dissipated_energy_Nmm"][-1] > 0.0, "the load must damage facets"
    assert h["external_work_Nmm"][-1] > 0
    # central-difference energy balance (no damping): W_ext = W_int + K to well below 1 %
    assert summary.energy_error < 1e-2, summary.energy_error
    for name in ("history.csv", "run.json", "load_displacement.png"):
        assert (tmp_path / "r" / name).is_file()


@pytest.mark.parametrize("change, word", [
    (lambda c: c.update(unknown_section={}), "unknown key 'unknown_section'"),
    (lambda c: c["solver"].update(time_step_factr=0.5), "time_step_factr"),
    (lambda c: c.pop("bc"), "bc"),
    (lambda c: c.update(bc=[]), "boundary conditions"),
    (lambda c: c["solver"].update(time_step_factor=-0.5), "time_step_factor"),
    (lambda c: c["material"].update(preset="Z"), "Z"),
    (lambda c: c["material"].update(tensile_strength=-1.0), "tensile_strength"),
    (lambda c: c["bc"][0].update(set="nowhere"), "nowhere"),
    (lambda c: c["bc"][0].update(uq=0.0), "uq"),
    (lambda c: c["solver"].pop("duration"), "duration"),
    (lambda c: c.update(specimen={"file": "missing.h5"}), "missing.h5"),
])
def test_bad_configs_are_refused_before_the_run(change, word):
    cfg = small_compression_config(str(DATA / "tet-regular" / "x.h5"))
    cfg["specimen"] = {"workbench": str(DATA / "prism100x100x200" / "prism100x100x200"), "d0": 6.0}
    change(cfg)
    with pytest.raises(InputError, match=word):
        resolve_config(config=cfg)


def test_override_syntax():
    from hcg_fe2.config import apply_overrides

    cfg = {"solver": {"duration": 1.0}, "bc": [{"set": "a", "uz": {"velocity": 1.0}}]}
    out = apply_overrides(cfg, ["solver.duration=2e-3", "bc.0.uz.velocity=-5", "specimen.file=x.h5"])
    assert out["solver"]["duration"] == 2e-3 and out["bc"][0]["uz"]["velocity"] == -5
    assert out["specimen"]["file"] == "x.h5" and cfg["solver"]["duration"] == 1.0
    with pytest.raises(InputError, match="key=value"):
        apply_overrides(cfg, ["solver.duration"])
