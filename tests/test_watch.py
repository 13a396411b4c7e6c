"""`gliderlog watch`: acceptance tests, black-box, against its contract.

    gliderlog watch INBOX --out DIR [--once] [--interval S] [--settle S] [--wait] [--pipeline FILE]
                    [--cache-dir DIR]... [--quiet]

`--once` exits 0 when the pass rejected nothing, 1 when it rejected a file, 2 on a usage error, 3 when
another pass holds DIR/.gliderlog/lock and --wait was not given. The ledger is
DIR/.gliderlog/ledger.sqlite, table `files(path, size, mtime_ns, sha256, status, reason, deployment,
outputs, updated_utc)`, status one of done / deferred / rejected.

What is checked:

* drip-feed: files of a simulated LZ4 mission arrive one at a time, out of order (science after its
  flight file, some several drops later), one of them first half-written (ending mid-block) and later
  completed, one corrupt, one too fresh for --settle; after one pass per drop the outputs equal one
  `gliderlog process` over the good files (every raw table with its footer, the navigation tables'
  values, the MCAP's rows per topic, the report's segments and pairing); the corrupt file is
  rejected once, with its reason, in the ledger and in a report.json, and never retried until it
  changes; a pass only rewrites the raw tables of the segments it received; a pass with nothing new
  says so and leaves every output byte-for-byte as it was;
* SIGKILL at 30 moments of a pass (from an empty DIR, from one that already holds part of the
  mission, and from one whose partial log is replaced by the complete file in another folder):
  outputs and ledger stay consistent, and one more pass brings them to the uninterrupted result;
* concurrency: two `--once --wait` passes on one DIR both succeed and the second does nothing; a
  second pass without --wait exits 3 naming the lock file and the running pass's pid.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
import rerun.chunk as rc

from gliderlog.cli import main

REPO = Path(__file__).resolve().parents[1]
NAV_TABLES = ("fixes", "trajectory", "currents")
STATUSES = {"done", "deferred", "rejected"}
PAST = time.time() - 7200  # older than any --settle used here, younger than a day


# ----------------------------------------------------------------------------------------------
# helpers


def cli(*argv) -> int:
    """main(argv) as the shell sees it: argparse's SystemExit becomes the status."""
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:  # argparse usage errors
        return exc.code if isinstance(exc.code, int) else 2


def segment_number(path: Path) -> int:
    return int(path.stem.rsplit("-", 1)[1])


def drop(src: Path | bytes, inbox: Path, name: str | None = None, mtime: float | None = PAST) -> Path:
    """Put a file into the inbox (bytes or a copy of src), its mtime in the past unless mtime is None."""
    dest = inbox / (name or src.name)
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_bytes(src if isinstance(src, bytes) else src.read_bytes())
    if mtime is not None:
        os.utime(dest, (mtime, mtime))
    return dest


def lz4_blocks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of each block of a Slocum LZ4 stream (2-byte big-endian length, then the block)."""
    blocks, at = [], 0
    while at + 2 <= len(data):
        n = int.from_bytes(data[at:at + 2], "big")
        blocks.append((at, n))
        at += 2 + n
    assert at == len(data), "not a whole LZ4 stream"
    return blocks


def cut_mid_block(data: bytes) -> bytes:
    """The first half of the stream, cut in the middle of the block that straddles half its length."""
    for off, n in lz4_blocks(data):
        if off + 2 + n > len(data) // 2:
            return data[: off + 2 + n // 2]
    raise AssertionError("no block to cut")


def whole_blocks_half(data: bytes) -> bytes:
    """The stream's blocks up to the one that straddles half its length: a shorter whole stream, as
    a download stopped between blocks leaves it (decodes, with fewer records)."""
    for off, n in lz4_blocks(data):
        if off + 2 + n > len(data) // 2:
            return data[: off + 2 + n]
    raise AssertionError("no block to cut at")


def garble_header(data: bytes, fill: int = 0xFF) -> bytes:
    """The block structure kept whole, the first block's bytes (the Slocum header) overwritten."""
    g = bytearray(data)
    g[2:80] = bytes([fill]) * 78
    return bytes(g)


def ledger(out: Path) -> dict[str, dict]:
    """Ledger rows by file name."""
    db = out / ".gliderlog" / "ledger.sqlite"
    assert db.is_file(), f"no ledger at {db}"
    con = sqlite3.connect(db, timeout=30)
    try:
        con.row_factory = sqlite3.Row
        rows = [dict(r) for r in con.execute("SELECT * FROM files")]
    finally:
        con.close()
    by_name = {}
    for r in rows:
        name = Path(r["path"]).name
        assert name not in by_name, f"two ledger rows for {name}"
        by_name[name] = r
    return by_name


def check_ledger_consistent(out: Path) -> dict[str, dict]:
    """Every row in a known state with a reason where one is due, and every 'done' row's outputs exist."""
    rows = ledger(out)
    for name, r in rows.items():
        assert r["status"] in STATUSES, (name, r["status"])
        if r["status"] in ("deferred", "rejected"):
            assert r["reason"], (name, r)
        if r["status"] == "done":
            outputs = json.loads(r["outputs"] or "[]")
            assert outputs, (name, r)
            for o in outputs:
                candidates = [Path(o), out / o] + ([out / r["deployment"] / o] if r["deployment"] else [])
                assert any(c.exists() for c in candidates), f"ledger says {name} done but its output {o} is missing"
    return rows


def visible_files(out: Path) -> list[Path]:
    """Every file under out except the watcher's state and hidden (temporary) files."""
    return sorted(
        p for p in out.rglob("*")
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(out).parts)
    )


def hidden_leftovers(out: Path) -> list[str]:
    return sorted(
        str(p.relative_to(out)) for p in out.rglob("*")
        if p.is_file() and ".gliderlog" not in p.relative_to(out).parts
        and any(part.startswith(".") for part in p.relative_to(out).parts)
    )


def tree_hash(out: Path) -> dict[str, str]:
    """sha256 of every file under out, the watcher's own state (.gliderlog/) left aside."""
    return {
        str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(out.rglob("*"))
        if p.is_file() and ".gliderlog" not in p.relative_to(out).parts
    }


def deployments(out: Path) -> list[Path]:
    return sorted(d for d in out.iterdir() if d.is_dir() and not d.name.startswith("."))


def mcap_rows(mcap: Path) -> dict[str, int]:
    rows = defaultdict(int)
    for chunk in rc.McapReader(mcap).stream():
        if chunk.is_static or chunk.entity_path.startswith("/__"):
            continue
        rows[chunk.entity_path] += chunk.num_rows
    return dict(rows)


def summary(out: Path) -> dict:
    """Row counts of every output: raw and navigation tables, MCAP topics; the set of visible files."""
    s = {"files": [str(p.relative_to(out)) for p in visible_files(out)], "tables": {}, "mcap": {}}
    for d in deployments(out):
        for p in sorted(d.glob("**/*.parquet")):
            s["tables"][str(p.relative_to(out))] = pq.read_metadata(p).num_rows
        for p in sorted(d.glob("replay/*.mcap")):
            s["mcap"][str(p.relative_to(out))] = mcap_rows(p)
    return s


def check_whole(out: Path) -> None:
    """Every visible output readable: Parquet, MCAP (Rerun's reader), report.json."""
    for p in visible_files(out):
        if p.suffix == ".parquet":
            pq.read_table(p)
        elif p.suffix == ".mcap":
            mcap_rows(p)
        elif p.suffix == ".json":
            json.loads(p.read_text())


def report_rejects(out: Path) -> list[dict]:
    rejects = []
    for report in [out / "report.json", *(d / "report.json" for d in deployments(out))]:
        if report.is_file():
            rejects += json.loads(report.read_text()).get("rejects", [])
    return rejects


def raw_stats(out: Path) -> dict[str, tuple[int, int]]:
    """(inode, mtime_ns) of each raw table, by file name."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in out.glob("*/raw/*.parquet")}


def assert_same_outputs(out: Path, ref: Path) -> None:
    """out holds what `gliderlog process` wrote into ref: the same tables, rows, footers, topics, segments."""
    got, want = summary(out), summary(ref)
    for s in (got, want):  # OUT/report.json holds the rejects of no deployment (the corrupt file): not compared
        s["files"] = [f for f in s["files"] if "/" in f]
    assert got["files"] == want["files"], {"extra": sorted(set(got["files"]) - set(want["files"])),
                                           "missing": sorted(set(want["files"]) - set(got["files"]))}
    assert got["tables"] == want["tables"]
    assert got["mcap"] == want["mcap"]
    [dep] = deployments(ref)
    for p in sorted((dep / "raw").glob("*.parquet")):
        a, b = pq.read_table(out / dep.name / "raw" / p.name), pq.read_table(p)
        assert a.schema == b.schema, p.name
        pd.testing.assert_frame_equal(a.to_pandas(), b.to_pandas(), obj=p.name)
        assert a.schema.metadata == b.schema.metadata, p.name  # footer: header, sensors, pair, sha256...
    for name in NAV_TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(out / dep.name / "navigation" / f"{name}.parquet"),
                                      pd.read_parquet(dep / "navigation" / f"{name}.parquet"), obj=name)
    r_got = json.loads((out / dep.name / "report.json").read_text())
    r_want = json.loads((dep / "report.json").read_text())
    for key in ("records", "segments", "files", "flagged", "input_bytes", "raw_bytes"):
        assert r_got["counts"][key] == r_want["counts"][key], (key, r_got["counts"], r_want["counts"])
    seg = lambda r: {s["segment"]: (sorted(s["files"]), s["paired"]) for s in r["segments"]}  # noqa: E731
    assert seg(r_got) == seg(r_want)
    keep = ("output", "kind", "records", "sha256", "flags")
    files = lambda r: sorted(tuple(json.dumps(f.get(k)) for k in keep) for f in r["files"])  # noqa: E731
    assert files(r_got) == files(r_want)


def watched_first_segments(mission, tmp_path: Path, n: int) -> tuple[Path, Path]:
    """tmp_path/inbox holding the mission's first n segments, watched once into tmp_path/out."""
    segments, cache = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    for k in sorted(segments)[:n]:
        for p in segments[k]:
            drop(p, inbox)
    assert cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache, "--quiet") == 0
    return inbox, out


def watch_cmd(inbox: Path, out: Path, cache: Path, *extra) -> list[str]:
    return [sys.executable, "-m", "gliderlog", "watch", str(inbox), "--out", str(out), "--once",
            "--settle", "0", "--cache-dir", str(cache), *map(str, extra)]


# ----------------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    """A 1.5-day LZ4 mission: {segment number: (flight .dcd, science .ecd)}, its cache folder."""
    sim = tmp_path_factory.mktemp("watch_sim")
    assert cli("simulate", "--out", sim, "--days", "1.5", "--seed", "3", "--compress", "--quiet") == 0
    flights = {segment_number(p): p for p in (sim / "dbd").glob("*.dcd")}
    science = {segment_number(p): p for p in (sim / "dbd").glob("*.ecd")}
    assert sorted(flights) == sorted(science) and len(flights) >= 8, sorted(flights)
    return {n: (flights[n], science[n]) for n in sorted(flights)}, sim / "cache"


@pytest.fixture(scope="module")
def reference(mission, tmp_path_factory):
    """One `gliderlog process` over all the mission's files."""
    segments, cache = mission
    src = tmp_path_factory.mktemp("watch_ref_in")
    for f, s in segments.values():
        drop(f, src), drop(s, src)
    out = tmp_path_factory.mktemp("watch_ref_out")
    assert cli("process", src, "--out", out, "--cache-dir", cache, "--quiet") == 0
    return out


# ----------------------------------------------------------------------------------------------
# 1. drip-feed


def test_drip_fed_inbox_ends_equal_to_one_process_run(mission, reference, tmp_path, capfd):
    segments, cache = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    inbox.mkdir()
    F = {n: fs[0] for n, fs in segments.items()}
    S = {n: fs[1] for n, fs in segments.items()}
    last = max(segments)
    half_n, fresh_n = 3, 5
    corrupt = "00000042.dcd"
    corrupt_bytes = garble_header(F[last].read_bytes())
    half_bytes = cut_mid_block(F[half_n].read_bytes())

    # each step: (what is dropped, the segments it touches)
    steps = [
        ("F", 0), ("F", 1), ("S", 0), ("half", half_n), ("F", 2), ("corrupt", None), ("S", 1), ("F", 4),
        ("S", 2), ("complete", half_n), ("S", 4), ("fresh", fresh_n), ("S", half_n),
    ]
    rest = [n for n in segments if n > fresh_n]
    for n in rest:
        steps.append(("F", n))
    steps.append(("S", fresh_n))
    for n in reversed(rest):  # science in reverse order, so some arrive several drops after their flight file
        steps.append(("S", n))

    history: dict[str, list[str]] = defaultdict(list)
    texts, statuses = [], []
    corrupt_updated = None
    for i, (kind, n) in enumerate(steps):
        settle = "0"
        if kind == "F":
            drop(F[n], inbox)
        elif kind == "S":
            drop(S[n], inbox)
        elif kind == "half":
            drop(half_bytes, inbox, F[n].name)
        elif kind == "complete":
            drop(F[n], inbox)  # the rest of the file arrives: size and mtime change
        elif kind == "corrupt":
            drop(corrupt_bytes, inbox, corrupt)
        elif kind == "fresh":
            drop(F[n], inbox, mtime=None)  # just written: within --settle
            settle = "600"
        before = raw_stats(out)
        status = cli("watch", inbox, "--out", out, "--once", "--settle", settle, "--cache-dir", cache)
        cap = capfd.readouterr()
        text = cap.out + cap.err
        texts.append(text)
        statuses.append(status)
        rows = check_ledger_consistent(out)
        for name, r in rows.items():
            history[name].append(r["status"])
        step = f"step {i} ({kind} {n})"

        # exit status: 1 exactly on the pass that rejected the corrupt file
        assert status == (1 if kind == "corrupt" else 0), (step, status, text[-2000:])
        # raw tables exist for exactly the files the ledger says are done (the corrupt one has none)
        done = {name.lower() + ".parquet" for name, r in rows.items() if r["status"] == "done"}
        assert {p.name for p in out.glob("*/raw/*.parquet")} == done, step
        # only the segments this pass received have their raw tables rewritten
        after = raw_stats(out)
        touched = set() if n is None else {f"-{n}.dcd.parquet", f"-{n}.ecd.parquet"}
        for name, stat in before.items():
            if not any(name.endswith(t) for t in touched):
                assert after.get(name) == stat, f"{step}: {name} rewritten though its segment got nothing new"
        # navigation re-derived: one trajectory row per flight record on hand
        if done & {p.name for p in out.glob("*/raw/*.dcd.parquet")}:
            [dep] = deployments(out)
            traj = pq.read_metadata(dep / "navigation" / "trajectory.parquet").num_rows
            flight = sum(pq.read_metadata(p).num_rows for p in (dep / "raw").glob("*.dcd.parquet"))
            assert traj == flight, step
            assert mcap_rows(dep / "replay" / f"{dep.name}.mcap")["/track/reconstructed"] == traj, step

        if kind == "half":
            assert rows[F[n].name]["status"] == "deferred", (step, rows[F[n].name])
            assert rows[F[n].name]["reason"], rows[F[n].name]
        if kind == "fresh":
            assert rows[F[n].name]["status"] == "deferred", (step, rows[F[n].name])
            assert not list(out.glob(f"*/raw/{F[n].name.lower()}.parquet")), step
        if kind == "corrupt":
            r = rows[corrupt]
            assert r["status"] == "rejected" and r["reason"], r
            assert corrupt in text, text[-2000:]
            corrupt_updated = r["updated_utc"]
        if corrupt_updated is not None and kind != "corrupt":
            assert rows[corrupt]["status"] == "rejected", (step, rows[corrupt])
            assert rows[corrupt]["updated_utc"] == corrupt_updated, f"{step}: the rejected file was retried"
            assert corrupt not in text, f"{step}: the rejected file came up again:\n{text[-2000:]}"

    # the half-written file: deferred on arrival, done at most two passes after it was completed
    k = [kind for kind, _ in steps].index("complete")
    half_hist = history[F[half_n].name]
    assert half_hist[0] == "deferred", half_hist
    assert "done" in half_hist[k - steps.index(("half", half_n)):][:2], half_hist
    # the fresh file: deferred while within --settle, done on the next pass
    fresh_at = [kind for kind, _ in steps].index("fresh")
    fresh_hist = history[F[fresh_n].name]
    assert fresh_hist[:2] == ["deferred", "done"], (fresh_at, fresh_hist)

    # every good file done, the corrupt one rejected (once), the end state that of one process run
    rows = check_ledger_consistent(out)
    good = {p.name for fs in segments.values() for p in fs}
    assert {name for name, r in rows.items() if r["status"] == "done"} == good
    assert rows[corrupt]["status"] == "rejected"
    assert sum(corrupt in t for t in texts) == 1
    rejects = [r for r in report_rejects(out) if Path(r["source"]).name == corrupt]
    assert len(rejects) == 1 and rejects[0]["reason"], report_rejects(out)
    assert_same_outputs(out, reference)

    # a pass with nothing new: decodes nothing, says so, changes no output
    hashes, stats, ledger_before = tree_hash(out), raw_stats(out), ledger(out)
    status = cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache)
    cap = capfd.readouterr()
    assert status == 0, cap.err
    assert "nothing new" in (cap.out + cap.err).lower(), cap.out + cap.err
    assert tree_hash(out) == hashes
    assert raw_stats(out) == stats
    assert ledger(out) == ledger_before

    # the rejected file is retried once it changes (at most one pass to settle the change)
    drop(garble_header(F[last].read_bytes(), fill=0x00), inbox, corrupt, mtime=PAST + 60)  # new bytes, new mtime
    new_sha = hashlib.sha256((inbox / corrupt).read_bytes()).hexdigest()
    results = []
    for _ in range(2):
        results.append(cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache))
        capfd.readouterr()
        if ledger(out)[corrupt]["sha256"] == new_sha and ledger(out)[corrupt]["status"] == "rejected":
            break
    r = ledger(out)[corrupt]
    assert r["status"] == "rejected" and r["sha256"] == new_sha and r["reason"], r
    assert results[-1] == 1, results
    assert_same_outputs(out, reference)


def test_a_pass_bringing_only_science_logs_keeps_navigation_and_ends_equal_to_process(mission, reference, tmp_path):
    """Navigation reads no science log: a pass that brings only science logs keeps the navigation
    tables as they are (not written again) and still ends equal to one `process`; a pass bringing a
    flight log navigates anew."""
    segments, cache = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    inbox.mkdir()
    last = max(segments)
    for n, (f, s) in segments.items():
        if n != last:
            drop(f, inbox), drop(s, inbox)
    assert subprocess.run(watch_cmd(inbox, out, cache, "--quiet")).returncode == 0
    [dep] = deployments(out)
    nav_stat = lambda: {n: (dep / "navigation" / f"{n}.parquet").stat().st_ino for n in NAV_TABLES}  # noqa: E731
    first = nav_stat()

    drop(segments[last][0], inbox)  # the flight log: navigation again
    assert subprocess.run(watch_cmd(inbox, out, cache, "--quiet")).returncode == 0
    after_flight = nav_stat()
    assert all(after_flight[n] != first[n] for n in NAV_TABLES)

    drop(segments[last][1], inbox)  # its science log (the flight log's footer is rewritten for its pair)
    assert subprocess.run(watch_cmd(inbox, out, cache, "--quiet")).returncode == 0
    assert nav_stat() == after_flight
    assert_same_outputs(out, reference)
    report = json.loads((dep / "report.json").read_text())
    assert report["navigation"]["inputs_digest"] == json.loads(
        (deployments(reference)[0] / "report.json").read_text())["navigation"]["inputs_digest"]


def test_a_stream_ending_mid_block_older_than_a_day_is_rejected_not_deferred(mission, tmp_path, capfd):
    segments, cache = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    f, _ = segments[min(segments)]
    old = time.time() - 2 * 86400
    drop(cut_mid_block(f.read_bytes()), inbox, f.name, mtime=old)
    status = cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache)
    text = "".join(capfd.readouterr())
    r = ledger(out)[f.name]
    assert (status, r["status"]) == (1, "rejected"), (status, r, text[-2000:])
    assert r["reason"]


def test_the_same_inbox_named_by_a_relative_path_has_nothing_new(mission, tmp_path, monkeypatch, capfd):
    """The ledger's files are the inbox's files however INBOX and DIR are spelled on the command line."""
    cache = mission[1]
    inbox, out = watched_first_segments(mission, tmp_path, 2)
    capfd.readouterr()
    hashes = tree_hash(out)
    monkeypatch.chdir(tmp_path)
    status = cli("watch", "inbox", "--out", "out", "--once", "--settle", "0", "--cache-dir", cache)
    text = "".join(capfd.readouterr())
    assert status == 0, text[-2000:]
    assert "nothing new" in text.lower(), text[-2000:]
    assert tree_hash(out) == hashes
    assert {r["status"] for r in ledger(out).values()} == {"done"}


def test_a_moved_inbox_is_followed_not_decoded_again(mission, tmp_path, capfd):
    """The ledger knows files by path: an inbox moved (or its logs moved into subfolders) holds the
    same logs at new paths. The pass finds them by size and sha256, re-keys their rows and rewrites
    the report with the new sources; no raw table is decoded again, and the outputs are those of one
    `process` over the moved inbox (they had been read as byte-identical copies of the old paths)."""
    cache = mission[1]
    inbox, out = watched_first_segments(mission, tmp_path, 3)
    raw_before = raw_stats(out)
    moved = tmp_path / "archive" / "2025"
    moved.parent.mkdir()
    inbox.rename(moved)
    (moved / "flight").mkdir()
    first_flight = next(p for p in sorted(moved.iterdir()) if p.suffix == ".dcd")
    first_flight.rename(moved / "flight" / first_flight.name)  # and one log into a subfolder of its own
    capfd.readouterr()
    assert cli("watch", moved, "--out", out, "--once", "--settle", "0", "--cache-dir", cache) == 0
    text = "".join(capfd.readouterr())
    assert "6 moved" in text and "0 file(s) decoded" in text and "skipped" not in text, text[-2000:]
    assert raw_stats(out) == raw_before
    rows = ledger(out)
    assert len(rows) == 6 and all(Path(r["path"]).is_relative_to(moved.resolve()) for r in rows.values()), rows
    [dep] = deployments(out)
    sources = {Path(f["source"]) for f in json.loads((dep / "report.json").read_text())["files"]}
    assert sources == {Path(r["path"]) for r in rows.values()}
    ref = tmp_path / "ref"
    assert cli("process", moved, "--out", ref, "--cache-dir", cache, "--quiet") == 0
    assert_same_outputs(out, ref)
    hashes = tree_hash(out)
    assert cli("watch", moved, "--out", out, "--once", "--settle", "0", "--cache-dir", cache) == 0
    assert "nothing new" in "".join(capfd.readouterr()).lower()
    assert tree_hash(out) == hashes


def test_a_log_gone_and_its_complete_copy_put_elsewhere_replaces_it(mission, tmp_path, capfd):
    """A partial download watched, then removed and the complete file put in another folder: other
    content for the same segment at a new path. The new log replaces the old (as `process` over the
    inbox reads it alone), the stderr says so, and the outputs equal that `process`. It had been
    rejected as a second content for the segment, the vanished partial file's output kept."""
    segments, cache = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    flight = segments[sorted(segments)[1]][0]
    for k in sorted(segments)[:3]:
        for p in segments[k]:
            if p != flight:
                drop(p, inbox)
    partial = drop(whole_blocks_half(flight.read_bytes()), inbox, flight.name).resolve()
    assert cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache, "--quiet") == 0
    short = raw_stats(out)
    partial.unlink()
    complete = drop(flight, inbox / "recovered").resolve()
    capfd.readouterr()
    assert cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache) == 0
    cap = capfd.readouterr()
    err = cap.err
    assert f"{complete} replaces {partial}" in err and "rejected" not in err, err
    [dep] = deployments(out)  # the pass says where the glider was last seen, as process does
    assert f"  {dep.name}: last fix " in cap.out and "toward" in cap.out, cap.out
    assert raw_stats(out) != short
    rows = check_ledger_consistent(out)  # one row per name: the partial file's is gone
    assert rows[flight.name]["path"] == str(complete) and rows[flight.name]["status"] == "done"
    ref = tmp_path / "ref"
    assert cli("process", inbox, "--out", ref, "--cache-dir", cache, "--quiet") == 0
    assert_same_outputs(out, ref)


def test_usage_errors_exit_2(tmp_path, capfd):
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    assert cli("watch", inbox, "--once") == 2  # no --out
    assert cli("watch", inbox, "--out", tmp_path / "out", "--once", "--settle", "soon") == 2
    capfd.readouterr()


# ----------------------------------------------------------------------------------------------
# 2. SIGKILL at any moment


def test_a_pass_killed_at_any_moment_leaves_whole_outputs_and_the_next_pass_completes(mission, tmp_path, capfd):
    segments, cache = mission
    numbers = sorted(segments)[:4]  # a small inbox: 4 segments, 8 files
    base_n, new_n = numbers[:2], numbers[2:]

    def fill(inbox: Path, ns) -> None:
        for n in ns:
            for p in segments[n]:
                drop(p, inbox)

    def timed_pass(inbox: Path, out: Path) -> float:
        t = time.perf_counter()
        res = subprocess.run(watch_cmd(inbox, out, cache, "--quiet"), cwd=REPO, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        return time.perf_counter() - t

    # scenario "empty": all 8 files new to an empty DIR
    inbox_full = tmp_path / "inbox_full"
    fill(inbox_full, numbers)
    ref = tmp_path / "ref"
    t_full = timed_pass(inbox_full, ref)
    want = summary(ref)
    assert want["tables"] and want["mcap"]

    # scenario "incremental": a DIR that already watched 2 segments gets 2 more
    inbox_inc = tmp_path / "inbox_inc"
    fill(inbox_inc, base_n)
    base = tmp_path / "base"
    assert cli("watch", inbox_inc, "--out", base, "--once", "--settle", "0", "--cache-dir", cache, "--quiet") == 0
    fill(inbox_inc, new_n)
    probe = tmp_path / "probe"
    shutil.copytree(base, probe)
    t_inc = timed_pass(inbox_inc, probe)
    assert summary(probe) == want

    # scenario "replace": a DIR that watched 2 segments, one flight log among them a partial download;
    # the partial file removed, the complete one put in a subfolder, and 2 more segments
    inbox_rep = tmp_path / "inbox_rep"
    fill(inbox_rep, base_n)
    part = segments[base_n[1]][0]
    drop(whole_blocks_half(part.read_bytes()), inbox_rep, part.name)
    base_rep = tmp_path / "base_rep"
    assert cli("watch", inbox_rep, "--out", base_rep, "--once", "--settle", "0", "--cache-dir", cache, "--quiet") == 0
    (inbox_rep / part.name).unlink()
    drop(part, inbox_rep / "recovered")
    fill(inbox_rep, new_n)
    probe = tmp_path / "probe_rep"
    shutil.copytree(base_rep, probe)
    t_rep = timed_pass(inbox_rep, probe)
    assert summary(probe) == want

    # 30 moments: a seeded random moment in each twelfth of the first two scenarios' passes, each sixth
    # of the third's; at every other one only
    # the pass's own process is killed (its worker processes, if any, are left to themselves), at the
    # others its whole process group. GLIDERLOG_KILL_SEED=<seed> replays the delays of a failed run.
    seed = int(os.environ.get("GLIDERLOG_KILL_SEED", random.SystemRandom().randrange(2**32)))
    rng = random.Random(seed)
    trials = [("empty", "pass" if k % 2 == 0 else "group", (k + rng.random()) / 12 * t_full) for k in range(12)]
    trials += [("incremental", "group" if k % 2 == 0 else "pass", (k + rng.random()) / 12 * t_inc) for k in range(12)]
    trials += [("replace", "pass" if k % 2 == 0 else "group", (k + rng.random()) / 6 * t_rep) for k in range(6)]
    replay = (f"GLIDERLOG_KILL_SEED={seed}; delays (s): " + ", ".join(f"{d:.3f}" for _, _, d in trials)
              + f"; uninterrupted passes {t_full:.2f} s (empty), {t_inc:.2f} s (incremental), {t_rep:.2f} s (replace)")
    setups = {"empty": (inbox_full, None, t_full), "incremental": (inbox_inc, base, t_inc),
              "replace": (inbox_rep, base_rep, t_rep)}
    failures = []
    for i, (scenario, mode, delay) in enumerate(trials):
        out = tmp_path / f"kill{i:02d}"
        inbox, start, t_whole = setups[scenario]
        if start is not None:
            shutil.copytree(start, out)
        proc = subprocess.Popen(watch_cmd(inbox, out, cache, "--quiet"), cwd=REPO, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        where = f"trial {i}: {scenario}, SIGKILL to the {mode} after {delay:.2f} s of {t_whole:.2f} s"
        try:
            time.sleep(delay)
            if mode == "pass":
                os.kill(proc.pid, signal.SIGKILL)
            else:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            # right after the kill: whatever is there is whole and the ledger is consistent
            if out.exists():
                check_whole(out)
                if (out / ".gliderlog" / "ledger.sqlite").exists():
                    check_ledger_consistent(out)
            # one more pass completes the work
            status = cli("watch", inbox, "--out", out, "--once", "--settle", "0", "--cache-dir", cache, "--quiet")
            err = capfd.readouterr().err
            assert status == 0, (status, err[-1000:])
            check_whole(out)
            rows = check_ledger_consistent(out)
            assert {r["status"] for r in rows.values()} == {"done"}, {n: r["status"] for n, r in rows.items()}
            got = summary(out)
            assert got == want, {"files equal": got["files"] == want["files"], "tables equal": got["tables"] == want["tables"],
                                 "mcap equal": got["mcap"] == want["mcap"]}
            assert not hidden_leftovers(out), f"temporary files left beside outputs after recovery: {hidden_leftovers(out)}"
        except Exception as exc:  # every trial runs; all failures are reported together
            failures.append(f"{where}: {type(exc).__name__}: {exc}")
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # workers the killed pass left behind
            except ProcessLookupError:
                pass
            shutil.rmtree(out, ignore_errors=True)
    assert not failures, f"{len(failures)} of {len(trials)} trials failed ({replay}):\n" + "\n".join(failures)


# ----------------------------------------------------------------------------------------------
# 3. concurrency


def test_two_waiting_passes_on_one_dir_do_the_work_once(mission, reference, tmp_path):
    segments, cache = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    for f, s in segments.values():
        drop(f, inbox), drop(s, inbox)
    cmd = watch_cmd(inbox, out, cache, "--wait")
    procs = [subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    # the moment the first pass ends, on the file system's own clock: a marker file created as soon as
    # either process is reaped (no tolerance between clocks is needed; a write of the second pass within
    # the same clock tick is not caught, never a false failure)
    marker = tmp_path / "first_pass_ended"
    first = threading.Lock()

    def reap(p):
        p.wait()
        with first:
            if not marker.exists():
                marker.touch()

    reapers = [threading.Thread(target=reap, args=(p,)) for p in procs]
    for r in reapers:
        r.start()
    results = [p.communicate() for p in procs]
    for r in reapers:
        r.join()
    assert [p.returncode for p in procs] == [0, 0], results
    said = ["nothing new" in (o + e).lower() for o, e in results]
    assert said.count(True) == 1, results  # the pass that waited found the work done
    first_end_ns = marker.stat().st_mtime_ns
    late = [str(p) for p in visible_files(out) if p.stat().st_mtime_ns > first_end_ns]
    assert late == [], f"written after the first pass ended: {late}"
    check_ledger_consistent(out)
    assert_same_outputs(out, reference)


def test_a_second_pass_without_wait_exits_3_naming_the_lock_and_its_holder(tmp_path):
    # a 4-day mission, so the first pass holds the lock for a few seconds after the second starts
    sim = tmp_path / "sim"
    assert cli("simulate", "--out", sim, "--days", "4", "--seed", "4", "--compress", "--quiet") == 0
    cache, inbox, out = sim / "cache", tmp_path / "inbox", tmp_path / "out"
    for p in (sim / "dbd").iterdir():
        drop(p, inbox)
    lock = out / ".gliderlog" / "lock"
    first = subprocess.Popen(watch_cmd(inbox, out, cache), cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not lock.exists() and first.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    assert lock.exists(), "the first pass never created its lock file"
    second = subprocess.run(watch_cmd(inbox, out, cache), cwd=REPO, capture_output=True, text=True)
    first_running = first.poll() is None
    out1, err1 = first.communicate()
    text = second.stdout + second.stderr
    assert first_running, "the first pass ended before the second one looked at the lock: inconclusive, use a bigger inbox"
    assert second.returncode == 3, (second.returncode, text)
    assert str(lock) in text or str(lock.resolve()) in text, text
    assert str(first.pid) in text, (first.pid, text)
    assert first.returncode == 0, err1
    check_whole(out)
    check_ledger_consistent(out)


def test_a_watched_folder_of_no_logs_is_named_as_process_names_it(tmp_path, capsys):
    """The wrong folder in a scheduled command (notes and pictures) passed as 'nothing new', exit 0,
    for ever; on a first pass its files were 'deferred: still arriving'. Once settled it is named
    and the pass exits 1; an empty inbox (a mission not begun) is not; nor is one once a log came."""
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    (wrong / "notes.txt").write_text("pilot notes\n")
    (wrong / "map.png").write_bytes(b"\x89PNG\r\n")
    assert cli("watch", wrong, "--out", tmp_path / "o", "--once") == 0
    assert "or modified less than --settle 30 s ago" in capsys.readouterr().out
    assert cli("watch", wrong, "--out", tmp_path / "o", "--once", "--settle", "0", "--quiet") == 1
    assert f"rejected {wrong}: no glider logs in this folder (2 other files;" in capsys.readouterr().err
    # OUT/report.json lists it, as process's does
    assert [r["source"] for r in json.loads((tmp_path / "o" / "report.json").read_text())["rejects"]] == [str(wrong)]
    (tmp_path / "empty").mkdir()
    assert cli("watch", tmp_path / "empty", "--out", tmp_path / "e", "--once", "--settle", "0", "--quiet") == 0
    for f in (REPO / "sample_logs" / "dbd").glob("*-0-0.*"):
        drop(f, wrong)
    assert cli("watch", wrong, "--out", tmp_path / "o", "--once", "--settle", "0", "--cache-dir",
               REPO / "sample_logs" / "cache", "--quiet") == 0
    assert not (tmp_path / "o" / "report.json").exists()  # a log came: the folder is no reject any more
