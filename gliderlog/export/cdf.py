"""A NetCDF-3 writer in numpy: the classic format's header and big-endian data, in one write.

netCDF4-python takes 25-45 ms to write one small profile file here (most of it in the library's
per-attribute and per-variable calls), so 1,400 profiles would take a minute; this writer takes
well under a millisecond. It writes what the exports need and nothing more: fixed-size dimensions
(no record dimension), the six classic types, and attributes. The layout follows the NetCDF
classic format specification (CDF-1, and CDF-2 with 64-bit offsets for files over 2 GiB).

Attribute blocks are encoded once with `attributes()` and reused for every file: only the
dimension sizes, data and offsets change from one profile to the next.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gliderlog.atomic import temp_file

NC_BYTE, NC_CHAR, NC_SHORT, NC_INT, NC_FLOAT, NC_DOUBLE = 1, 2, 3, 4, 5, 6
_TAG_DIM, _TAG_VAR, _TAG_ATT = 10, 11, 12
_TYPES = {np.dtype("i1"): NC_BYTE, np.dtype("S1"): NC_CHAR, np.dtype("i2"): NC_SHORT,
          np.dtype("i4"): NC_INT, np.dtype("f4"): NC_FLOAT, np.dtype("f8"): NC_DOUBLE}
_BIG = {NC_BYTE: ">i1", NC_CHAR: "S1", NC_SHORT: ">i2", NC_INT: ">i4", NC_FLOAT: ">f4", NC_DOUBLE: ">f8"}
_SIZE = {NC_BYTE: 1, NC_CHAR: 1, NC_SHORT: 2, NC_INT: 4, NC_FLOAT: 4, NC_DOUBLE: 8}


def _pad(n: int) -> int:
    return -n % 4


def _name(name: str) -> bytes:
    b = name.encode()
    return struct.pack(">i", len(b)) + b + b"\0" * _pad(len(b))


def _attr_values(value) -> tuple[int, bytes, int]:
    """(nc_type, big-endian bytes, count) of an attribute value. Python floats are doubles and
    ints are 32-bit, as netCDF4-python would store them; numpy scalars and arrays keep their type."""
    if isinstance(value, str):
        value = value.encode()
    if isinstance(value, bytes):
        return NC_CHAR, value, len(value)
    if isinstance(value, bool):
        raise TypeError("boolean attributes have no NetCDF-3 type")
    if isinstance(value, float):
        value = np.float64(value)
    elif isinstance(value, int):
        value = np.int32(value)
    arr = np.atleast_1d(np.asarray(value))
    if arr.dtype == np.int64 and arr.size and np.abs(arr).max() < 2**31:
        arr = arr.astype("i4")  # NetCDF-3 has no 64-bit integers
    if arr.dtype not in _TYPES or arr.dtype.kind == "S":
        raise TypeError(f"no NetCDF-3 type for attribute values of dtype {arr.dtype}")
    t = _TYPES[arr.dtype]
    return t, arr.astype(_BIG[t]).tobytes(), arr.size


def attribute_items(attrs: dict) -> tuple[int, bytes]:
    """Encoded attributes without the list's header: a part of a list that is mostly the same."""
    parts = []
    for key, value in attrs.items():
        t, data, n = _attr_values(value)
        parts += [_name(key), struct.pack(">ii", t, n), data, b"\0" * _pad(len(data))]
    return len(attrs), b"".join(parts)


def attributes(attrs: dict, cached: tuple[int, bytes] = (0, b"")) -> bytes:
    """An encoded attribute list (`gatt_list` or `vatt_list`): `cached` items (from
    `attribute_items`, encoded once for every file) followed by `attrs`."""
    n, items = attribute_items(attrs)
    n += cached[0]
    if not n:
        return struct.pack(">ii", 0, 0)
    return struct.pack(">ii", _TAG_ATT, n) + cached[1] + items


@dataclass(frozen=True)
class VarSpec:
    """A variable's fixed part: name, dimensions, type and encoded attributes (from `attributes`)."""

    name: str
    dims: tuple[str, ...]
    dtype: np.dtype
    attrs: bytes
    head: bytes = b""  # name, rank and attributes encoded once; dimension ids are added per file

    @property
    def nc_type(self) -> int:
        return _TYPES[np.dtype(self.dtype)]


def variable(name: str, dims: tuple[str, ...], dtype, attrs: dict) -> VarSpec:
    dtype = np.dtype(dtype)
    if dtype not in _TYPES:
        raise TypeError(f"{name}: no NetCDF-3 type for {dtype}")
    fill = attrs.get("_FillValue")
    if fill is not None:  # the fill value must have the variable's own type
        attrs = {**attrs, "_FillValue": np.asarray(fill, dtype)}
    encoded = attributes(attrs)
    return VarSpec(name, tuple(dims), dtype, encoded, _name(name) + struct.pack(">i", len(dims)))


def encode(dims: dict[str, int], global_attrs: bytes, specs: list[VarSpec], data: list) -> bytes:
    """The whole file as bytes: `data[i]` holds `specs[i]`'s values (any dtype castable to it)."""
    dim_ids = {d: i for i, d in enumerate(dims)}
    payloads = []
    for spec, values in zip(specs, data):
        t = spec.nc_type
        arr = np.asarray(values)
        if t == NC_CHAR and arr.dtype.kind in "SU":
            raw = (arr.item().encode() if arr.dtype.kind == "U" else arr.tobytes())
        else:
            raw = arr.astype(_BIG[t], copy=False).tobytes()
        expected = _SIZE[t]
        for d in spec.dims:
            expected *= dims[d]
        if len(raw) != expected:
            raise ValueError(f"{spec.name}: {len(raw)} bytes of data for {expected} bytes of variable")
        payloads.append(raw)
    total = sum(len(p) + _pad(len(p)) for p in payloads)
    version = 1 if total < 2**31 - 2**24 else 2  # CDF-1 offsets are signed 32-bit
    off_fmt = ">i" if version == 1 else ">q"

    head = [b"CDF" + bytes([version]), struct.pack(">i", 0)]
    if dims:
        head.append(struct.pack(">ii", _TAG_DIM, len(dims)))
        head += [_name(d) + struct.pack(">i", n) for d, n in dims.items()]
    else:
        head.append(struct.pack(">ii", 0, 0))
    head.append(global_attrs)
    head.append(struct.pack(">ii", _TAG_VAR, len(specs)) if specs else struct.pack(">ii", 0, 0))
    fixed = []  # each variable's header up to (not including) its begin offset
    for spec, raw in zip(specs, payloads):
        vsize = min(len(raw) + _pad(len(raw)), 2**32 - 4)
        fixed.append(b"".join([spec.head, b"".join(struct.pack(">i", dim_ids[d]) for d in spec.dims),
                               spec.attrs, struct.pack(">ii", _TYPES[spec.dtype], vsize)]))
    header_len = sum(map(len, head)) + sum(map(len, fixed)) + struct.calcsize(off_fmt) * len(specs)
    begin = header_len
    for i, raw in enumerate(payloads):
        head.append(fixed[i] + struct.pack(off_fmt, begin))
        begin += len(raw) + _pad(len(raw))
    body = []
    for raw in payloads:
        body += [raw, b"\0" * _pad(len(raw))]
    return b"".join(head + body)


def write(path: Path, dims: dict[str, int], global_attrs: bytes, specs: list[VarSpec], data: list) -> None:
    """Encode, write under a temporary name beside `path` (atomic.temp_file: the mode the umask
    gives), rename into place. `path`'s folder must exist."""
    blob = encode(dims, global_attrs, specs, data)
    tmp = temp_file(path.parent, f".{path.name}.")  # the caller made the folder
    try:
        with open(tmp, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
