"""Profiles from depth and depth rate: each down or up cast between two turning points.

A turning point is a local extreme of the smoothed depth that stands out from its surroundings
by at least `prominence_m` (scipy's peak prominence): a stall (the glider levelling off, then going
on the same way) or small wiggles while hovering are not turning points, so they do not split a
cast. Each cast is then trimmed at both ends: it starts where the depth leaves the band of half a
prominence around its first turning point for the last time, and ends where it first reaches the
band around its last, each end then widened over the records on either side where the depth rate
has the cast's sign and at least `min_rate_mps`. The time at the surface, at the bottom inflexion
and hovering (in waves, or wobbling at depth) is not part of the profile; stalls inside it are. Casts spanning less than
`min_span_m`, or of fewer than `min_points` records, are dropped; a gap in the records longer than
`max_gap_s` ends a cast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ProfileParams:
    prominence_m: float = 2.0
    min_rate_mps: float = 0.02
    min_span_m: float = 3.0
    min_points: int = 5
    smooth_s: float = 20.0
    max_gap_s: float = 600.0


@dataclass(frozen=True)
class Profiles:
    start: np.ndarray  # index of each profile's first record (into the arrays given)
    stop: np.ndarray  # one past its last record
    direction: np.ndarray  # +1 down cast (depth increasing), -1 up cast

    def __len__(self) -> int:
        return len(self.start)


def smoothed(t: np.ndarray, z: np.ndarray, window_s: float) -> np.ndarray:
    """Running mean of `z` over a centred time window (irregular samples), by cumulative sums."""
    if window_s <= 0 or len(z) < 3:
        return z.copy()
    c = np.r_[0.0, np.cumsum(z)]
    lo = np.searchsorted(t, t - window_s / 2, side="left")
    hi = np.searchsorted(t, t + window_s / 2, side="right")
    return (c[hi] - c[lo]) / (hi - lo)


def _turning_points(z: np.ndarray, prominence: float) -> np.ndarray:
    """Indices of alternating maxima and minima of `z`, both ends included."""
    # imported here: scipy.signal takes ~0.5 s to import, and every `process` and `watch` pass
    # checks the [export] section (which imports this module) whether or not it exports
    from scipy.signal import find_peaks

    tops, _ = find_peaks(-z, prominence=prominence)
    bottoms, _ = find_peaks(z, prominence=prominence)
    idx = np.r_[0, tops, bottoms, len(z) - 1]
    kind = np.r_[0, -np.ones(len(tops)), np.ones(len(bottoms)), 0]
    order = np.argsort(idx, kind="stable")
    idx, kind = idx[order], kind[order]
    keep = [0]
    # one pass over turning points (a few per profile, not per record): of two like extremes in a
    # row keep the more extreme one, so that casts alternate
    for i in range(1, len(idx) - 1):
        last = keep[-1]
        if kind[last] == kind[i] and kind[i] != 0:
            if kind[i] * z[idx[i]] > kind[i] * z[idx[last]]:
                keep[-1] = i
        else:
            keep.append(i)
    keep.append(len(idx) - 1)
    return np.unique(idx[keep])


def split_profiles(t: np.ndarray, depth: np.ndarray, params: ProfileParams = ProfileParams()) -> Profiles:
    """Profiles of the records at times `t` (strictly increasing, seconds) with `depth` (m, down).
    Records without a depth belong to no profile's ends but may lie inside one."""
    t = np.asarray(t, float)
    depth = np.asarray(depth, float)
    have = np.flatnonzero(np.isfinite(depth))
    starts, stops, dirs = [], [], []
    if len(have) < params.min_points:
        return Profiles(np.array([], int), np.array([], int), np.array([], int))
    tt, zz = t[have], depth[have]
    breaks = np.flatnonzero(np.diff(tt) > params.max_gap_s) + 1
    for a, b in zip(np.r_[0, breaks], np.r_[breaks, len(tt)]):  # one pass per stretch without gaps
        if b - a < params.min_points:
            continue
        ts, zs = tt[a:b], smoothed(tt[a:b], zz[a:b], params.smooth_s)
        rate = np.gradient(zs, ts)
        turns = _turning_points(zs, params.prominence_m)
        for p, q in zip(turns[:-1], turns[1:]):  # one pass per cast
            sign = 1 if zs[q] > zs[p] else -1
            seg, slow = sign * zs[p:q + 1], sign * rate[p:q + 1] < params.min_rate_mps
            # leave the start's depth band for the last time, reach the end's for the first time...
            band = params.prominence_m / 2
            left, arrived = np.flatnonzero(seg - seg[0] <= band), np.flatnonzero(seg[-1] - seg <= band)
            j0, j1 = left[-1], arrived[0]
            if j1 <= j0:
                continue
            # ...then widen to the moving records on either side: a clean departure from the
            # surface is kept, waves or hovering (slow, or moving the wrong way) are not
            before, after = np.flatnonzero(slow[:j0 + 1]), np.flatnonzero(slow[j1:])
            i0 = p + (before[-1] + 1 if len(before) else 0)
            i1 = p + (j1 + after[0] - 1 if len(after) else len(seg) - 1)
            if i1 - i0 + 1 < params.min_points or np.ptp(zz[a + i0:a + i1 + 1]) < params.min_span_m:
                continue
            starts.append(have[a + i0])
            stops.append(have[a + i1] + 1)
            dirs.append(sign)
    return Profiles(np.array(starts, int), np.array(stops, int), np.array(dirs, int))
