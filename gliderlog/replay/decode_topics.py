"""The replay's message types decoded from a batch of MCAP messages into the numpy columns the
viewer draws, every message of a channel at once (protobuf_decode).

Field numbers and wire types come from the generated descriptors (foxglove_schemas_protobuf and
the project's gliderlog_pb2), never from the writer: any canonical or non-canonical encoding of
these types decodes. A message's time is its MCAP log time, which the replay writer sets to the
message's own `timestamp` (DESIGN.md, MCAP): the timestamps are not decoded again, which would
double the work for the sensor samples. The two types with a few messages per deployment
(foxglove.Log, foxglove.FrameTransform) are parsed with the generated classes.
"""

from __future__ import annotations

import numpy as np

from gliderlog.replay import protobuf_decode as pd

__all__ = ["KINDS", "kind_of", "location_fixes", "point_clouds", "scalar_samples", "currents", "logs", "frame_transforms"]

_WIRE = {"TYPE_DOUBLE": pd.WIRE_I64, "TYPE_FIXED64": pd.WIRE_I64, "TYPE_SFIXED64": pd.WIRE_I64,
         "TYPE_FLOAT": pd.WIRE_I32, "TYPE_FIXED32": pd.WIRE_I32, "TYPE_SFIXED32": pd.WIRE_I32,
         "TYPE_STRING": pd.WIRE_LEN, "TYPE_BYTES": pd.WIRE_LEN, "TYPE_MESSAGE": pd.WIRE_LEN}
_FOXGLOVE = {"foxglove.LocationFix": "fix", "foxglove.PointCloud": "cloud", "foxglove.Log": "log",
             "foxglove.FrameTransform": "transform"}
_PROJECT = {"ScalarSample": "scalar", "DepthAveragedCurrent": "current"}  # gliderlog.<name>, by its last part
KINDS = frozenset({*_FOXGLOVE.values(), *_PROJECT.values()})


def kind_of(schema_name: str) -> str | None:
    """What the viewer makes of a schema: one of KINDS, or None (not drawn)."""
    return _FOXGLOVE.get(schema_name) or _PROJECT.get(schema_name.rsplit(".", 1)[-1])


def _descriptor(kind: str):
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    from gliderlog.replay.gliderlog_pb2 import DepthAveragedCurrent, ScalarSample

    return {"fix": LocationFix, "cloud": PointCloud, "scalar": ScalarSample, "current": DepthAveragedCurrent}[kind].DESCRIPTOR


def _fields(kind: str, buf, start, end, names: tuple[str, ...]) -> dict[str, pd.Found]:
    """Where the singular fields `names` of `kind` are (a packed repeated field's wire type would
    not be its element type's)."""
    from google.protobuf.descriptor import FieldDescriptor

    type_name = {v: k for k, v in vars(FieldDescriptor).items() if k.startswith("TYPE_")}
    by_name = _descriptor(kind).fields_by_name
    wanted = {by_name[n].number: _WIRE.get(type_name[by_name[n].type], pd.WIRE_VARINT) for n in names}
    found = pd.walk(buf, start, end, wanted)
    return {n: found[by_name[n].number] for n in names}


def location_fixes(buf, start, end, log_ns) -> tuple[np.ndarray, np.ndarray]:
    """foxglove.LocationFix: (time ns, (n, 2) latitude/longitude in degrees)."""
    f = _fields("fix", buf, start, end, ("latitude", "longitude"))
    return log_ns, np.column_stack([pd.doubles(buf, f["latitude"]), pd.doubles(buf, f["longitude"])])


def point_clouds(buf, start, end, log_ns) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """foxglove.PointCloud: (time ns, (points, 3) x/y/z float32, points per message). Every message
    of a channel must share one point layout (the replay writes x, y, z float32)."""
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    f = _fields("cloud", buf, start, end, ("point_stride", "fields", "data"))
    t = log_ns
    if not len(start):
        return t, np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    layout = f["fields"]
    block = np.where(layout.present, layout.value + layout.length - layout.first, 0)
    same = (block == block[0]).all()
    stride = pd.fixed(buf, f["point_stride"], "<u4").astype(np.int64)
    if same and block[0]:
        ref = buf[layout.first[0]:layout.first[0] + block[0]]
        same = (pd.at(buf, layout.first, f"V{block[0]}") == ref.view(f"V{block[0]}")[0]).all()
    if not same or (stride != stride[0]).any():
        raise pd.DecodeError("point clouds of more than one point layout in one channel")
    first = PointCloud.FromString(bytes(buf[start[0]:end[0]]))
    kinds = {PackedElementField.FLOAT32: "<f4", PackedElementField.FLOAT64: "<f8"}
    axes = {e.name: e for e in first.fields}
    if stride[0] <= 0 or not all(a in axes and axes[a].type in kinds for a in "xyz"):
        raise pd.DecodeError("point clouds without float x, y, z fields")
    data = f["data"]
    counts = np.where(data.present, data.length // stride[0], 0)
    msg = np.repeat(np.arange(len(counts)), counts)
    within = np.arange(len(msg)) - np.repeat(np.cumsum(counts) - counts, counts)
    point = data.value[msg] + within * stride[0]
    xyz = np.empty((len(point), 3), np.float32)
    for k, a in enumerate("xyz"):
        xyz[:, k] = pd.at(buf, point + axes[a].offset, kinds[axes[a].type])
    return t, xyz, counts


def scalar_samples(buf, start, end, log_ns) -> tuple[np.ndarray, np.ndarray, str | None]:
    """gliderlog.ScalarSample: (time ns, value, the first message's units or None): a series is
    named with its units once."""
    from gliderlog.replay.gliderlog_pb2 import ScalarSample

    f = _fields("scalar", buf, start, end, ("value",))
    name = ScalarSample.FromString(bytes(buf[start[0]:end[0]])).units if len(start) else None
    return log_ns, pd.doubles(buf, f["value"]), name


def currents(buf, start, end, log_ns) -> dict[str, np.ndarray]:
    """gliderlog.DepthAveragedCurrent: time ns, u_mps, v_mps, lat_uv, lon_uv."""
    names = ("u_mps", "v_mps", "lat_uv", "lon_uv")
    f = _fields("current", buf, start, end, names)
    out = {n: pd.doubles(buf, f[n]) for n in names}
    out["time_ns"] = log_ns
    return out


def _messages(cls, buf, start, end):
    return [cls.FromString(bytes(buf[a:b])) for a, b in zip(start.tolist(), end.tolist())]


# Rerun's TextLogLevel names for foxglove.Log.Level (UNKNOWN has none)
_LEVELS = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}


def logs(buf, start, end, log_ns) -> tuple[np.ndarray, list[str], list[str | None]]:
    """foxglove.Log: (time ns, text, Rerun level)."""
    from foxglove_schemas_protobuf.Log_pb2 import Log

    msgs = _messages(Log, buf, start, end)
    return log_ns, [m.message for m in msgs], [_LEVELS.get(m.level) for m in msgs]


def frame_transforms(buf, start, end, log_ns) -> dict:
    """foxglove.FrameTransform: time ns, child and parent frames, quaternion (x, y, z, w), translation."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

    msgs = _messages(FrameTransform, buf, start, end)
    return {
        "time_ns": log_ns,
        "child_frame": [m.child_frame_id for m in msgs],
        "parent_frame": [m.parent_frame_id for m in msgs],
        "quaternion": np.array([[m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w] for m in msgs], np.float32).reshape(-1, 4),
        "translation": np.array([[m.translation.x, m.translation.y, m.translation.z] for m in msgs], np.float32).reshape(-1, 3),
    }
