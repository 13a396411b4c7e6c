"""Where a binary log's decoded cycles end, read from the cycles' own bytes.

The decoder stops at the first cycle it cannot read and gives the records before it; what
follows is a corrupt tail. Each cycle is a tag byte 'd', two state bits per sensor (0 not
updated, 1 updated with the value it had, 2 a new value, which alone is written), then the new
values. The decoder fills a "same value" cell with the value before it, so its columns cannot say
how long a cycle was; the state bits can.

The usual file is checked at the cost of one cycle: its last decoded record must be the cycle
that ends the data. Only a file failing that (a damaged one) is walked, cycle by cycle from its
state bytes, to count what was left: a loop per cycle, but of one table look-up per state byte.
"""

from __future__ import annotations

import numpy as np

TAG = 0x64  # b"d": a data cycle
END = 0x58  # b"X": the end-of-data marker big-endian firmware writes
_SHIFTS = np.array([6, 4, 2, 0], dtype=np.uint8)  # sensor 0 in a state byte's high bits
_VALUE = {1: "i1", 2: "i2", 4: "f4", 8: "f8"}


def states_of(state_bytes: np.ndarray, n_sensors: int) -> np.ndarray:
    """(cycles, state bytes) uint8 -> (cycles, n_sensors) state of each sensor, 0-2 (3 is damage)."""
    bits = (state_bytes[..., None] >> _SHIFTS) & 3
    return bits.reshape(*state_bytes.shape[:-1], -1)[..., :n_sensors]


def data_end(data: np.ndarray) -> int:
    """Offset of the end of the cycles: before a closing 'X' (and a newline a copy added, two bytes
    at most), else the end."""
    end = len(data)
    while end > len(data) - 2 and end and data[end - 1] in (0x0A, 0x0D):
        end -= 1
    return end - 1 if end and data[end - 1] == END else len(data)


def undecoded_bytes(data: np.ndarray, n: int, state_bytes: int, sizes: np.ndarray, last: np.ndarray,
                    last_unset: np.ndarray, byte_order: str) -> int | None:
    """Bytes of `data` (the cycles, after the known-bytes cycle) past the `n` cycles the decoder
    read, less a closing 'X': 0 for a log read to its end, None where the walk cannot place them.
    `last`, `last_unset`: the decoded last cycle (`columns.Decoded`)."""
    end = data_end(data)
    if n == 0:
        return end
    sizes = np.asarray(sizes, dtype=np.int64)
    # what the last cycle set bounds its length; a value written as new may read as unset (a NaN,
    # an inf, the decoder's -127 or -32768 marks), so failing that, any length
    for longest in (int(sizes[~last_unset].sum()), int(sizes.sum())):
        if _ends_with(data, end, state_bytes, sizes, last, last_unset, byte_order, longest):
            return 0
    stop = _walk(data, n, state_bytes, sizes)
    return None if stop is None else max(end - stop, 0)


def _ends_with(data, end, state_bytes, sizes, last, unset, byte_order, longest_values: int) -> bool:
    """Is the cycle ending at `end` the decoded record `last` (state bits agreeing with what is set
    in it, each new value equal to the decoded one, one at least: a cycle of no new value could be
    any such cycle), its values at most `longest_values` bytes? (Real logs' clocks are new each cycle.)"""
    shortest, longest = 1 + state_bytes, 1 + state_bytes + longest_values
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
        return False  # values unreadable: the walk decides
    order = ">" if byte_order == "big" else "<"
    compared = 0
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
        compared += int(both.sum())
    return compared > 0


def _walk(data, n, state_bytes, sizes) -> int | None:
    """Offset just past cycle n-1, walking the cycles from the first; None where a cycle the
    decoder read is not there (not the decoder's walk: then the caller's bound serves)."""
    values = _value_bytes(sizes, state_bytes)
    positions = np.arange(state_bytes)
    at = 0
    for _ in range(n):
        if at + 1 + state_bytes > len(data) or data[at] != TAG:
            return None
        at += 1 + state_bytes + int(values[positions, data[at + 1:at + 1 + state_bytes]].sum())
    return at if at <= len(data) else None


def _value_bytes(sizes, state_bytes) -> np.ndarray:
    """(state byte position, its value) -> bytes of the new values of its four sensors."""
    padded = np.zeros(4 * state_bytes, dtype=np.int64)
    padded[:len(sizes)] = sizes
    states = (np.arange(256, dtype=np.uint8)[:, None] >> _SHIFTS) & 3  # (256, 4)
    return ((states[None, :, :] == 2) * padded.reshape(state_bytes, 1, 4)).sum(axis=2)
