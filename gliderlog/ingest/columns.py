"""Shared helpers for turning decoded numpy columns into the raw table's Arrow columns."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

# xarray-dbd's "not updated" marks for integer sensors; floats use NaN.
INT_FILL = {np.dtype("int8"): -127, np.dtype("int16"): -32768}
TIME_SENSORS = ("m_present_time", "sci_m_present_time")


def updated_mask(column: np.ndarray) -> np.ndarray:
    """True where the record updated the sensor."""
    if column.dtype.kind == "f":
        return ~np.isnan(column)
    fill = INT_FILL.get(column.dtype)
    return np.ones(column.shape, bool) if fill is None else column != fill


def to_arrow(column: np.ndarray) -> pa.Array:
    """Floats keep NaN for not updated (zero copy); integers get nulls."""
    if column.dtype.kind == "f":
        return pa.array(column)
    fill = INT_FILL.get(column.dtype)
    if fill is None:
        return pa.array(column)
    mask = column == fill
    return pa.array(column, mask=mask) if mask.any() else pa.array(column)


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


def clock_flags(seconds: np.ndarray) -> list[str]:
    """A flag when the record clock steps backwards (kept, not rejected: the data may still be good)."""
    finite = seconds[np.isfinite(seconds)]
    back = np.flatnonzero(np.diff(finite) < 0)
    if not back.size:
        return []
    return [f"clock goes backwards {back.size} times (first after record {int(back[0]) + 1})"]
