# SPDX-License-Identifier: MIT
"""Failing safely: one clear line and a non-zero exit status, nothing half-written, no hang.

Covers the MPI abort guard (subprocess ``mpirun -n 2`` jobs with a time limit), checkpoints as
one atomic unit and the restart checks, the size guard of ``generate``, the Workbench and HDF5
input checks, run-configuration checks and the CLI conventions (``--debug``, removal of the
output folder a failed run created). The discrete runs use the 4-node ``tet-irregular`` mesh, so
each takes about a second.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from hcg_fe2.cli import main
from hcg_fe2.discrete.run import read_history
from hcg_fe2.io.checkpoint import checkpoint_file, read_checkpoint, write_checkpoint

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "ldpm-benchmarks"
TINY = DATA / "tet-irregular" / "tet-irregular"
PRISM = DATA / "prism100x100x200" / "prism100x100x200"
MPIRUN = shutil.which("mpirun")

TINY_TOML = f"""
title = "tiny compression"
[specimen]
workbench = "{TINY}"
[material]
preset = "A"
[solver]
duration = 2.0e-5
[sets.bottom]
plane = "z"
value = "min"
[sets.top]
plane = "z"
value = "max"
[[bc]]
set = "bottom"
ux = 0.0
uy = 0.0
uz = 0.0
rx = 0.0
ry = 0.0
rz = 0.0
[[bc]]
set = "top"
uz = {{type = "velocity_ramp", velocity = -100.0, ramp_time = 1e-6}}
[output]
every = 10
progress_every = 0
checkpoint_every = 50
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_TOML)
    return path


def cli(capsys, *argv):
    """(exit status, stdout, stderr) of ``hcg-fe2 ARGV`` run in this process."""
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def assert_one_error_line(err: str, *words):
    """The failure is reported as one ``hcg-fe2 ...: error: ...`` line naming ``words``, no traceback."""
    lines = [ln for ln in err.splitlines() if ": error: " in ln]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in err, err


def _env():
    env = dict(os.environ)
    env.update(PYTHONPATH=str(ROOT), MPLBACKEND="Agg", OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".cache" / "numba"))
    return env


def mpirun2(*argv, timeout=120):
    """Run ``mpirun -n 2 python ARGV``; (returncode, stderr, seconds). A hang fails at ``timeout``."""
    t0 = time.monotonic()
    p = subprocess.run([MPIRUN, "--allow-run-as-root", "--oversubscribe", "-n", "2", sys.executable, *map(str, argv)],
                       env=_env(), capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    return p.returncode, p.stdout + p.stderr, time.monotonic() - t0


needs_mpirun = pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed")

# ----------------------------------------------------------------------------------------------
# MPI: an error on one rank ends the job
# ----------------------------------------------------------------------------------------------

RANK1_FAILS = """
import sys, time
from mpi4py import MPI
from hcg_fe2.io.lifecycle import RunLifecycle
original = RunLifecycle.save_checkpoint
def failing(self, stepper):
    if MPI.COMM_WORLD.rank == 1:   # the output folder became unwritable, seen by rank 1 only
        open(sys.argv[1], "w").write(repr(time.time()))
        raise PermissionError(13, "Permission denied", str(self.outdir / "checkpoint"))
    return original(self, stepper)  # rank 0 waits in the gather of the checkpoint
RunLifecycle.save_checkpoint = failing
from hcg_fe2.cli import main
sys.exit(main(sys.argv[2:]))
"""


@needs_mpirun
def test_error_on_one_rank_aborts_the_two_rank_run_within_seconds(tmp_path, tiny):
    script, stamp = tmp_path / "rank1_fails.py", tmp_path / "failed_at"
    script.write_text(RANK1_FAILS)
    rc, text, _ = mpirun2(script, stamp, "run", tiny, "--outdir", tmp_path / "out")
    end = time.time()
    assert rc != 0, text
    assert "[rank 1] hcg-fe2 run: error: PermissionError" in text, text
    assert "Traceback" not in text
    lag = end - float(stamp.read_text())
    assert lag < 10.0, f"job ended {lag:.1f} s after the failure"


UNCAUGHT_IN_SCRIPT = """
from mpi4py import MPI
from hcg_fe2.parallel import install_abort_handler
install_abort_handler()
comm = MPI.COMM_WORLD
comm.barrier()
if comm.rank == 1:
    raise RuntimeError("boom on rank 1")
comm.barrier()                      # rank 0 would wait here forever
"""


@needs_mpirun
def test_uncaught_exception_in_a_script_aborts_the_job(tmp_path):
    script = tmp_path / "uncaught.py"
    script.write_text(UNCAUGHT_IN_SCRIPT)
    rc, text, seconds = mpirun2(script, timeout=60)
    assert rc != 0 and "boom on rank 1" in text and "aborting all 2 ranks" in text, text
    assert seconds < 20.0, seconds


@needs_mpirun
def test_corrupt_checkpoint_under_mpirun_is_one_clean_input_error(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    rc, _, err = cli(capsys, "run", tiny, "--outdir", out, "--max-steps", 60)
    assert rc == 0, err
    ck = checkpoint_file(out)
    data = ck.read_bytes()
    ck.write_bytes(data[: len(data) // 2])             # truncated, e.g. by a full disk
    rc, text, seconds = mpirun2("-m", "hcg_fe2.cli", "run", "--restart", out)
    assert rc == 2, text
    assert text.count("error:") == 1 and f"checkpoint {ck} is unreadable" in text, text
    assert "Traceback" not in text and seconds < 60
    assert out.is_dir(), "a restart never removes the run folder"


# ----------------------------------------------------------------------------------------------
# checkpoints and restarts
# ----------------------------------------------------------------------------------------------

def test_checkpoint_is_one_file_and_a_restart_after_a_killed_write_continues_exactly(tmp_path, tiny, capsys):
    rc, _, err = cli(capsys, "run", tiny, "--outdir", tmp_path / "full")
    assert rc == 0, err
    split = tmp_path / "split"
    rc, _, err = cli(capsys, "run", tiny, "--outdir", split, "--max-steps", 60)
    assert rc == 0, err
    # one file: state and manifest can only change together
    assert sorted(p.name for p in (split / "checkpoint").iterdir()) == ["checkpoint.npz"]
    arrays, manifest = read_checkpoint(split)
    assert manifest["step"] == int(arrays["scalars"][1]) == 50
    assert manifest["history_rows"] == len(manifest["rows"]) == 5      # every 10 steps
    # a kill during the next checkpoint/history write leaves temporary files behind
    stale = [split / "checkpoint" / ".checkpoint.npz.k1ll3d.tmp", split / ".history.csv.k1ll3d.tmp"]
    for p in stale:
        p.write_bytes(b"half-written")
    rc, _, err = cli(capsys, "run", "--restart", split)
    assert rc == 0, err
    assert not any(p.exists() for p in stale)
    a, b = read_history(tmp_path / "full" / "history.csv"), read_history(split / "history.csv")
    assert a.keys() == b.keys() and a["time_s"].size == 12
    for key in a:                                      # serial restarts are bitwise exact
        assert np.array_equal(a[key], b[key]), key


def _split_run(tmp_path, tiny, capsys) -> Path:
    split = tmp_path / "split"
    rc, _, err = cli(capsys, "run", tiny, "--outdir", split, "--max-steps", 60)
    assert rc == 0, err
    return split


def test_inconsistent_or_truncated_checkpoint_is_refused(tmp_path, tiny, capsys):
    split = _split_run(tmp_path, tiny, capsys)
    arrays, manifest = read_checkpoint(split)
    history = (split / "history.csv").read_text()
    write_checkpoint(split, arrays, {**manifest, "step": 100})                 # state of step 50
    rc, _, err = cli(capsys, "run", "--restart", split)
    assert rc == 2
    assert_one_error_line(err, "state of step 50, manifest of step 100", "inconsistent")
    write_checkpoint(split, arrays, {**manifest, "history_rows": 7})
    rc, _, err = cli(capsys, "run", "--restart", split)
    assert rc == 2
    assert_one_error_line(err, "5 history rows", "inconsistent")
    # history rows beyond the state time (a manifest newer than the state) are refused too
    older = {**arrays, "scalars": arrays["scalars"].copy()}
    older["scalars"][0] = 1e-6
    write_checkpoint(split, older, manifest)
    rc, _, err = cli(capsys, "run", "--restart", split)
    assert rc == 2
    assert "history rows go beyond the state time" in err
    ck = checkpoint_file(split)
    ck.write_bytes(ck.read_bytes()[:1000])
    rc, _, err = cli(capsys, "run", "--restart", split)
    assert rc == 2
    assert_one_error_line(err, str(ck), "unreadable")
    assert (split / "history.csv").read_text() == history, "a refused restart writes nothing"


def test_restart_refuses_physics_changing_overrides_unless_forced(tmp_path, tiny, capsys):
    split = _split_run(tmp_path, tiny, capsys)
    for override, key in (("material.tensile_strength=1.0", "material.tensile_strength"),
                          ("bc.1.uz.velocity=-50.0", "bc.1.uz.velocity"),
                          ("material.preset='B'", "material.preset")):
        rc, _, err = cli(capsys, "run", "--restart", split, "--set", override)
        assert rc == 2, override
        assert_one_error_line(err, key, "--force")
    # output and duration may change: the run continues to the new duration
    rc, out, err = cli(capsys, "run", "--restart", split, "--set", "solver.duration=1.0e-5",
                       "--set", "output.every=5", "--max-steps", 70)
    assert rc == 0, err
    assert "steps: 60" in out                      # 1e-5 s / 1.674e-7 s = 60 steps: already there
    rc, out, err = cli(capsys, "run", "--restart", split, "--set", "material.tensile_strength=1.0", "--force",
                       "--max-steps", 70)
    assert rc == 0 and "steps: 70" in out, err


# ----------------------------------------------------------------------------------------------
# generate and import
# ----------------------------------------------------------------------------------------------

def test_generate_refuses_a_huge_specimen_before_any_work(tmp_path, capsys):
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.specimen import MAX_PARTICLES, check_generation_size

    t0 = time.perf_counter()
    rc, _, err = cli(capsys, "generate", "--shape", "prism", "--size", "1e5", "1e5", "1e5", "-o", tmp_path / "x.h5")
    assert rc == 2 and time.perf_counter() - t0 < 5.0
    assert_one_error_line(err, "particles", "--force")
    assert not (tmp_path / "x.h5").exists()
    # the estimate: 1e15 mm³ of the benchmark mix ≈ 7.2e11 particles (156 per 60 mm cube)
    mix = get_mix("benchmark")
    est = check_generation_size(mix, 1e15, 6e10, force=True)
    assert est.particles > 1e5 * MAX_PARTICLES
    rc, _, err = cli(capsys, "generate", "--shape", "periodic", "--size", "2e4", "-o", tmp_path / "r.h5")
    assert rc == 2
    assert_one_error_line(err, "particles", "--force")


@pytest.mark.parametrize("argv, words", [
    (["--size", "a", "b", "c"], "size for shape 'prism' = ['a', 'b', 'c'] must be numbers"),
    (["--shape", "periodic", "--size", "abc"], "--size (box length L) = 'abc' must be a number"),
    (["--size", "100", "100", "inf"], "lz"),
])
def test_generate_refuses_non_numeric_sizes(tmp_path, capsys, argv, words):
    rc, _, err = cli(capsys, "generate", *argv, "-o", tmp_path / "x.h5")
    assert rc == 2
    assert_one_error_line(err, words)


def test_size_estimate_matches_a_generated_specimen():
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import Prism
    from hcg_fe2.geometry.specimen import _surface_area, estimate_generation, generate_specimen

    mix, shape = get_mix("benchmark"), Prism(60.0, 60.0, 60.0)
    spec = generate_specimen(mix, shape, 0)
    est = estimate_generation(mix, shape.volume(), _surface_area(shape))
    surface = int(np.count_nonzero(spec.is_surface))
    # expected Fuller count vs the particles placed just below V_a0; triangulation node density
    assert abs(est.particles / spec.n_particles - 1.0) < 0.15, (est.particles, spec.n_particles)
    assert abs(est.surface_nodes / surface - 1.0) < 0.25, (est.surface_nodes, surface)


def test_generate_periodic_prints_its_summary(tmp_path, capsys):
    out = tmp_path / "rve.h5"
    rc, text, err = cli(capsys, "generate", "--shape", "periodic", "--size", 48, "--seed", 2, "-o", out)
    assert rc == 0, err
    assert "periodic RVE: L = 48 mm" in text and "particles:" in text and "tets:" in text
    rc, text, err = cli(capsys, "info", out)
    assert rc == 0 and '"box_length_mm": 48.0' in text, err


def _copy_workbench(tmp_path, keep_tets=None) -> str:
    pre = tmp_path / "prism"
    for kind in ("nodes", "particles", "tets"):
        shutil.copy(f"{PRISM}-data-{kind}.dat", f"{pre}-data-{kind}.dat")
    if keep_tets is not None:
        lines = Path(f"{pre}-data-tets.dat").read_text().splitlines()
        data = [i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("//")]
        n = keep_tets(len(data))
        Path(f"{pre}-data-tets.dat").write_text("\n".join(lines[: data[n - 1] + 1]) + "\n")
    return str(pre)


@pytest.mark.parametrize("keep, words", [(lambda n: n // 2, "belong to no tet"),
                                         (lambda n: n - 3, "tets are missing")])
def test_import_of_a_truncated_tets_file_is_refused(tmp_path, capsys, keep, words):
    pre = _copy_workbench(tmp_path, keep)
    rc, _, err = cli(capsys, "import-workbench", pre, "-o", tmp_path / "x.h5")
    assert rc == 2
    assert_one_error_line(err, "prism-data-tets.dat", words)
    assert not (tmp_path / "x.h5").exists()


def test_import_refuses_a_d0_inconsistent_with_the_particles(tmp_path, capsys):
    pre = _copy_workbench(tmp_path)
    for d0 in (60, 7, 2):
        rc, _, err = cli(capsys, "import-workbench", pre, "--d0", d0, "-o", tmp_path / "x.h5")
        assert rc == 2, d0
        assert_one_error_line(err, f"d0 = {d0} mm is inconsistent", "smallest aggregate is 6.00164")
    rc, text, err = cli(capsys, "import-workbench", pre, "--d0", 6, "-o", tmp_path / "x.h5")
    assert rc == 0 and "tets: 12637" in text, err


# ----------------------------------------------------------------------------------------------
# HDF5 specimens
# ----------------------------------------------------------------------------------------------

@pytest.fixture
def tiny_h5(tmp_path) -> Path:
    from hcg_fe2.geometry.workbench import import_workbench
    from hcg_fe2.io.hdf5 import save_specimen

    return save_specimen(import_workbench(TINY), tmp_path / "tiny.h5")


def _damage(path: Path, how):
    with h5py.File(path, "r+") as h5:
        how(h5)


def _set_nan(h5):
    a = h5["facets/area"][()]
    a[3] = np.nan
    h5["facets/area"][...] = a


@pytest.mark.parametrize("how, words", [
    (_set_nan, ("dataset /facets/area holds 1 NaN/inf value(s)",)),
    (lambda h5: h5.__delitem__("cells/mass"), ("dataset /cells/mass is missing",)),
    (lambda h5: (h5.__delitem__("nodes/x"), h5.create_dataset("nodes/x", data=np.zeros((4, 2)))),
     ("dataset /nodes/x has shape (4, 2), expected (*, 3)",)),
    (lambda h5: h5["tets"].__setitem__((0, 0), 99), ("dataset /tets holds ids outside [0, 3]",)),
])
def test_info_and_run_refuse_a_damaged_hdf5_file(tmp_path, tiny_h5, tiny, capsys, how, words):
    _damage(tiny_h5, how)
    rc, _, err = cli(capsys, "info", tiny_h5)
    assert rc == 2
    assert_one_error_line(err, str(tiny_h5), *words)
    rc, _, err = cli(capsys, "run", tiny, "--outdir", tmp_path / "o", "--set", f"specimen={{file = '{tiny_h5}'}}")
    assert rc == 2
    assert_one_error_line(err, *words)
    assert not (tmp_path / "o").exists()


def test_truncated_or_foreign_hdf5_is_refused(tmp_path, tiny_h5, capsys):
    data = tiny_h5.read_bytes()
    tiny_h5.write_bytes(data[: len(data) // 3])
    rc, _, err = cli(capsys, "info", tiny_h5)
    assert rc == 2
    assert_one_error_line(err, str(tiny_h5), "not a readable HDF5 file")
    text = tmp_path / "text.h5"
    text.write_text("not hdf5")
    rc, _, err = cli(capsys, "export-vtk", text, "--outdir", tmp_path / "vtk")
    assert rc == 2 and not (tmp_path / "vtk").exists()
    assert_one_error_line(err, str(text))


# ----------------------------------------------------------------------------------------------
# run configurations and the command line
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("override, words", [
    ("solver.duration=inf", ("solver.duration = inf must be finite",)),
    ("solver.duration='abc'", ("solver.duration = 'abc'",)),
    ("solver.time_step=1e-6", ("solver.time_step = 1.0000e-06 s exceeds the stability bound 1.8603e-07 s",)),
    ("solver.mass_scaling=1e6", ("Δt = 1.6742e-04 s (mass_scaling = 1e+06) is not shorter than solver.duration",)),
    ("sets.top.value=foo", ("sets.top.value = 'foo'",)),
    ("sets.top.tolerance=-1", ("sets.top.tolerance",)),
    ("bc.1.uz.velocity='fast'", ("velocity = 'fast' must be a finite number",)),
    ("bc.0.ux=nan", ("must be finite",)),
    ("output.every=2.5", ("output.every",)),
])
def test_bad_run_configs_end_in_one_line_and_leave_nothing(tmp_path, tiny, capsys, override, words):
    out = tmp_path / "o"
    rc, _, err = cli(capsys, "run", tiny, "--outdir", out, "--set", override)
    assert rc == 2
    assert_one_error_line(err, *words)
    assert not out.exists(), "the failed run removes the folder it created"


@pytest.mark.parametrize("argv, words", [
    (["run", "{tiny}", "--outdir", "{tmp}/o", "--max-steps", "-5"], "--max-steps: '-5' must be an integer >= 0"),
    (["--log-level", "FOO", "info", "x.h5"], "--log-level: invalid choice: 'FOO'"),
    (["fe2", "x.toml", "--outdir", "{tmp}/o", "--max-steps", "-1"], "--max-steps"),
])
def test_bad_arguments_exit_2(tmp_path, tiny, capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        main([a.format(tiny=tiny, tmp=tmp_path) for a in argv])
    assert exc.value.code == 2
    assert words in capsys.readouterr().err


def test_toml_syntax_error_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[solver\nduration = 1\n")
    rc, _, err = cli(capsys, "run", bad, "--outdir", tmp_path / "o")
    assert rc == 2
    assert_one_error_line(err, f"configuration file {str(bad)!r}")
    rc, _, err = cli(capsys, "rve", tmp_path / "none.toml", "--outdir", tmp_path / "o")
    assert rc == 2 and not (tmp_path / "o").exists()
    assert_one_error_line(err, "none.toml", "does not exist")


def test_outdir_that_is_a_file_or_not_writable(tmp_path, tiny, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    rc, _, err = cli(capsys, "run", tiny, "--outdir", a_file)
    assert rc == 2 and a_file.read_text() == "x"
    assert_one_error_line(err, "--outdir", "is a file")
    rc, _, err = cli(capsys, "run", tiny, "--outdir", a_file / "sub")
    assert rc == 2
    assert_one_error_line(err, "is a file, not a folder")
    rc, _, err = cli(capsys, "export-vtk", "x.h5", "--outdir", a_file)
    assert rc == 2
    locked = Path("/proc/1")
    if locked.is_dir() and not os.access(locked, os.W_OK):
        rc, _, err = cli(capsys, "run", tiny, "--outdir", locked / "hcg_out")
        assert rc == 2
        assert_one_error_line(err, "/proc/1 is not writable")


def test_failure_mid_run_removes_only_a_folder_the_run_created(tmp_path, tiny, capsys, monkeypatch):
    from hcg_fe2.io.lifecycle import RunLifecycle

    def unwritable(self, stepper):
        raise PermissionError(13, "Permission denied", str(self.outdir / "checkpoint"))

    monkeypatch.setattr(RunLifecycle, "save_checkpoint", unwritable)
    out = tmp_path / "new"
    rc, _, err = cli(capsys, "run", tiny, "--outdir", out)
    assert rc == 1
    assert_one_error_line(err, "PermissionError", "Permission denied", str(out / "checkpoint"))
    assert not out.exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    rc, _, err = cli(capsys, "--debug", "run", tiny, "--outdir", mine)
    assert rc == 1 and "Traceback" in err, "--debug shows the traceback"
    assert (mine / "notes.txt").read_text() == "keep", "a folder the run did not create is kept"


def test_rve_path_whose_increments_all_fail_exits_1(tmp_path, capsys):
    out = tmp_path / "rve"
    rc, _, err = cli(capsys, "rve", ROOT / "demos" / "configs" / "rve_uniaxial_tension.toml", "--outdir", out,
                     "--set", "rve.box_length=48", "--set", "path.increments=1", "--set", "path.max_strain=0.01",
                     "--set", "path.max_cuts=0", "--set", "rve.solver.max_iterations=1",
                     "--set", "rve.solver.max_cuts=0")
    assert rc == 1
    assert_one_error_line(err, "RunError: no increment of the uniaxial_tension path converged")
    assert not out.exists()


@needs_mpirun
def test_a_test_failing_on_one_rank_aborts_the_mpi_test_job(tmp_path):
    """tests/conftest.py: under mpirun a failure on rank 0 (the other rank waiting in a barrier)
    ends the job with a non-zero status and the failure report instead of hanging."""
    case = tmp_path / "test_one_rank_fails.py"
    case.write_text("from mpi4py import MPI\n\n"
                    "def test_fails_on_rank0():\n"
                    "    if MPI.COMM_WORLD.rank == 0:\n"
                    "        assert False, 'deliberate failure on rank 0'\n"
                    "    MPI.COMM_WORLD.barrier()\n\n"
                    "def test_after():\n"
                    "    MPI.COMM_WORLD.barrier()\n")
    rc, text, seconds = mpirun2("-m", "mpi4py", "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "tests.conftest",
                                "--rootdir", tmp_path, str(case), timeout=90)
    assert rc != 0
    assert "deliberate failure on rank 0" in text and "aborting the job" in text
    assert seconds < 60.0
