"""Focused unit tests of the watch job's parts: lock, ledger, one pass, recovery from a killed pass."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.atomic import temp_path_beside
from gliderlog.cli import main
from gliderlog.pipeline import load_pipeline
from gliderlog.watch.job import ends_mid_block, inbox_to_outputs
from gliderlog.watch.ledger import Ledger
from gliderlog.watch.lock import LockBusy, pass_lock
from tests.outputs_check import assert_same_outputs

PAST = time.time() - 7200


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("wsim")
    assert main(["simulate", "--out", str(out), "--days", "1", "--seed", "3", "--compress", "--quiet"]) == 0
    return sorted((out / "dbd").iterdir()), out / "cache"


def _drop(src: Path, inbox: Path, data: bytes | None = None, mtime: float = PAST) -> Path:
    dest = inbox / src.name
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_bytes(src.read_bytes() if data is None else data)
    os.utime(dest, (mtime, mtime))
    return dest


def _pass(inbox: Path, out: Path, cache: Path, settle: float = 0.0):
    return inbox_to_outputs(inbox, out, config=load_pipeline(), cache_dirs=(cache,), settle_s=settle, quiet=True)


def _tree(out: Path) -> dict[str, str]:
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file() and ".gliderlog" not in p.parts}


def test_lock_names_its_file_and_holder(tmp_path):
    lock = tmp_path / ".gliderlog" / "lock"
    with pass_lock(lock):
        with pytest.raises(LockBusy) as err:
            with pass_lock(lock):
                pass
        assert str(lock) in str(err.value) and str(os.getpid()) in str(err.value)
    with pass_lock(lock):  # released
        pass


def test_mid_block_reason_is_recognised():
    assert ends_mid_block("corrupt LZ4 stream: block 3 at byte 9 claims 4590 bytes but 1022 remain (truncated or damaged)")
    assert not ends_mid_block("corrupt LZ4 stream: block 0 at byte 0 does not decompress")


def test_drip_feed_in_reverse_equals_one_process_and_a_quiet_pass_writes_nothing(sim, tmp_path):
    files, cache = sim
    inbox, out, ref = tmp_path / "in", tmp_path / "out", tmp_path / "ref"
    names = []
    for f in reversed(files):  # latest segment first: the deployment's name moves earlier, folder renamed
        _drop(f, inbox)
        r = _pass(inbox, out, cache)
        assert r.decoded == [str(inbox / f.name)] and not r.rejected
        names.append([d.name for d in out.iterdir() if not d.name.startswith(".")])
    assert all(len(n) == 1 for n in names) and len(set(map(tuple, names))) > 1
    assert main(["process", str(inbox), "--out", str(ref), "--cache-dir", str(cache), "--quiet"]) == 0
    [dep] = [d for d in ref.iterdir() if not d.name.startswith(".")]
    for p in sorted(dep.rglob("*.parquet")):
        a, b = pq.read_table(out / dep.name / p.relative_to(dep)), pq.read_table(p)
        pd.testing.assert_frame_equal(a.to_pandas(), b.to_pandas(), obj=p.name)
        if "raw" in p.parts:
            assert a.schema.metadata == b.schema.metadata, p.name  # the late partner's pair is in the footer
    got, want = (json.loads((d / "report.json").read_text()) for d in (out / dep.name, dep))
    for r in (got, want):
        r.pop("generated_utc")
    assert got == want
    assert sorted(_tree(out)) == sorted(_tree(ref))

    before = _tree(out)
    r = _pass(inbox, out, cache)
    assert r.nothing_new and not r.decoded
    assert _tree(out) == before


def test_unsettled_and_mid_block_files_are_deferred_then_done_or_rejected(sim, tmp_path):
    files, cache = sim
    inbox, out = tmp_path / "in", tmp_path / "out"
    flight = files[0]
    data = flight.read_bytes()
    _drop(flight, inbox, data[: len(data) // 2 + 7])  # ends mid-block (almost surely)
    r = _pass(inbox, out, cache)
    assert str(inbox / flight.name) in r.deferred and not r.rejected
    _drop(flight, inbox, mtime=time.time())
    r = _pass(inbox, out, cache, settle=600)
    assert "settle" in r.deferred[str(inbox / flight.name)]
    os.utime(inbox / flight.name, (PAST, PAST))
    assert _pass(inbox, out, cache).deferred  # it changed since the last pass saw it: one more pass
    assert _pass(inbox, out, cache).decoded == [str(inbox / flight.name)]

    old = time.time() - 2 * 86400
    _drop(files[1], inbox, files[1].read_bytes()[:-5], mtime=old)
    r = _pass(inbox, out, cache)
    assert str(inbox / files[1].name) in r.rejected
    assert _pass(inbox, out, cache).nothing_new  # not retried until it changes


def test_a_pass_killed_between_intent_and_work_is_completed_by_the_next(sim, tmp_path):
    files, cache = sim
    inbox, out = tmp_path / "in", tmp_path / "out"
    for f in files[2:]:
        _drop(f, inbox)
    _pass(inbox, out, cache)
    [late_name] = [d.name for d in out.iterdir() if not d.name.startswith(".")]
    # What a pass killed after recording its intent leaves: a dirty deployment, a half-made temp file.
    ledger = Ledger(out / ".gliderlog" / "ledger.sqlite")
    ledger.mark_dirty([late_name])
    ledger.close()
    temp_path_beside(out / late_name / "navigation" / "trajectory.parquet").write_bytes(b"half")
    (out / late_name / ".notes.tmp").write_bytes(b"someone else's")
    (out / late_name / "report.json").write_text("{}")
    r = _pass(inbox, out, cache)
    assert r.derived == [late_name]
    assert [p.name for p in out.rglob(".*.tmp")] == [".notes.tmp"]
    assert json.loads((out / late_name / "report.json").read_text())["counts"]["files"] == len(files) - 2
    # Files that make the name earlier: the folder moves, recorded first, and nothing is left behind.
    for f in files[:2]:
        _drop(f, inbox)
    r = _pass(inbox, out, cache)
    deps = [d.name for d in out.iterdir() if not d.name.startswith(".")]
    assert len(deps) == 1 and deps[0] != late_name and not r.rejected
    assert list((out / deps[0] / "replay").glob("*.mcap")) == [out / deps[0] / "replay" / f"{deps[0]}.mcap"]
    ledger = Ledger(out / ".gliderlog" / "ledger.sqlite")
    rows = ledger.files()
    assert ledger.dirty() == [] and {r.deployment for r in rows.values()} == {deps[0]}
    assert all((out / r.outputs[0]).exists() and r.moving_to is None for r in rows.values())
    ledger.close()


def test_cli_exit_codes(sim, tmp_path, capsys):
    files, cache = sim
    inbox, out = tmp_path / "in", tmp_path / "out"
    assert main(["watch", str(tmp_path / "nowhere"), "--out", str(out), "--once"]) == 2
    _drop(files[0], inbox)
    assert main(["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--cache-dir", str(cache)]) == 0
    assert main(["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--cache-dir", str(cache)]) == 0
    assert "nothing new" in capsys.readouterr().out
    (inbox / "00000042.dcd").write_bytes(b"\x00\x10" + b"\xff" * 16)
    os.utime(inbox / "00000042.dcd", (PAST, PAST))
    assert main(["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--quiet"]) == 1
    assert "00000042.dcd" in capsys.readouterr().err
    assert json.loads((out / "report.json").read_text())["rejects"][0]["source"].endswith("00000042.dcd")
    with pass_lock(out / ".gliderlog" / "lock"):
        assert main(["watch", str(inbox), "--out", str(out), "--once", "--quiet"]) == 3
    assert "lock" in capsys.readouterr().err


def test_a_forked_child_does_not_inherit_the_lock(tmp_path):
    """A decoding worker forked during a pass must not keep the lock once the pass is gone."""
    import subprocess
    import sys

    code = f"""
import os, time
from pathlib import Path
from gliderlog.watch.lock import pass_lock
p = Path({str(tmp_path / 'lock')!r})
with pass_lock(p):
    pid = os.fork()
    if pid == 0:
        time.sleep(3)
        os._exit(0)
    time.sleep(0.5)  # the child has run its fork hook by now
with pass_lock(p):
    print("free")
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert res.stdout.strip() == "free", res.stderr


# what a pass pays to import when it decodes or derives; a pass with nothing new needs none of it
STAGE_LIBRARIES = ("pandas", "xarray", "xarray_dbd", "scipy", "rerun", "mcap", "netCDF4", "gsw")


def test_a_pass_with_nothing_new_imports_no_stage_library(sim, tmp_path):
    """The scheduled job's usual pass finds nothing new: it reads the pipeline file and the ledger
    and lists the inbox. Run as the CLI runs it, in a fresh interpreter, it must not import what
    decoding, navigation and replay use (0.6 s of the 0.8 s such a pass took)."""
    files, cache = sim
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    for f in files[:2]:
        _drop(f, inbox)
    assert _pass(inbox, out, cache).derived  # the first pass does the work
    probe = ("import sys; from gliderlog.cli import main; "
             f"status = main(['watch', {str(inbox)!r}, '--out', {str(out)!r}, '--once', '--settle', '0', "
             f"'--cache-dir', {str(cache)!r}, '--quiet']); "
             f"print(status, [m for m in {STAGE_LIBRARIES!r} if m in sys.modules])")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split(None, 1) == ["0", "[]\n"], run.stdout
    # and a pass that has something to do still does it (its libraries imported where it runs)
    _drop(files[2], inbox)
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0 and run.stdout.startswith("0 ["), run.stderr
    assert "pandas" in run.stdout  # navigation's, in this process (decoding ran in a worker)
    assert len(list(out.glob("*/raw/*.parquet"))) == 3


def test_a_log_rejected_for_its_missing_cache_is_read_once_the_cache_arrives(sim, tmp_path):
    """Caches often come after the logs that need them (a new sensor list, a cache folder synced
    later). A log rejected for want of one is read by the first pass that can find it, in the
    same process too (a long-running watch), and the outputs end equal to one `process`."""
    files, cache = sim
    inbox, out = tmp_path / "in", tmp_path / "out"
    for f in files[:4]:
        _drop(f, inbox)
    first = inbox_to_outputs(inbox, out, config=load_pipeline(), settle_s=0.0, quiet=True)
    assert first.rejected and all("sensor-list cache" in r and "not found" in r for r in first.rejected.values())
    assert not list(out.glob("*/raw/*.parquet"))
    again = inbox_to_outputs(inbox, out, config=load_pipeline(), settle_s=0.0, quiet=True)
    assert again.nothing_new  # still no cache: nothing to do, nothing decoded again
    shutil.copytree(cache, inbox / "cache")
    late = inbox_to_outputs(inbox, out, config=load_pipeline(), settle_s=0.0, quiet=True)
    assert sorted(late.decoded) == sorted(first.rejected) and not late.rejected and late.derived
    reference = tmp_path / "reference"
    assert main(["process", str(inbox), "--out", str(reference), "--quiet"]) == 0
    [dep] = [d for d in out.iterdir() if not d.name.startswith(".")]
    for name in ("fixes", "trajectory", "currents"):
        pd.testing.assert_frame_equal(pd.read_parquet(out / dep.name / "navigation" / f"{name}.parquet"),
                                      pd.read_parquet(reference / dep.name / "navigation" / f"{name}.parquet"))


def _same_navigation(out: Path, reference: Path, name: str) -> None:
    for table in ("fixes", "trajectory", "currents"):
        pd.testing.assert_frame_equal(pd.read_parquet(out / name / "navigation" / f"{table}.parquet"),
                                      pd.read_parquet(reference / name / "navigation" / f"{table}.parquet"))
    assert (out / name / "replay" / f"{name}.mcap").read_bytes() == (reference / name / "replay" / f"{name}.mcap").read_bytes()


def test_outputs_removed_by_hand_are_made_again_by_the_next_pass(sim, tmp_path):
    """A deployment folder, a raw table, a navigation table or the MCAP removed by hand: the
    next pass makes them again (it had said "nothing new", and the next segment was then navigated
    without the removed files' records, exit 0)."""
    files, cache = sim
    inbox, out, reference = tmp_path / "in", tmp_path / "out", tmp_path / "reference"
    for f in files[:6]:
        _drop(f, inbox)
    _pass(inbox, out, cache)
    assert main(["process", str(inbox), "--out", str(reference), "--cache-dir", str(cache), "--quiet"]) == 0
    [name] = [d.name for d in out.iterdir() if not d.name.startswith(".")]
    shutil.rmtree(out / name)
    again = _pass(inbox, out, cache)
    assert again.derived == [name] and len(again.decoded) == 6
    _same_navigation(out, reference, name)
    for gone in (f"{name}/raw/{files[2].name}.parquet", f"{name}/navigation/trajectory.parquet", f"{name}/replay/{name}.mcap",
                 f"{name}/report.json"):
        (out / gone).unlink()
        assert _pass(inbox, out, cache).derived == [name], gone
        assert (out / gone).is_file()
        _same_navigation(out, reference, name)
    assert _pass(inbox, out, cache).nothing_new


def test_a_derivation_that_could_not_write_is_done_again_by_the_next_pass(sim, tmp_path):
    """A derive stage failing on the machine (here its replay/ folder is a file; a full disk or a
    folder made read-only alike) leaves the deployment dirty, so the next pass completes it; the
    reason names the path, not a bug of ours."""
    files, cache = sim
    inbox, out, reference = tmp_path / "in", tmp_path / "out", tmp_path / "reference"
    for f in files[:4]:
        _drop(f, inbox)
    _pass(inbox, out, cache)
    [name] = [d.name for d in out.iterdir() if not d.name.startswith(".")]
    for f in files[4:6]:
        _drop(f, inbox)
    shutil.rmtree(out / name / "replay")
    (out / name / "replay").write_text("in the way")
    failed = _pass(inbox, out, cache)
    assert list(failed.failed) == [name]
    report = json.loads((out / name / "report.json").read_text())
    error = report["replay"]["error"]
    assert error.startswith("replay failed: the machine refused: ") and "/replay" in error and "bug" not in error
    (out / name / "replay").unlink()
    mended = _pass(inbox, out, cache)
    assert mended.derived == [name] and not mended.failed
    assert main(["process", str(inbox), "--out", str(reference), "--cache-dir", str(cache), "--quiet"]) == 0
    _same_navigation(out, reference, name)
    assert _pass(inbox, out, cache).nothing_new


def test_a_placed_log_overwritten_with_what_is_no_log_loses_its_output_as_process_would(sim, tmp_path):
    """A placed log written over in place by garbage (rejected), or by text that is no log at all
    (skipped): its raw table is removed and its deployment derived again, so the outputs
    equal one `process` over the inbox. The table had stayed, navigated but not in the report."""
    files, cache = sim
    dba = tmp_path / "dba"
    assert main(["simulate", "--out", str(dba), "--days", "0.5", "--seed", "3", "--format", "dba", "--quiet"]) == 0
    # LZ4 blocks that do not decompress (an HTML page would read as a stream still arriving: deferred)
    for what, data in (("rejected", b"\x00\x08garbage!" * 50), ("skipped", None)):
        if what == "skipped":  # a .dcd is always read as a log; a DBA is known by its content alone
            files = sorted((dba / "dba").iterdir())
        inbox, out, reference = tmp_path / what / "in", tmp_path / what / "out", tmp_path / what / "reference"
        for f in files[:6]:
            _drop(f, inbox)
        assert not _pass(inbox, out, cache).rejected
        [name] = [d.name for d in out.iterdir() if not d.name.startswith(".")]
        victim = inbox / files[2].name
        raw = out / name / "raw" / f"{files[2].name}.parquet"
        assert raw.is_file()
        victim.write_bytes(b"pilot notes\n" if data is None else data)  # notes: no Slocum header, skipped
        os.utime(victim, (PAST, PAST))
        r = _pass(inbox, out, cache)
        assert r.derived == [name] and not raw.exists(), what
        assert (str(victim) in r.rejected) == (what == "rejected")
        assert main(["process", str(inbox), "--out", str(reference), "--cache-dir", str(cache), "--quiet"]) in (0, 1)
        _same_navigation(out, reference, name)
        report = json.loads((out / name / "report.json").read_text())
        assert report["counts"]["files"] == len(files[:6]) - 1


def test_a_watch_pass_waits_for_a_process_run_writing_into_its_folder(sim, tmp_path, capsys):
    """A pass removes every leftover it finds, so it must not run while `process` writes into the
    same --out (it had removed a running process's staging folder: FileNotFoundError, exit 1).
    A run holds the folder's lock shared: a --once pass then exits 3 naming it, `--wait` waits."""
    import threading

    from gliderlog.watch.lock import run_lock

    files, cache = sim
    inbox, out = tmp_path / "in", tmp_path / "out"
    for f in files[:2]:
        _drop(f, inbox)
    lock = out / ".gliderlog" / "lock"
    watch = ["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--cache-dir", str(cache), "--quiet"]
    with run_lock(lock), run_lock(lock):  # two runs side by side share it
        capsys.readouterr()
        assert main(watch) == 3
        assert "a gliderlog process or ingest run is writing into" in capsys.readouterr().err
        assert not (out / ".gliderlog" / "ledger.sqlite").exists()
    release = threading.Event()

    def run():
        with run_lock(lock):
            release.wait(30)

    holder = threading.Thread(target=run)
    holder.start()
    threading.Timer(1.0, release.set).start()
    assert main([*watch, "--wait"]) == 0  # waits for the run, then does the pass
    holder.join()
    assert list(out.glob("*/raw/*.parquet"))


def test_a_pass_leaves_a_folder_process_made_of_another_mission_as_process_would(sim, tmp_path, capsys):
    """`process` made OUT/<name> from another mission that starts the same minute; a pass whose
    logs would go there refuses it as `process` does ("left as it was"), touching nothing (it
    had placed its tables among the other mission's and navigated the mix), and places them once
    the folder is gone."""
    files, cache = sim
    other = tmp_path / "other"
    assert main(["simulate", "--out", str(other), "--days", "0.5", "--seed", "4", "--compress", "--quiet"]) == 0
    out = tmp_path / "out"
    assert main(["process", str(other / "dbd"), "--out", str(out), "--cache-dir", str(other / "cache"), "--quiet"]) == 0
    [name] = [d.name for d in out.iterdir() if not d.name.startswith(".")]
    before = _tree(out)
    inbox = tmp_path / "in"
    for f in files[:2]:
        _drop(f, inbox)
    r = _pass(inbox, out, cache)
    assert r.rejected == {str(out / name): r.rejected[str(out / name)]} and "left as it was" in r.rejected[str(out / name)]
    assert not r.decoded and not r.derived and _tree(out) == before
    shutil.rmtree(out / name)
    r = _pass(inbox, out, cache)
    assert len(r.decoded) == 2 and r.derived == [name] and not r.rejected


def test_the_rejects_of_no_deployment_keep_each_run_s_own(sim, tmp_path):
    """`process` of one folder and `watch` of an inbox into the same --out: OUT/report.json lists
    the rejects of no deployment of both, each run replacing only those of what it looked at.
    A pass had removed the list the `process` left (and a `process` the pass's)."""
    files, cache = sim
    out, other, inbox = tmp_path / "out", tmp_path / "other", tmp_path / "in"
    _drop(files[0], other)
    junk = other / "garbage-2015-174-7-9.dbd"  # no header: of no deployment
    junk.write_bytes(b"not a slocum file\n" * 50)
    assert main(["process", str(other), "--out", str(out), "--cache-dir", str(cache), "--quiet"]) == 1
    for f in files[2:4]:
        _drop(f, inbox)
    bad = inbox / "00000042.dcd"
    bad.write_bytes(b"\x00\x10" + b"\xff" * 16)
    os.utime(bad, (PAST, PAST))

    def listed():
        return sorted(Path(r["source"]).name for r in json.loads((out / "report.json").read_text())["rejects"])

    _pass(inbox, out, cache)
    assert listed() == sorted([junk.name, bad.name])
    assert main(["process", str(other), "--out", str(out), "--cache-dir", str(cache), "--quiet"]) == 1
    assert listed() == sorted([junk.name, bad.name])  # the process's replaced, the pass's kept
    junk.unlink()
    assert main(["process", str(other), "--out", str(out), "--cache-dir", str(cache), "--quiet"]) == 0
    assert listed() == [bad.name]
    bad.write_bytes(files[4].read_bytes())  # the log it should have been
    os.utime(bad, (PAST, PAST))
    _pass(inbox, out, cache)
    assert not (out / "report.json").exists()


def test_a_changed_pipeline_re_derives_what_process_would_write_with_it(sim, tmp_path):
    """A pass with another pipeline file (a navigation method, the replay's sensors) and nothing
    new in the inbox: its deployments are derived again, equal to `process` with that pipeline;
    the next pass with it has nothing to do. It had said "nothing new" and kept the old method's
    tables until a log arrived."""
    files, cache = sim
    inbox, out, ref = tmp_path / "in", tmp_path / "out", tmp_path / "ref"
    for f in files[:4]:
        _drop(f, inbox)
    linear = tmp_path / "linear.toml"
    linear.write_text('[navigation]\nmethod = "linear"\n')
    watch = ["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--cache-dir", str(cache), "--quiet"]
    assert main(watch) == 0
    assert main([*watch, "--pipeline", str(linear)]) == 0
    assert main(["process", str(inbox), "--out", str(ref), "--cache-dir", str(cache), "--pipeline", str(linear), "--quiet"]) == 0
    assert_same_outputs(out, ref)
    [report] = out.glob("*/report.json")
    assert json.loads(report.read_text())["navigation"]["method"] == "linear"
    before = _tree(out)
    r = inbox_to_outputs(inbox, out, config=load_pipeline(linear), cache_dirs=(cache,), settle_s=0.0, quiet=True)
    assert not r.derived and _tree(out) == before


def test_a_renamed_log_is_followed_and_its_raw_footer_names_it_as_process_would(sim, tmp_path):
    """A log renamed in the inbox (01230001.dcd for its long name, as a dockserver writes) is the
    same log: nothing decoded, and its raw table's footer names the new file as `process` writes
    it (it kept the old name)."""
    files, cache = sim
    inbox, out, reference = tmp_path / "in", tmp_path / "out", tmp_path / "reference"
    for f in files[:4]:
        _drop(f, inbox)
    _pass(inbox, out, cache)
    renamed = inbox / f"01230001{files[1].suffix}"
    (inbox / files[1].name).rename(renamed)
    r = _pass(inbox, out, cache)
    assert r.moved == {str(renamed): str(inbox / files[1].name)} and not r.decoded
    assert main(["process", str(inbox), "--out", str(reference), "--cache-dir", str(cache), "--quiet"]) == 0
    [name] = [d.name for d in out.iterdir() if not d.name.startswith(".")]
    raw = f"{name}/raw/{files[1].name}.parquet"
    got, want = (pq.read_schema(root / raw).metadata for root in (out, reference))
    assert got[b"gliderlog.source_file"] == want[b"gliderlog.source_file"] == renamed.name.encode()
    assert pq.read_table(out / raw).to_pandas().equals(pq.read_table(reference / raw).to_pandas())
