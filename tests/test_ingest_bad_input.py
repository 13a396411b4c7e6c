"""Bad input: each reject names the file and the reason, the rest of the run goes on."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.ingest.parquet import read_footer

FACTORED = "smerckel__dbdreader/amadeus-2014-204-05-002.sbd"  # cache 093bd5ed.cac
SAMPLE = Path(__file__).resolve().parents[1] / "sample_logs"


def run(*args) -> int:
    return main(["ingest", *map(str, args), "--quiet"])


def test_missing_cache_names_the_crc_and_every_folder_searched(real_logs, tmp_path, capsys):
    logs = tmp_path / "mission" / "from-glider"
    logs.mkdir(parents=True)
    shutil.copy(real_logs / FACTORED, logs)
    extra = tmp_path / "elsewhere"
    extra.mkdir()
    (tmp_path / "mission" / "cache").mkdir()  # a cache folder above, without the right file
    status = run(logs, "--out", tmp_path / "out", "--cache-dir", extra)
    assert status == 1
    err = capsys.readouterr().err
    line = next(l for l in err.splitlines() if "amadeus-2014-204-05-002.sbd" in l)
    assert "093bd5ed.cac" in line
    assert str(extra) in line and str(tmp_path / "mission" / "cache") in line
    report = json.loads((tmp_path / "out" / next(p.name for p in (tmp_path / "out").iterdir() if p.is_dir() and not p.name.startswith(".")) / "report.json").read_text())
    assert "093bd5ed" in report["rejects"][0]["reason"]


def test_cache_found_case_insensitively_with_crlf_lines_and_above_the_logs(real_logs, tmp_path):
    logs = tmp_path / "deep" / "er" / "logs"
    logs.mkdir(parents=True)
    shutil.copy(real_logs / FACTORED, logs / "AMADEUS-2014-204-05-002.SBD")
    cache = tmp_path / "deep" / "Cache"
    cache.mkdir()
    text = (real_logs / "smerckel__dbdreader/cache/093bd5ed.cac").read_bytes().replace(b"\n", b"\r\n")
    (cache / "093BD5ED.CAC").write_bytes(text)
    assert run(logs, "--out", tmp_path / "out") == 0
    [parquet] = (tmp_path / "out").glob("*/raw/*.parquet")
    assert parquet.name == "amadeus-2014-204-5-2.sbd.parquet"
    reference = tmp_path / "ref"
    assert run(real_logs / FACTORED, "--out", reference) == 0
    [expected] = reference.glob("*/raw/*.parquet")
    pd.testing.assert_frame_equal(pq.read_table(parquet).to_pandas(), pq.read_table(expected).to_pandas())
    assert sorted(p.name for p in cache.iterdir()) == ["093BD5ED.CAC"]  # nothing written beside the user's cache


def test_csv_missing_mapped_columns_is_rejected_with_the_list(tmp_path, capsys):
    bad = tmp_path / "export.csv"
    bad.write_text("timeofday,depth,roll,latitude\n1700000000.0,1.5,0.01,45.0\n")
    good = tmp_path / "ok-2024-001-0-0.csv"
    good.write_text(
        "timeofday,depth,roll,pitch,hspeed,latitude,longitude,gps_status,gps_accuracy\n"
        "1700000000.0,1.5,0.01,-0.4,0.3,45.0,-125.0,0,3.5\n1700000004.0,2.5,0.02,-0.45,0.31,,,,\n"
    )
    assert run(tmp_path, "--out", tmp_path / "out") == 1
    err = capsys.readouterr().err
    line = next(l for l in err.splitlines() if "export.csv" in l)
    for col in ("pitch", "hspeed", "longitude", "gps_status", "gps_accuracy"):
        assert col in line
    [parquet] = (tmp_path / "out").glob("ok-*/raw/*.parquet")
    table = pq.read_table(parquet)
    assert table.num_rows == 2 and table.column("depth").to_pylist() == [1.5, 2.5]
    meta = read_footer(parquet)
    assert json.loads(meta["gliderlog.sensor_of_column"])["hspeed"] == "m_speed"
    assert dict((s[0], s[1]) for s in json.loads(meta["gliderlog.sensors"]))["latitude"] == "degrees_north"


def test_csv_header_that_is_not_utf8_is_rejected_naming_the_byte(tmp_path, capsys):
    """A damaged header row (a byte no text encoding of a sensor name has) is a named rejection, not
    an internal error (the long fuzz run found one: exit 5), and the good log beside it goes on."""
    rows = "1700000000.0,1.5,0.01\n1700000000.0,1.5,0.01\n1700000004.0,2.5,0.02\n"  # dbd2csv: a first cycle
    (tmp_path / "bad-2024-001-0-0.csv").write_bytes(b"m_present_time,\xf5_depth,m_roll\n" + rows.encode())
    (tmp_path / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth,m_roll\n" + rows)
    assert run(tmp_path, "--out", tmp_path / "out") == 1
    line = next(l for l in capsys.readouterr().err.splitlines() if "bad-2024-001-0-0.csv" in l)
    assert "header row is not UTF-8" in line and "0xf5" in line, line
    [parquet] = (tmp_path / "out").glob("ok-*/raw/*.parquet")
    assert pq.read_table(parquet).column("m_depth").to_pylist() == [1.5, 2.5]
    assert not list((tmp_path / "out").glob("bad-*"))


def test_csv_header_with_quoted_names_reads_as_unquoted(tmp_path):
    """Spreadsheets and pandas quote header names; the row is read as Arrow reads it (it had been
    rejected as naming no Slocum clock)."""
    rows = "1700000000.0,1.5,0.01\n1700000000.0,1.5,0.01\n1700000004.0,2.5,0.02\n"  # dbd2csv: a first cycle
    (tmp_path / "q-2024-001-0-0.csv").write_text('"m_present_time","m_depth",m_roll\n' + rows)
    assert run(tmp_path, "--out", tmp_path / "out") == 0
    [parquet] = (tmp_path / "out").glob("q-*/raw/*.parquet")
    assert pq.read_table(parquet).column_names == ["time", "m_present_time", "m_depth", "m_roll"]


def test_csv_with_another_delimiter_is_rejected_saying_so(tmp_path, capsys):
    (tmp_path / "s-2024-001-0-0.csv").write_text("m_present_time;m_depth\n1700000000,0;1,5\n")
    assert run(tmp_path, "--out", tmp_path / "out") == 1
    line = next(l for l in capsys.readouterr().err.splitlines() if "s-2024-001-0-0.csv" in l)
    assert "one column holding ';'" in line and "comma-separated" in line, line


def test_a_log_inside_gzip_bzip2_or_zip_is_rejected_saying_how_to_unpack_it(tmp_path, capsys):
    """Passed over in silence, a compressed log looked like a mission with a gap."""
    import bz2, gzip, zipfile
    log = "m_present_time,m_depth,m_roll\n1700000000.0,1.5,0.01\n1700000000.0,1.5,0.01\n1700000004.0,2.5,0.02\n"
    (tmp_path / "ok-2024-001-0-0.csv").write_text(log)
    (tmp_path / "a-2024-001-0-1.csv.gz").write_bytes(gzip.compress(log.encode()))
    (tmp_path / "a-2024-001-0-2.csv.bz2").write_bytes(bz2.compress(log.encode()))
    with zipfile.ZipFile(tmp_path / "a-2024-001-0-3.csv.zip", "w") as z:
        z.writestr("a-2024-001-0-3.csv", log)
    (tmp_path / "notes.txt.gz").write_bytes(gzip.compress(b"pilot notes"))  # not a log: skipped, as notes are
    assert run(tmp_path, "--out", tmp_path / "out") == 1
    err = capsys.readouterr().err
    for name, tool in (("a-2024-001-0-1.csv.gz", "gunzip"), ("a-2024-001-0-2.csv.bz2", "bunzip2"),
                       ("a-2024-001-0-3.csv.zip", "unzip")):
        line = next(l for l in err.splitlines() if name in l)
        assert "compressed" in line and f"({tool} {name})" in line, line
    assert "notes.txt.gz" not in err
    [parquet] = (tmp_path / "out").glob("ok-*/raw/*.parquet")
    assert pq.read_table(parquet).num_rows == 2


def test_unrecognised_file_named_explicitly_is_rejected_but_skipped_in_folders(tmp_path, capsys):
    logs = tmp_path / "logs"
    logs.mkdir()
    note = logs / "notes.txt"
    note.write_text("pilot notes\n")
    (logs / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n1700000004.0,2.5\n")
    assert run(logs, "--out", tmp_path / "out1") == 0
    assert "notes.txt" not in capsys.readouterr().err
    assert run(note, "--out", tmp_path / "out2") == 1
    assert "notes.txt" in capsys.readouterr().err


def test_a_folder_holding_no_log_is_named_not_passed_as_done(tmp_path, capsys):
    """The wrong folder in a scheduled command (an empty one, or one of notes) exits 1 naming it,
    and the logs of the other inputs are still read."""
    notes, empty, logs = tmp_path / "notes", tmp_path / "empty", tmp_path / "logs"
    for d in (notes, empty, logs):
        d.mkdir()
    (notes / "pilot.txt").write_text("pilot notes\n")
    (logs / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n1700000004.0,2.5\n")
    assert run(notes, empty, logs, "--out", tmp_path / "out") == 1
    err = capsys.readouterr().err.splitlines()
    assert any("notes" in l and "no glider logs in this folder (1 other file" in l for l in err), err
    assert any("empty" in l and "no glider logs in this folder (no files" in l for l in err), err
    assert not any("logs" in l.split(":")[1] for l in err if l.startswith("gliderlog: rejected")), err
    [parquet] = (tmp_path / "out").glob("ok-*/raw/*.parquet")
    assert pq.read_table(parquet).num_rows == 2
    # a folder of logs named again inside another input is not empty: its logs were read
    assert run(logs, logs / ".", "--out", tmp_path / "out2") == 0


def test_a_csv_of_its_header_only_is_kept_and_flagged(tmp_path):
    """An export that stopped before its data: not a reject (its columns are read), but said, where
    a binary log of no record (a science computer left idle) is not."""
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n")
    (logs / "ok-2024-001-0-1.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n")
    assert run(logs, "--out", tmp_path / "out") == 0
    flags = {p.name.split(".")[0][-1]: json.loads(read_footer(p)["gliderlog.flags"])
             for p in (tmp_path / "out").glob("*/raw/*.parquet")}
    assert flags == {"0": ["no records: the file holds its header row only"], "1": []}, flags
    [report] = (tmp_path / "out").glob("*/report.json")
    counts = json.loads(report.read_text())["counts"]
    assert counts["flagged"] == 1 and counts["records"] == 1, counts


def test_truncated_binary_is_rejected_and_earlier_outputs_survive(real_logs, tmp_path):
    src = real_logs / "SECOORA__GUTILS" / "modena-2015-174-7-0.dbd"
    logs = tmp_path / "logs"
    shutil.copytree(real_logs / "SECOORA__GUTILS" / "cache", logs / "cache")
    shutil.copy(src, logs)
    out = tmp_path / "out"
    assert run(logs, "--out", out) == 0
    [first] = out.glob("*/raw/*.parquet")
    before = first.read_bytes()
    # the same file now half-written: header only
    (logs / src.name).write_bytes(src.read_bytes()[:300])
    assert run(logs, "--out", out) == 1
    assert first.read_bytes() == before
    assert not list(out.rglob("*.tmp"))


def test_a_big_endian_log_cut_at_a_record_boundary_is_flagged_and_kept(real_logs, tmp_path):
    """Cut exactly after a record, a binary log decodes cleanly; a big-endian one then lacks the 'X'
    its firmware closes it with, and the file is flagged (its records kept). A little-endian log
    ends with its last record: nothing is claimed for it."""
    big = real_logs / "SECOORA__GUTILS" / "modena-2015-174-7-0.dbd"
    little = real_logs / "c-proof__pyglider" / "unit_997-2022-142-0-0.dbd"
    logs = tmp_path / "logs"
    shutil.copytree(real_logs / "SECOORA__GUTILS" / "cache", logs / "cache")
    shutil.copy(little, logs)
    data = big.read_bytes()
    assert data.endswith(b"X")
    (logs / big.name).write_bytes(data[:-1])  # every record, without the end marker
    intact = tmp_path / "intact"
    intact.mkdir()
    shutil.copy(big, intact)
    assert run(logs, "--out", tmp_path / "out", "--cache-dir", real_logs / "c-proof__pyglider" / "cache") == 0
    assert run(intact, "--out", tmp_path / "ref", "--cache-dir", logs / "cache") == 0
    flags = {p.name: json.loads(read_footer(p)["gliderlog.flags"]) for p in (tmp_path / "out").glob("*/raw/*.parquet")}
    marked = lambda fs: any(f.startswith("no end-of-data marker") for f in fs)  # noqa: E731
    assert {name.split("-")[0]: marked(fs) for name, fs in flags.items()} == {"modena": True, "unit_997": False}, flags
    [ref] = (tmp_path / "ref").glob("*/raw/*.parquet")
    assert not marked(json.loads(read_footer(ref)["gliderlog.flags"]))
    [got] = (tmp_path / "out").glob("modena*/raw/*.parquet")
    pd.testing.assert_frame_equal(pq.read_table(got).to_pandas(), pq.read_table(ref).to_pandas())


def test_clock_going_backwards_is_flagged_and_kept(tmp_path):
    log = tmp_path / "ok-2024-001-0-0.csv"
    log.write_text(
        "timeofday,depth,roll,pitch,hspeed,latitude,longitude,gps_status,gps_accuracy\n"
        "1700000008.0,1.5,0.01,-0.4,0.3,,,,\n1700000004.0,2.5,0.02,-0.45,0.31,,,,\n1700000012.0,3.5,0.02,-0.45,0.31,,,,\n"
    )
    assert run(log, "--out", tmp_path / "out") == 0
    [parquet] = (tmp_path / "out").glob("*/raw/*.parquet")
    assert pq.read_metadata(parquet).num_rows == 3
    flags = json.loads(read_footer(parquet)["gliderlog.flags"])
    assert flags == ["clock goes backwards 1 times (first after record 1)"]
    report = json.loads((parquet.parents[1] / "report.json").read_text())
    assert report["counts"]["flagged"] == 1


def test_a_deployment_folder_holding_tables_of_other_logs_is_left_as_it_was(tmp_path, capsys):
    """Navigation and replay read every table in raw/: a second mission whose first record falls in
    the same minute (a simulator run again with fewer days, a log removed from the input) would
    have been navigated with the first one's leftover tables. The run names the folder and leaves it."""
    rows = "m_present_time,m_depth\n{t},1.5\n{t},1.5\n{t2},2.5\n"
    first, second = tmp_path / "first", tmp_path / "second"
    for d in (first, second):
        d.mkdir()
    (first / "g-2024-001-0-0.csv").write_text(rows.format(t=1700000000.0, t2=1700000004.0))
    (first / "g-2024-001-0-1.csv").write_text(rows.format(t=1700000600.0, t2=1700000604.0))
    (second / "g-2024-001-0-0.csv").write_text(rows.format(t=1700000000.0, t2=1700000008.0))
    out = tmp_path / "out"
    assert run(first, "--out", out) == 0
    [folder] = [p for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")]
    before = {p.name: p.read_bytes() for p in (folder / "raw").iterdir()}
    assert len(before) == 2

    assert run(second, "--out", out) == 1
    line = next(l for l in capsys.readouterr().err.splitlines() if folder.name in l)
    assert "g-2024-001-0-1.csv.parquet" in line and "not among this run's inputs" in line, line
    assert {p.name: p.read_bytes() for p in (folder / "raw").iterdir()} == before
    assert json.loads((out / "report.json").read_text())["rejects"][0]["source"] == str(folder)

    # the same logs again are not other logs; the stale reject's report goes with it
    assert run(first, "--out", out) == 0
    assert not (out / "report.json").exists()
    shutil.rmtree(folder)
    assert run(second, "--out", out) == 0
    assert pq.read_table(next((folder / "raw").glob("*.parquet"))).column("m_present_time").to_pylist()[1] == 1700000008.0


def test_many_byte_identical_copies_are_counted_on_stderr_and_each_listed_in_the_report(tmp_path, capsys):
    """A copied or moved inbox repeats every log: stderr names a few and counts the rest."""
    logs, backup = tmp_path / "logs", tmp_path / "logs" / "backup"
    backup.mkdir(parents=True)
    for k in range(8):
        text = f"m_present_time,m_depth\n{1700000000.0 + 600 * k},1.5\n{1700000000.0 + 600 * k},1.5\n{1700000004.0 + 600 * k},2.5\n"
        (logs / f"g-2024-001-0-{k}.csv").write_text(text)
        (backup / f"g-2024-001-0-{k}.csv").write_text(text)
    assert run(logs, "--out", tmp_path / "out") == 0
    err = [l for l in capsys.readouterr().err.splitlines() if l.startswith("gliderlog: skipped")]
    assert len(err) == 6 and "3 more byte-identical copies" in err[-1], err
    [report] = (tmp_path / "out").glob("g-*/report.json")
    skipped = json.loads(report.read_text())["copies_skipped"]
    assert sorted(Path(c["source"]).name for c in skipped) == sorted(f"g-2024-001-0-{k}.csv" for k in range(8))
    assert all(Path(c["source"]).parent == backup for c in skipped)


def test_a_pipe_named_like_a_log_is_rejected_not_waited_on(tmp_path, capsys):
    """Opening a FIFO blocks until something writes to it: one in an input folder (or named
    itself) is rejected as not a regular file, and the logs beside it are read."""
    import os
    import subprocess
    import sys

    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n1700000004.0,2.5\n")
    os.mkfifo(logs / "unit_01-2024-001-0-1.dbd")
    for target in (logs, logs / "unit_01-2024-001-0-1.dbd"):
        out = tmp_path / f"out-{target.name}"
        done = subprocess.run([sys.executable, "-m", "gliderlog", "ingest", str(target), "--out", str(out), "--quiet"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 1, done.stderr
        assert "unit_01-2024-001-0-1.dbd: not a regular file" in done.stderr, done.stderr
    assert pq.read_table(next((tmp_path / "out-logs").glob("ok-*/raw/*.parquet"))).num_rows == 2


def test_a_sensor_named_time_is_rejected_in_every_format_and_the_other_logs_are_read(tmp_path, capsys):
    """`time` is the column every raw table starts with: a CSV column, a DBA label or a cached
    sensor list naming a sensor so is a clear reject (it was an internal error), the rest read."""
    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim), "--days", "0.1", "--format", "dbd,dba", "--quiet"]) == 0
    flight = sorted((sim / "dbd").glob("*.dbd"))[0]
    cases = {}
    csv = tmp_path / "csv"
    csv.mkdir()
    (csv / "unit_02-2024-001-0-0.csv").write_text("m_present_time,time,m_depth\n1700000000.0,1.0,1.5\n1700000000.0,1.0,1.5\n1700000004.0,2.0,2.5\n")
    cases["csv"] = csv / "unit_02-2024-001-0-0.csv"
    dba = tmp_path / "dba"
    dba.mkdir()
    src = sorted((sim / "dba").glob("*.dba"))[0]
    lines = src.read_bytes().split(b"\n")
    at = next(i for i, line in enumerate(lines) if b"m_present_time" in line.split())
    lines[at] = lines[at].replace(b"m_depth ", b"time ", 1)
    (dba / src.name).write_bytes(b"\n".join(lines))
    cases["dba"] = dba / src.name
    binary = tmp_path / "binary"
    (binary / "cache").mkdir(parents=True)
    shutil.copy(flight, binary)
    for cac in (sim / "cache").iterdir():
        text = cac.read_text().splitlines()
        text = [line.replace(" m_depth m", " time m") if line.rstrip().endswith(" m_depth m") else line for line in text]
        (binary / "cache" / cac.name).write_text("\n".join(text) + "\n")
    cases["binary"] = binary / flight.name
    good = tmp_path / "good"
    good.mkdir()
    (good / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n1700000004.0,2.5\n")
    for kind, bad in cases.items():
        out = tmp_path / f"out-{kind}"
        capsys.readouterr()
        assert main(["ingest", str(bad.parent), str(good), "--out", str(out), "--cache-dir", str(bad.parent / "cache"),
                     "--quiet"]) == 1, kind
        err = capsys.readouterr().err
        assert f"rejected {bad}: sensor name(s) given twice: time" in err, (kind, err)
        assert "internal error" not in err
        assert pq.read_table(next(out.glob("ok-*/raw/*.parquet"))).num_rows == 2, kind


def test_a_csv_export_padded_after_its_commas_or_with_iso_times_navigates_as_the_plain_one(tmp_path):
    """"a, b, c" (as spreadsheets write) named the columns " b" and read their values as text: a
    mapped export lost its fixes, one with Slocum's names was an internal error. ISO 8601 times
    ("2025-05-01T00:00:04.090Z") in the time column were dropped as no time at all."""
    import datetime

    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim), "--days", "0.2", "--format", "csv", "--quiet"]) == 0
    [plain] = sorted((sim / "csv").glob("*.csv"))[:1]
    lines = plain.read_bytes().split(b"\n")
    variants = {"plain": plain.read_bytes(), "padded": b"\n".join(line.replace(b",", b", ") for line in lines)}
    iso = [lines[0]]
    for line in lines[1:]:
        if line:
            t, rest = line.split(b",", 1)
            when = datetime.datetime.fromtimestamp(float(t), datetime.timezone.utc)
            iso.append(when.strftime("%Y-%m-%dT%H:%M:%S.%fZ").encode() + b"," + rest)
    variants["iso"] = b"\n".join(iso) + b"\n"
    got = {}
    for name, data in variants.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / plain.name).write_bytes(data)
        out = tmp_path / f"out-{name}"
        assert main(["process", str(tmp_path / name), "--out", str(out), "--quiet"]) == 0, name
        [dep] = [d for d in out.iterdir() if (d / "report.json").is_file()]
        report = json.loads((dep / "report.json").read_text())
        assert report["counts"]["flagged"] == 0 and report["navigation"]["fixes"]["valid"] > 0, (name, report["counts"])
        got[name] = pd.read_parquet(dep / "navigation" / "trajectory.parquet")
    pd.testing.assert_frame_equal(got["padded"], got["plain"])
    t_iso, t_plain = (got[k]["time"].astype("int64").to_numpy() for k in ("iso", "plain"))
    assert abs(t_iso - t_plain).max() <= 1_000  # ns: the text's microseconds
    pd.testing.assert_frame_equal(got["iso"].drop(columns="time"), got["plain"].drop(columns="time"), atol=1e-6)
    # the dbd2csv style, Slocum's names, padded
    (tmp_path / "slocum").mkdir()
    (tmp_path / "slocum" / "ok-2024-001-0-0.csv").write_text("m_present_time, m_depth\n1700000000.0, 1.5\n1700000000.0, 1.5\n1700000004.0, 2.5\n")
    assert run(tmp_path / "slocum", "--out", tmp_path / "out-slocum") == 0
    table = pq.read_table(next((tmp_path / "out-slocum").glob("ok-*/raw/*.parquet")))
    assert table.column_names == ["time", "m_present_time", "m_depth"] and table.column("m_depth").to_pylist() == [1.5, 2.5]


def test_a_cache_whose_lines_were_swapped_is_flagged_by_its_crc(tmp_path):
    """A cache of the right shape but edited (two sensor lines of one size swapped) decodes, each
    value under the other's name: its Slocum CRC no longer is its name, so the file is flagged
    (it was read silently, latitudes of -12224). The glider's own caches are not flagged."""
    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim), "--days", "0.1", "--quiet"]) == 0
    flight = sorted((sim / "dbd").glob("*.dbd"))[0]
    logs = tmp_path / "logs"
    (logs / "cache").mkdir(parents=True)
    shutil.copy(flight, logs)
    for cac in (sim / "cache").iterdir():
        lines = cac.read_text().splitlines(keepends=True)
        if not any(line.split()[-2:] == ["m_gps_lat", "lat"] for line in lines):  # the science log's
            shutil.copy(cac, logs / "cache")
            continue
        i = next(k for k, line in enumerate(lines) if line.split()[-2:] == ["m_gps_lat", "lat"])
        j = next(k for k, line in enumerate(lines) if line.split()[-2:] == ["m_gps_lon", "lon"])
        a, b = lines[i].rsplit(" ", 2), lines[j].rsplit(" ", 2)
        lines[i], lines[j] = f"{a[0]} {b[1]} {b[2]}", f"{b[0]} {a[1]} {a[2]}"
        (logs / "cache" / cac.name).write_text("".join(lines))
    for folder, cache, flagged in ((sim / "dbd", sim / "cache", False), (logs, logs / "cache", True)):
        out = tmp_path / f"out-{folder.name}"
        assert run(folder, "--out", out, "--cache-dir", cache) == 0
        [report] = out.glob("*/report.json")
        flags = [fl for f in json.loads(report.read_text())["files"] if f["source"].endswith(flight.name)
                 for fl in f["flags"]]
        assert any("is not what the header's sensor_list_crc" in fl for fl in flags) == flagged, flags


def test_a_merged_dba_has_each_clock_checked_on_its_own(tmp_path):
    """A merged DBA (flight rows, then science rows) whose flight clock steps back is flagged
    naming that clock and the file's record; the step from the last flight row to the first
    science row is no clock going backwards. Merged files had no clock check at all."""
    from gliderlog.simulate.dba_writer import write_dba
    from gliderlog.simulate.files import merged_table
    from gliderlog.simulate.mission import simulate_mission

    seg = simulate_mission(0.2, 4).segments[0]
    clocks = []
    for case in ("as logged", "stepped"):
        if case == "stepped":
            seg.flight.columns["m_present_time"][41:] -= 100.0  # a clock set back 100 s at the 42nd record
        (tmp_path / case).mkdir()
        write_dba(merged_table(seg.flight, seg.science, (None, None)), tmp_path / case / f"{seg.name}.dba")
        assert run(tmp_path / case, "--out", tmp_path / f"out {case}") == 0
        [p] = (tmp_path / f"out {case}").glob("*/raw/*.parquet")
        clocks.append([f for f in json.loads(read_footer(p).get("gliderlog.flags", "[]")) if "backwards" in f])
    assert clocks[0] == [] and len(clocks[1]) == 1, clocks
    assert clocks[1][0].startswith("m_present_time goes backwards 1 times (first after record 41)"), clocks


@pytest.mark.parametrize("mapping, why", [
    ("not = toml = at all", "cannot be read"),
    ('name = "x"\ntime = "timeofday"\n', "no [columns.NAME] tables"),
    ('time = "timeofday"\n[columns.timeofday]\nunits = "s"\n', "lacks its sensor"),
    ('time = "clock"\n[columns.timeofday]\nsensor = "m_present_time"\n', "names none of its columns"),
])
def test_a_broken_csv_mapping_rejects_the_csv_that_needs_it_naming_the_mapping(tmp_path, monkeypatch, capsys, mapping, why):
    """A mapping file that cannot be used (not TOML, no columns, no sensor, a time column it does
    not have) had failed the whole run with a traceback, the binary logs beside the CSV unread."""
    import gliderlog.ingest.csv as gl_csv

    maps = tmp_path / "mappings"
    maps.mkdir()
    (maps / "broken.toml").write_text(mapping)
    monkeypatch.setattr(gl_csv, "MAPPINGS_DIR", maps)
    inputs = tmp_path / "in"
    inputs.mkdir()
    (inputs / "ok-2024-001-0-0.csv").write_text("timeofday,depth\n1700000000.0,1.5\n")
    shutil.copytree(SAMPLE / "dbd", inputs / "dbd")
    shutil.copytree(SAMPLE / "cache", inputs / "cache")
    assert run(inputs, "--out", tmp_path / "out") == 1
    line = next(l for l in capsys.readouterr().err.splitlines() if "ok-2024-001-0-0.csv" in l)
    assert "broken.toml" in line and why in line, line
    assert len(list((tmp_path / "out").glob("sim_unit_01-*/raw/*.parquet"))) == len(list((SAMPLE / "dbd").iterdir()))


def test_reports_name_every_source_by_its_absolute_path(tmp_path, monkeypatch):
    """Sources were written as typed (relative to where the run started): a later run started in
    another folder took a reject's file for gone and dropped it from OUT/report.json, and process
    and watch wrote the same reject two ways."""
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n")
    (logs / "junk-2024-001-0-0.dbd").write_bytes(b"not a log")
    (logs / "copy").mkdir()
    (logs / "copy" / "ok-2024-001-0-0.csv").write_text("m_present_time,m_depth\n1700000000.0,1.5\n1700000000.0,1.5\n")
    monkeypatch.chdir(tmp_path)
    assert run("logs", "--out", "out") == 1
    [dep] = [d for d in (tmp_path / "out").iterdir() if d.is_dir() and not d.name.startswith(".")]
    report = json.loads((dep / "report.json").read_text())
    sources = [f["source"] for f in report["files"]] + [r["source"] for r in report["rejects"]] + \
        [c[k] for c in report["copies_skipped"] for k in ("source", "same_as")]
    unassigned = json.loads((tmp_path / "out" / "report.json").read_text())["rejects"] \
        if (tmp_path / "out" / "report.json").exists() else []
    sources += [r["source"] for r in unassigned]
    assert len(sources) >= 4 and all(Path(s).is_absolute() and Path(s).exists() for s in sources), sources
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    other = tmp_path / "other"
    other.mkdir()
    (other / "b-2024-002-0-0.csv").write_text("m_present_time,m_depth\n1700090000.0,1.5\n1700090000.0,1.5\n")
    run(other, "--out", tmp_path / "out")
    after = json.loads((tmp_path / "out" / "report.json").read_text())["rejects"] if unassigned else []
    assert [r["source"] for r in after] == [r["source"] for r in unassigned]


@pytest.mark.parametrize("layout", ["card", "pyglider", "beside"])
def test_caches_are_found_where_gliders_and_other_tools_keep_them(tmp_path, layout):
    """A flight card copied whole (Main_board/LOGS beside Main_board/STATE/CACHE), pyglider's
    example layout (a `cac/` folder beside the logs' folder), and the caches among the logs: each
    was 'cache ... not found' with the cache in the input folder, every log rejected."""
    sample = SAMPLE
    logs_dir, cache_dir = {"card": ("Main_board/LOGS", "Main_board/STATE/CACHE"),
                           "pyglider": ("realtime_raw", "cac"), "beside": ("logs", "logs")}[layout]
    (tmp_path / "in" / logs_dir).mkdir(parents=True)
    (tmp_path / "in" / cache_dir).mkdir(parents=True, exist_ok=True)
    for log in (sample / "dbd").iterdir():
        shutil.copy(log, tmp_path / "in" / logs_dir)
    for cac in (sample / "cache").glob("*.cac"):
        shutil.copy(cac, tmp_path / "in" / cache_dir / cac.name.upper())
    assert run(tmp_path / "in", "--out", tmp_path / "out") == 0
    assert len(list((tmp_path / "out").glob("*/raw/*.parquet"))) == len(list((sample / "dbd").iterdir()))


def test_a_state_folder_linked_to_itself_is_searched_once(tmp_path, capsys):
    """A flight card's STATE/CACHE is looked for one level down: a `state` link to its own folder
    had the search go round it ~40 times (every one named in the reject) until the system refused."""
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(sorted((SAMPLE / "dbd").glob("*.dbd"))[0], logs)
    (logs / "state").symlink_to(".")
    (logs / "cache").mkdir()  # without the log's cache
    assert run(logs, "--out", tmp_path / "out") == 1
    line = next(l for l in capsys.readouterr().err.splitlines() if "not found" in l)
    assert line.count("/state/") == 1, line  # state/cache, once
