"""process writes replay/<deployment>.mcap; Rerun's own reader loads it with the right entities and rows."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.pipeline import load_pipeline
from tests.mcap_check import blueprint_views, load

rc = pytest.importorskip("rerun.chunk")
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
    on_earth = fixes["lat"].between(-90, 90) & fixes["lon"].between(-180, 180)  # not a sentinel
    assert rows["/gps/rejected"] == int((~fixes["valid"] & on_earth).sum())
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
    assert n > 10_000
    assert meta["deployment"]["deployment"] == sample_replay.name
    assert "navigation" in meta["deployment"]["pipeline"]


def test_a_real_deployment_writes_and_reloads_its_mcap(real_logs, tmp_path):
    out = tmp_path / "out"
    main(["process", str(real_logs / "mousebrains__dbd2netcdf-python"), "--out", str(out), "--quiet"])
    [deployment] = [d for d in out.iterdir() if d.name.startswith("osu684")]
    archetypes, rows, _ = load(deployment / "replay" / f"{deployment.name}.mcap")
    traj = pd.read_parquet(deployment / "navigation" / "trajectory.parquet")
    assert rows["/track/reconstructed"] == len(traj) > 1000
    assert "GeoPoints" in archetypes["/gps/fix"] and rows["/gps/fix"] > 10
    assert rows["/currents/dac"] >= 1


def test_processing_events_are_logged(real_logs, tmp_path):
    out = tmp_path / "out"
    main(["process", str(real_logs / "mousebrains__dbd2netcdf"), "--out", str(out), "--quiet"])
    [deployment] = [d for d in out.iterdir() if d.name.startswith("bob")]
    archetypes, rows, _ = load(deployment / "replay" / f"{deployment.name}.mcap")
    assert "TextLog" in archetypes["/events"] and rows["/events"] >= 1  # test.tbd's corrupt tail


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
