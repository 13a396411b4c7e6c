"""The CTD observations every export writes, built once per deployment, all columns at once.

Rows are the science computer's CTD records (`sci_water_pressure`, `sci_water_temp`,
`sci_water_cond` from raw/*.parquet, each segment from its richest file), in SI units: pressure in
dbar (the oceanographic convention the formats require), temperature in degrees Celsius,
conductivity in S m-1. Position comes from the reconstructed track (navigation/trajectory.parquet)
interpolated to each record's time, not from the glider's own m_lat/m_lon. Depth, practical
salinity and in-situ density follow from TEOS-10 (gsw).

QC flags (the ARGO/IOOS 0-9 scale the formats share): 1 good, 4 outside the variable's valid range,
8 interpolated (positions), 9 missing; salinity and density take the worst flag of the
temperature, conductivity and pressure they come from.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from gliderlog.export.base import ExportError
from gliderlog.ingest.narrow import companions, open_raw
from gliderlog.ingest.parquet import footer_of, source_rank

CTD = {"pressure": "sci_water_pressure", "temperature": "sci_water_temp", "conductivity": "sci_water_cond"}
# factor to the export's unit, by the unit the sensor list gives (lower case)
UNITS = {
    "pressure": {"bar": 10.0, "dbar": 1.0, "decibar": 1.0, "pa": 1e-4, "kpa": 0.1},
    "temperature": {"degc": 1.0, "celsius": 1.0, "degrees_c": 1.0, "c": 1.0, "degree_celsius": 1.0},
    "conductivity": {"s/m": 1.0, "s m-1": 1.0, "ms/cm": 0.1, "ms cm-1": 0.1},
}
# what the Slocum science computer logs them in (its sensor lists say so): the units of a dbd2csv
# export, whose header has names only
SLOCUM_UNITS = {"pressure": "bar", "temperature": "degC", "conductivity": "S/m"}
# valid ranges (those of the IOOS NGDAC v2 template), used for the attributes and the range flags
VALID = {"pressure": (0.0, 2000.0), "depth": (0.0, 2000.0), "temperature": (-5.0, 40.0),
         "conductivity": (0.0, 10.0), "salinity": (0.0, 40.0), "density": (1015.0, 1040.0),
         "lat": (-90.0, 90.0), "lon": (-180.0, 180.0)}
GOOD, BAD, INTERPOLATED, MISSING = 1, 4, 8, 9


@dataclass
class Observations:
    deployment: str
    glider: str
    time: np.ndarray  # seconds since 1970, strictly increasing
    values: dict[str, np.ndarray]  # pressure, depth, temperature, conductivity, salinity, density, lat, lon
    qc: dict[str, np.ndarray]  # int8 flags for each of `values`
    sensors: dict[str, str] = field(default_factory=dict)  # export name -> "sensor [units]" it came from
    track: pd.DataFrame | None = None  # navigation/trajectory.parquet's time, lat, lon

    def __len__(self) -> int:
        return len(self.time)

    def position_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude of the reconstructed track at times `t` (seconds)."""
        return track_position(self.track, np.asarray(t, float))


def _ctd_tables(raw: Path, narrow: dict[str, Path]) -> list[tuple[pd.DataFrame, dict]]:
    """Per segment, the CTD columns of the richest raw file holding them, the science log's before
    the flight log's of the same resolution (a full-resolution .dbd carries the flight computer's
    copy of sci_water_*: about half the samples, on its own clock); read from a file's companion in
    `narrow` where it has one (`ingest.narrow`)."""
    best: dict[str, tuple[tuple[int, bool], pq.ParquetFile, dict]] = {}
    for path in sorted(raw.glob("*.parquet")):
        source = open_raw(path, narrow, ["time", *CTD.values()])
        if CTD["pressure"] not in source.schema_arrow.names:
            continue
        meta = footer_of(source.schema_arrow)
        rank = (source_rank(path, meta), meta.get("gliderlog.kind") != "science")
        seg = meta.get("gliderlog.segment", path.name)
        if seg not in best or rank < best[seg][0]:
            best[seg] = (rank, source, meta)
    out = []
    for _, source, meta in best.values():
        cols = ["time", *[c for c in CTD.values() if c in source.schema_arrow.names]]
        out.append((source.read(columns=cols, use_threads=False).to_pandas(), meta))
    return out


def _factor(name: str, units: str, where: str) -> float:
    factor = UNITS[name].get(units.strip().lower())
    if factor is None:
        raise ExportError(f"{where}: {CTD[name]} is logged in {units!r}; known units: {', '.join(UNITS[name])}")
    return factor


def range_flags(values: np.ndarray, name: str) -> np.ndarray:
    lo, hi = VALID[name]
    flags = np.where((values >= lo) & (values <= hi), GOOD, BAD).astype("i1")
    flags[~np.isfinite(values)] = MISSING
    return flags


def track_position(traj: pd.DataFrame, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Latitude and longitude of the reconstructed track at times `t` (NaN outside it).
    Longitude is interpolated unwrapped, so a track over the antimeridian stays on it."""
    tt = traj["time"].astype("int64").to_numpy() / 1e9
    lat, lon = traj["lat"].to_numpy(float), traj["lon"].to_numpy(float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    tt, lat, lon = tt[ok], lat[ok], lon[ok]
    if len(tt) == 0:
        return np.full(len(t), np.nan), np.full(len(t), np.nan)
    lon_u = np.degrees(np.unwrap(np.radians(lon)))
    out_lat = np.interp(t, tt, lat, left=np.nan, right=np.nan)
    out_lon = np.interp(t, tt, lon_u, left=np.nan, right=np.nan)
    return out_lat, (out_lon + 180.0) % 360.0 - 180.0


def _check_track_is_current(folder: Path, report: dict) -> None:
    """The track must be of raw/'s flight logs as the report lists them: `ingest` bringing a
    deployment new flight logs leaves navigation/ the old logs' track. The digest navigation/ was
    made from (its tables' `gliderlog.inputs`) is made again from the report's files, this version
    and the tables' own parameters, as `process` does to decide whether to navigate again (science
    logs are not in it). Tables of an older layout without a digest, or a copy without a report,
    have nothing to check against."""
    if not report.get("files"):
        return
    from gliderlog.nav.inputs import navigation_digest

    try:
        meta = pq.read_metadata(folder / "navigation" / "trajectory.parquet").metadata or {}
    except (OSError, ValueError) as exc:
        raise ExportError(f"{folder.name}: navigation/trajectory.parquet unreadable ({exc}): run gliderlog process "
                          "on its logs first") from None
    made_from, params = meta.get(b"gliderlog.inputs"), meta.get(b"gliderlog.pipeline")
    if made_from is None or params is None:
        return
    if made_from.decode() != navigation_digest(report["files"], json.loads(params)):
        raise ExportError(f"{folder.name}: navigation/ is not the track of raw/'s flight logs as they are now "
                          "(logs ingested since, or another gliderlog version made it): run gliderlog process on "
                          "its logs first")


def build_observations(folder: Path, report: dict | None = None) -> Observations:
    """The deployment's CTD records with position, depth, salinity, density and flags. `report`:
    the deployment's report as the run deriving it holds it (its report.json on disk, where not
    given, is the previous run's until the derivation ends: its files' sha256 name the companions
    of logs since re-sent)."""
    if report is None:
        report = json.loads((folder / "report.json").read_text()) if (folder / "report.json").exists() else {}
    tables = _ctd_tables(folder / "raw", companions(folder.parent, report))
    if not tables:
        raise ExportError(f"{folder.name}: no CTD records ({CTD['pressure']} in no raw file)")
    pieces, sensors, glider = [], {}, report.get("glider", "")
    for frame, meta in tables:
        units = {s[0]: s[1] for s in json.loads(meta.get("gliderlog.sensors", "[]"))}
        glider = glider or meta.get("gliderlog.glider", "")
        part = {"time": frame["time"].astype("int64").to_numpy() / 1e9}
        for name, sensor in CTD.items():
            if sensor in frame:
                u = units.get(sensor, "")
                said = f"{sensor} [{u}]"
                if not u.strip() and meta.get("gliderlog.csv_style") == "dbd2csv":
                    u = SLOCUM_UNITS[name]
                    said = f"{sensor} [{u}: Slocum's unit; the dbd2csv file names none]"
                part[name] = frame[sensor].to_numpy(float) * _factor(name, u, meta.get("gliderlog.source_file", ""))
                sensors.setdefault(name, said)
            else:
                part[name] = np.full(len(frame), np.nan)
        pieces.append(part)
    cols = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
    # a CTD record is one where the CTD logged anything; the science computer writes every sensor's
    # row, so most rows hold none of the three
    keep = np.isfinite(cols["pressure"]) | np.isfinite(cols["temperature"]) | np.isfinite(cols["conductivity"])
    keep &= np.isfinite(cols["time"])
    # all three exactly 0: the science computer's row for a CTD not sampling yet (powering up, in
    # air), not a measurement: 0 degC, 0 S/m at 0 dbar would pass every range check as good
    keep &= ~((cols["pressure"] == 0) & (cols["temperature"] == 0) & (cols["conductivity"] == 0))
    if not keep.any():
        raise ExportError(f"{folder.name}: no CTD records (every row of {CTD['pressure']} is empty or the science "
                          f"computer's all-zero row of a CTD not sampling)")
    order = np.argsort(cols["time"][keep], kind="stable")
    cols = {k: v[keep][order] for k, v in cols.items()}
    # the formats need strictly increasing time: a repeated timestamp (a segment logged by two
    # files of the same rank) keeps its first record
    first = np.r_[True, np.diff(cols["time"]) > 0]
    cols = {k: v[first] for k, v in cols.items()}
    t = cols.pop("time")

    import gsw  # here: `CTD` is read where no export runs (pipeline.narrow_columns)

    _check_track_is_current(folder, report)
    traj = pd.read_parquet(folder / "navigation" / "trajectory.parquet", columns=["time", "lat", "lon"])
    lat, lon = track_position(traj, t)
    p, temp, cond = cols["pressure"], cols["temperature"], cols["conductivity"]
    lat_for_gsw = np.where(np.isfinite(lat), lat, np.nanmedian(lat) if np.isfinite(lat).any() else 0.0)
    lon_for_gsw = np.where(np.isfinite(lon), lon, np.nanmedian(lon) if np.isfinite(lon).any() else 0.0)
    depth = -gsw.z_from_p(p, lat_for_gsw)
    salinity = gsw.SP_from_C(cond * 10.0, temp, p)  # gsw takes mS cm-1
    sa = gsw.SA_from_SP(salinity, p, lon_for_gsw, lat_for_gsw)
    density = gsw.rho(sa, gsw.CT_from_t(sa, temp, p), p)
    values = {"pressure": p, "depth": depth, "temperature": temp, "conductivity": cond,
              "salinity": salinity, "density": density, "lat": lat, "lon": lon}
    qc = {name: range_flags(values[name], name) for name in ("pressure", "depth", "temperature", "conductivity")}
    worst = np.maximum.reduce([qc["temperature"], qc["conductivity"], qc["pressure"]])
    for name in ("salinity", "density"):
        qc[name] = np.maximum(range_flags(values[name], name), worst).astype("i1")
    for name in ("lat", "lon"):
        qc[name] = np.where(np.isfinite(values[name]), INTERPOLATED, MISSING).astype("i1")
    sensors.update(lat="navigation/trajectory.parquet lat", lon="navigation/trajectory.parquet lon",
                   depth="From pressure and latitude (TEOS-10, gsw.z_from_p)",
                   salinity="Practical salinity from conductivity, temperature and pressure (TEOS-10, gsw.SP_from_C)",
                   density="In-situ density (TEOS-10, gsw.rho of absolute salinity, conservative temperature, pressure)")
    return Observations(folder.name, glider or folder.name.rsplit("-", 1)[0], t, values, qc, sensors, traj)
