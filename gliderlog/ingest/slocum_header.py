"""The parts of the Slocum file layout we read ourselves: the ASCII header and the LZ4 framing.

xarray-dbd decodes the records; we still read the header (it returns only a few fields) and
walk the compressed framing, so that a damaged file gets a reason a pilot can act on.
"""

from __future__ import annotations

import calendar
import struct
import time
from collections.abc import Iterator

import lz4.block

from gliderlog.ingest.base import RejectedFile

BLOCK_MAX = 32 * 1024  # decompressed size of one block of a .?cd file


def parse_ascii_header(data: bytes) -> tuple[dict[str, str], int]:
    """Header fields of a DBD or DBA file and the byte offset just past them.

    The header is `num_ascii_tags` lines of `key: value`; the first is `dbd_label`.
    """
    if not data.startswith(b"dbd_label:"):
        what = "decompressed data" if data[:1] == b"d" else "file"
        raise RejectedFile(f"header-less fragment: the {what} does not start with a Slocum header ('dbd_label:')")
    fields: dict[str, str] = {}
    pos = 0
    n_tags = None
    while n_tags is None or len(fields) < n_tags:
        end = data.find(b"\n", pos)
        if end < 0:
            raise RejectedFile(f"truncated header: ended after {len(fields)} of {n_tags or '?'} header lines")
        key, sep, value = data[pos:end].decode("latin-1").partition(":")
        if not sep:
            raise RejectedFile(f"malformed header line {len(fields) + 1}: {data[pos:end][:60]!r}")
        fields[key.strip()] = value.strip()
        pos = end + 1
        if key.strip() == "num_ascii_tags":
            try:
                n_tags = int(value)
            except ValueError:
                raise RejectedFile(f"malformed header: num_ascii_tags is {value.strip()!r}") from None
        if len(fields) > 200:
            raise RejectedFile("malformed header: no num_ascii_tags line")
    return fields, pos


def fileopen_to_unix(text: str) -> float | None:
    """`Sat_Feb__8_06:15:06_2025` (the header's fileopen_time, UTC) as Unix seconds."""
    parts = [p for p in text.split("_") if p]
    try:
        return float(calendar.timegm(time.strptime(" ".join(parts[1:]), "%b %d %H:%M:%S %Y")))
    except (ValueError, IndexError):
        return None


def lz4_blocks(raw: bytes, *, max_blocks: int | None = None) -> Iterator[bytes]:
    """Decompressed blocks of a `.?cd` file: repeated [uint16 big-endian length][raw LZ4 block]."""
    pos = 0
    k = 0
    while pos < len(raw) and (max_blocks is None or k < max_blocks):
        if pos + 2 > len(raw):
            raise RejectedFile(f"truncated LZ4 stream: 1 stray byte after block {k}")
        (n,) = struct.unpack_from(">H", raw, pos)
        if n == 0 or pos + 2 + n > len(raw):
            raise RejectedFile(
                f"corrupt LZ4 stream: block {k} at byte {pos} claims {n} bytes but {len(raw) - pos - 2} remain "
                "(truncated or damaged)"
            )
        try:
            yield lz4.block.decompress(raw[pos + 2 : pos + 2 + n], uncompressed_size=BLOCK_MAX)
        except lz4.block.LZ4BlockError:
            raise RejectedFile(f"corrupt LZ4 stream: block {k} at byte {pos} does not decompress") from None
        pos += 2 + n
        k += 1


def is_compressed(ext: str) -> bool:
    return len(ext) == 3 and ext.lower().endswith("cd") and ext.lower() != "ccd"


def compressed(data: bytes, ext: str) -> bool:
    """Whether a binary log (its first bytes at least) is LZ4-framed: by its content, the name
    deciding only where the content cannot (a log renamed by hand, a tool that kept the name)."""
    if data.startswith(b"dbd_label:"):
        return False
    if is_compressed(ext):
        return True
    try:
        return next(lz4_blocks(data, max_blocks=1), b"").startswith(b"dbd_label:")
    except RejectedFile:
        return False


def plain_bytes(raw: bytes, ext: str, *, max_blocks: int | None = None) -> bytes:
    """The uncompressed file: `raw` itself, or its LZ4 blocks joined."""
    if not compressed(raw[:2 + 0xFFFF], ext):
        return raw
    return b"".join(lz4_blocks(raw, max_blocks=max_blocks))
