"""Dives and surfacings: which flight records are underwater, numbered into dives and surface
intervals.

Sources, best first: `x_dr_state` where logged (1 = underwater DR, SLOCUM.md section 4; carried
forward, since it is logged on change), otherwise depth and fixes: deeper than `surface_depth_m` is
underwater, shallow excursions that never reach `min_dive_depth_m` are surface, and short shallow
moments (< `min_surface_s`) without a GPS fix inside a dive are underwater. GPS fixes come only at
the surface, and some depth sensors read 2-3 m there (real files mix 0.05 m and 2-3 m records in
one surfacing): a run of fixes logged shallower than `min_dive_depth_m`, no more than
`FIX_RUN_GAP_S` apart, is a surfacing whatever the depth reads, and so are the records around it
as deep as its deepest fix (plus `surface_depth_m`, at most `min_dive_depth_m`). A surfacing with
fixes is never inside a dive. A fix on a record
without a depth of its own is at the surface (decimated files log depth only underwater), but a fix
does not make a record with a logged depth a surface record: decimated files log the last fix seconds into the descent (e.g. at
3.4 m, and up to minutes in, in usf-bass .sbd): `fix_surfacing` gives such a fix to the
surfacing it came from and `fix_nav_record` places it at that surfacing's last record (it was taken
before the glider left). Where x_dr_state is logged, a record deeper than `min_dive_depth_m` is
underwater whatever the state says. Works on any run of records: one holding only a surface interval gives no dive, one
that starts or ends mid-dive gives a dive without a surfacing on that side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from gliderlog.nav.arrays import ffill, ffill_bfill, runs

__all__ = ["Phases", "detect_phases", "fix_surfacing", "fix_nav_record"]

FIX_RUN_GAP_S = 300.0  # fixes further apart than this are not one surfacing's (a dive lasts far longer)
MAX_VERTICAL_MPS = 0.5  # no glider climbs or dives faster: bounds how shallow an unlogged moment can be


@dataclass
class Phases:
    """Per record: `underwater` (bool), `dive` (id, -1 at the surface), `surfacing` (id, -1
    underwater). Tables: `dives` (dive, i_start, i_end inclusive, surfacing_before,
    surfacing_after; -1 where the records begin or end underwater) and `surfacings` (surfacing,
    i_start, i_end inclusive)."""

    underwater: np.ndarray
    dive: np.ndarray
    surfacing: np.ndarray
    dives: pd.DataFrame
    surfacings: pd.DataFrame

    @property
    def phase(self) -> np.ndarray:
        return np.where(self.underwater, "underwater", "surface").astype(object)


def _clean_state(x: np.ndarray | None) -> np.ndarray | None:
    if x is None:
        return None
    x = np.asarray(x, dtype="float64").copy()
    x[x < 0] = np.nan  # no state is negative
    return x if np.isfinite(x).any() else None


def _from_depth(time_s, depth_m, fix_record, surface_depth_m, min_dive_depth_m, min_surface_s) -> np.ndarray:
    d = ffill_bfill(depth_m)
    if not np.isfinite(d).any():
        return np.zeros(len(time_s), bool)
    under = d > surface_depth_m
    # a fix where depth was not logged (decimated files) is at the surface, whatever depth was last,
    # unless the logged depths either side are too deep to have reached it in the time between
    # (usf-sam .sbd logs a fix 10 minutes into the descent, at 15 m, 17 s from both neighbours)
    unlogged_fix = fix_record & ~np.isfinite(np.asarray(depth_m, "float64"))
    under &= ~(unlogged_fix & (_shallowest_reachable_m(time_s, depth_m) <= surface_depth_m))
    for a, b in _fix_runs(time_s, d, fix_record, surface_depth_m, min_dive_depth_m):
        under[a:b + 1] = False
    # underwater excursions that never reach a dive's depth are surface bobbing
    s, e = runs(under)
    if len(s):
        padded = np.append(d, -np.inf)  # reduceat needs every index < len
        deepest = np.maximum.reduceat(padded, np.column_stack([s, e]).ravel())[::2]
        for a, b in zip(s[deepest < min_dive_depth_m], e[deepest < min_dive_depth_m]):
            under[a:b] = False
    # short shallow moments inside a dive (no fix, bounded by underwater on both sides)
    s, e = runs(~under)
    for a, b in zip(s, e):
        if a == 0 or b == len(under):
            continue
        if time_s[b - 1] - time_s[a] < min_surface_s and not fix_record[a:b].any():
            under[a:b] = True
    return under


def _shallowest_reachable_m(time_s, depth_m) -> np.ndarray:
    """Per record, the shallowest depth (m) the glider can have been at, given the logged depths
    before and after it and MAX_VERTICAL_MPS (-inf where one side logs none)."""
    t = np.asarray(time_s, "float64")
    z = np.asarray(depth_m, "float64")
    ok = np.isfinite(z)
    if not ok.any():
        return np.full(len(t), -np.inf)
    idx = np.flatnonzero(ok)
    j = np.searchsorted(idx, np.arange(len(t)), side="right") - 1  # last logged at or before
    has_prev = j >= 0
    prev = np.where(has_prev, z[idx[np.maximum(j, 0)]] - MAX_VERTICAL_MPS * (t - t[idx[np.maximum(j, 0)]]), -np.inf)
    k = np.searchsorted(idx, np.arange(len(t)), side="left")  # first logged at or after
    has_next = k < len(idx)
    kk = np.minimum(k, len(idx) - 1)
    nxt = np.where(has_next, z[idx[kk]] - MAX_VERTICAL_MPS * (t[idx[kk]] - t), -np.inf)
    return np.maximum(prev, nxt)


def _fix_runs(time_s, d, fix_record, surface_depth_m, min_dive_depth_m) -> list[tuple[int, int]]:
    """(first, last) record of each surfacing that fixes show: runs of shallow fix records no more
    than FIX_RUN_GAP_S apart, widened to the neighbouring records as shallow as the run's own level
    (the deepest its fixes were logged at, plus surface_depth_m, at most min_dive_depth_m: the
    sensor's surface offset varies within one surfacing). One step per run, not per record."""
    f = np.flatnonzero(fix_record & (d < min_dive_depth_m))
    if len(f) == 0:
        return []
    breaks = np.flatnonzero(np.diff(time_s[f]) > FIX_RUN_GAP_S) + 1
    spans = []
    for run in np.split(f, breaks):
        level = min(float(d[run].max()) + surface_depth_m, min_dive_depth_m)
        before = _nearest_deeper(d, int(run[0]), level, -1)
        after = _nearest_deeper(d, int(run[-1]), level, +1)
        spans.append((0 if before is None else before + 1, len(d) - 1 if after is None else after - 1))
    return spans


def _nearest_deeper(d, i: int, level: float, step: int) -> int | None:
    """The nearest record before (step -1) or after (+1) record i deeper than level, searched in
    growing windows: the descent or ascent is usually a few records away, the whole array is not."""
    width = 256
    while True:
        lo, hi = (max(i - width, 0), i) if step < 0 else (i + 1, min(i + 1 + width, len(d)))
        hit = np.flatnonzero(d[lo:hi] > level)
        if len(hit):
            return lo + int(hit[-1] if step < 0 else hit[0])
        if (step < 0 and lo == 0) or (step > 0 and hi == len(d)):
            return None
        width *= 4


def detect_phases(time_s, depth_m, *, x_dr_state=None, state_carried=None, fix_record=None,
                  surface_depth_m: float = 1.0, min_dive_depth_m: float = 3.0, min_surface_s: float = 60.0) -> Phases:
    """Classify records and number dives/surfacings (see module doc). `fix_record`: bool per
    record, True where a GPS position was logged. `state_carried`: bool per record, whether its
    segment's log lists x_dr_state (`FlightRecords.carried`; None: all do); the state is not carried
    forward into records whose log does not, nor from them into the next that does (unknown until
    it is logged)."""
    time_s = np.asarray(time_s, dtype="float64")
    n = len(time_s)
    fix_record = np.zeros(n, bool) if fix_record is None else np.asarray(fix_record, bool)
    depth_m = np.full(n, np.nan) if depth_m is None else np.asarray(depth_m, "float64")
    under = _from_depth(time_s, depth_m, fix_record, surface_depth_m, min_dive_depth_m, min_surface_s)
    state = _clean_state(x_dr_state)
    if state is not None:
        if state_carried is not None:  # -1, no state, stands for "not known here" until ffill is done
            state = np.where(np.asarray(state_carried, bool), state, -1.0)
        st = ffill(state)
        known = st >= 0
        deep = ffill_bfill(depth_m) > min_dive_depth_m if np.isfinite(depth_m).any() else np.zeros(n, bool)
        under = np.where(known, (st == 1) | deep, under)
    dive = np.full(n, -1, np.int64)
    surf = np.full(n, -1, np.int64)
    ds, de = runs(under)
    ss, se = runs(~under)
    for k, (a, b) in enumerate(zip(ds, de)):
        dive[a:b] = k
    for k, (a, b) in enumerate(zip(ss, se)):
        surf[a:b] = k
    before = np.array([surf[a - 1] if a > 0 else -1 for a in ds], np.int64)
    after = np.array([surf[b] if b < n else -1 for b in de], np.int64)
    dives = pd.DataFrame({"dive": np.arange(len(ds), dtype=np.int64), "i_start": ds.astype(np.int64),
                          "i_end": (de - 1).astype(np.int64), "surfacing_before": before, "surfacing_after": after})
    surfacings = pd.DataFrame({"surfacing": np.arange(len(ss), dtype=np.int64), "i_start": ss.astype(np.int64),
                               "i_end": (se - 1).astype(np.int64)})
    return Phases(under, dive, surf, dives, surfacings)


def fix_surfacing(phases: Phases, time_s, latency_s: float = 600.0) -> np.ndarray:
    """Per record, the surfacing a fix logged there belongs to: its own at the surface; for a
    record already underwater, the surfacing just before when the record is at most `latency_s`
    after that surfacing's last record (decimated files log the last surface fix late, into the
    descent: minutes late in usf-bass .sbd); else -1."""
    t = np.asarray(time_s, "float64")
    out = phases.surfacing.copy()
    if len(phases.surfacings) == 0:
        return out
    ends = phases.surfacings.i_end.to_numpy()
    uw = np.flatnonzero(phases.underwater)
    k = np.searchsorted(ends, uw, side="right") - 1  # the last surfacing ending before the record
    ok = k >= 0
    late = t[uw[ok]] - t[ends[k[ok]]] <= latency_s
    out[uw[ok][late]] = phases.surfacings.surfacing.to_numpy()[k[ok][late]]
    return out


def fix_nav_record(phases: Phases, fix_record, fix_surfacing_id) -> np.ndarray:
    """The record at which navigation places each fix: its own, except that a fix logged
    underwater but claimed by a surfacing is placed at that surfacing's last record (the fix was
    taken at the surface, before the glider left it)."""
    rec = np.asarray(fix_record, np.int64)
    sid = np.asarray(fix_surfacing_id, np.int64)
    late = phases.underwater[rec] & (sid >= 0) if len(rec) else np.zeros(0, bool)
    out = rec.copy()
    if late.any():
        out[late] = phases.surfacings.i_end.to_numpy()[sid[late]]
    return out
