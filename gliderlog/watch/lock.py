"""One watch pass at a time per output folder, and none beside a `process` run: an flock'ed file
holding the pid of the pass that has it."""

from __future__ import annotations

import fcntl
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from gliderlog.status import UsageError


_HELD: set[int] = set()  # lock fds of this process: a forked decoder must not keep the lock alive


def _close_in_child() -> None:
    for fd in _HELD:
        try:
            os.close(fd)  # the parent's flock lives on in the parent's descriptor only
        except OSError:
            pass
    _HELD.clear()


os.register_at_fork(after_in_child=_close_in_child)


class LockBusy(Exception):
    """The lock is held: by another pass (the message names the lock file and its pid), or, for a
    pass, by `process` or `ingest` runs writing into the folder (`by_runs`)."""

    def __init__(self, message: str, by_runs: bool = False):
        super().__init__(message)
        self.by_runs = by_runs


def _open(path: Path) -> int:
    """The lock file's descriptor (made with its folder if need be; the umask decides its mode, as
    for every output: a group member may run a pass too); an output folder that cannot hold it (a
    file, a read-only or missing place) is the command's usage error, named."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise UsageError(f"{path.parent.parent} cannot hold the outputs: {exc.strerror or exc} ({exc.filename or path})") from None


def pass_lock(path: Path, *, wait: bool = False):
    """Hold an exclusive flock on `path` (created if need be) for the block; the kernel drops it if
    we die. `process` and `ingest` runs hold it shared (`run_lock`: several may write into one
    folder side by side, each leaving the others' young files), so that a watch pass, which removes
    every leftover it finds, never runs beside one."""
    return _exclusive(path, wait=wait, busy=lambda fd: _busy(fd, path))


def loop_lock(path: Path):
    """Held by a long-running watch for its life (`path` beside the pass lock): a second loop
    serving the same folder (two services set up for one) is refused at its start, while a pass
    run by hand beside the loop only delays the loop's next pass."""
    return _exclusive(path, wait=False, busy=lambda fd: LockBusy(
        f"another long-running watch serves {path.parent.parent} (pid {_holder(fd)}, lock {path})"))


@contextmanager
def _exclusive(path: Path, *, wait: bool, busy) -> Iterator[None]:
    """An exclusive flock on `path` (made if need be) for the block, holding this process's pid;
    the kernel drops it if we die. Taken, `busy(fd)` is raised (unless `wait`)."""
    fd = _open(path)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise busy(fd) from None
        _HELD.add(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        _HELD.discard(fd)
        os.close(fd)  # releases the flock; the file (with the last pid) stays for the next one


def _holder(fd: int) -> str:
    """The pid the pass holding the lock wrote into it."""
    return os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"


def _busy(fd: int, path: Path) -> LockBusy:
    try:  # a shared lock is granted beside shared holders only: then the holders are runs, not a pass
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return LockBusy(f"a gliderlog process or ingest run is writing into {path.parent.parent} "
                        f"(lock {path}); give --wait to wait for it", by_runs=True)
    except BlockingIOError:
        return LockBusy(f"another pass holds the lock {path} (pid {_holder(fd)}); give --wait to wait for it")


@contextmanager
def run_lock(path: Path, quiet: bool = False) -> Iterator[None]:
    """The shared lock of a `process` or `ingest` run, waited for while a watch pass holds it (said
    on stderr unless `quiet`)."""
    fd = _open(path)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            if not quiet:
                print(f"gliderlog: waiting for the watch pass writing into {path.parent.parent} (pid {_holder(fd)})",
                      file=sys.stderr, flush=True)
            fcntl.flock(fd, fcntl.LOCK_SH)
        _HELD.add(fd)
        yield
    finally:
        _HELD.discard(fd)
        os.close(fd)
