"""simulate -> ingest gives back exactly what the simulator wrote, in every format and byte order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.ingest.parquet import read_footer
from gliderlog.schemas import raw_problems
from gliderlog.simulate.files import export_columns, merged_table
from gliderlog.simulate.mission import simulate_mission

DAYS, SEED = 0.3, 7


@pytest.fixture(scope="module")
def mission():
    return simulate_mission(DAYS, SEED)


def simulate_and_ingest(tmp: Path, *extra: str) -> Path:
    sim, out = tmp / "sim", tmp / "out"
    assert main(["simulate", "--out", str(sim), "--days", str(DAYS), "--seed", str(SEED), "--quiet", *extra]) == 0
    assert main(["ingest", str(sim), "--out", str(out), "--quiet"]) == 0
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return deployment


def assert_table_equals(parquet: Path, expected: dict[str, np.ndarray], sensors=None) -> None:
    table = pq.read_table(parquet)
    assert raw_problems(parquet) == []
    for name, values in expected.items():
        updated = ~np.isnan(values)
        if not updated.any():
            assert name not in table.column_names or np.all(np.isnan(table.column(name).to_numpy(zero_copy_only=False).astype(float)))
            continue
        got = table.column(name).to_numpy(zero_copy_only=False).astype("float64")
        np.testing.assert_array_equal(np.isnan(got), ~updated, err_msg=f"{parquet.name}:{name} gaps")
        np.testing.assert_array_equal(got[updated], values[updated], err_msg=f"{parquet.name}:{name}")
    if sensors is not None:
        for s in sensors:
            if s.name in table.column_names:
                assert table.schema.field(s.name).type.byte_width == s.size, s.name


@pytest.mark.parametrize("options", [
    ["--byte-order", "little"],
    ["--byte-order", "big"],
    ["--byte-order", "little", "--inline-sensor-list"],
    ["--byte-order", "big", "--inline-sensor-list", "--compress"],
    ["--compress"],
], ids=["le-factored", "be-factored", "le-inline", "be-inline-lz4", "le-factored-lz4"])
def test_binary_round_trip_is_exact(mission, tmp_path, options):
    deployment = simulate_and_ingest(tmp_path, "--format", "dbd", *options)
    compressed = "--compress" in options
    for seg in mission.segments:
        for table in (seg.flight, seg.science):
            ext = table.header["filename_extension"]
            ext = ext[0] + "cd" if compressed else ext
            parquet = deployment / "raw" / f"{seg.name}.{ext}.parquet"
            assert_table_equals(parquet, table.columns, table.sensors)
            assert pq.read_metadata(parquet).num_rows == table.n_records
    order = "big" if "big" in options else "little"
    sample = deployment / "raw" / f"{mission.segments[0].name}.{'dcd' if compressed else 'dbd'}.parquet"
    meta = read_footer(sample)
    assert json.loads(meta["gliderlog.header"])["sensor_list_factored"] == ("0" if "--inline-sensor-list" in options else "1")
    assert meta["gliderlog.byte_order"] == order


def test_dba_round_trip_is_exact(mission, tmp_path):
    deployment = simulate_and_ingest(tmp_path, "--format", "dba")
    for seg in mission.segments:
        merged = merged_table(seg.flight, seg.science)
        parquet = deployment / "raw" / f"{seg.name}.dba.parquet"
        assert read_footer(parquet)["gliderlog.kind"] == "merged"
        assert_table_equals(parquet, merged.columns, merged.sensors)


def test_csv_export_round_trip_is_exact(mission, tmp_path):
    deployment = simulate_and_ingest(tmp_path, "--format", "csv")
    for seg in mission.segments:
        parquet = deployment / "raw" / f"{seg.name}.csv.parquet"
        expected = export_columns(seg.flight)
        assert_table_equals(parquet, expected)
        meta = read_footer(parquet)
        assert meta["gliderlog.csv_mapping"] == "glider_export.toml"
        times = pq.read_table(parquet).column("time").cast("int64").to_numpy() / 1e9
        np.testing.assert_allclose(times, expected["timeofday"], rtol=0, atol=1e-6)


def test_simulated_binaries_decode_with_dbdreader(mission, tmp_path):
    import dbdreader
    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim), "--days", str(DAYS), "--seed", str(SEED), "--quiet", "--byte-order", "big"]) == 0
    for seg in mission.segments[:3]:
        for table in (seg.flight, seg.science):
            path = sim / "dbd" / f"{seg.name}.{table.header['filename_extension']}"
            oracle = dbdreader.DBD(str(path), cacheDir=str(sim / "cache"))
            clock = "m_present_time" if "m_present_time" in table.columns else "sci_m_present_time"
            for s in table.sensors:
                values = table.columns[s.name]
                if np.isnan(values).all() or "lat" in s.name or "lon" in s.name:
                    continue  # dbdreader reformats anything named *lat*/*lon*; those are checked below
                t, v = oracle.get(s.name, return_nans=True)
                np.testing.assert_array_equal(t, table.columns[clock])
                # with return_nans dbdreader shows repeated values as NaN too: compare where it has one
                have = ~np.isnan(v)
                np.testing.assert_array_equal(v[have], values[have].astype(v.dtype), err_msg=s.name)
                assert np.all(~np.isnan(values[have]))
            if "m_gps_lat" in table.columns:
                _, lat = oracle.get("m_gps_lat", decimalLatLon=False, discardBadLatLon=False, return_nans=True)
                have = ~np.isnan(lat)
                np.testing.assert_array_equal(lat[have], table.columns["m_gps_lat"][have])


def test_full_width_flight_logs_round_trip(tmp_path):
    sim, out = tmp_path / "sim", tmp_path / "out"
    assert main(["simulate", "--out", str(sim), "--days", "0.2", "--seed", "3", "--extra-sensors", "300", "--quiet"]) == 0
    assert main(["ingest", str(sim), "--out", str(out), "--quiet"]) == 0
    flight = sorted(out.glob("*/raw/*.dbd.parquet"))[0]
    listed = json.loads(read_footer(flight)["gliderlog.sensors"])
    assert len(listed) >= 350 and sum(s[0].startswith("u_sim_extra_") for s in listed) == 300
    types = {pq.read_schema(flight).field(f"u_sim_extra_{i:04d}").type.byte_width for i in range(6)}
    assert types == {1, 2, 4, 8}


def test_simulate_rejects_unknown_format(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path), "--format", "netcdf"]) == 2
    assert "netcdf" in capsys.readouterr().err


def test_a_merged_table_prints_each_computer_s_first_cycle_but_for_a_log_of_no_record(mission):
    """As dbd2asc prints a first cycle per log, and none for a log of no record (it had printed a
    row of nothing, which ingest then dropped as a record of no time)."""
    from gliderlog.simulate.tables import SensorTable

    seg = mission.segments[0]
    merged = merged_table(seg.flight, seg.science, (None, None))
    assert merged.n_records == seg.flight.n_records + seg.science.n_records + 2
    idle = SensorTable(seg.science.sensors, {s.name: np.zeros(0) for s in seg.science.sensors}, seg.science.header)
    assert merged_table(seg.flight, idle, (None, None)).n_records == seg.flight.n_records + 1
