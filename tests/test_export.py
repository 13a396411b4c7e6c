"""`gliderlog export` and process's [export]: NGDAC profile files and the OG1 file, checked with
the data centres' own checkers (tests/ccheck.py says what they cannot check offline), read back
with xarray and compared with the Parquet tables they come from."""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path

import gsw
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from gliderlog.cli import main
from tests import ccheck

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_logs"
EXAMPLE = REPO / "pipelines" / "metadata.example.toml"
DEPLOYMENT = "sim_unit_01-20250501T0000"


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    """sample_logs processed with a pipeline that exports both formats."""
    root = tmp_path_factory.mktemp("export")
    pipeline = root / "pipeline.toml"
    pipeline.write_text(f'[export]\nformats = ["ngdac", "og1"]\nmetadata = "{EXAMPLE}"\n')
    assert main(["process", str(SAMPLE), "--out", str(root / "out"), "--pipeline", str(pipeline), "--quiet"]) == 0
    return root / "out" / DEPLOYMENT


def _ctd(folder: Path) -> pd.DataFrame:
    frames = [pd.read_parquet(p, columns=["time", "sci_water_pressure", "sci_water_temp", "sci_water_cond"])
              for p in sorted((folder / "raw").glob("*.ebd.parquet"))]
    ctd = pd.concat(frames).dropna(subset=["sci_water_pressure"]).sort_values("time")
    return ctd.set_index(ctd["time"].astype("int64") / 1e9)


def _ngdac_files(folder: Path) -> list[Path]:
    return sorted((folder / "export" / "ngdac").glob("*.nc"))


def test_process_writes_both_formats_and_reports_them(processed):
    report = json.loads((processed / "report.json").read_text())
    files = _ngdac_files(processed)
    assert report["export"]["ngdac"]["written"] == len(files) >= 10
    assert report["export"]["og1"]["written"] == 1
    assert (processed / "export" / "og1" / f"{DEPLOYMENT}.nc").is_file()
    assert not [p for p in (processed / "export" / "ngdac").iterdir() if p.suffix != ".nc"]  # only files to submit
    mask = os.umask(0)
    os.umask(mask)
    for path in files + [processed / "export" / "og1" / f"{DEPLOYMENT}.nc"]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_every_ngdac_file_passes_the_gliderdac_check(processed):
    files = _ngdac_files(processed)
    assert files
    for path in files:
        groups, high, score, skipped = ccheck.run(path, "gliderdac")
        assert high == [], f"{path.name}: {high}"
        assert skipped == [] and score[0] >= score[1] - 3  # the 3: NCEI tables do not hold the example's names


def test_ngdac_values_are_the_parquet_tables(processed):
    ctd = _ctd(processed)
    traj = pd.read_parquet(processed / "navigation" / "trajectory.parquet")
    tt = traj["time"].astype("int64").to_numpy() / 1e9
    cur = pd.read_parquet(processed / "navigation" / "currents.parquet")
    directions = set()
    ids = []
    for path in _ngdac_files(processed):
        with xr.open_dataset(path, decode_times=False) as ds:
            t = ds["time"].values
            assert re.fullmatch(r"sim_unit_01-\d{8}T\d{6}\.nc", path.name)
            assert path.name == "sim_unit_01-" + pd.Timestamp(t[0], unit="s").strftime("%Y%m%dT%H%M%S") + ".nc"
            assert (np.diff(t) > 0).all()
            rows = ctd.loc[t]
            np.testing.assert_array_equal(ds["temperature"].values, rows["sci_water_temp"].to_numpy(float))
            np.testing.assert_array_equal(ds["conductivity"].values, rows["sci_water_cond"].to_numpy(float))
            np.testing.assert_allclose(ds["pressure"].values, 10 * rows["sci_water_pressure"].to_numpy(float), rtol=1e-15)
            np.testing.assert_allclose(ds["lat"].values, np.interp(t, tt, traj["lat"]), rtol=0, atol=1e-12)
            np.testing.assert_allclose(ds["lon"].values, np.interp(t, tt, traj["lon"]), rtol=0, atol=1e-12)
            p = ds["pressure"].values
            sp = gsw.SP_from_C(10 * ds["conductivity"].values, ds["temperature"].values, p)
            np.testing.assert_allclose(ds["salinity"].values, sp, rtol=1e-12)
            np.testing.assert_allclose(ds["depth"].values, -gsw.z_from_p(p, ds["lat"].values), rtol=1e-12)
            assert (ds["density"].values > 1020).all() and (ds["density"].values < 1030).all()
            assert float(ds["profile_time"]) == pytest.approx((t[0] + t[-1]) / 2)
            dive = cur[(cur["t_start"].astype("int64") / 1e9 <= float(ds["profile_time"]))
                       & (cur["t_end"].astype("int64") / 1e9 >= float(ds["profile_time"]))]
            if len(dive):  # our current of the dive that holds the profile, not the next surfacing's
                assert float(ds["u"]) == dive["u_mps"].iloc[0] and float(ds["v"]) == dive["v_mps"].iloc[0]
                assert float(ds["time_uv"]) == pytest.approx(dive["time_uv"].astype("int64").iloc[0] / 1e9)
                assert float(ds["lat_uv"]) == dive["lat_uv"].iloc[0] and float(ds["lon_uv"]) == dive["lon_uv"].iloc[0]
            z = ds["depth"].values
            directions.add(int(np.sign(z[-1] - z[0])))
            assert np.ptp(z) >= 3.0
            ids.append(int(ds["profile_id"]))
            assert ds["trajectory"].values.item().decode() == DEPLOYMENT
            assert ds["platform"].attrs["wmo_id"] == "4800000" and ds.attrs["institution"] == "Example Oceanographic Institution"
    assert directions == {1, -1}
    assert ids == list(range(1, len(ids) + 1))


def test_og1_file_passes_the_og_check_and_holds_the_tables(processed):
    path = processed / "export" / "og1" / f"{DEPLOYMENT}.nc"
    groups, high, score, skipped = ccheck.run(path, "og")
    assert high == [] and score[0] == score[1]
    assert skipped == ["check_variables_og1_url"]
    ctd = _ctd(processed)
    fixes = pd.read_parquet(processed / "navigation" / "fixes.parquet")
    with xr.open_dataset(path, decode_times=False) as ds:
        assert list(ds.sizes) == ["N_MEASUREMENTS"] + [d for d in ds.sizes if d.startswith("STRING")]
        t = ds["TIME"].values
        at_ctd = np.isfinite(ds["PRES"].values)
        np.testing.assert_array_equal(t[at_ctd], ctd.index.to_numpy())
        np.testing.assert_array_equal(ds["TEMP"].values[at_ctd], ctd["sci_water_temp"].to_numpy(float))
        gps = np.isfinite(ds["LATITUDE_GPS"].values)
        valid = fixes[fixes["valid"]]
        np.testing.assert_array_equal(ds["LATITUDE_GPS"].values[gps], valid["lat"].to_numpy())
        assert float(ds["DEPLOYMENT_LATITUDE"]) == valid["lat"].iloc[0]
        for name in ("TIME", "LATITUDE", "LONGITUDE", "DEPTH", "PRES", "TEMP", "CNDC", "PSAL", "DENSITY", "PROFILE_NUMBER"):
            assert ds[name].attrs["vocabulary"].startswith("http://vocab.nerc.ac.uk/collection/OG1/current/")
        assert ds["TEMP"].attrs["sensor"] in ds.variables
        # CF 2.6.2: a comment is a non-empty string (DEPTH, PSAL and DENSITY, derived, had empty ones)
        assert not [v for v in ds.variables if "comment" in ds[v].attrs and not str(ds[v].attrs["comment"]).strip()]
        n_profiles = len(_ngdac_files(processed))
        assert np.nanmax(ds["PROFILE_NUMBER"].values) == n_profiles


def test_reexport_rewrites_only_what_changed(processed, tmp_path):
    files = _ngdac_files(processed)
    before = {p.name: p.stat().st_mtime_ns for p in files}
    files[3].unlink()
    args = ["export", str(processed), "--format", "ngdac,og1", "--metadata", str(EXAMPLE), "--quiet"]
    assert main(args) == 0
    after = {p.name: p.stat().st_mtime_ns for p in _ngdac_files(processed)}
    assert set(after) == set(before)
    assert [n for n in after if after[n] != before[n]] == [files[3].name]
    # metadata is content: a changed attribute rewrites every file
    changed = tmp_path / "meta.json"
    from gliderlog.export.metadata import load_metadata
    m = load_metadata(EXAMPLE)
    changed.write_text(json.dumps({"deployment": {**m.deployment, "title": "another title"},
                                   "platform": m.platform, "ctd": m.ctd}))
    assert main(["export", str(processed), "--format", "ngdac", "--metadata", str(changed), "--quiet"]) == 0
    with xr.open_dataset(_ngdac_files(processed)[0]) as ds:
        assert ds.attrs["title"] == "another title"
    assert all(p.stat().st_mtime_ns != before.get(p.name) for p in _ngdac_files(processed))


def test_a_reexport_without_its_manifest_leaves_no_earlier_profile_beside_the_new_ones(processed, tmp_path):
    """With the manifest gone (or a run killed before it was written) a re-export with other profile
    parameters left the earlier files: 24 files for 14 profiles, pairs of the same cast, all to submit."""
    import shutil

    dep = tmp_path / "dep"
    shutil.copytree(processed, dep)
    (dep / "export" / "ngdac.manifest.json").unlink()
    pipeline = tmp_path / "pipeline.toml"
    pipeline.write_text("[export]\nprofile_prominence_m = 2.0\nprofile_smooth_s = 120.0\n")
    assert main(["export", str(dep), "--format", "ngdac", "--metadata", str(EXAMPLE), "--pipeline", str(pipeline),
                 "--quiet"]) == 0
    files = _ngdac_files(dep)
    recorded = json.loads((dep / "export" / "ngdac.manifest.json").read_text())["files"]
    assert sorted(p.name for p in files) == sorted(recorded)
    assert set(p.name for p in files) != set(p.name for p in _ngdac_files(processed))  # other parameters, other casts
    ids = [xr.open_dataset(f).profile_id.item() for f in files]
    assert len(ids) == len(set(ids))


def _copy_processed(processed: Path, out: Path) -> Path:
    """A copy of the processed deployment's raw/ and navigation/ (no export yet) at `out`."""
    for sub in ("raw", "navigation"):
        (out / sub).mkdir(parents=True)
        for f in (processed / sub).iterdir():
            (out / sub / f.name).write_bytes(f.read_bytes())
    return out


def test_a_missing_required_attribute_is_named_and_nothing_is_written(processed, tmp_path, capsys):
    text = EXAMPLE.read_text()
    bad = tmp_path / "meta.toml"
    bad.write_text(re.sub(r"(?m)^(wmo_id|serial_number) = .*\n", "", text))
    out = _copy_processed(processed, tmp_path / "copy")
    assert main(["export", str(out), "--format", "ngdac", "--metadata", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "deployment.wmo_id" in err and "ctd.serial_number" in err
    assert not (out / "export").exists()
    assert main(["export", str(out), "--format", "og1", "--metadata", str(bad)]) == 2
    assert "platform.serial_number" in capsys.readouterr().err


@pytest.mark.parametrize("extra, named", [
    ('id = "my-dataset"\n', "id: computed from the data"),
    ('time_coverage_start = "1999-01-01T00:00:00Z"\ngeospatial_lat_min = 0.0\n', "geospatial_lat_min, time_coverage_start"),
    ('featureType = "point"\n', "featureType"),
    ('"a b/c" = "x"\n', "'a b/c': not an attribute name"),
    ('"" = "y"\n', "'': not an attribute name"),
    ('iridium_imei = 300234063350000\n', "iridium_imei: integers beyond 32 bits"),
    ('Title = "another"\n', "Title and title are one attribute in og1"),
])
def test_metadata_keys_the_files_cannot_hold_are_named_before_anything_is_written(processed, tmp_path, capsys, extra, named):
    """Keys each export computes from the data were written a second time (NGDAC: two `id`s, the
    metadata's read first) or replaced the data's silently (OG1's featureType); names NetCDF tools
    refuse were written; an integer beyond 32 bits failed mid-export (exit 5)."""
    meta = tmp_path / "meta.toml"
    meta.write_text(EXAMPLE.read_text().replace("[deployment]\n", "[deployment]\n" + extra, 1))
    out = _copy_processed(processed, tmp_path / "copy")
    capsys.readouterr()
    assert main(["export", str(out), "--format", "ngdac,og1", "--metadata", str(meta)]) == 2
    assert named in capsys.readouterr().err
    assert not (out / "export").exists()


def test_og1_keeps_its_own_conventions_whatever_the_deployment_section_gives_ngdac(processed, tmp_path, capsys):
    """A [deployment] Conventions (meant for NGDAC, whose default it overrides) became OG1's too,
    and [og1] could replace the format's own Conventions or platform without a word."""
    meta = tmp_path / "meta.toml"
    meta.write_text(EXAMPLE.read_text().replace("[deployment]\n", '[deployment]\nConventions = "CF-1.6, ACDD-1.3"\n', 1))
    out = _copy_processed(processed, tmp_path / "copy")
    assert main(["export", str(out), "--format", "ngdac,og1", "--metadata", str(meta), "--quiet"]) == 0
    with xr.open_dataset(next((out / "export" / "og1").glob("*.nc"))) as ds:
        assert ds.attrs["Conventions"] == "CF-1.10, OG-1.0" and ds.attrs["platform"] == "sub-surface gliders"
    assert xr.open_dataset(_ngdac_files(out)[0]).attrs["Conventions"] == "CF-1.6, ACDD-1.3"
    meta.write_text(EXAMPLE.read_text().replace("[og1]\n", '[og1]\nplatform = "a boat"\n', 1))
    assert main(["export", str(out), "--format", "og1", "--metadata", str(meta)]) == 2
    assert "[og1] platform: fixed by the og1 format" in capsys.readouterr().err


def test_a_numeric_wmo_id_is_written_as_text(processed, tmp_path):
    meta = tmp_path / "meta.toml"
    meta.write_text(re.sub(r"(?m)^wmo_id = .*$", "wmo_id = 4800000", EXAMPLE.read_text()))
    out = _copy_processed(processed, tmp_path / "copy")
    assert main(["export", str(out), "--format", "ngdac", "--metadata", str(meta), "--quiet"]) == 0
    ds = xr.open_dataset(_ngdac_files(out)[0])
    assert ds.attrs["wmo_id"] == "4800000" and ds.platform.attrs["wmo_id"] == "4800000"


def test_export_of_an_output_folder_names_a_deployment_in_it(processed, capsys):
    assert main(["export", str(processed.parent), "--format", "og1", "--metadata", str(EXAMPLE)]) == 2
    assert f"it holds deployments: name them, e.g. {processed}" in capsys.readouterr().err


def test_default_pipeline_exports_nothing_and_needs_no_metadata(tmp_path):
    assert main(["process", str(SAMPLE), "--out", str(tmp_path), "--quiet"]) == 0
    assert not (tmp_path / DEPLOYMENT / "export").exists()
    assert "export" not in json.loads((tmp_path / DEPLOYMENT / "report.json").read_text())


def test_a_pipeline_asking_for_exports_without_metadata_is_refused_before_reading_logs(tmp_path, capsys):
    pipeline = tmp_path / "p.toml"
    pipeline.write_text('[export]\nformats = ["ngdac"]\n')
    assert main(["process", str(SAMPLE), "--out", str(tmp_path / "out"), "--pipeline", str(pipeline), "--quiet"]) == 2
    assert "metadata" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_ctd_comes_from_the_science_log_where_the_flight_log_carries_a_copy(real_logs, tmp_path):
    """modena's full-resolution .dbd logs sci_water_pressure too (the flight computer's copy: 375
    samples of segment 0 against the .ebd's 829, on the flight clock): the export takes the .ebd's,
    but for its rows of all zeros (a CTD not sampling yet), which would pass as 0 degC, good."""
    import pyarrow.parquet as pq

    from gliderlog.export.observations import CTD, build_observations

    gutils = real_logs / "SECOORA__GUTILS"
    out = tmp_path / "out"
    inputs = sorted(gutils.glob("modena-*"))
    assert main(["process", *map(str, inputs), "--out", str(out), "--cache-dir", str(gutils / "cache"), "--quiet"]) in (0, 1)
    [dep] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    science, placeholders = [], []
    for raw in sorted((dep / "raw").glob("*.ebd.parquet")):
        t = pq.read_table(raw)
        if CTD["pressure"] not in t.column_names:
            continue
        logged, zero = np.zeros(t.num_rows, bool), np.ones(t.num_rows, bool)
        for sensor in CTD.values():
            if sensor in t.column_names:
                v = t.column(sensor).to_numpy(zero_copy_only=False).astype(float)
                logged |= np.isfinite(v)
                zero &= v == 0
        times = t.column("time").cast("int64").to_numpy() / 1e9
        science.append(times[logged & ~zero])
        placeholders.append(times[zero])
    science, placeholders = np.unique(np.concatenate(science)), np.concatenate(placeholders)
    obs = build_observations(dep)
    assert len(science) > 800
    assert np.isin(obs.time, science).all()
    assert len(obs) == len(science)
    # the rows of a CTD not sampling yet (p, T and C all exactly 0) are no observations
    assert len(placeholders) > 0 and not np.isin(obs.time, placeholders).any()


def test_a_re_sent_log_is_exported_with_its_new_content_by_process(real_logs, tmp_path):
    """A science log first received cut in half (a partial transfer), then whole: `process` with
    [export] exported its old half (400 CTD rows of 827, one profile of two). The export read the
    previous run's report.json, written after it, whose sha256 named the old log's companion."""
    import shutil

    from gliderlog.export.observations import build_observations

    gutils = real_logs / "SECOORA__GUTILS"
    logs = tmp_path / "logs"
    logs.mkdir()
    for f in gutils.glob("modena-*"):
        shutil.copy(f, logs)
    shutil.copytree(gutils / "cache", logs / "cache")
    whole = logs / "modena-2015-174-7-0.ebd"
    data = whole.read_bytes()
    whole.write_bytes(data[:len(data) // 2])
    pipeline = tmp_path / "pipeline.toml"
    pipeline.write_text(f'[export]\nformats = ["ngdac", "og1"]\nmetadata = "{EXAMPLE}"\n')
    out = tmp_path / "out"
    run = ["process", str(logs), "--out", str(out), "--pipeline", str(pipeline), "--quiet"]
    assert main(run) in (0, 1)
    [dep] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    half = len(xr.open_dataset(next((dep / "export" / "og1").glob("*.nc"))).PRES.dropna("N_MEASUREMENTS"))
    whole.write_bytes(data)
    assert main(run) in (0, 1)
    fresh = build_observations(dep)  # from the report.json now on disk: the whole log's
    og1 = xr.open_dataset(next((dep / "export" / "og1").glob("*.nc")))
    assert len(og1.PRES.dropna("N_MEASUREMENTS")) == len(fresh) > half
    assert len(_ngdac_files(dep)) == len(set(xr.open_dataset(f).profile_id.item() for f in _ngdac_files(dep)))


def _processed_gutils(real_logs: Path, tmp_path: Path, pattern: str) -> tuple[Path, Path]:
    """(the logs folder, the deployment) of SECOORA__GUTILS's logs matching `pattern`, processed."""
    import shutil

    gutils = real_logs / "SECOORA__GUTILS"
    logs = tmp_path / "logs"
    logs.mkdir()
    for f in gutils.glob(pattern):
        shutil.copy(f, logs)
    shutil.copytree(gutils / "cache", logs / "cache")
    out = tmp_path / "out"
    assert main(["process", str(logs), "--out", str(out), "--quiet"]) == 0
    [dep] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return logs, dep


def test_a_deployment_whose_ctd_rows_are_all_placeholders_is_skipped_not_a_crash(real_logs, tmp_path, capsys):
    """usf-bass's one-record surface .tbd files hold the science computer's all-zero row and nothing
    else: the export failed with an IndexError (exit 5, also under process with [export])."""
    logs, dep = _processed_gutils(real_logs, tmp_path, "usf-bass-2016-252-1-1.*")
    capsys.readouterr()
    assert main(["export", str(dep), "--format", "ngdac,og1", "--metadata", str(EXAMPLE)]) == 1
    assert "no CTD records" in capsys.readouterr().err
    pipeline = tmp_path / "pipeline.toml"
    pipeline.write_text(f'[export]\nformats = ["ngdac", "og1"]\nmetadata = "{EXAMPLE}"\n')
    assert main(["process", str(logs), "--out", str(tmp_path / "out2"), "--pipeline", str(pipeline), "--quiet"]) == 0
    [report] = (tmp_path / "out2").glob("*/report.json")
    assert all("no CTD records" in v["skipped"] for v in json.loads(report.read_text())["export"].values())


def test_profiles_the_track_does_not_reach_are_left_out_and_counted(real_logs, tmp_path, capsys):
    """usf-bass's last science logs have no flight log, so its track ends before them: 28 NGDAC
    files had every position, profile_lat and profile_lon at -999 (the DAC requires them), with exit 0
    and nothing said. They are left out, counted in the report and said on stderr."""
    logs, dep = _processed_gutils(real_logs, tmp_path, "usf-bass-*")
    capsys.readouterr()
    assert main(["export", str(dep), "--format", "ngdac", "--metadata", str(EXAMPLE)]) == 0
    err = capsys.readouterr().err
    left = int(re.search(r"ngdac: (\d+) profile\(s\) left out: the track does not reach them", err).group(1))
    files = _ngdac_files(dep)
    assert left > 0 and len(files) > 100
    # exported by hand, the count is kept with what was written: in the format's manifest
    manifest = json.loads((dep / "export" / "ngdac.manifest.json").read_text())
    assert manifest["left_out_without_position"] == left and len(manifest["files"]) == len(files)
    for f in files:
        ds = xr.open_dataset(f)
        assert np.isfinite(ds.profile_lat.item()) and np.isfinite(ds.profile_lon.item()), f.name
    # process with [export] says so under the deployment, as it says navigation's notes
    pipeline = tmp_path / "pipeline.toml"
    pipeline.write_text(f'[export]\nformats = ["ngdac"]\nmetadata = "{EXAMPLE}"\n')
    assert main(["process", str(logs), "--out", str(tmp_path / "out2"), "--pipeline", str(pipeline)]) == 0
    assert f"  note: ngdac export: {left} profile(s) left out: the track does not reach them" in capsys.readouterr().out


def test_ctd_of_a_dbd2csv_export_is_exported_in_slocum_s_units(real_logs, tmp_path, capsys):
    """dbd2csv's header names the sensors and no units, so the export refused its CTD for ever
    ('sci_water_pressure is logged in ""'); the science computer logs them in bar, degC and S/m,
    which the binary pair's sensor list says: the same pressures as from the binaries."""
    import shutil

    src = real_logs / "mousebrains__dbd2netcdf"
    for kind, pattern in (("csv", "test.?bd.csv"), ("bin", "test.?bd")):
        (tmp_path / kind).mkdir()
        for f in src.glob(pattern):
            shutil.copy(f, tmp_path / kind)
        assert main(["process", str(tmp_path / kind), "--out", str(tmp_path / f"o_{kind}"), "--cache-dir",
                     str(src / "cache"), "--quiet"]) == 0
        [dep] = [d for d in (tmp_path / f"o_{kind}").iterdir() if d.is_dir() and not d.name.startswith(".")]
        assert main(["export", str(dep), "--format", "og1", "--metadata", str(EXAMPLE), "--quiet"]) == 0, \
            capsys.readouterr().err
    pres = {}
    for kind in ("csv", "bin"):
        [f] = (tmp_path / f"o_{kind}").glob("*/export/og1/*.nc")
        with xr.open_dataset(f) as ds:
            at = np.isfinite(ds.PRES.values)
            pres[kind] = pd.Series(ds.PRES.values[at], index=np.round(ds.TIME.values[at].astype("int64") / 1e6))
            if kind == "csv":
                assert "Slocum's unit" in ds.PRES.attrs["comment"]
    both = pres["csv"].index.intersection(pres["bin"].index)
    assert len(both) > 10
    np.testing.assert_allclose(pres["csv"][both].to_numpy(), pres["bin"][both].to_numpy(), rtol=1e-5)


def test_a_deployment_ingested_since_its_navigation_is_not_exported_from_the_old_track(tmp_path, capsys):
    """`ingest` into a processed deployment bringing new flight logs leaves navigation/ the track of
    the logs before: exporting from it placed the new profiles nowhere ("the track does not reach
    them", exit 0) or at the old track. The export says to run process and writes nothing; after
    process it exports. The same logs ingested again, or science logs only, leave the track what
    it was: those export as before."""
    first = tmp_path / "first"
    for sub in ("dbd", "cache"):
        (first / sub).mkdir(parents=True)
        for f in sorted((SAMPLE / sub).iterdir()):
            if not f.name.startswith("sim_unit_01-2025-121-0-4"):
                (first / sub / f.name).write_bytes(f.read_bytes())
    science = tmp_path / "science"
    science.mkdir()
    (science / "sim_unit_01-2025-121-0-4.ebd").write_bytes((SAMPLE / "dbd" / "sim_unit_01-2025-121-0-4.ebd").read_bytes())
    out = tmp_path / "out"
    folder = out / DEPLOYMENT
    export = ["export", str(folder), "--format", "ngdac", "--metadata", str(EXAMPLE), "--quiet"]
    assert main(["process", str(first), "--out", str(out), "--quiet"]) == 0
    assert main(["ingest", str(first), "--out", str(out), "--quiet"]) == 0
    assert main(export) == 0
    assert main(["ingest", str(first), str(science), "--cache-dir", str(first / "cache"), "--out", str(out),
                 "--quiet"]) == 0
    assert main(export) == 0
    for f in _ngdac_files(folder):
        f.unlink()
    assert main(["ingest", str(SAMPLE), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(export) == 1
    err = capsys.readouterr().err
    assert "gliderlog process" in err and "not written" in err, err
    assert not _ngdac_files(folder)
    assert main(["process", str(SAMPLE), "--out", str(out), "--quiet"]) == 0
    assert main(export) == 0
    assert _ngdac_files(folder)
