"""Shared helpers for turning decoded numpy columns into the raw table's Arrow columns."""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

# xarray-dbd's "not updated" marks for integer sensors; floats use NaN.
INT_FILL = {np.dtype("int8"): -127, np.dtype("int16"): -32768}
TIME_SENSORS = ("m_present_time", "sci_m_present_time")
# every sensor name in the masterdata and in the real logs we hold (c_bb2flsV2_on has capitals)
SLOCUM_NAME = re.compile(r"[A-Za-z0-9_]+")


@dataclass
class Decoded:
    table: pa.Table
    counts: np.ndarray  # per column, the cycles that set it (the first included)
    last: np.ndarray  # the last cycle's values, float64 (what `cycles` checks the file's end against)
    last_unset: np.ndarray  # per column, True where the last cycle left it unset


def decoded_to_arrow(names: list[str], columns: list[np.ndarray]) -> Decoded:
    """The decoded columns without their first cycle as a table, each column's update count, and
    the last cycle's values.

    The first cycle of a binary file repeats the previous file (SLOCUM.md 2.5) and is dropped;
    a column not updated after it is left out. Counts include the first cycle (the decoder read
    it). Fields are nullable only where they hold nulls: NaN-marked floats need no definition levels.
    Full-resolution logs have ~1700 columns, so the work is done per dtype on one stacked 2-D
    array, and every column of a dtype is a view into that array's one buffer (an offset past its
    row's first cycle): a buffer or a numpy slice per column cost more than decoding the file.
    """
    counts = np.zeros(len(columns), dtype=np.int64)
    last, last_unset = np.full(len(columns), np.nan), np.ones(len(columns), dtype=bool)
    arrays: list[pa.Array | None] = [None] * len(columns)
    fields: list[pa.Field | None] = [None] * len(columns)
    groups: dict[np.dtype, list[int]] = defaultdict(list)
    for i, col in enumerate(columns):
        groups[col.dtype].append(i)
    for dtype, idx in groups.items():
        stacked = np.stack([columns[i] for i in idx])
        width = stacked.shape[1]
        if width == 0:  # no cycle decoded (not even the first): no column, no update
            continue
        if dtype.kind == "f":
            missing = np.isnan(stacked)
        else:
            missing = stacked == INT_FILL[dtype] if dtype in INT_FILL else np.zeros(stacked.shape, bool)
        unset = np.count_nonzero(missing, axis=1)
        last[idx], last_unset[idx] = stacked[:, -1], missing[:, -1]
        counts[idx] = width - unset
        nulls = (unset - missing[:, 0]).tolist()  # after the first cycle
        length = width - 1
        data = pa.py_buffer(stacked)
        # NaN marks "not updated" in floats; integers need a validity bitmap, one over the stack
        validity = None if dtype.kind == "f" else pa.py_buffer(np.packbits(~missing, axis=None, bitorder="little"))
        arrow_type = pa.from_numpy_dtype(dtype)
        for j, i in enumerate(idx):
            if nulls[j] == length:
                continue
            bitmap = validity if nulls[j] else None
            arrays[i] = pa.Array.from_buffers(arrow_type, length, [bitmap, data], null_count=nulls[j] if bitmap else 0,
                                              offset=j * width + 1)
            fields[i] = pa.field(names[i], arrow_type, nullable=bitmap is not None)
    kept = [i for i, a in enumerate(arrays) if a is not None]
    schema = pa.schema([fields[i] for i in kept])
    return Decoded(pa.Table.from_arrays([arrays[i] for i in kept], schema=schema), counts, last, last_unset)


def first_cycle_rows(table: pa.Table) -> np.ndarray:
    """The rows of a text log that are its computers' first cycles, to drop as the binary's first
    cycle is (SLOCUM.md 2.5: it repeats the previous file's values, a fix among them): dbd2asc and
    dbd2csv print it. A log of one computer: its first row. One of both (dba_merge): the first row
    of each, a science row being one of science sensors only (dba_merge gives it the flight clock
    too; a full flight log carries `sci_m_present_time` in every row, so the clock cannot tell)."""
    if not table.num_rows:
        return np.zeros(0, dtype=np.int64)
    science = _set(table, "sci_m_present_time") if "sci_m_present_time" in table.column_names else None
    if science is None or not science.any():
        return np.zeros(1, dtype=np.int64)
    for name in table.column_names:
        if not name.startswith("sci_") and name != "m_present_time":
            science &= ~_set(table, name)
    if not science.any() or science.all():
        return np.zeros(1, dtype=np.int64)
    return np.unique([np.argmax(science), np.argmax(~science)])


def _set(table: pa.Table, name: str) -> np.ndarray:
    values = table.column(name).to_numpy(zero_copy_only=False)
    return ~np.isnan(values) if values.dtype.kind == "f" else np.ones(len(values), dtype=bool)


def without_rows(table: pa.Table, rows: np.ndarray) -> pa.Table:
    if not len(rows):
        return table
    keep = np.ones(table.num_rows, dtype=bool)
    keep[rows] = False
    return table.filter(pa.array(keep))


def time_from_seconds(seconds: np.ndarray) -> pa.Array:
    """Unix seconds (float, NaN for missing) as timestamp[ns, UTC]."""
    seconds = np.asarray(seconds, dtype="float64")
    missing = ~np.isfinite(seconds) | (np.abs(seconds) > 9.2e9)
    ns = np.where(missing, 0, np.round(np.where(missing, 0, seconds) * 1e9)).astype("int64")
    return pa.array(ns, type=pa.timestamp("ns", tz="UTC"), mask=missing if missing.any() else None)


def merged_time(columns: dict[str, np.ndarray]) -> np.ndarray:
    """Record time in seconds: the flight clock, else the science clock."""
    out = None
    for name in TIME_SENSORS:
        col = columns.get(name)
        if col is None:
            continue
        col = np.asarray(col, dtype="float64")
        out = col.copy() if out is None else np.where(np.isnan(out), col, out)
    if out is None:
        raise KeyError("no time sensor")
    return out


def clock_flags(seconds: np.ndarray, clock: str = "clock") -> list[str]:
    """A flag when the record clock steps backwards (kept, not rejected: the data may still be good);
    the record named is the file's (1-based), whatever records between have no time."""
    rows = np.flatnonzero(np.isfinite(seconds))
    back = np.flatnonzero(np.diff(seconds[rows]) < 0)
    if not back.size:
        return []
    return [f"{clock} goes backwards {back.size} times (first after record {int(rows[back[0]]) + 1})"]


def name_flags(names: list[str]) -> list[str]:
    """A flag when sensor names hold characters no Slocum name has (a damaged label line or cache):
    their columns are kept under the names as read, and a sensor navigation looks for by name may
    then be missing, so the report says which."""
    odd = [n for n in names if not SLOCUM_NAME.fullmatch(n)]
    if not odd:
        return []
    shown = ", ".join(repr(n[:40]) for n in odd[:5]) + (f" and {len(odd) - 5} more" if len(odd) > 5 else "")
    return [f"{len(odd)} sensor name(s) with characters a Slocum name never has (a damaged label line or cache), "
            f"kept as read: {shown}"]
