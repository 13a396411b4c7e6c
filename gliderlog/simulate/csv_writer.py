"""Plain CSV writer for export-style and dbd2csv-style files.

A header row of the column names in the given order, then one row per record. NaN is an empty
field; a numeric column whose values are all whole numbers (a status, a count) is written as
integers; other floats as their shortest round-trip text (float32 columns as the float32 value's).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from .dba_writer import joined_rows, text_column

_CHUNK_RECORDS = 100_000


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
    arrays = {str(name): np.asarray(col) for name, col in columns.items()}
    if not arrays:
        raise ValueError("no columns to write")
    lengths = {len(a) for a in arrays.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of unequal length: {sorted(lengths)}")
    n = lengths.pop()
    kinds = {name: _kind(a) for name, a in arrays.items()}
    with open(path, "wb") as f:
        f.write((",".join(map(_quote, arrays)) + "\n").encode("utf-8"))
        for a in range(0, n, _CHUNK_RECORDS):
            cols = []
            for name, arr in arrays.items():
                part = arr[a : a + _CHUNK_RECORDS]
                if kinds[name] == "str":
                    cols.append(pa.array([_quote(str(x)) for x in part.tolist()], type=pa.string()))
                elif arr.dtype.kind in "iub":
                    cols.append(pa.array(part.astype(np.int64)).cast(pa.string()))
                else:
                    cols.append(text_column(part, kinds[name]))
            f.write(joined_rows(cols, ",", "", "\n"))
    return path
