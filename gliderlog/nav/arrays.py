"""Small vectorised array helpers navigation shares: carry a logged value forward, find runs."""

from __future__ import annotations

import numpy as np

__all__ = ["ffill", "ffill_bfill", "runs", "prev_index", "NOT_UPDATED_INTS"]

# what some decoders write for "not updated" in int8/int16 columns (SLOCUM.md section 6)
NOT_UPDATED_INTS = (-127.0, -32768.0)


def ffill(x: np.ndarray) -> np.ndarray:
    """Carry the last finite value forward (NaN before the first one)."""
    x = np.asarray(x, dtype="float64")
    ok = np.isfinite(x)
    if ok.all():
        return x.copy()
    # each finite value repeated up to the next one (a NaN for the records before the first):
    # one repeat instead of an index accumulation and a gather over every record
    at = np.flatnonzero(ok)
    return np.repeat(np.concatenate([[np.nan], x[at]]), np.diff(np.concatenate([[0], at, [len(x)]])))


def ffill_bfill(x: np.ndarray) -> np.ndarray:
    """Carry forward, then fill the records before the first finite value with that value."""
    out = ffill(x)
    ok = np.isfinite(out)
    if ok.any() and not ok[0]:
        out[: np.argmax(ok)] = out[np.argmax(ok)]
    return out


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, end_exclusive) of every run of True in a boolean array."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def prev_index(n: int, marks: np.ndarray) -> np.ndarray:
    """For each of n positions, the largest index in sorted `marks` that is <= it (-1 if none)."""
    marks = np.asarray(marks, dtype=np.int64)
    k = np.searchsorted(marks, np.arange(n), side="right") - 1
    return np.where(k >= 0, marks[np.maximum(k, 0)] if len(marks) else -1, -1)
