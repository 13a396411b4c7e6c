"""process writes replay/<deployment>.mcap; Rerun's own reader loads it with the right entities and rows."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pymap3d
import pytest
import rerun.chunk as rc
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from gliderlog.cli import main
from gliderlog.pipeline import load_pipeline
from tests.mcap_check import blueprint_views, load

POSITION_REJECTS = {"missing", "sentinel", "range", "zero_zero"}  # fixes.py: a reject with nowhere to be drawn
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sample_replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return deployment


def test_mcap_is_chunked_zstd_with_an_embedded_summary(sample_replay):
    mcap = sample_replay / "replay" / f"{sample_replay.name}.mcap"
    info = rc.McapReader(mcap).info()
    assert info.summary_source == "embedded" and info.statistics_present
    assert [c.codec for c in info.compression] == ["zstd"]
    assert info.compression[0].chunk_count > 1
    topics = {c.topic: c for c in info.channels}
    for topic in ("/gps/fix", "/gps/rejected", "/track/reconstructed", "/track/dead_reckoning", "/track/local",
                  "/currents/dac", "/currents/location", "/sensors/m_depth", "/sensors/m_pitch", "/sensors/m_roll",
                  "/sensors/m_heading", "/sensors/m_speed"):
        assert topic in topics, topic
    assert topics["/gps/fix"].schema.name == "foxglove.LocationFix"
    assert topics["/track/local"].schema.name == "foxglove.PointCloud"
    assert topics["/currents/dac"].schema.name == "gliderlog.DepthAveragedCurrent"
    assert topics["/sensors/m_depth"].schema.name == "gliderlog.ScalarSample"


def test_rerun_loads_every_topic_with_parquet_row_counts_and_times(sample_replay):
    nav = sample_replay / "navigation"
    fixes = pd.read_parquet(nav / "fixes.parquet")
    traj = pd.read_parquet(nav / "trajectory.parquet")
    cur = pd.read_parquet(nav / "currents.parquet")
    archetypes, rows, times = load(sample_replay / "replay" / f"{sample_replay.name}.mcap")

    for topic in ("/gps/fix", "/gps/rejected", "/track/reconstructed", "/track/dead_reckoning", "/currents/location"):
        assert "GeoPoints" in archetypes[topic], (topic, archetypes[topic])
    assert "Points3D" in archetypes["/track/local"]

    assert rows["/gps/fix"] == int(fixes["valid"].sum())
    # every rejected fix except those rejected for their position (no place to draw them)
    assert rows["/gps/rejected"] == int((~fixes["valid"] & ~fixes["reject_reason"].isin(POSITION_REJECTS)).sum())
    traj_ns = traj["time"].astype("int64").to_numpy()
    for topic in ("/track/reconstructed", "/track/local"):
        assert rows[topic] == len(traj)
        np.testing.assert_array_equal(times[topic], traj_ns)
    assert rows["/track/dead_reckoning"] == int(traj["dr_north_m"].notna().sum())
    assert rows["/currents/dac"] == rows["/currents/location"] == len(cur)
    np.testing.assert_array_equal(times["/currents/location"], np.sort(cur["time_uv"].astype("int64").to_numpy()))
    np.testing.assert_array_equal(times["/gps/fix"], np.sort(fixes.loc[fixes["valid"], "time"].astype("int64").to_numpy()))

    depth = pd.concat([pd.read_parquet(p, columns=["time", "m_depth"]) for p in sorted((sample_replay / "raw").glob("*.dbd.parquet"))])
    depth = depth[depth["m_depth"].notna()]
    assert rows["/sensors/m_depth"] == len(depth)
    np.testing.assert_array_equal(times["/sensors/m_depth"], np.sort(depth["time"].astype("int64").to_numpy()))


def test_mcap_messages_are_in_time_order_with_log_time_equal_publish_time(sample_replay):
    from mcap.reader import make_reader

    with open(sample_replay / "replay" / f"{sample_replay.name}.mcap", "rb") as f:
        reader = make_reader(f)
        last = -1
        n = 0
        for _, _, message in reader.iter_messages(log_time_order=False):
            assert message.log_time == message.publish_time
            assert message.log_time >= last
            last = message.log_time
            n += 1
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    with open(sample_replay / "replay" / f"{sample_replay.name}.mcap", "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert n == stats.message_count == 151_702  # the bundled sample mission's replay (see the per-topic test)
    assert meta["deployment"]["deployment"] == sample_replay.name
    assert "navigation" in meta["deployment"]["pipeline"]


def test_a_real_deployment_writes_and_reloads_its_mcap(real_logs, tmp_path):
    out = tmp_path / "out"
    main(["process", str(real_logs / "mousebrains__dbd2netcdf-python"), "--out", str(out), "--quiet"])
    [deployment] = [d for d in out.iterdir() if d.name.startswith("osu684")]
    archetypes, rows, _ = load(deployment / "replay" / f"{deployment.name}.mcap")
    traj = pd.read_parquet(deployment / "navigation" / "trajectory.parquet")
    fixes = pd.read_parquet(deployment / "navigation" / "fixes.parquet")
    cur = pd.read_parquet(deployment / "navigation" / "currents.parquet")
    assert "GeoPoints" in archetypes["/gps/fix"] and "GeoPoints" in archetypes["/track/reconstructed"]
    # osu684's files (mousebrains__dbd2netcdf-python): 4,401 flight records, 58 valid fixes and one
    # rejected for its speed, two dives
    got = {t: rows[t] for t in ("/track/reconstructed", "/track/local", "/gps/fix", "/gps/rejected", "/currents/dac")}
    assert got == {"/track/reconstructed": len(traj), "/track/local": len(traj), "/gps/fix": int(fixes["valid"].sum()),
                   "/gps/rejected": int((~fixes["valid"]).sum()), "/currents/dac": len(cur)}
    assert got == {"/track/reconstructed": 4401, "/track/local": 4401, "/gps/fix": 58, "/gps/rejected": 1, "/currents/dac": 2}


def test_processing_events_are_logged(real_logs, tmp_path):
    out = tmp_path / "out"
    main(["process", str(real_logs / "mousebrains__dbd2netcdf"), "--out", str(out), "--quiet"])
    [deployment] = [d for d in out.iterdir() if d.name.startswith("bob")]
    archetypes, rows, _ = load(deployment / "replay" / f"{deployment.name}.mcap")
    report = json.loads((deployment / "report.json").read_text())
    expected = (len(report.get("rejects", [])) + sum(len(f.get("flags", [])) for f in report["files"])
                + len(report["navigation"].get("warnings", [])))
    assert "TextLog" in archetypes["/events"]
    assert rows["/events"] == expected >= 1, (rows["/events"], expected)  # test.tbd's corrupt tail among them


def test_view_save_turns_a_processed_deployment_into_a_laid_out_recording(sample_replay, tmp_path):
    rrd = tmp_path / "mission.rrd"
    assert main(["view", str(sample_replay), "--save", str(rrd)]) == 0
    reader = rc.RrdReader(rrd)
    assert len(reader.blueprints()) == 1
    kinds, rows = defaultdict(set), defaultdict(int)
    for chunk in reader.stream():
        names = {n.split(":")[0] for n in chunk.to_record_batch().schema.names if ":" in n}
        kinds[chunk.entity_path] |= names
        if "Scalars" in names:
            rows[chunk.entity_path] += chunk.num_rows
    for sensor in ("m_depth", "m_pitch", "m_heading", "m_speed"):
        assert "Scalars" in kinds[f"/sensors/{sensor}"], sensor
    cur = pd.read_parquet(sample_replay / "navigation" / "currents.parquet")
    assert rows["/currents/dac/u"] == rows["/currents/dac/v"] == len(cur)
    assert any("Arrows3D" in k for k in kinds.values()) and any("GeoLineStrings" in k for k in kinds.values())
    assert "GeoPoints" in kinds["/track/reconstructed"] and "Points3D" in kinds["/track/local"]


def test_angles_are_written_in_degrees(sample_replay):
    units, peak = {}, {}
    for chunk in rc.McapReader(sample_replay / "replay" / f"{sample_replay.name}.mcap").stream():
        rb = chunk.to_record_batch()
        if "gliderlog.ScalarSample:message" in rb.schema.names:
            msgs = rb.column("gliderlog.ScalarSample:message").flatten()
            units.setdefault(chunk.entity_path, set()).update(msgs.field("units").unique().to_pylist())
            peak[chunk.entity_path] = max(peak.get(chunk.entity_path, 0.0), float(np.abs(msgs.field("value").to_numpy(zero_copy_only=False)).max()))
    for name in ("m_pitch", "m_roll", "m_heading"):
        assert units[f"/sensors/{name}"] == {"deg"}, name
    assert 5 < peak["/sensors/m_pitch"] <= 90 and 90 < peak["/sensors/m_heading"] <= 360  # degrees, not radians


def test_the_mcap_gives_rerun_a_path_from_local_to_its_root_frame(sample_replay):
    frames, transforms = set(), []
    for chunk in rc.McapReader(sample_replay / "replay" / f"{sample_replay.name}.mcap").stream():
        rb = chunk.to_record_batch()
        if chunk.entity_path == "/track/local" and "CoordinateFrame:frame" in rb.schema.names:
            frames |= {f[0] for f in rb.column("CoordinateFrame:frame").to_pylist()}
        if "Transform3D:child_frame" in rb.schema.names:
            transforms += list(zip(rb.column("Transform3D:parent_frame").to_pylist(), rb.column("Transform3D:child_frame").to_pylist(),
                                   rb.column("Transform3D:translation").to_pylist()))
    assert frames == {"local"}
    assert transforms == [(["tf#/"], ["local"], [[0.0, 0.0, 0.0]])]  # "tf#/" is Rerun's frame of entity "/"


def test_every_replayed_sensor_is_in_some_view(sample_replay, tmp_path):
    rrd = tmp_path / "mission.rrd"
    assert main(["view", str(sample_replay), "--save", str(rrd)]) == 0
    sensors = load_pipeline(None)["replay"]["sensors"]
    views = blueprint_views(rrd)
    shown = set().union(*(v.get("query", set()) for v in views.values()))
    assert {f"/sensors/{n}" for n in sensors} <= shown
    [m] = [v for v in views.values() if v.get("class") == "Map"]
    assert 8 <= m["zoom"] <= 16  # a deployment of kilometres, not the default zoom on the default place


# ---------------------------------------------------------------- the replay's values, decoded

def _decoded(deployment: Path) -> dict[str, list]:
    """Every message by topic, decoded with the schemas stored in the MCAP itself (mcap-protobuf)."""
    by_topic = defaultdict(list)
    with open(deployment / "replay" / f"{deployment.name}.mcap", "rb") as f:
        for _, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            by_topic[channel.topic].append((message.log_time, decoded))
    return by_topic


@pytest.fixture(scope="module")
def decoded(sample_replay):
    return _decoded(sample_replay)


def _ts_ns(ts) -> int:
    return ts.seconds * 1_000_000_000 + ts.nanos


def test_fix_messages_hold_the_fixes_positions_times_and_covariance(sample_replay, decoded):
    """/gps/fix and /gps/rejected: each fix's lat/lon and time exactly, and a diagonal ENU covariance
    of its accuracy_m squared (vertical 2x the horizontal sigma), DIAGONAL_KNOWN."""
    fixes = pd.read_parquet(sample_replay / "navigation" / "fixes.parquet")
    for topic, rows in (("/gps/fix", fixes[fixes["valid"]]),
                        ("/gps/rejected", fixes[~fixes["valid"] & ~fixes["reject_reason"].isin(POSITION_REJECTS)])):
        msgs = [m for _, m in decoded[topic]]
        assert len(msgs) == len(rows), topic
        np.testing.assert_array_equal([_ts_ns(m.timestamp) for m in msgs], rows["time"].astype("int64").to_numpy(), err_msg=topic)
        np.testing.assert_array_equal([m.latitude for m in msgs], rows["lat"].to_numpy(), err_msg=topic)
        np.testing.assert_array_equal([m.longitude for m in msgs], rows["lon"].to_numpy(), err_msg=topic)
        var = rows["accuracy_m"].to_numpy() ** 2
        assert np.isfinite(var).all(), topic  # the sample's fixes all carry an accuracy
        want = np.zeros((len(rows), 9))
        want[:, 0], want[:, 4], want[:, 8] = var, var, 4 * var
        np.testing.assert_allclose(np.array([list(m.position_covariance) for m in msgs]), want, rtol=1e-12, err_msg=topic)
        assert {m.position_covariance_type for m in msgs} == {2}, topic  # foxglove DIAGONAL_KNOWN


def test_track_messages_hold_the_trajectory(sample_replay, decoded):
    """/track/reconstructed: lat, lon and altitude = -depth of every trajectory record, exactly;
    /track/local: its east, north, -depth as the float32 point of a PointCloud in frame `local`."""
    traj = pd.read_parquet(sample_replay / "navigation" / "trajectory.parquet")
    t = traj["time"].astype("int64").to_numpy()
    rec = [m for _, m in decoded["/track/reconstructed"]]
    np.testing.assert_array_equal([_ts_ns(m.timestamp) for m in rec], t)
    np.testing.assert_array_equal([m.latitude for m in rec], traj["lat"].to_numpy())
    np.testing.assert_array_equal([m.longitude for m in rec], traj["lon"].to_numpy())
    np.testing.assert_array_equal([m.altitude for m in rec], -traj["depth_m"].to_numpy())
    local = [m for _, m in decoded["/track/local"]]
    assert {(m.frame_id, m.point_stride, tuple((f.name, f.offset) for f in m.fields)) for m in local} == {
        ("local", 12, (("x", 0), ("y", 4), ("z", 8)))}
    points = np.frombuffer(b"".join(m.data for m in local), "<f4").reshape(-1, 3)
    want = np.column_stack([traj["east_m"], traj["north_m"], -traj["depth_m"]]).astype("<f4")
    np.testing.assert_array_equal(points, want)


def test_dead_reckoned_track_is_the_raw_dr_placed_at_the_first_valid_fix(sample_replay, decoded):
    """/track/dead_reckoning: dr_east_m/dr_north_m of trajectory.parquet turned into lat/lon about the
    first valid fix; read back into that fix's tangent plane (pymap3d), within 1 cm."""
    traj = pd.read_parquet(sample_replay / "navigation" / "trajectory.parquet")
    fixes = pd.read_parquet(sample_replay / "navigation" / "fixes.parquet")
    origin = fixes[fixes["valid"]].iloc[0]
    has = traj["dr_east_m"].notna() & traj["dr_north_m"].notna()
    msgs = [m for _, m in decoded["/track/dead_reckoning"]]
    assert len(msgs) == int(has.sum())
    np.testing.assert_array_equal([_ts_ns(m.timestamp) for m in msgs], traj.loc[has, "time"].astype("int64").to_numpy())
    e, n, _ = pymap3d.geodetic2enu(np.array([m.latitude for m in msgs]), np.array([m.longitude for m in msgs]), 0.0,
                                   origin["lat"], origin["lon"], 0.0)
    err = np.hypot(e - traj.loc[has, "dr_east_m"].to_numpy(), n - traj.loc[has, "dr_north_m"].to_numpy())
    assert err.max() < 0.01, f"dead-reckoned track off its table by up to {err.max():.4f} m"


def test_current_messages_hold_the_currents(sample_replay, decoded):
    """/currents/dac: every field of currents.parquet; /currents/location: lat_uv/lon_uv at time_uv."""
    cur = pd.read_parquet(sample_replay / "navigation" / "currents.parquet")
    dac = [m for _, m in decoded["/currents/dac"]]
    assert [m.dive for m in dac] == cur["dive"].tolist()
    for col in ("time_uv", "t_start", "t_end"):
        field = "timestamp" if col == "time_uv" else col
        np.testing.assert_array_equal([_ts_ns(getattr(m, field)) for m in dac], cur[col].astype("int64").to_numpy(), err_msg=col)
    for col in ("u_mps", "v_mps", "err_mps", "lat_uv", "lon_uv", "glider_u_mps", "glider_v_mps", "closing_error_m"):
        np.testing.assert_array_equal([getattr(m, col) for m in dac], cur[col].to_numpy(), err_msg=col)
    loc = [m for _, m in decoded["/currents/location"]]
    np.testing.assert_array_equal([(m.latitude, m.longitude) for m in loc], cur[["lat_uv", "lon_uv"]].to_numpy())
    np.testing.assert_array_equal([_ts_ns(m.timestamp) for m in loc], cur["time_uv"].astype("int64").to_numpy())


def test_every_topic_has_the_count_its_table_gives(sample_replay, decoded):
    """Message counts per topic, from the tables and the raw Parquet, for the bundled sample mission."""
    nav = sample_replay / "navigation"
    fixes, traj, cur = (pd.read_parquet(nav / f"{n}.parquet") for n in ("fixes", "trajectory", "currents"))
    want = {"/gps/fix": int(fixes["valid"].sum()),
            "/gps/rejected": int((~fixes["valid"] & ~fixes["reject_reason"].isin(POSITION_REJECTS)).sum()),
            "/track/reconstructed": len(traj), "/track/local": len(traj),
            "/track/dead_reckoning": int(traj["dr_east_m"].notna().sum()),
            "/currents/dac": len(cur), "/currents/location": len(cur), "/tf_static": 1}
    raw = [pd.read_parquet(p) for p in sorted((sample_replay / "raw").glob("*.parquet"))]
    for name in load_pipeline(None)["replay"]["sensors"]:
        # flight sensors from the .dbd tables, science ones from .ebd: the richest source of each
        tables = [t for t in raw if name in t.columns]
        assert tables, name
        want[f"/sensors/{name}"] = sum(int(t[name].notna().sum()) for t in tables)
    assert {t: len(m) for t, m in decoded.items()} == want
    assert sum(want.values()) == 151_702


def test_a_mapped_csv_export_replays_its_sensors_under_slocum_names(tmp_path):
    """A glider_export CSV names its columns its own way (depth, pitch, ...): the replay, asking for
    [replay] sensors by Slocum name, found none of them and the view had no depth or attitude
    plots. Each mapped column is replayed as the sensor it stands for, in its own units."""
    import pyarrow.parquet as pq

    from gliderlog.simulate.files import simulate_to_folder

    sim = tmp_path / "sim"
    simulate_to_folder(sim, days=0.5, seed=2, formats=["csv"])
    out = tmp_path / "out"
    assert main(["process", str(sim / "csv"), "--out", str(out), "--quiet"]) == 0
    [dep] = [p for p in out.iterdir() if (p / "report.json").is_file()]
    raws = sorted((dep / "raw").glob("*.parquet"))
    mapping = json.loads(pq.read_schema(raws[0]).metadata[b"gliderlog.sensor_of_column"])
    column = {sensor: c for c, sensor in mapping.items()}
    _, rows, times = load(dep / "replay" / f"{dep.name}.mcap")
    for sensor in ("m_depth", "m_pitch", "m_roll"):
        assert sensor in column
        frame = pd.concat([pd.read_parquet(p, columns=["time", column[sensor]]) for p in raws]).dropna()
        assert rows[f"/sensors/{sensor}"] == len(frame) > 100, sensor
        np.testing.assert_array_equal(times[f"/sensors/{sensor}"], np.sort(frame["time"].astype("int64").to_numpy()))
