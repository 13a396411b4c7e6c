"""The recording `gliderlog view` sends: an MCAP's decoded messages as Rerun columns, and the
entities derived from them (series names, current arrows), with the extent the layout is fitted to.

`RecordingBuilder.send_messages` sends each batch of a channel's messages with `rr.send_columns`,
as the archetype Rerun's own MCAP loader makes of its type (decode_topics), and
`send_mcap_records` what that loader records besides (channels, schemas, statistics, metadata),
so that the recording is the one the loader made, without its per-message decoding.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gliderlog.nav.geodesy import EARTH_RADIUS_M
from gliderlog.replay import decode_topics as topics
from gliderlog.replay.decode_topics import kind_of
from gliderlog.replay.layout import (
    ARROWS_3D,
    ARROWS_GEO,
    CURRENT_U,
    CURRENT_V,
    DEPTH,
    TIMELINE,
    TRACK_3D,
    Extent,
    nice_drift_s,
    nice_exaggeration,
)
from gliderlog.replay.mcap_read import batches

__all__ = ["RecordingBuilder"]

# what the map is fitted to: the tracks, the valid fixes and the currents (a rejected fix may be far off)
_MAP_EXTENT = ("/track/reconstructed", "/track/dead_reckoning", "/gps/fix", "/currents/location")


def _times(t_ns: np.ndarray):
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, timestamp=t_ns.astype("datetime64[ns]"))]


class RecordingBuilder:
    """Sends each batch of decoded messages to the recording as columns and keeps what the derived
    entities need: track positions (to place current arrows in the local frame), the currents,
    sensor units, the time span and the map's box."""

    def __init__(self, rec):
        self.rec = rec
        self.units: dict[str, str] = {}
        self.currents: list[dict[str, np.ndarray]] = []
        self.geo: list[tuple[np.ndarray, np.ndarray]] = []  # (time ns, lat/lon) of /track/reconstructed
        self.local: list[tuple[np.ndarray, np.ndarray]] = []  # (time ns, x/y/z) of /track/local
        self.deployment: dict[str, str] = {}
        self.rows: dict[str, int] = {}
        self.time_ns = [None, None]  # first and last time on TIMELINE
        self.geo_box = np.array([np.inf, np.inf, -np.inf, -np.inf])  # lat, lon min; lat, lon max (map)
        self.local_box = np.array([[np.inf] * 3, [-np.inf] * 3])  # x, y, z min; max (3D view)
        self.drift_s: float | None = None
        self.lon_ref: float | None = None  # the first longitude drawn; the map's are kept next to it

    def send_messages(self, mcap: Path, summary) -> None:
        """Every message of a channel whose schema is drawn (decode_topics.KINDS), batch by batch:
        memory holds a batch of chunks and the track positions, never the whole file's messages."""
        kinds = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            kind = kind_of(schema.name) if schema is not None and schema.encoding == "protobuf" else None
            if kind is not None and ch.message_encoding == "protobuf":
                kinds[cid] = (ch.topic, kind)
        for batch in batches(mcap, summary):
            for cid, (start, end, log_ns) in sorted(batch.channels.items()):
                if cid in kinds and len(start):
                    topic, kind = kinds[cid]
                    getattr(self, f"_send_{kind}")(topic, batch.buf, start, end, log_ns)

    def _send(self, entity: str, t_ns: np.ndarray, columns) -> None:
        import rerun as rr

        rr.send_columns(entity, indexes=_times(t_ns), columns=columns, recording=self.rec)
        self.rows[entity] = self.rows.get(entity, 0) + len(t_ns)
        lo, hi = int(t_ns.min()), int(t_ns.max())
        self.time_ns = [lo if self.time_ns[0] is None else min(lo, self.time_ns[0]),
                        hi if self.time_ns[1] is None else max(hi, self.time_ns[1])]

    def _send_fix(self, topic, buf, start, end, log_ns):
        import rerun as rr

        t, latlon = topics.location_fixes(buf, start, end, log_ns)
        latlon[:, 1] = self._near_lon(latlon[:, 1])
        self._send(topic, t, rr.GeoPoints.columns(positions=latlon))
        if topic in _MAP_EXTENT:
            self._span_geo(latlon)
        if topic == "/track/reconstructed":
            self.geo.append((t, latlon))

    def _send_cloud(self, topic, buf, start, end, log_ns):
        import rerun as rr

        t, xyz, counts = topics.point_clouds(buf, start, end, log_ns)
        columns = rr.Points3D.columns(positions=xyz)
        self._send(topic, t, columns if (counts == 1).all() else columns.partition(lengths=counts))
        if topic == TRACK_3D:
            one = counts == 1  # the track is one point per record; the arrows' frame is fitted on those
            p = xyz[np.repeat(one, counts)].astype("float64")
            self.local.append((t[one], p))
            p = p[np.isfinite(p).all(axis=1)]
            if len(p):
                self.local_box = np.stack([np.minimum(self.local_box[0], p.min(axis=0)), np.maximum(self.local_box[1], p.max(axis=0))])

    def _send_scalar(self, topic, buf, start, end, log_ns):
        import rerun as rr

        t, value, units = topics.scalar_samples(buf, start, end, log_ns)
        if units is not None:
            self.units.setdefault(topic, units)
        down = topic == DEPTH  # drawn as -depth: Rerun's plot axes cannot be turned over
        self._send(topic, t, rr.Scalars.columns(scalars=-value if down else value))

    def _send_current(self, topic, buf, start, end, log_ns):
        import rerun as rr

        c = topics.currents(buf, start, end, log_ns)
        self.currents.append(c)
        self._send(CURRENT_U, c["time_ns"], rr.Scalars.columns(scalars=c["u_mps"]))
        self._send(CURRENT_V, c["time_ns"], rr.Scalars.columns(scalars=c["v_mps"]))

    def _send_log(self, topic, buf, start, end, log_ns):
        import rerun as rr

        t, text, level = topics.logs(buf, start, end, log_ns)
        self._send(topic, t, rr.TextLog.columns(text=text, level=level))

    def _send_transform(self, topic, buf, start, end, log_ns):
        import rerun as rr

        f = topics.frame_transforms(buf, start, end, log_ns)
        self._send(topic, f["time_ns"], rr.Transform3D.columns(
            translation=f["translation"], quaternion=f["quaternion"], child_frame=f["child_frame"],
            parent_frame=f["parent_frame"]))

    def send_mcap_records(self, summary, metadata: dict[str, dict]) -> None:
        """What Rerun's own MCAP loader records besides the messages, as it records them: each
        topic's channel and schema on its entity, the file's statistics and metadata records."""
        import pyarrow as pa
        import rerun as rr

        for cid, ch in sorted(summary.channels.items()):
            parts = [rr.McapChannel(id=cid, topic=ch.topic, message_encoding=ch.message_encoding, metadata=dict(ch.metadata))]
            schema = summary.schemas.get(ch.schema_id)
            if schema is not None:
                parts.append(rr.McapSchema(id=schema.id, name=schema.name, encoding=schema.encoding, data=schema.data))
            self.rec.log(ch.topic, *parts, static=True)
        st = summary.statistics
        if st is not None:
            counts = pa.array([[{"channel_id": k, "message_count": v} for k, v in sorted(st.channel_message_counts.items())]],
                              pa.list_(pa.field("item", pa.struct([pa.field("channel_id", pa.uint16(), False),
                                                                   pa.field("message_count", pa.uint64(), False)]), False)))
            self.rec.log("/__mcap_properties", rr.archetypes.RecordingInfo(start_time=st.message_start_time), static=True)
            self.rec.log("/__mcap_properties", rr.McapStatistics(
                message_count=st.message_count, schema_count=st.schema_count, channel_count=st.channel_count,
                attachment_count=st.attachment_count, metadata_count=st.metadata_count, chunk_count=st.chunk_count,
                message_start_time=st.message_start_time, message_end_time=st.message_end_time),
                [_component("rerun.archetypes.McapStatistics", "McapStatistics:channel_message_counts",
                            "rerun.components.ChannelMessageCounts", counts)], static=True)
        pair = pa.struct([pa.field("first", pa.string(), False), pa.field("second", pa.string(), False)])
        self.rec.log("/__mcap_metadata", [
            _component("McapMetadata", name, "rerun.components.KeyValuePairs",
                       pa.array([[{"first": k, "second": v} for k, v in values.items()]], pa.list_(pa.field("item", pair, False))))
            for name, values in metadata.items()], static=True)

    def _near_lon(self, lon: np.ndarray) -> np.ndarray:
        """Longitudes moved by a turn to within 180 deg of the first one drawn: a track over the
        antimeridian (179.9 and -179.9 deg east) is then one short line on the map, which the
        viewer centres on it; wrapped, its box was the whole world and the view empty."""
        if self.lon_ref is None:
            seen = lon[np.isfinite(lon)]
            if not len(seen):
                return lon
            self.lon_ref = float(seen[0])
        lon = np.array(lon, "float64")
        lon[lon - self.lon_ref > 180.0] -= 360.0
        lon[lon - self.lon_ref < -180.0] += 360.0
        return lon

    def _span_geo(self, latlon: np.ndarray):
        ok = np.isfinite(latlon).all(axis=1)
        if ok.any():
            self.geo_box[:2] = np.minimum(self.geo_box[:2], latlon[ok].min(axis=0))
            self.geo_box[2:] = np.maximum(self.geo_box[2:], latlon[ok].max(axis=0))

    def _local_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        return (self.local_box[0], self.local_box[1]) if np.isfinite(self.local_box).all() else None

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

    def deployment_markdown(self) -> str:
        if not self.deployment:
            return ""
        lines = ["| field | value |", "| --- | --- |"]
        lines += [f"| {k} | {str(v).replace('|', '/')} |" for k, v in sorted(self.deployment.items())]
        return "# Deployment\n\n" + "\n".join(lines) + "\n"

    def send_derived(self) -> None:
        """Series names (with units), and the current arrows for the map and the 3D view (call
        after send_messages)."""
        import rerun as rr

        names = {entity: ("−" if entity == DEPTH else "") + entity.rsplit("/", 1)[-1] + (f" [{units}]" if units else "")
                 for entity, units in self.units.items()}
        if self.currents:
            names.update({CURRENT_U: "u east [m/s]", CURRENT_V: "v north [m/s]"})
        for entity, label in sorted(names.items()):
            self.rec.log(entity, rr.SeriesLines(names=[label]), static=True)
        if self.currents:
            self._send_arrows()

    def depth_exaggeration(self) -> int:
        box = self._local_box()
        return 1 if box is None else nice_exaggeration(box[1] - box[0])

    def _send_arrows(self) -> None:
        import rerun as rr

        t, u, v, lat, lon = (np.concatenate([c[f] for c in self.currents])
                             for f in ("time_ns", "u_mps", "v_mps", "lat_uv", "lon_uv"))
        ok = np.isfinite(u) & np.isfinite(v) & np.isfinite(lat) & np.isfinite(lon)
        if not ok.any():
            return
        t, u, v, lat, lon = (a[ok] for a in (t, u, v, lat, lon))
        lon = self._near_lon(lon)
        self.drift_s = nice_drift_s(self._span_m())
        east, north = u * self.drift_s, v * self.drift_s

        # on the map: shaft and head as one line string per dive
        head = _arrow_head(east, north)  # (n, 3, 2) east/north offsets from the start: tip, barb, barb
        k_lat = 180.0 / (math.pi * EARTH_RADIUS_M)
        k_lon = k_lat / np.cos(np.radians(lat))
        pts = [np.zeros_like(east)[:, None].repeat(2, 1)] + [head[:, i] for i in (0, 1, 0, 2)]
        lines = np.stack([np.stack([lat + p[:, 1] * k_lat, lon + p[:, 0] * k_lon], axis=1) for p in pts], axis=1)
        self._span_geo(lines.reshape(-1, 2))  # the map shows the arrows whole
        self._send(ARROWS_GEO, t, rr.GeoLineStrings.columns(line_strings=list(lines)))

        # in the local frame, at the surface, when the track tells where the frame's origin is
        xy = self._local_xy(lat, lon)
        if xy is not None:
            origins = np.column_stack([xy[0], xy[1], np.zeros_like(east)])
            vectors = np.column_stack([east, north, np.zeros_like(east)])
            self._send(ARROWS_3D, t, rr.Arrows3D.columns(origins=origins, vectors=vectors))

    def _local_xy(self, lat, lon):
        """Local east/north (m) of (lat, lon): an affine fit of /track/local x, y on the
        /track/reconstructed positions of the same records (a tangent plane is affine to well
        under a metre per km over a deployment), else a spherical plane through one pair."""
        if not self.geo or not self.local:
            return None
        tg, g = (np.concatenate(a) for a in zip(*self.geo))
        tl, p = (np.concatenate(a) for a in zip(*self.local))
        if len(tg) == len(tl) and np.array_equal(tg, tl) and (np.diff(tg) > 0).all():
            p = p[:, :2]  # one position of each per record (the replay's tracks): no sort to pair them
        else:
            _, ig, il = np.intersect1d(tg, tl, assume_unique=False, return_indices=True)
            if len(ig) == 0:
                return None
            g, p = g[ig], p[il, :2]
        placed = np.isfinite(g).all(axis=1) & np.isfinite(p).all(axis=1)  # records navigation left unplaced: none
        g, p = g[placed], p[placed]
        if len(g) == 0:
            return None
        design = np.column_stack([np.ones(len(g)), g[:, 0], g[:, 1]])
        coef, _, rank, _ = np.linalg.lstsq(design, p, rcond=None)
        if rank == 3:
            out = np.column_stack([np.ones(len(lat)), lat, lon]) @ coef
            return out[:, 0], out[:, 1]
        lat0, lon0 = g[0]
        k = math.pi * EARTH_RADIUS_M / 180.0
        return (p[0, 0] + (lon - lon0) * k * math.cos(math.radians(lat0)), p[0, 1] + (lat - lat0) * k)


class _Arrow:
    def __init__(self, array):
        self.array = array

    def as_arrow_array(self):
        return self.array


def _component(archetype: str, component: str, component_type: str, array):
    """A component from an Arrow array, for the loader's records that have no Python batch type."""
    import rerun as rr

    return rr.DescribedComponentBatch(_Arrow(array), rr.ComponentDescriptor(component, archetype=archetype,
                                                                            component_type=component_type))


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
