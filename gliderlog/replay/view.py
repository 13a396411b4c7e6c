"""A deployment's replay MCAP in the Rerun viewer, with a ready layout.

`mcap_to_recording` reads `OUT/<deployment>/replay/<deployment>.mcap` with Rerun's own MCAP reader
(`rerun.chunk.McapReader`), which already turns the foxglove messages into archetypes
(LocationFix -> GeoPoints, PointCloud -> Points3D, Log -> TextLog). The project's own messages
arrive as one struct column per topic; lenses turn them into archetypes chunk by chunk, never row
by row:

* `/sensors/<name>` (gliderlog.ScalarSample) -> Scalars at `/sensors/<name>`, named with its units;
* `/currents/dac` (gliderlog.DepthAveragedCurrent) -> Scalars at `/currents/dac/u` and
  `/currents/dac/v`, Arrows3D at `/currents/arrows` (local east/north frame, at the surface) and
  GeoLineStrings at `/currents/arrows_geo` (the same arrows on the map). An arrow is the drift the
  current would cause in `CURRENT_ARROW_S` seconds.

Everything is put on one timeline, `timestamp` (UTC, the message's own time; the MCAP log and
publish times are dropped), and sent with a blueprint: map, 3D track, time series, events.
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

__all__ = ["CURRENT_ARROW_S", "TIMELINE", "ViewError", "ViewResult", "build_blueprint", "find_mcap", "mcap_to_recording"]

APPLICATION_ID = "gliderlog"
TIMELINE = "timestamp"
CURRENT_ARROW_S = 3600.0  # an arrow is one hour of drift: 0.1 m/s -> 360 m
_R_EARTH_M = 6371000.0

# MCAP topics, as written by gliderlog.replay.mcap_bulk, and the entities this module adds
MAP_ENTITIES = {  # entity: (colour, radius in UI points)
    "/track/reconstructed": ((31, 119, 180), 2.0),
    "/track/dead_reckoning": ((150, 150, 150), 1.5),
    "/gps/fix": ((44, 160, 44), 4.0),
    "/gps/rejected": ((214, 39, 40), 4.0),
    "/currents/location": ((148, 103, 189), 3.0),
}
TRACK_3D = "/track/local"
CURRENT_U, CURRENT_V = "/currents/dac/u", "/currents/dac/v"
ARROWS_3D, ARROWS_GEO = "/currents/arrows", "/currents/arrows_geo"
EVENTS = "/events"
DEPLOYMENT_DOC = "/deployment"
ARROW_COLOUR = (148, 103, 189)
SERIES = (  # (view name, entities) of the time-series column, top to bottom
    ("depth", ("/sensors/m_depth",)),
    ("pitch / roll", ("/sensors/m_pitch", "/sensors/m_roll")),
    ("heading", ("/sensors/m_heading",)),
    ("speed", ("/sensors/m_speed",)),
    ("current (u east, v north)", (CURRENT_U, CURRENT_V)),
)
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
        raise ViewError("no display to open the Rerun viewer on; use --save FILE.rrd and open it where there is one")

    collect = _Collector(_schema_names(info, "ScalarSample"), _schema_names(info, "DepthAveragedCurrent"))
    name = mcap.stem

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    if save is not None:
        save = Path(save)
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(save)
    elif spawn:
        rec.spawn()
    else:
        rec.connect_grpc()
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
        rec.send_recording_name(name)
        entities = set(collect.rows) | ({DEPLOYMENT_DOC} if doc else set())
        rec.send_blueprint(build_blueprint(entities, depth_exaggeration=exaggeration), make_active=True, make_default=True)
        rec.flush()
    finally:
        if save is not None:
            rec.disconnect()  # closes the file: footer and manifest written
    return ViewResult(mcap=mcap, rrd=save, entities=dict(collect.rows))


def build_blueprint(entities: set[str], *, depth_exaggeration: int = 1):
    """The layout for a recording with these entities (views without data are left out):
    map and 3D track side by side over events/deployment tabs, time series down the right.
    depth_exaggeration only names the 3D view (the scale itself is a Transform3D on the track)."""
    import rerun as rr
    import rerun.blueprint as rrb

    up_to_cursor = rrb.VisibleTimeRanges(
        timeline=TIMELINE, start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.cursor_relative()
    )
    left = []
    geo = [e for e in [*MAP_ENTITIES, ARROWS_GEO] if e in entities]
    if geo:
        overrides = {e: [rr.GeoPoints.from_fields(colors=[c], radii=rr.Radius.ui_points(r)), up_to_cursor]
                     for e, (c, r) in MAP_ENTITIES.items() if e in geo}
        if ARROWS_GEO in entities:
            overrides[ARROWS_GEO] = [rr.GeoLineStrings.from_fields(colors=[ARROW_COLOUR], radii=rr.Radius.ui_points(1.5)),
                                     up_to_cursor]
        left.append(rrb.MapView(name="map", origin="/", contents=geo, overrides=overrides))
    if TRACK_3D in entities:
        contents = [TRACK_3D] + ([ARROWS_3D] if ARROWS_3D in entities else [])
        overrides = {TRACK_3D: rr.Points3D.from_fields(colors=[(31, 119, 180)], radii=rr.Radius.ui_points(1.5))}
        if ARROWS_3D in entities:
            overrides[ARROWS_3D] = rr.Arrows3D.from_fields(colors=[ARROW_COLOUR])
        title = "track: east, north, depth" + (f" (depth ×{depth_exaggeration})" if depth_exaggeration > 1 else "")
        left.append(rrb.Spatial3DView(name=title, origin="/", contents=contents,
                                      overrides=overrides, time_ranges=up_to_cursor))

    tabs = []
    if EVENTS in entities:
        tabs.append(rrb.TextLogView(name="events", origin=EVENTS))
    if DEPLOYMENT_DOC in entities:
        tabs.append(rrb.TextDocumentView(name="deployment", origin=DEPLOYMENT_DOC))
    parts = ([rrb.Horizontal(*left)] if left else []) + ([rrb.Tabs(*tabs)] if tabs else [])
    left_column = rrb.Vertical(*parts, row_shares=[3, 1] if len(parts) == 2 else None)

    series = []
    for view_name, members in SERIES:
        present = [e for e in members if e in entities]
        if present:
            series.append(rrb.TimeSeriesView(name=view_name, origin="/", contents=present))
    layout = rrb.Horizontal(left_column, rrb.Vertical(*series), column_shares=[3, 2]) if series else left_column
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(timeline=TIMELINE, play_state="following"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )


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
                out = _apply(chunk, lambda timeline: [_scalar_lens(component, None, "value", timeline)])
        for component in self.current_components:
            if component in names:
                self.currents.append(_flat_struct(rb.column(component)))
                out = _apply(chunk, lambda timeline: [_scalar_lens(component, CURRENT_U, "u_mps", timeline),
                                                      _scalar_lens(component, CURRENT_V, "v_mps", timeline)])
        out = [c2 for c in out for c2 in _one_timeline(c)]
        for c in out:
            self.rows[c.entity_path] = self.rows.get(c.entity_path, 0) + c.num_rows
            if c.entity_path == "/track/reconstructed":
                self.geo.append(_positions(c, "GeoPoints:positions", 2))
            elif c.entity_path == TRACK_3D:
                self.local.append(_positions(c, "Points3D:positions", 3))
        return out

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
            label = entity.rsplit("/", 1)[-1] + (f" [{units}]" if units else "")
            chunks.append(Chunk.from_columns(entity, [], rr.SeriesLines.columns(names=[label])))
        if self.currents:
            chunks.append(Chunk.from_columns(CURRENT_U, [], rr.SeriesLines.columns(names=["u east [m/s]"])))
            chunks.append(Chunk.from_columns(CURRENT_V, [], rr.SeriesLines.columns(names=["v north [m/s]"])))
            chunks += self._arrow_chunks()
        return chunks

    def depth_exaggeration(self) -> int:
        """A 1-2-5 vertical scale for the 3D view that makes the depth range about a quarter of the
        horizontal extent (a glider goes kilometres for every hundred metres of depth), at least 1."""
        if not self.local:
            return 1
        p = np.concatenate([xyz for _, xyz in self.local])
        p = p[np.isfinite(p).all(axis=1)]
        if len(p) < 2:
            return 1
        span = np.ptp(p, axis=0)
        horizontal, vertical = max(span[0], span[1]), span[2]
        if vertical <= 0 or horizontal <= 4 * vertical:
            return 1
        want = horizontal / (4 * vertical)
        nice = [m * 10**e for e in range(0, 6) for m in (1, 2, 5)]
        return int(max(n for n in nice if n <= want))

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
        east, north = u * CURRENT_ARROW_S, v * CURRENT_ARROW_S

        # on the map: shaft and head as one line string per dive
        head = _arrow_head(east, north)  # (n, 3, 2) east/north offsets from the start: tip, barb, barb
        k_lat = 180.0 / (math.pi * _R_EARTH_M)
        k_lon = k_lat / np.cos(np.radians(lat))
        pts = [np.zeros_like(east)[:, None].repeat(2, 1)] + [head[:, i] for i in (0, 1, 0, 2)]
        lines = np.stack([np.stack([lat + p[:, 1] * k_lat, lon + p[:, 0] * k_lon], axis=1) for p in pts], axis=1)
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
        k = math.pi * _R_EARTH_M / 180.0
        return (p[0, 0] + (lon - lon0) * k * math.cos(math.radians(lat0)), p[0, 1] + (lat - lat0) * k)


def _schema_names(info, message: str) -> list[str]:
    """Schema names of the MCAP's channels that carry the project's `message` (gliderlog.<message>)."""
    return sorted({ch.schema.name for ch in info.channels
                   if ch.schema is not None and ch.schema.name.rsplit(".", 1)[-1] == message})


def _scalar_lens(component: str, output_entity: str | None, value: str, timeline: bool):
    from rerun.chunk import DeriveLens, Selector

    lens = DeriveLens(component, output_entity=output_entity).to_scalars(value)
    if timeline:
        lens = lens.to_timeline(TIMELINE, "timestamp_ns", Selector(".timestamp").pipe(_timestamp_ns))
    return lens


def _apply(chunk, lenses_for):
    """The lenses on the chunk, with the message's own `timestamp` as the timeline; if that field is
    unusable (unset in some message) the MCAP log time stands in for it (see _one_timeline)."""
    try:
        return chunk.apply_lenses(lenses_for(True))
    except Exception:
        return chunk.apply_lenses(lenses_for(False))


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
