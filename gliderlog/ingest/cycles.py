"""Where a binary log's decoded cycles end, read from the cycles' own bytes.

The decoder stops at the first cycle it cannot read and gives the records before it; what
follows is a corrupt tail. Each cycle is a tag byte 'd', two state bits per sensor (0 not
updated, 1 updated with the value it had, 2 a new value, which alone is written), then the new
values. The decoder fills a "same value" cell with the value before it, so its columns cannot say
how long a cycle was; the state bits can.

The usual file is checked at the cost of one cycle: its last decoded record must be the cycle
that ends the data. Only a file failing that is walked cycle by cycle (vectorised, from lengths
guessed from its values and mended where the state bits disagree) to count what was left.
"""

from __future__ import annotations

import numpy as np

from gliderlog.ingest.columns import INT_FILL

TAG = 0x64  # b"d": a data cycle
END = 0x58  # b"X": the end-of-data marker big-endian firmware writes
_SHIFTS = np.array([6, 4, 2, 0], dtype=np.uint8)  # sensor 0 in a state byte's high bits
_VALUE = {1: "i1", 2: "i2", 4: "f4", 8: "f8"}
_MAX_ROUNDS = 64


def states_of(state_bytes: np.ndarray, n_sensors: int) -> np.ndarray:
    """(cycles, state bytes) uint8 -> (cycles, n_sensors) state of each sensor, 0-2 (3 is damage)."""
    bits = (state_bytes[..., None] >> _SHIFTS) & 3
    return bits.reshape(*state_bytes.shape[:-1], -1)[..., :n_sensors]


def data_end(data: np.ndarray) -> int:
    """Offset of the end of the cycles: before a closing 'X' (and a newline a copy added), else the end."""
    end = len(data)
    while end and data[end - 1] in (0x0A, 0x0D):
        end -= 1
    return end - 1 if end and data[end - 1] == END else len(data)


def undecoded_bytes(data: np.ndarray, n: int, state_bytes: int, sizes: np.ndarray, columns: list[np.ndarray],
                    last: np.ndarray, last_unset: np.ndarray, byte_order: str) -> int | None:
    """Bytes of `data` (the cycles, after the known-bytes cycle) past the `n` cycles the decoder
    read, less a closing 'X': 0 for a log read to its end, None where the walk cannot place them.
    `last`, `last_unset`: the decoded last cycle (`columns.Decoded`)."""
    end = data_end(data)
    if n == 0:
        return end
    sizes = np.asarray(sizes, dtype=np.int64)
    if _ends_with(data, end, state_bytes, sizes, last, last_unset, byte_order):
        return 0
    fill = np.array([INT_FILL.get(c.dtype, np.nan) for c in columns])  # NaN never equals: floats by NaN alone
    stop = _walk(data, n, state_bytes, sizes, columns, fill)
    return None if stop is None else max(end - stop, 0)


def _ends_with(data, end, state_bytes, sizes, last, unset, byte_order) -> bool:
    """Is the cycle ending at `end` the decoded record `last` (state bits agreeing with what is set
    in it, each new value equal to the decoded one)?"""
    shortest, longest = 1 + state_bytes, 1 + state_bytes + int(sizes[~unset].sum())  # what it set, at most
    lo = max(end - longest, 0)
    starts = np.flatnonzero(data[lo:max(end - shortest + 1, lo)] == TAG) + lo
    if not len(starts):
        return False
    states = states_of(data[starts[:, None] + 1 + np.arange(state_bytes)], len(sizes))
    length = 1 + state_bytes + (states == 2).astype(np.int64) @ sizes
    fits = (length == end - starts) & ~np.any((states == 0) & ~unset, axis=1) & ~np.any(states == 3, axis=1)
    for s, st in zip(starts[fits], states[fits]):
        new = np.flatnonzero(st == 2)
        if _same_values(data, int(s) + 1 + state_bytes, new, sizes, last, byte_order):
            return True
    return False


def _same_values(data, offset, new, sizes, last, byte_order) -> bool:
    if byte_order not in ("big", "little"):
        return True  # the structure alone then
    order = ">" if byte_order == "big" else "<"
    pos = offset + np.concatenate(([0], np.cumsum(sizes[new])[:-1])).astype(np.int64)
    for size in np.unique(sizes[new]):
        pick = sizes[new] == size
        if int(size) not in _VALUE:
            return False
        raw = data[pos[pick][:, None] + np.arange(size)].reshape(-1)
        read = np.frombuffer(raw.tobytes(), dtype=order + _VALUE[int(size)]).astype(np.float64)
        decoded = last[new[pick]]
        both = np.isfinite(read) & np.isfinite(decoded)
        if not np.array_equal(read[both], decoded[both]):
            return False
    return True


def _walk(data, n, state_bytes, sizes, columns, fill) -> int | None:
    """Offset just past cycle n-1, walking the cycles from the first: lengths guessed from the
    values (a value equal to the one before was 'the same'), each guess the state bits at its
    offset disagree with mended, one per round; None if that does not settle."""
    lengths = 1 + state_bytes + _new_value_bytes(columns, sizes, fill, n)
    for _ in range(_MAX_ROUNDS):
        starts = np.concatenate(([0], np.cumsum(lengths[:-1])))
        inside = starts + 1 + state_bytes <= len(data)
        k_out = int(np.argmin(inside)) if not inside.all() else n
        s = starts[:k_out]
        states = states_of(data[s[:, None] + 1 + np.arange(state_bytes)], len(sizes))
        read = 1 + state_bytes + (states == 2).astype(np.int64) @ sizes
        bad = np.flatnonzero((data[s] != TAG) | (read != lengths[:k_out]))
        if not len(bad):
            if k_out < n:
                return None  # the decoder read cycles past the data: we are not where it was
            return int(starts[-1] + lengths[-1])
        k = int(bad[0])
        if data[s[k]] != TAG:
            return None  # every cycle before it placed, and this is none: not the decoder's walk
        lengths[k] = read[k]
    return None


def _new_value_bytes(columns, sizes, fill, n) -> np.ndarray:
    """Per cycle, the bytes of the values that differ from the ones before them (a file the
    decoder stopped in: per sensor, not per cycle, and only then)."""
    out = np.zeros(n, dtype=np.int64)
    for col, size, marker in zip(columns, sizes, fill):
        col = np.asarray(col[:n], dtype=np.float64)
        idx = np.flatnonzero(np.isfinite(col) & (col != marker))
        if not len(idx):
            continue
        changed = np.concatenate(([True], col[idx][1:] != col[idx][:-1]))
        out[idx[changed]] += int(size)
    return out
