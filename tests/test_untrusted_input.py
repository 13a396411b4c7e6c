"""Untrusted and damaged input (issue 9): names from headers never leave --out, records with
impossible times or readings never name, split or reach navigation and the replay, absurd header
counts are a clear error. Every case starts from the simulator's files and damages one thing."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.ingest.parquet import read_footer

UNSAFE_NAMES = {
    "traversal": "../../../../srv/elsewhere/x-2016-252-1-0",
    "absolute": "/srv/elsewhere/x-2016-252-1-0",
    "nul": "sim\0unit-2025-121-0-0",
    "long": "a" * 300 + "-2025-121-0-0",
    "dot first": ".sim_unit_01-2025-121-0-0",
    "space": "sim unit-2025-121-0-0",
}
NAME_FIELD = {"dbd": "full_filename", "dba": "filename"}


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "--out", str(out), "--days", "0.25", "--format", "dbd,dba,csv", "--quiet"]) == 0
    return out


def _header_end(data: bytes) -> int:
    n_tags = int(data.split(b"num_ascii_tags:", 1)[1].split(b"\n", 1)[0])
    pos = 0
    for _ in range(n_tags):
        pos = data.index(b"\n", pos) + 1
    return pos


def with_header(data: bytes, key: str, value: str) -> bytes:
    """The file with header line `key:` given `value` (the rest of the file as it was)."""
    end = _header_end(data)
    lines = data[:end].split(b"\n")
    i = next(i for i, line in enumerate(lines) if line.split(b":", 1)[0].strip() == key.encode())
    lines[i] = key.encode() + b": " + value.encode("latin-1")
    return b"\n".join(lines) + data[end:]


def _tree(root: Path, out: Path) -> dict[str, bytes]:
    """Every path under root but `out` itself, its contents and the folders leading to it."""
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in root.rglob("*") if not (p.is_relative_to(out) or out.is_relative_to(p))}


def _rejects(out: Path) -> dict[str, str]:
    found = {}
    for report in out.rglob("report.json"):
        for r in json.loads(report.read_text()).get("rejects", []):
            found[Path(r["source"]).name] = r["reason"]
    return found


def _inbox(sim: Path, root: Path, damaged: dict[str, bytes], fmt: str = "dbd") -> Path:
    """An inbox with the simulated files of one format (and the caches), `damaged` name -> bytes added."""
    inbox = root / "inbox"
    shutil.copytree(sim / fmt, inbox / fmt)
    if fmt == "dbd":
        shutil.copytree(sim / "cache", inbox / "cache")
    for name, data in damaged.items():
        (inbox / "damaged").mkdir(parents=True, exist_ok=True)
        (inbox / "damaged" / name).write_bytes(data)
    return inbox


@pytest.mark.parametrize("fmt", ["dbd", "dba"])
@pytest.mark.parametrize("case", sorted(UNSAFE_NAMES))
@pytest.mark.parametrize("command", ["process", "watch"])
def test_an_unsafe_header_name_is_rejected_and_nothing_is_written_outside_out(sim, tmp_path, fmt, case, command):
    source = sorted((sim / fmt).glob(f"*.{fmt}"))[0]
    damaged = with_header(source.read_bytes(), NAME_FIELD[fmt], UNSAFE_NAMES[case])
    inbox = _inbox(sim, tmp_path / "work", {source.name: damaged}, fmt)
    out = tmp_path / "work" / "a" / "b" / "out"
    before = _tree(tmp_path, out)
    args = ["process", str(inbox)] if command == "process" else ["watch", str(inbox), "--once", "--settle", "0"]
    assert main([*args, "--out", str(out), "--quiet"]) == 1
    assert _tree(tmp_path, out) == before  # inputs untouched, nothing created beside or above out
    reason = _rejects(out)[source.name]
    assert "unsafe" in reason and "name" in reason, reason
    assert all(p.resolve().is_relative_to(out.resolve()) for p in out.rglob("*"))
    (deployment,) = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    assert deployment.name.startswith("sim_unit_01-")  # the good files went on
    assert (deployment / "navigation" / "trajectory.parquet").is_file()


def test_csv_names_come_from_the_file_name_made_safe(sim, tmp_path):
    inbox = tmp_path / "in"
    inbox.mkdir()
    csv = sorted((sim / "csv").glob("*.csv"))[0]
    shutil.copy(csv, inbox / "my export (2).csv")  # an operator's file names: made safe segment names
    shutil.copy(csv, inbox / "sea glider-2025-121-0-0.csv")
    out = tmp_path / "out"
    assert main(["ingest", str(inbox), "--out", str(out), "--quiet"]) == 0
    assert sorted(p.relative_to(out).parts[0::2] for p in out.glob("*/raw/*.parquet")) == [
        ("sea_glider-20250501T0000", "sea_glider-2025-121-0-0.csv.parquet"),
        ("unknown-20250501T0000", "my_export_2_.csv.parquet")]


@pytest.mark.parametrize("fmt", ["dbd", "dba"])
@pytest.mark.parametrize("command", ["process", "watch"])
def test_names_differing_only_in_case_never_share_an_output(sim, tmp_path, fmt, command):
    source = sorted((sim / fmt).glob(f"*.{fmt}"))[0]
    shouted = with_header(source.read_bytes(), NAME_FIELD[fmt], source.stem.upper())
    inbox = _inbox(sim, tmp_path, {source.name: shouted}, fmt)
    out = tmp_path / "out"
    args = ["process", str(inbox)] if command == "process" else ["watch", str(inbox), "--once", "--settle", "0"]
    assert main([*args, "--out", str(out), "--quiet"]) == 1
    (deployment,) = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    assert deployment.name.startswith("sim_unit_01-")  # the spelling most files use
    raw = sorted(p.name.casefold() for p in (deployment / "raw").glob("*.parquet"))
    assert len(raw) == len(set(raw)) == len([p for p in (sim / fmt).iterdir() if p.suffix[1:] in ("dbd", "ebd", "dba")])
    (reason,) = _rejects(out).values()
    assert "differs only in letter case" in reason


def _raw_bytes(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.glob("*/raw/*.parquet")}


@pytest.mark.parametrize("command", ["process", "watch"])
def test_a_byte_identical_copy_is_read_once_and_is_not_a_reject(sim, tmp_path, command):
    """A backup copy beside the original (here in a folder that sorts first) is the same file: the
    run succeeds, the report names the copy and what it copies, the raw tables are those of a run
    without it. A copy with other content is still a conflict: rejected, naming both."""
    inbox = _inbox(sim, tmp_path, {})
    original = sorted((inbox / "dbd").glob("*.dbd"))[1]
    clean = tmp_path / "clean"
    assert main(["process", str(inbox), "--out", str(clean), "--quiet"]) == 0
    out = tmp_path / "out"
    run = (lambda: main(["process", str(inbox), "--out", str(out), "--quiet"])) if command == "process" else \
        (lambda: main(["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--quiet"]))
    if command == "watch":  # the original processed in an earlier pass, the copy arriving later
        assert run() == 0
    backup = inbox / "0backup"
    backup.mkdir()
    copy = backup / original.name
    shutil.copy2(original, copy)
    assert run() == 0
    assert _raw_bytes(out) == _raw_bytes(clean)
    (report,) = [json.loads(r.read_text()) for r in out.glob("*/report.json")]
    assert report["rejects"] == [] and report["counts"]["copies_skipped"] == 1
    (skipped,) = report["copies_skipped"]
    if command == "watch":  # the log in place stays the source; process reads the first it finds
        original, copy = original.resolve(), copy.resolve()
        assert skipped == {"source": str(copy), "same_as": str(original)}
    else:
        assert {skipped["source"], skipped["same_as"]} == {str(copy), str(original)}
    assert skipped["source"] not in {f["source"] for f in report["files"]}
    assert skipped["same_as"] in {f["source"] for f in report["files"]}
    data = bytearray(original.read_bytes())
    data[-100] ^= 0xFF
    copy.write_bytes(bytes(data))
    assert run() == 1
    (reason,) = _rejects(out).values()
    assert "with other content" in reason and original.name in reason
    if command == "watch":
        assert _raw_bytes(out) == _raw_bytes(clean)  # the log in place is kept, not replaced by the other


@pytest.mark.parametrize("fmt", ["dbd", "dba", "csv"])
def test_a_sensor_name_no_slocum_sensor_has_is_flagged_naming_it_and_the_rest_kept(sim, tmp_path, fmt):
    """Damage in a label line (dba, dbd2csv) or a cache (dbd) can leave a name no Slocum sensor has
    (here m_depth as m_d\u00e9pth): the file is kept under the names as read and flagged with the odd
    name, so that an operator learns why that segment has no m_depth. (A byte that is not UTF-8 at
    all is a rejection: Arrow and xarray-dbd name columns with text only.)"""
    inbox = tmp_path / "inbox"
    odd = "m_d\u00e9pth".encode()
    if fmt == "csv":  # dbd2csv: Slocum's names in the header row
        inbox.mkdir()
        rows = "1746057600.0,1.5,0.01\n1746057604.0,2.5,0.02\n"
        (inbox / "a-2025-121-0-0.csv").write_bytes(b"m_present_time," + odd + b",m_roll\n" + rows.encode())
        (inbox / "a-2025-121-0-1.csv").write_text("m_present_time,m_depth,m_roll\n" + rows)
    else:
        shutil.copytree(sim / fmt, inbox / fmt)
        if fmt == "dbd":
            shutil.copytree(sim / "cache", inbox / "cache")
        damaged = [p for p in (inbox / "cache").iterdir() if b" m_depth " in p.read_bytes()] if fmt == "dbd" \
            else sorted((inbox / fmt).glob("*.dba"))[:1]
        assert damaged
        for p in damaged:
            p.write_bytes(p.read_bytes().replace(b" m_depth ", b" " + odd + b" ", 1))
    out = tmp_path / "out"
    assert main(["ingest", str(inbox), "--out", str(out), "--quiet"]) == 0
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    files = json.loads((deployment / "report.json").read_text())["files"]
    flagged = [f for f in files if any("a Slocum name never has" in x for x in f["flags"])]
    assert flagged and all("pth'" in " ".join(f["flags"]) for f in flagged), [f["flags"] for f in files]
    assert len(flagged) < len(files)  # files whose names are intact (another segment, the science log) are not
    for f in flagged:
        names = pq.read_schema(deployment / f["output"]).names
        assert "m_depth" not in names and any(n.startswith("m_d") and n.endswith("pth") for n in names)


def test_a_cache_byte_that_is_not_text_rejects_its_logs_naming_the_cache_and_line(sim, tmp_path):
    inbox = _inbox(sim, tmp_path, {})
    [cac] = [p for p in (inbox / "cache").iterdir() if b" m_depth " in p.read_bytes()]
    data = cac.read_bytes()
    cac.write_bytes(data.replace(b" m_depth ", b" \xf5_depth ", 1))
    line = data[:data.index(b" m_depth ")].count(b"\n") + 1
    out = tmp_path / "out"
    assert main(["ingest", str(inbox), "--out", str(out), "--quiet"]) == 1
    rejects = _rejects(out)
    assert rejects and all(n.endswith(".dbd") for n in rejects), rejects  # the science logs use the other cache
    for reason in rejects.values():
        assert reason == f"its cache {cac.name} has a byte that is not text (0xf5, line {line} of its sensor list): " \
                         "a damaged cache", reason


def _rows_changed(data: bytes, change) -> bytes:
    """The DBA with each data row (after the header and the three label lines) passed through `change`."""
    head_end = _header_end(data)
    labels_end = head_end
    for _ in range(3):
        labels_end = data.index(b"\n", labels_end) + 1
    return data[:labels_end] + b"\n".join(change(r) if r else r for r in data[labels_end:].split(b"\n"))


DBA_VARIANTS = {
    # CRLF line ends (dbd2asc on Windows, a transfer in text mode) had left each data line's trailing
    # space before the '\r', unseen: every file was rejected with one column too many
    "windows": lambda d: d.replace(b"\n", b"\r\n"),
    # tabs, runs of blanks, a blank leading each row (an editor, `column -t`): rejected, "Expected
    # 34 columns, got 67"; a UTF-8 mark before the header: not taken for a log at all
    "tabs": lambda d: _rows_changed(d, lambda r: r.replace(b" ", b"\t")),
    "double spaces": lambda d: _rows_changed(d, lambda r: r.replace(b" ", b"  ")),
    "leading blank": lambda d: _rows_changed(d, lambda r: b" " + r),
    "utf-8 mark": lambda d: b"\xef\xbb\xbf" + d,
}


@pytest.mark.parametrize("variant", DBA_VARIANTS)
def test_a_dba_written_otherwise_reads_as_its_twin(sim, tmp_path, variant):
    source = sorted((sim / "dba").glob("*.dba"))[0]
    for name, data in (("unix", source.read_bytes()), (variant, DBA_VARIANTS[variant](source.read_bytes()))):
        (tmp_path / name).mkdir()
        (tmp_path / name / source.name).write_bytes(data)
        assert main(["ingest", str(tmp_path / name), "--out", str(tmp_path / f"out-{name}"), "--quiet"]) == 0
    unix, other = (pq.read_table(next((tmp_path / f"out-{n}").glob("*/raw/*.parquet"))) for n in ("unix", variant))
    assert other.num_rows == unix.num_rows > 100 and other.column_names == unix.column_names
    pd.testing.assert_frame_equal(other.to_pandas(), unix.to_pandas(), check_exact=True)


def test_a_dba_of_labels_only_is_kept_as_a_log_of_no_record(sim, tmp_path):
    """A DBA cut short after its labels (dbd2asc prints a first cycle even for a log of no record):
    it had been rejected, 'unreadable data line: Empty CSV file', exit 1."""
    source = sorted((sim / "dba").glob("*.dba"))[0]
    empty = _rows_changed(source.read_bytes(), lambda r: b"")
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / source.name).write_bytes(empty.rstrip(b"\n") + b"\n")
    assert main(["ingest", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    [raw] = (tmp_path / "out").glob("*/raw/*.parquet")
    assert pq.read_metadata(raw).num_rows == 0
    assert any(f.startswith("no records") for f in json.loads(read_footer(raw)["gliderlog.flags"]))


def test_a_dba_of_several_segments_says_their_first_cycles_are_kept(sim, tmp_path):
    """dbd2asc given several logs prints each one's first cycle, and no row marks where a log
    begins: only the file's first is dropped, and the file says so."""
    source = sorted((sim / "dba").glob("*.dba"))[0]
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / source.name).write_bytes(with_header(source.read_bytes(), "num_segments", "2"))
    assert main(["ingest", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    [raw] = (tmp_path / "out").glob("*/raw/*.parquet")
    flags = json.loads(read_footer(raw)["gliderlog.flags"])
    assert any(f.startswith("2 segments in one file") for f in flags), flags


def test_a_merged_dba_whose_labels_pass_64_kib_is_still_merged(real_logs, tmp_path):
    """A full-resolution merged log (a G3's ~2,700 sensors) has label lines longer than the head
    read to identify a file: its kind had fallen back to the header's extension ('flight'), and
    navigation took its science rows for flight records (735 trajectory rows for 330)."""
    source = real_logs / "SECOORA__GUTILS" / "usf_bass_2016_252_1_8_sbd.dat"
    data = source.read_bytes()
    head_end = _header_end(data)
    names_end = data.index(b"\n", head_end)
    units_end = data.index(b"\n", names_end + 1)
    sizes_end = data.index(b"\n", units_end + 1)
    extra = 2600
    per_cycle = int(data.split(b"sensors_per_cycle:", 1)[1].split(b"\n", 1)[0])
    wide = (with_header(data[:head_end], "sensors_per_cycle", str(per_cycle + extra)).rstrip(b"\n") + b"\n"
            + data[head_end:names_end].rstrip(b" ") + b" " + b" ".join(b"c_unused_sensor_%04d" % i for i in range(extra)) + b" "
            + data[names_end:units_end].rstrip(b" ") + b" " + b"nodim " * extra
            + data[units_end:sizes_end].rstrip(b" ") + b" " + b"4 " * extra
            + b"\n" + b"\n".join(r.rstrip(b" ") + b" " + b"NaN " * extra if r.strip() else r
                                  for r in data[sizes_end + 1:].split(b"\n")))
    labels_end = wide.index(b"\n", wide.index(b"\n", wide.index(b"\n", wide.index(b"c_unused_sensor_0000")) + 1) + 1)
    assert labels_end > 1 << 16
    for name, content in (("narrow", data), ("wide", wide)):
        (tmp_path / name).mkdir()
        (tmp_path / name / source.name).write_bytes(content)
        assert main(["process", str(tmp_path / name), "--out", str(tmp_path / f"out-{name}"), "--quiet"]) == 0
    reports = [json.loads(next((tmp_path / f"out-{n}").glob("*/report.json")).read_text()) for n in ("narrow", "wide")]
    assert [r["files"][0]["kind"] for r in reports] == ["merged", "merged"]
    rows = [pq.read_metadata(next((tmp_path / f"out-{n}").glob("*/navigation/trajectory.parquet"))).num_rows
            for n in ("narrow", "wide")]
    assert rows[0] == rows[1]


@pytest.mark.parametrize("command", ["process", "watch"])
def test_deployments_that_come_to_one_name_are_one_deployment(sim, tmp_path, command):
    """A damaged open time 19 days on splits a glider's logs in two, yet the second part's first
    record (a CSV export of the first segment, filed under a later name) falls in the first part's
    minute: both are `sim_unit_01-20250501T0000`, one folder. They are one deployment, every file in
    its report. (process had placed, navigated and reported the folder twice, the second report
    losing the first part's file; watch raised KeyError: found by benchmarks/fuzz.py --seed 7.)"""
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    first, second = sorted((sim / "dba").glob("*.dba"))[:2]
    shutil.copy(first, inbox / first.name)
    damaged = with_header(second.read_bytes(), "filename", "sim_unit_01-2025-140-0-0")
    (inbox / "sim_unit_01-2025-140-0-0.dba").write_bytes(with_header(damaged, "fileopen_time", "Wed_May_20_00:00:00_2025"))
    shutil.copy(sorted((sim / "csv").glob("*.csv"))[0], inbox / "sim_unit_01-2025-140-0-1.csv")
    out = tmp_path / "out"
    args = ["process", str(inbox)] if command == "process" else ["watch", str(inbox), "--once", "--settle", "0"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    report = json.loads((deployment / "report.json").read_text())
    assert sorted(Path(f["source"]).name for f in report["files"]) == sorted(p.name for p in inbox.iterdir())
    assert sorted(p.name for p in (deployment / "raw").iterdir()) == sorted(f["output"][len("raw/"):] for f in report["files"])
    assert report["counts"]["files"] == 3
    assert (deployment / "navigation" / "trajectory.parquet").is_file()


@pytest.mark.parametrize("command", ["process", "watch"])
def test_logs_whose_records_are_years_apart_are_two_deployments(sim, tmp_path, command):
    """With its open time damaged, nothing in a header keeps a log of three years before apart from
    the others: its records do. (One deployment of both had the smoother's band span the years:
    17.6 GiB asked for, found by benchmarks/fuzz.py --seed 97.)"""
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    first, second = sorted((sim / "dba").glob("*.dba"))[:2]
    shutil.copy(first, inbox / first.name)
    head, names, rows = _dba_rows(with_header(second.read_bytes(), "fileopen_time", "damaged"))
    shift = 3 * 365 * 86400.0
    for col in ("m_present_time", "sci_m_present_time"):
        i = names.index(col)
        for r in rows:
            if r[i] != "NaN":
                r[i] = repr(float(r[i]) - shift)
    (inbox / second.name).write_bytes(_dba_bytes(head, rows))
    out = tmp_path / "out"
    args = ["process", str(inbox)] if command == "process" else ["watch", str(inbox), "--once", "--settle", "0"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    deployments = sorted(d.name for d in out.iterdir() if d.is_dir() and not d.name.startswith("."))
    assert len(deployments) == 2 and deployments[0].startswith("sim_unit_01-2022"), deployments
    assert deployments[1] == "sim_unit_01-20250501T0000"
    for name in deployments:
        report = json.loads((out / name / "report.json").read_text())
        assert report["counts"]["files"] == 1 and "error" not in report["navigation"], report["navigation"]
        assert (out / name / "navigation" / "trajectory.parquet").is_file()


# --- record times -----------------------------------------------------------------------------


def _dba_rows(data: bytes) -> tuple[bytes, list[str], list[list[str]]]:
    end = _header_end(data)
    lines = data[end:].decode().split("\n")
    names = lines[0].split()
    return data[:end] + "\n".join(lines[:3]).encode() + b"\n", names, [l.split() for l in lines[3:] if l.strip()]


def _dba_bytes(head: bytes, rows: list[list[str]]) -> bytes:
    return head + "".join(" ".join(r) + " \n" for r in rows).encode()


def _first_deployment(out: Path) -> Path:
    return min((d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")), key=lambda d: d.name)


def test_records_with_impossible_times_are_dropped_counted_and_never_name_the_deployment(sim, tmp_path):
    clean_out = tmp_path / "clean"
    assert main(["process", str(sim / "dba"), "--out", str(clean_out), "--quiet"]) == 0
    clean = _first_deployment(clean_out)

    source = sorted((sim / "dba").glob("*.dba"))[0]
    head, names, rows = _dba_rows(source.read_bytes())
    it = names.index("m_present_time")
    t = np.array([float(r[it]) for r in rows])
    bad = {5: "0", 17: "-1483228800", 40: "NaN", 77: "4102444800", 120: repr(float(t[120] + 2 * 86400))}
    assert all(np.isfinite(t[list(bad)]))  # flight rows, with a clock of their own
    for i, value in bad.items():
        rows[i][it] = value
    inbox = tmp_path / "in"
    shutil.copytree(sim / "dba", inbox)
    (inbox / source.name).write_bytes(_dba_bytes(head, rows))

    out = tmp_path / "out"
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 0
    deployments = [d.name for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    assert deployments == [clean.name]  # not <glider>-19700101T0000, not split
    report = json.loads((out / clean.name / "report.json").read_text())
    (entry,) = [f for f in report["files"] if Path(f["source"]).name == source.name]
    records = len(rows) - 2  # the two computers' first cycles, which dbd2asc prints, are no records
    assert f"dropped {len(bad)} of {records} records with implausible times" in " ".join(entry["flags"])
    assert entry["records"] == records - len(bad)  # the file's other records kept
    assert "error" not in report["navigation"] and "error" not in report["replay"]
    raw = pq.read_table(out / clean.name / "raw" / f"{source.stem}.dba.parquet")
    assert raw.num_rows == records - len(bad)
    assert raw.column("time").cast("int64").to_numpy().min() >= pq.read_table(
        clean / "raw" / f"{source.stem}.dba.parquet").column("time").cast("int64").to_numpy().min()


def test_a_log_whose_every_record_has_an_impossible_time_is_rejected_and_the_others_kept(sim, tmp_path, capsys):
    """All clocks 0 (a logger never set): nothing of it can be placed in time. It was kept as a
    file of no records with exit 0; it is a reject naming why, and the other logs are processed."""
    source = sorted((sim / "dba").glob("*.dba"))[0]
    head, names, rows = _dba_rows(source.read_bytes())
    clocks = [names.index(c) for c in ("m_present_time", "sci_m_present_time") if c in names]
    for r in rows:
        for i in clocks:
            r[i] = "0"
    inbox = tmp_path / "in"
    shutil.copytree(sim / "dba", inbox)
    (inbox / source.name).write_bytes(_dba_bytes(head, rows))
    out = tmp_path / "out"
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    records = len(rows) - 2  # the two computers' first cycles, which dbd2asc prints, are no records
    assert f"rejected {inbox / source.name}: no record has a usable time: all {records} dropped" in err, err
    dep = _first_deployment(out)
    report = json.loads((dep / "report.json").read_text())
    assert report["counts"]["files"] == len(list((sim / "dba").glob("*.dba"))) - 1
    assert not (dep / "raw" / f"{source.stem}.dba.parquet").exists()


@pytest.mark.parametrize("fileopen", ["Fri_Jan__1_00:00:00_1999", "Sun_May__1_00:00:00_2050", "garbage"])
def test_a_damaged_header_time_neither_splits_nor_names_a_deployment(sim, tmp_path, fileopen):
    clean_out = tmp_path / "clean"
    assert main(["process", str(sim / "dbd"), "--out", str(clean_out), "--quiet"]) == 0
    clean = _first_deployment(clean_out)
    inbox = _inbox(sim, tmp_path, {})
    middle = sorted((inbox / "dbd").glob("*.dbd"))[1]
    middle.write_bytes(with_header(middle.read_bytes(), "fileopen_time", fileopen))
    out = tmp_path / "out"
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 0
    assert [d.name for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")] == [clean.name]
    assert pq.read_metadata(out / clean.name / "navigation" / "trajectory.parquet").num_rows == \
        pq.read_metadata(clean / "navigation" / "trajectory.parquet").num_rows


def test_impossible_depths_and_speeds_never_reach_navigation(sim, tmp_path):
    source = sorted((sim / "dba").glob("*.dba"))[0]
    head, names, rows = _dba_rows(source.read_bytes())
    depth, speed = names.index("m_depth"), names.index("m_speed")
    hit = [i for i, r in enumerate(rows) if r[depth] != "NaN"][10:13]
    for i in hit:
        rows[i][depth], rows[i][speed] = "1e6", "50"
    inbox = tmp_path / "in"
    shutil.copytree(sim / "dba", inbox)
    (inbox / source.name).write_bytes(_dba_bytes(head, rows))
    out = tmp_path / "out"
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 0
    deployment = _first_deployment(out)
    nav = json.loads((deployment / "report.json").read_text())["navigation"]
    assert nav["impossible_readings"]["m_depth"]["dropped"] == len(hit)
    assert nav["impossible_readings"]["m_speed"]["dropped"] == len(hit)
    trajectory = pd.read_parquet(deployment / "navigation" / "trajectory.parquet")
    assert trajectory["depth_m"].max() < 1500


@pytest.mark.parametrize("key,value", [("sensors_per_cycle", "99999999"), ("sensors_per_cycle", "-5"),
                                       ("total_num_sensors", "lots"), ("state_bytes_per_cycle", "999"),
                                       ("sensor_list_factored", "7")])
def test_absurd_header_counts_are_a_clear_error_for_that_file(sim, tmp_path, key, value):
    source = sorted((sim / "dbd").glob("*.dbd"))[0]
    inbox = _inbox(sim, tmp_path, {source.name: with_header(source.read_bytes(), key, value)})
    out = tmp_path / "out"
    # its own process with a deadline: an absurd count must not become a huge allocation or loop
    done = subprocess.run([sys.executable, "-m", "gliderlog", "process", str(inbox), "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    reason = _rejects(out)[source.name]
    assert key in reason and ("implausible" in reason or "malformed" in reason), reason
    assert "Traceback" not in done.stderr


def test_a_message_time_mcap_cannot_hold_is_left_out_not_the_replay(sim, tmp_path):
    from gliderlog.replay.build import deployment_to_mcap
    from mcap.reader import make_reader

    out = tmp_path / "out"
    assert main(["process", str(sim / "dbd"), "--out", str(out), "--quiet"]) == 0
    deployment = _first_deployment(out)
    path = deployment / "navigation" / "trajectory.parquet"
    table = pq.read_table(path)
    frame = table.to_pandas()
    frame.loc[0, "time"] = pd.Timestamp("1960-01-01", tz="UTC")
    pq.write_table(pa_table_like(frame, table), path)
    mcap = deployment_to_mcap(deployment, sensors=["m_depth"])
    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/track/reconstructed"] == counts["/track/local"] == len(frame) - 1


def pa_table_like(frame: pd.DataFrame, like):
    import pyarrow as pa
    return pa.Table.from_pandas(frame, schema=like.schema, preserve_index=False)


def test_a_damaged_cache_serves_only_the_logs_that_found_it(sim, tmp_path):
    clean_out = tmp_path / "clean"
    assert main(["ingest", str(sim / "dbd"), "--out", str(clean_out), "--quiet"]) == 0
    inbox = tmp_path / "in"
    for name in ("a", "b"):  # the same mission twice, each folder with its own cache/ of the same CRCs
        shutil.copytree(sim / "dbd", inbox / name / "dbd")
        shutil.copytree(sim / "cache", inbox / name / "cache")
    for cac in (inbox / "b" / "cache").glob("*.cac"):
        lines = cac.read_bytes().splitlines(keepends=True)
        cac.write_bytes(b"".join(lines[: len(lines) // 2]))  # half the sensor list lost
    out = tmp_path / "out"
    assert main(["ingest", str(inbox / "b"), str(inbox / "a"), "--out", str(out), "--quiet", "--workers", "1"]) == 1
    rejected = {Path(r["source"]) for report in out.rglob("report.json") for r in json.loads(report.read_text())["rejects"]}
    assert rejected == set((inbox / "b" / "dbd").iterdir())  # b's logs refused, a's never read with b's lists
    assert all("damaged or foreign cache" in reason for reason in _rejects(out).values())
    good = {p.name: p for p in clean_out.glob("*/raw/*.parquet")}
    placed = {p.name: p for p in out.glob("*/raw/*.parquet")}
    for name, path in good.items():
        pd.testing.assert_frame_equal(pd.read_parquet(placed[name]), pd.read_parquet(path), obj=name)


def test_a_dba_label_giving_its_clock_4_bytes_keeps_the_clock_to_the_millisecond(sim, tmp_path):
    """The DBA text holds the clock in full; its byte-size line is only what the glider stored.
    A label of 4 for m_present_time had the clock parsed as float32: up to 64 s off, no flag."""
    source = sorted((sim / "dba").glob("*.dba"))[0]
    lines = source.read_bytes().split(b"\n")
    at = next(i for i, line in enumerate(lines) if b"m_present_time" in line.split())
    k = lines[at].split().index(b"m_present_time")
    sizes = lines[at + 2].split()
    sizes[k] = b"4"
    lines[at + 2] = b" ".join(sizes) + b" "
    for name, data in (("plain", source.read_bytes()), ("four", b"\n".join(lines))):
        (tmp_path / name).mkdir()
        (tmp_path / name / source.name).write_bytes(data)
        assert main(["ingest", str(tmp_path / name), "--out", str(tmp_path / f"out-{name}"), "--quiet"]) == 0
    plain, four = (pq.read_table(next((tmp_path / f"out-{n}").glob("*/raw/*.parquet"))) for n in ("plain", "four"))
    assert four.column("m_present_time").type == plain.column("m_present_time").type == pa.float64()
    assert four.column("time").equals(plain.column("time"))


def test_process_again_after_a_log_turned_bad_drops_its_earlier_table(sim, tmp_path, capsys):
    """The same --out processed again after a log was replaced by a damaged file: the reject is
    named, and the table its earlier content gave is gone, so navigation equals a fresh `process`
    of the inputs as they are (it had been navigated while the report listed the file as rejected)."""
    inbox = tmp_path / "in"
    shutil.copytree(sim / "dba", inbox)
    out = tmp_path / "out"
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 0
    victim = sorted(inbox.glob("*.dba"))[1]
    lines = victim.read_bytes().split(b"\n")
    at = next(i for i, line in enumerate(lines) if b"m_present_time" in line.split())
    labels = lines[at].split()
    labels[1] = labels[0]  # two sensors of one name: rejected
    lines[at] = b" ".join(labels) + b" "
    victim.write_bytes(b"\n".join(lines))
    capsys.readouterr()
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 1
    assert f"rejected {victim}" in capsys.readouterr().err
    dep = _first_deployment(out)
    assert not (dep / "raw" / f"{victim.stem}.dba.parquet").exists()
    fresh = tmp_path / "fresh"
    assert main(["process", str(inbox), "--out", str(fresh), "--quiet"]) == 1
    for table in ("fixes", "trajectory", "currents"):
        pd.testing.assert_frame_equal(pd.read_parquet(dep / "navigation" / f"{table}.parquet"),
                                      pd.read_parquet(_first_deployment(fresh) / "navigation" / f"{table}.parquet"))
    assert json.loads((dep / "report.json").read_text())["counts"]["rejected"] == 1


def test_a_mission_with_one_fix_is_processed_and_viewed_with_its_unplaced_records(tmp_path):
    """One valid fix in the whole mission: the smoother can place only the dives next to it and
    leaves the others' positions blank. `view --save` fitted its map plane over every record and
    crashed on the blanks (LinAlgError: SVD did not converge); the recording is now written."""
    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim), "--days", "1", "--seed", "3", "--format", "dba", "--quiet"]) == 0
    inbox = sim / "dba"
    kept = False
    for path in sorted(inbox.glob("*.dba")):
        head, names, rows = _dba_rows(path.read_bytes())
        if "m_gps_lat" not in names:
            continue
        cols = [names.index(c) for c in ("m_gps_lat", "m_gps_lon", "m_gps_status") if c in names]
        status = names.index("m_gps_status")
        good = [i for i, r in enumerate(rows) if r[status] == "0" and r[cols[0]].lower() != "nan"]
        keep = good[len(good) // 2] if good and not kept else None  # one fix, mid-surfacing, stays
        kept = kept or keep is not None
        for i, r in enumerate(rows):
            if i != keep:
                for c in cols:
                    r[c] = "NaN"
        path.write_bytes(_dba_bytes(head, rows))
    assert kept
    out = tmp_path / "out"
    assert main(["process", str(inbox), "--out", str(out), "--quiet"]) == 0
    dep = _first_deployment(out)
    traj = pq.read_table(dep / "navigation" / "trajectory.parquet").to_pandas()
    assert traj.lat.isna().any() and traj.lat.notna().any()  # some records placed, some not
    rrd = tmp_path / "mission.rrd"
    assert main(["view", str(dep), "--save", str(rrd)]) == 0
    assert rrd.stat().st_size > 0
