"""Units in a pool of this machine's processes (fork where the platform has it), or inline for one."""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any


class LocalExecutor:
    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool: ProcessPoolExecutor | None = None

    def _started(self) -> ProcessPoolExecutor:
        if self._pool is None:
            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context, initializer=ignore_interrupts)
        return self._pool

    def map_unordered(self, fn: Callable[..., Any], tasks: Iterable[tuple],
                      on_crash: Callable[[tuple, str], Any] | None = None) -> Iterator[Any]:
        """on_crash(task, why): the result for a task whose process dies running it (a decoder
        crashing on a damaged file), so the other units go on; without it the run fails."""
        tasks = list(tasks)
        if on_crash is None and (self.workers <= 1 or len(tasks) <= 1):
            for t in tasks:
                yield fn(*t)
            return
        todo = tasks[::-1]  # a stack: pop() gives the tasks in the order given (largest first)
        while todo:
            pool, inflight = self._started(), {}
            try:
                while todo or inflight:
                    # no more in flight than twice the workers: memory stays bounded by the largest units
                    while todo and len(inflight) < 2 * self.workers:
                        t = todo.pop()
                        try:
                            inflight[pool.submit(fn, *t)] = t
                        except BrokenProcessPool:
                            todo.append(t)  # never ran: not a suspect
                            raise
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for future in done:
                        result = future.result()
                        del inflight[future]
                        yield result
            except BrokenProcessPool:
                self.close()
                if on_crash is None:
                    raise
                # every unit in flight is suspect: each runs again alone, and the one that kills its
                # process again goes to on_crash; the rest go on in a fresh pool
                for suspect in inflight.values():
                    yield from run_alone(fn, suspect, on_crash)

    def close(self, interrupted: bool = False) -> None:
        """The pool's workers finish what they were given and exit; `interrupted` (Ctrl-C), they
        are stopped at once."""
        if self._pool is not None:
            if interrupted:
                stop_workers(self._pool)
            else:
                self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, kind, *rest) -> None:
        self.close(interrupted=kind is not None and not issubclass(kind, Exception))


def stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate a pool's processes, dropping what it still holds. Its own shutdown waits for them
    through the pool's manager thread, which a Ctrl-C can land before: the workers, ignoring the
    interrupt, would then wait on their queue for ever, and the command with them. Every output is
    written under a temporary name and renamed whole, so a worker stopped mid-unit leaves none."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def ignore_interrupts() -> None:
    """A worker's start: Ctrl-C reaches the terminal's whole process group, and the command that
    started the workers stops them (`stop_workers`), not each its own traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_alone(fn, task: tuple, on_crash, start: str | None = None):
    """fn(*task) in a process of its own (started by `start`, else fork where the platform has
    it): its result, or on_crash(task, why) if the process dies (one item, as a generator)."""
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context(start or ("fork" if "fork" in methods else "spawn"))
    solo = ProcessPoolExecutor(max_workers=1, mp_context=context, initializer=ignore_interrupts)
    try:
        try:
            result = solo.submit(fn, *task).result()
        except BrokenProcessPool as exc:
            result = on_crash(task, f"the process running it died ({exc.__class__.__name__})")
    except (KeyboardInterrupt, SystemExit):
        stop_workers(solo)
        raise
    solo.shutdown()
    yield result
