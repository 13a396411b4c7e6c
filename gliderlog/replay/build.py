"""The replay stage: a deployment's tables -> `replay/<deployment>.mcap`, every topic in bulk.

Topics (DESIGN.md, MCAP): `/gps/fix`, `/gps/rejected`, `/track/reconstructed`,
`/track/dead_reckoning`, `/currents/location` (foxglove.LocationFix); `/track/local`
(foxglove.PointCloud, one point per record: x east, y north, z = -depth, frame "local");
`/currents/dac` (gliderlog.DepthAveragedCurrent); `/sensors/<name>` (gliderlog.ScalarSample;
a sensor logged in radians is written in degrees, units "deg"); `/events` (foxglove.Log);
`/tf_static` (foxglove.FrameTransform, one message at the first message's time: frame "local" is
the identity child of "tf#/", the frame Rerun gives the root entity, so that a viewer opening the
MCAP directly can place `/track/local`; Foxglove users pick "local" as the display frame); and a
metadata record "deployment".
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from gliderlog import __version__
from gliderlog.ingest.parquet import footer_of, source_rank
from gliderlog.nav.geodesy import enu_m_to_geodetic_runs
from gliderlog.replay import protobuf_columns as pb
from gliderlog.replay.gliderlog_pb2 import DepthAveragedCurrent, ScalarSample
from gliderlog.replay.mcap_bulk import TopicMessages, file_descriptor_set, write_mcap

LOCAL_PARENT_FRAME = "tf#/"  # Rerun's name for the frame of entity "/" (its implicit entity frames are "tf#<path>")


def _ns(col: pd.Series) -> np.ndarray:
    return col.astype("int64").to_numpy()


def _schema(descriptor) -> tuple[str, bytes]:
    return descriptor.full_name, file_descriptor_set(descriptor)


def _foxglove(name: str):
    module = __import__(f"foxglove_schemas_protobuf.{name}_pb2", fromlist=[name])
    return getattr(module, name).DESCRIPTOR


def _topic(topic: str, descriptor, time_ns: np.ndarray, encode, *columns, **options) -> TopicMessages | None:
    """A topic of `encode(time_ns, *columns, **options)` messages; None when there are none to write.

    A message whose time MCAP cannot hold (before 1970: log times are unsigned) is left out with its
    row of every column, so one bad value never costs the deployment its replay."""
    time_ns = np.asarray(time_ns, "int64")
    ok = time_ns >= 0
    if not ok.all():
        n = len(time_ns)
        time_ns = time_ns[ok]
        columns = tuple(c[ok] if isinstance(c, np.ndarray) and c.shape[:1] == (n,) else c for c in columns)
    if len(time_ns) == 0:
        return None
    encoded = encode(time_ns, *columns, **options)
    name, data = _schema(descriptor)
    payload, offsets = encoded
    return TopicMessages(topic=topic, schema_name=name, schema_data=data, log_time_ns=time_ns,
                         payload=payload, offsets=offsets)


def _fix_covariance(fixes: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal ENU covariance (m^2) from each fix's `accuracy_m`: navigation has already made it
    from HDOP with the pipeline's `uere_m` where the input gave no accuracy of its own."""
    acc = fixes["accuracy_m"].to_numpy(float)
    known = np.isfinite(acc)
    var = np.where(known, acc, 0.0) ** 2
    cov = np.column_stack([var, var, 4.0 * var])  # vertical about twice as poor as horizontal
    kind = np.where(known, pb.COVARIANCE_DIAGONAL_KNOWN, pb.COVARIANCE_UNKNOWN)
    return cov, kind


def _fix_topic(topic: str, fixes: pd.DataFrame) -> TopicMessages:
    cov, kind = _fix_covariance(fixes)
    t = _ns(fixes["time"])
    return _topic(topic, _foxglove("LocationFix"), t, pb.location_fixes,
                  fixes["lat"].to_numpy(float), fixes["lon"].to_numpy(float), 0.0, cov, kind, frame_id="fix")


def _sensor_sources(raw: Path) -> dict[str, list[tuple[pq.ParquetFile, dict]]]:
    """Each segment's raw files (opened once: footer, schema, columns), best source first."""
    by_segment: dict[str, list[tuple[int, pq.ParquetFile, dict]]] = {}
    for path in sorted(raw.glob("*.parquet")):
        source = pq.ParquetFile(path)
        meta = footer_of(source.schema_arrow)
        by_segment.setdefault(meta["gliderlog.segment"], []).append((source_rank(path, meta), source, meta))
    return {s: [(f, m) for _, f, m in sorted(files, key=lambda f: f[0])] for s, files in by_segment.items()}


def sensor_samples(raw: Path, names: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    """Per sensor: (time_ns, value, units) of every update, each segment from its best file holding it."""
    pieces: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {n: [] for n in names}
    units: dict[str, str] = {}
    for files in _sensor_sources(raw).values():
        todo = set(names)
        for source, meta in files:
            stored = set(source.schema_arrow.names)
            have = [n for n in names if n in todo and n in stored]
            if not have:
                continue
            table = source.read(columns=["time", *have], use_threads=False)
            t = table.column("time").cast("int64").to_numpy(zero_copy_only=False)
            listed = {s[0]: s[1] for s in json.loads(meta.get("gliderlog.sensors", "[]"))}
            for name in have:
                v = table.column(name).to_numpy(zero_copy_only=False).astype("float64")
                ok = np.isfinite(v)
                pieces[name].append((t[ok], v[ok]))
                units.setdefault(name, listed.get(name, ""))
            todo -= set(have)
            if not todo:
                break
    out = {}
    for name, parts in pieces.items():
        if parts:
            t = np.concatenate([p[0] for p in parts])
            v = np.concatenate([p[1] for p in parts])
            order = np.argsort(t, kind="stable")
            out[name] = (t[order], v[order], units.get(name, ""))
    return out


def _in_degrees(values: np.ndarray, units: str) -> tuple[np.ndarray, str]:
    """Degrees for angles logged in radians (pitch, roll, heading): outputs speak degrees."""
    if units.strip().lower() in ("rad", "radian", "radians"):
        return np.degrees(values), "deg"
    return values, units


def _local_frame(t0_ns: int) -> TopicMessages:
    """One foxglove.FrameTransform making "local" an identity child of Rerun's root frame."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

    m = FrameTransform(parent_frame_id=LOCAL_PARENT_FRAME, child_frame_id="local")
    m.timestamp.FromNanoseconds(t0_ns)
    m.rotation.w = 1.0  # identity
    m.translation.SetInParent()  # written though zero: Rerun reads an absent translation as null, not 0
    return _topic("/tf_static", FrameTransform.DESCRIPTOR, np.array([t0_ns]), lambda _t: pb.from_serialized([m.SerializeToString()]))


def _events(report: dict, t0_ns: int) -> TopicMessages | None:
    """foxglove.Log for what the run reported: rejected files, flags, navigation warnings."""
    from foxglove_schemas_protobuf.Log_pb2 import Log

    events = [(Log.ERROR, f"rejected {r['source']}: {r['reason']}") for r in report.get("rejects", [])]
    events += [(Log.WARNING, f"{f['output']}: {flag}") for f in report.get("files", []) for flag in f.get("flags", [])]
    events += [(Log.WARNING, str(w)) for w in report.get("navigation", {}).get("warnings", [])]
    if not events:
        return None
    # A handful of events per deployment: the official classes are fine here.
    msgs = []
    for level, text in events:
        m = Log(level=level, message=text, name="gliderlog")
        m.timestamp.FromNanoseconds(t0_ns)
        msgs.append(m.SerializeToString())
    offsets = np.concatenate([[0], np.cumsum([len(m) for m in msgs])]).astype("int64")
    return _topic("/events", Log.DESCRIPTOR, np.full(len(msgs), t0_ns), lambda _t: (np.frombuffer(b"".join(msgs), np.uint8), offsets))


def deployment_to_mcap(deployment: Path, *, sensors: list[str], report: dict | None = None,
                       pipeline: dict | None = None) -> Path:
    """Write `deployment/replay/<deployment>.mcap` from its navigation tables, raw sensors and report
    (the one given, else `deployment/report.json`)."""
    nav = deployment / "navigation"
    fixes = pd.read_parquet(nav / "fixes.parquet")
    traj = pd.read_parquet(nav / "trajectory.parquet")
    cur = pd.read_parquet(nav / "currents.parquet")
    report = json.loads((deployment / "report.json").read_text()) if report is None else report

    topics = []
    valid = fixes["valid"].to_numpy(bool)
    fix_lat, fix_lon = fixes["lat"].to_numpy(float), fixes["lon"].to_numpy(float)
    # a sentinel (NaN, or a 69696969-style number decoded as degrees) has nowhere to be drawn, and
    # one such point puts a map's bounds off the planet
    placed = (np.abs(fix_lat) <= 90.0) & (np.abs(fix_lon) <= 180.0)
    topics.append(_fix_topic("/gps/fix", fixes[valid]))
    topics.append(_fix_topic("/gps/rejected", fixes[~valid & placed]))

    t = _ns(traj["time"])
    topics.append(_topic("/track/reconstructed", _foxglove("LocationFix"), t, pb.location_fixes,
                         traj["lat"].to_numpy(float), traj["lon"].to_numpy(float), -traj["depth_m"].to_numpy(float), frame_id="track"))
    origin = fixes.loc[valid].iloc[0] if valid.any() else None
    dr_e, dr_n = traj["dr_east_m"].to_numpy(float), traj["dr_north_m"].to_numpy(float)
    has_dr = np.isfinite(dr_e) & np.isfinite(dr_n)
    if origin is not None and has_dr.any():
        lat, lon = enu_m_to_geodetic_runs(dr_e[has_dr], dr_n[has_dr], np.array([0]), np.array([origin["lat"]]), np.array([origin["lon"]]))[:2]
        topics.append(_topic("/track/dead_reckoning", _foxglove("LocationFix"), t[has_dr], pb.location_fixes,
                             lat, lon, -traj["depth_m"].to_numpy(float)[has_dr], frame_id="track"))
    topics.append(_topic("/track/local", _foxglove("PointCloud"), t, pb.point_clouds_single,
                         traj["east_m"].to_numpy(float), traj["north_m"].to_numpy(float), -traj["depth_m"].to_numpy(float), "local"))

    if len(cur):
        tuv = _ns(cur["time_uv"])
        f = {c: cur[c].to_numpy(float) for c in ("u_mps", "v_mps", "err_mps", "lat_uv", "lon_uv", "glider_u_mps", "glider_v_mps", "closing_error_m")}
        topics.append(_topic("/currents/dac", DepthAveragedCurrent.DESCRIPTOR, tuv, pb.depth_averaged_currents,
                             cur["dive"].to_numpy("int64"), f["u_mps"], f["v_mps"], f["err_mps"], _ns(cur["t_start"]), _ns(cur["t_end"]),
                             f["lat_uv"], f["lon_uv"], f["glider_u_mps"], f["glider_v_mps"], f["closing_error_m"]))
        topics.append(_topic("/currents/location", _foxglove("LocationFix"), tuv, pb.location_fixes,
                             f["lat_uv"], f["lon_uv"], 0.0, frame_id="current"))

    for name, (ts, values, units) in sensor_samples(deployment / "raw", sensors).items():
        values, units = _in_degrees(values, units)
        topics.append(_topic(f"/sensors/{name}", ScalarSample.DESCRIPTOR, ts, pb.scalar_samples, values, units))

    t0 = int(t[0]) if len(t) else 0
    topics.append(_events(report, t0))
    written = [x.log_time_ns for x in topics if x is not None]
    if len(t):  # the frame is for /track/local; at the first message so that it holds from the start
        topics.append(_local_frame(int(min(w.min() for w in written))))

    meta = {
        "deployment": deployment.name,
        "glider": str(report.get("glider", "")),
        "first_record_utc": str(report.get("first_record_utc", "")),
        "last_record_utc": str(report.get("last_record_utc", "")),
        "gliderlog_version": __version__,
        "pipeline": json.dumps(pipeline or {}),
    }
    out = deployment / "replay" / f"{deployment.name}.mcap"
    out.parent.mkdir(exist_ok=True)
    write_mcap(out, [t for t in topics if t is not None], {"deployment": meta})
    return out
