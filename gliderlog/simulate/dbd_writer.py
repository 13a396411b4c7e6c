"""Slocum binary DBD writer (``encoding_ver: 5``), plain or LZ4-compressed.

Layout written (see shared/SLOCUM.md §2):

* ASCII header, ``key:    value`` lines, in the order real flight computers write them;
* the sensor list (``s: T <global#> <in-file#> <bytes> <name> <units>``), inline or, when
  factored, in ``<cache_dir>/<crc>.cac``;
* the 16 known bytes (``s``, ``a``, int16 0x1234, float32 123.456, float64 123456789.12345);
* one cycle per record, preceded by one extra "first cycle" (decoders drop it by default):
  tag ``d``, 2 state bits per sensor (MSB first: 0 not updated, 1 same as the previous value,
  2 new value follows), then the new values;
* big-endian files end with ``X``.

The encoder is vectorised over records: each chunk of records becomes a uint8 matrix holding
every cycle's tag, state bytes and all values' bytes, and a keep-mask selects the bytes that
belong in the stream (values only where the state is 2).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gliderlog.ingest.cache import list_crc  # the writer names its caches as ingest checks them

from .tables import Sensor, SensorTable

_CHUNK_RECORDS = 1 << 16  # records encoded at once; bounds memory for ~10^6-record missions
_LZ4_PIECE = 32 * 1024  # decompressed bytes per LZ4 block, as the gliders write them

# Header keys in the order real DBD files carry them; values the table's header may override.
_HEADER_DEFAULTS = {
    "the8x3_filename": "00000000",
    "full_filename": "unknown-1970-001-0-0",
    "filename_extension": "dbd",
    "mission_name": "UNKNOWN.MI",
    "fileopen_time": "Thu_Jan__1_00:00:00_1970",
}
# Keys some documentation lists for binaries but real binaries (107 checked) never carry; they are
# written only when the table's header gives them.
_OPTIONAL_KEYS = ("num_label_lines", "num_segments")


def _sensor_list_bytes(sensors: Sequence[Sensor]) -> bytes:
    """The sensor-list lines exactly as written inline or into the cache file."""
    lines = []
    for i, s in enumerate(sensors):
        if s.size not in (1, 2, 4, 8):
            raise ValueError(f"sensor {s.name}: byte size {s.size} is not 1, 2, 4 or 8")
        if not s.name or any(c.isspace() for c in s.name + s.units) or not s.units:
            raise ValueError(f"sensor {s.name!r}: name and units must be non-empty without blanks")
        lines.append(f"s: T {i:4d} {i:4d} {s.size} {s.name} {s.units}\n")
    return "".join(lines).encode("ascii")


def sensor_list_crc(sensors: Sequence[Sensor]) -> str:
    """CRC of the sensor list this module writes for `sensors` (header value and cache name)."""
    return list_crc(_sensor_list_bytes(sensors))


def _known_bytes(order: str) -> bytes:
    e = "<" if order == "little" else ">"
    return b"sa" + struct.pack(e + "h", 0x1234) + struct.pack(e + "f", 123.456) + struct.pack(e + "d", 123456789.12345)


def _header(table: SensorTable, crc: str, factored: bool) -> bytes:
    n = len(table.sensors)
    h = {**_HEADER_DEFAULTS, **{k: str(v) for k, v in table.header.items()}}
    keys = [
        ("dbd_label", "DBD(dinkum_binary_data)file"),
        ("encoding_ver", "5"),
        ("num_ascii_tags", None),
        ("all_sensors", h.get("all_sensors", "T")),
        ("the8x3_filename", h["the8x3_filename"]),
        ("full_filename", h["full_filename"]),
        ("filename_extension", h["filename_extension"]),
        ("mission_name", h["mission_name"]),
        ("fileopen_time", h["fileopen_time"]),
        ("total_num_sensors", str(n)),
        ("sensors_per_cycle", str(n)),
        ("state_bytes_per_cycle", str((n + 3) // 4)),
        ("sensor_list_crc", crc),
        ("sensor_list_factored", "1" if factored else "0"),
    ]
    keys[9:9] = [(k, h[k]) for k in _OPTIONAL_KEYS if k in h]
    keys[2] = ("num_ascii_tags", str(len(keys)))
    for k, v in keys:
        if not v or "\n" in v:
            raise ValueError(f"header value for {k!r} must be a non-empty single line, got {v!r}")
    return "".join(f"{k}:    {v}\n" for k, v in keys).encode("ascii")


def _typed_column(values: np.ndarray, sensor: Sensor) -> tuple[np.ndarray, np.ndarray]:
    """(values cast to the sensor's dtype with NaN → 0, updated mask)."""
    v = np.asarray(values, dtype=np.float64)
    updated = ~np.isnan(v)
    dt = sensor.dtype
    if dt.kind == "i":
        good = v[updated]
        info = np.iinfo(dt)
        if good.size and (np.any(good != np.round(good)) or good.min() < info.min or good.max() > info.max):
            raise ValueError(f"sensor {sensor.name}: values are not whole numbers in {dt} range")
    return np.where(updated, v, 0.0).astype(dt), updated


def _encode_cycles(typed: list[np.ndarray], updated: list[np.ndarray], sensors: Sequence[Sensor],
                   order: str, prev: list[np.ndarray | None]) -> bytes:
    """Encode one chunk of cycles; `prev` holds each sensor's last emitted value and is updated."""
    n = len(typed[0])
    m = len(sensors)
    sb = (m + 3) // 4
    sizes = np.array([s.size for s in sensors])
    width = 1 + sb + int(sizes.sum())
    mat = np.empty((n, width), dtype=np.uint8)
    mat[:, 0] = ord("d")
    states = np.zeros((n, 4 * sb), dtype=np.uint8)
    rows = np.arange(n)
    off = 1 + sb
    for j, s in enumerate(sensors):
        col, upd = typed[j], updated[j]
        bits = col.view(f"u{s.size}")  # compare bit patterns: -0.0 is not "the same" as 0.0
        # index of the last update strictly before each row (-1: none in this chunk)
        last = np.maximum.accumulate(np.where(upd, rows, -1))
        before = np.concatenate(([-1], last[:-1]))
        prev_bits = bits[np.maximum(before, 0)]
        has_prev = before >= 0
        if prev[j] is not None:
            carry = prev[j].view(f"u{s.size}")[0]
            prev_bits = np.where(has_prev, prev_bits, carry)
            has_prev = np.ones(n, dtype=bool)
        same = upd & has_prev & (bits == prev_bits)
        states[:, j] = np.where(same, 1, np.where(upd, 2, 0))
        if last[-1] >= 0:
            prev[j] = col[last[-1] : last[-1] + 1].copy()
        on_disk = col.astype(s.dtype.newbyteorder("<" if order == "little" else ">"))
        mat[:, off : off + s.size] = on_disk.view(np.uint8).reshape(n, s.size)
        off += s.size
    shifts = np.array([6, 4, 2, 0], dtype=np.uint8)  # first sensor in the most significant bits
    mat[:, 1 : 1 + sb] = (states.reshape(n, sb, 4) << shifts).sum(axis=2, dtype=np.uint8)
    keep = np.empty((n, width), dtype=bool)
    keep[:, : 1 + sb] = True
    keep[:, 1 + sb :] = np.repeat(states[:, :m] == 2, sizes, axis=1)
    return mat[keep].tobytes()


def _lz4_frame(plain: bytes) -> bytes:
    import lz4.block

    out = bytearray()
    for i in range(0, len(plain), _LZ4_PIECE):
        block = lz4.block.compress(plain[i : i + _LZ4_PIECE], store_size=False)
        out += struct.pack(">H", len(block)) + block
    return bytes(out)


def write_dbd(
    table: SensorTable,
    path: str | Path,
    *,
    byte_order: str = "little",
    factored: bool = False,
    cache_dir: str | Path | None = None,
    compress: bool = False,
    first_cycle: dict[str, float] | None = None,
) -> Path:
    """Write `table` as a Slocum binary file at `path` and return the path.

    byte_order: "little" (newer gliders) or "big" (older; the file then ends with ``X``).
    factored: omit the sensor list from the file and write ``<cache_dir>/<crc>.cac`` instead.
    compress: write the LZ4 form (``.dcd``/``.ecd``...): [uint16 BE length][LZ4 block] pieces.
    first_cycle: values for the extra first cycle every file starts with (the previous file's
    last values; sensors absent from the dict are "not updated"); default: the first record.
    """
    if byte_order not in ("little", "big"):
        raise ValueError(f"byte_order must be 'little' or 'big', not {byte_order!r}")
    if not table.sensors:
        raise ValueError("a DBD file needs at least one sensor")
    if table.n_records == 0:
        raise ValueError("a DBD file needs at least one record")
    names = [s.name for s in table.sensors]
    if len(set(names)) != len(names):
        raise ValueError("duplicate sensor names")
    path = Path(path)
    listing = _sensor_list_bytes(table.sensors)
    crc = sensor_list_crc(table.sensors)
    if factored:
        if cache_dir is None:
            raise ValueError("factored=True needs a cache_dir for the .cac file")
        cache_dir = Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
        (cache_dir / f"{crc}.cac").write_bytes(listing)

    parts = [_header(table, crc, factored)]
    if not factored:
        parts.append(listing)
    parts.append(_known_bytes(byte_order))

    prev: list[np.ndarray | None] = [None] * len(table.sensors)
    n = table.n_records
    first_row = []
    for s in table.sensors:
        if first_cycle is None:
            first_row.append(float(table.columns[s.name][0]))
        else:
            first_row.append(float(first_cycle.get(s.name, np.nan)))
    # cycle k of the file is the first cycle for k == 0, else the table's record k - 1
    for a in range(0, n + 1, _CHUNK_RECORDS):
        b = min(a + _CHUNK_RECORDS, n + 1)
        typed, updated = [], []
        for j, s in enumerate(table.sensors):
            vals = np.asarray(table.columns[s.name], dtype=np.float64)
            chunk = np.concatenate(([first_row[j]], vals[: b - 1])) if a == 0 else vals[a - 1 : b - 1]
            t, u = _typed_column(chunk, s)
            typed.append(t)
            updated.append(u)
        parts.append(_encode_cycles(typed, updated, table.sensors, byte_order, prev))
    if byte_order == "big":
        parts.append(b"X")
    plain = b"".join(parts)
    path.write_bytes(_lz4_frame(plain) if compress else plain)
    return path
