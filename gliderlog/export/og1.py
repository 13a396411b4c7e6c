"""OceanGliders OG1 (format 1.0): one trajectory file, `export/og1/<deployment>.nc`.

Dimension N_MEASUREMENTS: every CTD record and every valid GPS fix, in time order. TIME,
LATITUDE, LONGITUDE (the reconstructed track), DEPTH, PRES, TEMP, CNDC, PSAL, DENSITY and their _QC
flags; TIME_GPS, LATITUDE_GPS, LONGITUDE_GPS filled at the fixes' rows; PROFILE_NUMBER (the NGDAC
export's profile_id, the same split); the platform's variables (PLATFORM_MODEL, WMO_IDENTIFIER,
PLATFORM_SERIAL_NUMBER, DEPLOYMENT_TIME/LATITUDE/LONGITUDE from the first valid fix); and the CTD
as a SENSOR_CTD_<serial> variable that the measured variables name in `sensor`. Variable names are
upper case, attribute names lower case, dates YYYYmmddTHHMMSS, and every N_MEASUREMENTS variable
carries its OG1 vocabulary URI.
"""

from __future__ import annotations

import hashlib
import re
import time as _time
from pathlib import Path

import numpy as np
import pandas as pd

from gliderlog import __version__
from gliderlog.export import cdf
from gliderlog.export.base import ExportResult, Manifest
from gliderlog.export.metadata import FIXED, Metadata
from gliderlog.export.ngdac import QC_ATTRS
from gliderlog.export.observations import GOOD, MISSING, VALID, Observations
from gliderlog.export.profiles import ProfileParams, split_profiles

VOCAB = "http://vocab.nerc.ac.uk/collection/OG1/current/{}/"
W08 = "https://vocab.nerc.ac.uk/collection/W08/current/"
N = ("N_MEASUREMENTS",)
FILL = np.nan  # OG1 (CF) floats: NaN is the fill
REQUIRED = {
    "deployment": ("title", "comment", "institution", "wmo_id", "contributor_name", "contributor_email",
                   "contributor_role", "contributing_institutions_role"),
    "platform": ("model", "serial_number"),
    "ctd": ("make_model", "serial_number"),
}
# export column -> (OG1 name, vocabulary term, standard_name, units, long_name)
MEASURED = {
    "pressure": ("PRES", "PRES", "sea_water_pressure", "dbar", "Pressure of the water body by CTD"),
    "depth": ("DEPTH", "DEPTH", "depth", "m", "Depth from pressure and latitude (TEOS-10)"),
    "temperature": ("TEMP", "TEMP", "sea_water_temperature", "degree_Celsius", "Temperature of the water body by CTD"),
    "conductivity": ("CNDC", "CNDC", "sea_water_electrical_conductivity", "S m-1", "Electrical conductivity of the water body by CTD"),
    "salinity": ("PSAL", "PSAL", "sea_water_practical_salinity", "1e-3", "Practical salinity (TEOS-10)"),
    "density": ("DENSITY", "DENSITY", "sea_water_density", "kg m-3", "In-situ density (TEOS-10)"),
}


def _date(t: float) -> str:
    return _time.strftime("%Y%m%dT%H%M%S", _time.gmtime(t))


def _text(value: str) -> np.ndarray:
    return np.array(str(value).encode())


def _qc_attrs(name: str) -> dict:
    return {"_FillValue": np.int8(-127), "long_name": f"Quality flag of {name}", "standard_name": "status_flag",
            "conventions": "ARGO reference table 2", **QC_ATTRS}


def _rows(obs: Observations, fixes: pd.DataFrame):
    """N_MEASUREMENTS: the CTD rows and the valid fixes' rows, merged by time; where each came from."""
    valid = fixes[fixes["valid"].to_numpy(bool)]
    tf = valid["time"].astype("int64").to_numpy() / 1e9
    t = np.union1d(obs.time, tf)
    ctd_row = np.searchsorted(t, obs.time)
    fix_row = np.searchsorted(t, tf)
    return t, ctd_row, fix_row, valid


def _spread(n: int, rows: np.ndarray, values: np.ndarray, fill) -> np.ndarray:
    out = np.full(n, fill, dtype=np.result_type(values, np.asarray(fill)))
    out[rows] = values
    return out


class Og1Exporter:
    name = "og1"
    required = REQUIRED

    def export(self, folder: Path, obs: Observations, meta: Metadata, *, profile_params: ProfileParams = ProfileParams(),
               workers: int | None = None, now: float | None = None) -> ExportResult:
        meta.require(self.name, self.required)
        now = _time.time() if now is None else now
        fixes = pd.read_parquet(folder / "navigation" / "fixes.parquet", columns=["time", "lat", "lon", "valid"])
        t, ctd_row, fix_row, valid = _rows(obs, fixes)
        n = len(t)
        lat, lon = obs.position_at(t)
        profiles = split_profiles(obs.time, obs.values["depth"], profile_params)
        number = np.full(len(obs), np.nan)
        ids = np.repeat(np.arange(1, len(profiles) + 1), profiles.stop - profiles.start)
        number[np.concatenate([np.arange(a, b) for a, b in zip(profiles.start, profiles.stop)] or [np.array([], int)])] = ids

        ctd_serial = re.sub(r"[^A-Z0-9]", "", str(meta.ctd["serial_number"]).upper()) or "0"
        sensor = f"SENSOR_CTD_{ctd_serial}"
        specs, data, dims = [], [], {"N_MEASUREMENTS": n}

        def add(name, dimensions, dtype, attrs, values):
            specs.append(cdf.variable(name, dimensions, dtype, attrs))
            data.append(values)

        def add_text(name, value, attrs):
            raw = _text(value)
            dim = f"STRING{max(len(raw.item()), 1)}"
            dims[dim] = max(len(raw.item()), 1)
            add(name, (dim,), "S1", attrs, raw if len(raw.item()) else np.array(b" "))

        add("TIME", N, "f8", {"long_name": "Time of the measurement", "standard_name": "time", "units": "seconds since 1970-01-01T00:00:00Z",
                              "calendar": "gregorian", "axis": "T", "observation_type": "measured", "vocabulary": VOCAB.format("TIME")}, t)
        for name, term, std, values, units in (("LATITUDE", "LAT", "latitude", lat, "degrees_north"),
                                               ("LONGITUDE", "LON", "longitude", lon, "degrees_east")):
            lo, hi = VALID[std[:3]]
            add(name, N, "f8", {"_FillValue": FILL, "long_name": f"{std.capitalize()} of the reconstructed track",
                                "standard_name": std, "units": units, "valid_min": lo, "valid_max": hi,
                                "axis": "Y" if std == "latitude" else "X",
                                "reference": "WGS84", "coordinate_reference_frame": "urn:ogc:crs:EPSG::4326",
                                "observation_type": "calculated", "ancillary_variables": f"{name}_QC",
                                "comment": "gliderlog's reconstructed track (GPS fixes, and dead reckoning corrected to them "
                                           "under water) interpolated to each measurement's time",
                                "vocabulary": VOCAB.format(term)}, values)
        for key, (name, term, std, units, long_name) in MEASURED.items():
            lo, hi = VALID[key]
            add(name, N, "f8", {"_FillValue": FILL, "long_name": long_name, "standard_name": std, "units": units,
                                "valid_min": lo, "valid_max": hi, "sensor": sensor, "ancillary_variables": f"{name}_QC",
                                "observation_type": "measured" if key in ("pressure", "temperature", "conductivity") else "calculated",
                                "comment": obs.sensors.get(key, ""), "vocabulary": VOCAB.format(term),
                                **({"positive": "down"} if key in ("pressure", "depth") else {})},
                _spread(n, ctd_row, obs.values[key], np.nan))
        qc_lat = np.where(np.isfinite(lat), 8, MISSING).astype("i1")
        add("TIME_QC", N, "i1", _qc_attrs("TIME"), np.full(n, GOOD, "i1"))
        add("LATITUDE_QC", N, "i1", _qc_attrs("LATITUDE"), qc_lat)
        add("LONGITUDE_QC", N, "i1", _qc_attrs("LONGITUDE"), qc_lat)
        for key, (name, *_rest) in MEASURED.items():
            add(f"{name}_QC", N, "i1", _qc_attrs(name), _spread(n, ctd_row, obs.qc[key], np.int8(MISSING)).astype("i1"))
        add("TIME_GPS", N, "f8", {"_FillValue": FILL, "long_name": "Time of each GPS fix", "standard_name": "time",
                                  "units": "seconds since 1970-01-01T00:00:00Z", "calendar": "gregorian",
                                  "vocabulary": VOCAB.format("TIME_GPS")}, _spread(n, fix_row, t[fix_row], np.nan))
        for name, term, std, col, units in (("LATITUDE_GPS", "LAT_GPS", "latitude", "lat", "degrees_north"),
                                            ("LONGITUDE_GPS", "LON_GPS", "longitude", "lon", "degrees_east")):
            lo, hi = VALID[col]
            add(name, N, "f8", {"_FillValue": FILL, "long_name": f"{std.capitalize()} of each valid GPS fix",
                                "standard_name": std, "units": units, "valid_min": lo, "valid_max": hi,
                                "observation_type": "measured", "vocabulary": VOCAB.format(term)},
                _spread(n, fix_row, valid[col].to_numpy(float), np.nan))
        add("PROFILE_NUMBER", N, "f8", {"_FillValue": FILL, "long_name": "Profile number (the NGDAC export's profile_id)",
                                        "units": "1", "vocabulary": VOCAB.format("PROFILE_NUMBER")},
            _spread(n, ctd_row, number, np.nan))

        first = valid.iloc[0] if len(valid) else None
        add("DEPLOYMENT_TIME", (), "f8", {"long_name": "Time of the deployment's first valid GPS fix", "standard_name": "time",
                                          "units": "seconds since 1970-01-01T00:00:00Z", "calendar": "gregorian", "_FillValue": FILL},
            np.float64(first["time"].value / 1e9) if first is not None else np.float64(np.nan))
        for name, col, std, units in (("DEPLOYMENT_LATITUDE", "lat", "latitude", "degrees_north"),
                                      ("DEPLOYMENT_LONGITUDE", "lon", "longitude", "degrees_east")):
            add(name, (), "f8", {"long_name": f"{std.capitalize()} of the deployment's first valid GPS fix",
                                 "standard_name": std, "units": units, "_FillValue": FILL},
                np.float64(first[col]) if first is not None else np.float64(np.nan))
        add_text("TRAJECTORY", obs.deployment, {"cf_role": "trajectory_id", "long_name": "Trajectory (deployment) name"})
        add_text("PLATFORM_MODEL", meta.platform["model"], {"long_name": "Model of the glider"})
        add_text("PLATFORM_SERIAL_NUMBER", meta.platform["serial_number"], {"long_name": "Glider serial number"})
        add_text("WMO_IDENTIFIER", meta.global_attrs(self.name)["wmo_id"], {"long_name": "WMO id of the glider"})
        ctd = meta.ctd
        add(sensor, (), "i4", {"long_name": str(ctd.get("long_name", ctd["make_model"])),
                               "sensor_type": "CTD", "sensor_model": str(ctd["make_model"]),
                               "sensor_serial_number": str(ctd["serial_number"]),
                               **{f"sensor_{k}": str(ctd[k]) for k in ("maker", "calibration_date") if k in ctd}},
            np.int32(0))

        attrs = self._globals(obs, meta, t, lat, lon, now)
        out = folder / "export" / "og1"
        path = out / f"{obs.deployment}.nc"
        manifest = Manifest(out)
        h = hashlib.blake2b(cdf.attribute_items({k: v for k, v in attrs.items()
                                                  if k not in ("date_created", "date_modified", "history")})[1], digest_size=16)
        for s, d in zip(specs, data):
            h.update(s.attrs)
            h.update(np.ascontiguousarray(d).tobytes())
        digest = h.hexdigest()
        result = ExportResult(out)
        manifest.current[path.name] = digest
        if manifest.unchanged(path.name, digest):
            result.unchanged = 1
        else:
            out.mkdir(parents=True, exist_ok=True)
            cdf.write(path, dims, cdf.attributes(attrs), specs, data)
            result.written.append(path)
        manifest.finish(result)
        return result

    def _globals(self, obs, meta: Metadata, t, lat, lon, now) -> dict:
        given = meta.global_attrs(self.name)
        attrs = {
            "title": given["title"], "platform": "sub-surface gliders",
            "platform_vocabulary": "https://vocab.nerc.ac.uk/collection/L06/current/27/",
            "id": obs.deployment, "contributor_role_vocabulary": W08,
            "contributing_institutions": given.get("contributing_institutions", given["institution"]),
            "contributing_institutions_role_vocabulary": W08,
            "rtqc_method": "gliderlog range checks: flag 4 outside each variable's valid_min..valid_max, "
                           "8 positions interpolated from the reconstructed track, 9 missing; no other QC",
            "start_date": _date(t[0]) if len(t) else _date(now), "date_created": _date(now), "date_modified": _date(now),
            "featureType": "trajectory", "Conventions": "CF-1.10, OG-1.0",
            "time_coverage_start": _date(t[0]) if len(t) else "", "time_coverage_end": _date(t[-1]) if len(t) else "",
            "source": "Slocum glider", "processing_level": "positions from gliderlog's reconstructed track",
        }
        for key, arr in (("lat", lat), ("lon", lon)):
            if np.isfinite(arr).any():
                attrs[f"geospatial_{key}_min"], attrs[f"geospatial_{key}_max"] = float(np.nanmin(arr)), float(np.nanmax(arr))
        # the format's own facts stay: a [deployment] Conventions meant for NGDAC must not become OG1's
        attrs.update({k: v for k, v in given.items() if k not in ("wmo_id", *FIXED["og1"])})
        attrs["history"] = (str(given["history"]) + "\n" if "history" in given else "") + \
            f"{_time.strftime('%Y-%m-%dT%H:%M:%SZ', _time.gmtime(now))} gliderlog {__version__} export --format og1"
        # OG1 wants lower-case attribute names; a metadata key that is not is written lower case
        return {k if k in ("Conventions", "featureType") else k.lower(): v for k, v in attrs.items()}
