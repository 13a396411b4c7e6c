"""A deployment's raw Parquet files brought to one `FlightRecords`: the best source per segment.

A segment may arrive several times over: full resolution (.dbd/.dcd), decimated (.sbd/.mbd and
LZ4 forms), as a merged DBA, as CSV. Navigation takes one source per segment, the richest, and
only the sensors it needs (column projection keeps wide files cheap).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Collection
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from gliderlog.ingest.base import SCIENCE_EXTS, parse_long_name
from gliderlog.ingest.narrow import open_raw
from gliderlog.ingest.parquet import footer_of, source_rank
from gliderlog.nav.geodesy import deg_to_nmea
from gliderlog.nav.records import PHYSICAL_LIMITS, FlightRecords, join_segments

NAV_SENSORS = (
    "m_present_time", "m_present_secs_into_mission", "m_depth", "m_pitch", "m_roll", "m_heading", "m_speed", "m_avg_speed", "m_depth_rate",
    "m_gps_lat", "m_gps_lon", "m_gps_status", "m_gps_uncertainty", "m_gps_mag_var", "m_lat", "m_lon",
    "m_x_lmc", "m_y_lmc", "m_vx_lmc", "m_vy_lmc", "m_water_vx", "m_water_vy", "x_dr_state",
    "m_dr_time", "m_dr_fix_time", "m_dr_postfix_time", "m_dr_surf_x_lmc", "m_dr_surf_y_lmc",
    "m_gps_x_lmc", "m_gps_y_lmc", "m_gps_fix_x_lmc", "m_gps_fix_y_lmc", "m_dr_x_ini_err", "m_dr_y_ini_err",
    "m_dr_x_postfix_drift", "m_dr_y_postfix_drift", "m_dr_x_ta_postfix_drift", "m_dr_y_ta_postfix_drift",
    "m_dr_x_actual_err", "m_dr_y_actual_err", "m_altitude", "m_water_depth", "c_heading",
)


def _flight_rows(source: pq.ParquetFile, meta: dict[str, str]) -> tuple[np.ndarray, np.ndarray | None]:
    """(time_s, which rows) of one raw file's flight records; None: every row. Only the clocks are read."""
    names = set(source.schema_arrow.names)
    mapping = json.loads(meta.get("gliderlog.sensor_of_column", "{}"))
    if mapping:  # a mapped CSV export: every row is a flight record
        [column] = [c for c, sensor in mapping.items() if sensor == "m_present_time" and c in names]
        return source.read(columns=[column], use_threads=False).column(0).to_numpy(zero_copy_only=False) \
            .astype("float64"), None
    clocks = [c for c in ("m_present_time", "sci_m_present_time") if c in names]
    table = source.read(columns=clocks, use_threads=False)
    if "m_present_time" not in clocks:
        return np.zeros(0), np.zeros(table.num_rows, bool)
    time_s = table.column("m_present_time").to_numpy(zero_copy_only=False)
    flight = np.isfinite(time_s)
    if "sci_m_present_time" in clocks and meta.get("gliderlog.kind") == "merged":  # flight rows have no science clock
        flight &= np.isnan(table.column("sci_m_present_time").to_numpy(zero_copy_only=False))
    return (time_s, None) if flight.all() else (time_s[flight], flight)


def _read_sensors(source: pq.ParquetFile, meta: dict[str, str], rows: np.ndarray | None,
                  wanted: frozenset[str] | None) -> dict[str, np.ndarray]:
    """The `wanted` sensors of one raw file's flight records (`rows`, from `_flight_rows`), in
    Slocum names and units; None: NAV_SENSORS, or every sensor a mapped CSV export gives. Values stay in their stored dtype here; `join_segments` makes each
    column float64 once."""
    names = set(source.schema_arrow.names)
    mapping = json.loads(meta.get("gliderlog.sensor_of_column", "{}"))
    if mapping:  # a mapped CSV export: its own column names stand for Slocum sensors
        nmea = {"lat": "m_gps_lat", "lon": "m_gps_lon"}  # decimal degrees in exports; NMEA like the glider's own
        columns = [c for c, sensor in mapping.items() if c in names and (wanted is None or nmea.get(sensor, sensor) in wanted)]
        table = source.read(columns=columns, use_threads=False)
        sensors = {}
        for column in columns:
            sensor = mapping[column]
            values = table.column(column).to_numpy(zero_copy_only=False).astype("float64")
            sensors[nmea.get(sensor, sensor)] = deg_to_nmea(values) if sensor in nmea else values
        return sensors
    columns = [c for c in source.schema_arrow.names if c in (NAV_SENSORS if wanted is None else wanted)]
    table = source.read(columns=columns, use_threads=False)
    sensors = {c: table.column(c).to_numpy(zero_copy_only=False) for c in columns}
    return sensors if rows is None else {k: v[rows] for k, v in sensors.items()}


def _read_by_navigation(raw_name: str) -> bool:
    """Whether navigation may read the raw table of this name: every one but the science logs'."""
    return raw_name[: -len(".parquet")].rsplit(".", 1)[-1] not in SCIENCE_EXTS


def navigation_files(raw_dir: Path) -> list[Path]:
    """The raw files navigation may read."""
    return [p for p in sorted(raw_dir.glob("*.parquet")) if _read_by_navigation(p.name)]


def navigation_digest(files: list[dict], params: dict) -> str:
    """What a deployment's navigation tables are made from, as they record it (`gliderlog.inputs`):
    its report's files, this version and the navigation parameters (`NavParams` as a dict)."""
    from gliderlog import __version__

    return inputs_digest(files, __version__, json.dumps(params, sort_keys=True))


def inputs_digest(files: list[dict], *identity: str) -> str:
    """A digest of what navigation reads, from a deployment report's `files` (each raw table's
    name, the sha256 of the log it was decoded from, its record count) and of `identity` (version,
    parameters): equal digests, equal navigation. A science log, or a flight log's footer
    rewritten for its newly arrived partner, leaves it unchanged."""
    h = hashlib.blake2b(digest_size=16)
    for part in identity:
        h.update(part.encode() + b"\0")
    rows = sorted((str(f.get("output", "")), str(f.get("sha256", "")), str(f.get("records", ""))) for f in files)
    for output, sha, records in rows:
        if _read_by_navigation(Path(output).name):
            h.update(f"{output}|{sha}|{records}\n".encode())
    return h.hexdigest()


def flight_records(raw_dir: Path, sensors: Collection[str] | None = None,
                   narrow: dict[str, Path] | None = None) -> tuple[FlightRecords, dict[str, str]]:
    """The deployment's flight records with the given `sensors` (where logged; None: `_read_sensors`'
    default; the readings out of PHYSICAL_LIMITS are counted whether asked for or not), and for each segment the raw file they
    came from. Segment by segment: a few raw files' columns are held at a time. `narrow`: raw file
    name -> its companion (`ingest.narrow.companions`), read instead where it has the columns."""
    paths = navigation_files(raw_dir)  # science logs carry no navigation: don't even open them
    # Hundreds of small files: two threads open and read them side by side (Arrow lets go of the
    # GIL while it reads and decodes), in the order given, a few files ahead of the join.
    pool = ThreadPoolExecutor(2, thread_name_prefix="read-back")
    try:
        return _flight_records(paths, sensors, pool, narrow)
    finally:
        pool.shutdown(cancel_futures=True)


def _flight_records(paths: list[Path], sensors: Collection[str] | None, pool: ThreadPoolExecutor,
                    narrow: dict[str, Path] | None):
    wanted = None if sensors is None else frozenset(sensors) | frozenset(PHYSICAL_LIMITS)
    columns = {"m_present_time", "sci_m_present_time", *(NAV_SENSORS if wanted is None else wanted)}

    def opened(path: Path) -> pq.ParquetFile:
        return open_raw(path, narrow, columns)

    best: dict[str, tuple[int, Path, pq.ParquetFile, dict[str, str]]] = {}
    for path, source in zip(paths, pool.map(opened, paths)):  # opened once: footer, schema and columns
        meta = footer_of(source.schema_arrow)
        if meta.get("gliderlog.kind") not in ("flight", "merged"):
            continue
        segment = meta["gliderlog.segment"]
        rank = source_rank(path, meta)
        if segment not in best or rank < best[segment][0]:
            best[segment] = (rank, path, source, meta)

    def order(item):
        segment = item[0]
        parsed = parse_long_name(segment)
        return (parsed[1] if parsed else (np.inf,), segment)

    chosen = sorted(best.items(), key=order)
    clocks = list(pool.map(lambda c: _flight_rows(c[1][2], c[1][3]), chosen))
    ahead = 4
    pending = {}

    def fetch(i: int) -> None:
        if i < len(chosen) and i not in pending:
            _, (_, _, source, meta) = chosen[i]
            pending[i] = pool.submit(_read_sensors, source, meta, clocks[i][1], wanted)

    def read(i: int) -> dict[str, np.ndarray]:
        for k in range(i, i + ahead):
            fetch(k)
        return pending.pop(i).result()

    records = join_segments([segment for segment, _ in chosen], [time_s for time_s, _ in clocks], read, keep=sensors,
                            listed=[listed_sensors(meta) for _, (_, _, _, meta) in chosen])
    return records, {segment: path.name for segment, (_, path, _, _) in chosen}


def listed_sensors(meta: dict[str, str]) -> frozenset[str]:
    """The sensors a raw file's log lists (its footer's sensor list, in Slocum names), whether
    updated in it or not: a binary log's table has columns only for those it updated."""
    mapping = json.loads(meta.get("gliderlog.sensor_of_column", "{}"))
    if mapping:
        nmea = {"lat": "m_gps_lat", "lon": "m_gps_lon"}
        return frozenset(nmea.get(v, v) for v in mapping.values())
    return frozenset(s[0] for s in json.loads(meta.get("gliderlog.sensors", "[]")))
