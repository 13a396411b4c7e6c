"""Write an MCAP file from whole topics of already-encoded messages, vectorised.

The `mcap` library's Writer takes one message per Python call (and builds each Message record
through a BytesIO); a mission's millions of messages need the bulk path instead. This module
assembles the data section itself, with numpy:

* every topic's messages are merged into one stable time order (``argsort(kind="stable")``);
* Message records (opcode, record length, channel id, sequence, log_time, publish_time =
  log_time, data) are laid out back to back (`mcap_records.message_records`: the 31-byte headers
  from a packed structured array, the payload bytes copied into place through stride-1 ``|V<k>``
  views, one fancy-index copy per topic and payload length);
* records are cut into chunks of about `chunk_bytes` at record boundaries, each chunk is
  zstd-compressed (on worker threads: zstandard and zlib.crc32 release the GIL), followed by
  its per-channel Message Index records (`mcap_records.message_indexes`, from the same arrays);
* the non-bulk records (Header, Schema, Channel, Metadata, Chunk Index, Statistics, Metadata
  Index, Summary Offset, Footer) are the `mcap` library's record classes.

The file has a summary (schemas, channels, statistics with per-channel counts, chunk indexes,
metadata indexes, summary offsets) and CRCs (per chunk, the data section, the summary). It is
written to a temporary name beside `path` and renamed into place.

`BulkWriter` writes a file window by window (a window: the messages of a time span, all topics;
no chunk spans two windows), so memory holds one window, and a window can be copied, still
compressed, from an earlier file (`copy_window`: the kernel copies the bytes, the data section's
CRC is combined from the window's own without reading them, `crc32.crc32_combine`). `write_mcap` is one window.
"""

from __future__ import annotations

import dataclasses
import os
import struct
import threading
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

from gliderlog import __version__
from gliderlog.atomic import temp_path_beside
from gliderlog.replay.crc32 import crc32_combine
from gliderlog.replay.mcap_records import RECORD_HEADER_BYTES, as_bytes_array, message_indexes, message_records

__all__ = ["TopicMessages", "write_mcap", "file_descriptor_set", "MCAPWriteSummary", "BulkWriter", "ChannelSpec",
           "WindowPart", "WindowWritten"]

#: bytes of message records assembled at once (then cut into chunks and compressed)
_BATCH_BYTES = 32 << 20


def file_descriptor_set(message_descriptor) -> bytes:
    """A serialised FileDescriptorSet of the message's .proto file and all its dependencies
    (dependencies first, each once), as MCAP's protobuf schema encoding requires."""
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(file_descriptor) -> None:
        if file_descriptor.name in seen:
            return
        seen.add(file_descriptor.name)
        for dep in file_descriptor.dependencies:
            add(dep)
        file_descriptor.CopyToProto(fds.file.add())

    add(message_descriptor.file)
    return fds.SerializeToString()


@dataclass(frozen=True, kw_only=True)
class TopicMessages:
    """All the messages of one topic: ``payload[offsets[i]:offsets[i+1]]`` is message i,
    logged (and published) at ``log_time_ns[i]``. Topics sharing a schema (same name, encoding
    and data) share one Schema record."""

    topic: str
    schema_name: str
    schema_encoding: str = "protobuf"
    schema_data: bytes = b""
    message_encoding: str = "protobuf"
    log_time_ns: np.ndarray
    payload: bytes | np.ndarray
    offsets: np.ndarray
    metadata: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class MCAPWriteSummary:
    path: Path
    message_count: int
    chunk_count: int
    channel_message_counts: dict[str, int]
    size_bytes: int


def _validate(t: TopicMessages) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times = np.ascontiguousarray(t.log_time_ns, dtype=np.int64).reshape(-1)
    offsets = np.ascontiguousarray(t.offsets, dtype=np.int64).reshape(-1)
    payload = as_bytes_array(t.payload)
    if offsets.size != times.size + 1:
        raise ValueError(f"{t.topic}: {times.size} log times but {offsets.size} offsets (need n + 1)")
    if offsets[0] != 0 or offsets[-1] != payload.size or (times.size and np.any(np.diff(offsets) < 0)):
        raise ValueError(f"{t.topic}: offsets must rise from 0 to len(payload) = {payload.size}")
    if times.size and times.min() < 0:
        raise ValueError(f"{t.topic}: log times before 1970 cannot be written (MCAP times are unsigned)")
    return times, offsets, payload


def _compress(cctx_for, data: memoryview) -> tuple[bytes, int]:
    return cctx_for().compress(data), zlib.crc32(data)


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


@dataclass(frozen=True)
class ChannelSpec:
    """A channel of a streamed file: its topic, schema and encodings (ids are 1, 2, ... in order)."""

    topic: str
    schema_name: str
    schema_encoding: str = "protobuf"
    schema_data: bytes = b""
    message_encoding: str = "protobuf"
    metadata: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class WindowPart:
    """The messages of one channel inside one window: message i is
    ``payload[offsets[i]:offsets[i+1]]`` at ``log_time_ns[i]`` with sequence ``sequence[i]``."""

    channel: int  # index into the writer's channels, from 0
    log_time_ns: np.ndarray
    payload: np.ndarray
    offsets: np.ndarray
    sequence: np.ndarray


@dataclass(frozen=True)
class WindowWritten:
    """Where a window's chunks went: byte span [start, end) of the file, the CRC-32 of those bytes,
    its chunk indexes, and its messages per channel (in the writer's channel order)."""

    start: int
    end: int
    crc: int
    chunk_indexes: list
    counts: list[int]


def channel_counts(parts: list[WindowPart], n_channels: int) -> list[int]:
    """Messages per channel in `parts`."""
    counts = [0] * n_channels
    for p in parts:
        counts[p.channel] += len(p.log_time_ns)
    return counts


class BulkWriter:
    """An MCAP file written window by window: every window's messages are in time order and
    later than the previous window's, and no chunk spans two windows, so that a window whose
    messages are unchanged can be copied whole, compressed, from an earlier file (`copy_window`).

    Header, schemas and channels (and `metadata` records) go first; `close()` writes the
    metadata given to it, the data end, the summary and the footer, then renames the file into
    place. Memory is bounded by the batch being assembled and the chunks being compressed."""

    def __init__(self, path, channels: list[ChannelSpec], metadata: Mapping[str, Mapping[str, str]] | None = None, *,
                 chunk_bytes: int = 1 << 20, profile: str = "", zstd_level: int = 1, threads: int | None = None,
                 library: str | None = None):
        if len({c.topic for c in channels}) != len(channels):
            raise ValueError(f"topics repeat: {[c.topic for c in channels]}")
        if len(channels) >= 1 << 16:
            raise ValueError("at most 65535 topics")
        self.path = Path(path)
        self.chunk_bytes = max(1, int(chunk_bytes))
        self.threads = threads or max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))
        self.zstd_level = zstd_level
        self._local = threading.local()
        self.schemas: dict[tuple[str, str, bytes], Schema] = {}
        self.channels: list[Channel] = []
        for cid, c in enumerate(channels, start=1):
            key = (c.schema_name, c.schema_encoding, bytes(c.schema_data))
            if key not in self.schemas:
                self.schemas[key] = Schema(id=len(self.schemas) + 1, name=c.schema_name, encoding=c.schema_encoding,
                                           data=bytes(c.schema_data))
            self.channels.append(Channel(id=cid, topic=c.topic, message_encoding=c.message_encoding,
                                         metadata={str(k): str(v) for k, v in c.metadata.items()},
                                         schema_id=self.schemas[key].id))
        self.counts = np.zeros(len(channels), np.int64)
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.data_crc = 0
        self._window_crc = 0  # of the bytes written since the window began
        self._pending: list = []
        self._tmp = temp_path_beside(self.path)
        self._f = open(self._tmp, "wb")
        self._pool = ThreadPoolExecutor(self.threads)
        try:
            self._put(MCAP0_MAGIC)
            self._put(_record(Header(profile=profile, library=library or f"gliderlog/{__version__} mcap_bulk")))
            for sch in self.schemas.values():
                self._put(_record(sch))
            for ch in self.channels:
                self._put(_record(ch))
            self._metadata(metadata)
        except BaseException:
            self.abort()
            raise

    # ---- low level
    def _put(self, data) -> int:
        at = self._f.tell()
        self._f.write(data)
        self.data_crc = zlib.crc32(data, self.data_crc)
        self._window_crc = zlib.crc32(data, self._window_crc)
        return at

    def _metadata(self, metadata) -> None:
        for name, values in (metadata or {}).items():
            rec = _record(Metadata(name=str(name), metadata={str(k): str(v) for k, v in values.items()}))
            self.metadata_indexes.append(MetadataIndex(offset=self._put(rec), length=len(rec), name=str(name)))

    def _cctx(self):
        c = getattr(self._local, "cctx", None)
        if c is None:
            c = self._local.cctx = zstandard.ZstdCompressor(level=self.zstd_level)
        return c

    def _flush_one(self) -> None:
        fut, start_t, end_t, uncompressed, message_index = self._pending.pop(0)
        compressed, crc = fut.result()
        head = struct.pack("<BQQQQI", Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + 4 + 8 + len(compressed),
                           start_t, end_t, uncompressed, crc) \
            + struct.pack("<I", 4) + b"zstd" + struct.pack("<Q", len(compressed))
        chunk_at = self._put(head)
        self._put(compressed)
        index_at = self._f.tell()
        offsets_by_channel, at = {}, index_at
        for cid, rec in message_index:
            offsets_by_channel[cid] = at
            at += len(rec)
        self._put(b"".join(rec for _, rec in message_index))
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=start_t, message_end_time=end_t, chunk_start_offset=chunk_at,
            chunk_length=index_at - chunk_at, message_index_offsets=offsets_by_channel,
            message_index_length=at - index_at, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=uncompressed))

    def _drain(self) -> None:
        while self._pending:
            self._flush_one()

    # ---- windows
    def write_window(self, parts: list[WindowPart]) -> WindowWritten:
        """Write one window's messages (all later than the previous window's) as chunks of about
        `chunk_bytes` of records, in one stable time order (ties: channel order, then the order given)."""
        self._drain()
        start, first_chunk, self._window_crc = self._f.tell(), len(self.chunk_indexes), 0
        parts = sorted((p for p in parts if len(p.log_time_ns)), key=lambda p: p.channel)
        counts = channel_counts(parts, len(self.channels))
        if parts:
            self._window_chunks(parts)
        self._drain()
        self.counts += np.array(counts, np.int64)
        return WindowWritten(start, self._f.tell(), self._window_crc, self.chunk_indexes[first_chunk:], counts)

    def copy_window(self, src, old: WindowWritten) -> WindowWritten:
        """Copy a window written earlier into another file (`src`, open for reading) unchanged:
        its chunk and message index bytes (in the kernel where it can), with their indexes moved
        to where they land here; the data section's CRC takes the window's CRC in."""
        self._drain()
        self._f.flush()
        start = self._f.tell()
        at, left = old.start, old.end - old.start
        try:
            while left:
                n = os.copy_file_range(src.fileno(), self._f.fileno(), left, at)
                if n <= 0:
                    raise OSError("copy_file_range copied nothing")
                at, left = at + n, left - n
        except (AttributeError, OSError):  # no copy_file_range here: through user space
            src.seek(at)
            while left:
                block = src.read(min(left, 8 << 20))
                if not block:
                    raise ValueError("the earlier MCAP is shorter than its own index says")
                os.write(self._f.fileno(), block)
                at, left = at + len(block), left - len(block)
        self._f.seek(0, os.SEEK_END)  # the buffered writer learns where the kernel left the file
        if self._f.tell() != start + old.end - old.start:
            raise ValueError("copying a window did not land where it should")
        self.data_crc = crc32_combine(self.data_crc, old.crc, old.end - old.start)
        shift = start - old.start
        moved = [dataclasses.replace(ci, chunk_start_offset=ci.chunk_start_offset + shift,
                                     message_index_offsets={k: v + shift for k, v in ci.message_index_offsets.items()})
                 for ci in old.chunk_indexes]
        self.chunk_indexes.extend(moved)
        self.counts += np.array(old.counts, np.int64)
        return WindowWritten(start, self._f.tell(), old.crc, moved, list(old.counts))

    def _window_chunks(self, parts: list[WindowPart]) -> None:
        cols = [(np.ascontiguousarray(p.log_time_ns, dtype=np.int64), np.ascontiguousarray(p.offsets, dtype=np.int64),
                 as_bytes_array(p.payload)) for p in parts]
        counts = np.array([c[0].size for c in cols], np.int64)
        n = int(counts.sum())
        times = np.concatenate([c[0] for c in cols])
        if times.min() < 0:
            raise ValueError("log times before 1970 cannot be written (MCAP times are unsigned)")
        part_of = np.repeat(np.arange(len(parts), dtype=np.int32), counts)
        channel_of = np.repeat(np.array([p.channel + 1 for p in parts], np.uint16), counts)
        sequence = np.concatenate([np.asarray(p.sequence, np.int64) for p in parts])
        payload_start = np.concatenate([c[1][:-1] for c in cols])
        payload_len = np.concatenate([np.diff(c[1]) for c in cols])
        if n > 1 and np.any(times[1:] < times[:-1]):
            order = np.argsort(times, kind="stable")
            times, channel_of, sequence, part_of = times[order], channel_of[order], sequence[order], part_of[order]
            payload_start, payload_len = payload_start[order], payload_len[order]
            del order
        record_len = payload_len + RECORD_HEADER_BYTES
        record_end = np.cumsum(record_len)
        record_start = record_end - record_len
        chunk_of = record_start // self.chunk_bytes
        chunk_first = np.flatnonzero(np.r_[True, chunk_of[1:] != chunk_of[:-1]])
        chunk_bounds = np.r_[chunk_first, n].astype(np.int64)
        n_chunks, n_channels = chunk_bounds.size - 1, len(self.channels)
        k0 = 0
        while k0 < n_chunks:  # a batch of chunks at a time; the threads compress while the next is assembled
            base = record_start[chunk_bounds[k0]]
            k1 = max(int(np.searchsorted(record_start[chunk_bounds[:-1]], base + _BATCH_BYTES, side="left")), k0 + 1)
            r0, r1 = int(chunk_bounds[k0]), int(chunk_bounds[k1])
            rs = record_start[r0:r1] - base
            buf = message_records(rs, int(record_end[r1 - 1] - base), times[r0:r1], channel_of[r0:r1],
                                  sequence[r0:r1], part_of[r0:r1], payload_start[r0:r1], payload_len[r0:r1],
                                  [c[2] for c in cols])
            groups_by_chunk = message_indexes(rs, times[r0:r1], channel_of[r0:r1], chunk_bounds[k0:k1] - r0,
                                              n_channels)
            for k in range(k0, k1):
                a = int(rs[chunk_bounds[k] - r0])
                b = int(rs[chunk_bounds[k + 1] - r0]) if k + 1 < k1 else buf.size
                t0, t1 = int(times[chunk_bounds[k]]), int(times[chunk_bounds[k + 1] - 1])
                self._pending.append((self._pool.submit(_compress, self._cctx, memoryview(buf)[a:b]), t0, t1, b - a,
                                      groups_by_chunk.get(k - k0, [])))
            while len(self._pending) > 2 * self.threads + (k1 - k0):
                self._flush_one()
            k0 = k1

    # ---- the end
    def close(self, metadata: Mapping[str, Mapping[str, str]] | None = None) -> MCAPWriteSummary:
        """Metadata records (after the chunks), data end, summary, footer; then rename into place."""
        try:
            self._drain()
            self._metadata(metadata)
            f = self._f
            f.write(_record(DataEnd(data_section_crc=self.data_crc)))  # CRC of everything before it
            summary_start = f.tell()
            summary = RecordBuilder()
            offsets: list[SummaryOffset] = []

            def group(opcode, records) -> None:
                records = list(records)
                if not records:
                    return
                start = summary.count
                for r in records:
                    r.write(summary)
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                             group_length=summary.count - start))

            n = int(self.counts.sum())
            starts = [ci.message_start_time for ci in self.chunk_indexes]
            ends = [ci.message_end_time for ci in self.chunk_indexes]
            group(Opcode.SCHEMA, self.schemas.values())
            group(Opcode.CHANNEL, self.channels)
            group(Opcode.STATISTICS, [Statistics(
                message_count=n, schema_count=len(self.schemas), channel_count=len(self.channels),
                attachment_count=0, metadata_count=len(self.metadata_indexes), chunk_count=len(self.chunk_indexes),
                message_start_time=min(starts) if n else 0, message_end_time=max(ends) if n else 0,
                channel_message_counts={c.id: int(k) for c, k in zip(self.channels, self.counts)})])
            group(Opcode.CHUNK_INDEX, self.chunk_indexes)
            group(Opcode.METADATA_INDEX, self.metadata_indexes)
            summary_offset_start = summary_start + summary.count
            for o in offsets:
                o.write(summary)
            summary_data = summary.end()
            footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
            summary_crc = zlib.crc32(footer_head, zlib.crc32(summary_data))
            f.write(summary_data)
            f.write(_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                   summary_crc=summary_crc)))
            f.write(MCAP0_MAGIC)
            size = f.tell()
            f.close()
            self._pool.shutdown()
            os.replace(self._tmp, self.path)
        finally:
            self.abort()
        return MCAPWriteSummary(path=self.path, message_count=n, chunk_count=len(self.chunk_indexes),
                                channel_message_counts={c.topic: int(k) for c, k in zip(self.channels, self.counts)},
                                size_bytes=size)

    def abort(self) -> None:
        """Leave nothing behind but what was in place before (idempotent; close() calls it)."""
        if not self._f.closed:
            self._f.close()
        self._pool.shutdown(cancel_futures=True)
        self._tmp.unlink(missing_ok=True)


def write_mcap(path, topics: Iterable[TopicMessages], metadata: Mapping[str, Mapping[str, str]] | None = None, *,
               chunk_bytes: int = 1 << 20, profile: str = "", zstd_level: int = 1,
               threads: int | None = None, library: str | None = None) -> MCAPWriteSummary:
    """Write `topics` to the MCAP file `path`; return what was written.

    Messages of all topics go out in one stable time order (ties: topic order, then the order
    given), chunked at about `chunk_bytes` of records, zstd-compressed at `zstd_level`, with
    message indexes and a full summary. `metadata` maps a Metadata record's name to its
    key/value pairs. The sequence number of a message is its index within its topic's arrays.
    `threads` compress chunks in parallel (default: the CPUs available)."""
    topics = list(topics)
    columns = [_validate(t) for t in topics]
    channels = [ChannelSpec(topic=t.topic, schema_name=t.schema_name, schema_encoding=t.schema_encoding,
                            schema_data=bytes(t.schema_data), message_encoding=t.message_encoding, metadata=t.metadata)
                for t in topics]
    writer = BulkWriter(path, channels, metadata, chunk_bytes=chunk_bytes, profile=profile, zstd_level=zstd_level,
                        threads=threads, library=library)
    try:
        writer.write_window([WindowPart(k, times, payload, offsets, np.arange(times.size, dtype=np.int64))
                             for k, (times, offsets, payload) in enumerate(columns)])
    except BaseException:
        writer.abort()
        raise
    return writer.close()
