"""`gliderlog watch`: a pass under the lock, once or forever (woken by file-system events, else polling)."""

from __future__ import annotations

import signal
import sys
import threading
import time
from contextlib import nullcontext
from pathlib import Path

from gliderlog.ingest.report import say_copies
from gliderlog.ingest.run import STATE_DIR
from gliderlog.executors import make_executor
from gliderlog.nav.latest import deployment_lines
from gliderlog.pipeline import load_pipeline
from gliderlog.status import MACHINE, OK, REJECTED, UsageError, failure_status, machine_refusal
from gliderlog.watch.job import PassResult, inbox_to_outputs
from gliderlog.watch.lock import LockBusy, loop_lock, pass_lock


def one_pass(inbox: Path, out: Path, *, config: dict, cache_dirs=(), settle_s: float = 30.0, wait: bool = False,
             quiet: bool = False, executor=None) -> PassResult:
    """Take the lock (waiting for it with `wait`, else `LockBusy`), run one pass, say what it did."""
    with pass_lock(out / STATE_DIR / "lock", wait=wait):
        result = inbox_to_outputs(inbox, out, config=config, cache_dirs=cache_dirs, settle_s=settle_s, quiet=quiet,
                                  executor=executor)
    for path, reason in result.rejected.items():
        print(f"gliderlog: rejected {path}: {reason}", file=sys.stderr)
    say_copies(sorted(result.copies.items()))
    for path, old in sorted(result.replaced.items()):
        print(f"gliderlog: {path} replaces {old}, gone from the inbox: the same segment and extension with "
              "other content (its output is now the new log's)", file=sys.stderr)
    if not quiet:
        if result.nothing_new:
            extra = (f" ({len(result.deferred)} file(s) deferred: still arriving, or modified less than --settle "
                     f"{settle_s:g} s ago)") if result.deferred else ""
            print(f"nothing new{extra}")
        else:
            copies = f" ({len(result.copies)} of them copies of logs already read)" if result.copies else ""
            moved = f", {len(result.moved)} moved (the same content at a new path)" if result.moved else ""
            print(f"{len(result.decoded)} file(s) decoded{copies}{moved}, {len(result.rejected)} rejected, "
                  f"{len(result.deferred)} deferred; re-derived: {', '.join(result.derived) or 'none'}")
            for name in result.derived:
                line, notes = deployment_lines(out / name) if name not in result.failed else (None, [])
                if line:
                    print(f"  {name}: {line}")
                for note in notes:
                    print(f"  {name}: note: {note}")
    return result


def _wake_on_events(inbox: Path, wake: threading.Event):
    """A watchdog observer setting `wake` on any change under `inbox`; None without watchdog."""
    try:
        from watchdog.events import FileSystemEventHandler
        from watchdog.observers import Observer
    except ImportError:
        return None

    class Handler(FileSystemEventHandler):
        def on_any_event(self, event):
            if event.event_type != "opened" and event.event_type != "closed_no_write":
                wake.set()

    observer = Observer()
    observer.schedule(Handler(), str(inbox), recursive=True)
    observer.daemon = True
    observer.start()
    return observer


def _quiet_for(wake: threading.Event, stop: threading.Event, quiet_s: float, most_s: float) -> None:
    """Return once no event has come for quiet_s (or stop is set), or after most_s whatever comes:
    a log written slowly for an hour still sees a pass every most_s."""
    end = time.monotonic() + most_s
    while not stop.is_set():
        wake.clear()
        left = end - time.monotonic()
        if left <= 0 or not wake.wait(min(quiet_s, left)):
            return


def pass_status(result) -> int:
    failure = failure_status([*result.errors.values(), *result.failed.values()])
    return failure if failure is not None else (REJECTED if result.rejected else OK)


def watch(inbox: Path, out: Path, *, once: bool = False, interval_s: float = 60.0, settle_s: float = 30.0,
          wait: bool = False, pipeline: Path | None = None, cache_dirs=(), quiet: bool = False,
          executor: str = "local", scheduler: str | None = None) -> int:
    """Exit status of the (last) pass: 0 nothing rejected, 1 a file rejected, 5 an internal error
    (a bug of ours: a file or a deployment's navigation or replay failed for no reason we can name;
    the traceback is in the report), 7 the machine refused each failed write (a full disk...).

    Units run on `executor` ("local" or "dask" at `scheduler`), kept from pass to pass in loop mode;
    only this process writes the ledger. Raises `PipelineError` for a bad pipeline file,
    `UsageError` for an `out` inside the inbox, `LockBusy` when another pass holds the lock (with
    `once`; the loop tries again) or another loop serves `out`, `ExecutorLost` when the Dask
    scheduler goes away mid-pass (the loop ends: what restarts it reconnects).
    """
    if out.resolve().is_relative_to(inbox.resolve()):
        raise UsageError(f"--out {out} is inside the inbox {inbox}: every output written would be watched as "
                         "an arriving file; put the output folder beside the inbox")
    config = load_pipeline(pipeline)
    # the loop's lock before its executor: a second loop is refused before it starts a cluster
    with nullcontext() if once else loop_lock(out / STATE_DIR / "watch-loop"), \
            make_executor(executor, scheduler=scheduler, quiet=quiet) as run:
        kw = dict(config=config, cache_dirs=tuple(cache_dirs), settle_s=settle_s, quiet=quiet, executor=run)
        if once:
            return pass_status(one_pass(inbox, out, wait=wait, **kw))
        return _loop(inbox, out, interval_s, settle_s, wait, kw)


def _loop(inbox: Path, out: Path, interval_s: float, settle_s: float, wait: bool, kw: dict) -> int:
    wake = threading.Event()
    stop = threading.Event()
    observer = _wake_on_events(inbox, wake)

    def on_term(signum, frame):  # systemd stop: exit like Ctrl-C
        # The interrupt can land where Python ignores exceptions (an at-fork callback of logging
        # as the pool forks a worker printed "Exception ignored in _releaseLock" and the loop ran
        # on for ever): the flag ends the loop after that pass all the same (`wake` is set too, so
        # the wait after it returns at once).
        stop.set()
        wake.set()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_term)
    status = 0
    try:
        while not stop.is_set():
            wake.clear()
            try:
                result = one_pass(inbox, out, wait=wait, **kw)
            except LockBusy as exc:  # a run or a pass by hand: another loop was refused at the start
                print(f"gliderlog watch: {exc}; trying again in {min(interval_s, 60.0):g} s", file=sys.stderr)
                wake.wait(min(interval_s, 60.0))
                continue
            except Exception as exc:  # the disk full under the ledger: the service waits for room, not ends
                refused = machine_refusal(exc)
                if refused is None:
                    raise
                print(f"gliderlog watch: {refused}; what finished is in place, trying again in {interval_s:g} s",
                      file=sys.stderr)
                status = MACHINE
                wake.wait(interval_s)
                continue
            status = pass_status(result)
            # A deferred file is looked at again once it may have settled.
            timeout = min(interval_s, max(settle_s, 1.0)) if result.deferred else interval_s
            if wake.wait(timeout):
                # a file arriving needs settle_s of quiet before a pass takes it: let the burst go by
                _quiet_for(wake, stop, max(settle_s, 1.0), interval_s)
        return status
    except KeyboardInterrupt:
        return status
    finally:
        signal.signal(signal.SIGTERM, previous)
        if observer is not None:
            observer.stop()
