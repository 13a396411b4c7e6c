"""Seeded mutators over every input kind gliderlog reads, batches of mutants, and the checks a run must pass.

Shared by `tests/test_fuzz.py` (about a thousand mutants in CI) and `benchmarks/fuzz.py` (the long run).

A mutator is a deterministic function `(data, rng, ctx) -> bytes`: the same bytes, generator state and
context give the same mutant, so a failure is replayed from (source, mutation, seed) alone. Every
mutator knows the layout of its input kind:

* `binary` (.dbd .ebd .sbd .tbd .mbd .nbd): ASCII header (`num_ascii_tags` lines), perhaps an inline
  sensor list, 16 known bytes, then cycles. Bit flips, zeroed blocks, inserted/deleted bytes land past
  the header (the header has mutators of its own); truncation may cut anywhere, the header included.
* `lz4` (.dcd .ecd .scd .tcd .mcd .ncd): mutated either as the compressed stream (`stream.*`) or as
  the plain file, decompressed, mutated as `binary`, recompressed into fresh 32 KiB blocks.
* `cac` / `ccc`: sensor-list caches, text lines / the same LZ4-framed.
* `dba`: the ASCII header, three label lines, space-separated numbers.
* `csv`: dbd2csv output (a header row of sensor names) or a mapped export.

`build_batch` writes N mutants into one folder, each in a subfolder of its own (so names never clash)
with the cache folder its log needs (usually clean, sometimes damaged, sometimes missing), and returns
the manifest. `check_run` says which of the suite's invariants a `process` or `watch` run broke.
"""

from __future__ import annotations

import collections
import hashlib
import json
import os
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import lz4.block
import numpy as np

BINARY_EXTS = {p + s for p in "demnst" for s in ("bd", "cd")}
LOG_KINDS = ("binary", "lz4", "dba", "csv")
BLOCK = 32 * 1024  # decompressed size of a Slocum LZ4 block
MAX_UP = 6  # deepest `../` chain a name mutator writes; callers put --out deeper than MAX_UP + 2 in their sandbox
OLD_S = 2 * 86400.0  # mutants are dated this far back: settled, and older than watch's one-day grace for streams still arriving
COUNT_KEYS = ("sensors_per_cycle", "total_num_sensors", "num_ascii_tags", "state_bytes_per_cycle", "num_label_lines",
              "num_segments")
NAME_KEYS = ("full_filename", "filename", "segment_filename_0", "the8x3_filename")
LONG_NAME = re.compile(rb"^(?P<glider>.+)-(?P<rest>\d{4}-\d{1,3}-\d+-\d+)$")


@dataclass(frozen=True)
class Ctx:
    """What a mutator may need beyond the bytes: where an absolute-path name may point (inside the sandbox)."""

    abs_root: str = "/nonexistent-gliderlog-fuzz"


# ----------------------------------------------------------------------------------------------
# layout helpers


def input_kind(path: Path, head: bytes | None = None) -> str | None:
    """binary, lz4, cac, ccc, dba, csv; None for anything else (notes, truth tables)."""
    ext = path.suffix[1:].lower()
    if ext in BINARY_EXTS:
        return "lz4" if ext.endswith("cd") else "binary"
    if ext in ("cac", "ccc", "csv"):
        return ext
    if head is None:
        with path.open("rb") as f:
            head = f.read(256)
    first = head.split(b"\n", 1)[0]
    return "dba" if first.startswith(b"dbd_label:") and b"DBD_ASC" in first else None


def lz4_decode(raw: bytes) -> bytes | None:
    """The plain content of a Slocum LZ4 stream ([uint16 BE length][raw LZ4 block]...), None if damaged."""
    out, pos = [], 0
    while pos < len(raw):
        if pos + 2 > len(raw):
            return None
        (n,) = struct.unpack_from(">H", raw, pos)
        if n == 0 or pos + 2 + n > len(raw):
            return None
        try:
            out.append(lz4.block.decompress(raw[pos + 2:pos + 2 + n], uncompressed_size=BLOCK))
        except lz4.block.LZ4BlockError:
            return None
        pos += 2 + n
    return b"".join(out)


def lz4_encode(plain: bytes) -> bytes:
    """`plain` in the Slocum framing, 32 KiB per block (a block compresses to under 64 KiB, as the length field needs)."""
    parts = []
    for at in range(0, len(plain), BLOCK):
        block = lz4.block.compress(plain[at:at + BLOCK], store_size=False)
        parts.append(struct.pack(">H", len(block)) + block)
    return b"".join(parts)


def header_spans(plain: bytes) -> tuple[list[tuple[int, int]], int]:
    """(start, end) of each `key: value` header line and the offset just past the header.

    Tolerant where `parse_ascii_header` is strict: it stops at the first line that is not a header line,
    so it also finds the header of a file whose header is already damaged.
    """
    spans, pos, n = [], 0, None
    while (n is None or len(spans) < n) and len(spans) < 200:
        end = plain.find(b"\n", pos)
        if end < 0 or b":" not in plain[pos:end]:
            break
        spans.append((pos, end))
        key, _, value = plain[pos:end].partition(b":")
        pos = end + 1
        if key.strip() == b"num_ascii_tags":
            try:
                n = int(value)
            except ValueError:
                break
    return spans, pos


def header_fields(plain: bytes) -> dict[str, tuple[int, int]]:
    """Header key -> (start, end) of its value (after the colon and the blanks), within `plain`."""
    spans, _ = header_spans(plain)
    out = {}
    for s, e in spans:
        line = plain[s:e]
        colon = line.index(b":")
        v = colon + 1
        while v < len(line) and line[v:v + 1] in (b" ", b"\t"):
            v += 1
        out[line[:colon].strip().decode("latin-1")] = (s + v, e)
    return out


def header_value(plain: bytes, key: str) -> str | None:
    f = header_fields(plain).get(key)
    return None if f is None else plain[f[0]:f[1]].decode("latin-1").strip()


def set_header_value(plain: bytes, key: str, value: bytes) -> bytes:
    f = header_fields(plain).get(key)
    return plain if f is None else plain[:f[0]] + value + plain[f[1]:]


def line_starts(data: bytes) -> np.ndarray:
    """Offset of the start of every line (vectorised: the files are megabytes of text)."""
    nl = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
    return np.concatenate(([0], nl + 1))[: len(nl) + (0 if data.endswith(b"\n") else 1)]


def _splice_lines(data: bytes, picks: dict[int, bytes], starts: np.ndarray) -> bytes:
    """`data` with the lines numbered in `picks` replaced (each new line given without its newline)."""
    out, at = [], 0
    for i in sorted(picks):
        s = int(starts[i])
        e = data.find(b"\n", s)
        e = len(data) if e < 0 else e
        out += [data[at:s], picks[i]]
        at = e
    out.append(data[at:])
    return b"".join(out)


def _pos(rng, lo: int, hi: int) -> int:
    """A position in [lo, hi), falling back to [0, hi) when the range past the header is empty."""
    if hi <= lo:
        lo = 0
    return int(rng.integers(lo, max(hi, lo + 1)))


# ----------------------------------------------------------------------------------------------
# values a damaged header or data line may hold


def _hostile_names(ctx: Ctx) -> list[bytes]:
    tail = b"x-2016-252-1-0"
    names = [b"../" * k + b"elsewhere/" + tail for k in range(1, MAX_UP + 1)]
    names += [b"../" * k + tail for k in range(1, MAX_UP + 1)]
    names += [
        ctx.abs_root.encode() + b"/" + tail,  # absolute: pathlib joins it as the whole path
        b"x\x00y-2016-252-1-0",  # NUL: every OS call on the path raises ValueError
        b"a" * 300 + b"-2016-252-1-0",  # longer than a file name may be (255)
        b"-2016-252-1-0",  # empty glider
        b"sub/dir-2016-252-1-0",
        b"..-2016-252-1-0",
        b".",
        b"..",
        b"",
        b"x-0000-000-0-0",
        b"x-9999-999-99999999999999999999-0",
        b"spaced glider-2016-252-1-0",
    ]
    return names


def _garbage(rng, ctx: Ctx) -> bytes:
    fixed = [b"99999999999999999999", b"-1", b"-99999999", b"abc", b"", b"nan", b"1e308", b"0", b"0x7fffffff",
             b"../../x", b"\x00", b"a" * 300, ctx.abs_root.encode() + b"/x", b"\r", b"\xff\xfe"]
    if rng.random() < 0.3:
        n = int(rng.integers(1, 41))
        raw = rng.integers(0, 256, n, dtype=np.uint8)
        raw[raw == 10] = 32  # a newline would change the header's line count: that is another mutation
        return raw.tobytes()
    return fixed[int(rng.integers(len(fixed)))]


ABSURD = [b"99999999", b"2147483648", b"9223372036854775808", b"-1", b"-99999999", b"0", b"abc", b"1e9", b"0x10",
          b"", b"3.5", b"99999999999999999999999999999999"]
BAD_TIMES = [0.0, 1.0, -1.4832e9, float("nan"), 1e308, -1e308, float("inf"), 4.1e9, 1e18, -1.0]  # -1.4832e9: 1923
BAD_TIME_TEXT = [b"0", b"1", b"-1483200000", b"1e12", b"-5", b"NaN", b"inf", b"abc", b"", b"1e308"]
BAD_CELLS = [b"NaN", b"1e308", b"-1e308", b"-0", b"abc", b"1e999", b"inf", b"-inf", b"", b"0", b"69696969",
             b"--1", b"1.2.3", b"\x00", b"0x1F"]


# ----------------------------------------------------------------------------------------------
# byte-level mutators (any kind; `start` is where they may begin: past the header for Slocum files)


def m_bitflip(data: bytes, rng, ctx: Ctx, start: int = 0) -> bytes:
    if not data:
        return data
    a = np.frombuffer(data, np.uint8).copy()
    n = int(rng.integers(1, 17))
    pos = rng.integers(start if start < len(a) else 0, len(a), n)
    np.bitwise_xor.at(a, pos, (1 << rng.integers(0, 8, n)).astype(np.uint8))
    return a.tobytes()


def m_truncate(data: bytes, rng, ctx: Ctx, start: int = 0) -> bytes:
    """Cut anywhere: a quarter of the cuts fall inside the header."""
    if len(data) < 2:
        return b""
    if start > 0 and rng.random() < 0.25:
        return data[: int(rng.integers(0, start))]
    return data[: _pos(rng, start, len(data))]


def m_zero_block(data: bytes, rng, ctx: Ctx, start: int = 0) -> bytes:
    n = int(min(len(data), rng.choice([1, 2, 8, 64, 512, 4096, 32768])))
    at = _pos(rng, start, len(data) - n + 1)
    return data[:at] + bytes(n) + data[at + n:]


def m_insert(data: bytes, rng, ctx: Ctx, start: int = 0) -> bytes:
    n = int(rng.choice([1, 2, 3, 7, 16, 64, 1000]))
    at = _pos(rng, start, len(data) + 1)
    return data[:at] + rng.integers(0, 256, n, dtype=np.uint8).tobytes() + data[at:]


def m_delete(data: bytes, rng, ctx: Ctx, start: int = 0) -> bytes:
    n = int(rng.choice([1, 2, 3, 7, 16, 64, 1000]))
    at = _pos(rng, start, len(data))
    return data[:at] + data[at + n:]


BYTE_MUTATORS = {"bitflip": m_bitflip, "truncate": m_truncate, "zero_block": m_zero_block, "insert": m_insert,
                 "delete": m_delete}


# ----------------------------------------------------------------------------------------------
# Slocum header mutators (binary plain content and DBA)


def m_header_value(data: bytes, rng, ctx: Ctx) -> bytes:
    """One header value replaced by garbage: huge, negative, non-numeric, a path, NUL, 300 characters..."""
    fields = [k for k in header_fields(data) if k != "dbd_label"]
    if not fields:
        return m_truncate(data, rng, ctx)
    return set_header_value(data, fields[int(rng.integers(len(fields)))], _garbage(rng, ctx))


def m_absurd_count(data: bytes, rng, ctx: Ctx) -> bytes:
    keys = [k for k in COUNT_KEYS if k in header_fields(data)]
    if not keys:
        return m_header_value(data, rng, ctx)
    for k in rng.choice(keys, size=int(rng.integers(1, min(2, len(keys)) + 1)), replace=False):
        data = set_header_value(data, str(k), ABSURD[int(rng.integers(len(ABSURD)))])
    return data


def m_name(data: bytes, rng, ctx: Ctx) -> bytes:
    """The long name (full_filename, or DBA filename and segment_filename_0) made hostile: traversal, absolute, NUL..."""
    names = _hostile_names(ctx)
    new = names[int(rng.integers(len(names)))]
    present = [k for k in NAME_KEYS[:3] if k in header_fields(data)]
    for k in present:
        data = set_header_value(data, k, new)
    return data if present else m_header_value(data, rng, ctx)


def byte_order(plain: bytes, start: int) -> str:
    """From the known bytes (`s a 0x1234 ...`) after the header; little when they cannot be found."""
    be, le = plain.find(b"sa\x12\x34", start), plain.find(b"sa\x34\x12", start)
    if be >= 0 and (le < 0 or be < le):
        return "big"
    return "little"


def time_offsets(plain: bytes, start: int, order: str) -> np.ndarray:
    """Byte offsets of float64 values that look like Unix times (2001..2036), any alignment (cycles are packed)."""
    dt = np.dtype("<f8" if order == "little" else ">f8")
    hits = []
    for phase in range(8):
        n = (len(plain) - start - phase) // 8
        if n <= 0:
            continue
        v = np.frombuffer(plain, dtype=dt, count=n, offset=start + phase)
        hits.append(start + phase + 8 * np.flatnonzero((v > 1.0e9) & (v < 2.1e9)))
    return np.sort(np.concatenate(hits)) if hits else np.array([], dtype=np.int64)


def m_bad_time(data: bytes, rng, ctx: Ctx) -> bytes:
    """A record's timestamp made 0, 1923, NaN, 1e308, 2100...: the first record's half the time (it names deployments)."""
    _, end = header_spans(data)
    order = byte_order(data, end)
    offs = time_offsets(data, end + 16, order)
    if not len(offs):
        return m_bitflip(data, rng, ctx, end)
    a = bytearray(data)
    fmt = "<d" if order == "little" else ">d"
    for _ in range(int(rng.integers(1, 4))):
        at = int(offs[0] if rng.random() < 0.5 else offs[int(rng.integers(len(offs)))])
        struct.pack_into(fmt, a, at, BAD_TIMES[int(rng.integers(len(BAD_TIMES)))])
    return bytes(a)


def _past_header(fn):
    def mutate(data: bytes, rng, ctx: Ctx) -> bytes:
        return fn(data, rng, ctx, header_spans(data)[1])
    mutate.__name__ = fn.__name__
    return mutate


SLOCUM_BINARY = {name: _past_header(fn) for name, fn in BYTE_MUTATORS.items()} | {
    "header_value": m_header_value, "absurd_count": m_absurd_count, "name": m_name, "bad_time": m_bad_time,
}


# ----------------------------------------------------------------------------------------------
# text mutators: DBA, CSV, caches


def _data_lines(data: bytes, first: int) -> tuple[np.ndarray, np.ndarray]:
    starts = line_starts(data)
    return starts, np.arange(first, len(starts))


def _cells(data: bytes, rng, ctx: Ctx, first: int, sep: bytes, values: list[bytes], column: int | None = None,
           k: int | None = None) -> bytes:
    """k random cells of the data lines (from line `first`) set to one of `values` (in `column` if given)."""
    starts, rows = _data_lines(data, first)
    if not len(rows):
        return m_truncate(data, rng, ctx)
    k = k or int(rng.integers(1, 21))
    picks = {}
    for i in rng.choice(rows, size=min(k, len(rows)), replace=False):
        s = int(starts[i])
        e = data.find(b"\n", s)
        line = data[s:len(data) if e < 0 else e]
        cells = line.split(sep)
        j = column if column is not None and column < len(cells) else int(rng.integers(len(cells)))
        cells[j] = values[int(rng.integers(len(values)))]
        picks[int(i)] = sep.join(cells)
    return _splice_lines(data, picks, starts)


def _drop_cells(data: bytes, rng, ctx: Ctx, first: int, sep: bytes) -> bytes:
    """Some data lines lose (or gain) fields: a row shorter or longer than the label line."""
    starts, rows = _data_lines(data, first)
    if not len(rows):
        return m_truncate(data, rng, ctx)
    picks = {}
    for i in rng.choice(rows, size=min(int(rng.integers(1, 6)), len(rows)), replace=False):
        s = int(starts[i])
        e = data.find(b"\n", s)
        cells = data[s:len(data) if e < 0 else e].split(sep)
        if rng.random() < 0.8 and len(cells) > 1:
            for _ in range(int(rng.integers(1, min(5, len(cells))))):
                del cells[int(rng.integers(len(cells)))]
        else:
            cells += [b"1"] * int(rng.integers(1, 4))
        picks[int(i)] = sep.join(cells)
    return _splice_lines(data, picks, starts)


def _dba_first_data_line(data: bytes) -> tuple[int, list[bytes]]:
    """(index of the first data line, the label line's names) of a DBA file."""
    spans, _ = header_spans(data)
    labels = len(spans)
    names_end = data.find(b"\n", spans[-1][1] + 1) if spans else -1
    names = data[spans[-1][1] + 1:names_end].split() if spans and names_end > 0 else []
    return labels + 3, names


def dba_numbers(data, rng, ctx):
    first, _ = _dba_first_data_line(data)
    return _cells(data, rng, ctx, first, b" ", BAD_CELLS)


def dba_time(data, rng, ctx):
    """Time column values made 0, 1923, 1e12, text...: the first data row's half the time."""
    first, names = _dba_first_data_line(data)
    clocks = [i for i, n in enumerate(names) if n in (b"m_present_time", b"sci_m_present_time")]
    if not clocks:
        return dba_numbers(data, rng, ctx)
    col = clocks[int(rng.integers(len(clocks)))]
    if rng.random() < 0.5:
        starts = line_starts(data)
        if first < len(starts):
            s = int(starts[first])
            e = data.find(b"\n", s)
            cells = data[s:len(data) if e < 0 else e].split(b" ")
            if col < len(cells):
                cells[col] = BAD_TIME_TEXT[int(rng.integers(len(BAD_TIME_TEXT)))]
                return _splice_lines(data, {first: b" ".join(cells)}, starts)
    return _cells(data, rng, ctx, first, b" ", BAD_TIME_TEXT, column=col)


def dba_drop_columns(data, rng, ctx):
    first, _ = _dba_first_data_line(data)
    return _drop_cells(data, rng, ctx, first, b" ")


def dba_labels(data, rng, ctx):
    """The name, unit or size line damaged: a name dropped or duplicated, a size not a number, the clock renamed."""
    spans, _ = header_spans(data)
    starts = line_starts(data)
    base = len(spans)
    if base + 2 >= len(starts):
        return m_truncate(data, rng, ctx)
    which = int(rng.integers(3))
    i = base + which
    s = int(starts[i])
    cells = data[s:data.find(b"\n", s)].split(b" ")
    choice = int(rng.integers(4))
    j = int(rng.integers(max(len(cells) - 1, 1)))
    if choice == 0:
        del cells[j]
    elif choice == 1:
        cells.insert(j, cells[j])
    elif choice == 2:
        cells[j] = b"x" if which == 2 else b"m_present_time"
    else:
        cells = [c.replace(b"present_time", b"presnt_time") for c in cells]
    return _splice_lines(data, {i: b" ".join(cells)}, starts)


DBA = {"truncate": m_truncate, "bitflip": _past_header(m_bitflip), "header_value": m_header_value,
       "absurd_count": m_absurd_count, "name": m_name, "numbers": dba_numbers, "time": dba_time,
       "drop_columns": dba_drop_columns, "labels": dba_labels}


def _csv_header(data: bytes) -> list[bytes]:
    return data.split(b"\n", 1)[0].split(b",")


def csv_columns(data, rng, ctx):
    """The header row: a column dropped, renamed, duplicated, the clock removed, or one added."""
    cols = _csv_header(data)
    j = int(rng.integers(len(cols)))
    choice = int(rng.integers(5))
    if choice == 0 and len(cols) > 1:
        del cols[j]
    elif choice == 1:
        cols[j] = b"not_a_sensor"
    elif choice == 2:
        cols.insert(j, cols[j])
    elif choice == 3:
        cols = [c for c in cols if c not in (b"m_present_time", b"sci_m_present_time", b"timeofday")] or [b"x"]
    else:
        cols.append(b"extra")
    nl = data.find(b"\n")
    return b",".join(cols) + (data[nl:] if nl >= 0 else b"")


def csv_values(data, rng, ctx):
    return _cells(data, rng, ctx, 1, b",", BAD_CELLS)


def _csv_column(data: bytes, names: tuple[bytes, ...]) -> int | None:
    cols = [c.strip() for c in _csv_header(data)]
    hits = [i for i, c in enumerate(cols) if c in names]
    return hits[0] if hits else None


def csv_gps_sentinel(data, rng, ctx):
    """69696969: the glider's 'no fix' value, written where a position belongs."""
    col = _csv_column(data, (b"m_gps_lat", b"m_gps_lon", b"latitude", b"longitude", b"m_lat", b"m_lon"))
    if col is None:
        return csv_values(data, rng, ctx)
    return _cells(data, rng, ctx, 1, b",", [b"69696969", b"696969.69", b"-69696969"], column=col,
                  k=int(rng.integers(1, 50)))


def csv_time(data, rng, ctx):
    col = _csv_column(data, (b"m_present_time", b"sci_m_present_time", b"timeofday"))
    if col is None:
        return csv_values(data, rng, ctx)
    k = 1 if rng.random() < 0.5 else int(rng.integers(2, 30))
    if k == 1:  # the first row: it names the deployment
        starts = line_starts(data)
        if len(starts) > 1:
            s = int(starts[1])
            e = data.find(b"\n", s)
            cells = data[s:len(data) if e < 0 else e].split(b",")
            if col < len(cells):
                cells[col] = BAD_TIME_TEXT[int(rng.integers(len(BAD_TIME_TEXT)))]
                return _splice_lines(data, {1: b",".join(cells)}, starts)
    return _cells(data, rng, ctx, 1, b",", BAD_TIME_TEXT, column=col, k=k)


def csv_drop_fields(data, rng, ctx):
    return _drop_cells(data, rng, ctx, 1, b",")


CSV = {"truncate": m_truncate, "bitflip": m_bitflip, "columns": csv_columns, "values": csv_values,
       "gps_sentinel": csv_gps_sentinel, "time": csv_time, "drop_fields": csv_drop_fields}


def cac_drop_lines(data, rng, ctx):
    starts = line_starts(data)
    if len(starts) < 2:
        return b""
    drop = set(int(i) for i in rng.choice(len(starts), size=int(rng.integers(1, min(6, len(starts)))), replace=False))
    lines = data.split(b"\n")
    return b"\n".join(l for i, l in enumerate(lines) if i not in drop)


def cac_garble_lines(data, rng, ctx):
    """`s: T <global#> <in-file#> <bytes> <name> <units>`: a field made wrong (sizes 3, 99, -1, x; names empty...)."""
    starts = line_starts(data)
    if not len(starts):
        return data
    picks = {}
    for i in rng.choice(len(starts), size=min(int(rng.integers(1, 6)), len(starts)), replace=False):
        s = int(starts[i])
        e = data.find(b"\n", s)
        cells = data[s:len(data) if e < 0 else e].split()
        if not cells:
            continue
        j = int(rng.integers(len(cells)))
        cells[j] = [b"3", b"99", b"-1", b"x", b"", b"99999999", b"F", b"T"][int(rng.integers(8))]
        picks[int(i)] = b" ".join(cells)
    return _splice_lines(data, picks, starts)


CAC = {"drop_lines": cac_drop_lines, "garble_lines": cac_garble_lines, "truncate": m_truncate, "bitflip": m_bitflip,
       "empty": lambda d, r, c: b""}


def _via_plain(fn):
    """Decompress an LZ4 stream, mutate the plain bytes, recompress; a stream that does not decompress is mutated as bytes."""
    def mutate(data: bytes, rng, ctx: Ctx) -> bytes:
        plain = lz4_decode(data)
        if plain is None:
            return m_bitflip(data, rng, ctx)
        return lz4_encode(fn(plain, rng, ctx))
    return mutate


LZ4 = {f"stream.{k}": fn for k, fn in BYTE_MUTATORS.items()} | {k: _via_plain(fn) for k, fn in SLOCUM_BINARY.items()}
CCC = {f"stream.{k}": fn for k, fn in BYTE_MUTATORS.items()} | {k: _via_plain(fn) for k, fn in CAC.items()}
MUTATORS: dict[str, dict] = {"binary": SLOCUM_BINARY, "lz4": LZ4, "dba": DBA, "csv": CSV, "cac": CAC, "ccc": CCC}


def mutate(data: bytes, kind: str, mutation: str, seed, ctx: Ctx = Ctx()) -> bytes:
    """The mutant of `data`: replay a manifest entry with its kind, mutation and seed."""
    return MUTATORS[kind][mutation](data, np.random.default_rng(seed), ctx)


# ----------------------------------------------------------------------------------------------
# sources and batches


@dataclass(frozen=True)
class Source:
    path: Path
    kind: str  # binary, lz4, dba, csv
    caches: tuple[Path, ...] = ()  # the sensor-list cache files of its CRC found beside or above it (.cac and/or .ccc)


def _plain_head(path: Path, kind: str) -> bytes:
    raw = path.read_bytes()
    if kind == "lz4":
        if len(raw) < 2:
            return b""
        n = struct.unpack_from(">H", raw)[0]
        try:
            return lz4.block.decompress(raw[2:2 + n], uncompressed_size=BLOCK)
        except lz4.block.LZ4BlockError:
            return b""
    return raw[:65536]


def collect_sources(roots: list[Path]) -> list[Source]:
    """Every log under `roots` (sorted: the batches are deterministic), with the caches its header asks for."""
    sources = []
    for root in roots:
        for path in sorted(p for p in Path(root).rglob("*") if p.is_file()):
            if any(part.lower() == "cache" for part in path.relative_to(root).parts[:-1]):
                continue
            kind = input_kind(path)
            if kind not in LOG_KINDS:
                continue
            caches: tuple[Path, ...] = ()
            if kind in ("binary", "lz4"):
                head = _plain_head(path, kind)
                crc = header_value(head, "sensor_list_crc")
                if crc and header_value(head, "sensor_list_factored") == "1":
                    found = []
                    for parent in [path.parent, *path.parent.parents]:
                        folder = parent / "cache"
                        if folder.is_dir():
                            found = sorted(p for p in folder.iterdir() if p.stem.lower() == crc.lower()
                                           and p.suffix.lower() in (".cac", ".ccc"))
                        if found or parent == Path(root):
                            break
                    caches = tuple(found)
            sources.append(Source(path, kind, caches))
    return sources


SIM_VARIANTS = {  # simulator output the suite mutates: small (0.25 days, 2 segments), every format
    "plain": ["--format", "dbd,dba,csv"],
    "lz4": ["--format", "dbd", "--compress", "--byte-order", "big"],
    "inline": ["--format", "dbd", "--inline-sensor-list"],
}


def simulate(base: Path, days: float = 0.25) -> list[Path]:
    """The SIM_VARIANTS written under `base` (once: kept when already there); their folders."""
    from gliderlog.cli import main

    roots = []
    for i, (name, extra) in enumerate(SIM_VARIANTS.items()):
        root = base / name
        if not (root / "truth.parquet").is_file():
            shutil.rmtree(root, ignore_errors=True)
            status = main(["simulate", "--out", str(root), "--days", str(days), "--seed", str(40 + i), *extra, "--quiet"])
            assert status == 0, f"simulate {name}: exit {status}"
        roots.append(root)
    return roots


def _b36(n: int, width: int) -> bytes:
    digits = b"0123456789abcdefghijklmnopqrstuvwxyz"
    out = bytearray()
    for _ in range(width):
        n, r = divmod(n, 36)
        out.insert(0, digits[r])
    return bytes(out)


def _retag(glider: bytes, tag: int) -> bytes:
    """A same-length glider name unique to the mutant: its last three characters replaced by `tag` in base 36."""
    width = min(3, len(glider))
    return glider[:-width] + _b36(tag, width)


def retag_plain(plain: bytes, tag: int) -> bytes:
    """The header's long names renamed to a glider of the mutant's own (same length: an LZ4 block keeps its size)."""
    fields = header_fields(plain)
    for key in NAME_KEYS[:2]:  # full_filename (binary), filename (DBA)
        if key in fields:
            m = LONG_NAME.match(plain[slice(*fields[key])].strip())
            if m:
                glider = m["glider"]
                end = header_spans(plain)[1]
                return plain[:end].replace(glider + b"-", _retag(glider, tag) + b"-") + plain[end:]
    return plain


def retag(data: bytes, kind: str, tag: int) -> bytes:
    """Give a log its own glider name, so that its mutant is a deployment of its own (navigation and replay run on it)."""
    if kind in ("binary", "dba"):
        return retag_plain(data, tag)
    if kind == "lz4" and len(data) >= 2:
        n = struct.unpack_from(">H", data)[0]
        try:
            first = lz4.block.decompress(data[2:2 + n], uncompressed_size=BLOCK)
        except lz4.block.LZ4BlockError:
            return data
        new = retag_plain(first, tag)
        if new == first:
            return data
        block = lz4.block.compress(new, store_size=False)  # only the first block: the rest stay the firmware's own
        return struct.pack(">H", len(block)) + block + data[2 + n:]
    return data


def _retag_name(name: str, tag: int) -> str:
    m = re.match(r"^(?P<glider>.+?)(?P<rest>-\d{4}-\d{1,3}-\d+-\d+.*)$", name)
    return name if not m else _retag(m["glider"].encode(), tag).decode() + m["rest"]


@dataclass
class Mutant:
    index: int
    log: str  # the log file to account for, relative to the batch folder
    mutated: str  # the damaged file (the log itself, or the cache it needs), relative to the batch folder
    source: str  # the original of the mutated file
    kind: str  # input kind of the mutated file: binary, lz4, dba, csv, cac, ccc
    mutation: str
    seed: list[int]  # np.random.default_rng(seed) replays it
    cache: str = "none"  # the log's cache: none (needs none), clean, missing, mutated
    retagged: bool = False  # the glider renamed so it is a deployment of its own


def plan(sources: list[Source], seed: int, index: int) -> tuple[Source, str, str, np.random.Generator]:
    """(log source, kind to mutate, mutation, generator) of mutant `index` of batch `seed`."""
    rng = np.random.default_rng([index, seed])
    kinds = sorted({s.kind for s in sources} | {c.suffix[1:].lower() for s in sources for c in s.caches})
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind in ("cac", "ccc"):
        pool = [s for s in sources if any(c.suffix[1:].lower() == kind for c in s.caches)]
    else:
        pool = [s for s in sources if s.kind == kind]
    source = pool[int(rng.integers(len(pool)))]
    names = sorted(MUTATORS[kind])
    return source, kind, names[int(rng.integers(len(names)))], rng


def build_batch(sources: list[Source], folder: Path, n: int, seed: int, *, abs_root: Path,
                indices: list[int] | None = None, retag_share: float = 0.75) -> list[Mutant]:
    """Write mutants `indices` (default 0..n-1) of batch `seed` into `folder/mNNNNN/`, dated OLD_S ago.

    Each subfolder holds one log under its original file name (the adapters go by extension and header)
    and, when the log needs one, its cache folder: clean (80 %), damaged (10 %) or missing (10 %); for a
    cache mutant, the log is clean and its cache is the mutant. `retag_share` of the logs get a glider
    name of their own, so their deployment runs navigation and replay on the damaged file alone; the
    rest share their glider's deployments with other mutants (grouping, naming, duplicates).
    """
    ctx = Ctx(abs_root=str(abs_root))
    manifest = []
    folder.mkdir(parents=True, exist_ok=True)
    for i in indices if indices is not None else range(n):
        source, kind, mutation, rng = plan(sources, seed, i)
        sub = folder / f"m{i:05d}"
        sub.mkdir()
        retagged = bool(rng.random() < retag_share)
        data = source.path.read_bytes()
        name = source.path.name
        if retagged:
            data = retag(data, source.kind, i)
            if source.kind == "csv":
                name = _retag_name(name, i)
        mutant_seed = [int(x) for x in rng.integers(0, 2**31, 2)]
        m = Mutant(i, name, name, str(source.path), kind, mutation, mutant_seed, retagged=retagged)
        if kind == source.kind:
            data = mutate(data, kind, mutation, mutant_seed, ctx)
        (sub / name).write_bytes(data)
        if source.caches:
            caches = [c for c in source.caches if c.suffix[1:].lower() == kind] if kind in ("cac", "ccc") else list(source.caches)
            cache = caches[int(rng.integers(len(caches)))]
            roll = rng.random()
            if kind in ("cac", "ccc"):
                m.cache, m.mutated = f"mutated:{mutation}", f"cache/{cache.name}"
            elif roll < 0.1:
                m.cache = "missing"
            elif roll < 0.2:
                ckind = cache.suffix[1:].lower()
                cmut = sorted(MUTATORS[ckind])[int(rng.integers(len(MUTATORS[ckind])))]
                m.cache = f"mutated:{cmut}"
                cache_seed = [int(x) for x in rng.integers(0, 2**31, 2)]
                m.seed = m.seed + cache_seed  # replay: the log's seed, then the cache's
            else:
                m.cache = "clean"
            if m.cache != "missing":
                (sub / "cache").mkdir()
                body = cache.read_bytes()
                if m.cache.startswith("mutated:"):
                    cm = m.cache.split(":", 1)[1]
                    cseed = mutant_seed if kind in ("cac", "ccc") else m.seed[2:]
                    body = mutate(body, cache.suffix[1:].lower(), cm, cseed, ctx)
                (sub / "cache" / cache.name).write_bytes(body)
        manifest.append(m)
    when = time.time() - OLD_S
    for p in folder.rglob("*"):
        os.utime(p, (when, when))
    return manifest


def write_manifest(path: Path, manifest: list[Mutant], **meta) -> None:
    path.write_text(json.dumps({**meta, "mutants": [asdict(m) for m in manifest]}, indent=1) + "\n")


# ----------------------------------------------------------------------------------------------
# running and checking


def digest_tree(root: Path, skip: Path | None = None) -> dict[str, str]:
    """Every file and folder under `root` (except the `skip` subtree): path -> sha256 (folders: 'dir')."""
    out = {}
    skip_s = str(skip) if skip is not None else None
    for dirpath, dirs, files in os.walk(root):
        if skip_s is not None:
            dirs[:] = [d for d in dirs if os.path.join(dirpath, d) != skip_s]
        for d in dirs:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in files:
            p = os.path.join(dirpath, f)
            try:
                with open(p, "rb") as fh:
                    out[os.path.relpath(p, root)] = hashlib.file_digest(fh, "sha256").hexdigest()
            except OSError as exc:  # a dangling link, a FIFO...
                out[os.path.relpath(p, root)] = f"unreadable: {exc}"
    return out


# Address space per gliderlog process (a clean batch needs well under 1 GiB resident): a damaged count must
# not take the machine down. Without it, one cache line whose in-file index reads 99999999 made xarray-dbd
# grow to 22 GiB here; under it, the allocation fails and the run says so, which `check_run` counts.
MEMORY_LIMIT = 4 << 30
OUT_OF_MEMORY = re.compile(r"bad_alloc|MemoryError|Cannot allocate memory|out of memory", re.I)


def _limit_memory():
    os.setsid()
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


@dataclass
class RunResult:
    command: list[str]
    status: int | None  # None: killed at the time limit
    stderr: str
    wall_s: float


def run_gliderlog(args: list[str], timeout_s: float, cwd: Path | None = None, env: dict | None = None) -> RunResult:
    """`python -m gliderlog ARGS` in a session of its own, killed (the whole group) at `timeout_s`."""
    cmd = [sys.executable, "-m", "gliderlog", *args]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            errors="replace", preexec_fn=_limit_memory)
    try:
        _, err = proc.communicate(timeout=timeout_s)
        status = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        status = None
    return RunResult(cmd, status, err, time.perf_counter() - start)


@dataclass
class Outcome:
    """How one input file ended in a run's reports."""

    state: str  # ingested, flagged, rejected
    deployment: str | None
    detail: str = ""  # the reason, or the flags


@dataclass(frozen=True)
class Problem:
    """One broken invariant: which run, which invariant (a fixed category, for counting), what, and whose."""

    run: str  # process, watch
    category: str
    detail: str
    mutant: int | None = None  # index in the batch, when one mutant is concerned

    def __str__(self) -> str:
        return f"{self.run}: {self.category}: {self.detail}"


CATEGORIES = ("killed at the time limit", "exit status", "traceback", "stage failure", "report", "not accounted for",
              "accounted for more than once", "memory limit", "insane time", "deployment name", "inputs changed",
              "written outside --out")


def _year(iso: str | None) -> int | None:
    return None if not iso else int(iso[:4])


def accounting(out: Path, run: str = "") -> tuple[dict[str, list[Outcome]], list[Problem]]:
    """realpath of every source named in OUT's reports -> its outcomes; and problems with the reports themselves."""
    seen: dict[str, list[Outcome]] = {}
    problems = []
    top = out / "report.json"
    if top.is_file():
        for r in json.loads(top.read_text()).get("rejects", []):
            seen.setdefault(os.path.realpath(r["source"]), []).append(Outcome("rejected", None, r["reason"]))
    for dep in sorted(p for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")):
        rp = dep / "report.json"
        if not rp.is_file():
            problems.append(Problem(run, "report", f"deployment folder without report.json: {dep.name}"))
            continue
        try:
            report = json.loads(rp.read_text())
        except ValueError as exc:
            problems.append(Problem(run, "report", f"{dep.name}/report.json unreadable: {exc}"))
            continue
        for f in report.get("files", []):
            state = "flagged" if f.get("flags") else "ingested"
            outcome = Outcome(state, dep.name, "; ".join(f.get("flags", [])))
            seen.setdefault(os.path.realpath(f["source"]), []).append(outcome)
        for c in report.get("copies_skipped", []):  # a mutant that came out byte-identical to another log
            seen.setdefault(os.path.realpath(c["source"]), []).append(Outcome("copy", dep.name, c["same_as"]))
        for r in report.get("rejects", []):
            if not r.get("reason"):
                problems.append(Problem(run, "report", f"{dep.name}: reject without a reason: {r}"))
            seen.setdefault(os.path.realpath(r["source"]), []).append(Outcome("rejected", dep.name, r.get("reason", "")))
        for stage in ("navigation", "replay"):
            if isinstance(report.get(stage), dict) and "error" in report[stage]:
                problems.append(Problem(run, "stage failure", f"{dep.name}: {report[stage]['error']}"))
        problems += sane_times(dep.name, report, run)
    return seen, problems


DEPLOYMENT_NAME = re.compile(r"^.+-(?:(?P<year>\d{4})\d{4}T\d{4}|undated)$")


def sane_times(name: str, report: dict, run: str = "") -> list[Problem]:
    """A deployment is named by its first record: one from 1970 or 1923 (a damaged clock) must not name it,
    nor stand as its first or last record."""
    hi = datetime.now(timezone.utc).year + 1
    problems = []
    m = DEPLOYMENT_NAME.match(name)
    if not m:
        problems.append(Problem(run, "deployment name", f"not <glider>-<YYYYMMDDTHHMM>: {name!r}"))
    elif m["year"] and not 1990 <= int(m["year"]) <= hi:
        problems.append(Problem(run, "insane time", f"deployment named {name}"))
    for key in ("first_record_utc", "last_record_utc"):
        y = _year(report.get(key))
        if y is not None and not 1990 <= y <= hi:
            problems.append(Problem(run, "insane time", f"{key} of {name}: {report.get(key)}"))
    return problems


@dataclass
class Check:
    problems: list[Problem] = field(default_factory=list)
    outcomes: dict[int, list[Outcome]] = field(default_factory=dict)  # mutant index -> its log's outcomes


STAGE_FAILURE = re.compile(r"(navigation|replay) failed")
TB_FRAME = re.compile(r'File "(?P<file>[^"]*gliderlog/[^"]+)", line (?P<line>\d+), in (?P<fn>\S+)')


def tracebacks(stderr: str) -> list[str]:
    """Each Python traceback on stderr as `at <innermost gliderlog frame>: Type: message`."""
    out = []
    for block in stderr.split("Traceback (most recent call last):")[1:]:
        lines = [l for l in block.splitlines() if l.strip()]
        last = next((l for l in lines if re.match(r"^[A-Za-z_.]+(Error|Exception|Exit|Interrupt)\b", l)),
                    lines[-1] if lines else "?")
        frames = TB_FRAME.findall(block)
        where = f"at {Path(frames[-1][0]).name}:{frames[-1][1]} in {frames[-1][2]}: " if frames else ""
        out.append(where + last.strip()[:400])
    return out


def check_run(run: RunResult, manifest: list[Mutant], batch: Path, out: Path, inputs_before: dict[str, str],
              sandbox: Path, sandbox_before: dict[str, str], label: str) -> Check:
    """Every invariant of the suite, for one run over one batch: each broken one is a `Problem`."""
    c = Check()
    p = c.problems
    if run.status is None:
        p.append(Problem(label, "killed at the time limit", f"after {run.wall_s:.0f} s"))
    elif run.status not in (0, 1):
        p.append(Problem(label, "exit status", str(run.status)))
    for tb in tracebacks(run.stderr):
        p.append(Problem(label, "traceback", tb))
    for line in run.stderr.splitlines():
        if STAGE_FAILURE.search(line):
            p.append(Problem(label, "stage failure", f"on stderr: {line[:300]}"))
        if OUT_OF_MEMORY.search(line):
            p.append(Problem(label, "memory limit", f"{MEMORY_LIMIT >> 30} GiB reached: {line[:300]}"))
    if out.is_dir():
        seen, problems = accounting(out, label)
        p += problems
    else:
        seen = {}
        p.append(Problem(label, "report", "no output folder"))
    for m in manifest:
        key = os.path.realpath(batch / f"m{m.index:05d}" / m.log)
        outcomes = seen.get(key, [])
        c.outcomes[m.index] = outcomes
        if not outcomes:
            p.append(Problem(label, "not accounted for", describe(m), m.index))
        elif len(outcomes) > 1:
            p.append(Problem(label, "accounted for more than once",
                             f"{[(o.state, o.deployment) for o in outcomes]}: {describe(m)}", m.index))
    after = digest_tree(batch)
    if after != inputs_before:
        changed = sorted(k for k in set(after) | set(inputs_before) if after.get(k) != inputs_before.get(k))
        p.append(Problem(label, "inputs changed", str(changed[:10])))
    outside = digest_tree(sandbox, skip=out)
    if outside != sandbox_before:
        changed = sorted(k for k in set(outside) | set(sandbox_before) if outside.get(k) != sandbox_before.get(k))
        p.append(Problem(label, "written outside --out", f"{len(changed)} paths: {changed[:6]}"))
    return c


def describe(m: Mutant) -> str:
    return (f"m{m.index:05d}/{m.log} <- {m.source} [{m.kind}:{m.mutation} seed={m.seed} cache={m.cache}"
            f"{' retagged' if m.retagged else ''}]")


def mutant_in(detail: str, manifest: list[Mutant]) -> Mutant | None:
    """The mutant a problem's text names by its subfolder (a deployment's report, a path), if any."""
    hit = re.search(r"/m(\d{5})/", detail)
    return None if not hit else next((m for m in manifest if m.index == int(hit[1])), None)


def summarise(problems: list[Problem], manifest: list[Mutant], limit: int = 40) -> str:
    """Counts per run and category, then the first `limit` problems with the mutant each concerns."""
    counts = collections.Counter((p.run, p.category) for p in problems)
    lines = [f"{n:4d} x {run}: {cat}" for (run, cat), n in sorted(counts.items())]
    for p in problems[:limit]:
        m = next((m for m in manifest if m.index == p.mutant), None) if p.mutant is not None else mutant_in(p.detail, manifest)
        lines.append(f"  {str(p)[:1200]}" + (f"\n      mutant: {describe(m)}" if m and p.mutant is None else ""))
    if len(problems) > limit:
        lines.append(f"  ... and {len(problems) - limit} more")
    return "\n".join(lines)
