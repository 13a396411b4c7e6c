"""ASCII DBA writer (TWR ``dbd2asc`` form, ``encoding_ver: 2``).

Header lines ``key: value`` as in real ``.dba``/``.dat`` files, then a line of sensor names, one of
units, one of byte sizes, then one space-separated line per record (each line, like TWR's, ends
with a blank). Not-updated values are ``NaN``. Unlike TWR's output (6 significant digits for
float32), values are written so that they parse back exactly: integers as integers, float32 as
the shortest decimal that rounds to the same float32, float64 as Python's repr.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .tables import SensorTable

_CHUNK_RECORDS = 50_000  # records formatted at once; bounds the memory held in Python strings


def format_values(values: np.ndarray, kind: str, missing: str = "NaN") -> list[str]:
    """Shortest round-trip text of each value; `missing` for NaN.

    kind: "int" (whole numbers, written without a decimal point), "f4" (the float32 value's
    shortest repr) or "f8" (float64 repr). Formats each distinct value once, so held or
    repeated values (the common case in glider logs) cost little.
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.full(v.shape[0], missing, dtype=object)
    have = ~np.isnan(v)
    if not have.any():
        return out.tolist()
    good = v[have]
    if kind == "int":
        uniq, inv = np.unique(good.astype(np.int64), return_inverse=True)
        text = uniq.astype(str)
    elif kind == "f4":
        # distinct by bit pattern so that -0.0 keeps its sign
        uniq, inv = np.unique(good.astype(np.float32).view(np.uint32), return_inverse=True)
        text = uniq.view(np.float32).astype(str)
    elif kind == "f8":
        uniq, inv = np.unique(good.view(np.uint64), return_inverse=True)
        text = np.array(list(map(float.__repr__, uniq.view(np.float64).tolist())), dtype=object)
    else:
        raise ValueError(f"unknown kind {kind!r}")
    out[have] = np.asarray(text, dtype=object)[inv.reshape(-1)]
    return out.tolist()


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
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(_header(table))
        f.write(" ".join(s.name for s in sensors) + " \n")
        f.write(" ".join(s.units for s in sensors) + " \n")
        f.write(" ".join(str(s.size) for s in sensors) + " \n")
        n = table.n_records
        for a in range(0, n, _CHUNK_RECORDS):
            cols = [
                format_values(np.asarray(table.columns[s.name])[a : a + _CHUNK_RECORDS], k)
                for s, k in zip(sensors, kinds)
            ]
            f.write(" \n".join(map(" ".join, zip(*cols))) + " \n")
    return path
