"""Benchmark: the NGDAC and OG1 exports of a processed deployment, beside pyglider's profile writer.

    python benchmarks/export.py [--deployment OUT/<deployment>] [--days 30] [--work DIR]

Without --deployment, simulates a --days mission with `gliderlog simulate` and processes it (once;
kept in --work). A deployment given is copied into --work (its own export/ and replay/ left out)
and exported there: the benchmark never touches it. Times, on that deployment: building the CTD
observations (read, interpolate, TEOS-10), the profile split (scipy imported beforehand), the
NGDAC export from scratch with the processes the exporter uses on every core (it starts a pool
only past 32 profiles a process) and with one (ms a profile file), a re-export where nothing
changed, and the OG1 file. When pyglider is installed, the same CTD records and the same profile
split are given to pyglider's `extract_timeseries_profiles` (as the timeseries netCDF and
deployment YAML it reads) and its profile files are timed the same way, and its time a file is
printed as a ratio to ours all in (the observations and the NGDAC files). In-process times: no
peak RSS. Not a test.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import REPO, WORK, checkout_env, positive  # noqa: E402

METADATA = REPO / "pipelines" / "metadata.example.toml"


def _processed(folder: Path) -> bool:
    return (folder / "navigation" / "currents.parquet").is_file() and (folder / "raw").is_dir()


def _copied(deployment: Path, work: Path) -> Path:
    """A copy of `deployment` to export into (the exports write into the deployment's export/ folder)."""
    from gliderlog.ingest.narrow import narrow_dir

    root = work / "export_copy"
    shutil.rmtree(root, ignore_errors=True)
    copy = root / "out" / deployment.name
    shutil.copytree(deployment, copy, symlinks=True, ignore=shutil.ignore_patterns("export", "replay"))
    if narrow_dir(deployment.parent).is_dir():  # the narrow companions the observations read
        shutil.copytree(narrow_dir(deployment.parent), narrow_dir(copy.parent), symlinks=True)
    return copy


def _simulated(days: float, work: Path) -> Path:
    out = work / f"export_{days:g}d"

    def done() -> list[Path]:  # report.json is process's last file
        return [d for d in out.glob("out/*") if (d / "report.json").is_file() and _processed(d)]

    if not done():  # made again from nothing: a run killed half-way leaves folders that simulate refuses
        shutil.rmtree(out, ignore_errors=True)
        print(f"simulating and processing {days:g} days into {out} ...", flush=True)
        cli, env, logs = [sys.executable, "-m", "gliderlog"], checkout_env(), out / "logs"
        subprocess.run(cli + ["simulate", "--out", str(logs), "--days", str(days), "--quiet"], check=True, env=env)
        subprocess.run(cli + ["process", str(logs), "--out", str(out / "out"), "--quiet"], check=True, env=env)
    [found] = done()
    return found


def _timed(fn):
    t = time.perf_counter()
    value = fn()
    return time.perf_counter() - t, value


def _pyglider(folder: Path, obs, profiles, work: Path) -> tuple[float, int] | None:
    try:
        import yaml
        from pyglider.ncprocess import extract_timeseries_profiles
    except ImportError:
        return None
    import xarray as xr

    work.mkdir(parents=True, exist_ok=True)
    index = np.full(len(obs), np.nan)
    for i, (a, b) in enumerate(zip(profiles.start, profiles.stop)):
        index[a:b] = i + 1
    v = obs.values
    ds = xr.Dataset({name: ("time", v[src]) for name, src in (
        ("latitude", "lat"), ("longitude", "lon"), ("depth", "depth"), ("pressure", "pressure"),
        ("temperature", "temperature"), ("conductivity", "conductivity"), ("salinity", "salinity"),
        ("density", "density"))}, coords={"time": ("time", (obs.time * 1e9).astype("datetime64[ns]"))})
    ds["profile_index"] = ("time", index)
    ds.attrs.update(glider_name=obs.glider, glider_serial="", title="bench")
    timeseries = work / "timeseries.nc"
    ds.to_netcdf(timeseries)
    scalar = {"_FillValue": -999.0, "comment": "x", "long_name": "x", "observation_type": "calculated", "platform": "platform"}
    deployment = {
        "metadata": {"glider_name": obs.glider, "glider_serial": "", "glider_model": "Slocum", "institution": "x", "wmo_id": "1"},
        "profile_variables": {
            "profile_id": {"comment": "x", "long_name": "Profile ID", "valid_min": 1, "valid_max": 2147483647},
            "profile_time": {**scalar, "standard_name": "time"},
            "profile_lat": {**scalar, "standard_name": "latitude", "units": "degrees_north"},
            "profile_lon": {**scalar, "standard_name": "longitude", "units": "degrees_east"},
            "lat_uv": {**scalar, "standard_name": "latitude", "units": "degrees_north"},
            "lon_uv": {**scalar, "standard_name": "longitude", "units": "degrees_east"},
            "time_uv": {**scalar, "standard_name": "time"},
            "u": {**scalar, "units": "m s-1"}, "v": {**scalar, "units": "m s-1"},
            "instrument_ctd": {"comment": "x", "long_name": "CTD", "make_model": "x", "serial_number": "1"},
        },
    }
    yml = work / "deployment.yml"
    yml.write_text(yaml.safe_dump(deployment))
    out = work / "profiles"
    shutil.rmtree(out, ignore_errors=True)
    seconds, _ = _timed(lambda: extract_timeseries_profiles(str(timeseries), str(out), str(yml), force=True))
    return seconds, len(list(out.glob("*.nc")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--deployment", type=Path, default=None, help="a processed deployment folder, OUT/<deployment> "
                    "(copied into --work; default: a simulated one)")
    ap.add_argument("--days", type=positive(float), default=30, help="the simulated mission (default: %(default)s)")
    ap.add_argument("--work", type=Path, default=WORK, help="default: %(default)s")
    ap.add_argument("--no-pyglider", action="store_true")
    args = ap.parse_args()
    if args.deployment and not _processed(args.deployment):
        ap.error(f"--deployment {args.deployment}: not a processed deployment (no navigation/currents.parquet "
                 "or raw/ in it); give OUT/<deployment>")

    from gliderlog.export.metadata import load_metadata
    from gliderlog.export.ngdac import NgdacExporter
    from gliderlog.export.observations import build_observations
    from gliderlog.export.og1 import Og1Exporter
    from gliderlog.export.profiles import split_profiles

    args.work.mkdir(parents=True, exist_ok=True)
    folder = _copied(args.deployment, args.work) if args.deployment else _simulated(args.days, args.work)
    meta = load_metadata(METADATA)
    cores = os.cpu_count() or 1
    t_obs, obs = _timed(lambda: build_observations(folder))
    import scipy.signal  # noqa: F401  the split imports it on first use (~1 s): no part of splitting
    t_split, profiles = _timed(lambda: split_profiles(obs.time, obs.values["depth"]))
    print(f"{folder.name}: {len(obs)} CTD records, {len(profiles)} profiles")
    print(f"  observations (read, track, TEOS-10)   {t_obs * 1e3:8.0f} ms")
    print(f"  profile split                         {t_split * 1e3:8.0f} ms")
    # the exporter caps its pool at one process for each 32 placed profiles (NgdacExporter.export):
    # what it ran with is printed, not what it was asked for
    pool = min(cores, max(len(profiles) // 32, 1))
    all_in = {}
    for workers in dict.fromkeys((pool, 1)):
        shutil.rmtree(folder / "export", ignore_errors=True)
        t, r = _timed(lambda: NgdacExporter().export(folder, obs, meta, workers=workers))
        n, used = len(r.written), min(workers, max((len(profiles) - r.unplaced) // 32, 1))
        all_in[used] = (t_obs + t) / max(n, 1)
        print(f"  ngdac, {used} process(es), from scratch {t * 1e3:8.0f} ms  {n} files  {t / max(n, 1) * 1e3:6.2f} ms a file")
    t, r = _timed(lambda: NgdacExporter().export(folder, obs, meta, workers=cores))
    print(f"  ngdac re-export, nothing changed      {t * 1e3:8.0f} ms  {r.unchanged} unchanged")
    t, r = _timed(lambda: Og1Exporter().export(folder, obs, meta))
    size = r.written[0].stat().st_size / 2**20 if r.written else 0
    print(f"  og1, one file                         {t * 1e3:8.0f} ms  {size:.0f} MiB")
    n_all = len(profiles)
    if not args.no_pyglider:
        got = _pyglider(folder, obs, profiles, args.work / "pyglider")
        if got is None:
            print("  pyglider not installed (pip install pyglider): no side-by-side")
        else:
            seconds, n = got
            print(f"  pyglider extract_timeseries_profiles  {seconds * 1e3:8.0f} ms  {n} files  {seconds / max(n, 1) * 1e3:6.2f} ms a file"
                  f"  (of {n_all} profiles; its names keep one a minute)")
            for workers, ours in all_in.items():
                print(f"  pyglider a file / ours all in (observations + ngdac), {workers} process(es): "
                      f"{seconds / max(n, 1) / ours:.1f}x")


if __name__ == "__main__":
    main()
