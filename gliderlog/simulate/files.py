"""`gliderlog simulate`: a simulated deployment written as the files a glider group receives.

    OUT/dbd/<segment>.dbd|.ebd (or .dcd/.ecd)   binary flight and science logs
    OUT/cache/<crc>.cac                          their sensor-list caches (when factored)
    OUT/dba/<segment>.dba                        dba_merge-style ASCII: flight then science rows
    OUT/csv/<segment>.csv                        flight logs in the `glider_export` CSV style
    OUT/truth.parquet, OUT/truth_currents.parquet
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gliderlog.simulate.csv_writer import write_export_csv
from gliderlog.simulate.dba_writer import write_dba
from gliderlog.simulate.dbd_writer import write_dbd
from gliderlog.simulate.gps import NMEA_SENTINEL, nmea_to_deg
from gliderlog.simulate.mission import Mission, simulate_mission
from gliderlog.simulate.tables import Sensor, SensorTable

# The simulator's GPS error is 1.5 m per axis per unit HDOP: horizontal 1-sigma in metres.
ACCURACY_M_PER_HDOP = 1.5 * np.sqrt(2.0)


def merged_table(flight: SensorTable, science: SensorTable,
                 first_cycles: tuple[dict[str, float] | None, dict[str, float] | None] | None = None) -> SensorTable:
    """Flight records then science records in one table, as dba_merge prints a segment. With
    `first_cycles` (each computer's, as `write_dbd` takes them; None: its first record), each part
    starts with that extra first cycle, as dbd2asc prints it; decoders drop it."""
    sensors = flight.sensors + [s for s in science.sensors if s.name not in flight.columns]
    parts = []
    for i, part in enumerate((flight, science)):
        rows = {s.name: np.asarray(part.columns.get(s.name, np.full(part.n_records, np.nan)), dtype=np.float64)
                for s in sensors}
        if first_cycles is not None and part.n_records:  # a log of no record: no first cycle either
            first = first_cycles[i]
            if first is None:
                first = {name: col[0] for name, col in rows.items() if name in part.columns}
            rows = {name: np.concatenate(([first.get(name, np.nan)], col)) for name, col in rows.items()}
        parts.append(rows)
    columns = {s.name: np.concatenate([parts[0][s.name], parts[1][s.name]]) for s in sensors}
    header = dict(flight.header, filename_extension="dbd", sensors_per_cycle=str(len(sensors)))
    return SensorTable(sensors, columns, header)


def export_columns(flight: SensorTable) -> dict[str, np.ndarray]:
    """The flight log as the `glider_export` CSV columns (pipelines/mappings/glider_export.toml)."""
    c = flight.columns
    lat, lon = c["m_gps_lat"].copy(), c["m_gps_lon"].copy()
    sentinel = (np.abs(lat) >= NMEA_SENTINEL - 1) | (np.abs(lon) >= NMEA_SENTINEL - 1)
    lat_deg = np.where(sentinel, np.nan, nmea_to_deg(lat))
    lon_deg = np.where(sentinel, np.nan, nmea_to_deg(lon))
    return {
        "timeofday": c["m_present_time"],
        "depth": c["m_depth"],
        "roll": c["m_roll"],
        "pitch": c["m_pitch"],
        "hspeed": c["m_speed"],
        "latitude": lat_deg,
        "longitude": lon_deg,
        "gps_status": c["m_gps_status"],
        "gps_accuracy": np.round(c["m_gps_uncertainty"] * ACCURACY_M_PER_HDOP, 2),
    }


def padded(table: SensorTable, n_extra: int, rng: np.random.Generator) -> SensorTable:
    """The table plus `n_extra` rarely updated sensors, to the width of a real full-resolution log.

    Real `.dbd` files list ~1700 sensors, most updated a few times per file; per-column costs
    dominate their conversion, so benchmarks need that width. Names are `u_sim_extra_NNNN`.
    """
    if n_extra <= 0:
        return table
    n = table.n_records
    sizes = np.array([4, 4, 4, 1, 8, 2])[np.arange(n_extra) % 6]
    updates = rng.random((n_extra, n)) < 0.005
    updates[:, 0] = True
    sensors, columns = list(table.sensors), dict(table.columns)
    for i, size in enumerate(sizes):
        name = f"u_sim_extra_{i:04d}"
        raw = rng.integers(-100, 100, n).astype("float64") if size <= 2 else np.float32(rng.normal(0, 10, n)).astype("float64")
        columns[name] = np.where(updates[i], raw, np.nan)
        sensors.append(Sensor(name, "nodim", int(size)))
    return SensorTable(sensors, columns, table.header)


def _write_truth(mission: Mission, out: Path) -> None:
    for name, frame in (("truth", mission.truth), ("truth_currents", mission.truth_currents)):
        table = pa.Table.from_pandas(frame, preserve_index=False)
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"gliderlog.sim_params": json.dumps(mission.params, default=str).encode()})
        tmp = out / f".{name}.parquet.tmp"
        # Smooth float series: byte-stream split and delta-coded time shrink them ~45%.
        encoding = {c: "BYTE_STREAM_SPLIT" for c in table.column_names if pa.types.is_floating(table.schema.field(c).type)}
        encoding.update({c: "DELTA_BINARY_PACKED" for c in table.column_names if pa.types.is_timestamp(table.schema.field(c).type)})
        pq.write_table(table, tmp, compression="zstd", compression_level=19, use_dictionary=False, column_encoding=encoding)
        os.replace(tmp, out / f"{name}.parquet")


class SimulateError(ValueError):
    """Where the simulator cannot write (the message says why; exit status 2)."""


def simulate_to_folder(
    out: Path,
    *,
    days: float = 1.0,
    seed: int = 0,
    formats: list[str] = ("dbd",),
    byte_order: str = "little",
    factored: bool = True,
    compress: bool = False,
    ideal: bool = False,
    extra_sensors: int = 0,
    **knobs,
) -> int:
    """Simulate a deployment and write it in the chosen formats; returns the number of log files.
    Raises SimulateError for an `out` that is a file or already holds a simulated mission (two
    missions' logs beside one truth would be scored against the wrong one)."""
    if out.exists() and not out.is_dir():
        raise SimulateError(f"--out {out} is a file, not a folder")
    held = [n for n in ("cache", "dbd", "dba", "csv", "truth.parquet", "truth_currents.parquet") if (out / n).exists()]
    if held:
        raise SimulateError(f"--out {out} already holds a simulated mission ({', '.join(held)}): simulate into a new "
                            "or empty folder")
    mission = simulate_mission(days, seed, ideal=ideal, **knobs)
    rng = np.random.default_rng(seed + 1)
    for sub in ["cache", *formats]:
        (out / sub).mkdir(parents=True, exist_ok=True)
    written = 0
    prev: dict[str, dict[str, float]] = {}
    for seg in mission.segments:
        # padded one segment at a time: the padding is most of a wide log's bytes (26 MB a segment)
        flight = padded(seg.flight, extra_sensors, rng)
        firsts = (prev.get("flight"), prev.get("science"))  # before this segment's values replace them
        for kind, table in (("flight", flight), ("science", seg.science)):
            if "dbd" in formats:
                ext = table.header["filename_extension"]
                if compress:
                    ext = ext[0] + "cd"
                write_dbd(
                    table, out / "dbd" / f"{seg.name}.{ext}", byte_order=byte_order, factored=factored,
                    cache_dir=out / "cache", compress=compress, first_cycle=prev.get(kind),
                )
                written += 1
            prev[kind] = _last_values(table)
        if "dba" in formats:
            write_dba(merged_table(flight, seg.science, firsts), out / "dba" / f"{seg.name}.dba")
            written += 1
        if "csv" in formats:
            write_export_csv(export_columns(flight), out / "csv" / f"{seg.name}.csv")
            written += 1
    _write_truth(mission, out)
    return written


def _last_values(table: SensorTable) -> dict[str, float]:
    """Each sensor's last logged value: the next file's first cycle repeats these."""
    out = {}
    for s in table.sensors:
        col = table.columns[s.name]
        idx = np.flatnonzero(~np.isnan(col))
        if idx.size:
            out[s.name] = float(col[idx[-1]])
    return out
