"""Atomic outputs and locked output folders: a file a run writes appears complete or not at all, and two
runs never write into one folder at the same time.

    atomic_write_text(path, text)            # NAME.partial written, then renamed to NAME
    with atomic_path(path) as partial:       # write NAME.partial yourself (savefig, a library's writer)
        fig.savefig(partial, format="png")   # renamed to NAME when the block ends without an error
    with output_lock(folder):                # DIR/.lock held (flock) while the run writes into DIR
        ...

A file is written under `NAME.partial` beside its final name (same folder, so the rename is atomic) and
moved onto NAME by `os.replace`; a run killed midway leaves at most NAME.partial, never a half-written
NAME. A folder's lock is `fcntl.flock` on `DIR/.lock` (holding the owner's pid); the kernel drops it
when the process ends, however it ends. A second run fails at once (`OutputInUse`, one line naming the
folder and the owner's pid) or, with `wait=True`, waits for the first to finish.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from .errors import CosimError

PARTIAL = ".partial"  # the suffix of a file being written
LOCK = ".lock"  # the lock file inside an output folder


class OutputInUse(CosimError):
    """An output folder (or file) is locked by another run."""

    def __init__(self, target: Path, pid: str):
        super().__init__(f"{target} is in use by another run (pid {pid or '?'})")
        self.target, self.pid = target, pid


def partial_path(path: str | Path) -> Path:
    """Where `path` is written before it is complete: NAME.partial beside it."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """The temporary path to write `path` through: renamed onto `path` when the block ends without an
    error, removed when it raises (parent folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = partial_path(path)
    try:
        yield partial
    except BaseException:
        with contextlib.suppress(OSError):
            partial.unlink()
        raise
    os.replace(partial, path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` atomically (NAME.partial, then renamed); the path."""
    with atomic_path(path) as partial:
        partial.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically; the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def output_lock(target: str | Path, *, wait: bool = False, file: bool = False) -> Iterator[Path]:
    """Hold the lock of an output folder `target` (`DIR/.lock`; `file=True`: `target` is an output file,
    locked by `.NAME.lock` beside it) for the block; `OutputInUse` if another run holds it (`wait`:
    block until it is released). Released when the block ends, on an error too: the lock file is
    removed, and so are the folders it created if nothing else was written into them."""
    target = Path(target)
    if file:
        lock = target.with_name("." + target.name + LOCK)
    else:
        if target.exists() and not target.is_dir():
            raise CosimError(f"{target}: not a folder (an output folder was expected)")
        lock = target / LOCK
    created = [p for p in (lock.parent, *lock.parent.parents) if not p.exists()]
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = _acquire(lock, target, wait)
    try:
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield target
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()  # while held: a run that opened it before finds it gone and opens a new one
        os.close(fd)
        for folder in created:  # deepest first; a folder holding anything stays
            with contextlib.suppress(OSError):
                folder.rmdir()


def _acquire(lock: Path, target: Path, wait: bool) -> int:
    """An open, flock-ed descriptor of `lock`, the file at that path (not one removed meanwhile)."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            os.close(fd)
            raise OutputInUse(target, owner) from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder removed it as we opened it: lock the new one
