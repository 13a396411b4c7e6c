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

The file is written window by window (`mcap_bulk.BulkWriter`), a window per 8 flight segments
(from the first trajectory record of one to that of the ninth), so memory holds one window's messages, not
the deployment's. A metadata record `gliderlog.replay` (written after the chunks) says what each
window's messages were made from (a digest of the navigation rows and raw files in it) and where
its chunks are: the next derivation (a `watch` pass that brings one new segment) copies every
window whose digest is unchanged, compressed, from the previous file and encodes only the rest.
The result is the same bytes as writing every window anew.
"""

from __future__ import annotations

import json
import queue
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from gliderlog import __version__
from gliderlog.nav.geodesy import enu_m_to_geodetic_runs
from gliderlog.replay import messages as msg
from gliderlog.replay.gliderlog_pb2 import DepthAveragedCurrent, ScalarSample
from gliderlog.replay.mcap_bulk import (BulkWriter, ChannelSpec, WindowPart, WindowWritten, channel_counts,
                                       file_descriptor_set)
from gliderlog.ingest.narrow import companions
from gliderlog.replay.sources import RawFile, SensorFiles, Source, new_hash, read_raw_file

LOCAL_PARENT_FRAME = "tf#/"  # Rerun's name for the frame of entity "/" (its implicit entity frames are "tf#<path>")
INDEX = "gliderlog.replay"  # the metadata record of windows and raw files
FORMAT = "gliderlog.replay/2"
CHUNK_BYTES = 1 << 20
#: flight segments per window: a window is the unit of reuse, and of encoding (fewer, larger calls)
SEGMENTS_PER_WINDOW = 8
ZSTD_LEVEL = 1
_LO, _HI = -(1 << 63), (1 << 63) - 1


def _channel(topic: str, descriptor) -> ChannelSpec:
    return ChannelSpec(topic, descriptor.full_name, schema_data=file_descriptor_set(descriptor))


def _foxglove(name: str):
    module = __import__(f"foxglove_schemas_protobuf.{name}_pb2", fromlist=[name])
    return getattr(module, name).DESCRIPTOR


def _table(path: Path, columns: list[str] | None = None, codes: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """A navigation table's columns as numpy (times as int64 ns; the string columns in `codes` as
    their dictionary codes, which is all that is compared of them)."""
    # Arrow's threads decode the columns side by side: the trajectory is tens of MB
    t = pq.ParquetFile(path, read_dictionary=list(codes)).read(columns=columns, use_threads=True)
    out = {}
    for name in t.column_names:
        col = t.column(name)
        if name in codes:  # one dictionary over the row groups, then its codes
            col = col.unify_dictionaries()
            out[name] = np.concatenate([c.indices.to_numpy(zero_copy_only=False) for c in col.chunks]) \
                if col.num_chunks else np.zeros(0, np.int32)
            continue
        elif str(col.type).startswith("timestamp"):
            col = col.cast("int64")
        out[name] = col.to_numpy(zero_copy_only=False)
    return out


def _fix_source(topic: str, fixes: dict, rows: np.ndarray) -> Source:
    """Diagonal ENU covariance (m^2) from each fix's `accuracy_m`: navigation has already made it
    from HDOP with the pipeline's `uere_m` where the input gave no accuracy of its own."""
    acc = fixes["accuracy_m"][rows].astype(float)
    known = np.isfinite(acc)
    var = np.where(known, acc, 0.0) ** 2
    cov = np.column_stack([var, var, 4.0 * var])  # vertical about twice as poor as horizontal
    kind = np.where(known, msg.COVARIANCE_DIAGONAL_KNOWN, msg.COVARIANCE_UNKNOWN)
    return Source(topic, _foxglove("LocationFix"), fixes["time"][rows], msg.location_fixes,
                  (fixes["lat"][rows].astype(float), fixes["lon"][rows].astype(float), 0.0, cov, kind),
                  {"frame_id": "fix"})


def _dead_reckoned(time_ns, east_m, north_m, alt_m, lat0, lon0):
    """The raw dead reckoning placed at the first valid fix, a window at a time (so that a window's
    positions depend on its own records only)."""
    lat, lon = enu_m_to_geodetic_runs(east_m, north_m, np.array([0]), np.array([lat0]), np.array([lon0]))[:2]
    return msg.location_fixes(time_ns, lat, lon, alt_m, frame_id="track")


def _events(report: dict, t0_ns: int) -> Source | None:
    """foxglove.Log for what the run reported: rejected files, flags, navigation warnings."""
    from foxglove_schemas_protobuf.Log_pb2 import Log

    events = [(Log.ERROR, f"rejected {r['source']}: {r['reason']}") for r in report.get("rejects", [])]
    events += [(Log.WARNING, f"{f['output']}: {flag}") for f in report.get("files", []) for flag in f.get("flags", [])]
    events += [(Log.WARNING, str(w)) for w in report.get("navigation", {}).get("warnings", [])]
    if not events:
        return None
    # A handful of events per deployment: the official classes are fine here.
    msgs = np.empty(len(events), object)
    for i, (level, text) in enumerate(events):
        m = Log(level=level, message=text, name="gliderlog")
        m.timestamp.FromNanoseconds(t0_ns)
        msgs[i] = m.SerializeToString()
    return Source("/events", Log.DESCRIPTOR, np.full(len(msgs), t0_ns), lambda _t, m: msg.from_serialized(m), (msgs,))


def _local_frame(channel: int, t0_ns: int) -> WindowPart:
    """One foxglove.FrameTransform making "local" an identity child of Rerun's root frame."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

    m = FrameTransform(parent_frame_id=LOCAL_PARENT_FRAME, child_frame_id="local")
    m.timestamp.FromNanoseconds(t0_ns)
    m.rotation.w = 1.0  # identity
    m.translation.SetInParent()  # written though zero: Rerun reads an absent translation as null, not 0
    payload, offsets = msg.from_serialized([m.SerializeToString()])
    return WindowPart(channel, np.array([t0_ns], np.int64), payload, offsets, np.zeros(1, np.int64))


def _frame_descriptor():
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

    return FrameTransform.DESCRIPTOR


def nav_sources(nav: Path) -> tuple[list[Source], np.ndarray, np.ndarray]:
    """The topics made from navigation/ (fixes, tracks, currents), in topic order; and the
    trajectory's times and segment boundaries (indices where a new segment starts)."""
    fixes = _table(nav / "fixes.parquet", ["time", "lat", "lon", "accuracy_m", "valid"])
    traj = _table(nav / "trajectory.parquet", ["time", "segment", "lat", "lon", "east_m", "north_m", "depth_m",
                                               "dr_east_m", "dr_north_m"], codes=("segment",))
    cur = _table(nav / "currents.parquet")
    sources = []
    valid = fixes["valid"].astype(bool)
    # a sentinel (NaN, or a 69696969-style number decoded as degrees) has nowhere to be drawn, and
    # one such point puts a map's bounds off the planet
    placed = (np.abs(fixes["lat"]) <= 90.0) & (np.abs(fixes["lon"]) <= 180.0)
    sources.append(_fix_source("/gps/fix", fixes, valid))
    sources.append(_fix_source("/gps/rejected", fixes, ~valid & placed))

    t = traj["time"]
    up = -traj["depth_m"].astype(float)
    sources.append(Source("/track/reconstructed", _foxglove("LocationFix"), t, msg.location_fixes,
                          (traj["lat"].astype(float), traj["lon"].astype(float), up), {"frame_id": "track"}))
    first = np.flatnonzero(valid)
    dr_e, dr_n = traj["dr_east_m"].astype(float), traj["dr_north_m"].astype(float)
    has_dr = np.isfinite(dr_e) & np.isfinite(dr_n)
    if len(first) and has_dr.any():
        lat0, lon0 = float(fixes["lat"][first[0]]), float(fixes["lon"][first[0]])
        sources.append(Source("/track/dead_reckoning", _foxglove("LocationFix"), t[has_dr], _dead_reckoned,
                              (dr_e[has_dr], dr_n[has_dr], up[has_dr], lat0, lon0)))
    sources.append(Source("/track/local", _foxglove("PointCloud"), t, msg.point_clouds_single,
                          (traj["east_m"].astype(float), traj["north_m"].astype(float), up, "local")))
    if len(cur["dive"]):
        f = {c: cur[c].astype(float) for c in ("u_mps", "v_mps", "err_mps", "lat_uv", "lon_uv", "glider_u_mps",
                                              "glider_v_mps", "closing_error_m")}
        tuv = cur["time_uv"]
        sources.append(Source("/currents/dac", DepthAveragedCurrent.DESCRIPTOR, tuv, msg.depth_averaged_currents,
                              (cur["dive"].astype("int64"), f["u_mps"], f["v_mps"], f["err_mps"], cur["t_start"],
                               cur["t_end"], f["lat_uv"], f["lon_uv"], f["glider_u_mps"], f["glider_v_mps"],
                               f["closing_error_m"])))
        sources.append(Source("/currents/location", _foxglove("LocationFix"), tuv, msg.location_fixes,
                              (f["lat_uv"], f["lon_uv"], 0.0), {"frame_id": "current"}))
    seg = traj["segment"]
    starts = np.flatnonzero(seg[1:] != seg[:-1]) + 1 if len(seg) > 1 else np.zeros(0, np.int64)
    return [s for s in sources if len(s)], t, starts


@dataclass
class Previous:
    """The previous replay file's index: its windows by digest, and its raw files."""

    path: Path
    key: str
    windows: dict[str, WindowWritten]
    files: dict[str, RawFile]
    files_key: str | None = None  # what its raw files' rows were read for (`files_key`)


def files_key(sensors: list[str]) -> str:
    """What a raw file's row (`RawFile`) depends on besides the file: the version that read it and
    the sensors asked for. Rows of another are read again (a sensor added to [replay] sensors, a
    mapped CSV's columns, which an older version did not look for)."""
    return new_hash_hex(json.dumps([FORMAT, __version__, list(sensors)]).encode())


def previous_replay(path: Path) -> Previous | None:
    """The index of the replay already at `path`, or None (absent, unreadable, another format)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            index = next((m.metadata for m in reader.iter_metadata() if m.name == INDEX), None)
        if summary is None or index is None or index.get("format") != FORMAT:
            return None
        chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        starts = [c.chunk_start_offset for c in chunks]
        windows = {}
        for digest, start, end, crc, counts in json.loads(index["windows"]):
            a, b = np.searchsorted(starts, start, "left"), np.searchsorted(starts, end, "left")
            windows[digest] = WindowWritten(int(start), int(end), int(crc), chunks[a:b], list(counts))
        files = {name: RawFile.from_json(name, row) for name, row in json.loads(index["files"]).items()}
        return Previous(path, index["key"], windows, files, index.get("files_key"))
    except Exception:  # noqa: BLE001 - a damaged or foreign file is only not reused
        return None


def raw_files(raw: Path, sensors: list[str], report: dict, previous: Previous | None,
              narrow: dict[str, Path] | None = None) -> list[RawFile]:
    """Every raw file of the deployment: from the previous replay's index when the report gives the
    same sha256 for it, else from its footer (its companion's, in `narrow`)."""
    sha = {Path(f.get("output", "")).name: f.get("sha256") for f in report.get("files", [])}
    known = previous.files if previous and previous.files_key == files_key(sensors) else {}
    out = []
    for path in sorted(raw.glob("*.parquet")):
        old = known.get(path.name)
        out.append(old if old is not None and sha.get(path.name) and old.sha256 == sha[path.name]
                   else read_raw_file(path, sensors, narrow))
    return out


@dataclass(frozen=True)
class ReplayWritten:
    path: Path
    windows: int  # windows in the file
    reused: int  # of them, copied from the replay that was there


def deployment_to_mcap(deployment: Path, *, sensors: list[str], report: dict | None = None,
                       pipeline: dict | None = None, reuse: bool = True, progress: bool = False) -> Path:
    """Write `deployment/replay/<deployment>.mcap` from its navigation tables, raw sensors and report
    (the one given, else `deployment/report.json`); windows unchanged since the replay already
    there are copied from it (`reuse`); `progress`: a bar over the windows on stderr."""
    return write_replay(deployment, sensors=sensors, report=report, pipeline=pipeline, reuse=reuse,
                        progress=progress).path


def write_replay(deployment: Path, *, sensors: list[str], report: dict | None = None, pipeline: dict | None = None,
                 reuse: bool = True, segments_per_window: int = SEGMENTS_PER_WINDOW,
                 progress: bool = False) -> ReplayWritten:
    """`deployment_to_mcap`, saying how many windows it wrote and how many it copied."""
    import zstandard
    from tqdm import tqdm

    report = json.loads((deployment / "report.json").read_text()) if report is None else report
    out = deployment / "replay" / f"{deployment.name}.mcap"
    out.parent.mkdir(exist_ok=True)
    sources, traj_t, seg_starts = nav_sources(deployment / "navigation")
    t0 = int(traj_t[0]) if len(traj_t) else 0
    events = _events(report, t0)
    previous = previous_replay(out) if reuse else None
    narrow = companions(deployment.parent, report)
    files = raw_files(deployment / "raw", list(sensors), report, previous, narrow)
    sensor_files = SensorFiles(deployment / "raw", list(sensors), files, narrow)

    channels = [_channel(s.topic, s.descriptor) for s in sources]
    sensor_channel = {}
    for name in sensor_files.present:
        sensor_channel[name] = len(channels)
        channels.append(_channel(f"/sensors/{name}", ScalarSample.DESCRIPTOR))
    if events is not None:
        events_channel = len(channels)
        channels.append(_channel(events.topic, events.descriptor))
    tf_channel = None
    if len(traj_t):  # the frame is for /track/local; at the first message so that it holds from the start
        tf_channel = len(channels)
        channels.append(_channel("/tf_static", _frame_descriptor()))
    key = new_hash()
    key.update(json.dumps([FORMAT, __version__, zstandard.__version__, zstandard.backend, CHUNK_BYTES, ZSTD_LEVEL, segments_per_window,
                           list(sensors), [(c.topic, c.schema_name, new_hash_hex(c.schema_data)) for c in channels]]).encode())
    key = key.hexdigest()
    old = previous.windows if previous is not None and previous.key == key else {}

    meta = {
        "deployment": deployment.name,
        "glider": str(report.get("glider", "")),
        "first_record_utc": str(report.get("first_record_utc", "")),
        "last_record_utc": str(report.get("last_record_utc", "")),
        "gliderlog_version": __version__,
        "pipeline": json.dumps(pipeline or {}),
    }
    cuts = [_LO, *(int(traj_t[i]) for i in seg_starts[segments_per_window - 1::segments_per_window]), _HI]
    writer = BulkWriter(out, channels, {"deployment": meta}, chunk_bytes=CHUNK_BYTES, zstd_level=ZSTD_LEVEL)
    written, reused = [], 0

    def plan():
        """Each window's digest and what to do: copy its old chunks, or write these parts. Sequence
        numbers run on from the window before, so the windows are planned in order."""
        seq = {name: 0 for name in sensor_files.present}
        for w, (lo, hi) in enumerate(zip(cuts[:-1], cuts[1:])):
            spans = [s.span(lo, hi) for s in sources]
            h = new_hash()
            h.update(f"{lo}|{hi}|{w == 0 and tf_channel is not None}|{sorted(seq.items())}".encode())
            for s, sl in zip(sources, spans):
                s.digest(h, sl)
            sensor_files.digest(h, lo, hi)
            in_window = events is not None and lo <= t0 < hi
            if in_window:
                events.digest(h, events.span(lo, hi))
            digest = h.hexdigest()
            if digest in old:
                counts = old[digest].counts
                yield digest, old[digest]
            else:
                parts = [s.part(k, sl) for k, (s, sl) in enumerate(zip(sources, spans))]
                parts += sensor_files.parts(lo, hi, sensor_channel, seq)
                if in_window:
                    parts.append(events.part(events_channel, events.span(lo, hi)))
                parts = [p for p in parts if p is not None]
                if w == 0 and tf_channel is not None and parts:
                    parts.append(_local_frame(tf_channel, int(min(p.log_time_ns.min() for p in parts))))
                counts = channel_counts(parts, len(channels))
                yield digest, parts
            sensor_files.forget_before(hi)
            for name, k in sensor_channel.items():
                seq[name] += counts[k]

    bar = tqdm(total=len(cuts) - 1, unit="window", desc=f"{deployment.name}: replay", disable=not progress,
               file=sys.stderr)
    try:
        src = open(previous.path, "rb") if old else None
        try:
            # the next window is read and encoded in a thread while this one is assembled and
            # compressed: Parquet reads, numpy and zstd let go of the GIL, so the two cores share it
            for digest, todo in ahead(plan()):
                if isinstance(todo, WindowWritten):
                    done = writer.copy_window(src, todo)
                    reused += 1
                else:
                    done = writer.write_window(todo)
                written.append([digest, done.start, done.end, done.crc, done.counts])
                bar.update()
                if reused:
                    bar.set_postfix_str(f"{reused} copied", refresh=False)
        finally:
            bar.close()
            if src is not None:
                src.close()
        writer.close({INDEX: {"format": FORMAT, "key": key, "windows": json.dumps(written),
                              "files": json.dumps({f.name: f.as_json() for f in files}),
                              "files_key": files_key(list(sensors))}})
    except BaseException:
        writer.abort()
        raise
    return ReplayWritten(out, len(written), reused)


def ahead(items):
    """`items`, each made in a thread while the one before is being used (one at a time ahead, so
    memory holds two windows): what the thread raises is raised here, at the item it failed on."""
    q: queue.Queue = queue.Queue(maxsize=1)
    stop = threading.Event()
    end = object()

    def produce():
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put((item, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((end, None))
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            q.put((end, exc))

    thread = threading.Thread(target=produce, name="replay-ahead", daemon=True)
    thread.start()
    try:
        while True:
            item, exc = q.get()
            if exc is not None:
                raise exc
            if item is end:
                return
            yield item
    finally:
        stop.set()
        while thread.is_alive():  # let a producer blocked on a full queue see the stop
            try:
                q.get_nowait()
            except queue.Empty:
                pass
            thread.join(0.05)


def new_hash_hex(data: bytes) -> str:
    h = new_hash()
    h.update(data)
    return h.hexdigest()
