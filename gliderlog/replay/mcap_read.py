"""The messages of an indexed MCAP file, a group of chunks at a time, as numpy spans.

The `mcap` library reads the summary (schemas, channels, chunk indexes, statistics) and the
metadata records. The chunks are read here instead of message by message: each chunk's message
index records list where every message of a channel starts in the decompressed chunk and its log
time, so a group of chunks becomes one byte buffer and, per channel, arrays of message starts,
ends and log times, with no Python work per message. A chunked file without message indexes
(which `mcap` writers make only on request) is refused.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
from mcap.opcode import Opcode

from gliderlog.replay import protobuf_decode
from gliderlog.replay.protobuf_decode import PAD_BYTES

__all__ = ["McapError", "Batch", "read_summary", "batches"]

_MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, record length, channel, sequence, log time, publish time
# zstd's best on repetitive data is some hundreds to one; a recording's chunks are 3-10 to one
_MAX_RATIO = 1024
_GROUP_BYTES = 4 << 20  # decompressed bytes per batch: within a core's L2 cache, which every pass over a batch reads


class McapError(ValueError):
    """Not an MCAP this reader can read (no summary, no chunk or message indexes, damaged)."""


@dataclass
class Batch:
    """The messages of a group of chunks: channel id -> (start, end, log_time_ns) into buf."""

    buf: np.ndarray  # uint8, the chunks' records end to end, then PAD_BYTES zeros
    channels: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]


def read_summary(path: Path):
    """The file's summary and its metadata records (name -> dict)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            raise McapError("no summary section (the file is not a finished, indexed MCAP)")
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    if summary.statistics is not None and summary.statistics.message_count and not summary.chunk_indexes:
        raise McapError("messages outside chunks, or no chunk index")
    for ci in summary.chunk_indexes:
        if ci.uncompressed_size > 0 and not ci.message_index_offsets:
            raise McapError(f"chunk at {ci.chunk_start_offset} has no message index")
        if ci.uncompressed_size > _MAX_RATIO * ci.compressed_size + (16 << 20):
            # the index says how much to allocate before a byte is decompressed
            raise McapError(f"chunk at {ci.chunk_start_offset} claims {ci.uncompressed_size} bytes from "
                            f"{ci.compressed_size} compressed: not a chunk of a real recording")
    return summary, metadata


def _decompress(data: memoryview, compression: str, size: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:  # bytes damaged on a disk or in a copy
            raise McapError(f"a zstd chunk does not decompress ({exc})") from None
    if compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.decompress(data)
        except RuntimeError as exc:
            raise McapError(f"an lz4 chunk does not decompress ({exc})") from None
    raise McapError(f"chunk compression {compression!r} is not supported")


def _u64(b: memoryview, at: int) -> int:
    return int.from_bytes(b[at:at + 8], "little")


def _read_chunk(fd: int, ci) -> tuple[bytes, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """A chunk's records, decompressed, and per channel its messages' (log times, offsets in
    them), from one read of the chunk and its message index records (which follow it). Read, not
    mapped: a mapped file's pages would count in the view's memory as it goes through them."""
    region = os.pread(fd, ci.chunk_length + ci.message_index_length, ci.chunk_start_offset)
    if len(region) != ci.chunk_length + ci.message_index_length:
        raise McapError(f"chunk at {ci.chunk_start_offset}: the file ends inside it")
    rec = memoryview(region)
    at = 9 + 8 + 8 + 8 + 4  # opcode, length, start/end time, uncompressed size, crc
    name_len = int.from_bytes(rec[at:at + 4], "little")
    at += 4 + name_len
    size = _u64(rec, at)
    data = _decompress(rec[at + 8:at + 8 + size], ci.compression, ci.uncompressed_size)
    if len(data) != ci.uncompressed_size:
        raise McapError(f"chunk at {ci.chunk_start_offset}: {len(data)} bytes decompressed, {ci.uncompressed_size} said")
    index = {}
    for channel, offset in ci.message_index_offsets.items():
        at = offset - ci.chunk_start_offset
        if not ci.chunk_length <= at < len(region) - 15 or rec[at] != Opcode.MESSAGE_INDEX:
            raise McapError(f"no message index record at {offset}")
        count = int.from_bytes(rec[at + 11:at + 15], "little") // 8
        pairs = np.frombuffer(region, "<u8", count=count, offset=at + 15).reshape(-1, 2)
        index[channel] = (pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64))
    return data, index


def batches(path: Path, summary) -> Iterator[Batch]:
    """The file's messages, a group of chunks (in file order) at a time."""
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    with open(path, "rb") as f:
        group, size = [], 0
        for k, ci in enumerate(chunks):
            group.append(ci)
            size += ci.uncompressed_size
            if size >= _GROUP_BYTES or k == len(chunks) - 1:
                yield _batch(f.fileno(), group)
                group, size = [], 0


def _batch(fd: int, group) -> Batch:
    buf = np.zeros(sum(ci.uncompressed_size for ci in group) + PAD_BYTES, np.uint8)
    base, per_channel = 0, {}
    for ci in group:
        data, index = _read_chunk(fd, ci)
        buf[base:base + len(data)] = np.frombuffer(data, np.uint8)
        for channel, (t, at) in index.items():
            if len(at) and (at.min() < 0 or at.max() + _MESSAGE_HEADER > len(data)):
                raise McapError(f"chunk at {ci.chunk_start_offset}: a message index points outside it")
            per_channel.setdefault(channel, []).append((t, at + base, np.full(len(at), base + len(data))))
        base += len(data)
    channels = {}
    for channel, pieces in per_channel.items():
        t, at, chunk_end = (np.concatenate([p[k] for p in pieces]) for k in range(3))
        if (buf[at] != Opcode.MESSAGE).any():
            raise McapError("a message index points at no message record")
        length = protobuf_decode.at(buf, at + 1, "<u8").astype(np.int64)
        start, end = at + _MESSAGE_HEADER, at + 9 + length
        if ((end > chunk_end) | (length < _MESSAGE_HEADER - 9)).any():
            raise McapError("a message record runs past its chunk")
        channels[channel] = (start, end, t)
    return Batch(buf, channels)
