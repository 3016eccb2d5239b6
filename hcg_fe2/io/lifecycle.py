# SPDX-License-Identifier: MIT
"""The run lifecycle shared by ``hcg-fe2 run``, ``rve``, ``fe2`` and ``cg-calibrate``.

One implementation of what every run command does around its numerics:

* **configuration** — :func:`resolve_config`: load the TOML file, apply the ``--set``
  overrides, check the schema (unknown keys and keys that are gone are refused), run the
  command's validation hook; no heavy work;
* **run folder** — :func:`prepare_run_folder`: ``--outdir`` checks, ``config.resolved.json``,
  ``--restart DIR`` with its consistency checks and ``--force``;
* **progress** — :class:`Progress`: one log line on rank 0 with the rate and the ETA;
* **history** — :class:`History`: named columns, rows, written atomically as ``history.csv``
  (or the command's file name) by rank 0;
* **run.json** — :meth:`RunLifecycle.write_run_json`: resolved configuration, command,
  status, seeds, wall time, versions and the command's own entries;
* **checkpoints** — :meth:`RunLifecycle.save_checkpoint` / :meth:`RunLifecycle.load_checkpoint`:
  one atomic file through :mod:`hcg_fe2.io.checkpoint` holding the command's state and the
  history rows, read with one collective verdict (rank 0 checks, every rank gets the answer);
* **the loop** — :meth:`RunLifecycle.run`: restart, advance one step at a time up to
  ``--max-steps`` or until a file ``STOP`` appears in the run folder, checkpoint every
  ``checkpoint_every`` steps and at the end.

A command supplies its schema and validation (to :func:`resolve_config`), and for the loop a
*stepper* object (see :meth:`RunLifecycle.run`): its history, its ``advance()`` and its state
for checkpoints. Under MPI every method documented as collective must be called on every rank;
files are written by rank 0.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

from hcg_fe2.config import apply_overrides, check_schema, load_toml
from hcg_fe2.errors import InputError
from hcg_fe2.io.checkpoint import (CHECKPOINT_FOLDER, checkpoint_file, has_checkpoint, json_default,
                                   read_checked_collectively, read_checkpoint, remove_stale_temporaries,
                                   write_checkpoint)
from hcg_fe2.io.results import read_history_csv, versions, write_history_csv, write_json

log = logging.getLogger(__name__)

#: A file of this name in the run folder ends the run, as ``--max-steps`` would (status
#: "interrupted"): history, run.json, fields and, where the command checkpoints at the end, a
#: checkpoint are written; ``--restart`` continues. It is removed. It is looked for after every
#: step whose progress line is due (every step when the progress is reported every step).
STOP_FILE = "STOP"

__all__ = ["resolve_config", "prepare_run_folder", "check_output_folder", "config_changes",
           "RESTART_ALLOWED_CHANGES", "Progress", "History", "RunLifecycle", "RunOutcome", "check_max_steps",
           "STOP_FILE"]


# ----------------------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------------------

def resolve_config(path=None, overrides=None, config: dict | None = None, *, schema, validate=None) -> dict:
    """Load → ``--set`` overrides → schema check → validation hook (no heavy work).

    Args:
        path: TOML file (ignored when ``config`` is given).
        overrides: ``key.sub=value`` strings (``--set``).
        config: an already loaded configuration (e.g. the saved one of a restart).
        schema: the command's schema (``hcg_fe2.config`` conventions, ``Gone`` for removed keys).
        validate: ``validate(cfg)`` of the command: raises InputError on a bad value and may
            fill in defaults in place.

    Returns:
        The resolved configuration dict.
    """
    cfg = load_toml(path) if config is None else config
    cfg = apply_overrides(cfg, overrides)
    check_schema(cfg, schema)
    if validate is not None:
        validate(cfg)
    return cfg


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


def prepare_run_folder(args, resolve, command: str, comm=None):
    """Configuration and output folder of a ``hcg-fe2 COMMAND`` call with ``--restart`` support.

    A new run resolves ``args.config`` with the ``--set`` overrides and saves the result as
    ``DIR/config.resolved.json`` (rank 0, atomically); ``--restart DIR`` re-uses that file (or
    ``args.config`` if given), requires ``DIR/checkpoint/checkpoint.npz``, removes temporary files
    left by a killed write, and refuses overrides that change the physics — anything but
    :data:`RESTART_ALLOWED_CHANGES` — unless ``args.force``. Everything is checked before any
    work starts.

    Args:
        args: parsed arguments with ``config``, ``outdir``, ``set`` and (optionally) ``restart``, ``force``.
        resolve: ``(path=None, overrides=None, config=None) -> dict`` of the command.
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
            cfg = resolve(config=previous, overrides=args.set)
        else:
            cfg = resolve(args.config, args.set)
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
    cfg = resolve(args.config, args.set)
    if comm is None or comm.rank == 0:
        outdir.mkdir(parents=True, exist_ok=True)
        write_json(outdir / "config.resolved.json", cfg)
    if comm is not None:
        comm.barrier()
    return outdir, cfg


# ----------------------------------------------------------------------------------------------
# progress and history
# ----------------------------------------------------------------------------------------------

class Progress:
    """Progress lines on rank 0: ``UNIT k/N  TEXT  R UNITs/s  ETA T s``.

    Args:
        total: planned number of steps N (the ETA assumes the current rate).
        every: report every this many steps (and at the last); 0: never.
        unit: what a step is ("step", "increment", "evaluation").
        start: steps already done (a restart): the rate counts only this process's steps.
        root: this process reports (rank 0).
        logger: where the lines go.
    """

    def __init__(self, total: int, every: int, unit: str = "step", start: int = 0, root: bool = True,
                 logger=None):
        self.total, self.every, self.unit, self.root = int(total), int(every), unit, root
        self.restart(start)
        self.log = logger or log

    def restart(self, start: int, fraction: float | None = None) -> None:
        """Count the rate from ``start`` steps, now; ``fraction`` (0..1): the work done by then,
        when the steps are not of equal size (default ``start / total``)."""
        self.start, self.t0 = int(start), time.perf_counter()
        self.f0 = None if fraction is None else float(fraction)

    def due(self, k: int) -> bool:
        """True if step ``k`` is reported."""
        return bool(self.every) and (k % self.every == 0 or k == self.total)

    def rate(self, k: int) -> float:
        """Steps per second since :meth:`restart`."""
        return (k - self.start) / max(time.perf_counter() - self.t0, 1e-9)

    def line(self, k: int, text: str = "", fraction: float | None = None) -> str:
        """The progress line of step ``k``; ``fraction`` (0..1) of the work done, if the steps are
        not of equal size (default ``k / total``), sets the ETA and is shown instead of ``k/N``
        (cut-backs make N only a plan)."""
        rate = self.rate(k)
        elapsed = time.perf_counter() - self.t0
        middle = f"  {text}" if text else ""
        if fraction is None:
            eta = (self.total - k) / max(rate, 1e-9)
            return f"{self.unit} {k}/{self.total}{middle}  {rate:.3g} {self.unit}s/s  ETA {max(eta, 0.0):.0f} s"
        f0 = self.f0 if self.f0 is not None else self.start / max(self.total, 1)
        done = fraction - f0
        eta = f"{elapsed * (1.0 - fraction) / done:.0f} s" if done > 0 else "unknown"
        return (f"{self.unit} {k} ({100 * fraction:.1f} % of the work){middle}  {rate:.3g} {self.unit}s/s  "
                f"ETA {eta}")

    def report(self, k: int, text=None, fraction: float | None = None, force: bool = False) -> None:
        """Log the line of step ``k`` if it is due (or ``force``); ``text`` may be a callable
        (evaluated only when the line is written)."""
        if self.root and (force or self.due(k)):
            self.log.info("%s", self.line(k, text() if callable(text) else (text or ""), fraction))


class History:
    """Rows of named columns, written atomically as a CSV file (by rank 0).

    Args:
        columns: header row.
        comment: first line of the file (without ``#``): what it is and its units.
        filename: file name in the run folder.
    """

    def __init__(self, columns, comment: str, filename: str = "history.csv"):
        self.columns, self.comment, self.filename = list(columns), comment, filename
        self.rows: list = []

    def __len__(self) -> int:
        return len(self.rows)

    def append(self, row) -> list:
        """Add one row (as many values as columns); returns it."""
        row = list(row)
        if len(row) != len(self.columns):
            raise ValueError(f"history row of {len(row)} values for {len(self.columns)} columns")
        self.rows.append(row)
        return row

    def column(self, name: str) -> list:
        """The values of one column."""
        i = self.columns.index(name)
        return [r[i] for r in self.rows]

    def write(self, outdir, trailer: str | None = None) -> Path:
        """Write ``outdir/filename`` atomically (call on one rank)."""
        path = Path(outdir) / self.filename
        write_history_csv(path, self.comment, self.columns, self.rows, trailer)
        return path

    @staticmethod
    def read(path) -> dict:
        """{column: array} of a history file (numeric columns as float)."""
        return read_history_csv(path)


# ----------------------------------------------------------------------------------------------
# the lifecycle of one run
# ----------------------------------------------------------------------------------------------

def check_max_steps(max_steps) -> None:
    """Refuse a ``--max-steps`` that is not None or an integer >= 0 (before any work)."""
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 0):
        raise InputError(f"--max-steps = {max_steps!r} must be an integer >= 0")


@dataclass
class RunOutcome:
    """How a run ended.

    Attributes:
        status: ``"completed"``; ``"interrupted"`` (``--max-steps`` reached); ``"stopped"`` (the
            step failed, e.g. no converged increment: ``reason`` says why).
        reason: empty when completed.
        steps: steps done in total (a restart included).
    """

    status: str
    reason: str
    steps: int

    @property
    def completed(self) -> bool:
        return self.status == "completed"


class RunLifecycle:
    """History, run.json, progress and checkpoints of one run in ``outdir``.

    Args:
        command: subcommand name (``run``, ``rve``, ``fe2``, ``cg-calibrate``), in run.json.
        cfg: the resolved configuration.
        outdir: run folder (created by rank 0).
        comm: MPI communicator, or None for a serial command.
        history: the run's :class:`History`.
        checkpoint_every: steps between checkpoints (0: none).
        checkpoint_at_end: with ``checkpoint_every``, also checkpoint the last state when
            :meth:`run` ends (FE²: a run stopped by a failed increment can be continued with
            other settings); without it the last periodic checkpoint stands, as after a kill.
        progress: a :class:`Progress` or None.
        kind: the checkpoint's ``kind`` (default: ``command``); a restart refuses another kind.
    """

    def __init__(self, command: str, cfg: dict, outdir, comm=None, *, history: History | None = None,
                 checkpoint_every: int = 0, checkpoint_at_end: bool = True, progress: Progress | None = None,
                 kind: str | None = None):
        self.command, self.cfg, self.outdir, self.comm = command, cfg, Path(outdir), comm
        self.history = history
        self.checkpoint_every = int(checkpoint_every)
        self.checkpoint_at_end = bool(checkpoint_at_end)
        self.kind = kind or command
        self.progress = progress
        self.t_start = time.perf_counter()
        self._max_steps, self._interruption = None, None   # set by run()
        if self.root:
            self.outdir.mkdir(parents=True, exist_ok=True)
        self.barrier()

    @property
    def root(self) -> bool:
        """True on the process that writes the files (rank 0)."""
        return self.comm is None or self.comm.rank == 0

    def barrier(self) -> None:
        if self.comm is not None:
            self.comm.barrier()

    @property
    def wall_time(self) -> float:
        """Seconds since the lifecycle was created (this process)."""
        return time.perf_counter() - self.t_start

    # ------------------------------------------------------------------ history
    def record(self, row) -> list:
        """Append one history row (every rank keeps the rows; rank 0 writes them)."""
        return self.history.append(row)

    def write_history(self, trailer: str | None = None) -> None:
        """Write the history file atomically (rank 0)."""
        if self.root and self.history is not None:
            self.history.write(self.outdir, trailer)

    # ------------------------------------------------------------------ run.json
    def write_run_json(self, info: dict, *, outcome: RunOutcome | None = None, seeds=None,
                       wall_time: float | None = None, filename: str = "run.json") -> dict | None:
        """Write ``run.json`` (rank 0): ``command``, ``status``, ``config``, ``seeds``,
        ``wall_time_s`` and ``versions`` around the command's ``info`` (its keys win, so a
        command keeps the names it always wrote).

        Returns:
            The written dict on rank 0, None elsewhere.
        """
        if not self.root:
            return None
        out = {"command": self.command, "config": self.cfg}
        if outcome is not None:
            out.update(status=outcome.status, reason=outcome.reason)
        if seeds is not None:
            out["seeds"] = seeds
        out["wall_time_s"] = self.wall_time if wall_time is None else float(wall_time)
        out.update(info)
        out["versions"] = versions()
        write_json(self.outdir / filename, out)
        return out

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, stepper) -> None:
        """One atomic checkpoint of ``stepper``'s state and the history rows (collective).

        ``stepper.checkpoint_state()`` (collective) returns ``(arrays, manifest)``: the arrays
        (needed on rank 0 only) and the command's manifest entries; the lifecycle adds
        ``kind``, ``step``, ``ranks``, ``history_rows`` and ``rows``.
        """
        arrays, manifest = stepper.checkpoint_state()
        if self.root:
            write_checkpoint(self.outdir, arrays,
                             {**manifest, "kind": self.kind, "step": int(stepper.steps_done),
                              "ranks": 1 if self.comm is None else self.comm.size,
                              "history_rows": len(self.history), "rows": self.history.rows})
        self.barrier()

    def _read_checked(self, stepper):
        path = checkpoint_file(self.outdir)
        arrays, manifest = read_checkpoint(self.outdir, tuple(getattr(stepper, "checkpoint_arrays_required", ())),
                                           ("step", "history_rows", "rows")
                                           + tuple(getattr(stepper, "checkpoint_keys_required", ())))
        kind = manifest.get("kind", self.kind)
        if kind != self.kind:
            raise InputError(f"checkpoint {path} is of a {kind!r} run, not of hcg-fe2 {self.command} ({self.kind!r})")
        if len(manifest["rows"]) and self.history is not None and \
                any(len(r) != len(self.history.columns) for r in manifest["rows"]):
            raise InputError(f"checkpoint {path}: history rows of another width than this run's "
                             f"{len(self.history.columns)} columns: keep the same configuration")
        stepper.check_checkpoint(arrays, manifest, path)
        return arrays, manifest

    def load_checkpoint(self, stepper) -> dict:
        """Restore ``stepper`` and the history rows from the checkpoint (collective).

        Rank 0 reads and checks the file first (the lifecycle's checks, then
        ``stepper.check_checkpoint(arrays, manifest, path)``, which raises InputError); every
        rank gets the same verdict, so a bad checkpoint is one clean InputError on all ranks.
        Then ``stepper.restore_checkpoint(arrays, manifest)`` on every rank.

        Returns:
            The manifest.
        """
        arrays, manifest = read_checked_collectively(self.comm, lambda: self._read_checked(stepper)) \
            if self.comm is not None else self._read_checked(stepper)
        self.history.rows = [list(r) for r in manifest["rows"]]
        stepper.restore_checkpoint(arrays, manifest)
        return manifest

    # ------------------------------------------------------------------ the loop
    def run(self, stepper, *, restart: bool = False, max_steps: int | None = None) -> RunOutcome:
        """Advance ``stepper`` step by step (collective).

        The stepper supplies ``history`` (a :class:`History`), ``steps_done`` (int), ``finished()``
        (bool), ``advance()`` (one step/increment; returns None, or a reason string when the run
        cannot go on), and for checkpoints ``checkpoint_state()``, ``check_checkpoint(arrays,
        manifest, path)`` and ``restore_checkpoint(arrays, manifest)``; optionally
        ``started(restart)``, called once the state is set, before the first step (e.g. to open
        field files, so a refused restart writes nothing), and ``path_fraction()`` (0..1, the
        work done, when the steps differ in size: the ETA after a restart counts from it). It
        calls :meth:`step_done` for every step it completes.

        With ``restart`` the state is read from the checkpoint first. The loop ends when the
        stepper is finished, ``max_steps`` steps are done in total, a file :data:`STOP_FILE` is
        found in ``outdir`` after a step with a progress line due (it is removed; a stepper may
        look sooner, inside its step, with :meth:`interrupt_requested`), or a step fails; the
        history is then written and, with ``checkpoint_every`` and ``checkpoint_at_end``, a
        last checkpoint saved.
        """
        check_max_steps(max_steps)
        if self.history is None:
            self.history = stepper.history
        if restart:
            self.load_checkpoint(stepper)
            log.info("restarted from step %d", stepper.steps_done)
        if hasattr(stepper, "started"):
            stepper.started(restart)
        if self.progress is not None:
            fraction = stepper.path_fraction() if hasattr(stepper, "path_fraction") else None
            self.progress.restart(stepper.steps_done, fraction)
        self._last_checkpoint = stepper.steps_done if restart else None
        self._stepper = stepper
        self._max_steps, self._interruption = max_steps, None
        status, reason = "completed", ""
        while not stepper.finished():
            if self._interrupted(stepper.steps_done, look=self._stop_due(stepper.steps_done)):
                status, reason = "interrupted", self._interruption
                break
            failure = stepper.advance()
            if failure:
                status, reason = "stopped", str(failure)
                log.warning("stopped: %s", reason)
                break
        self.write_history()
        if self.checkpoint_every and self.checkpoint_at_end and self._last_checkpoint != stepper.steps_done:
            self.save_checkpoint(stepper)
        return RunOutcome(status, reason, int(stepper.steps_done))

    def interrupt_requested(self, steps_done: int) -> bool:
        """Whether :meth:`run` is to stop now, asked by a stepper inside a step made of several
        steps (an FE² increment cut back into converged sub-increments; collective): True when
        ``max_steps`` steps are done or the stop file is there. The stepper then returns from
        ``advance()`` with its state consistent for a checkpoint and a restart, and the loop
        ends as if the stop had been seen between steps."""
        return self._interrupted(steps_done, look=True)

    def _interrupted(self, k: int, look: bool) -> bool:
        """The stop test after step k (``look``: test for the stop file too); sticky."""
        if self._interruption is None:
            if self._max_steps is not None and k >= self._max_steps:
                self._interruption = f"--max-steps {self._max_steps} reached"
            elif look and self._stop_requested():
                self._interruption = f"stop file {self.outdir / STOP_FILE} found"
                log.warning("stopping after step %d: %s (removed)", k, self._interruption)
        return self._interruption is not None

    def _stop_due(self, k: int) -> bool:
        """Look for the stop file before step k + 1 when a progress line is due at k (every
        step without progress lines): a look is a file test and a broadcast, kept out of
        the explicit steps in between."""
        every = self.progress.every if self.progress is not None else 0
        return every <= 1 or k % every == 0

    def _stop_requested(self) -> bool:
        """Whether ``outdir/STOP`` exists (rank 0 looks and removes it; every rank gets the answer)."""
        found = False
        if self.comm is None or self.comm.rank == 0:
            f = self.outdir / STOP_FILE
            found = f.exists()
            if found:
                f.unlink(missing_ok=True)
        return bool(self.comm.bcast(found, root=0)) if self.comm is not None else found

    def step_done(self, k: int, row=None, text=None, fraction: float | None = None) -> None:
        """Bookkeeping after step ``k`` of :meth:`run`: record ``row`` (if any), report progress
        (``text``: str or callable), checkpoint when ``k`` is a multiple of ``checkpoint_every``
        (collective: call on every rank). No ``text``: no progress line for this step."""
        if row is not None:
            self.record(row)
        if self.progress is not None and text is not None:
            self.progress.report(k, text, fraction)
        if self.checkpoint_every and k % self.checkpoint_every == 0:
            self.write_history()
            self.save_checkpoint(self._stepper)
            self._last_checkpoint = k
