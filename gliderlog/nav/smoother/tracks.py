"""The smoother's solution turned into what navigation writes: per record the track, the raw DR
and where the position came from; per dive its mean current and raw DR discrepancy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gliderlog.nav.smoother.problem import Problem

__all__ = ["Tracks", "surfacings_of", "tracks", "unknowns"]

_CHUNK = 1 << 16


@dataclass(frozen=True)
class Tracks:
    """Per record: east_m, north_m, dr_east_m, dr_north_m, kind (as `SmootherResult`). Per dive:
    current_mps and df_m (east, north columns; NaN where the dive has none)."""

    east_m: np.ndarray
    north_m: np.ndarray
    dr_east_m: np.ndarray
    dr_north_m: np.ndarray
    kind: np.ndarray
    current_mps: np.ndarray
    df_m: np.ndarray


def unknowns(p: Problem, x):
    """x as P (ns, 2), d (ns, 2), the bend q (ns, 2) and the current's basis coefficients C (nb, 2)."""
    ns = p.ns
    return (x[:2 * ns].reshape(ns, 2), x[2 * ns:4 * ns].reshape(ns, 2), x[4 * ns:6 * ns].reshape(ns, 2),
            x[6 * ns:p.iG].reshape(p.nb, 2))


def drifted(p: Problem, s, P, d, q, s_s):
    """Where surfacing s's drift takes the glider s_s seconds after its arrival (P, d, q: its rows)."""
    return P + d * s_s[:, None] + q * p.bend(s, s_s)[:, None]


def tracks(p: Problem, x, steps) -> Tracks:
    """The solution x per record and per dive; `steps`: `dr_sums`' per-step displacements at x's
    globals. Axis by axis, so that few per-record arrays are held at once."""
    n, nd, ns, nk, sb, sa, start, end, T = p.n, p.nd, p.ns, p.nk, p.sb, p.sa, p.start, p.end, p.T
    P, d, q, C = unknowns(p, x)
    before = np.maximum(sb, 0)
    B = np.where((sb >= 0)[:, None], drifted(p, before, P[before], d[before], q[before], p.tau[before]) if ns else 0.0, 0.0)
    B = np.broadcast_to(B, (nd, 2))
    Pa = P[np.maximum(sa, 0)] if ns else np.zeros((nd, 2))

    # underwater: the calibrated DR and current from the dive's start, its misfit at the end
    # spread in proportion to moving time. Per axis, the cumulative sums over all records; what
    # is made of them per dive record, a block of records at a time.
    under = np.zeros(n, bool)
    rec_dive = np.full(n, -1, np.int32)
    if nd:
        lens = p.i1 - p.i0 + 1
        rec_dive_idx = np.repeat(np.arange(nd, dtype=np.int32), lens)
        recs = np.repeat(p.i0, lens) + np.arange(lens.sum()) - np.repeat(np.cumsum(lens) - lens, lens)
        rec_dive[recs] = rec_dive_idx
        under[recs] = True
        del rec_dive_idx, recs
    r = np.flatnonzero(under)
    blocks = [slice(a, a + _CHUNK) for a in range(0, len(r), _CHUNK)]
    # per axis the cumulative calibrated DR and current (the current at each step: its knots'
    # and the tides' part), made a chunk of records at a time and summed in place
    cum_d, cum_c = np.empty((2, n)), np.empty((2, n))
    for a in range(0, n, _CHUNK):
        rows = slice(a, a + _CHUNK)
        cum_d[0, rows], cum_d[1, rows] = steps.of("v", rows)
        kj, kf, ok, dt = p.kj[rows], p.kf[rows], p.ok_step[rows], p.dt[rows]
        tide = p.tide_basis(rows) @ C[nk:]
        for ax in (0, 1):
            ck = C[kj, ax] * (1 - kf) + C[np.minimum(kj + 1, nk - 1), ax] * kf + tide[:, ax]
            cum_c[ax, rows] = np.where(ok, ck * dt, 0.0)
    for c in (*cum_d, *cum_c):
        np.cumsum(c, out=c)
    pos, dr_pos = [np.full(n, np.nan), np.full(n, np.nan)], [np.full(n, np.nan), np.full(n, np.nan)]
    Dk, raw_k = np.zeros((nd, 2)), np.zeros((nd, 2))
    for ax in (0, 1):
        cd, cc = cum_d[ax], cum_c[ax]
        Ck = cc[end] - cc[start] if nd else np.zeros(0)
        Dk[:, ax] = cd[end] - cd[start] if nd else np.zeros(0)
        raw = p.velocity()[ax] * p.dt  # raw DR restarted at each dive's start
        np.cumsum(raw, out=raw)
        raw_k[:, ax] = raw[end] - raw[start] if nd else np.zeros(0)
        for j in blocks:
            rj = r[j]
            k = rec_dive[rj]
            phi = _phi(k, sb, sa, p.cu[rj] - p.cu[start[k]], T)
            none = (sb[k] < 0) & (sa[k] < 0)
            at = ((1 - phi) * B[k, ax] + phi * Pa[k, ax] + (cd[rj] - cd[start[k]]) - phi * Dk[k, ax]
                  + (cc[rj] - cc[start[k]]) - phi * Ck[k])
            at[none] = np.nan
            pos[ax][rj] = at
            after = sb[k] >= 0  # raw DR from the dive's start; else back from its end
            dr = np.where(after, B[k, ax] + raw[rj] - raw[start[k]], Pa[k, ax] - (raw[end[k]] - raw[rj]))
            dr[none] = np.nan
            dr_pos[ax][rj] = dr
        del raw
    del cum_d, cum_c, cd, cc
    (east, north), (dr_e, dr_n) = pos, dr_pos
    kind = np.full(n, 3, np.int8)
    for j in blocks:
        k = rec_dive[r[j]]
        kind[r[j]] = np.where(p.blind[k], 4, np.where(p.closed[k], 2, 3))
    del rec_dive

    # at the surface: the surfacing's position and drift
    srf = np.flatnonzero(~under)
    s_of = np.asarray(surfacings_of(srf, p.pieces.lo, p.pieces.hi), np.int64)
    if len(srf) and ns:
        okr = s_of >= 0
        ss = s_of[okr]
        sr = srf[okr]
        t, ta = p.t, p.pieces.ta
        east[sr], north[sr] = drifted(p, ss, P[ss], d[ss], q[ss], t[sr] - ta[ss]).T
        dr_e[sr], dr_n[sr] = east[sr], north[sr]
        srf_of = p.pieces.surfacing
        has_fix = np.zeros(len(p.pieces.first), bool)  # a surfacing's, whichever piece holds the fix
        has_fix[srf_of[p.fs]] = True
        kind[sr] = np.where(has_fix[srf_of[ss]], 0, 1)

    # per dive: current, raw discrepancy
    Tsafe = np.where(T > 0, T, np.nan)
    disc = Pa - B  # where the dive went, from its start
    cur = (disc - Dk) / Tsafe[:, None] if nd else np.zeros((0, 2))
    cur[~p.live] = np.nan
    df = np.where(p.closed[:, None], disc - raw_k, np.nan) if nd else np.zeros((0, 2))
    return Tracks(east, north, dr_e, dr_n, kind, cur, df)


def _phi(k, sb, sa, elapsed_s, T):
    """Per dive record: the share of the dive's end (vs its start) in its position: the fraction of
    moving time between two surfacings, 1 with none before (reckoned back from the end), 0 with
    none after (reckoned forward)."""
    f = np.where(T[k] > 0, elapsed_s / np.where(T[k] > 0, T[k], 1.0), 0.0)
    return np.where(sb[k] < 0, 1.0, np.where(sa[k] < 0, 0.0, f))


def surfacings_of(records, lo, hi):
    """The surfacing holding each (surface) record, -1 if none."""
    if len(lo) == 0:
        return np.full(len(records), -1)
    j = np.searchsorted(lo, records, side="right") - 1
    ok = (j >= 0) & (records <= hi[np.maximum(j, 0)])
    return np.where(ok, j, -1)
