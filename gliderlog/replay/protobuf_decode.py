"""Protobuf decoding of many messages at once, into numpy columns (the reverse of protobuf_columns).

The messages are spans of one byte buffer, ``buf[start[i]:end[i]]``. Their fields are walked for
all messages together: each step reads every unfinished message's next tag, then its value (a
varint, 8 or 4 fixed bytes, or a length-delimited span), and notes where the wanted fields are;
a message takes as many steps as it has fields, not one per byte. Any field order, omitted
fields (proto3 zeros) and unknown fields are read as protobuf does; a repeated field keeps its
last occurrence, as a singular field does. A nested message is a length-delimited field: walk
again over its spans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided

__all__ = ["DecodeError", "Found", "walk", "at", "doubles", "fixed", "pad", "PAD_BYTES"]

WIRE_VARINT, WIRE_I64, WIRE_LEN, WIRE_I32 = 0, 1, 2, 5
PAD_BYTES = 16  # zero bytes after the buffer: a gather past a span's end stays inside the array


class DecodeError(ValueError):
    """The bytes are not the messages they were said to be."""


@dataclass
class Found:
    """Where one field is in each message: present, and (varint) its value or (other wire types)
    the position of its bytes, with their length for a length-delimited field."""

    present: np.ndarray  # bool
    value: np.ndarray  # uint64 varint value, else int64 position in buf
    length: np.ndarray  # int64, length-delimited fields only
    first: np.ndarray  # int64 position of the first occurrence (of a repeated field), else as value


def pad(data: bytes | np.ndarray) -> np.ndarray:
    """The buffer to decode from: data followed by PAD_BYTES zero bytes."""
    out = np.zeros(len(data) + PAD_BYTES, np.uint8)
    out[:len(data)] = np.frombuffer(data, np.uint8) if isinstance(data, (bytes, bytearray, memoryview)) else data
    return out


def _varints(buf: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The varint at each position, and the position after it. Byte k is read for all while any
    varint goes on to it (whole-array steps, no scatter): most are one byte, a time's five."""
    b = buf[pos]
    value = (b & 0x7F).astype(np.uint64)
    going = b >= 0x80
    if not going.any():
        return value, pos + 1
    nxt = pos + 1
    for k in range(1, 10):
        b = buf[pos + k]
        value |= ((b & 0x7F).astype(np.uint64) << np.uint64(7 * k)) * going
        nxt += going
        going &= b >= 0x80
        if not going.any():
            return value, nxt
    raise DecodeError("a varint longer than 10 bytes")


def _field_values(buf: np.ndarray, p: np.ndarray, wire: int):
    """(varint value or position of the bytes, length, next position) of fields of one wire type at p."""
    if wire == WIRE_VARINT:
        value, nxt = _varints(buf, p)
        return value, 0, nxt
    if wire in (WIRE_I64, WIRE_I32):
        return p, 0, p + (8 if wire == WIRE_I64 else 4)
    if wire == WIRE_LEN:
        length, q = _varints(buf, p)
        length = length.astype(np.int64)
        return q, length, q + length
    raise DecodeError(f"a field of wire type {wire}, which protobuf 3 does not write")


def walk(buf: np.ndarray, start: np.ndarray, end: np.ndarray, wanted: dict[int, int]) -> dict[int, Found]:
    """Find the fields `wanted` (field number -> wire type) in the messages buf[start:end]."""
    n = len(start)
    out = {f: Found(np.zeros(n, bool), np.zeros(n, np.uint64 if w == WIRE_VARINT else np.int64), np.zeros(n, np.int64),
                    np.zeros(n, np.int64)) for f, w in wanted.items()}
    pos = np.asarray(start, np.int64).copy()
    end = np.asarray(end, np.int64)
    if n and (pos.min() < 0 or end.max() > len(buf) - PAD_BYTES):
        raise DecodeError("a message reaches past its buffer")
    # `rows` selects the messages with fields left: all of them (a slice, no gathers) until one ends
    rows = slice(None) if (pos < end).all() else np.flatnonzero(pos < end)
    while (n if isinstance(rows, slice) else len(rows)):
        at, ends = pos[rows], end[rows]
        b = buf[at]
        if b[0] < 0x80 and (b == b[0]).all():  # one 1-byte tag for all: messages that share a layout
            groups, p = [(int(b[0]), slice(None))], at + 1
        else:
            tag, p = _varints(buf, at)
            groups = [(int(t), tag == t) for t in np.unique(tag)]
        nxt = np.empty_like(p)
        for tag, m in groups:
            field, wire = tag >> 3, tag & 7
            value, length, nxt[m] = _field_values(buf, p[m], wire)
            if wanted.get(field) == wire:
                got = out[field]
                where = rows if isinstance(m, slice) else (np.flatnonzero(m) if isinstance(rows, slice) else rows[m])
                if wire != WIRE_VARINT:
                    new = ~got.present[where]
                    if new.all():
                        got.first[where] = value
                    else:
                        got.first[np.arange(n)[where][new]] = value[new]
                    got.length[where] = length
                got.present[where] = True
                got.value[where] = value
        if (nxt > ends).any():
            bad = int(np.arange(n)[rows][np.argmax(nxt > ends)])
            raise DecodeError(f"message {bad}: a field runs past the message")
        pos[rows] = nxt
        more = nxt < ends
        if not more.all():
            rows = (np.arange(n) if isinstance(rows, slice) else rows)[more]
    return out


def at(buf: np.ndarray, pos: np.ndarray, dtype: str) -> np.ndarray:
    """The little-endian values of `dtype` at byte positions pos (unaligned)."""
    size = np.dtype(dtype).itemsize
    # every position's next `size` bytes as one row of a strided view: fancy indexing then
    # copies a row per value, ~3x faster than gathering a (n, size) index matrix
    windows = as_strided(buf, shape=(len(buf) - size + 1, size), strides=(buf.strides[0], buf.strides[0]), writeable=False)
    return windows[pos].view(dtype).reshape(-1)


def fixed(buf: np.ndarray, found: Found, dtype: str) -> np.ndarray:
    """A fixed-width field's values (zero where omitted, as protobuf reads it)."""
    if found.present.all():
        return at(buf, found.value, dtype)
    out = np.zeros(len(found.present), dtype)
    rows = np.flatnonzero(found.present)
    out[rows] = at(buf, found.value[rows], dtype)
    return out


def doubles(buf: np.ndarray, found: Found) -> np.ndarray:
    """A double field's values (0.0 where omitted, as protobuf reads it)."""
    return fixed(buf, found, "<f8")
