"""Ingest of the real Slocum files in ../shared/real_logs (skipped where that folder is absent)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.ingest.parquet import read_footer

NAV_SENSORS = [
    "m_present_time", "m_gps_lat", "m_gps_lon", "m_gps_status", "m_lat", "m_lon", "m_x_lmc", "m_y_lmc",
    "m_water_vx", "m_water_vy", "m_heading", "m_pitch", "m_roll", "m_depth", "m_speed", "m_gps_mag_var",
    "sci_m_present_time", "sci_water_temp", "sci_water_pressure",
]
REJECTED = {
    "02450137.tcd": "corrupt LZ4 stream",
    "01330005.tcd": "header-less fragment",
}
BINARY_SUFFIXES = {p + s for p in "demnst" for s in ("bd", "cd")}


def raw_files(out: Path) -> dict[str, Path]:
    """Source file name -> its raw Parquet, over every deployment of an ingest."""
    found = {}
    for p in out.glob("*/raw/*.parquet"):
        found[str(Path(read_footer(p)["gliderlog.source_file"]))] = p
    return found


def real_binaries(real_logs: Path) -> list[Path]:
    return sorted(p for p in real_logs.glob("*/*") if p.suffix[1:].lower() in BINARY_SUFFIXES)


def test_every_decodable_file_ingests_and_the_damaged_ones_are_rejected(real_ingest, real_logs):
    status, out = real_ingest
    assert status == 1  # something was rejected
    produced = raw_files(out)
    logs = [p for p in real_binaries(real_logs)] + list(real_logs.glob("*/*.csv")) + list(real_logs.glob("*/*.dat"))
    for log in logs:
        if log.name in REJECTED:
            assert log.name not in produced
        else:
            assert log.name in produced, f"{log} was not ingested"
    report = json.loads((out / "report.json").read_text())
    reasons = {Path(r["source"]).name: r["reason"] for r in report["rejects"]}
    for name, why in REJECTED.items():
        assert why in reasons[name]
    # The rest of each damaged file's folder still ingested.
    assert "02450137.tcd" not in produced and "01600001.dcd" in produced
    assert "01330005.tcd" not in produced and "01330003.tcd" in produced


def test_outputs_name_their_source_and_keep_the_header(real_ingest, real_logs):
    _, out = real_ingest
    for name, path in raw_files(out).items():
        meta = read_footer(path)
        source = next(real_logs.glob(f"*/{name}"))
        import hashlib

        assert meta["gliderlog.source_sha256"] == hashlib.sha256(source.read_bytes()).hexdigest()
        sensors = json.loads(meta["gliderlog.sensors"])
        table = pq.read_schema(path)
        listed = {s[0] for s in sensors}
        assert set(table.names) - {"time"} <= listed
        assert table.field("time").type.tz == "UTC"
        if meta["gliderlog.adapter"] == "binary":
            header = json.loads(meta["gliderlog.header"])
            assert header["dbd_label"].startswith("DBD")
            assert int(header["total_num_sensors"]) >= len(listed) > 0
            assert all(len(s) == 3 and s[2] in (1, 2, 4, 8) for s in sensors)


@pytest.mark.parametrize("name", [
    "amadeus-2014-204-05-000.dbd", "amadeus-2014-204-05-000.ebd", "amadeus-2014-203-00-000.SBD",
    "01600001.dcd", "01600001.ecd", "01330000.dcd", "01330000.scd", "01330002.ecd",
    "modena-2015-174-7-0.dbd", "usf-bass-2016-252-1-8.sbd", "maria-997-2022-164-7-0.sbd",
    "rosie_713-2019-166-0-157.tbd", "unit_997-2022-142-0-0.dbd", "test.sbd", "00300000.dcd",
])
def test_navigation_sensors_equal_dbdreader(real_ingest, real_logs, name, tmp_path):
    import dbdreader
    _, out = real_ingest
    source = next(real_logs.glob(f"*/{name}"))
    cache = tmp_path / "cache"  # dbdreader wants lower-case names and a folder it may write to
    shutil.copytree(source.parent / "cache", cache) if (source.parent / "cache").is_dir() else cache.mkdir()
    for c in cache.iterdir():
        c.rename(c.with_name(c.name.lower()))
    oracle = dbdreader.DBD(str(source), cacheDir=str(cache))
    table = pq.read_table(raw_files(out)[name])
    compared = 0
    for sensor in NAV_SENSORS:
        if sensor not in table.column_names:
            continue
        clock = "sci_m_present_time" if source.suffix[1:].lower() in {"ebd", "tbd", "nbd", "ecd", "tcd", "ncd"} else "m_present_time"
        all_times = table.column(clock).to_numpy()
        t_ref, v_ref = oracle.get(sensor, decimalLatLon=False, discardBadLatLon=False)
        # dbdreader returns a garbage record (time 1e9, value 1e-94) past a damaged end: not data
        real = (t_ref >= np.nanmin(all_times)) & (t_ref <= np.nanmax(all_times))
        t_ref, v_ref = t_ref[real], np.asarray(v_ref)[real]
        ours = table.column(sensor).to_numpy(zero_copy_only=False).astype("float64")
        updated = ~np.isnan(ours)
        assert updated.sum() == len(v_ref), sensor
        np.testing.assert_array_equal(ours[updated], np.asarray(v_ref, dtype=ours.dtype), err_msg=sensor)
        times = all_times[updated]
        np.testing.assert_allclose(times, t_ref, rtol=0, atol=1e-6, err_msg=sensor)
        compared += 1
    assert compared >= 1


def test_no_real_log_is_flagged_as_lacking_its_end_marker(real_ingest):
    """Every big-endian real log ends with its 'X' (test.sbd's repository copy with a newline after
    it), so the flag for a log cut at a record boundary (`ingest.binary`) is on none of them."""
    _, out = real_ingest
    flagged = {name: flags for name, path in raw_files(out).items()
               for flags in [json.loads(read_footer(path)["gliderlog.flags"])]
               if any(f.startswith("no end-of-data marker") for f in flags)}
    assert not flagged, flagged
    assert "test.sbd" in raw_files(out)


def test_corrupt_tail_keeps_good_records_and_is_flagged(real_ingest):
    _, out = real_ingest
    path = raw_files(out)["test.tbd"]
    flags = json.loads(read_footer(path)["gliderlog.flags"])
    assert any(f.startswith("corrupt tail") for f in flags)
    table = pq.read_table(path)
    # dbd2csv stopped at the same damage; its first row is the repeated first cycle.
    csv = np.genfromtxt(_real("mousebrains__dbd2netcdf/test.tbd.csv"), delimiter=",", names=True)
    assert table.num_rows == len(csv) - 1
    assert np.all(np.isfinite(table.column("sci_m_present_time").to_numpy()))
    report = json.loads((path.parents[1] / "report.json").read_text())
    entry = next(f for f in report["files"] if f["output"].endswith(path.name))
    assert entry["flags"] == flags and report["counts"]["flagged"] >= 1


def _real(rel: str) -> Path:
    from tests.conftest import REAL_LOGS

    return REAL_LOGS / rel


def _assert_printed_equal(ours: np.ndarray, printed: np.ndarray, dtype: np.dtype, label: str) -> None:
    """Text logs print ~6 significant digits for float32 and ~15 for float64."""
    ours = ours.astype("float64")
    printed = printed.astype("float64")
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(printed), err_msg=f"{label}: not-updated pattern")
    rtol = 1e-5 if dtype.itemsize <= 4 else 1e-13
    both = ~np.isnan(ours)
    np.testing.assert_allclose(ours[both], printed[both], rtol=rtol, atol=1e-30, err_msg=label)


def test_twr_dba_agrees_with_its_binary_pair(real_ingest):
    _, out = real_ingest
    files = raw_files(out)
    dba = pq.read_table(files["usf_bass_2016_252_1_8_sbd.dat"])
    assert dba.num_rows == 734  # 736 rows, two of them the computers' first cycles
    science_row = ~np.isnan(dba.column("sci_m_present_time").to_numpy())
    for name, rows in (("usf-bass-2016-252-1-8.sbd", ~science_row), ("usf-bass-2016-252-1-8.tbd", science_row)):
        binary = pq.read_table(files[name])
        part = dba.filter(rows)
        assert part.num_rows == binary.num_rows  # TWR prints the first cycle too: dropped as the binary's is
        for sensor in binary.column_names:
            if sensor == "time":
                continue
            col = binary.column(sensor)
            _assert_printed_equal(
                col.to_numpy(zero_copy_only=False).astype("float64"),
                part.column(sensor).to_numpy(zero_copy_only=False).astype("float64"),
                np.dtype(col.type.to_pandas_dtype()), f"{name}:{sensor}",
            )


@pytest.mark.parametrize("csv_name, binary_name", [
    ("test.sbd.csv", "test.sbd"), ("test.tbd.csv", "test.tbd"), ("00300000.dcd.csv", "00300000.dcd"),
])
def test_dbd2csv_files_agree_with_their_binaries(real_ingest, csv_name, binary_name):
    _, out = real_ingest
    files = raw_files(out)
    csv = pq.read_table(files[csv_name])
    binary = pq.read_table(files[binary_name])
    assert csv.num_rows == binary.num_rows  # dbd2csv prints the first cycle too: dropped as the binary's is
    assert read_footer(files[csv_name])["gliderlog.segment"] == read_footer(files[binary_name])["gliderlog.segment"]
    compared = 0
    for sensor in binary.column_names:
        if sensor == "time" or sensor not in csv.column_names:
            continue
        col = binary.column(sensor)
        ours = col.to_numpy(zero_copy_only=False).astype("float64")
        printed = csv.column(sensor).to_numpy(zero_copy_only=False).astype("float64")
        # dbd2csv prints the last value where a record did not update a sensor
        both = ~np.isnan(ours) & ~np.isnan(printed)
        rtol = 1e-5 if np.dtype(col.type.to_pandas_dtype()).itemsize <= 4 else 1e-13
        np.testing.assert_allclose(ours[both], printed[both], rtol=rtol, atol=1e-30, err_msg=sensor)
        compared += 1
    assert compared >= min(5, len(binary.column_names) - 1)


USF_BASS_SEGMENTS = (["usf-bass-2016-252-0-0"] + [f"usf-bass-2016-252-1-{i}" for i in range(25)]
                     + [f"usf-bass-2016-253-0-{i}" for i in range(9)])  # header order, as SECOORA__GUTILS has them
USF_BASS_UNPAIRED = ["usf-bass-2016-252-0-0", "usf-bass-2016-253-0-7", "usf-bass-2016-253-0-8"]  # a .tbd without its .sbd


def test_usf_bass_set_is_one_deployment_in_segment_order(real_ingest):
    _, out = real_ingest
    folders = [d for d in out.iterdir() if d.name.startswith("usf-bass")]
    assert [d.name for d in folders] == ["usf-bass-20160909T1333"]
    report = json.loads((folders[0] / "report.json").read_text())
    names = [s["segment"] for s in report["segments"]]
    assert names == USF_BASS_SEGMENTS  # by year, day, mission, segment numbers: 1-3 before 1-20, not lexical


def test_usf_bass_files_and_pairs(real_ingest):
    _, out = real_ingest
    report = json.loads((out / "usf-bass-20160909T1333" / "report.json").read_text())
    formats = sorted(f["format"] for f in report["files"])
    assert formats == ["binary"] * 67 + ["dba"]  # 35 .tbd + 32 .sbd, and the dbd2asc .dat of 1-8
    assert [s["segment"] for s in report["segments"] if not s["paired"]] == USF_BASS_UNPAIRED


def _tree_digest(root: Path) -> dict[str, tuple[str, int, int]]:
    """Every file and folder under root: sha256 (files), mode and mtime_ns."""
    import hashlib

    digest = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        content = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        digest[str(p.relative_to(root))] = (content, st.st_mode, st.st_mtime_ns)
    return digest


def test_real_folders_are_left_untouched(real_logs, tmp_path):
    """gliderlog never writes into the inputs (the decoder writes caches for inline sensor lists):
    every file and folder of the real logs has the same content, mode and mtime after a process run,
    and none is added or removed."""
    before = _tree_digest(real_logs)
    assert main(["process", str(real_logs), "--out", str(tmp_path / "out"), "--quiet"]) == 1  # the two damaged files
    after = _tree_digest(real_logs)
    assert sorted(set(after) - set(before)) == [] and sorted(set(before) - set(after)) == []
    changed = sorted(k for k in before if before[k] != after[k])
    assert changed == []


@pytest.mark.parametrize("name, order", [("amadeus-2014-204-05-000.dbd", "big"), ("01330000.dcd", "little"), ("modena-2015-174-7-0.dbd", "big")])
def test_byte_order_is_recorded(real_ingest, name, order):
    _, out = real_ingest
    assert read_footer(raw_files(out)[name])["gliderlog.byte_order"] == order


def test_a_compressed_log_whose_header_spans_several_lz4_blocks_reads_as_its_plain_twin(real_logs, tmp_path):
    """Writers cut LZ4 blocks anywhere (real .tcd files end in 15-byte ones): a header split
    across blocks was rejected as truncated. The same log framed in 100-byte blocks decodes to
    the table its plain .dbd gives."""
    import lz4.block

    src = real_logs / "mousebrains__dbd2netcdf-python"
    plain = (src / "01330001.dbd").read_bytes()
    framed = b"".join(len(c).to_bytes(2, "big") + c
                      for c in (lz4.block.compress(plain[i:i + 100], store_size=False) for i in range(0, len(plain), 100)))
    tables = {}
    for ext, data in (("dbd", plain), ("dcd", framed)):
        logs = tmp_path / ext
        logs.mkdir()
        (logs / f"01330001.{ext}").write_bytes(data)
        out = tmp_path / f"out-{ext}"
        assert main(["ingest", str(logs), "--out", str(out), "--cache-dir", str(src / "cache"), "--quiet"]) == 0, ext
        [raw] = out.glob("*/raw/*.parquet")
        tables[ext] = pq.read_table(raw).replace_schema_metadata(None)
    assert tables["dcd"].num_rows > 0 and tables["dcd"].schema.equals(tables["dbd"].schema)
    assert tables["dcd"].to_pandas().equals(tables["dbd"].to_pandas())  # NaN marks "not updated"


def test_a_text_log_navigates_as_its_binary_without_the_first_cycle_s_stale_fix(real_logs, tmp_path):
    """dbd2asc (and dba_merge) and dbd2csv print each computer's first cycle, which repeats the
    previous file's values: the .dat's first row is the last segment's fix (600 m off) at this
    file's first time, and test.sbd.csv's first row a record of 75 s before the file, which named
    the deployment 2 minutes early beside its own binary. Dropped as the binary's first cycle is."""
    pairs = {"dat": ("SECOORA__GUTILS/usf_bass_2016_252_1_8_sbd.dat", ["SECOORA__GUTILS/usf-bass-2016-252-1-8.sbd"]),
             "csv": ("mousebrains__dbd2netcdf/test.sbd.csv", ["mousebrains__dbd2netcdf/test.sbd"])}
    for kind, (text, binaries) in pairs.items():
        fixes = {}
        for name, files in (("text", [text]), ("binary", binaries), ("both", [text, *binaries])):
            folder = tmp_path / kind / name
            folder.mkdir(parents=True)
            for f in files:
                shutil.copy(real_logs / f, folder)
            if (real_logs / files[-1]).parent.joinpath("cache").is_dir():
                shutil.copytree((real_logs / files[-1]).parent / "cache", folder / "cache")
            out = tmp_path / kind / f"out-{name}"
            assert main(["process", str(folder), "--out", str(out), "--quiet"]) in (0, 1)
            [dep] = [d for d in out.iterdir() if (d / "navigation").is_dir()]
            fixes[name] = (dep.name, pq.read_table(dep / "navigation" / "fixes.parquet").select(
                ["time", "lat", "lon", "valid"]).to_pandas())
        assert fixes["binary"][0] == fixes["both"][0], kind  # one deployment, named by its first record
        assert fixes["text"][0].rsplit("-", 1)[1] == fixes["binary"][0].rsplit("-", 1)[1], kind  # (a CSV names no glider)
        text, binary = fixes["text"][1], fixes["binary"][1]
        assert len(text) == len(binary) > 3 and (text["valid"].to_numpy() == binary["valid"].to_numpy()).all(), kind
        seconds = [f["time"].astype("int64").to_numpy() / 1e9 for f in (text, binary)]
        np.testing.assert_allclose(seconds[0], seconds[1], rtol=0, atol=1e-3, err_msg=kind)  # the text's digits
        np.testing.assert_allclose(text[["lat", "lon"]].to_numpy(), binary[["lat", "lon"]].to_numpy(), rtol=0, atol=1e-6)


def test_a_binary_log_misnamed_for_its_compression_is_read_as_its_content_is(real_logs, tmp_path):
    """A plain log named .dcd was 'corrupt LZ4 stream', an LZ4 one named .dbd a 'header-less
    fragment': the decoder goes by the name, so each is read under the name its content has."""
    from gliderlog.ingest.slocum_header import plain_bytes

    compressed = real_logs / "mousebrains__dbd2netcdf-python" / "01330001.dcd"
    plain = plain_bytes(compressed.read_bytes(), "dcd")
    cache = real_logs / "mousebrains__dbd2netcdf-python" / "cache"
    tables = {}
    for case, name, data in (("as named", "01330001.dcd", compressed.read_bytes()),
                             ("plain as .dcd", "01330001.dcd", plain), ("lz4 as .dbd", "01330001.dbd", compressed.read_bytes())):
        folder = tmp_path / case
        folder.mkdir()
        (folder / name).write_bytes(data)
        assert main(["ingest", str(folder), "--out", str(tmp_path / f"out {case}"), "--cache-dir", str(cache), "--quiet"]) == 0
        [raw] = (tmp_path / f"out {case}").glob("*/raw/*.parquet")
        flags = json.loads(read_footer(raw)["gliderlog.flags"])
        assert any(f.startswith("named .") for f in flags) == (case != "as named"), (case, flags)
        tables[case] = pq.read_table(raw)
    for case in ("plain as .dcd", "lz4 as .dbd"):
        assert tables[case].to_pandas().equals(tables["as named"].to_pandas()), case  # NaN equal to NaN
    assert not list(cache.glob("*.dbd")) and not list(cache.glob("*.dcd"))  # the copy went to the scratch space


def _dat_rows(data: bytes):
    lines = data.split(b"\n")
    n_tags = int(next(l for l in lines if l.startswith(b"num_ascii_tags")).split()[1])
    names = lines[n_tags].split()
    return lines[:n_tags + 3], names, [l.split() for l in lines[n_tags + 3:] if l.strip()]


@pytest.mark.parametrize("case", ["as dba_merge writes it", "science clock on flight rows", "flight only"])
def test_a_text_log_s_first_cycles_are_found_by_what_its_rows_hold(real_logs, tmp_path, case):
    """A full flight log carries `sci_m_present_time` in its rows, so the science clock does not
    say which rows are the science computer's: merged with its science log, one stale first cycle
    was kept; alone, with the clock missing in its first rows, a real record was dropped."""
    head, names, rows = _dat_rows((real_logs / "SECOORA__GUTILS" / "usf_bass_2016_252_1_8_sbd.dat").read_bytes())
    flight_t, sci_t = names.index(b"m_present_time"), names.index(b"sci_m_present_time")
    science = [r[sci_t] != b"NaN" for r in rows]
    expected = 734
    if case == "science clock on flight rows":
        for r, s in zip(rows, science):
            if not s:
                r[sci_t] = r[flight_t]
    elif case == "flight only":
        rows = [r for r, s in zip(rows, science) if not s]
        for r in rows[5:]:
            r[sci_t] = r[flight_t]  # the clock from the sixth row on, as a full log may carry it
        expected = len(rows) - 1
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "usf_bass_2016_252_1_8_sbd.dat").write_bytes(
        b"\n".join(head) + b"\n" + b"".join(b" ".join(r) + b" \n" for r in rows))
    assert main(["ingest", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    [raw] = (tmp_path / "out").glob("*/raw/*.parquet")
    assert pq.read_metadata(raw).num_rows == expected
