"""IOOS glider DAC profile files (NGDAC NetCDF v2): `export/ngdac/<glider>-<YYYYMMDDTHHMMSS>.nc`.

One file per profile (profiles.py), named by the profile's first record. Positions are the
reconstructed track's; u/v, time_uv, lat_uv and lon_uv are our depth-averaged current of the dive
that contains the profile's mid-point (navigation/currents.parquet, placed at mid-dive), not the
glider's m_water_vx/vy of the next surfacing. Files are NetCDF-3 classic (cdf.py), which the DAC
accepts; every attribute the gliderdac compliance check requires is written, from the metadata
file where only a person can know it.

The variables' attributes are encoded once per export; each profile adds only its data and a few
per-file global attributes, written in a pool of processes over the profiles.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import time as _time
from pathlib import Path

import numpy as np
import pandas as pd

from gliderlog import __version__
from gliderlog.executors.local import ignore_interrupts
from gliderlog.export import cdf
from gliderlog.export.base import ExportResult, Manifest
from gliderlog.export.metadata import Metadata
from gliderlog.export.observations import GOOD, INTERPOLATED, MISSING, VALID, Observations
from gliderlog.export.profiles import ProfileParams, split_profiles

FILL = -999.0
FILL_QC = np.int8(-127)
QC_ATTRS = {
    "flag_meanings": "no_qc_performed good_data probably_good_data bad_data_that_are_potentially_correctable "
                     "bad_data value_changed not_used not_used interpolated_value missing_value",
    "flag_values": np.arange(10, dtype="i1"), "valid_min": np.int8(0), "valid_max": np.int8(9),
}
REQUIRED = {
    "deployment": ("title", "summary", "comment", "institution", "project", "wmo_id", "sea_name",
                   "contributor_name", "contributor_role", "creator_name", "creator_email", "creator_url",
                   "publisher_name", "publisher_email", "publisher_url", "license", "references",
                   "metadata_link", "naming_authority"),
    "ctd": ("make_model", "serial_number", "calibration_date", "calibration_report", "factory_calibrated"),
}
DEFAULT_GLOBALS = {  # format facts, not deployment facts: the metadata file may override them
    "Conventions": "CF-1.6, Unidata Dataset Discovery v1.0",
    "Metadata_Conventions": "CF-1.6, Unidata Dataset Discovery v1.0",
    "format_version": "IOOS_Glider_NetCDF_v2.0.nc",
    "platform_type": "Slocum Glider",
    "source": "Observational data from a profiling glider",
    "processing_level": "L2: positions from gliderlog's reconstructed track; range-checked, no other QC",
    "keywords": "AUVS > Autonomous Underwater Vehicles, Oceans > Ocean Pressure > Water Pressure, "
                "Oceans > Ocean Temperature > Water Temperature, Oceans > Salinity/Density > Conductivity, "
                "Oceans > Salinity/Density > Density, Oceans > Salinity/Density > Salinity",
    "keywords_vocabulary": "GCMD Science Keywords",
    "standard_name_vocabulary": "CF Standard Name Table v27",
    "geospatial_lat_units": "degrees_north", "geospatial_lon_units": "degrees_east",
    "geospatial_vertical_units": "m", "geospatial_vertical_positive": "down",
}
TIME_UNITS = "seconds since 1970-01-01T00:00:00Z"
DAC_COMMENT = ("Depth-averaged current over the dive that contains the profile, from gliderlog's "
               "reconstruction (the drift between the dive's start and end positions less the dead-"
               "reckoned track), placed at mid-dive.")


def _qc(name: str, standard_name: str) -> dict:
    return {"_FillValue": FILL_QC, "long_name": f"{name} Quality Flag", "standard_name": f"{standard_name} status_flag", **QC_ATTRS}


def _data_attrs(name, standard_name, units, long_name, obs_type, comment, meta: Metadata, instrument=True):
    lo, hi = VALID[name]
    a = {"_FillValue": FILL, "ancillary_variables": f"{name}_qc", "long_name": long_name,
         "observation_type": obs_type, "platform": "platform", "standard_name": standard_name, "units": units,
         "valid_min": lo, "valid_max": hi, "comment": comment}
    if instrument:
        a["instrument"] = "instrument_ctd"
        for what in ("accuracy", "precision", "resolution"):
            # from the CTD's specification when the metadata gives it; never a made-up number
            a[what] = str(meta.ctd.get(f"{name}_{what}", "not known"))
    return a


def variables(obs: Observations, meta: Metadata) -> list[cdf.VarSpec]:
    """Every variable's name, dimensions, type and attributes, in the file's order."""
    glider = obs.glider
    t = ("time",)
    src = obs.sensors
    out = [cdf.variable("trajectory", ("traj_strlen",), "S1", {
        "cf_role": "trajectory_id", "long_name": "Trajectory/Deployment Name",
        "comment": "A trajectory is a single deployment of a glider and may span multiple data files."})]
    out.append(cdf.variable("time", t, "f8", {
        "ancillary_variables": "time_qc", "calendar": "gregorian", "long_name": "Time", "observation_type": "measured",
        "standard_name": "time", "units": TIME_UNITS, "axis": "T", "comment": "Time of each CTD record (science computer)"}))
    for name, long_name in (("lat", "Latitude"), ("lon", "Longitude")):
        lo, hi = VALID[name]
        out.append(cdf.variable(name, t, "f8", {
            "_FillValue": FILL, "ancillary_variables": f"{name}_qc",
            "comment": "gliderlog's reconstructed track (GPS fixes, and dead reckoning corrected to them under water) "
                       "interpolated to the time of each CTD record",
            "coordinate_reference_frame": "urn:ogc:crs:EPSG::4326", "long_name": long_name,
            "observation_type": "calculated", "platform": "platform", "reference": "WGS84",
            "standard_name": {"lat": "latitude", "lon": "longitude"}[name],
            "units": {"lat": "degrees_north", "lon": "degrees_east"}[name], "valid_min": lo, "valid_max": hi}))
    for name, std, units, long_name, kind, comment in (
        ("pressure", "sea_water_pressure", "dbar", "Pressure", "measured", f"CTD pressure, {src.get('pressure', '')} in dbar"),
        ("depth", "depth", "m", "Depth", "calculated", "From pressure and latitude (TEOS-10, gsw.z_from_p)"),
        ("temperature", "sea_water_temperature", "Celsius", "Temperature", "measured", f"{src.get('temperature', '')}"),
        ("conductivity", "sea_water_electrical_conductivity", "S m-1", "Conductivity", "measured", f"{src.get('conductivity', '')}"),
        ("salinity", "sea_water_practical_salinity", "1e-3", "Salinity", "calculated", "Practical salinity (TEOS-10, gsw.SP_from_C)"),
        ("density", "sea_water_density", "kg m-3", "Density", "calculated", "In-situ density (TEOS-10, gsw.rho of SA, CT, p)"),
    ):
        a = _data_attrs(name, std, units, long_name, kind, comment, meta)
        if name in ("pressure", "depth"):
            a.update(positive="down", reference_datum="sea-surface")
        out.append(cdf.variable(name, t, "f8", a))
    for name, std in (("time", "time"), ("lat", "latitude"), ("lon", "longitude"), ("pressure", "sea_water_pressure"),
                      ("depth", "depth"), ("temperature", "sea_water_temperature"),
                      ("conductivity", "sea_water_electrical_conductivity"), ("salinity", "sea_water_practical_salinity"),
                      ("density", "sea_water_density")):
        out.append(cdf.variable(f"{name}_qc", t, "i1", _qc(name, std)))

    out.append(cdf.variable("profile_id", (), "i4", {
        "_FillValue": np.int32(-1), "long_name": "Profile ID", "valid_min": np.int32(1), "valid_max": np.int32(2**31 - 1),
        "comment": "Sequential profile number within the trajectory; unique in each file of one deployment"}))
    scalar = {"observation_type": "calculated", "platform": "platform", "_FillValue": FILL}
    out.append(cdf.variable("profile_time", (), "f8", {**scalar, "long_name": "Profile Center Time", "standard_name": "time",
               "units": TIME_UNITS, "calendar": "gregorian", "comment": "Mid-point of the profile's first and last records"}))
    for name, std, units, long_name in (("profile_lat", "latitude", "degrees_north", "Profile Center Latitude"),
                                        ("profile_lon", "longitude", "degrees_east", "Profile Center Longitude")):
        lo, hi = VALID[name[-3:]]
        out.append(cdf.variable(name, (), "f8", {**scalar, "long_name": long_name, "standard_name": std, "units": units,
                   "valid_min": lo, "valid_max": hi, "comment": "The reconstructed track at profile_time"}))
    out.append(cdf.variable("time_uv", (), "f8", {**scalar, "long_name": "Depth-Averaged Time", "standard_name": "time",
               "units": TIME_UNITS, "calendar": "gregorian", "comment": DAC_COMMENT}))
    for name, std, units, long_name, lo, hi in (
        ("lat_uv", "latitude", "degrees_north", "Depth-Averaged Latitude", -90.0, 90.0),
        ("lon_uv", "longitude", "degrees_east", "Depth-Averaged Longitude", -180.0, 180.0),
        ("u", "eastward_sea_water_velocity", "m s-1", "Depth-Averaged Eastward Sea Water Velocity", -10.0, 10.0),
        ("v", "northward_sea_water_velocity", "m s-1", "Depth-Averaged Northward Sea Water Velocity", -10.0, 10.0),
    ):
        out.append(cdf.variable(name, (), "f8", {**scalar, "long_name": long_name, "standard_name": std, "units": units,
                   "valid_min": lo, "valid_max": hi, "comment": DAC_COMMENT}))
    for name, std in (("profile_time", "time"), ("profile_lat", "latitude"), ("profile_lon", "longitude"),
                      ("time_uv", "time"), ("lat_uv", "latitude"), ("lon_uv", "longitude"),
                      ("u", "eastward_sea_water_velocity"), ("v", "northward_sea_water_velocity")):
        out.append(cdf.variable(f"{name}_qc", (), "i1", _qc(name, std)))

    model = str(meta.platform.get("model", "Slocum Glider"))
    out.append(cdf.variable("platform", (), "i4", {
        "_FillValue": np.int32(-999), "id": glider, "instrument": "instrument_ctd", "type": "platform",
        "long_name": f"{model} {glider}", "wmo_id": str(meta.global_attrs("ngdac")["wmo_id"]),
        "comment": str(meta.platform.get("comment", f"{model} {glider}"))}))
    ctd = meta.ctd
    out.append(cdf.variable("instrument_ctd", (), "i4", {
        "_FillValue": np.int32(-999), "long_name": str(ctd.get("long_name", ctd["make_model"])),
        "make_model": str(ctd["make_model"]), "serial_number": str(ctd["serial_number"]),
        "calibration_date": str(ctd["calibration_date"]), "calibration_report": str(ctd["calibration_report"]),
        "factory_calibrated": str(ctd["factory_calibrated"]), "comment": str(ctd.get("comment", ctd["make_model"])),
        "platform": "platform", "type": "instrument"}))
    return out


def _iso(t: float) -> str:
    return _time.strftime("%Y-%m-%dT%H:%M:%SZ", _time.gmtime(t))


class _Job:
    """Everything a worker needs, built once; workers inherit it by fork and get index ranges."""

    def __init__(self, folder: Path, obs: Observations, meta: Metadata, profiles, currents: pd.DataFrame, now: float):
        self.out = folder / "export" / "ngdac"
        self.specs = variables(obs, meta)
        globals_ = {**DEFAULT_GLOBALS, **meta.global_attrs("ngdac")}
        globals_["wmo_id"] = str(globals_["wmo_id"])  # an identifier (text in NGDAC v2), though TOML may give a number
        # the content a file is compared by leaves out when it was written (history, date_*)
        self.digest_salt = cdf.attribute_items(globals_)[1] + b"".join(s.attrs for s in self.specs)
        globals_["history"] = (str(globals_["history"]) + "\n" if "history" in globals_ else "") + \
            f"{_iso(now)} gliderlog {__version__} export --format ngdac"
        self.static = cdf.attribute_items(globals_)
        self.dates = {k: _iso(now) for k in ("date_created", "date_issued", "date_modified")}
        self.trajectory = np.array(obs.deployment.encode())
        self.glider = obs.glider
        names = ("time", "lat", "lon", "pressure", "depth", "temperature", "conductivity", "salinity", "density")
        self.columns = [obs.time] + [np.where(np.isfinite(obs.values[n]), obs.values[n], FILL) for n in names[1:]]
        self.flags = [np.full(len(obs), GOOD, "i1")] + [obs.qc[n] for n in names[1:]]
        self.depth = obs.values["depth"]
        self.lat, self.lon = obs.values["lat"], obs.values["lon"]
        self.start, self.stop = profiles.start, profiles.stop
        t0, t1 = obs.time[self.start], obs.time[self.stop - 1]
        self.ptime = (t0 + t1) / 2
        self.plat, self.plon = obs.position_at(self.ptime)
        self.uv = _currents_at(currents, self.ptime)

    def name(self, i: int) -> str:
        return f"{self.glider}-{_time.strftime('%Y%m%dT%H%M%S', _time.gmtime(self.columns[0][self.start[i]]))}.nc"

    def profile(self, i: int) -> tuple[dict, list, bytes]:
        a, b = self.start[i], self.stop[i]
        scalars = [self.ptime[i], self.plat[i], self.plon[i], *self.uv[i]]
        filled = [v if np.isfinite(v) else FILL for v in scalars]
        flags = [GOOD, INTERPOLATED if np.isfinite(self.plat[i]) else MISSING,
                 INTERPOLATED if np.isfinite(self.plon[i]) else MISSING] + \
                [GOOD if np.isfinite(v) else MISSING for v in self.uv[i]]
        data = [self.trajectory] + [c[a:b] for c in self.columns] + [f[a:b] for f in self.flags] + \
               [np.int32(i + 1)] + filled + [np.int8(f) for f in flags] + [np.int32(0), np.int32(0)]
        z, la, lo = self.depth[a:b], self.lat[a:b], self.lon[a:b]
        per_file = {"id": self.name(i)[:-3],
                    "time_coverage_start": _iso(self.columns[0][a]), "time_coverage_end": _iso(self.columns[0][b - 1])}
        for key, arr in (("lat", la), ("lon", lo), ("vertical", z)):
            if np.isfinite(arr).any():
                per_file[f"geospatial_{key}_min"], per_file[f"geospatial_{key}_max"] = float(np.nanmin(arr)), float(np.nanmax(arr))
        h = hashlib.blake2b(self.digest_salt, digest_size=16)
        h.update(repr(sorted(per_file.items())).encode())
        for d in data:
            h.update(np.ascontiguousarray(d).tobytes())
        return per_file, data, h.hexdigest().encode()

    def run(self, indices, previous: dict[str, str]) -> list[tuple[str, str, bool]]:
        done = []
        for i in indices:
            name = self.name(i)
            per_file, data, digest = self.profile(i)
            digest = digest.decode()
            path = self.out / name
            if previous.get(name) == digest and path.exists():
                done.append((name, digest, False))
                continue
            dims = {"time": int(self.stop[i] - self.start[i]), "traj_strlen": len(self.trajectory.item())}
            cdf.write(path, dims, cdf.attributes({**per_file, **self.dates}, self.static), self.specs, data)
            done.append((name, digest, True))
        return done


def _currents_at(currents: pd.DataFrame, t: np.ndarray) -> np.ndarray:
    """(time_uv, lat_uv, lon_uv, u, v) of the dive whose [t_start, t_end] holds each time; NaN where none."""
    out = np.full((len(t), 5), np.nan)
    if len(currents) == 0 or len(t) == 0:
        return out
    cur = currents.sort_values("t_start")
    ts = cur["t_start"].astype("int64").to_numpy() / 1e9
    te = cur["t_end"].astype("int64").to_numpy() / 1e9
    vals = np.column_stack([cur["time_uv"].astype("int64").to_numpy() / 1e9,
                            *[cur[c].to_numpy(float) for c in ("lat_uv", "lon_uv", "u_mps", "v_mps")]])
    j = np.searchsorted(ts, t, side="right") - 1
    inside = (j >= 0) & (t <= te[np.clip(j, 0, None)])
    out[inside] = vals[j[inside]]
    return out


_ACTIVE: _Job | None = None  # the job forked workers inherit


def _work(args):
    indices, previous = args
    return _ACTIVE.run(indices, previous)


class NgdacExporter:
    name = "ngdac"
    required = REQUIRED

    def export(self, folder: Path, obs: Observations, meta: Metadata, *, profile_params: ProfileParams = ProfileParams(),
               workers: int | None = None, now: float | None = None) -> ExportResult:
        global _ACTIVE
        meta.require(self.name, self.required)
        profiles = split_profiles(obs.time, obs.values["depth"], profile_params)
        currents = pd.read_parquet(folder / "navigation" / "currents.parquet")
        job = _Job(folder, obs, meta, profiles, currents, _time.time() if now is None else now)
        job.out.mkdir(parents=True, exist_ok=True)
        manifest = Manifest(job.out)
        # a profile the track does not reach (science logs after the last flight log) has no
        # position, which the DAC requires of every file: left out, and counted
        placed = np.flatnonzero(np.isfinite(job.plat) & np.isfinite(job.plon))
        n = len(placed)
        workers = min(workers or os.cpu_count() or 1, max(n // 32, 1))  # a pool pays for itself past a few dozen
        # a daemonic process (a Dask worker) may have no children: its deployment is the unit then
        if workers > 1 and "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon:
            _ACTIVE = job
            try:
                # contiguous chunks, a few per worker, so the slower one is not left with the tail
                chunks = np.array_split(placed, workers * 4)
                with multiprocessing.get_context("fork").Pool(workers, initializer=ignore_interrupts) as pool:
                    parts = pool.map(_work, [(c, manifest.previous) for c in chunks])
            finally:
                _ACTIVE = None
            done = [d for p in parts for d in p]
        else:
            done = job.run(placed, manifest.previous)
        result = ExportResult(job.out, unplaced=len(profiles) - n)
        for name, digest, wrote in done:
            manifest.current[name] = digest
            if wrote:
                result.written.append(job.out / name)
            else:
                result.unchanged += 1
        manifest.finish(result)
        return result
