"""The message types gliderlog writes, encoded a column of messages at a time
(`protobuf_columns`): foxglove.LocationFix, foxglove.PointCloud (one point each),
gliderlog.ScalarSample and gliderlog.DepthAveragedCurrent; and already-serialised messages for
the topics of a few (processing events). Each returns (payload, offsets): message i is
payload[offsets[i]:offsets[i + 1]], byte for byte what the generated class serialises."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from gliderlog.replay.protobuf_columns import (ConstBytes, ConstEncoded, Double, Field, FixedBytes, PackedDoubles,
                                               TimestampNs, Varint, encode_messages)

__all__ = ["COVARIANCE_UNKNOWN", "COVARIANCE_APPROXIMATED", "COVARIANCE_DIAGONAL_KNOWN", "COVARIANCE_KNOWN",
           "depth_averaged_currents", "from_serialized", "location_fixes", "point_clouds_single", "scalar_samples"]

#: foxglove.LocationFix.PositionCovarianceType
COVARIANCE_UNKNOWN, COVARIANCE_APPROXIMATED, COVARIANCE_DIAGONAL_KNOWN, COVARIANCE_KNOWN = 0, 1, 2, 3


def from_serialized(messages: Iterable[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """(payload, offsets) of already-serialised messages: for topics of a few messages only
    (e.g. foxglove.Log processing events built with the generated classes)."""
    messages = list(messages)
    offsets = np.zeros(len(messages) + 1, np.int64)
    offsets[1:] = np.cumsum([len(m) for m in messages], dtype=np.int64)
    return np.frombuffer(b"".join(messages), np.uint8), offsets


def _n(time_ns) -> int:
    return int(np.asarray(time_ns).shape[0])


def location_fixes(time_ns, lat_deg, lon_deg, alt_m, covariance=None,
                   covariance_type=COVARIANCE_UNKNOWN, frame_id: str = "") -> tuple[np.ndarray, np.ndarray]:
    """foxglove.LocationFix, one per row.

    ``covariance``: n x 9 (row-major ENU position covariance, m^2), n x 3 (its diagonal), or None
    (field left empty). ``covariance_type``: a foxglove PositionCovarianceType, per row or one for
    all. ``lat_deg``/``lon_deg``/``alt_m`` may be scalars (the same for every row)."""
    n = _n(time_ns)
    fields: list[Field] = [
        Double(1, lat_deg), Double(2, lon_deg), Double(3, alt_m),
        Varint(5, covariance_type), TimestampNs(6, time_ns), ConstBytes(7, frame_id),
    ]
    if covariance is not None:
        cov = np.asarray(covariance, dtype="<f8")
        if cov.shape == (n, 3):
            fields.append(PackedDoubles(4, cov, count=9, index=[0, 4, 8]))
        elif cov.shape == (n, 9):
            fields.append(PackedDoubles(4, cov))
        else:
            raise ValueError(f"covariance must be n x 9 or n x 3, got {cov.shape}")
    return encode_messages(n, fields)


def point_clouds_single(time_ns, x_m, y_m, z_m, frame_id: str, *, float64: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """foxglove.PointCloud, one point (x, y, z) per message, identity pose in `frame_id`.

    Points are FLOAT32 (12-byte stride) unless `float64`; FLOAT32 holds a north/east/up track of
    a few hundred km to ~1 cm."""
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    n = _n(time_ns)
    dtype, kind, size = ("<f8", PackedElementField.FLOAT64, 8) if float64 else ("<f4", PackedElementField.FLOAT32, 4)
    constant = PointCloud(
        frame_id=frame_id,
        pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
        point_stride=3 * size,
        fields=[PackedElementField(name=c, offset=i * size, type=kind) for i, c in enumerate("xyz")],
    ).SerializeToString()  # fields 2..5, in field order
    xyz = np.empty((n, 3), dtype)
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = x_m, y_m, z_m
    return encode_messages(n, [TimestampNs(1, time_ns), ConstEncoded(2, constant), FixedBytes(6, xyz)])


def scalar_samples(time_ns, value, units: str = "") -> tuple[np.ndarray, np.ndarray]:
    """gliderlog.ScalarSample, one per row."""
    n = _n(time_ns)
    return encode_messages(n, [TimestampNs(1, time_ns), Double(2, value), ConstBytes(3, units)])


def depth_averaged_currents(time_uv_ns, dive, u_mps, v_mps, err_mps, t_start_ns, t_end_ns,
                            lat_uv, lon_uv, glider_u_mps, glider_v_mps,
                            closing_error_m) -> tuple[np.ndarray, np.ndarray]:
    """gliderlog.DepthAveragedCurrent, one per dive (missing values as NaN)."""
    n = _n(time_uv_ns)
    return encode_messages(n, [
        TimestampNs(1, time_uv_ns), Varint(2, dive), Double(3, u_mps), Double(4, v_mps),
        Double(5, err_mps), TimestampNs(6, t_start_ns), TimestampNs(7, t_end_ns),
        Double(8, lat_uv), Double(9, lon_uv), Double(10, glider_u_mps), Double(11, glider_v_mps),
        Double(12, closing_error_m),
    ])
