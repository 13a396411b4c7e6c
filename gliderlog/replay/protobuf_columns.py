"""Protobuf encoding of many messages at once, from numpy columns.

A mission's replay is millions of small protobuf messages of a handful of types. Building them
one by one with the generated classes costs microseconds each, so this module encodes a whole
column of messages with numpy instead, and the official classes are used only for what is
constant across the messages (a pose, a field list) and, in the tests, to check the bytes.

How it works. A batch of messages is one full-width uint8 matrix, a row per message, with every
field in its columns (tag, then value bytes) at the widest that field is in the batch, and a
keep-mask saying which bytes of each row are real: per field, a prefix of its columns whose
length is computed vectorially (a varint's length from comparisons, an omitted zero as 0).
Flattening keeps the masked bytes row after row. Rather than ``matrix[mask]`` (a per-byte
boolean walk), runs of always-kept columns and each variable field are copied in one numpy
fancy-index assignment each (one per distinct kept length), between ``|V<k>`` views: k-byte
opaque items, one per row of the matrix and at every byte of the output, so every row's bytes
are one memcpy; the positions come from a cumulative sum of the kept lengths.

The encoding is canonical proto3, byte for byte what ``Message.SerializeToString()`` produces:
fields in field-number order, zero scalars (``+0.0``, ``0``, empty string) omitted, packed
repeated scalars, message fields always written when given (even when empty).

Only fixed-size shapes are offered: varint (int64, uint64, enum, bool), double, float, fixed32,
packed repeated double of a fixed count, constant strings/bytes, per-message bytes of a fixed
width, Timestamp from int64 nanoseconds, nested messages of those, and pre-encoded constant
fields. Per-message strings of varying length are not; a topic of a few such messages (processing
events) is better served by the generated classes (`replay.messages.from_serialized`). The
message types the replay writes are put together from these fields in `replay.messages`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

__all__ = [
    "Piece",
    "Field",
    "Varint",
    "Double",
    "Float",
    "Fixed32",
    "PackedDoubles",
    "ConstBytes",
    "ConstEncoded",
    "FixedBytes",
    "TimestampNs",
    "Nested",
    "encode_messages",
    "void_windows",
]

_WIRE_VARINT, _WIRE_I64, _WIRE_LEN, _WIRE_I32 = 0, 1, 2, 5
_NS_PER_S = 1_000_000_000
#: messages per batch: keeps a batch's blocks (~100 B/message) in cache while they are placed
_BATCH = 1 << 15


# --------------------------------------------------------------------------------------------
# scalar varints


def varint_bytes(value: int) -> bytes:
    """One varint (int64 values as their two's-complement uint64, as protobuf does)."""
    value &= (1 << 64) - 1
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _tag(number: int, wire: int) -> bytes:
    return varint_bytes((number << 3) | wire)


# --------------------------------------------------------------------------------------------
# the batch matrix and its keep-mask


@dataclass
class Piece:
    """Columns ``[start, start + width)`` of the batch matrix that one part of a field fills;
    each row keeps its first ``lengths[i]`` of them (``None``: all ``width``)."""

    start: int
    width: int
    lengths: np.ndarray | None = None

    def row_lengths(self, m: int) -> np.ndarray:
        return np.full(m, self.width, np.int64) if self.lengths is None else self.lengths


def _fill_const(mat: np.ndarray, col: int, data: bytes) -> None:
    mat[:, col : col + len(data)] = np.frombuffer(data, np.uint8)


def _normalise(pieces: list[Piece]) -> list[Piece]:
    """Pieces whose rows all keep the same length become fixed; adjacent fixed pieces merge."""
    out: list[Piece] = []
    for p in pieces:
        if p.lengths is not None:
            lo, hi = int(p.lengths.min()), int(p.lengths.max())
            if lo == hi:
                p = Piece(p.start, lo)
        if p.width == 0:
            continue
        last = out[-1] if out else None
        if p.lengths is None and last is not None and last.lengths is None and last.start + last.width == p.start:
            out[-1] = Piece(last.start, last.width + p.width)
        else:
            out.append(p)
    return out


def _void_columns(mat: np.ndarray, start: int, width: int) -> np.ndarray:
    """Columns [start, start + width) of each row of a C-order uint8 matrix as one |V<width>
    item per row (a view, no copy)."""
    return np.ndarray(shape=(mat.shape[0],), dtype=np.dtype((np.void, width)), buffer=mat,
                      offset=start, strides=(mat.strides[0],))


def void_windows(buf: np.ndarray, width: int) -> np.ndarray:
    """Every `width`-byte window of a 1-D uint8 buffer as |V<width> items at stride 1 (a view)."""
    return np.ndarray(shape=(buf.size - width + 1,), dtype=np.dtype((np.void, width)), buffer=buf,
                      offset=0, strides=(1,))


def place(out: np.ndarray, positions: np.ndarray, mat: np.ndarray, start: int, width: int,
          lengths: np.ndarray | None) -> None:
    """``out[positions[i] : positions[i] + k] = mat[i, start : start + k]`` for every row i, with
    ``k = lengths[i]`` (or ``width``): one fancy-index copy per distinct length."""
    m = mat.shape[0]
    if m == 0 or width == 0:
        return
    if lengths is None:
        void_windows(out, width)[positions] = _void_columns(mat, start, width)
        return
    counts = np.bincount(lengths, minlength=width + 1)
    for k in np.flatnonzero(counts[1:]) + 1:
        k = int(k)
        rows = np.flatnonzero(lengths == k)
        void_windows(out, k)[positions[rows]] = _void_columns(mat, start, k)[rows]


def flatten_into(out: np.ndarray, at: int, mat: np.ndarray, pieces: Sequence[Piece]) -> np.ndarray:
    """Write each row's kept bytes of every piece, row after row, to ``out[at:]``; return the
    rows' lengths. (The result equals ``mat[keep_mask]`` for the pieces' keep-mask.)"""
    m = mat.shape[0]
    pieces = _normalise(list(pieces))
    lengths = np.zeros(m, np.int64)
    for p in pieces:
        lengths += p.row_lengths(m)
    pos = np.empty(m, np.int64)
    pos[0] = 0
    np.cumsum(lengths[:-1], out=pos[1:])
    # a window view over just this batch's bytes: numpy's fancy assignment checks the whole
    # destination array for overlap, so a view of all of `out` would cost O(len(out)) per call
    out = out[at : at + int(pos[-1] + lengths[-1])]
    for i, p in enumerate(pieces):
        place(out, pos, mat, p.start, p.width, p.lengths)
        if i + 1 < len(pieces):
            pos += p.row_lengths(m)
    return lengths


# --------------------------------------------------------------------------------------------
# fields


class Field:
    """One field of a message type, over a column of messages. ``number`` orders the fields.

    ``max_width`` bounds the bytes the field takes in one message; ``write`` fills the batch
    matrix's columns from ``col`` for rows ``rows`` and returns the contiguous pieces it wrote
    (widths summing to the columns used, at most ``max_width``) and which bytes of them count."""

    number: int

    def max_width(self) -> int:
        raise NotImplementedError

    def write(self, mat: np.ndarray, col: int, rows: slice) -> list[Piece]:
        raise NotImplementedError


def _column(values, dtype) -> np.ndarray:
    """A 1-D column, or a 0-d scalar that applies to every message."""
    arr = np.asarray(values)
    if arr.ndim > 1:
        raise ValueError(f"a column must be 1-D, got shape {arr.shape}")
    return arr.astype(dtype) if arr.ndim == 0 else np.ascontiguousarray(arr, dtype=dtype)


def _rows(arr: np.ndarray, rows: slice, m: int) -> np.ndarray:
    """The batch's rows of a column; a scalar column stands for every message."""
    return np.broadcast_to(arr, (m,)) if arr.ndim == 0 else arr[rows]


def _write_varints(mat: np.ndarray, col: int, v: np.ndarray) -> tuple[np.ndarray, int]:
    """Varints of uint64 `v` into columns from `col`: (their lengths (1..10), the longest)."""
    m = v.shape[0]
    lengths = np.ones(m, np.int64)
    vmax = int(v.max()) if m else 0
    width = 1
    while width < 10 and vmax >= 1 << (7 * width):
        lengths += v >= np.uint64(1 << (7 * width))
        width += 1
    rest = v.copy()
    for k in range(width):
        byte = (rest & np.uint64(0x7F)).astype(np.uint8)
        if k + 1 < width:
            byte |= (lengths > k + 1).view(np.uint8) << 7
            rest >>= np.uint64(7)
        mat[:, col + k] = byte
    return lengths, width


class Varint(Field):
    """int64 / uint64 / enum / bool (varint wire type); 0 is omitted; a scalar applies to all."""

    def __init__(self, number: int, values, *, dtype=np.int64):
        self.number = number
        self.values = _column(values, dtype)
        self.tag = _tag(number, _WIRE_VARINT)

    def max_width(self):
        return len(self.tag) + 10

    def write(self, mat, col, rows):
        m = mat.shape[0]
        v = _rows(self.values, rows, m)
        v = v.view(np.uint64) if v.dtype == np.int64 else v.astype(np.uint64)
        t = len(self.tag)
        _fill_const(mat, col, self.tag)
        lengths, width = _write_varints(mat, col + t, v)
        return [Piece(col, t + width, np.where(v != 0, lengths + t, 0))]


class _FixedScalar(Field):
    dtype: str
    wire: int

    def __init__(self, number: int, values):
        self.number = number
        self.values = _column(values, self.dtype)
        self.tag = _tag(number, self.wire)

    def max_width(self):
        return len(self.tag) + np.dtype(self.dtype).itemsize

    def write(self, mat, col, rows):
        m = mat.shape[0]
        v = _rows(self.values, rows, m)
        size, t = v.dtype.itemsize, len(self.tag)
        _fill_const(mat, col, self.tag)
        bits = mat[:, col + t : col + t + size].view(v.dtype)  # (m, 1) view of the value bytes
        bits[:, 0] = v
        zero = v.view(np.uint64 if size == 8 else np.uint32) == 0
        if not zero.any():
            return [Piece(col, t + size)]
        return [Piece(col, t + size, np.where(zero, 0, t + size))]


class Double(_FixedScalar):
    """double; +0.0 is omitted (proto3), -0.0 and NaN are written."""

    dtype, wire = "<f8", _WIRE_I64


class Float(_FixedScalar):
    dtype, wire = "<f4", _WIRE_I32


class Fixed32(_FixedScalar):
    dtype, wire = "<u4", _WIRE_I32


class PackedDoubles(Field):
    """repeated double, ``count`` values in every message, written packed.

    ``values`` is n x k; with ``index`` (k positions in 0..count-1) its columns go to those
    positions and the others are 0 (e.g. a covariance matrix given by its diagonal)."""

    def __init__(self, number: int, values, *, count: int | None = None, index: Sequence[int] | None = None):
        self.number = number
        self.values = np.asarray(values, dtype="<f8")
        if self.values.ndim != 2:
            raise ValueError("PackedDoubles needs an n x k array")
        self.count = self.values.shape[1] if count is None else count
        self.index = None if index is None else list(index)
        if self.index is None and self.count != self.values.shape[1]:
            raise ValueError("count differs from the columns given and no index places them")
        self.prefix = _tag(number, _WIRE_LEN) + varint_bytes(8 * self.count)

    def max_width(self):
        return len(self.prefix) + 8 * self.count if self.count else 0

    def write(self, mat, col, rows):
        if self.count == 0:
            return []
        t = len(self.prefix)
        _fill_const(mat, col, self.prefix)
        doubles = mat[:, col + t : col + t + 8 * self.count].view("<f8")  # (m, count), unaligned
        if self.index is None:
            doubles[:] = self.values[rows]
        else:
            doubles[:] = 0.0
            doubles[:, self.index] = self.values[rows]
        return [Piece(col, t + 8 * self.count)]


class ConstBytes(Field):
    """A string or bytes field with the same value in every message (omitted when empty)."""

    def __init__(self, number: int, value: str | bytes):
        self.number = number
        value = value.encode() if isinstance(value, str) else bytes(value)
        self.encoded = _tag(number, _WIRE_LEN) + varint_bytes(len(value)) + value if value else b""

    def max_width(self):
        return len(self.encoded)

    def write(self, mat, col, rows):
        if not self.encoded:
            return []
        _fill_const(mat, col, self.encoded)
        return [Piece(col, len(self.encoded))]


class ConstEncoded(ConstBytes):
    """Already-encoded bytes of one or more fields, the same in every message.

    ``number`` places them among the other fields (the first field number they hold); typically
    ``Msg(constant fields...).SerializeToString()`` from the generated class."""

    def __init__(self, number: int, encoded: bytes):
        self.number = number
        self.encoded = bytes(encoded)


class FixedBytes(Field):
    """A bytes field with a per-message value of one fixed width: an n x w uint8 array, or any
    n x k array taken as its little-endian bytes."""

    def __init__(self, number: int, values: np.ndarray):
        self.number = number
        v = np.ascontiguousarray(values)
        self.values = v.view(np.uint8).reshape(v.shape[0], -1)
        w = self.values.shape[1]
        self.prefix = _tag(number, _WIRE_LEN) + varint_bytes(w) if w else b""

    def max_width(self):
        return len(self.prefix) + self.values.shape[1]

    def write(self, mat, col, rows):
        w = self.values.shape[1]
        if w == 0:
            return []
        t = len(self.prefix)
        _fill_const(mat, col, self.prefix)
        mat[:, col + t : col + t + w] = self.values[rows]
        return [Piece(col, t + w)]


class Nested(Field):
    """A message-typed field made of other fields; written in every message, even when empty."""

    def __init__(self, number: int, fields: Iterable[Field]):
        self.number = number
        self.fields = sorted(fields, key=lambda f: f.number)
        self.tag = _tag(number, _WIRE_LEN)
        self.inner_width = sum(f.max_width() for f in self.fields)
        self.header_width = len(self.tag) + len(varint_bytes(self.inner_width))

    def max_width(self):
        return self.header_width + self.inner_width

    def write(self, mat, col, rows):
        m = mat.shape[0]
        inner: list[Piece] = []
        c = col + self.header_width
        for f in self.fields:
            pieces = f.write(mat, c, rows)
            inner.extend(pieces)
            c += sum(p.width for p in pieces)
        size = np.zeros(m, np.int64)
        for p in inner:
            size += p.row_lengths(m)
        t = len(self.tag)
        _fill_const(mat, col, self.tag)
        lengths, _ = _write_varints(mat, col + t, size.view(np.uint64))
        # the header keeps its reserved width so the inner pieces stay where they were written
        return [Piece(col, self.header_width, lengths + t)] + inner


class TimestampNs(Nested):
    """google.protobuf.Timestamp from int64 nanoseconds since the epoch (nanos in [0, 1e9))."""

    def __init__(self, number: int, time_ns):
        ns = _column(time_ns, np.int64)
        seconds, nanos = np.divmod(ns, _NS_PER_S)
        super().__init__(number, [Varint(1, seconds), Varint(2, nanos)])


def encode_messages(n: int, fields: Iterable[Field]) -> tuple[np.ndarray, np.ndarray]:
    """Encode n messages: (payload uint8 array, offsets int64 of n + 1 message boundaries)."""
    fields = sorted(fields, key=lambda f: f.number)
    numbers = [f.number for f in fields]
    if len(set(numbers)) != len(numbers):
        raise ValueError(f"field numbers repeat: {numbers}")
    width = sum(f.max_width() for f in fields)
    offsets = np.zeros(n + 1, np.int64)
    # room for the longest possible messages: pages never written are never touched, so the
    # over-allocation costs address space only
    out = np.empty(n * width, np.uint8)
    mat = np.empty((min(n, _BATCH), width), np.uint8)
    at = 0
    for start in range(0, n, _BATCH):
        rows = slice(start, min(n, start + _BATCH))
        batch = mat[: rows.stop - rows.start]
        pieces: list[Piece] = []
        col = 0
        for f in fields:  # each field right after the previous one's widest row in this batch
            written = f.write(batch, col, rows)
            pieces.extend(written)
            col += sum(p.width for p in written)
        lengths = flatten_into(out, at, batch, pieces)
        offsets[rows.start + 1 : rows.stop + 1] = lengths
        at += int(lengths.sum())
    np.cumsum(offsets, out=offsets)
    return out[:at], offsets
