"""ASCII DBA writer (TWR ``dbd2asc`` form, ``encoding_ver: 2``).

Header lines ``key: value`` as in real ``.dba``/``.dat`` files, then a line of sensor names, one of
units, one of byte sizes, then one space-separated line per record (each line, like TWR's, ends
with a blank). Not-updated values are ``NaN``. Unlike TWR's output (6 significant digits for
float32), values are written so that they parse back exactly: integers as integers, floats as the
shortest decimal that parses back to the same float32/float64 (Arrow's cast, vectorised).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .tables import SensorTable

_CHUNK_RECORDS = 100_000  # records formatted at once; bounds memory (and Arrow's int32 offsets)


def text_column(values: np.ndarray, kind: str) -> pa.StringArray:
    """Shortest round-trip text of each value as an Arrow string array, null where NaN.

    kind: "int" (whole numbers, no decimal point), "f4" (the shortest decimal that parses back
    to the same float32) or "f8" (the shortest that parses back to the same float64). Arrow's
    float-to-string cast is the shortest round-trip form (``0.1``, ``2830``, ``1e+20``, ``-0``).
    """
    v = np.asarray(values, dtype=np.float64)
    missing = np.isnan(v)
    if kind == "int":
        good = v[~missing]
        if np.any(good != np.round(good)) or np.any(np.abs(good) >= 2.0**63):
            raise ValueError("integer column holds values that are not whole numbers")
        arr = pa.array(np.where(missing, 0, v).astype(np.int64), mask=missing)
    elif kind == "f4":
        arr = pa.array(v.astype(np.float32), mask=missing)
    elif kind == "f8":
        arr = pa.array(v, mask=missing)
    else:
        raise ValueError(f"unknown kind {kind!r}")
    return pc.cast(arr, pa.string())


def joined_rows(cols: list[pa.Array], sep: str, missing: str, end: str) -> memoryview:
    """The bytes of all rows: each row's fields joined by `sep`, nulls as `missing`, then `end`."""
    rows = pc.binary_join_element_wise(*cols, sep, null_handling="replace", null_replacement=missing)
    rows = pc.binary_join_element_wise(rows, end, "")
    _, offsets, data = rows.buffers()
    offs = np.frombuffer(offsets, dtype=np.int32, count=len(rows) + 1, offset=4 * rows.offset)
    return memoryview(data)[offs[0] : offs[-1]] if len(rows) else memoryview(b"")


def kind_of_size(size: int) -> str:
    return {1: "int", 2: "int", 4: "f4", 8: "f8"}[size]


def _header(table: SensorTable) -> str:
    h = {k: str(v) for k, v in table.header.items()}
    full = h.get("full_filename", "unknown-1970-001-0-0")
    the8x3 = h.get("the8x3_filename", "00000000")
    ext = h.get("filename_extension", "dbd")
    keys = [
        ("dbd_label", "DBD_ASC(dinkum_binary_data_ascii)file"),
        ("encoding_ver", "2"),
        ("num_ascii_tags", "14"),
        ("all_sensors", "0"),
        ("filename", full),
        ("the8x3_filename", the8x3),
        ("filename_extension", ext),
        ("filename_label", h.get("filename_label", f"{full}-{ext}({the8x3})")),
        ("mission_name", h.get("mission_name", "UNKNOWN.MI")),
        ("fileopen_time", h.get("fileopen_time", "Thu_Jan__1_00:00:00_1970")),
        ("sensors_per_cycle", str(len(table.sensors))),
        ("num_label_lines", "3"),
        ("num_segments", "1"),
        ("segment_filename_0", h.get("segment_filename_0", full)),
    ]
    return "".join(f"{k}: {v}\n" for k, v in keys)


def write_dba(table: SensorTable, path: str | Path) -> Path:
    """Write `table` as an ASCII DBA file at `path` (one line per record, no extra first cycle)."""
    path = Path(path)
    sensors = table.sensors
    for s in sensors:
        if any(c.isspace() for c in s.name + s.units) or not s.name or not s.units:
            raise ValueError(f"sensor {s.name!r}: name and units must be non-empty without blanks")
    kinds = [kind_of_size(s.size) for s in sensors]
    with open(path, "wb") as f:
        f.write(_header(table).encode("ascii"))
        f.write((" ".join(s.name for s in sensors) + " \n").encode("ascii"))
        f.write((" ".join(s.units for s in sensors) + " \n").encode("ascii"))
        f.write((" ".join(str(s.size) for s in sensors) + " \n").encode("ascii"))
        n = table.n_records
        for a in range(0, n, _CHUNK_RECORDS):
            cols = [
                text_column(np.asarray(table.columns[s.name])[a : a + _CHUNK_RECORDS], k)
                for s, k in zip(sensors, kinds)
            ]
            # TWR's lines end with a blank before the newline
            f.write(joined_rows(cols, " ", "NaN", " \n"))
    return path
