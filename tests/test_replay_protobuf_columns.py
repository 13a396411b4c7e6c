"""The columnar protobuf encoders against the official generated classes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from google.protobuf import descriptor_pb2

from gliderlog.replay import gliderlog_pb2
from gliderlog.replay import messages as msg
from gliderlog.replay import protobuf_columns as pc

REPO = Path(__file__).resolve().parents[1]
NS = 1_000_000_000


def _split(payload, offsets):
    payload = np.asarray(payload, np.uint8).tobytes()
    return [payload[offsets[i]:offsets[i + 1]] for i in range(len(offsets) - 1)]


def _timestamp(msg_ts, ns: int) -> None:
    msg_ts.seconds, msg_ts.nanos = divmod(int(ns), NS)


def _times(rng, n):
    """Edge cases first (0, 1 ns, whole seconds, before 1970, far future), then random."""
    t = rng.integers(-(10**18), 4 * 10**18, n)
    t[:8] = [0, 1, NS, -1, -NS, 127, 2**62, 1_700_000_000 * NS]
    return t


def test_generated_module_matches_the_proto(tmp_path):
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", f"-I{REPO / 'schemas'}",
                    f"--python_out={tmp_path}", str(REPO / "schemas" / "gliderlog.proto")], check=True)
    fresh = descriptor_pb2.FileDescriptorProto()
    fresh.ParseFromString(_serialized_file(tmp_path / "gliderlog_pb2.py"))
    committed = descriptor_pb2.FileDescriptorProto()
    gliderlog_pb2.DESCRIPTOR.CopyToProto(committed)
    assert fresh == committed
    assert _serialized_file(tmp_path / "gliderlog_pb2.py") == _serialized_file(
        REPO / "gliderlog" / "replay" / "gliderlog_pb2.py")


def _serialized_file(module_path: Path) -> bytes:
    """The serialized FileDescriptorProto a generated module registers, without importing it."""
    import ast

    tree = ast.parse(module_path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "AddSerializedFile":
            return ast.literal_eval(node.args[0])
    raise AssertionError(f"no AddSerializedFile in {module_path}")


@pytest.mark.parametrize("diagonal", [True, False])
def test_location_fixes_equal_the_official_encoding(diagonal):
    rng = np.random.default_rng(3)
    n = 2000
    t = _times(rng, n)
    lat = rng.normal(0, 40, n)
    lon = rng.normal(0, 90, n)
    alt = np.where(rng.random(n) < 0.3, 0.0, rng.normal(0, 100, n))
    lat[3], lat[4], lon[5], alt[6] = 0.0, -0.0, np.nan, np.inf
    cov = rng.random((n, 3)) if diagonal else rng.normal(size=(n, 9))
    cov[7] = 0.0
    kind = rng.integers(0, 4, n)
    payload, offsets = msg.location_fixes(t, lat, lon, alt, cov, kind, "wgs84")
    assert offsets.dtype == np.int64 and offsets.shape == (n + 1,) and offsets[-1] == len(payload)
    for i, data in enumerate(_split(payload, offsets)):
        full = np.zeros(9)
        if diagonal:
            full[[0, 4, 8]] = cov[i]
        else:
            full[:] = cov[i]
        ref = LocationFix(latitude=lat[i], longitude=lon[i], altitude=alt[i], position_covariance=full,
                          position_covariance_type=int(kind[i]), frame_id="wgs84")
        _timestamp(ref.timestamp, t[i])
        assert data == ref.SerializeToString(), i
        got = LocationFix.FromString(data)
        assert got.timestamp.seconds * NS + got.timestamp.nanos == t[i]
        assert list(got.position_covariance) == list(full)


def test_location_fixes_scalars_and_no_covariance():
    t = np.array([5 * NS, 6 * NS + 7])
    payload, offsets = msg.location_fixes(t, 10.5, -20.25, 0.0, None, msg.COVARIANCE_UNKNOWN, "")
    for i, data in enumerate(_split(payload, offsets)):
        ref = LocationFix(latitude=10.5, longitude=-20.25)
        _timestamp(ref.timestamp, t[i])
        assert data == ref.SerializeToString()


@pytest.mark.parametrize("float64", [False, True])
def test_point_clouds_single_equal_the_official_encoding(float64):
    rng = np.random.default_rng(4)
    n = 500
    t = _times(rng, n)
    x, y, z = rng.normal(0, 1e4, (3, n))
    z[:10] = 0.0
    payload, offsets = msg.point_clouds_single(t, x, y, z, "local", float64=float64)
    dtype, kind, size = ("<f8", PackedElementField.FLOAT64, 8) if float64 else ("<f4", PackedElementField.FLOAT32, 4)
    for i, data in enumerate(_split(payload, offsets)):
        ref = PointCloud(frame_id="local", point_stride=3 * size,
                         fields=[PackedElementField(name=c, offset=j * size, type=kind) for j, c in enumerate("xyz")],
                         data=np.array([x[i], y[i], z[i]], dtype).tobytes())
        ref.pose.position.SetInParent()
        ref.pose.orientation.w = 1.0
        _timestamp(ref.timestamp, t[i])
        assert data == ref.SerializeToString(), i
        got = PointCloud.FromString(data)
        np.testing.assert_array_equal(np.frombuffer(got.data, dtype), np.array([x[i], y[i], z[i]], dtype))


def test_scalar_samples_equal_the_official_encoding():
    rng = np.random.default_rng(5)
    n = 1000
    t = _times(rng, n)
    v = rng.normal(size=n)
    v[:3] = [0.0, -0.0, np.nan]
    payload, offsets = msg.scalar_samples(t, v, "degC")
    for i, data in enumerate(_split(payload, offsets)):
        ref = gliderlog_pb2.ScalarSample(value=v[i], units="degC")
        _timestamp(ref.timestamp, t[i])
        assert data == ref.SerializeToString(), i


def test_depth_averaged_currents_equal_the_official_encoding():
    rng = np.random.default_rng(6)
    n = 300
    t = np.sort(rng.integers(1_600_000_000 * NS, 1_700_000_000 * NS, n))
    dive = np.arange(n) - 2  # a negative dive number is a 10-byte varint
    cols = rng.normal(size=(8, n))
    cols[7, :5] = np.nan
    cols[0, 5] = 0.0
    t0, t1 = t - 3 * 3600 * NS, t + 3 * 3600 * NS + 1
    payload, offsets = msg.depth_averaged_currents(t, dive, cols[0], cols[1], cols[2], t0, t1, cols[3], cols[4],
                                                  cols[5], cols[6], cols[7])
    for i, data in enumerate(_split(payload, offsets)):
        ref = gliderlog_pb2.DepthAveragedCurrent(
            dive=int(dive[i]), u_mps=cols[0, i], v_mps=cols[1, i], err_mps=cols[2, i], lat_uv=cols[3, i],
            lon_uv=cols[4, i], glider_u_mps=cols[5, i], glider_v_mps=cols[6, i], closing_error_m=cols[7, i])
        _timestamp(ref.timestamp, t[i])
        _timestamp(ref.t_start, t0[i])
        _timestamp(ref.t_end, t1[i])
        assert data == ref.SerializeToString(), i


def test_batches_and_empty():
    # more rows than one batch, with varint widths changing between batches
    n = pc._BATCH * 2 + 17
    t = np.arange(n, dtype=np.int64) * 997
    t[pc._BATCH + 5:] += 10**17
    v = np.arange(n, dtype=float)
    payload, offsets = msg.scalar_samples(t, v, "m")
    msgs = _split(payload, offsets)
    for i in (0, 1, pc._BATCH - 1, pc._BATCH, pc._BATCH + 5, n - 1):
        ref = gliderlog_pb2.ScalarSample(value=v[i], units="m")
        _timestamp(ref.timestamp, t[i])
        assert msgs[i] == ref.SerializeToString()
    payload, offsets = msg.scalar_samples(np.empty(0, np.int64), np.empty(0), "m")
    assert len(payload) == 0 and offsets.tolist() == [0]


def test_from_serialized():
    msgs = [gliderlog_pb2.ScalarSample(value=i, units="x" * i).SerializeToString() for i in range(5)]
    payload, offsets = msg.from_serialized(msgs)
    assert _split(payload, offsets) == msgs
