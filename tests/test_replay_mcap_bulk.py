"""The bulk MCAP writer: read back by the mcap library and by Rerun's MCAP reader."""

from __future__ import annotations

import collections
import time

import numpy as np
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from gliderlog.replay import gliderlog_pb2
from gliderlog.replay import messages as msg
from gliderlog.replay.mcap_bulk import TopicMessages, file_descriptor_set, write_mcap

NS = 1_000_000_000
T0 = 1_700_000_000 * NS


def _topic(name, message_class, log_time_ns, encoded):
    payload, offsets = encoded
    return TopicMessages(topic=name, schema_name=message_class.DESCRIPTOR.full_name,
                         schema_data=file_descriptor_set(message_class.DESCRIPTOR),
                         log_time_ns=log_time_ns, payload=payload, offsets=offsets)


@pytest.fixture(scope="module")
def mission():
    """Several topics, a few thousand messages, interleaved and with equal times across topics."""
    rng = np.random.default_rng(11)
    n = 3000
    t = T0 + np.cumsum(rng.integers(1, 5 * NS, n))
    lat, lon = 45 + rng.normal(0, 0.1, n), -125 + rng.normal(0, 0.1, n)
    depth = np.abs(rng.normal(0, 300, n))
    depth[::7] = 0.0
    fixes_t = np.sort(rng.choice(t, 40, replace=False))
    dives = np.arange(12)
    dac_t = t[200 * dives + 100]
    events = [Log(level=Log.INFO, message=f"event {i}", name="gliderlog") for i in range(3)]
    for i, e in enumerate(events):
        e.timestamp.FromNanoseconds(int(t[i * 1000]))
    topics = [
        _topic("/gps/fix", LocationFix, fixes_t,
               msg.location_fixes(fixes_t, 45.0, -125.0, 0.0, np.full((40, 3), 4.0), msg.COVARIANCE_DIAGONAL_KNOWN, "wgs84")),
        _topic("/track/reconstructed", LocationFix, t, msg.location_fixes(t, lat, lon, -depth, None, 0, "wgs84")),
        _topic("/track/local", PointCloud, t, msg.point_clouds_single(t, lon * 10, lat * 10, -depth, "local")),
        _topic("/sensors/sci_water_temp", gliderlog_pb2.ScalarSample, t, msg.scalar_samples(t, depth / 100, "degC")),
        _topic("/currents/dac", gliderlog_pb2.DepthAveragedCurrent, dac_t,
               msg.depth_averaged_currents(dac_t, dives, 0.1 * dives, -0.05 * dives, 0.01, dac_t - 3600 * NS,
                                          dac_t + 3600 * NS, 45.0, -125.0, np.nan, 0.2, 50.0)),
        _topic("/events", Log, np.array([e.timestamp.ToNanoseconds() for e in events]),
               msg.from_serialized(e.SerializeToString() for e in events)),
    ]
    return topics


@pytest.fixture(scope="module")
def written(mission, tmp_path_factory):
    path = tmp_path_factory.mktemp("mcap") / "unit_000-20231114T2213.mcap"
    result = write_mcap(path, mission, {"deployment": {"glider": "unit_000", "deployment": "unit_000-20231114T2213"}},
                        chunk_bytes=64 << 10)
    return path, result


def _expected(mission):
    """(log_time, topic, payload bytes) in the stable time order the file must have."""
    rows = []
    for k, t in enumerate(mission):
        payload = np.asarray(t.payload, np.uint8).tobytes() if not isinstance(t.payload, bytes) else t.payload
        for i, ts in enumerate(np.asarray(t.log_time_ns).tolist()):
            rows.append((ts, k, i, t.topic, payload[t.offsets[i]:t.offsets[i + 1]]))
    rows.sort(key=lambda r: (r[0], r[1], r[2]))
    return rows


def test_reads_back_exactly_in_time_order(mission, written):
    path, result = written
    expected = _expected(mission)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        got = list(reader.iter_decoded_messages(log_time_order=False))
    assert len(got) == len(expected) == result.message_count
    for (schema, channel, message, decoded), (ts, _, i, topic, data) in zip(got, expected):
        assert channel.topic == topic
        assert message.log_time == message.publish_time == ts
        assert message.data == data
        assert message.sequence == i
        assert decoded.SerializeToString() == data
        assert type(decoded).DESCRIPTOR.full_name == schema.name
    # decoded fields, not bytes alone
    first_fix = next(d for _, c, _, d in got if c.topic == "/gps/fix")
    assert first_fix.latitude == 45.0 and first_fix.position_covariance[4] == 4.0 and first_fix.frame_id == "wgs84"
    dac = [d for _, c, _, d in got if c.topic == "/currents/dac"]
    assert [d.dive for d in dac] == list(range(12)) and np.isnan(dac[0].glider_u_mps)


def test_summary_statistics_chunks_and_metadata(mission, written):
    path, result = written
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    stats = summary.statistics
    counts = {c.topic: stats.channel_message_counts[cid] for cid, c in summary.channels.items()}
    assert counts == {t.topic: len(t.log_time_ns) for t in mission} == result.channel_message_counts
    assert stats.message_count == sum(counts.values())
    assert stats.channel_count == len(mission) and stats.schema_count == 5  # two topics share LocationFix
    assert stats.metadata_count == 1 and stats.chunk_count == len(summary.chunk_indexes) == result.chunk_count > 10
    assert stats.message_start_time == min(int(t.log_time_ns.min()) for t in mission)
    assert stats.message_end_time == max(int(t.log_time_ns.max()) for t in mission)
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    starts = [c.message_start_time for c in summary.chunk_indexes]
    assert starts == sorted(starts)
    assert all(c.message_index_offsets for c in summary.chunk_indexes)
    assert metadata[0].name == "deployment" and metadata[0].metadata["glider"] == "unit_000"


def test_time_slice_through_the_indexes(mission, written):
    path, _ = written
    expected = _expected(mission)
    lo, hi = expected[1000][0], expected[2000][0]
    with open(path, "rb") as f:
        got = [m.log_time for _, _, m in make_reader(f).iter_messages(starting_at=lo, ending_before=hi)]
    assert got == [r[0] for r in expected if lo <= r[0] < hi]


def test_rerun_reads_it(mission, written):
    import rerun.chunk as rc
    path, _ = written
    reader = rc.McapReader(path)
    info = reader.info()
    assert info.summary_source == "embedded" and info.statistics_present
    assert {c.topic: c.message_count for c in info.channels} == {t.topic: len(t.log_time_ns) for t in mission}
    assert {c.codec for c in info.compression} == {"zstd"}

    rows: dict[str, int] = collections.Counter()
    components: dict[str, set] = collections.defaultdict(set)
    for chunk in reader.stream():
        if chunk.is_static:
            continue
        rows[chunk.entity_path] += chunk.num_rows
        components[chunk.entity_path] |= set(chunk.to_record_batch().schema.names)
    n = len(mission[1].log_time_ns)
    assert rows["/gps/fix"] == 40 and rows["/track/reconstructed"] == n
    assert rows["/track/local"] == n and rows["/sensors/sci_water_temp"] == n and rows["/currents/dac"] == 12
    assert "GeoPoints:positions" in components["/gps/fix"]
    assert "GeoPoints:positions" in components["/track/reconstructed"]
    assert "Points3D:positions" in components["/track/local"]
    assert "gliderlog.ScalarSample:message" in components["/sensors/sci_water_temp"]
    assert "gliderlog.DepthAveragedCurrent:message" in components["/currents/dac"]


def test_rerun_positions_are_the_inputs(mission, written):
    import rerun.chunk as rc
    path, _ = written
    geo, points = [], []
    for chunk in rc.McapReader(path, include_topic_regex=["^/track/"]).stream():
        if chunk.is_static:
            continue
        table = chunk.to_record_batch().to_pydict()
        if chunk.entity_path == "/track/reconstructed":
            geo += [p[0] for p in table["GeoPoints:positions"]]
        elif chunk.entity_path == "/track/local":
            points += [p[0] for p in table["Points3D:positions"]]
    track = mission[2]
    decoded = [PointCloud.FromString(np.asarray(track.payload)[track.offsets[i]:track.offsets[i + 1]].tobytes())
               for i in range(len(track.log_time_ns))]
    np.testing.assert_array_equal(np.array(points, np.float32),
                                  np.array([np.frombuffer(d.data, "<f4") for d in decoded]))
    assert len(geo) == len(track.log_time_ns)


def test_rewrite_replaces_the_file_whole(mission, written, tmp_path):
    path = tmp_path / "x.mcap"
    write_mcap(path, mission[:1])
    first = path.read_bytes()
    write_mcap(path, mission)
    assert path.read_bytes() != first and path.read_bytes().endswith(b"\x89MCAP0\r\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap"]  # no temporary left


def test_unsorted_input_and_empty_topic(tmp_path):
    t = np.array([5, 1, 3, 3, 2], np.int64) * NS + T0
    topics = [_topic("/a", gliderlog_pb2.ScalarSample, t, msg.scalar_samples(t, np.arange(5.0), "m")),
              _topic("/empty", gliderlog_pb2.ScalarSample, t[:0], msg.scalar_samples(t[:0], np.empty(0), "m"))]
    write_mcap(tmp_path / "u.mcap", topics)
    with open(tmp_path / "u.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = [(m.log_time, d.value) for _, _, m, d in reader.iter_decoded_messages(log_time_order=False)]
        assert reader.get_summary().statistics.channel_message_counts == {1: 5, 2: 0}
    assert got == sorted(zip(t.tolist(), np.arange(5.0).tolist()))


def test_bad_offsets_are_refused(tmp_path):
    t = np.array([T0], np.int64)
    with pytest.raises(ValueError, match="offsets"):
        write_mcap(tmp_path / "b.mcap", [TopicMessages(topic="/a", schema_name="x", log_time_ns=t,
                                                        payload=b"abc", offsets=np.array([0, 2]))])
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_five_million_messages_write(tmp_path):
    """5 M LocationFix-sized messages over 6 topics (the order of a 30-day mission's replay)."""
    rng = np.random.default_rng(0)
    n, k = 5_000_000, 6
    base = np.sort(rng.integers(T0, T0 + 30 * 86400 * NS, n // k))
    topics = []
    t_encode = time.perf_counter()
    for j in range(k):
        t = base + j
        topics.append(_topic(f"/track/{j}", LocationFix, t, msg.location_fixes(
            t, 40 + np.cumsum(rng.normal(0, 1e-5, t.size)), -70 + np.cumsum(rng.normal(0, 1e-5, t.size)),
            -np.abs(rng.normal(0, 300, t.size)), np.full((t.size, 3), 25.0), msg.COVARIANCE_DIAGONAL_KNOWN, "wgs84")))
    t_encode = time.perf_counter() - t_encode
    t_write = time.perf_counter()
    result = write_mcap(tmp_path / "big.mcap", topics)
    t_write = time.perf_counter() - t_write
    print(f"\n5M LocationFix: encode {t_encode:.2f} s, write_mcap {t_write:.2f} s, "
          f"{result.chunk_count} chunks, {result.size_bytes / 1e6:.0f} MB")
    assert result.message_count == n // k * k  # the time it takes is printed, not asserted (shared CPUs)
