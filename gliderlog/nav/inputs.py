"""A deployment's raw Parquet files brought to one `FlightRecords`: the best source per segment.

A segment may arrive several times over: full resolution (.dbd/.dcd), decimated (.sbd/.mbd and
LZ4 forms), as a merged DBA, as CSV. Navigation takes one source per segment, the richest, and
only the sensors it needs (column projection keeps wide files cheap).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from gliderlog.ingest.base import SCIENCE_EXTS, parse_long_name
from gliderlog.ingest.parquet import footer_of, source_rank
from gliderlog.nav.geodesy import deg_to_nmea
from gliderlog.nav.records import FlightRecords, concat_segments

NAV_SENSORS = (
    "m_present_time", "m_present_secs_into_mission", "m_depth", "m_pitch", "m_roll", "m_heading", "m_speed", "m_avg_speed", "m_depth_rate",
    "m_gps_lat", "m_gps_lon", "m_gps_status", "m_gps_uncertainty", "m_gps_mag_var", "m_lat", "m_lon",
    "m_x_lmc", "m_y_lmc", "m_vx_lmc", "m_vy_lmc", "m_water_vx", "m_water_vy", "x_dr_state",
    "m_dr_time", "m_dr_fix_time", "m_dr_postfix_time", "m_dr_surf_x_lmc", "m_dr_surf_y_lmc",
    "m_gps_x_lmc", "m_gps_y_lmc", "m_gps_fix_x_lmc", "m_gps_fix_y_lmc", "m_dr_x_ini_err", "m_dr_y_ini_err",
    "m_dr_x_postfix_drift", "m_dr_y_postfix_drift", "m_dr_x_ta_postfix_drift", "m_dr_y_ta_postfix_drift",
    "m_dr_x_actual_err", "m_dr_y_actual_err", "m_altitude", "m_water_depth", "c_heading",
)
def _read_source(source: pq.ParquetFile, meta: dict[str, str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(time_s, sensors) of one raw file's flight records, in Slocum names and units.

    Values stay in their stored dtype here; `concat_segments` makes each column float64 once.
    """
    names = set(source.schema_arrow.names)
    mapping = json.loads(meta.get("gliderlog.sensor_of_column", "{}"))
    if mapping:  # a mapped CSV export: its own column names stand for Slocum sensors
        table = source.read(columns=[c for c in mapping if c in names], use_threads=False)
        sensors = {}
        for column, sensor in mapping.items():
            if column not in names:
                continue
            values = table.column(column).to_numpy(zero_copy_only=False).astype("float64")
            if sensor in ("lat", "lon"):  # decimal degrees in exports; NMEA like the glider's own
                sensor, values = f"m_gps_{sensor}", deg_to_nmea(values)
            sensors[sensor] = values
        return sensors["m_present_time"], sensors
    wanted = [c for c in (*NAV_SENSORS, "sci_m_present_time") if c in names]
    table = source.read(columns=wanted, use_threads=False)
    sensors = {c: table.column(c).to_numpy(zero_copy_only=False) for c in wanted}
    time_s = sensors.get("m_present_time", np.full(table.num_rows, np.nan))
    flight = np.isfinite(time_s)
    sci = sensors.pop("sci_m_present_time", None)
    if sci is not None and meta.get("gliderlog.kind") == "merged":  # flight rows have no science clock
        flight &= np.isnan(sci)
    if flight.all():
        return time_s, sensors
    return time_s[flight], {k: v[flight] for k, v in sensors.items()}


def flight_records(raw_dir: Path) -> tuple[FlightRecords, dict[str, str]]:
    """The deployment's flight records, and for each segment the raw file they came from."""
    best: dict[str, tuple[int, Path, pq.ParquetFile, dict[str, str]]] = {}
    for path in sorted(raw_dir.glob("*.parquet")):
        if path.name[: -len(".parquet")].rsplit(".", 1)[-1] in SCIENCE_EXTS:
            continue  # science logs carry no navigation: don't even open them
        source = pq.ParquetFile(path)  # opened once: footer, schema and columns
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

    parts, used = [], {}
    for segment, (_, path, source, meta) in sorted(best.items(), key=order):
        time_s, sensors = _read_source(source, meta)
        parts.append((segment, time_s, sensors))
        used[segment] = path.name
    return concat_segments(parts), used
