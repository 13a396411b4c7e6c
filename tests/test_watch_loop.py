"""`gliderlog watch` without --once (README, Scheduled job: "without it, it loops, woken by file-system
events (watchdog) and polling every --interval seconds; Ctrl-C or SIGTERM stop it cleanly").

`gliderlog watch INBOX --out OUT --interval 1 --settle 0` runs as a subprocess; a simulated mission's
files are dropped into INBOX in two batches (each file written beside the inbox and renamed in, as an
upload tool does), and after each batch the test polls, with a deadline, until the ledger has every
dropped file done and no deployment dirty. Then SIGTERM: exit status 0, and OUT equal to one
`gliderlog process` over the same files."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from gliderlog.cli import main
from tests.outputs_check import assert_same_outputs, read_whole
from tests.outputs_check import visible_files as visible_outputs

REPO = Path(__file__).resolve().parents[1]
DEADLINE_S = 120  # generous: a pass over these files takes a few seconds


@pytest.fixture(scope="module")
def mission(tmp_path_factory) -> Path:
    sim = tmp_path_factory.mktemp("loop_sim")
    assert main(["simulate", "--out", str(sim), "--days", "1", "--seed", "7", "--quiet"]) == 0
    return sim


def _ledger_state(out: Path) -> tuple[dict[str, str], list[str]]:
    """({file name: status}, [dirty deployments]); empty while the ledger does not exist yet."""
    db = out / ".gliderlog" / "ledger.sqlite"
    if not db.is_file():
        return {}, []
    con = sqlite3.connect(db, timeout=30)
    try:
        files = {Path(p).name: s for p, s in con.execute("SELECT path, status FROM files")}
        dirty = [n for (n,) in con.execute("SELECT name FROM deployments WHERE dirty != 0")]
    except sqlite3.OperationalError:  # tables not created yet
        return {}, []
    finally:
        con.close()
    return files, dirty


def _wait_until_done(proc, out: Path, names: set[str]) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"watch exited ({proc.returncode}) while files were waiting"
        files, dirty = _ledger_state(out)
        if names <= {n for n, s in files.items() if s == "done"} and not dirty:
            return
        time.sleep(0.2)
    raise AssertionError(f"after {DEADLINE_S} s the ledger says {_ledger_state(out)}; waiting for {sorted(names)}")


@contextmanager
def _watch_loop(inbox: Path, out: Path, cache: Path | None, *,
                options=("--interval", "1", "--settle", "0", "--quiet")):
    """`gliderlog watch` as a service (by default a pass a second), killed on the way out if still running."""
    given = ["--cache-dir", str(cache)] if cache else []
    proc = subprocess.Popen([sys.executable, "-m", "gliderlog", "watch", str(inbox), "--out", str(out), *given,
                             *map(str, options)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _stop_cleanly(proc) -> None:
    """SIGTERM, as systemd stops the service: the loop must exit with status 0."""
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 0, (proc.returncode, stderr[-2000:])


def _drop(src: Path, inbox: Path) -> None:
    staging = inbox.parent / "staging"
    staging.mkdir(exist_ok=True)
    tmp = staging / src.name
    tmp.write_bytes(src.read_bytes())
    os.replace(tmp, inbox / src.name)


def test_watch_loop_follows_the_inbox_and_stops_cleanly_on_sigterm(mission, tmp_path):
    files = sorted((mission / "dbd").iterdir())
    inbox, out, ref = tmp_path / "inbox", tmp_path / "out", tmp_path / "ref"
    inbox.mkdir()
    cache = mission / "cache"
    with _watch_loop(inbox, out, cache) as proc:
        half = len(files) // 2
        for batch in (files[:half], files[half:]):
            for f in batch:
                _drop(f, inbox)
            _wait_until_done(proc, out, {f.name for f in files[:files.index(batch[-1]) + 1]})
        _stop_cleanly(proc)
    assert main(["process", str(inbox), "--out", str(ref), "--cache-dir", str(cache), "--quiet"]) == 0
    assert_same_outputs(out, ref)


def test_sigterm_during_a_pass_stops_cleanly_and_the_next_pass_completes(mission, tmp_path):
    """SIGTERM as soon as the loop's first pass has created its ledger (the handler is in place by
    then): exit status 0 (a clean stop for systemd), whatever outputs are there whole, and one
    `watch --once` afterwards brings OUT to what `process` writes."""
    inbox, out, ref = tmp_path / "inbox", tmp_path / "out", tmp_path / "ref"
    inbox.mkdir()
    for f in sorted((mission / "dbd").iterdir()):
        _drop(f, inbox)
    cache = mission / "cache"
    with _watch_loop(inbox, out, cache) as proc:
        deadline = time.monotonic() + DEADLINE_S
        while not (out / ".gliderlog" / "ledger.sqlite").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert proc.poll() is None, f"watch exited ({proc.returncode}) before its first pass"
        _stop_cleanly(proc)
    for name in visible_outputs(out):
        read_whole(out / name)
    res = subprocess.run([sys.executable, "-m", "gliderlog", "watch", str(inbox), "--out", str(out), "--once",
                          "--settle", "0", "--cache-dir", str(cache), "--quiet"], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    assert main(["process", str(inbox), "--out", str(ref), "--cache-dir", str(cache), "--quiet"]) == 0
    assert_same_outputs(out, ref)


SWALLOWED_STOP = r"""
import os, signal, sys
from gliderlog.cli import main
fired = []
def stop_inside_an_at_fork_callback():  # Python prints "Exception ignored" and drops what it raises
    if not fired:
        fired.append(1)
        os.kill(os.getpid(), signal.SIGTERM)
os.register_at_fork(after_in_parent=stop_inside_an_at_fork_callback)
sys.exit(main(sys.argv[1:]))
"""


def test_a_stop_that_python_swallows_still_ends_the_loop(mission, tmp_path):
    """SIGTERM handled where Python ignores exceptions (here an at-fork callback as the pass starts
    its workers; in the field logging's own at-fork lock release): the interrupt is lost, but the
    loop still ends after that pass with its status instead of running on."""
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    inbox.mkdir()
    for f in sorted((mission / "dbd").iterdir()):
        _drop(f, inbox)
    proc = subprocess.run([sys.executable, "-c", SWALLOWED_STOP, "watch", str(inbox), "--out", str(out), "--interval",
                           "1", "--settle", "0", "--cache-dir", str(mission / "cache"), "--quiet"],
                          cwd=REPO, capture_output=True, text=True, timeout=DEADLINE_S)
    assert "Exception ignored" in proc.stderr  # the interrupt was indeed swallowed
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_the_loop_exports_with_the_metadata_it_started_with(mission, tmp_path):
    """The long-running watch reads its pipeline file, and the [export] metadata file, when it
    starts. It read the metadata again in every derivation: an operator's edit that left out a
    required key made each later pass 'export failed: internal error (a gliderlog bug)', exit 5,
    re-deriving the deployment every pass."""
    import json
    import shutil

    files = sorted((mission / "dbd").iterdir())
    inbox, out, ref = tmp_path / "inbox", tmp_path / "out", tmp_path / "ref"
    inbox.mkdir()
    cache = mission / "cache"
    meta = tmp_path / "meta.toml"
    shutil.copy(REPO / "pipelines" / "metadata.example.toml", meta)
    pipeline = tmp_path / "pipeline.toml"
    pipeline.write_text('[export]\nformats = ["ngdac", "og1"]\nmetadata = "meta.toml"\n')
    with _watch_loop(inbox, out, cache, options=("--interval", "1", "--settle", "0", "--pipeline", pipeline,
                                                 "--quiet")) as proc:
        half = len(files) // 2
        for f in files[:half]:
            _drop(f, inbox)
        _wait_until_done(proc, out, {f.name for f in files[:half]})
        original = meta.read_text()
        meta.write_text("\n".join(line for line in original.splitlines() if not line.startswith("wmo_id")))
        for f in files[half:]:
            _drop(f, inbox)
        _wait_until_done(proc, out, {f.name for f in files})
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 0 and "internal error" not in stderr, stderr[-2000:]
    meta.write_text(original)
    assert main(["process", str(inbox), "--out", str(ref), "--cache-dir", str(cache), "--pipeline", str(pipeline),
                 "--quiet"]) == 0
    [dep] = [d.name for d in ref.iterdir() if d.is_dir() and not d.name.startswith(".")]
    report = json.loads((out / dep / "report.json").read_text())
    assert all("error" not in v and "skipped" not in v for v in report["export"].values()), report["export"]
    names = lambda root: sorted(p.name for p in (root / dep / "export" / "ngdac").glob("*.nc"))  # noqa: E731
    assert names(out) == names(ref) and len(names(ref)) > 1


def test_a_pass_by_hand_beside_the_loop_delays_it_and_a_second_loop_is_refused(mission, tmp_path):
    """The README invites a pass by hand beside the service; when the loop met its lock it exited 3
    ('another pass holds the lock'), as it did for a second loop on the folder, but only if the two
    happened to collide: two loops had run side by side for as long as they did not."""
    files = sorted((mission / "dbd").iterdir())
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    inbox.mkdir()
    cache = mission / "cache"
    with _watch_loop(inbox, out, cache) as proc:
        for f in files[:2]:
            _drop(f, inbox)
        _wait_until_done(proc, out, {f.name for f in files[:2]})
        second = subprocess.run([sys.executable, "-m", "gliderlog", "watch", str(inbox), "--out", str(out),
                                 "--interval", "1", "--cache-dir", str(cache), "--quiet"],
                                cwd=REPO, capture_output=True, text=True, timeout=DEADLINE_S)
        assert second.returncode == 3 and "another long-running watch serves" in second.stderr, second.stderr
        for f in files[2:]:
            _drop(f, inbox)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30 and proc.poll() is None:  # passes by hand, over and over
            assert main(["watch", str(inbox), "--out", str(out), "--once", "--wait", "--settle", "0",
                         "--cache-dir", str(cache), "--quiet"]) in (0, 1)
            files_state, dirty = _ledger_state(out)
            if {f.name for f in files} <= {n for n, s in files_state.items() if s == "done"} and not dirty:
                break
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        _stop_cleanly(proc)


def test_a_file_written_slowly_is_looked_at_once_per_quiet_spell_not_per_event(tmp_path):
    """Every write of a log arriving slowly (1 KiB every 0.1 s) woke a pass: 97 passes in 10 s,
    each saying the file was still arriving."""
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    inbox.mkdir()
    with _watch_loop(inbox, out, None, options=("--interval", "60", "--settle", "2")) as proc:
        time.sleep(3)  # the first pass, of an empty inbox
        with open(inbox / "slow-2024-001-0-0.dbd", "ab") as f:
            for _ in range(60):
                f.write(b"\0" * 1024)
                f.flush()
                time.sleep(0.1)
        time.sleep(1)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=DEADLINE_S)
    passes = stdout.count("nothing new") + stdout.count("decoded")
    assert 1 <= passes <= 6, (passes, stdout[-2000:], stderr[-2000:])


def test_an_output_folder_inside_the_inbox_is_refused(tmp_path, capsys):
    """Its own outputs woke the loop: 578 passes in 10 idle seconds at 67 % CPU."""
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    for once in (["--once"], []):
        assert main(["watch", str(inbox), "--out", str(inbox / "out"), *once, "--quiet"]) == 2
        assert "is inside the inbox" in capsys.readouterr().err
    assert not (inbox / "out").exists()
