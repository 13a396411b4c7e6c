"""Per-record time sanity: a record whose time cannot be its file's is dropped, counted and flagged.

Bit flips, zeroed blocks and modem noise turn a record's clock into 0, 1923 or 2091. Such a record
must not become a deployment's first record (its name), split a mission or reach the replay (MCAP
times are unsigned). What is plausible for a record:

* a finite time between EARLIEST_S (no Slocum flew before) and a day past the present;
* not more than BEFORE_OPEN_S before its file's header `fileopen_time`, nor more than AFTER_OPEN_S
  after it (a merged DBA or CSV export may span a whole deployment);
* not a jump of more than JUMP_S from the running median of its neighbours (a lone bad record among
  good ones; the step between a merged file's flight and science rows is not lone).

A header `fileopen_time` that its own records contradict is not used for the window (the records
are kept, the file flagged); the catalogue does not trust such a header for splitting either.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

EARLIEST_S = 631152000.0  # 1990-01-01T00:00Z
FUTURE_S = 86400.0  # clocks a little ahead of ours are fine
BEFORE_OPEN_S = 86400.0
AFTER_OPEN_S = 400 * 86400.0
JUMP_S = 3600.0
WINDOW = 9  # records in the running median (odd)


def plausible_epoch(t: float | None, now_s: float | None = None) -> bool:
    now_s = time.time() if now_s is None else now_s
    return t is not None and np.isfinite(t) and EARLIEST_S <= t <= now_s + FUTURE_S


def _lone_jumps(t: np.ndarray) -> np.ndarray:
    """Records further than JUMP_S from the median of the WINDOW records around them."""
    n = len(t)
    if n < 3:
        return np.zeros(n, bool)
    w = min(WINDOW, n if n % 2 else n - 1)
    half = w // 2
    padded = np.concatenate([np.full(half, t[0]), t, np.full(half, t[-1])])
    median = np.median(sliding_window_view(padded, w), axis=1)
    return np.abs(t - median) > JUMP_S


def implausible_times(seconds: np.ndarray, fileopen_s: float | None, *, now_s: float | None = None) -> tuple[np.ndarray, dict[str, int], list[str]]:
    """(mask of records to drop, count per reason, flags) for a file's record times in Unix seconds."""
    t = np.asarray(seconds, dtype="float64")
    now_s = time.time() if now_s is None else now_s
    reasons: dict[str, np.ndarray] = {}
    flags: list[str] = []
    reasons["no time"] = ~np.isfinite(t)
    possible = ~reasons["no time"]
    reasons["impossible time"] = possible & ((t < EARLIEST_S) | (t > now_s + FUTURE_S))
    ok = possible & ~reasons["impossible time"]

    if plausible_epoch(fileopen_s, now_s) and ok.any():
        centre = float(np.median(t[ok]))
        if fileopen_s - BEFORE_OPEN_S <= centre <= fileopen_s + AFTER_OPEN_S:
            reasons["before its file was opened"] = ok & (t < fileopen_s - BEFORE_OPEN_S)
            reasons["long after its file was opened"] = ok & (t > fileopen_s + AFTER_OPEN_S)
            ok &= ~(reasons["before its file was opened"] | reasons["long after its file was opened"])
        else:
            flags.append(f"header fileopen_time ({_iso(fileopen_s)}) disagrees with the records "
                         f"(median {_iso(centre)}): records kept, the header time not used")

    jumps = np.zeros(len(t), bool)
    idx = np.flatnonzero(ok)
    jumps[idx] = _lone_jumps(t[idx])
    reasons["a lone jump from its neighbours"] = jumps
    drop = ~ok | jumps
    counts = {k: int(v.sum()) for k, v in reasons.items() if v.any()}
    if counts:
        detail = ", ".join(f"{n} {why}" for why, n in counts.items())
        flags.append(f"dropped {int(drop.sum())} of {len(t)} records with implausible times ({detail})")
    return drop, counts, flags


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t))
