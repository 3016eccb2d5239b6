# SPDX-License-Identifier: MIT
"""Atomic file writes: a file is either its old version or the complete new one, never partial.

Owns the write-to-temporary-then-rename pattern used by every writer of the package: the
data go to a hidden temporary file in the *target directory* (same file system, so the
rename is atomic), are flushed and ``fsync``-ed, then ``os.replace`` puts them in place and
the directory is ``fsync``-ed (best effort). On any exception the temporary file is removed
and the target is left untouched.

Three entry points:

* :func:`atomic_path` — yields a temporary *path* (for libraries that open files themselves,
  e.g. ``h5py.File(tmp, "w")``).
* :func:`atomic_open` — yields an open file object (text or binary).
* :func:`atomic_write_bytes` / :func:`atomic_write_text` — one-shot writes.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator, Union

__all__ = ["atomic_path", "atomic_open", "atomic_write_bytes", "atomic_write_text"]

PathLike = Union[str, os.PathLike]


def _fsync_dir(directory: Path) -> None:
    """fsync a directory so the rename survives a crash (ignored where unsupported)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _target_mode(target: Path) -> int:
    """Permissions for the new file: those of the existing target, else 0o666 minus umask."""
    try:
        return target.stat().st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path`` atomically.

    The caller writes (and closes) the temporary file inside the ``with`` block. If the block
    raises, the temporary file is deleted and ``path`` is unchanged.

    Args:
        path: final file name; its directory must exist.

    Yields:
        Path of the (already created, empty) temporary file in the same directory.
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise FileNotFoundError(f"cannot write {target}: directory {directory} does not exist")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:  # the writer may not have fsync-ed
            os.fsync(f.fileno())
        os.chmod(tmp, _target_mode(target))
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    _fsync_dir(directory)


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w", encoding: str | None = None,
                newline: str | None = None) -> Iterator[IO]:
    """Open ``path`` for writing atomically (``with atomic_open(p, "wb") as f: ...``).

    Args:
        path: final file name.
        mode: ``"w"``/``"wt"`` (text) or ``"wb"`` (binary). Appending or reading is refused:
            those cannot be atomic replacements.
        encoding: text encoding (default UTF-8 for text modes).
        newline: passed to :func:`open` for text modes.

    Yields:
        The open file object. It is flushed, fsync-ed and closed before the rename.
    """
    if mode not in ("w", "wt", "wb"):
        raise ValueError(f"atomic_open mode = {mode!r} is not allowed; use 'w', 'wt' or 'wb'")
    binary = "b" in mode
    if not binary and encoding is None:
        encoding = "utf-8"
    with atomic_path(path) as tmp:
        f = open(tmp, mode, encoding=None if binary else encoding, newline=None if binary else newline)
        try:
            yield f
            f.flush()
            os.fsync(f.fileno())
        finally:
            f.close()


def atomic_write_bytes(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as f:
        f.write(data)


def atomic_write_text(path: PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w", encoding=encoding) as f:
        f.write(text)
