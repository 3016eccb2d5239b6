# SPDX-License-Identifier: MIT
"""The run lifecycle (hcg_fe2.io.lifecycle) with a toy step: config resolution, history,
run.json, checkpoint round trip and restart checks, progress line."""
from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from hcg_fe2.config import ANY, Gone
from hcg_fe2.errors import InputError
from hcg_fe2.io.checkpoint import read_checkpoint, write_checkpoint
from hcg_fe2.io.lifecycle import STOP_FILE, History, Progress, resolve_config, RunLifecycle


class Toy:
    """x_{k+1} = 0.5·x_k + 1 (a contraction: a restart from a wrong state would show)."""

    checkpoint_arrays_required = ("x",)
    checkpoint_keys_required = ("x0",)

    def __init__(self, n: int, x0: float = 3.0, fail_at: int | None = None):
        self.n, self.x0, self.fail_at = n, x0, fail_at
        self.x, self.k = x0, 0
        self.stop_after = None
        self.history = History(["step", "x"], "toy history; x dimensionless")
        self.lc = None

    @property
    def steps_done(self) -> int:
        return self.k

    def finished(self) -> bool:
        return self.k >= self.n

    def advance(self):
        if self.fail_at is not None and self.k + 1 == self.fail_at:
            return f"no converged step {self.fail_at}"
        self.x = 0.5 * self.x + 1.0
        self.k += 1
        self.lc.step_done(self.k, [self.k, self.x], text=lambda: f"x = {self.x:.4f}")
        if self.k == self.stop_after:      # a user creating the stop file during step k
            (self.lc.outdir / STOP_FILE).write_text("")
        return None

    def checkpoint_state(self):
        return {"x": np.array([self.x])}, {"x0": self.x0}

    def check_checkpoint(self, arrays, manifest, path):
        if manifest["x0"] != self.x0:
            raise InputError(f"checkpoint {path} starts from x0 = {manifest['x0']}, this run from {self.x0}")

    def restore_checkpoint(self, arrays, manifest):
        self.x, self.k = float(arrays["x"][0]), int(manifest["step"])


def _run(outdir, n=7, restart=False, max_steps=None, every=2, x0=3.0, fail_at=None, stop_after=None,
         progress_every=1):
    toy = Toy(n, x0, fail_at)
    toy.stop_after = stop_after
    lc = RunLifecycle("toy", {"n": n}, outdir, history=toy.history, checkpoint_every=every,
                      progress=Progress(n, progress_every, "step"))
    toy.lc = lc
    outcome = lc.run(toy, restart=restart, max_steps=max_steps)
    lc.write_run_json({"final_x": toy.x}, outcome=outcome, seeds={"toy": 0})
    return outcome, toy


def test_history_run_json_and_restart_round_trip(tmp_path):
    full, toy = _run(tmp_path / "full")
    assert full.completed and full.steps == 7
    # x_k = 2 + (x0 - 2)/2^k exactly in binary floating point for these k
    assert toy.x == 2.0 + 1.0 / 2 ** 7
    h = History.read(tmp_path / "full" / "history.csv")
    assert list(h) == ["step", "x"] and np.array_equal(h["step"], np.arange(1, 8))
    info = json.loads((tmp_path / "full" / "run.json").read_text())
    for key in ("command", "config", "status", "reason", "seeds", "wall_time_s", "versions", "final_x"):
        assert key in info, key
    assert info["command"] == "toy" and info["status"] == "completed" and info["seeds"] == {"toy": 0}
    # interrupted at 3 (checkpoints at 2 and a last one at 3), then restarted
    part, _ = _run(tmp_path / "rs", max_steps=3)
    assert part.status == "interrupted" and part.steps == 3
    arrays, manifest = read_checkpoint(tmp_path / "rs")
    assert manifest["step"] == 3 and manifest["history_rows"] == 3 and manifest["kind"] == "toy"
    assert arrays["x"][0] == 2.0 + 1.0 / 2 ** 3
    rest, toy2 = _run(tmp_path / "rs", restart=True)
    assert rest.completed and rest.steps == 7
    assert (tmp_path / "rs" / "history.csv").read_text() == (tmp_path / "full" / "history.csv").read_text()


def test_stop_file_ends_the_run_with_a_checkpoint_and_restart_is_exact(tmp_path):
    full, _ = _run(tmp_path / "full")
    # the stop file appears during step 3: the run ends after it (no checkpoint due at 3 with
    # every = 2, so the one at the end is written), the file is removed, the restart continues
    part, toy = _run(tmp_path / "s", stop_after=3)
    assert part.status == "interrupted" and part.steps == 3 and toy.x == 2.0 + 1.0 / 2 ** 3
    assert "stop file" in part.reason and not (tmp_path / "s" / STOP_FILE).exists()
    assert json.loads((tmp_path / "s" / "run.json").read_text())["status"] == "interrupted"
    assert read_checkpoint(tmp_path / "s")[1]["step"] == 3
    rest, _ = _run(tmp_path / "s", restart=True)
    assert rest.completed and rest.steps == 7
    assert (tmp_path / "s" / "history.csv").read_text() == (tmp_path / "full" / "history.csv").read_text()
    # with a progress line every 3 steps the file is looked for after steps 3, 6: created during
    # step 1, it ends the run after step 3
    part, toy = _run(tmp_path / "p", stop_after=1, progress_every=3)
    assert part.status == "interrupted" and part.steps == 3 and not (tmp_path / "p" / STOP_FILE).exists()


def test_a_failing_step_stops_the_run_with_its_reason(tmp_path):
    out, _ = _run(tmp_path / "f", fail_at=4, every=0)
    assert out.status == "stopped" and out.steps == 3 and "no converged step 4" in out.reason
    info = json.loads((tmp_path / "f" / "run.json").read_text())
    assert info["status"] == "stopped" and info["reason"] == out.reason
    assert len(History.read(tmp_path / "f" / "history.csv")["step"]) == 3


def test_restart_refuses_inconsistent_checkpoints(tmp_path):
    _run(tmp_path / "a", max_steps=4)
    with pytest.raises(InputError, match="x0 = 3.0, this run from 5.0"):
        _run(tmp_path / "a", restart=True, x0=5.0)
    arrays, manifest = read_checkpoint(tmp_path / "a")
    write_checkpoint(tmp_path / "a", arrays, {**manifest, "kind": "fe2"})
    with pytest.raises(InputError, match="of a 'fe2' run, not of hcg-fe2 toy"):
        _run(tmp_path / "a", restart=True)
    write_checkpoint(tmp_path / "a", arrays, {**manifest, "history_rows": 2})
    with pytest.raises(InputError, match="4 history rows, the manifest says 2"):
        _run(tmp_path / "a", restart=True)
    write_checkpoint(tmp_path / "a", arrays, {**manifest, "rows": [[1, 2.0, 3.0]] * 4})
    with pytest.raises(InputError, match="another width"):
        _run(tmp_path / "a", restart=True)
    with pytest.raises(InputError, match="max-steps"):
        _run(tmp_path / "b", max_steps=-1)


def test_resolve_config_order_and_removed_keys(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[a]\nx = 1\n")
    seen = []
    schema = {"a": {"x": ANY}, "old": Gone("[old] is gone: put x in [a]")}
    cfg = resolve_config(p, ["a.x=2"], schema=schema, validate=lambda c: seen.append(c["a"]["x"]))
    assert cfg == {"a": {"x": 2}} and seen == [2], "the validation hook sees the overridden value"
    with pytest.raises(InputError, match=r"^\[old\] is gone: put x in \[a\]$"):
        resolve_config(p, ["old.x=1"], schema=schema)
    with pytest.raises(InputError, match="unknown key 'y' in a; allowed: x$"):
        resolve_config(p, ["a.y=1"], schema=schema)
    with pytest.raises(InputError, match="allowed: a$"):
        resolve_config(p, ["b=1"], schema=schema)  # a removed key is not offered as allowed


def test_progress_line(caplog):
    logger = logging.getLogger("tests.progress")    # propagates to caplog (the package logger may not)
    p = Progress(total=10, every=5, unit="increment", start=2, logger=logger)
    p.t0 -= 4.0                                    # 4 s for increments 3..6
    line = p.line(6, "λ = 0.6")
    assert line.startswith("increment 6/10  λ = 0.6  ")
    rate = float(line.split("  ")[2].split()[0])
    assert rate == pytest.approx(1.0, rel=0.01)     # 4 increments in 4 s
    assert line.endswith("ETA 4 s")                 # 4 left at 1/s
    assert p.line(6, fraction=0.8).endswith("ETA 1 s")   # 0.2 → 0.8 of the work in 4 s: 0.2 left in 1.3 s
    assert p.line(6, fraction=0.8).startswith("increment 6 (80.0 % of the work)  ")
    # a restart after cut-backs: 15 of 18 planned increments done, but only 40 % of the load path;
    # 100 s for the next 5 % leave 1100 s (the planned count would give 15/18 = 83 % and no ETA)
    q = Progress(total=18, every=1, unit="increment", logger=logger)
    q.restart(15, fraction=0.40)
    q.t0 -= 100.0
    assert q.line(16, fraction=0.45).endswith("ETA 1100 s")
    q.restart(15)
    assert q.line(16, fraction=0.45).endswith("ETA unknown")
    with caplog.at_level(logging.INFO, logger="tests.progress"):
        p.report(4, "not due")
        p.report(5, lambda: "due")
        p.report(10, "last")
    assert [r.getMessage().split("  ")[1] for r in caplog.records] == ["due", "last"]
