"""The one place executors are registered. A new one is one module plus one line here."""

from __future__ import annotations

from gliderlog.executors.base import Executor
from gliderlog.status import UsageError

EXECUTORS = ("local", "dask")


def make_executor(kind: str = "local", *, workers: int | None = None, scheduler: str | None = None,
                  quiet: bool = False) -> Executor:
    if kind == "local":
        from gliderlog.executors.local import LocalExecutor

        if scheduler:
            raise UsageError(f"--scheduler {scheduler} is for --executor dask (this run is local)")

        return LocalExecutor(workers)
    if kind == "dask":
        from gliderlog.executors.dask import DaskExecutor

        return DaskExecutor(workers, scheduler, quiet=quiet)
    raise UsageError(f"unknown executor {kind!r}; choose from {', '.join(EXECUTORS)}")
