"""Units on a Dask distributed cluster: the one at `--scheduler` (or $DASK_SCHEDULER_ADDRESS), else
a LocalCluster with one single-threaded worker process per core.

Dask re-runs a unit whose worker died; a unit's outputs are written under temporary names and
renamed into place, so a unit run twice writes the same files. Every worker must see the inputs
and the output folder at the same paths (a shared file system).
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from gliderlog.executors.local import run_alone
from gliderlog.status import ExecutorLost, UsageError

CONNECT_S = 20.0  # to reach the scheduler
WORKERS_S = 60.0  # for its first worker


class _OneLine(logging.Filter):
    """Dask's client logs a lost scheduler with its traceback before the command's own line says
    so: each record keeps its message and its exception's type and text, on one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and record.exc_info[0] is not None:
            kind, value = record.exc_info[:2]
            cause = f"{kind.__name__}: {value}" if str(value) else kind.__name__
            message = record.getMessage().strip()
            record.msg, record.args = (f"{message} ({cause})" if message else cause), ()
        record.exc_info, record.exc_text, record.stack_info = None, None, None
        return True


def _one_line_logs() -> None:
    """`_OneLine` on the client's log and on the handlers of Dask's own: what they print of a lost
    scheduler comes from several modules (the client, its batched stream to the scheduler)."""
    client = logging.getLogger("distributed.client")
    for target in (client, *client.handlers, *logging.getLogger("distributed").handlers):
        if not any(isinstance(f, _OneLine) for f in target.filters):
            target.addFilter(_OneLine())


def _connect(Client, address: str):
    """A client of the scheduler at `address`, or `UsageError` naming it within about CONNECT_S:
    Dask bounds the TCP connect but not the handshake after it, so a port that accepts and never
    answers (the dashboard's, typed for the scheduler's) would hold the command for ever; what
    answers there and is no scheduler fails in any way its bytes make (a 3 EiB allocation)."""
    got: dict = {}

    def start():
        try:
            got["client"] = Client(address, timeout=CONNECT_S)
        except BaseException as exc:  # anything from another service's bytes is "not a scheduler"
            got["error"] = exc

    thread = threading.Thread(target=start, name="gliderlog-dask-connect", daemon=True)
    thread.start()
    wait_s = CONNECT_S + 5.0  # Dask's own connect timeout first, then its answer
    thread.join(wait_s)
    if "client" in got:
        return got["client"]
    exc = got.get("error")
    why = f"{type(exc).__name__}: {exc}" if exc is not None else \
        f"it accepted the connection but did not answer as a Dask scheduler within {wait_s:g} s"
    raise UsageError(f"cannot reach the Dask scheduler at {address!r}: {why} (the scheduler's own port, "
                     "8786 by default, not the dashboard's)")


def _confirmed(on_crash: Callable[[tuple, str], Any] | None, killed: Exception) -> Callable[[tuple, str], Any]:
    """on_crash for a unit that killed Dask's workers and then this machine's process running it
    alone; without one, the run fails as the local pool's does."""
    def crashed(task: tuple, why: str):
        reason = f"every worker running it died, and so did a process of this machine running it alone ({why})"
        if on_crash is None:
            raise RuntimeError(f"{reason}; Dask: {killed}")
        return on_crash(task, reason)
    return crashed


class DaskExecutor:
    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, quiet: bool = False):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise UsageError("--executor dask needs Dask's distributed: pip install 'gliderlog[dask]'") from None

        _one_line_logs()
        address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
        self._cluster = None
        self._where = f"the Dask scheduler at {address}" if address else "the LocalCluster"
        if address:
            self._client = _connect(Client, address)
            try:  # a scheduler with no worker would hold the run (and the folder's lock) for ever
                self._client.wait_for_workers(1, timeout=WORKERS_S)
            except (TimeoutError, OSError):
                self._client.close()
                raise UsageError(f"no worker joined the Dask scheduler at {address} within {WORKERS_S:g} s "
                                 f"(start some: dask worker {address})") from None
        else:
            self._cluster = LocalCluster(n_workers=max(1, workers or os.cpu_count() or 1), threads_per_worker=1,
                                         processes=True, dashboard_address=":0")
            self._client = Client(self._cluster)
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        if not quiet:
            where = address or "a LocalCluster on this machine"
            print(f"gliderlog: dask: {self.workers} worker(s) at {where}; dashboard {self._client.dashboard_link}",
                  file=sys.stderr)

    def map_unordered(self, fn: Callable[..., Any], tasks: Iterable[tuple],
                      on_crash: Callable[[tuple, str], Any] | None = None) -> Iterator[Any]:
        from concurrent.futures import CancelledError

        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        tasks = list(tasks)
        if not tasks:
            return
        # pure=False: the same arguments twice (a re-run) must run again, not be answered from memory
        futures = self._client.map(lambda args: fn(*args), tasks, pure=False)
        task_of = {f.key: t for f, t in zip(futures, tasks)}
        done = 0
        for future in as_completed(futures):
            try:
                result = future.result()
            except KilledWorker as exc:  # Dask gave up after the task's workers died, several times
                # a worker dies for reasons of its own (its memory limit, its nanny, its machine):
                # the unit is run once more alone in a process here, as the local pool confirms a
                # crash, and only one that kills that process too is what it looks like (a decoder
                # crashing on a damaged file); the rest is its result. Spawned, not forked: this
                # process runs the client's threads
                result = next(run_alone(fn, task_of[future.key], _confirmed(on_crash, exc), start="spawn"))
            except Exception as exc:
                # nothing of ours cancels a unit: a cancelled one, or any failure once the client
                # has lost its scheduler, is the cluster gone, not the unit's fault
                if not isinstance(exc, CancelledError) and self._client.status == "running":
                    raise
                raise ExecutorLost(f"lost {self._where} after {done} of {len(tasks)} units of this step "
                                   f"({type(exc).__name__}); nothing is half-written, and what is in place is "
                                   "whole (a decoding step is redone): run the command again to finish") from None
            done += 1
            yield result
            future.release()

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
