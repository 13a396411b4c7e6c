"""Write an MCAP file from whole topics of already-encoded messages, vectorised.

The `mcap` library's Writer takes one message per Python call (and builds each Message record
through a BytesIO); a mission's millions of messages need the bulk path instead. This module
assembles the data section itself, with numpy:

* every topic's messages are merged into one stable time order (``argsort(kind="stable")``);
* Message records (opcode, record length, channel id, sequence, log_time, publish_time =
  log_time, data) are laid out back to back: the 31-byte headers come from a packed structured
  array, the payload bytes are copied into place through stride-1 ``|V<k>`` views (one
  fancy-index copy per topic and payload length);
* records are cut into chunks of about `chunk_bytes` at record boundaries, each chunk is
  zstd-compressed (on worker threads: zstandard and zlib.crc32 release the GIL), followed by
  its per-channel Message Index records (built from the same arrays);
* the non-bulk records (Header, Schema, Channel, Metadata, Chunk Index, Statistics, Metadata
  Index, Summary Offset, Footer) are the `mcap` library's record classes.

The file has a summary (schemas, channels, statistics with per-channel counts, chunk indexes,
metadata indexes, summary offsets) and CRCs (per chunk, the data section, the summary). It is
written to a temporary name beside `path` and renamed into place.
"""

from __future__ import annotations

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

__all__ = ["TopicMessages", "write_mcap", "file_descriptor_set", "MCAPWriteSummary"]

#: opcode u8, record length u64, channel id u16, sequence u32, log time u64, publish time u64
_MESSAGE_HEADER = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                            ("log_time", "<u8"), ("publish_time", "<u8")])
assert _MESSAGE_HEADER.itemsize == 31
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
#: bytes of message records assembled at once (then cut into chunks and compressed)
_BATCH_BYTES = 32 << 20
#: more distinct payload lengths than this in one topic and batch: copy byte by byte instead
_MAX_LENGTH_CLASSES = 48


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


def _as_bytes_array(payload) -> np.ndarray:
    if isinstance(payload, np.ndarray):
        return np.ascontiguousarray(payload).view(np.uint8).reshape(-1)
    return np.frombuffer(payload, np.uint8)


def _void_windows(buf: np.ndarray, width: int) -> np.ndarray:
    return np.ndarray(shape=(buf.size - width + 1,), dtype=np.dtype((np.void, width)), buffer=buf,
                      offset=0, strides=(1,))


def _copy_segments(dst: np.ndarray, dst_at: np.ndarray, src: np.ndarray, src_at: np.ndarray,
                   lengths: np.ndarray) -> None:
    """dst[dst_at[i] : dst_at[i] + lengths[i]] = src[src_at[i] : ...] for every i, vectorised."""
    if lengths.size == 0:
        return
    lo, hi = int(lengths.min()), int(lengths.max())
    if lo == hi:
        if lo:
            _void_windows(dst, lo)[dst_at] = _void_windows(src, lo)[src_at]
        return
    classes = np.flatnonzero(np.bincount(lengths - lo)) + lo if hi - lo < 1 << 16 else np.unique(lengths)
    if classes.size <= _MAX_LENGTH_CLASSES:
        for k in classes.tolist():
            if k:
                sel = np.flatnonzero(lengths == k)
                _void_windows(dst, k)[dst_at[sel]] = _void_windows(src, k)[src_at[sel]]
        return
    # many lengths (e.g. free-text messages): one index per byte
    total = int(lengths.sum())
    starts = np.cumsum(lengths) - lengths
    step = np.repeat(src_at - starts, lengths) + np.arange(total)
    dst_idx = np.repeat(dst_at - starts, lengths) + np.arange(total)
    dst[dst_idx] = src[step]


def _validate(t: TopicMessages) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times = np.ascontiguousarray(t.log_time_ns, dtype=np.int64).reshape(-1)
    offsets = np.ascontiguousarray(t.offsets, dtype=np.int64).reshape(-1)
    payload = _as_bytes_array(t.payload)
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


def write_mcap(path, topics: Iterable[TopicMessages], metadata: Mapping[str, Mapping[str, str]] | None = None, *,
               chunk_bytes: int = 1 << 20, profile: str = "", zstd_level: int = 1,
               threads: int | None = None, library: str | None = None) -> MCAPWriteSummary:
    """Write `topics` to the MCAP file `path`; return what was written.

    Messages of all topics go out in one stable time order (ties: topic order, then the order
    given), chunked at about `chunk_bytes` of records, zstd-compressed at `zstd_level`, with
    message indexes and a full summary. `metadata` maps a Metadata record's name to its
    key/value pairs. The sequence number of a message is its index within its topic's arrays.
    `threads` compress chunks in parallel (default: the CPUs available)."""
    path = Path(path)
    topics = list(topics)
    names = [t.topic for t in topics]
    if len(set(names)) != len(names):
        raise ValueError(f"topics repeat: {names}")
    if len(topics) >= 1 << 16:
        raise ValueError("at most 65535 topics")
    columns = [_validate(t) for t in topics]

    # schemas (shared by identical definitions) and channels, ids from 1
    schemas: dict[tuple[str, str, bytes], Schema] = {}
    channels: list[Channel] = []
    for cid, t in enumerate(topics, start=1):
        key = (t.schema_name, t.schema_encoding, bytes(t.schema_data))
        if key not in schemas:
            schemas[key] = Schema(id=len(schemas) + 1, name=t.schema_name, encoding=t.schema_encoding,
                                  data=bytes(t.schema_data))
        channels.append(Channel(id=cid, topic=t.topic, message_encoding=t.message_encoding,
                                metadata={str(k): str(v) for k, v in t.metadata.items()},
                                schema_id=schemas[key].id))

    # ---- one time order over every topic
    counts = np.array([c[0].size for c in columns], np.int64)
    n = int(counts.sum())
    times = np.concatenate([c[0] for c in columns]) if n else np.empty(0, np.int64)
    channel_of = np.repeat(np.arange(1, len(topics) + 1, dtype=np.uint16), counts)
    index_in_topic = np.concatenate([np.arange(k, dtype=np.int64) for k in counts]) if n else np.empty(0, np.int64)
    payload_start = np.concatenate([c[1][:-1] for c in columns]) if n else np.empty(0, np.int64)
    payload_len = np.concatenate([np.diff(c[1]) for c in columns]) if n else np.empty(0, np.int64)
    if n and np.any(times[1:] < times[:-1]):
        order = np.argsort(times, kind="stable")
        times, channel_of, index_in_topic = times[order], channel_of[order], index_in_topic[order]
        payload_start, payload_len = payload_start[order], payload_len[order]
        del order
    record_len = payload_len + 31
    record_end = np.cumsum(record_len)
    record_start = record_end - record_len  # in the stream of all message records
    # a chunk holds the records starting in one `chunk_bytes` stretch of that stream
    chunk_of = record_start // max(1, int(chunk_bytes))
    chunk_first = np.flatnonzero(np.r_[True, chunk_of[1:] != chunk_of[:-1]]) if n else np.empty(0, np.int64)
    chunk_bounds = np.r_[chunk_first, n].astype(np.int64)

    tmp = temp_path_beside(path)
    threads = threads or max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))
    local = threading.local()

    def cctx():
        c = getattr(local, "cctx", None)
        if c is None:
            c = local.cctx = zstandard.ZstdCompressor(level=zstd_level)
        return c

    chunk_indexes: list[ChunkIndex] = []
    metadata_indexes: list[MetadataIndex] = []
    try:
        with open(tmp, "wb") as f, ThreadPoolExecutor(threads) as pool:
            data_crc = 0

            def put(data) -> int:
                nonlocal data_crc
                at = f.tell()
                f.write(data)
                data_crc = zlib.crc32(data, data_crc)
                return at

            put(MCAP0_MAGIC)
            put(_record(Header(profile=profile, library=library or f"gliderlog/{__version__} mcap_bulk")))
            for s in schemas.values():
                put(_record(s))
            for c in channels:
                put(_record(c))
            for name, values in (metadata or {}).items():
                rec = _record(Metadata(name=str(name), metadata={str(k): str(v) for k, v in values.items()}))
                metadata_indexes.append(MetadataIndex(offset=put(rec), length=len(rec), name=str(name)))

            # ---- chunks, a batch of them at a time
            # (compression future, chunk number, uncompressed size, message index records), in
            # file order; the worker threads compress while the next batch is assembled
            pending: list = []

            def flush_one():
                fut, k, uncompressed, message_index = pending.pop(0)
                compressed, crc = fut.result()
                r0, r1 = chunk_bounds[k], chunk_bounds[k + 1]
                start_t, end_t = int(times[r0]), int(times[r1 - 1])
                head = struct.pack("<BQQQQI", Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + 4 + 8 + len(compressed),
                                   start_t, end_t, uncompressed, crc) \
                    + struct.pack("<I", 4) + b"zstd" + struct.pack("<Q", len(compressed))
                chunk_at = put(head)
                put(compressed)
                index_at = f.tell()
                offsets_by_channel = {}
                at = index_at
                for cid, rec in message_index:
                    offsets_by_channel[cid] = at
                    at += len(rec)
                put(b"".join(rec for _, rec in message_index))
                chunk_indexes.append(ChunkIndex(
                    message_start_time=start_t, message_end_time=end_t, chunk_start_offset=chunk_at,
                    chunk_length=index_at - chunk_at, message_index_offsets=offsets_by_channel,
                    message_index_length=at - index_at, compression="zstd",
                    compressed_size=len(compressed), uncompressed_size=uncompressed))

            n_chunks = chunk_bounds.size - 1
            k0 = 0
            while k0 < n_chunks:
                # chunks k0..k1-1 make up this batch
                base = record_start[chunk_bounds[k0]]
                k1 = int(np.searchsorted(record_start[chunk_bounds[:-1]], base + _BATCH_BYTES, side="left"))
                k1 = max(k1, k0 + 1)
                r0, r1 = int(chunk_bounds[k0]), int(chunk_bounds[k1])
                rs = record_start[r0:r1] - base
                buf = np.empty(int(record_end[r1 - 1] - base), np.uint8)
                head = np.empty(r1 - r0, _MESSAGE_HEADER)
                head["op"] = Opcode.MESSAGE
                head["length"] = record_len[r0:r1] - 9
                head["channel"] = channel_of[r0:r1]
                head["sequence"] = index_in_topic[r0:r1] & 0xFFFFFFFF
                head["log_time"] = times[r0:r1]
                head["publish_time"] = times[r0:r1]
                _void_windows(buf, 31)[rs] = head.view(np.dtype((np.void, 31)))
                ch = channel_of[r0:r1]
                for cid, (_, _, payload) in enumerate(columns, start=1):
                    sel = np.flatnonzero(ch == cid)
                    if sel.size:
                        _copy_segments(buf, rs[sel] + 31, payload, payload_start[r0:r1][sel], payload_len[r0:r1][sel])
                # message indexes: per chunk, per channel, (log_time, offset in the chunk)
                chunk_local = np.repeat(np.arange(k1 - k0), np.diff(chunk_bounds[k0:k1 + 1]))
                chunk_base = rs[chunk_bounds[k0:k1] - r0]
                entries = np.empty(r1 - r0, _INDEX_ENTRY)
                entries["log_time"] = times[r0:r1]
                entries["offset"] = rs - chunk_base[chunk_local]
                key = chunk_local.astype(np.int64) * (len(topics) + 1) + ch
                if key[-1] < 1 << 16:
                    key = key.astype(np.uint16)  # numpy's stable sort of 16-bit keys is a radix sort
                by_key = np.argsort(key, kind="stable")
                keys_sorted = key[by_key]
                group_first = np.flatnonzero(np.r_[True, keys_sorted[1:] != keys_sorted[:-1]])
                group_end = np.r_[group_first[1:], keys_sorted.size]
                entry_bytes = entries[by_key].tobytes()
                groups_by_chunk: dict[int, list] = {}
                for g0, g1 in zip(group_first.tolist(), group_end.tolist()):
                    kk, cid = divmod(int(keys_sorted[g0]), len(topics) + 1)
                    body = entry_bytes[16 * g0:16 * g1]
                    rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body)) + body
                    groups_by_chunk.setdefault(kk, []).append((cid, rec))
                for k in range(k0, k1):
                    a = int(rs[chunk_bounds[k] - r0])
                    b = int(rs[chunk_bounds[k + 1] - r0]) if k + 1 < k1 else buf.size
                    view = memoryview(buf)[a:b]
                    pending.append((pool.submit(_compress, cctx, view), k, b - a, groups_by_chunk.get(k - k0, [])))
                while len(pending) > 2 * threads + (k1 - k0):
                    flush_one()
                k0 = k1
            while pending:
                flush_one()

            f.write(_record(DataEnd(data_section_crc=data_crc)))  # CRC of everything before it

            # ---- summary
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

            group(Opcode.SCHEMA, schemas.values())
            group(Opcode.CHANNEL, channels)
            group(Opcode.STATISTICS, [Statistics(
                message_count=n, schema_count=len(schemas), channel_count=len(channels),
                attachment_count=0, metadata_count=len(metadata_indexes), chunk_count=len(chunk_indexes),
                message_start_time=int(times[0]) if n else 0, message_end_time=int(times[-1]) if n else 0,
                channel_message_counts={c.id: int(k) for c, k in zip(channels, counts)})])
            group(Opcode.CHUNK_INDEX, chunk_indexes)
            group(Opcode.METADATA_INDEX, metadata_indexes)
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
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return MCAPWriteSummary(path=path, message_count=n, chunk_count=len(chunk_indexes),
                            channel_message_counts={t.topic: int(k) for t, k in zip(topics, counts)},
                            size_bytes=size)
