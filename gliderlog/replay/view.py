"""A deployment's replay MCAP in the Rerun viewer, with a ready layout.

`mcap_to_recording` reads `OUT/<deployment>/replay/<deployment>.mcap` with Rerun's own MCAP reader
(`rerun.chunk.McapReader`), which already turns the foxglove messages into archetypes
(LocationFix -> GeoPoints, PointCloud -> Points3D, Log -> TextLog). The project's own messages
arrive as one struct column per topic; lenses turn them into archetypes chunk by chunk, never row
by row:

* `/sensors/<name>` (gliderlog.ScalarSample) -> Scalars at `/sensors/<name>`, named with its units
  (`m_depth` as -depth, named `−m_depth`, so that deeper is lower on the plot);
* `/currents/dac` (gliderlog.DepthAveragedCurrent) -> Scalars at `/currents/dac/u` and
  `/currents/dac/v`, Arrows3D at `/currents/arrows` (local east/north frame, at the surface) and
  GeoLineStrings at `/currents/arrows_geo` (the same arrows on the map). An arrow is the drift the
  current would cause in a time scaled to the deployment (`layout.nice_drift_s`), so that a 10 cm/s
  current is a tenth of the track's span.

Everything is put on one timeline, `timestamp` (UTC, the message's own time; the MCAP log and
publish times are dropped), and sent with the blueprint of `gliderlog.replay.layout`, fitted to the
extent measured here while the chunks pass: map, 3D track, time series, events.
"""

from __future__ import annotations

import math
import os
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from gliderlog.nav.geodesy import EARTH_RADIUS_M
from gliderlog.replay.layout import (
    ARROWS_3D,
    ARROWS_GEO,
    CURRENT_U,
    CURRENT_V,
    DEPTH,
    DEPLOYMENT_DOC,
    TIMELINE,
    TRACK_3D,
    Extent,
    build_blueprint,
    nice_drift_s,
    nice_exaggeration,
    styles,
)

__all__ = ["TIMELINE", "NoViewer", "ViewError", "ViewResult", "build_blueprint", "find_mcap", "mcap_to_recording"]

APPLICATION_ID = "gliderlog"
# what the map is fitted to: the tracks, the valid fixes and the currents (a rejected fix may be far off)
_MAP_EXTENT = ("/track/reconstructed", "/track/dead_reckoning", "/gps/fix", "/currents/location")
# columns of the decoded MCAP that the recording does not keep: every chunk keeps one timeline;
# /track/local stays in the implicit frame of its entity (x east, y north, z up) rather than an
# explicit "local" coordinate frame with identity instance poses; the decoder's point colours are
# null for messages without one (which `rerun rrd verify` rejects) and the blueprint sets them
_DROPPED = frozenset({
    "message_log_time", "message_publish_time",
    "CoordinateFrame:frame", "InstancePoses3D:quaternions", "InstancePoses3D:translations",
    "GeoPoints:colors", "Points3D:colors",
})


class ViewError(Exception):
    """The input cannot be viewed (missing, unreadable, not an MCAP) or no viewer can be opened."""


class NoViewer(ViewError):
    """No viewer can be opened here (no display, or the viewer will not start); `--save` still works."""


@dataclass
class ViewResult:
    mcap: Path
    rrd: Path | None  # the file written by `save`, else None
    entities: dict[str, int] = field(default_factory=dict)  # entity -> temporal rows sent


def find_mcap(path: str | Path) -> Path:
    """The MCAP for PATH: the file itself, or a deployment folder's `replay/<name>.mcap` (else the
    only `*.mcap` in `replay/` or in the folder)."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        own = path / "replay" / f"{path.resolve().name}.mcap"
        if own.is_file():
            return own
        for folder in (path / "replay", path):
            found = sorted(folder.glob("*.mcap")) if folder.is_dir() else []
            if len(found) == 1:
                return found[0]
            if len(found) > 1:
                raise ViewError(f"{folder}: several MCAP files ({', '.join(f.name for f in found)}); name one")
        raise ViewError(f"{path}: no replay MCAP found (looked for {own})")
    raise ViewError(f"{path}: no such file or folder")


def mcap_to_recording(mcap_path: str | Path, *, save: Path | None = None, spawn: bool = True) -> ViewResult:
    """Send a deployment's replay MCAP (or its deployment folder) to Rerun with the layout.

    save: write the recording and its blueprint to this .rrd and open no viewer (works headless).
    Otherwise spawn (default) starts a viewer, or joins the one already listening on the default
    port; spawn=False streams to a viewer already running there. Raises ViewError with the path
    when the input is missing or unreadable, or when no display is available for a viewer.
    """
    import rerun as rr
    from rerun.chunk import McapReader

    mcap = find_mcap(mcap_path)
    try:
        reader = McapReader(mcap)
        info = reader.info()
    except Exception as exc:  # the reader raises plain ValueError/OSError with the cause
        raise ViewError(f"{mcap}: cannot read as MCAP ({exc})") from exc
    if save is None and spawn and not _has_display():
        raise NoViewer("no display to open the Rerun viewer on; use --save FILE.rrd and open it where there is one")

    collect = _Collector(_schema_names(info, "ScalarSample"), _schema_names(info, "DepthAveragedCurrent"))
    name = mcap.stem

    recording_id = uuid.uuid4()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if save is not None:
        save = Path(save)
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(save)
    else:
        try:
            rec.spawn() if spawn else rec.connect_grpc()
        except RuntimeError as exc:  # e.g. no `rerun` on PATH: say so instead of a traceback
            raise NoViewer(f"cannot open the Rerun viewer ({str(exc).splitlines()[0]}); --save FILE.rrd works without one") from exc
    try:
        rec.send_chunks(reader.stream().flat_map(collect.transform))
        rec.send_chunks(collect.derived_chunks())
        exaggeration = collect.depth_exaggeration()
        if exaggeration > 1:
            rec.log(TRACK_3D, rr.Transform3D(scale=[1.0, 1.0, float(exaggeration)]), static=True)
        doc = collect.deployment_markdown()
        if doc:
            name = collect.deployment.get("name") or collect.deployment.get("deployment") or name
            rec.log(DEPLOYMENT_DOC, rr.TextDocument(doc, media_type="text/markdown"), static=True)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # x east, y north, z up
        for entity, style in styles(set(collect.rows)):
            rec.log(entity, style, static=True)
        rec.send_recording_name(name)
        entities = set(collect.rows) | ({DEPLOYMENT_DOC} if doc else set())
        rec.send_blueprint(build_blueprint(entities, collect.extent()), make_active=True, make_default=True)
        rec.flush()
        if save is None:
            _cursor_to_start(f"Recording:{APPLICATION_ID}:{recording_id}", collect.time_ns[0])
    finally:
        if save is not None:
            rec.disconnect()  # closes the file: footer and manifest written
    return ViewResult(mcap=mcap, rrd=save, entities=dict(collect.rows))


def _cursor_to_start(store_id: str, start_ns: int | None) -> None:
    """A viewer that watched the data stream in follows its end; a pilot starts at the mission's
    start, paused. (A saved .rrd opens at its start by itself.) Best effort: an older viewer
    without the control API keeps its own cursor."""
    import rerun as rr

    if start_ns is None:
        return
    try:
        rr.Viewer.connect().set_time(TIMELINE, timestamp=np.datetime64(start_ns, "ns"), play_state="paused",
                                     recording=store_id)
    except Exception as exc:  # the viewer answers over gRPC; failing here must not fail the view
        print(f"gliderlog view: could not move the time cursor to the start ({exc})", file=sys.stderr)


# --- chunk transforms ------------------------------------------------------------------------------


class _Collector:
    """Transforms each decoded MCAP chunk and keeps what the derived entities need: track positions
    (to place current arrows in the local frame), the currents, sensor units, deployment metadata."""

    def __init__(self, scalar_schemas: list[str], current_schemas: list[str]):
        self.scalar_components = [f"{s}:message" for s in scalar_schemas]
        self.current_components = [f"{s}:message" for s in current_schemas]
        self.units: dict[str, str] = {}
        self.currents: list[pa.StructArray] = []
        self.geo: list[tuple[np.ndarray, np.ndarray]] = []  # (time ns, lat/lon) of /track/reconstructed
        self.local: list[tuple[np.ndarray, np.ndarray]] = []  # (time ns, x/y/z) of /track/local
        self.deployment: dict[str, str] = {}
        self.rows: dict[str, int] = {}
        self.time_ns = [None, None]  # first and last time on TIMELINE
        self.geo_box = np.array([np.inf, np.inf, -np.inf, -np.inf])  # lat, lon min; lat, lon max (map)
        self.drift_s: float | None = None

    def transform(self, chunk):
        if chunk.is_static:
            if chunk.entity_path == "/__mcap_metadata":
                self._read_metadata(chunk)
            return [chunk]
        rb = chunk.to_record_batch()
        names = set(rb.schema.names)
        out = [chunk]
        for component in self.scalar_components:
            if component in names:
                values = _flat_struct(rb.column(component))
                if len(values) and "units" in values.type.names:
                    self.units.setdefault(chunk.entity_path, values.field("units")[0].as_py())
                down = chunk.entity_path == DEPTH  # drawn as -depth: Rerun's plot axes cannot be turned over
                timeline = _has_own_time(values)
                out = chunk.apply_lenses([_scalar_lens(component, None, "value", timeline, negate=down)])
        for component in self.current_components:
            if component in names:
                values = _flat_struct(rb.column(component))
                self.currents.append(values)
                timeline = _has_own_time(values)
                out = chunk.apply_lenses([_scalar_lens(component, CURRENT_U, "u_mps", timeline),
                                          _scalar_lens(component, CURRENT_V, "v_mps", timeline)])
        out = [c2 for c in out for c2 in _one_timeline(c)]
        for c in out:
            self.rows[c.entity_path] = self.rows.get(c.entity_path, 0) + c.num_rows
            self._span_time(c)
            if c.entity_path in _MAP_EXTENT:
                t, latlon = _positions(c, "GeoPoints:positions", 2)
                self._span_geo(latlon)
                if c.entity_path == "/track/reconstructed":
                    self.geo.append((t, latlon))
            elif c.entity_path == TRACK_3D:
                self.local.append(_positions(c, "Points3D:positions", 3))
        return out

    def _span_time(self, chunk):
        rb = chunk.to_record_batch()
        if TIMELINE in rb.schema.names and chunk.num_rows:
            span = pc.min_max(rb.column(TIMELINE).cast(pa.int64()))
            lo, hi = span["min"].as_py(), span["max"].as_py()
            if lo is not None:
                self.time_ns = [lo if self.time_ns[0] is None else min(lo, self.time_ns[0]),
                                hi if self.time_ns[1] is None else max(hi, self.time_ns[1])]

    def _span_geo(self, latlon: np.ndarray):
        ok = np.isfinite(latlon).all(axis=1)
        if ok.any():
            self.geo_box[:2] = np.minimum(self.geo_box[:2], latlon[ok].min(axis=0))
            self.geo_box[2:] = np.maximum(self.geo_box[2:], latlon[ok].max(axis=0))

    def _local_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        if not self.local:
            return None
        p = np.concatenate([xyz for _, xyz in self.local])
        p = p[np.isfinite(p).all(axis=1)]
        return (p.min(axis=0), p.max(axis=0)) if len(p) else None

    def _span_m(self) -> float:
        """The deployment's horizontal span in metres: of the local track, else of the map box."""
        box = self._local_box()
        if box is not None:
            return float(np.max(box[1][:2] - box[0][:2]))
        if not np.isfinite(self.geo_box).all():
            return 0.0
        k = math.pi * EARTH_RADIUS_M / 180.0
        d_lat, d_lon = self.geo_box[2:] - self.geo_box[:2]
        return float(max(d_lat * k, d_lon * k * math.cos(math.radians(self.geo_box[[0, 2]].mean()))))

    def extent(self) -> Extent:
        """What the layout is fitted to (call after the stream and derived_chunks)."""
        box = self._local_box()
        geo = self.geo_box if np.isfinite(self.geo_box).all() else None
        return Extent(
            start_ns=self.time_ns[0], end_ns=self.time_ns[1],
            lat_deg=None if geo is None else (float(geo[0]), float(geo[2])),
            lon_deg=None if geo is None else (float(geo[1]), float(geo[3])),
            local_min_m=None if box is None else box[0], local_max_m=None if box is None else box[1],
            depth_exaggeration=self.depth_exaggeration(),
            arrow_drift_s=self.drift_s,
        )

    def _read_metadata(self, chunk):
        rb = chunk.to_record_batch()
        if "deployment" in rb.schema.names:
            for row in rb.column("deployment").to_pylist():
                for pairs in row or []:
                    self.deployment.update({p["first"]: p["second"] for p in pairs or []})

    def deployment_markdown(self) -> str:
        if not self.deployment:
            return ""
        lines = ["| field | value |", "| --- | --- |"]
        lines += [f"| {k} | {str(v).replace('|', '/')} |" for k, v in sorted(self.deployment.items())]
        return "# Deployment\n\n" + "\n".join(lines) + "\n"

    def derived_chunks(self):
        """Series names (with units), and the current arrows for the map and the 3D view."""
        import rerun as rr
        from rerun.chunk import Chunk

        chunks = []
        for entity, units in sorted(self.units.items()):
            label = ("−" if entity == DEPTH else "") + entity.rsplit("/", 1)[-1] + (f" [{units}]" if units else "")
            chunks.append(Chunk.from_columns(entity, [], rr.SeriesLines.columns(names=[label])))
        if self.currents:
            chunks.append(Chunk.from_columns(CURRENT_U, [], rr.SeriesLines.columns(names=["u east [m/s]"])))
            chunks.append(Chunk.from_columns(CURRENT_V, [], rr.SeriesLines.columns(names=["v north [m/s]"])))
            chunks += self._arrow_chunks()
        return chunks

    def depth_exaggeration(self) -> int:
        box = self._local_box()
        return 1 if box is None else nice_exaggeration(box[1] - box[0])

    def _arrow_chunks(self):
        import rerun as rr
        from rerun.chunk import Chunk

        dac = pa.concat_arrays(self.currents)
        t = _timestamp_ns(dac.field("timestamp")).to_numpy(zero_copy_only=False)
        u, v, lat, lon = (dac.field(f).to_numpy(zero_copy_only=False).astype("float64")
                          for f in ("u_mps", "v_mps", "lat_uv", "lon_uv"))
        ok = np.isfinite(u) & np.isfinite(v) & np.isfinite(lat) & np.isfinite(lon)
        if not ok.any():
            return []
        t, u, v, lat, lon = (a[ok] for a in (t, u, v, lat, lon))
        times = [rr.TimeColumn(TIMELINE, timestamp=t.astype("datetime64[ns]"))]
        self.drift_s = nice_drift_s(self._span_m())
        east, north = u * self.drift_s, v * self.drift_s

        # on the map: shaft and head as one line string per dive
        head = _arrow_head(east, north)  # (n, 3, 2) east/north offsets from the start: tip, barb, barb
        k_lat = 180.0 / (math.pi * EARTH_RADIUS_M)
        k_lon = k_lat / np.cos(np.radians(lat))
        pts = [np.zeros_like(east)[:, None].repeat(2, 1)] + [head[:, i] for i in (0, 1, 0, 2)]
        lines = np.stack([np.stack([lat + p[:, 1] * k_lat, lon + p[:, 0] * k_lon], axis=1) for p in pts], axis=1)
        self._span_geo(lines.reshape(-1, 2))  # the map shows the arrows whole
        chunks = [Chunk.from_columns(ARROWS_GEO, times, rr.GeoLineStrings.columns(line_strings=list(lines)))]
        self.rows[ARROWS_GEO] = len(t)

        # in the local frame, at the surface, when the track tells where the frame's origin is
        xy = self._local_xy(lat, lon)
        if xy is not None:
            origins = np.column_stack([xy[0], xy[1], np.zeros_like(east)])
            vectors = np.column_stack([east, north, np.zeros_like(east)])
            chunks.append(Chunk.from_columns(ARROWS_3D, times, rr.Arrows3D.columns(origins=origins, vectors=vectors)))
            self.rows[ARROWS_3D] = len(t)
        return chunks

    def _local_xy(self, lat, lon):
        """Local east/north (m) of (lat, lon): an affine fit of /track/local x, y on the
        /track/reconstructed positions of the same records (a tangent plane is affine to well
        under a metre per km over a deployment), else a spherical plane through one pair."""
        if not self.geo or not self.local:
            return None
        tg, g = (np.concatenate(a) for a in zip(*self.geo))
        tl, p = (np.concatenate(a) for a in zip(*self.local))
        _, ig, il = np.intersect1d(tg, tl, assume_unique=False, return_indices=True)
        if len(ig) == 0:
            return None
        g, p = g[ig], p[il, :2]
        design = np.column_stack([np.ones(len(g)), g[:, 0], g[:, 1]])
        coef, _, rank, _ = np.linalg.lstsq(design, p, rcond=None)
        if rank == 3:
            out = np.column_stack([np.ones(len(lat)), lat, lon]) @ coef
            return out[:, 0], out[:, 1]
        lat0, lon0 = g[0]
        k = math.pi * EARTH_RADIUS_M / 180.0
        return (p[0, 0] + (lon - lon0) * k * math.cos(math.radians(lat0)), p[0, 1] + (lat - lat0) * k)


def _schema_names(info, message: str) -> list[str]:
    """Schema names of the MCAP's channels that carry the project's `message` (gliderlog.<message>)."""
    return sorted({ch.schema.name for ch in info.channels
                   if ch.schema is not None and ch.schema.name.rsplit(".", 1)[-1] == message})


def _scalar_lens(component: str, output_entity: str | None, value: str, timeline: bool, *, negate: bool = False):
    import rerun as rr
    from rerun.chunk import DeriveLens, Selector

    lens = DeriveLens(component, output_entity=output_entity)
    if negate:
        lens = lens.to_component(rr.Scalars.descriptor_scalars(), Selector(f".{value}").pipe(pc.negate))
    else:
        lens = lens.to_scalars(value)
    if timeline:
        lens = lens.to_timeline(TIMELINE, "timestamp_ns", Selector(".timestamp").pipe(_timestamp_ns))
    return lens


def _has_own_time(messages: pa.StructArray) -> bool:
    """Whether every message carries its own `timestamp`, to be the timeline; where one lacks it the
    MCAP log time stands in (see _one_timeline), which the writer sets to the same instant."""
    return "timestamp" in messages.type.names and messages.field("timestamp").null_count == 0


def _timestamp_ns(ts: pa.Array) -> pa.Array:
    """google.protobuf.Timestamp struct (seconds, nanos) -> int64 ns since the epoch."""
    seconds = pc.cast(ts.field("seconds"), pa.int64())
    return pc.add(pc.multiply(seconds, 1_000_000_000), pc.cast(ts.field("nanos"), pa.int64()))


def _one_timeline(chunk) -> list:
    """Keep one timeline, `timestamp` (the MCAP log time renamed where a chunk has no message time),
    and drop the columns listed in _DROPPED."""
    from rerun.chunk import Chunk

    rb = chunk.to_record_batch()
    names = rb.schema.names
    if TIMELINE not in names and "message_log_time" in names:
        i = names.index("message_log_time")
        f = rb.schema.field(i)
        metadata = dict(f.metadata or {})
        metadata[b"rerun:index_name"] = TIMELINE.encode()
        rb = rb.set_column(i, f.with_name(TIMELINE).with_metadata(metadata), rb.column(i))
        names = rb.schema.names
    keep = [i for i, n in enumerate(names) if n not in _DROPPED]
    if len(keep) == len(names):
        return [chunk]
    return Chunk.from_record_batch(rb.select(keep))


def _flat_struct(column: pa.Array) -> pa.StructArray:
    """The messages of a decoded MCAP column (one list of structs per row) as one struct array."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    return pc.list_flatten(column)


def _positions(chunk, component: str, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(time ns, positions (n, width)) of a chunk with one position per row."""
    rb = chunk.to_record_batch()
    lists = rb.column(component)
    ok = pc.equal(pc.list_value_length(lists), 1).to_numpy(zero_copy_only=False)
    t = rb.column(TIMELINE).cast(pa.int64()).to_numpy(zero_copy_only=False)[ok]
    flat = pc.list_flatten(pc.filter(lists, pa.array(ok)))
    xyz = pc.list_flatten(flat).to_numpy(zero_copy_only=False).astype("float64").reshape(-1, width)
    return t, xyz


def _arrow_head(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """(n, 3, 2): the tip and the two barbs (25 % of the length, 25 deg off) of arrows from (0, 0)."""
    tip = np.stack([east, north], axis=1)
    out = [tip]
    for sign in (1.0, -1.0):
        a = math.radians(180.0 - 25.0) * sign
        c, s = math.cos(a), math.sin(a)
        back = 0.25 * np.stack([east * c - north * s, east * s + north * c], axis=1)
        out.append(tip + back)
    return np.stack(out, axis=1)


def _has_display() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True
