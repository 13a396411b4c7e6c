"""The simulator's file writers, checked against the public decoders (xarray-dbd, dbdreader) as
oracles and by reading the text forms back with numpy/pyarrow."""

from __future__ import annotations

import os
import re
import struct
import zlib
from pathlib import Path

import lz4.block
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import dbdreader
import pytest
import xarray_dbd

from gliderlog.simulate.csv_writer import write_export_csv
from gliderlog.simulate.dba_writer import write_dba
from gliderlog.simulate.dbd_writer import list_crc, sensor_list_crc, write_dbd
from gliderlog.simulate.tables import Sensor, SensorTable


REAL_LOGS = Path(os.environ.get("GLIDERLOG_REAL_LOGS", Path(__file__).resolve().parents[2] / "shared" / "real_logs"))

# xarray-dbd's "not updated" markers for integer columns
SENTINEL = {1: -127, 2: -32768}


def held(rng: np.random.Generator, draw, n: int, p_change: float, p_gap: float) -> np.ndarray:
    """A column that holds values for a while (so repeats occur, also across NaN gaps)."""
    levels = draw(n + 1).astype(np.float64)
    v = levels[np.cumsum(rng.random(n) < p_change)]
    v[rng.random(n) < p_gap] = np.nan
    return v


def random_table(seed: int = 0, n: int = 500) -> SensorTable:
    rng = np.random.default_rng(seed)
    sensors = [Sensor("m_present_time", "timestamp", 8)]
    cols = {"m_present_time": 1.7e9 + np.cumsum(rng.uniform(0.5, 4.0, n))}
    draws = {
        1: lambda k: rng.integers(-126, 128, k),  # -127 would read back as xarray-dbd's marker
        2: lambda k: rng.integers(-32767, 32768, k),
        4: lambda k: rng.normal(0, 50, k),
        8: lambda k: rng.normal(0, 1e5, k),
    }
    for i in range(12):
        size = (1, 2, 4, 8)[i % 4]
        name = f"x_s{size}_{i}"
        sensors.append(Sensor(name, "nodim", size))
        cols[name] = held(rng, draws[size], n, p_change=(0.1, 0.5, 0.9)[i % 3], p_gap=(0.0, 0.3, 0.8)[i % 3])
    # sign of zero must survive (bitwise "same value" test), and an all-NaN sensor
    z = np.where(rng.random(n) < 0.5, 0.0, -0.0)
    z[::7] = np.nan
    sensors.append(Sensor("x_zero", "m", 4))
    cols["x_zero"] = z
    sensors.append(Sensor("x_never", "m", 8))
    cols["x_never"] = np.full(n, np.nan)
    header = {
        "the8x3_filename": "01230004",
        "full_filename": "sim-2024-100-3-4",
        "filename_extension": "dbd",
        "mission_name": "SIM.MI",
        "fileopen_time": "Wed_Apr__9_12:00:00_2024",
    }
    return SensorTable(sensors, cols, header)


def expected_xdbd(sensor: Sensor, values: np.ndarray) -> np.ndarray:
    if sensor.size in SENTINEL:
        return np.where(np.isnan(values), SENTINEL[sensor.size], values).astype(sensor.dtype)
    return values.astype(sensor.dtype)


def assert_same(got: np.ndarray, want: np.ndarray, what: str, signed_zero: bool = True) -> None:
    assert got.shape == want.shape, what
    assert np.array_equal(got, want, equal_nan=True), what
    if signed_zero and want.dtype.kind == "f":  # -0.0 vs 0.0
        ok = ~np.isnan(want)
        assert np.array_equal(np.signbit(got[ok]), np.signbit(want[ok])), what


def xdbd_read(path: Path, cache: Path, **kw) -> dict[str, np.ndarray]:
    r = xarray_dbd.read_dbd_file(str(path), cache_dir=str(cache), **kw)
    cols = {n: np.asarray(c) for n, c in zip(r["sensor_names"], r["columns"])}
    assert all(len(c) == r["n_records"] for c in cols.values())
    return cols


def dbdreader_read(path: Path, cache: Path, names: list[str], **kw) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    d = dbdreader.DBD(str(path), cacheDir=str(cache), **kw)
    try:
        out = {}
        for n in names:
            out[n] = d.get(n, decimalLatLon=False, discardBadLatLon=False, return_nans=True)
        return out
    finally:
        d.close()


@pytest.fixture
def table() -> SensorTable:
    return random_table()


@pytest.mark.parametrize("byte_order", ["little", "big"])
@pytest.mark.parametrize("factored", [False, True])
@pytest.mark.parametrize("compress", [False, True])
def test_dbd_decodes_exactly(tmp_path, table, byte_order, factored, compress):
    cache = tmp_path / "cache"
    cache.mkdir()
    path = write_dbd(table, tmp_path / ("x.dcd" if compress else "x.dbd"), byte_order=byte_order,
                     factored=factored, cache_dir=cache, compress=compress)
    crc = sensor_list_crc(table.sensors)
    assert sorted(os.listdir(cache)) == ([f"{crc}.cac"] if factored else [])

    cols = xdbd_read(path, cache)
    assert list(cols) == [s.name for s in table.sensors]
    for s in table.sensors:
        assert_same(cols[s.name], expected_xdbd(s, table.columns[s.name]), f"xarray-dbd {s.name}")

    names = [s.name for s in table.sensors]
    got = dbdreader_read(path, cache, names)
    t = table.columns["m_present_time"]
    for s in table.sensors:
        ts, v = got[s.name]
        assert_same(ts, t, f"dbdreader time {s.name}")
        want = table.columns[s.name]
        assert_same(v, want.astype(np.float32).astype(np.float64) if s.size == 4 else want, f"dbdreader {s.name}")
    # without return_nans dbdreader gives the updated values only (state 1 and 2 alike)
    d = dbdreader.DBD(str(path), cacheDir=str(cache))
    ts, v = d.get("x_s1_4")
    d.close()
    upd = ~np.isnan(table.columns["x_s1_4"])
    assert_same(v, table.columns["x_s1_4"][upd], "dbdreader updated-only")
    assert_same(ts, t[upd], "dbdreader updated-only time")


def test_compressed_is_framed_plain_file(tmp_path, table):
    big = random_table(seed=3, n=4000)  # > 32 KiB, several LZ4 blocks
    for tab in (table, big):
        plain = write_dbd(tab, tmp_path / "p.dbd").read_bytes()
        packed = write_dbd(tab, tmp_path / "p.dcd", compress=True).read_bytes()
        out, i, sizes = b"", 0, []
        while i < len(packed):
            (n,) = struct.unpack(">H", packed[i : i + 2])
            block = lz4.block.decompress(packed[i + 2 : i + 2 + n], uncompressed_size=32768)
            sizes.append(len(block))
            out += block
            i += 2 + n
        assert out == plain
        assert all(s == 32768 for s in sizes[:-1]) and 0 < sizes[-1] <= 32768
    assert len(sizes) > 1


def test_header_and_byte_layout(tmp_path):
    """Exact bytes of a tiny file: state 1 after a repeat, also after a gap; 0 for NaN."""
    tab = SensorTable([Sensor("m_present_time", "timestamp", 8), Sensor("x_mode", "enum", 1)],
                      {"m_present_time": np.array([10.0, 11, 12, 13]), "x_mode": np.array([5, np.nan, 5, 6])},
                      {"mission_name": "TINY.MI"})
    for order, e in (("little", "<"), ("big", ">")):
        data = write_dbd(tab, tmp_path / "t.dbd", byte_order=order).read_bytes()
        head, _, rest = data.partition(b"sensor_list_factored:    0\n")
        lines = (head + b"sensor_list_factored:    0\n").decode().splitlines()
        kv = dict(re.match(r"(\w+):\s+(.*)", ln).groups() for ln in lines)
        assert int(kv["num_ascii_tags"]) == len(lines) == 14
        assert kv["dbd_label"] == "DBD(dinkum_binary_data)file" and kv["encoding_ver"] == "5"
        assert kv["mission_name"] == "TINY.MI"
        assert kv["total_num_sensors"] == kv["sensors_per_cycle"] == "2" and kv["state_bytes_per_cycle"] == "1"
        listing = b"s: T    0    0 8 m_present_time timestamp\ns: T    1    1 1 x_mode enum\n"
        assert kv["sensor_list_crc"] == sensor_list_crc(tab.sensors) == list_crc(listing)
        assert rest.startswith(listing)
        rest = rest[len(listing) :]
        known = b"sa" + struct.pack(e + "hfd", 0x1234, 123.456, 123456789.12345)
        assert rest[:16] == known
        f8 = lambda x: struct.pack(e + "d", x)  # noqa: E731
        cycles = (
            b"d\xa0" + f8(10.0) + b"\x05"  # first cycle = copy of record 0: both new
            + b"d\x50"  # record 0 equals the first cycle: both "same as before" (state 1)
            + b"d\x80" + f8(11.0)  # x_mode not updated
            + b"d\x90" + f8(12.0)  # x_mode 5 again after a gap: same as last emitted
            + b"d\xa0" + f8(13.0) + b"\x06"
        )
        assert rest[16:] == cycles + (b"X" if order == "big" else b"")


def test_first_cycle_values(tmp_path, table):
    cache = tmp_path / "cache"
    cache.mkdir()
    last = {s.name: 7.0 for s in table.sensors if s.name != "x_s1_0"}
    # record 0 repeats this one: encoded "same as before", referring to the dropped first cycle
    last["x_s4_6"] = float(table.columns["x_s4_6"][0])
    path = write_dbd(table, tmp_path / "f.dbd", first_cycle=last)
    # kept by default off: the table's records exactly
    cols = xdbd_read(path, cache)
    for s in table.sensors:
        assert_same(cols[s.name], expected_xdbd(s, table.columns[s.name]), s.name)
    # asked for: the first cycle holds the given values, NaN / marker for sensors not given
    cols = xdbd_read(path, cache, skip_first_record=False)
    assert len(cols["m_present_time"]) == table.n_records + 1
    assert cols["x_s1_0"][0] == SENTINEL[1]
    for s in table.sensors:
        if s.name != "x_s1_0":
            assert cols[s.name][0] == np.asarray(last[s.name], dtype=s.dtype), s.name
    got = dbdreader_read(path, cache, ["x_s2_1"], skip_initial_line=False)
    assert got["x_s2_1"][1][0] == 7.0 and len(got["x_s2_1"][1]) == table.n_records + 1


def test_multi_chunk_mission(tmp_path):
    """More records than one encoding chunk: repeats carried across chunk boundaries."""
    n = 150_000
    rng = np.random.default_rng(5)
    sensors = [Sensor("m_present_time", "timestamp", 8), Sensor("m_depth", "m", 4), Sensor("x_state", "enum", 1)]
    cols = {
        "m_present_time": 1.7e9 + np.arange(n) * 0.25,
        "m_depth": held(rng, lambda k: rng.uniform(0, 1000, k), n, 0.01, 0.5),
        "x_state": held(rng, lambda k: rng.integers(0, 5, k), n, 0.0005, 0.9),
    }
    tab = SensorTable(sensors, cols, {})
    cache = tmp_path / "cache"
    cache.mkdir()
    path = write_dbd(tab, tmp_path / "m.dbd", byte_order="big")
    got = xdbd_read(path, cache)
    for s in sensors:
        assert_same(got[s.name], expected_xdbd(s, cols[s.name]), s.name)


def test_rejects_out_of_range_integers(tmp_path):
    tab = SensorTable([Sensor("x_mode", "enum", 1)], {"x_mode": np.array([1.0, 300.0])})
    with pytest.raises(ValueError, match="int8"):
        write_dbd(tab, tmp_path / "bad.dbd")
    tab = SensorTable([Sensor("x_mode", "enum", 2)], {"x_mode": np.array([1.5])})
    with pytest.raises(ValueError):
        write_dbd(tab, tmp_path / "bad.dbd")


def real_caches() -> list[Path]:
    return sorted(REAL_LOGS.glob("*/cache/*.cac")) if REAL_LOGS.is_dir() else []


@pytest.mark.skipif(not real_caches(), reason="no real cache files")
def test_crc_convention_on_real_caches():
    caches = real_caches()
    matched = [c for c in caches if list_crc(c.read_bytes()) == c.stem.lower()]
    # one GUTILS cache (da485e91) was rewritten single-spaced; the binary's inline list still matches
    assert len(matched) >= len(caches) - 1 and len(matched) >= 10
    # the plain CRC-32 (with its final inversion) is not what the glider writes
    assert not any(f"{zlib.crc32(c.read_bytes()):08x}" == c.stem.lower() for c in caches)


@pytest.mark.skipif(not REAL_LOGS.is_dir(), reason="no real logs")
def test_crc_convention_on_real_inline_lists():
    checked = 0
    for f in sorted(REAL_LOGS.glob("*/*")):
        if f.suffix.lower() not in (".dbd", ".ebd", ".sbd", ".tbd") or not f.is_file():
            continue
        data = f.read_bytes()[:400_000]
        m = re.search(rb"sensor_list_crc:\s*(\w+)\s*\nsensor_list_factored:\s*0\s*\n", data)
        if not m:
            continue
        listing = re.match(rb"(?:s: [TF][^\n]*\n)+", data[m.end() :]).group(0)
        assert list_crc(listing) == m.group(1).decode().lower(), f
        checked += 1
    assert checked >= 10


def read_dba(path: Path):
    with open(path) as f:
        lines = f.read().split("\n")
    kv = {}
    for ln in lines[:3]:
        k, v = ln.split(": ", 1)
        kv[k] = v
    ntags = int(kv["num_ascii_tags"])
    kv = dict(ln.split(": ", 1) for ln in lines[:ntags])
    names, units, sizes = (lines[ntags + i].split() for i in range(int(kv["num_label_lines"])))
    data = np.loadtxt(path, skiprows=ntags + 3, ndmin=2)
    return kv, names, units, [int(s) for s in sizes], data, lines


def test_dba_round_trip(tmp_path, table):
    path = write_dba(table, tmp_path / "x.dba")
    kv, names, units, sizes, data, lines = read_dba(path)
    assert kv["dbd_label"] == "DBD_ASC(dinkum_binary_data_ascii)file" and kv["encoding_ver"] == "2"
    assert int(kv["num_ascii_tags"]) == len(kv) == 14
    assert kv["filename"] == kv["segment_filename_0"] == "sim-2024-100-3-4"
    assert kv["filename_label"] == "sim-2024-100-3-4-dbd(01230004)"
    assert kv["the8x3_filename"] == "01230004" and kv["mission_name"] == "SIM.MI"
    assert kv["sensors_per_cycle"] == str(len(table.sensors)) and kv["num_segments"] == "1"
    assert names == [s.name for s in table.sensors]
    assert units == [s.units for s in table.sensors]
    assert sizes == [s.size for s in table.sensors]
    assert data.shape == (table.n_records, len(table.sensors))
    for j, s in enumerate(table.sensors):
        want = table.columns[s.name]
        got = data[:, j].astype(np.float32) if s.size == 4 else data[:, j]
        assert_same(got, want.astype(s.dtype) if s.size == 4 else want, s.name)
    body = lines[14 + 3 : -1]
    assert all(ln.endswith(" ") for ln in body)
    tokens = " ".join(body).split()
    assert "nan" not in tokens and "NaN" in tokens
    # integers are written as integers
    j = names.index("x_s1_0")
    assert all(re.fullmatch(r"-?\d+|NaN", ln.split()[j]) for ln in body)


def test_dba_float32_is_shortest(tmp_path):
    v = np.array([0.1, 123.456, 1e-7, 3.4028235e38, np.nan, 2830.0])
    tab = SensorTable([Sensor("x", "m", 4), Sensor("y", "m", 8)], {"x": v, "y": v})
    lines = write_dba(tab, tmp_path / "s.dba").read_text().splitlines()[17:]
    x = [ln.split()[0] for ln in lines]
    y = [ln.split()[1] for ln in lines]
    assert x[:2] == ["0.1", "123.456"] and x[4] == "NaN"
    assert all(np.float32(a) == np.float32(b) for a, b in zip(x, v) if a != "NaN")
    assert all(float(a) == b for a, b in zip(y, v) if a != "NaN")


def test_export_csv_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    n = 300
    status = np.where(rng.random(n) < 0.3, np.nan, rng.integers(0, 3, n).astype(float))
    cols = {
        "timeofday": 1.7e9 + np.cumsum(rng.uniform(0.1, 3, n)),
        "depth": np.where(rng.random(n) < 0.2, np.nan, rng.uniform(0, 1000, n)),
        "roll": rng.normal(0, 0.1, n).astype(np.float32),
        "pitch": rng.normal(0, 0.4, n),
        "hspeed": rng.normal(0.3, 0.05, n),
        "latitude": rng.uniform(-60, 60, n),
        "longitude": rng.uniform(-180, 180, n),
        "gps_status": status,
        "gps_accuracy": rng.integers(1, 30, n),
    }
    path = write_export_csv(cols, tmp_path / "e.csv")
    text = path.read_text()
    assert text.splitlines()[0] == ",".join(cols)
    back = pacsv.read_csv(path)
    assert back.column_names == list(cols)
    assert back.num_rows == n
    assert back.schema.field("gps_status").type == pa.int64()
    assert back.schema.field("gps_accuracy").type == pa.int64()
    for name, want in cols.items():
        got = back[name].to_numpy(zero_copy_only=False).astype(np.float64)
        if want.dtype == np.float32:
            got = got.astype(np.float32)
        assert_same(got, want.astype(got.dtype), name)
    # missing values are empty fields
    j = list(cols).index("gps_status")
    rows = text.splitlines()[1:]
    assert all((f := r.split(",")[j]) == "" or re.fullmatch(r"\d+", f) for r in rows)
    assert any(r.split(",")[j] == "" for r in rows)


def test_dbd2csv_style_csv(tmp_path, table):
    path = write_export_csv(table.columns, tmp_path / "d.csv")
    back = pacsv.read_csv(path)
    assert back.column_names == [s.name for s in table.sensors]
    for s in table.sensors:
        got = back[s.name].to_numpy(zero_copy_only=False).astype(np.float64)
        want = table.columns[s.name]
        if np.all(np.isnan(want)):
            assert back[s.name].null_count == table.n_records
            continue
        # an all-whole column (x_zero: 0.0 / -0.0) is written as integers, so -0.0 becomes 0
        assert_same(got, want, s.name, signed_zero=s.name != "x_zero")
