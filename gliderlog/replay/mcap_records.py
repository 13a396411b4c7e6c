"""MCAP Message and Message Index records laid out in bulk with numpy: the bytes that
`mcap_bulk.BulkWriter` cuts into chunks, without a Python call per message."""

from __future__ import annotations

import struct

import numpy as np
from mcap.opcode import Opcode

from gliderlog.replay.protobuf_columns import void_windows

__all__ = ["RECORD_HEADER_BYTES", "as_bytes_array", "copy_segments", "message_records", "message_indexes"]

#: opcode u8, record length u64, channel id u16, sequence u32, log time u64, publish time u64
_MESSAGE_HEADER = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                            ("log_time", "<u8"), ("publish_time", "<u8")])
RECORD_HEADER_BYTES = _MESSAGE_HEADER.itemsize
assert RECORD_HEADER_BYTES == 31
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
#: more distinct payload lengths than this in one topic and batch: copy byte by byte instead
_MAX_LENGTH_CLASSES = 48


def as_bytes_array(payload) -> np.ndarray:
    """`payload` (bytes or any contiguous array) as a flat uint8 array, without a copy where it can."""
    if isinstance(payload, np.ndarray):
        return np.ascontiguousarray(payload).view(np.uint8).reshape(-1)
    return np.frombuffer(payload, np.uint8)


def copy_segments(dst: np.ndarray, dst_at: np.ndarray, src: np.ndarray, src_at: np.ndarray,
                  lengths: np.ndarray) -> None:
    """dst[dst_at[i] : dst_at[i] + lengths[i]] = src[src_at[i] : ...] for every i, vectorised:
    one fancy-index copy per distinct length through stride-1 ``|V<k>`` views."""
    if lengths.size == 0:
        return
    lo, hi = int(lengths.min()), int(lengths.max())
    if lo == hi:
        if lo:
            void_windows(dst, lo)[dst_at] = void_windows(src, lo)[src_at]
        return
    classes = np.flatnonzero(np.bincount(lengths - lo)) + lo if hi - lo < 1 << 16 else np.unique(lengths)
    if classes.size <= _MAX_LENGTH_CLASSES:
        for k in classes.tolist():
            if k:
                sel = np.flatnonzero(lengths == k)
                void_windows(dst, k)[dst_at[sel]] = void_windows(src, k)[src_at[sel]]
        return
    # many lengths (e.g. free-text messages): one index per byte
    total = int(lengths.sum())
    starts = np.cumsum(lengths) - lengths
    step = np.repeat(src_at - starts, lengths) + np.arange(total)
    dst_idx = np.repeat(dst_at - starts, lengths) + np.arange(total)
    dst[dst_idx] = src[step]


def message_records(at: np.ndarray, size: int, times: np.ndarray, channel: np.ndarray, sequence: np.ndarray,
                    source: np.ndarray, payload_start: np.ndarray, payload_len: np.ndarray,
                    payloads: list[np.ndarray]) -> np.ndarray:
    """`size` bytes holding Message record i at byte `at[i]`: channel id `channel[i]`, `sequence[i]`
    (kept to 32 bits), log and publish time `times[i]` (ns), and as data
    ``payloads[source[i]][payload_start[i] : payload_start[i] + payload_len[i]]``."""
    buf = np.empty(size, np.uint8)
    head = np.empty(at.size, _MESSAGE_HEADER)
    head["op"] = Opcode.MESSAGE
    head["length"] = payload_len + RECORD_HEADER_BYTES - 9  # all but the opcode and the length itself
    head["channel"] = channel
    head["sequence"] = sequence & 0xFFFFFFFF
    head["log_time"] = times
    head["publish_time"] = times
    void_windows(buf, RECORD_HEADER_BYTES)[at] = head.view(np.dtype((np.void, RECORD_HEADER_BYTES)))
    for k, payload in enumerate(payloads):
        sel = np.flatnonzero(source == k) if len(payloads) > 1 else np.arange(at.size)
        if sel.size:
            copy_segments(buf, at[sel] + RECORD_HEADER_BYTES, payload, payload_start[sel], payload_len[sel])
    return buf


def message_indexes(at: np.ndarray, times: np.ndarray, channel: np.ndarray, chunk_first: np.ndarray,
                    n_channels: int) -> dict[int, list[tuple[int, bytes]]]:
    """The Message Index records of consecutive chunks: records i at byte `at[i]` (of one buffer),
    chunk k starting at record `chunk_first[k]`. Per chunk k, a list of (channel id, record bytes)
    in channel order; each entry is (log time, offset of the message in its chunk)."""
    n = at.size
    chunk_local = np.repeat(np.arange(chunk_first.size), np.diff(np.r_[chunk_first, n]))
    entries = np.empty(n, _INDEX_ENTRY)
    entries["log_time"] = times
    entries["offset"] = at - at[chunk_first][chunk_local]
    key = chunk_local.astype(np.int64) * (n_channels + 1) + channel
    if key[-1] < 1 << 16:
        key = key.astype(np.uint16)  # numpy's stable sort of 16-bit keys is a radix sort
    by_key = np.argsort(key, kind="stable")
    keys_sorted = key[by_key]
    group_first = np.flatnonzero(np.r_[True, keys_sorted[1:] != keys_sorted[:-1]])
    group_end = np.r_[group_first[1:], keys_sorted.size]
    entry_bytes = entries[by_key].tobytes()
    by_chunk: dict[int, list[tuple[int, bytes]]] = {}
    for g0, g1 in zip(group_first.tolist(), group_end.tolist()):  # one record per chunk and channel
        k, cid = divmod(int(keys_sorted[g0]), n_channels + 1)
        body = entry_bytes[16 * g0:16 * g1]
        rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body)) + body
        by_chunk.setdefault(k, []).append((cid, rec))
    return by_chunk
