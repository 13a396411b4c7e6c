"""The exit statuses of every command, in one place (README, "Commands")."""

from __future__ import annotations

import errno
import os

OK = 0
REJECTED = 1  # some input was rejected with a reason; the rest was processed
USAGE = 2  # bad arguments or pipeline file
LOCK_BUSY = 3  # watch: another pass holds DIR/.gliderlog/lock (and --wait was not given)
NO_VIEWER = 4  # view: no display or viewer here; --save works without one
INTERNAL_ERROR = 5  # a bug of ours (traceback in the report); the rest was processed. Monitor for it.
EXECUTOR_LOST = 6  # the Dask scheduler went away mid-run: what finished is in place, the rest is not; run again
MACHINE = 7  # the machine refused a read or write (disk full, read-only, permissions): mend it, run again

# A field laptop's disk fills mid-mission, a folder is made read-only or a file put in the way of
# one: no bug of ours, and what to do differs (free space, mend the folder)
_MACHINE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO,
                   errno.ENOTDIR, errno.EISDIR, errno.EEXIST}
# the same for the watch ledger's SQLite (its errors are no OSError): READONLY, IOERR, FULL, CANTOPEN
_SQLITE_CODES = {8, 10, 13, 14}
MACHINE_REFUSED = "the machine refused"  # how every reason for such a failure starts


def machine_refusal(exc: BaseException | None) -> str | None:
    """The reason for a failure of the machine rather than of gliderlog or its input ("the
    machine refused: No space left on device (OUT/...)"), or None. Follows what it was raised
    from (`raise ... from`), not what it was raised while handling (a bug in a handler stays one)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in _MACHINE_ERRNOS:
            where = f" ({exc.filename})" if exc.filename else ""
            return f"{MACHINE_REFUSED}: {os.strerror(exc.errno)}{where}"
        code = getattr(exc, "sqlite_errorcode", None)  # extended codes keep the primary one in the low byte
        if isinstance(code, int) and (code & 0xFF) in _SQLITE_CODES:
            return f"{MACHINE_REFUSED}: {exc} (the watch ledger)"
        exc = exc.__cause__
    return None


def refused(reason: str) -> bool:
    """Is this failure's reason (a file's, or a stage's "navigation failed: ...") the machine's?"""
    return reason.startswith(MACHINE_REFUSED) or f": {MACHINE_REFUSED}" in reason


def failure_status(reasons) -> int | None:
    """Exit status for the failures of a run (reasons of files and deployment stages): None if
    none, MACHINE when the machine refused each of them, else INTERNAL_ERROR (a bug shows first)."""
    reasons = list(reasons)
    if not reasons:
        return None
    return MACHINE if all(refused(r) for r in reasons) else INTERNAL_ERROR


class UsageError(Exception):
    """What the command was told cannot be used (an argument, the pipeline file, the executor, the
    output folder): the message names it; exit USAGE."""


class ExecutorLost(Exception):
    """The cluster running the units went away mid-run (the scheduler stopped, the network
    dropped): the message says where and how far the run got; exit EXECUTOR_LOST."""
