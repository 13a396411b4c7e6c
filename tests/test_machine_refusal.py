"""When the machine refuses a write (a full disk, a quota, a folder made read-only) the run says
so, exits 7 (status.MACHINE) rather than 5 ("a bug of ours, report it"), keeps what it finished,
and the same command run once there is room completes it. The refusal here is real: a file-size
limit (RLIMIT_FSIZE, as a quota gives) on the gliderlog process, which makes its writes fail with
EFBIG as a full disk makes them fail with ENOSPC."""

from __future__ import annotations

import errno
import json
import resource
import signal
import subprocess
import sys
from pathlib import Path

from gliderlog.status import INTERNAL_ERROR, MACHINE, failure_status, machine_refusal
from tests.conftest import REPO
from tests.outputs_check import assert_same_outputs

SAMPLE = REPO / "sample_logs"
# Above the science logs' raw tables, below the largest flight log's (~330 kB) and the MCAP's
LIMIT_BYTES = 250_000


def _gliderlog(*args: str, limit: int | None = None) -> subprocess.CompletedProcess:
    def refuse_big_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing us
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run([sys.executable, "-m", "gliderlog", *args], capture_output=True, text=True,
                          preexec_fn=refuse_big_files if limit else None, timeout=600)


def _deployment(out: Path) -> Path:
    [folder] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return folder


def test_process_on_a_refusing_machine_exits_7_and_the_same_command_completes_it(tmp_path):
    out, reference = tmp_path / "out", tmp_path / "reference"
    assert _gliderlog("process", str(SAMPLE), "--out", str(reference), "--quiet").returncode == 0

    refused = _gliderlog("process", str(SAMPLE), "--out", str(out), "--quiet", limit=LIMIT_BYTES)
    assert refused.returncode == MACHINE, refused.stderr[-3000:]
    assert "the machine refused: File too large" in refused.stderr and "free space" in refused.stderr
    assert "bug" not in refused.stderr and "Traceback" not in refused.stderr
    report = json.loads((_deployment(out) / "report.json").read_text())
    reasons = [r["reason"] for r in report["rejects"]]
    assert reasons and all(r.startswith("the machine refused") for r in reasons), reasons
    assert report["navigation"]["error"].startswith("navigation failed: the machine refused")

    again = _gliderlog("process", str(SAMPLE), "--out", str(out), "--quiet")
    assert again.returncode == 0, again.stderr[-3000:]
    assert_same_outputs(out, reference)


def test_watch_tries_a_refused_log_again_on_the_next_pass(tmp_path):
    """A refused log is not the input's fault: the ledger must not keep it as rejected (a rejected
    log is decoded again only when it changes), so the pass after the disk is freed decodes it."""
    out, reference = tmp_path / "out", tmp_path / "reference"
    assert _gliderlog("process", str(SAMPLE), "--out", str(reference), "--quiet").returncode == 0
    watch = ("watch", str(SAMPLE), "--out", str(out), "--once", "--settle", "0", "--quiet")

    refused = _gliderlog(*watch, limit=LIMIT_BYTES)
    assert refused.returncode == MACHINE, refused.stderr[-3000:]
    assert "the machine refused" in refused.stderr and "bug" not in refused.stderr

    mended = _gliderlog(*watch)
    assert mended.returncode == 0, mended.stderr[-3000:]
    assert_same_outputs(out, reference, files=[str(p.relative_to(reference)) for p in
                                               sorted(_deployment(reference).rglob("*.parquet"))])
    assert _gliderlog(*watch).returncode == 0


def test_a_bug_among_refusals_is_still_reported_as_a_bug():
    full = OSError(errno.ENOSPC, "No space left on device")
    assert machine_refusal(full) == "the machine refused: No space left on device"
    assert machine_refusal(FileNotFoundError(errno.ENOENT, "gone", "x")) is None
    assert machine_refusal(ValueError("a bug")) is None
    wrapped = RuntimeError("while writing")
    wrapped.__cause__ = full
    assert machine_refusal(wrapped).startswith("the machine refused")
    in_handler = KeyError("a bug in a handler")
    in_handler.__context__ = full  # raised while handling the full disk: still ours
    assert machine_refusal(in_handler) is None
    refused = "navigation failed: the machine refused: No space left on device"
    assert failure_status([]) is None
    assert failure_status([refused, "the machine refused: File too large"]) == MACHINE
    assert failure_status([refused, "replay failed: internal error (a gliderlog bug...): KeyError"]) == INTERNAL_ERROR


def test_the_watch_loop_waits_for_room_rather_than_ending(tmp_path):
    """The long-running watch is a service: the machine refusing its ledger (SQLite, whose errors
    are no OSError: it had been exit 5, 'a bug of ours', and the service gone) is said each pass
    and tried again, and the service stops with 7 when told to."""
    import sqlite3
    import time

    db = tmp_path / "ro.sqlite"
    sqlite3.connect(db).execute("create table t (x)").connection.commit()
    readonly = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        readonly.execute("insert into t values (1)")
    except sqlite3.OperationalError as exc:
        assert machine_refusal(exc).startswith("the machine refused: attempt to write a readonly database")

    def refuse_every_write():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    proc = subprocess.Popen([sys.executable, "-m", "gliderlog", "watch", str(SAMPLE), "--out", str(tmp_path / "out"),
                             "--interval", "1", "--settle", "0", "--quiet"], stderr=subprocess.PIPE, text=True,
                            preexec_fn=refuse_every_write)
    time.sleep(8)
    alive = proc.poll() is None
    proc.terminate()
    _, err = proc.communicate(timeout=60)
    assert alive, err[-3000:]
    assert err.count("the machine refused") >= 2 and "Traceback" not in err, err[-3000:]
    assert proc.returncode == MACHINE


def test_a_run_of_a_bug_and_a_refusal_exits_5_counting_each_apart(tmp_path, monkeypatch, capsys):
    from gliderlog.cli import main
    from gliderlog.ingest.registry import ADAPTERS

    logs = sorted((SAMPLE / "dbd").glob("*.dbd"))
    real = ADAPTERS["binary"].read

    def read(ident, ctx):
        if ident.path.name == logs[0].name:
            raise OSError(errno.ENOSPC, "No space left on device")
        if ident.path.name == logs[1].name:
            raise KeyError("a bug")
        return real(ident, ctx)

    monkeypatch.setattr(ADAPTERS["binary"], "read", read)
    assert main(["ingest", str(SAMPLE), "--out", str(tmp_path / "out"), "--workers", "1", "--quiet"]) == INTERNAL_ERROR
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "internal error" in last and "1 file(s), 0 deployment stage(s); the machine refused 1 file(s)" in last, last
