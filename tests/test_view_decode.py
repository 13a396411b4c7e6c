"""`view` decodes the replay MCAP itself, column-wise: it must read what protobuf and Rerun's own
MCAP loader read.

* protobuf_decode/decode_topics against the generated classes' own parsing, on messages with
  omitted (zero) fields, negative times, unknown fields and fields out of order;
* the saved recording against `rerun.chunk.McapReader` (the loader the view used to go through)
  on the same files: per entity the same times and values, row for row.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from rerun.chunk import McapReader, RrdReader

from gliderlog.cli import main
from gliderlog.replay import decode_topics as topics
from gliderlog.replay import protobuf_decode as pd
from gliderlog.replay.gliderlog_pb2 import DepthAveragedCurrent, ScalarSample
from tests.test_replay_view import write_mcap

REPO = Path(__file__).resolve().parents[1]
UNKNOWN = bytes([0xC0, 0x3E, 0x96, 0x01]) + bytes([0xCA, 0x7D, 0x03]) + b"abc"  # field 1000 varint 150, field 2009 "abc"


def _spans(messages: list[bytes], rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The messages end to end in one padded buffer, each after some bytes of noise."""
    noise = [bytes(rng.integers(0, 256, int(rng.integers(0, 5)), dtype=np.uint8)) for _ in messages]
    starts, at = [], 0
    for m, x in zip(messages, noise):
        starts.append(at + len(x))
        at += len(x) + len(m)
    buf = pd.pad(b"".join(x + m for m, x in zip(messages, noise)))
    start = np.array(starts, np.int64)
    return buf, start, start + np.array([len(m) for m in messages], np.int64)


def _ts(msg, ns: int):
    msg.timestamp.FromNanoseconds(ns)
    return msg


def test_location_fixes_and_samples_decode_as_protobuf_parses_them():
    rng = np.random.default_rng(12)
    n = 500
    ns = rng.integers(-10**18, 4 * 10**18, n)
    ns[:3] = [0, -1, 1]  # the epoch itself (an empty Timestamp), and just either side
    lat = rng.normal(0, 50, n)
    lat[::7] = 0.0  # omitted: proto3 writes no zero
    fixes, samples, log_ns = [], [], rng.integers(0, 10**18, n)
    for i in range(n):
        m = LocationFix(latitude=lat[i], longitude=-lat[i] * 2, altitude=float(i), frame_id="x" * (i % 200))
        if i % 11:
            _ts(m, int(ns[i]))
        raw = m.SerializeToString()
        fixes.append(raw + UNKNOWN if i % 3 == 0 else raw)
        s = _ts(ScalarSample(value=float(lat[i]), units="m" * (i % 3)), int(ns[i])).SerializeToString()
        samples.append(s if i % 5 else UNKNOWN + s)
    buf, start, end = _spans(fixes, rng)
    t, latlon = topics.location_fixes(buf, start, end, log_ns)
    want = [LocationFix.FromString(m) for m in fixes]
    np.testing.assert_array_equal(latlon, [[m.latitude, m.longitude] for m in want])
    np.testing.assert_array_equal(t, log_ns)  # the MCAP log time, which the replay writer sets to the message's own
    buf, start, end = _spans(samples, rng)
    t, value, units = topics.scalar_samples(buf, start, end, log_ns)
    np.testing.assert_array_equal(value, [ScalarSample.FromString(m).value for m in samples])
    assert units == ""  # the first message's (none: proto3's empty string)


def test_fields_out_of_order_and_repeated_read_as_protobuf_does():
    """A parser must accept any field order, and a repeated singular field's last value wins."""
    a = _ts(DepthAveragedCurrent(u_mps=0.25, v_mps=-0.5, lat_uv=10.0, lon_uv=20.0), 5 * 10**9 + 7).SerializeToString()
    b = DepthAveragedCurrent(u_mps=-1.5, lat_uv=11.0).SerializeToString()
    c = _ts(DepthAveragedCurrent(u_mps=0.125), 9).SerializeToString()
    messages = [b + a, a + b, c]  # concatenation = merge: b's fields after a's win, and the other way round
    buf, start, end = _spans(messages, np.random.default_rng(1))
    got = topics.currents(buf, start, end, np.array([1, 2, 3]))
    want = [DepthAveragedCurrent.FromString(m) for m in messages]
    for name in ("u_mps", "v_mps", "lat_uv", "lon_uv"):
        np.testing.assert_array_equal(got[name], [getattr(m, name) for m in want])


def test_point_clouds_of_several_points_decode_and_one_layout_is_required():
    xyz = [PackedElementField(name=n, offset=8 * k, type=PackedElementField.FLOAT64) for k, n in enumerate("xyz")]
    points = [np.arange(3 * k, dtype="<f8").reshape(k, 3) - 1.5 for k in (1, 3, 0, 2)]
    clouds = [_ts(PointCloud(point_stride=24, fields=xyz, data=p.tobytes(), frame_id="local"), 10 + i).SerializeToString()
              for i, p in enumerate(points)]
    buf, start, end = _spans(clouds, np.random.default_rng(2))
    t, got, counts = topics.point_clouds(buf, start, end, np.zeros(4, np.int64))
    np.testing.assert_array_equal(counts, [1, 3, 0, 2])
    np.testing.assert_array_equal(got, np.concatenate(points).astype(np.float32))
    other = PointCloud(point_stride=24, fields=xyz[::-1], data=points[0].tobytes()).SerializeToString()
    buf, start, end = _spans([clouds[0], other], np.random.default_rng(3))
    with pytest.raises(pd.DecodeError):
        topics.point_clouds(buf, start, end, np.zeros(2, np.int64))


def test_a_field_running_past_its_message_is_an_error_not_a_read_elsewhere():
    m = _ts(ScalarSample(value=1.0, units="metres"), 10**9).SerializeToString()
    buf, start, end = _spans([m, m], np.random.default_rng(4))
    with pytest.raises(pd.DecodeError):
        topics.scalar_samples(buf, start, end - 3, np.zeros(2, np.int64))  # cut inside "units"


@pytest.mark.parametrize("how", ["no message index", "unchunked", "damaged chunk"])
def test_an_mcap_it_cannot_decode_is_exit_1_naming_it_and_leaves_no_recording(tmp_path, capsys, how):
    from mcap.writer import IndexType, Writer

    mcap = tmp_path / f"{how.replace(' ', '_')}.mcap"
    kind = {"no message index": {"index_types": IndexType.CHUNK}, "unchunked": {"use_chunking": False}}.get(how, {})
    with open(mcap, "wb") as f:
        w = Writer(f, compression="none" if how == "damaged chunk" else "zstd", **kind)
        w.start()
        schema = w.register_schema("gliderlog.ScalarSample", "protobuf", ScalarSample.DESCRIPTOR.file.serialized_pb)
        channel = w.register_channel("/sensors/m_depth", "protobuf", schema)
        for i in range(100):
            data = _ts(ScalarSample(value=i, units="m"), i).SerializeToString()
            w.add_message(channel, log_time=i, data=data, publish_time=i)
        w.finish()
    if how == "damaged chunk":  # one message's last field made to run past it: "units" said 100 bytes long
        raw = bytearray(mcap.read_bytes())
        at = raw.index(b"\x1a\x01m")
        raw[at + 1] = 100
        mcap.write_bytes(bytes(raw))
    rrd = tmp_path / "x.rrd"
    assert main(["view", str(mcap), "--save", str(rrd)]) == 1
    err = capsys.readouterr().err
    assert str(mcap) in err and {"no message index": "no message index", "unchunked": "no chunk index",
                                 "damaged chunk": "runs past the message"}[how] in err, err
    assert not rrd.exists()


# --- the recording against Rerun's own MCAP loader ------------------------------------------------


def _timestamp_ns(ts: pa.Array) -> np.ndarray:
    return (pc.cast(ts.field("seconds"), pa.int64()).to_numpy(zero_copy_only=False) * 10**9
            + pc.cast(ts.field("nanos"), pa.int64()).to_numpy(zero_copy_only=False))


def _rows(chunks, entity_of=lambda e, c: e) -> dict[str, dict[str, list]]:
    """entity -> column -> values, the temporal rows of all chunks (t: int64 ns on `timestamp`)."""
    out = defaultdict(lambda: defaultdict(list))
    for chunk in chunks:
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name.endswith(":message"):  # a project message, as the loader gives it: one struct per row
                msgs = pc.list_flatten(rb.column(name))
                t = _timestamp_ns(msgs.field("timestamp"))
                if name.startswith("gliderlog.ScalarSample"):
                    value = msgs.field("value").to_numpy(zero_copy_only=False)
                    sign = -1.0 if chunk.entity_path == "/sensors/m_depth" else 1.0
                    out[chunk.entity_path]["t"] += list(t)
                    out[chunk.entity_path]["Scalars:scalars"] += [[sign * v] for v in value]
                else:
                    for part, field in (("u", "u_mps"), ("v", "v_mps")):
                        out[f"/currents/dac/{part}"]["t"] += list(t)
                        out[f"/currents/dac/{part}"]["Scalars:scalars"] += [[v] for v in msgs.field(field).to_pylist()]
                continue
            if ":" in name and not name.startswith(("CoordinateFrame", "InstancePoses3D", "GeoPoints:colors",
                                                     "Points3D:colors")):
                out[chunk.entity_path][name] += rb.column(name).to_pylist()
        if "timestamp" in rb.schema.names and not any(n.endswith(":message") for n in rb.schema.names):
            out[chunk.entity_path]["t"] += list(rb.column("timestamp").cast(pa.int64()).to_numpy(zero_copy_only=False))
    return out


def _sorted(columns: dict[str, list]) -> dict[str, list]:
    order = sorted(range(len(columns["t"])), key=lambda i: (columns["t"][i], repr([columns[k][i] for k in sorted(columns)])))
    return {k: [v[i] for i in order] for k, v in columns.items()}


def _same_rows(mcap: Path, rrd: Path) -> set[str]:
    want = _rows(McapReader(mcap).stream().to_chunks())
    got = _rows(RrdReader(rrd).stream().to_chunks())
    for entity, columns in want.items():
        assert entity in got, entity
        w, g = _sorted(columns), _sorted({k: v for k, v in got[entity].items() if k in columns})
        assert set(g) == set(w), (entity, set(w) ^ set(g))
        for k in w:
            assert len(g[k]) == len(w[k]), (entity, k)
            if k == "t" or "positions" not in k:
                assert g[k] == w[k], (entity, k)
            else:  # float32 points and float64 positions: equal, NaN where NaN
                np.testing.assert_array_equal(np.array(g[k], float), np.array(w[k], float), err_msg=f"{entity} {k}")
    return set(want)


def test_the_recording_holds_what_rerun_reads_from_a_foreign_mcap(tmp_path):
    """Written by mcap-protobuf's own writer (one message at a time, its own chunking)."""
    deployment = tmp_path / "sim_0001"
    mcap = write_mcap(deployment / "replay" / "sim_0001.mcap")
    rrd = tmp_path / "a.rrd"
    assert main(["view", str(deployment), "--save", str(rrd)]) == 0
    entities = _same_rows(mcap, rrd)
    assert {"/gps/fix", "/track/local", "/sensors/m_depth", "/currents/dac/u", "/events"} <= entities


def test_the_recording_holds_what_rerun_reads_from_a_processed_deployment(tmp_path):
    out = tmp_path / "out"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    rrd = tmp_path / "b.rrd"
    mcap = deployment / "replay" / f"{deployment.name}.mcap"
    assert main(["view", str(mcap), "--save", str(rrd)]) == 0  # the MCAP itself, not its folder
    entities = _same_rows(mcap, rrd)
    assert {"/track/reconstructed", "/track/dead_reckoning", "/tf_static", "/sensors/m_heading"} <= entities
