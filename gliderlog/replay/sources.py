"""What the replay holds, as sources that give any time window's messages on demand.

A `Source` is one topic made from a navigation table: its message times (sorted, MCAP-writable)
and the columns its encoder needs, encoded only for the windows asked for. `SensorFiles` is the
`/sensors/<name>` topics: each segment's raw files, read only for the windows that need them, a
segment from its best file holding each sensor (as `ingest.parquet.source_rank` orders them).
Both can say, without encoding anything, what a window's messages depend on (`digest`), which
is what lets an unchanged window be copied from the previous replay.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from gliderlog.ingest.narrow import open_raw
from gliderlog.ingest.parquet import footer_of, source_rank
from gliderlog.replay import messages as msg
from gliderlog.replay.mcap_bulk import WindowPart


def _hash_column(h, column) -> None:
    if isinstance(column, np.ndarray):
        if column.dtype == object:
            for item in column.tolist():
                h.update(len(item).to_bytes(8, "little") + item)
        else:
            h.update(str(column.dtype).encode() + repr(column.shape).encode())
            h.update(np.ascontiguousarray(column).view(np.uint8).reshape(-1).data)
    else:
        h.update(repr(column).encode())


@dataclass
class Source:
    """A topic of ``encode(time_ns, *columns, **options)`` messages; a column is an array with
    one row per message or a value for all of them. Messages whose time MCAP cannot hold (before
    1970: log times are unsigned) are left out with their rows, so one bad value never costs the
    deployment its replay. Sequence numbers are the message's index among those kept."""

    topic: str
    descriptor: object
    time_ns: np.ndarray
    encode: Callable
    columns: tuple = ()
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        t = np.asarray(self.time_ns, "int64")
        n = len(t)
        ok = t >= 0
        cols = tuple(c[ok] if isinstance(c, np.ndarray) and c.shape[:1] == (n,) else c for c in self.columns)
        t = t[ok]
        order = np.argsort(t, kind="stable") if len(t) > 1 and np.any(t[1:] < t[:-1]) else None
        if order is not None:
            t = t[order]
            cols = tuple(c[order] if isinstance(c, np.ndarray) and c.shape[:1] == (len(order),) else c for c in cols)
        self.sequence = np.arange(len(t), dtype=np.int64) if order is None else order.astype(np.int64)
        self._in_order = order is None
        self.time_ns, self.columns = t, cols
        self._rows = len(t)

    def __len__(self) -> int:
        return self._rows

    def span(self, lo: float, hi: float) -> slice:
        """The messages with lo <= time < hi."""
        return slice(int(np.searchsorted(self.time_ns, lo, "left")), int(np.searchsorted(self.time_ns, hi, "left")))

    def _cols(self, sl: slice) -> tuple:
        return tuple(c[sl] if isinstance(c, np.ndarray) and c.shape[:1] == (self._rows,) else c for c in self.columns)

    def digest(self, h, sl: slice) -> None:
        h.update(f"{self.topic}|{sl.start}|{sl.stop}|{sorted(self.options.items())}".encode())
        _hash_column(h, self.time_ns[sl])
        if not self._in_order:
            _hash_column(h, self.sequence[sl])
        for c in self._cols(sl):
            _hash_column(h, c)

    def part(self, channel: int, sl: slice) -> WindowPart | None:
        if sl.stop <= sl.start:
            return None
        t = self.time_ns[sl]
        payload, offsets = self.encode(t, *self._cols(sl), **self.options)
        return WindowPart(channel, t, payload, offsets, self.sequence[sl])


def _in_degrees(values: np.ndarray, units: str) -> tuple[np.ndarray, str]:
    """Degrees for angles logged in radians (pitch, roll, heading): outputs speak degrees."""
    if units.strip().lower() in ("rad", "radian", "radians"):
        return np.degrees(values), "deg"
    return values, units


@dataclass(frozen=True)
class RawFile:
    """What the replay needs to know of one raw file, from its footer (or the previous replay's index)."""

    name: str
    sha256: str
    segment: str
    rank: int
    t_min_ns: int
    t_max_ns: int
    units: dict  # replay sensor stored in this file -> its units
    columns: dict = field(default_factory=dict)  # replay sensor -> the column holding it, where not its name

    def as_json(self) -> list:
        return [self.sha256, self.segment, self.rank, self.t_min_ns, self.t_max_ns, self.units,
                *([self.columns] if self.columns else [])]

    @classmethod
    def from_json(cls, name: str, row: list) -> "RawFile":
        return cls(name, row[0], row[1], int(row[2]), int(row[3]), int(row[4]), dict(row[5]),
                   dict(row[6]) if len(row) > 6 else {})

    def column(self, sensor: str) -> str:
        return self.columns.get(sensor, sensor)


def read_raw_file(path: Path, sensors: list[str], narrow: dict[str, Path] | None = None) -> RawFile:
    """From the raw file's footer (its companion's, in `narrow`, where that has every sensor)."""
    source = open_raw(path, narrow, ["time", *sensors])
    meta, schema = source.metadata, source.schema_arrow
    foot = footer_of(schema)
    names = set(schema.names)
    listed = {s[0]: s[1] for s in json.loads(foot.get("gliderlog.sensors", "[]"))}
    t_lo, t_hi = -(1 << 62), 1 << 62  # without statistics: anywhere
    i = schema.get_field_index("time")
    lows, highs = [], []
    for g in range(meta.num_row_groups):
        st = meta.row_group(g).column(i).statistics if i >= 0 else None
        if st is None or not st.has_min_max or st.physical_type != "INT64":
            lows = highs = None
            break
        lows.append(st.min_raw), highs.append(st.max_raw)  # int64 ns since the epoch, exact
    if lows:
        t_lo, t_hi = int(min(lows)), int(max(highs))
    column_of = {n: n for n in sensors if n in names}
    mapping = json.loads(foot.get("gliderlog.sensor_of_column", "{}"))
    if mapping:  # a mapped CSV export: its own column names stand for the sensors (lat/lon: decimal, not NMEA)
        column_of = {sensor: c for c, sensor in mapping.items() if c in names and sensor in sensors}
    return RawFile(path.name, foot.get("gliderlog.source_sha256", ""), foot.get("gliderlog.segment", ""),
                   source_rank(path, foot), t_lo, t_hi, {n: listed.get(c, "") for n, c in column_of.items()},
                   {n: c for n, c in column_of.items() if c != n})


class SensorFiles:
    """The `/sensors/<name>` topics of a deployment's raw files, a window at a time.

    Per segment, each sensor comes from the best-ranked file storing it; a window holds the
    updates (finite values) with lo <= time < hi of the segments whose files reach into it, in
    time order, ties in segment order (segments ordered by their first raw file's name)."""

    def __init__(self, raw: Path, sensors: list[str], files: list[RawFile], narrow: dict[str, Path] | None = None):
        self.raw, self.sensors, self.narrow = raw, list(sensors), narrow
        by_segment: dict[str, list[RawFile]] = {}
        for f in sorted(files, key=lambda f: f.name):
            by_segment.setdefault(f.segment, []).append(f)
        self.segments = [sorted(fs, key=lambda f: f.rank) for fs in by_segment.values()]  # stable: name within a rank
        self.present = [s for s in self.sensors if any(s in f.units for fs in self.segments for f in fs)]
        self.lo = np.array([min(f.t_min_ns for f in fs) for fs in self.segments], np.int64)
        self.hi = np.array([max(f.t_max_ns for f in fs) for fs in self.segments], np.int64)
        self._cache: dict[int, dict[str, tuple[np.ndarray, np.ndarray, str]]] = {}

    def overlapping(self, lo: float, hi: float) -> list[int]:
        return [int(i) for i in np.flatnonzero((self.hi >= lo) & (self.lo < hi))]

    def digest(self, h, lo: float, hi: float) -> None:
        for i in self.overlapping(lo, hi):
            h.update(json.dumps([[f.name, f.sha256, f.rank] for f in self.segments[i]]).encode())

    def _samples(self, i: int) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
        """Segment i's updates per sensor: (time_ns, value, units), values in degrees where logged in radians."""
        if i in self._cache:
            return self._cache[i]
        out, todo = {}, set(self.present)
        for f in self.segments[i]:
            have = [n for n in self.present if n in todo and n in f.units]
            if not have:
                continue
            table = open_raw(self.raw / f.name, self.narrow, ["time", *self.sensors]).read(
                columns=["time", *{f.column(n) for n in have}], use_threads=False)
            t = table.column("time").cast("int64").to_numpy(zero_copy_only=False)
            for name in have:
                v = table.column(f.column(name)).to_numpy(zero_copy_only=False).astype("float64")
                ok = np.isfinite(v) & (t >= 0)
                values, units = _in_degrees(v[ok], f.units[name])
                out[name] = (t[ok], values, units)
            todo -= set(have)
            if not todo:
                break
        self._cache[i] = out
        return out

    def forget_before(self, lo: float) -> None:
        """Drop the segments that end before lo: windows come in time order, memory stays a window's."""
        for i in [i for i in self._cache if self.hi[i] < lo]:
            del self._cache[i]

    def parts(self, lo: float, hi: float, channel_of: dict[str, int], seq_start: dict[str, int]) -> list[WindowPart]:
        segs = [self._samples(i) for i in self.overlapping(lo, hi)]
        parts = []
        for name in self.present:
            pieces = [s[name] for s in segs if name in s]
            if not pieces:
                continue
            t = np.concatenate([p[0] for p in pieces])
            keep = (t >= lo) & (t < hi)
            t = t[keep]
            if not len(t):
                continue
            v = np.concatenate([p[1] for p in pieces])[keep]
            names = sorted({p[2] for p in pieces})
            units = np.concatenate([np.full(len(p[0]), names.index(p[2])) for p in pieces])[keep] if len(names) > 1 else None
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
            payloads, offsets = [], [np.zeros(1, np.int64)]
            # each run of one units string encoded at once (one run in all but odd deployments)
            runs = [0, len(t)] if units is None else np.flatnonzero(np.r_[True, units[order][1:] != units[order][:-1], True])
            for a, b in zip(runs[:-1], runs[1:]):
                payload, off = msg.scalar_samples(t[a:b], v[a:b], names[0] if units is None else names[units[order][a]])
                offsets.append(off[1:] + sum(len(p) for p in payloads))
                payloads.append(payload)
            payload = payloads[0] if len(payloads) == 1 else np.concatenate(payloads)
            seq = np.arange(seq_start[name], seq_start[name] + len(t), dtype=np.int64)
            parts.append(WindowPart(channel_of[name], t, payload, np.concatenate(offsets), seq))
        return parts


def new_hash():
    return hashlib.blake2b(digest_size=16)
