"""One pass at a time per output folder: an flock'ed file holding the pid of the pass that has it."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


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
    """Another pass holds the lock; the message names the lock file and the holder's pid."""


@contextmanager
def pass_lock(path: Path, *, wait: bool = False) -> Iterator[None]:
    """Hold an exclusive flock on `path` (created if need be) for the block; the kernel drops it if we die."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # the umask decides, as for every output: a group member may run a pass too
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise LockBusy(f"another pass holds the lock {path} (pid {pid}); give --wait to wait for it") from None
        _HELD.add(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        _HELD.discard(fd)
        os.close(fd)  # releases the flock; the file (with the last pid) stays for the next pass
