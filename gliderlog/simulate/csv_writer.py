"""Plain CSV writer for export-style and dbd2csv-style files.

A header row of the column names in the given order, then one row per record. NaN is an empty
field; a numeric column whose values are all whole numbers (a status, a count) is written as
integers; other floats as their shortest round-trip repr (float32 columns as the float32 value's).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dba_writer import format_values

_CHUNK_RECORDS = 50_000


def _quote(field: str) -> str:
    if any(c in field for c in ',"\r\n'):
        return '"' + field.replace('"', '""') + '"'
    return field


def _kind(values: np.ndarray) -> str:
    if values.dtype.kind in "iub":
        return "int"
    if values.dtype.kind != "f":
        return "str"
    v = values[~np.isnan(values)]
    if v.size and np.all(np.isfinite(v)) and np.all(v == np.round(v)) and np.all(np.abs(v) < 2.0**53):
        return "int"
    return "f4" if values.dtype == np.float32 else "f8"


def write_export_csv(columns: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write `columns` (name → 1-D array, all the same length) as CSV at `path`."""
    path = Path(path)
    arrays = {name: np.asarray(col) for name, col in columns.items()}
    lengths = {len(a) for a in arrays.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of unequal length: {sorted(lengths)}")
    n = lengths.pop() if lengths else 0
    kinds = {name: _kind(a) for name, a in arrays.items()}
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(",".join(_quote(str(name)) for name in arrays) + "\n")
        for a in range(0, n, _CHUNK_RECORDS):
            cols = []
            for name, arr in arrays.items():
                part = arr[a : a + _CHUNK_RECORDS]
                k = kinds[name]
                if k == "str":
                    cols.append([_quote(str(x)) for x in part.tolist()])
                elif arr.dtype.kind in "iub":
                    cols.append(part.astype(np.int64).astype(str).tolist())
                else:
                    cols.append(format_values(part, k, missing=""))
            f.write("\n".join(map(",".join, zip(*cols))) + "\n")
    return path
