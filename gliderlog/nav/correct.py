"""Correction of dead reckoning by GPS: anchors, and the linear spreading between them.

Both methods reduce to *anchors* (records whose position is known, with a 1-sigma uncertainty)
and one rule between consecutive anchors a and b: DR is restarted at a and the discrepancy
df = P_b - P_dr(b) is spread linearly in time, P_i = P_a + DR(a->i) + df (t_i - t_a) / (t_b - t_a),
in the tangent plane of P_a (so each span is reckoned in its own local frame).

* `linear_anchors` -- the reference method exactly: every valid fix is an anchor at its own
  position. Between two fixes of one surfacing DR does not move, so the surface track is the
  straight line between the fixes; over a dive df is the whole discrepancy since the last fix.
* `surface_anchors` (the default) -- each surfacing's valid fixes get a robust straight-line fit in
  time (`robust_line_fit`: Theil-Sen start, then least squares on the fixes within
  max(`reject_min_m`, `reject_k` x 1.4826 x median residual), iterated): surface drift is the
  slope. Every surface record of the surfacing is anchored on the line, and so are the records
  where through-water motion ends and starts (the line extrapolated to the moments the glider came
  up and left): with the backward DR step the last underwater record before the surfacing (the
  step after it is pure surface drift), with the forward step the first underwater record after
  it (the step into it is the last surface record's drift). Stale first fixes fall out of the fit and surface drift stays out of the
  dive. Long surfacings get one fit for their first and one for their last `fit_window_s`, the
  valid fixes between them anchoring themselves. A surfacing with one valid fix takes the drift
  of the nearest surfacing fitted with >= 3 fixes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gliderlog.nav.geodesy import enu_m_to_geodetic_runs, geodetic_to_enu_m

__all__ = ["Anchors", "LineFit", "Spread", "robust_line_fit", "robust_line_fits", "linear_anchors", "surface_anchors", "spread",
           "span_discrepancies",
           "SOURCE_NAMES"]

# where a record's position comes from: a fix's own ("gps"), a surfacing's drift fit ("surface_fit",
# method surface), DR corrected between anchors, DR alone, or interpolated between surface anchors
SOURCE_NAMES = np.array(["gps", "corrected", "dead_reckoned", "interpolated", "surface_fit"], dtype=object)
GPS, CORRECTED, DEAD_RECKONED, INTERPOLATED, SURFACE_FIT = 0, 1, 2, 3, 4


@dataclass
class Anchors:
    """Records with a known position: index (sorted, unique), lat/lon (deg), sigma_m (1-sigma)."""

    index: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    sigma_m: np.ndarray
    info: dict = field(default_factory=dict)
    from_fit: np.ndarray | None = None  # per anchor: placed on a surface drift fit, not a fix of its own


@dataclass
class LineFit:
    """p(t) = p0 + v (t - t_ref), per axis, metres in a local frame."""

    t_ref: float
    e0: float
    n0: float
    ve_mps: float
    vn_mps: float
    inliers: np.ndarray
    sigma_m: float  # per-axis 1-sigma of one fix about the line
    n_used: int
    t_mean: float
    sxx: float

    def at(self, t):
        dt = np.asarray(t, "float64") - self.t_ref
        return self.e0 + self.ve_mps * dt, self.n0 + self.vn_mps * dt



def _masked_ols(t, y, w):
    """Per row of (rows, points) arrays: least-squares (intercept, slope) over the points where w."""
    cnt = np.maximum(w.sum(-1), 1)
    tm = np.where(w, t, 0.0).sum(-1) / cnt
    ym = np.where(w, y, 0.0).sum(-1) / cnt
    dt = np.where(w, t - tm[..., None], 0.0)
    sxx = (dt * dt).sum(-1)
    sxy = (dt * np.where(w, y - ym[..., None], 0.0)).sum(-1)
    slope = np.where(sxx > 0, sxy / np.where(sxx > 0, sxx, 1.0), 0.0)
    return ym - slope * tm, slope


def _nanmedian_rows(x):
    """Median of each row's finite values (NaN for a row without any), without the warning."""
    if x.shape[-1] == 0:
        return np.full(x.shape[:-1], np.nan)
    x = np.sort(x, axis=-1)  # NaN sorts last
    k = np.isfinite(x).sum(-1)
    lo = np.take_along_axis(x, np.maximum((k - 1) // 2, 0)[..., None], -1)[..., 0]
    hi = np.take_along_axis(x, np.maximum(k // 2, 0)[..., None], -1)[..., 0]
    return np.where(k > 0, 0.5 * (lo + hi), np.nan)


def _fit_padded(tt, y, valid, sig_floor, reject_min_m, reject_k, max_iter):
    """robust_line_fit on rows of padded (rows, points) arrays: tt times from each row's first,
    y (2, rows, points) east/north, valid the real points. Returns (coef (2, 2, rows): intercept
    and slope per axis, inliers, n_used, sigma_m, mean of tt over inliers, sxx)."""
    m = valid.sum(-1)
    i, j = np.triu_indices(tt.shape[-1], 1)
    dt = tt[:, j] - tt[:, i]
    ok = valid[:, i] & valid[:, j] & (dt > 0)
    # Theil-Sen start: median pairwise slope, then the median intercept
    slope = _nanmedian_rows(np.where(ok, (y[:, :, j] - y[:, :, i]) / np.where(ok, dt, 1.0), np.nan))
    slope = np.where(ok.any(-1), slope, 0.0)
    icpt = _nanmedian_rows(np.where(valid, y - slope[..., None] * tt, np.nan))
    two = m == 2  # two fixes: the line through both
    o_i, o_s = _masked_ols(tt, y, valid)
    icpt, slope = np.where(two, o_i, icpt), np.where(two, o_s, slope)
    inl = valid.copy()
    active = m >= 3
    for _ in range(max_iter):
        if not active.any():
            break
        r = np.hypot(*(y - (icpt[..., None] + slope[..., None] * tt)))
        thr = np.maximum(reject_min_m, reject_k * 1.4826 * _nanmedian_rows(np.where(valid, r, np.nan)))
        new = valid & (r <= thr[:, None])
        go = active & (new.sum(-1) >= 2)
        o_i, o_s = _masked_ols(tt, y, new)
        icpt, slope = np.where(go, o_i, icpt), np.where(go, o_s, slope)
        same = (new == inl).all(-1)
        inl[go] = new[go]
        active = go & ~same
    k = inl.sum(-1)
    res = np.where(inl, y - (icpt[..., None] + slope[..., None] * tt), 0.0)
    sig = np.where(k > 2, np.sqrt((res**2).sum((0, -1)) / np.maximum(2 * k - 4, 1)), sig_floor)
    tm = np.where(inl, tt, 0.0).sum(-1) / np.maximum(k, 1)
    sxx = (np.where(inl, tt - tm[:, None], 0.0) ** 2).sum(-1)
    return np.stack([icpt, slope]), inl, k, np.maximum(sig, sig_floor), tm, sxx


def robust_line_fits(time_s, east_m, north_m, group_start, *, accuracy_m=None, reject_min_m: float = 15.0,
                     reject_k: float = 4.0, max_iter: int = 10) -> list[LineFit]:
    """`robust_line_fit` of many groups at once: group g is points group_start[g]:group_start[g + 1]
    (the last to the end), each in time order. Groups are padded to a common length, by powers of
    two (a Python loop per group costs more than the fits; one padding for all would cost memory).
    One-fix groups get a zero drift."""
    t, e, n = (np.asarray(x, "float64") for x in (time_s, east_m, north_m))
    acc = np.full(len(t), np.nan) if accuracy_m is None else np.asarray(accuracy_m, "float64")
    start = np.asarray(group_start, np.int64)
    size = np.diff(start, append=len(t))
    fits: list[LineFit | None] = [None] * len(start)
    bucket = np.ceil(np.log2(np.maximum(size, 1))).astype(int)
    for bk in np.unique(bucket[size > 0]):
        g = np.flatnonzero((bucket == bk) & (size > 0))
        width = int(size[g].max())
        idx = start[g, None] + np.arange(width)
        valid = np.arange(width) < size[g, None]
        idx = np.where(valid, idx, start[g, None])
        t_ref = t[start[g]]
        tt = t[idx] - t_ref[:, None]
        a = _nanmedian_rows(np.where(valid, acc[idx], np.nan))
        sig_floor = np.where(np.isfinite(a), a, 2.5) / np.sqrt(2.0)
        coef, inl, k, sig, tm, sxx = _fit_padded(tt, np.stack([e[idx], n[idx]]), valid, sig_floor, reject_min_m,
                                                 reject_k, max_iter)
        for r, gi in enumerate(g):
            fits[gi] = LineFit(float(t_ref[r]), float(coef[0, 0, r]), float(coef[0, 1, r]), float(coef[1, 0, r]),
                               float(coef[1, 1, r]), inl[r, :size[gi]].copy(), float(sig[r]), int(k[r]),
                               float(t_ref[r] + tm[r]), float(sxx[r]))
    return fits


def robust_line_fit(time_s, east_m, north_m, *, accuracy_m=None, reject_min_m: float = 15.0, reject_k: float = 4.0,
                    drift_prior_mps: tuple[float, float] = (0.0, 0.0), max_iter: int = 10) -> LineFit:
    """Straight line in time through one surfacing's fixes, robust to a minority of bad ones (see
    module doc). One fix: the line through it with `drift_prior_mps` as slope. Two: the line
    through both."""
    fit = robust_line_fits(time_s, east_m, north_m, [0], accuracy_m=accuracy_m, reject_min_m=reject_min_m,
                           reject_k=reject_k, max_iter=max_iter)[0]
    if fit.n_used == 1:
        fit.ve_mps, fit.vn_mps = float(drift_prior_mps[0]), float(drift_prior_mps[1])
    return fit


def linear_anchors(fix_record, fix_lat, fix_lon, fix_sigma_m, valid) -> Anchors:
    """The reference method's anchors: the valid fixes (record index, position, 1-sigma)."""
    v = np.asarray(valid, bool)
    idx = np.asarray(fix_record, np.int64)[v]
    lat, lon = np.asarray(fix_lat)[v], np.asarray(fix_lon)[v]
    sig = np.nan_to_num(np.asarray(fix_sigma_m, "float64")[v], nan=5.0)
    # one anchor per record: where two fixes share one (a late-logged fix placed at the end of its
    # surfacing), the later one
    order = np.argsort(idx, kind="stable")[::-1]
    idx, last = np.unique(idx[order], return_index=True)
    last = order[last]
    return Anchors(idx, lat[last], lon[last], sig[last])


def surface_anchors(time_s, moving, surf_table, fix_record, fix_surfacing, fix_lat, fix_lon, fix_sigma_m, valid, *,
                    fit_window_s: float = 1200.0, reject_min_m: float = 15.0, reject_k: float = 4.0,
                    min_fit_fixes: int = 3) -> Anchors:
    """The surface method's anchors (see module doc). `moving`: per record, whether the step that
    ends at it is through-water motion (`deadreckon.moving_steps`); `fix_surfacing`: surfacing id
    per fix (-1: none); `surf_table`: the `Phases.surfacings` table. info["fits"]: per surfacing
    with fixes, its drift and how many fixes the fit kept; info["fit_outlier_records"]: record
    indices of fixes the fits left out."""
    t = np.asarray(time_s, "float64")
    v = np.asarray(valid, bool)
    frec = np.asarray(fix_record, np.int64)[v]
    flat, flon = np.asarray(fix_lat, "float64")[v], np.asarray(fix_lon, "float64")[v]
    fsig = np.nan_to_num(np.asarray(fix_sigma_m, "float64")[v], nan=5.0)
    fsurf = np.asarray(fix_surfacing, np.int64)[v]
    # each surfacing's fixes (in time order, by a stable sort) in the plane of its first valid fix
    by_surf = np.argsort(fsurf, kind="stable")
    by_surf = by_surf[fsurf[by_surf] >= 0]
    ids, first = np.unique(fsurf[by_surf], return_index=True)
    bounds = np.append(first, len(by_surf))
    o = np.arange(len(frec))
    o[by_surf] = by_surf[np.repeat(first, np.diff(bounds))]
    fe, fn = geodetic_to_enu_m(flat, flon, flat[o], flon[o]) if len(frec) else (np.zeros(0), np.zeros(0))

    # the fit groups: a surfacing's fixes, or the first and the last fit_window_s of a long one
    groups = []  # (surfacing, fix indices, rec_lo, rec_hi)
    loose = [np.flatnonzero(fsurf < 0)]  # valid fixes anchoring themselves (also: middle of long surfacings)
    s_start, s_end = surf_table.i_start.to_numpy(), surf_table.i_end.to_numpy()
    for s, sel in zip(ids.tolist(), np.split(by_surf, bounds[1:-1]) if len(ids) else []):
        ts = t[frec[sel]]
        lo, hi = int(s_start[s]), int(s_end[s])
        if ts[-1] - ts[0] > 2 * fit_window_s:
            head = sel[ts <= ts[0] + fit_window_s]
            tail = sel[ts >= ts[-1] - fit_window_s]
            groups += [(s, head, lo, int(frec[head[-1]])), (s, tail, int(frec[tail[0]]), hi)]
            loose.append(sel[(ts > ts[0] + fit_window_s) & (ts < ts[-1] - fit_window_s)])
        else:
            groups.append((s, sel, lo, hi))
    members = np.concatenate([g[1] for g in groups]) if groups else np.zeros(0, np.int64)
    sizes = np.array([len(g[1]) for g in groups], np.int64)
    fits = robust_line_fits(t[frec[members]], fe[members], fn[members], np.cumsum(sizes) - sizes,
                            accuracy_m=fsig[members], reject_min_m=reject_min_m, reject_k=reject_k)
    outliers = frec[members[~np.concatenate([f.inliers for f in fits])]].tolist() if fits else []
    # a surfacing with one valid fix takes the drift of the nearest good fit
    good = [f for f in fits if f.n_used >= min_fit_fixes]
    if good:
        gt = np.array([f.t_mean for f in good])
        for f, nf in zip(fits, sizes):
            if nf == 1:
                j = int(np.argmin(np.abs(gt - f.t_ref)))
                f.ve_mps, f.vn_mps = good[j].ve_mps, good[j].vn_mps
    fits_info = [dict(surfacing=g[0], n_fixes=int(nf), n_used=f.n_used, drift_e_mps=f.ve_mps, drift_n_mps=f.vn_mps,
                      sigma_m=f.sigma_m) for g, f, nf in zip(groups, fits, sizes)]

    # every record of a group's interval sits on its line, and so do the records where
    # through-water motion ends and starts: with the backward step the last underwater record
    # before the surfacing (the step into its first record is pure drift); with the forward step
    # the first underwater record after it (the step into that record is still the last surface
    # record's drift: the firmware's and the simulator's rule)
    mv = np.asarray(moving, bool)
    lo = np.array([g[2] for g in groups], np.int64)
    hi = np.array([g[3] for g in groups], np.int64)
    sid = np.array([g[0] for g in groups], np.int64)
    opening = (lo == s_start[sid]) & (lo > 0) if groups else np.zeros(0, bool)
    lo1 = np.maximum(lo - 1, 0)
    opening &= mv[lo1] & ~mv[lo]
    lo = lo - opening
    closing = (hi == s_end[sid]) & (hi + 2 < len(mv)) if groups else np.zeros(0, bool)
    hi1, hi2 = np.minimum(hi + 1, len(mv) - 1), np.minimum(hi + 2, len(mv) - 1)
    closing &= ~mv[hi1] & mv[hi2]
    hi = hi + closing
    count = hi - lo + 1
    piece = np.repeat(np.arange(len(groups)), count)
    recs = lo[piece] + np.arange(len(piece)) - np.repeat(np.cumsum(count) - count, count)
    col = lambda name: np.array([getattr(f, name) for f in fits], "float64")  # noqa: E731
    dt = t[recs] - col("t_ref")[piece]
    pe = col("e0")[piece] + col("ve_mps")[piece] * dt
    pn = col("n0")[piece] + col("vn_mps")[piece] * dt
    sxx = col("sxx")[piece]
    lever = np.where(sxx > 0, (t[recs] - col("t_mean")[piece]) ** 2 / np.where(sxx > 0, sxx, 1.0), 0.0)
    psig = np.sqrt(2.0) * col("sigma_m")[piece] * np.sqrt(1.0 / np.maximum(col("n_used")[piece], 1) + lever)

    lz = np.sort(np.concatenate(loose))
    idx = np.concatenate([recs, frec[lz]])
    if len(idx) == 0:
        z = np.zeros(0)
        return Anchors(np.zeros(0, np.int64), z, z, z, dict(fits=[], fit_outlier_records=[]), np.zeros(0, bool))
    # one plane per group (its first fix's), and one per loose fix
    run_origin = np.concatenate([o[members[np.cumsum(sizes) - sizes]], o[lz]])
    run_start = np.concatenate([np.cumsum(count) - count, len(recs) + np.arange(len(lz))])
    lat, lon, _, _ = enu_m_to_geodetic_runs(np.concatenate([pe, fe[lz]]), np.concatenate([pn, fn[lz]]), run_start,
                                            flat[run_origin], flon[run_origin])
    sig = np.concatenate([psig, fsig[lz]])
    from_fit = np.r_[np.ones(len(recs), bool), np.zeros(len(lz), bool)]
    order = np.argsort(idx, kind="stable")
    idx, lat, lon, sig, from_fit = idx[order], lat[order], lon[order], sig[order], from_fit[order]
    idx, first = np.unique(idx, return_index=True)
    return Anchors(idx, lat[first], lon[first], sig[first],
                   dict(fits=fits_info, fit_outlier_records=sorted(outliers)), from_fit[first])


@dataclass
class Spread:
    """Positions of every record from anchors + DR. Per record: lat, lon, dr_lat, dr_lon
    (uncorrected DR restarted at the previous anchor), source (index into SOURCE_NAMES), span (index
    of the previous anchor, -1 before the first). Per span k (anchor k -> k+1): df_e_m, df_n_m
    (discrepancy, in the plane of anchor k), duration_s, sigma_m (both ends, root-sum-square).
    With a frame, east_m/north_m and dr_east_m/dr_north_m: lat/lon and dr_lat/dr_lon in its plane."""

    lat: np.ndarray
    lon: np.ndarray
    dr_lat: np.ndarray
    dr_lon: np.ndarray
    source: np.ndarray
    span: np.ndarray
    df_e_m: np.ndarray
    df_n_m: np.ndarray
    duration_s: np.ndarray
    sigma_m: np.ndarray
    east_m: np.ndarray | None = None
    north_m: np.ndarray | None = None
    dr_east_m: np.ndarray | None = None
    dr_north_m: np.ndarray | None = None


def span_discrepancies(time_s, cum_e_m, cum_n_m, anchors: Anchors):
    """Per span k (anchor k -> k+1): (df_e_m, df_n_m, duration_s, sigma_m), df = P_b - P_dr(b) in
    the tangent plane of anchor k, sigma the root-sum-square of both anchors' 1-sigma."""
    A = anchors.index
    if len(A) < 2:
        z = np.zeros(0)
        return z, z.copy(), z.copy(), z.copy()
    t = np.asarray(time_s, "float64")
    be, bn = geodetic_to_enu_m(anchors.lat[1:], anchors.lon[1:], anchors.lat[:-1], anchors.lon[:-1])
    df_e = be - (cum_e_m[A[1:]] - cum_e_m[A[:-1]])
    df_n = bn - (cum_n_m[A[1:]] - cum_n_m[A[:-1]])
    return df_e, df_n, t[A[1:]] - t[A[:-1]], np.hypot(anchors.sigma_m[1:], anchors.sigma_m[:-1])


def spread(time_s, cum_e_m, cum_n_m, underwater, anchors: Anchors, *, cum_under_s=None,
           tail_current_mps: tuple[float, float] = (0.0, 0.0), frame_deg: tuple[float, float] | None = None,
           discrepancies=None) -> Spread:
    """Positions of every record (see module doc and `Spread`). Records after the last anchor are
    dead-reckoned from it with `tail_current_mps` (east, north) acting over underwater time
    (`cum_under_s`, the cumulative underwater time); records before the first anchor are
    dead-reckoned back from it. frame_deg: (lat, lon) of a frame to give positions in too.
    discrepancies: `span_discrepancies` of these anchors, when already computed."""
    t = np.asarray(time_s, "float64")
    nrec = len(t)
    A = anchors.index
    m = len(A)
    nan = np.full(nrec, np.nan)
    if m == 0:
        frame = (nan.copy(), nan.copy(), nan.copy(), nan.copy()) if frame_deg is not None else (None,) * 4
        return Spread(nan, nan.copy(), nan.copy(), nan.copy(), np.full(nrec, DEAD_RECKONED), np.full(nrec, -1),
                      np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), *frame)
    i = np.arange(nrec)
    ka = np.searchsorted(A, i, side="right") - 1
    is_anchor = (ka >= 0) & (A[np.maximum(ka, 0)] == i)
    df_e, df_n, dur, sig = discrepancies if discrepancies is not None else span_discrepancies(t, cum_e_m, cum_n_m, anchors)
    k = np.where(ka >= 0, ka, 0)  # origin anchor of each record (the first one for the leading part)
    de = cum_e_m - cum_e_m[A[k]]
    dn = cum_n_m - cum_n_m[A[k]]
    between = (ka >= 0) & (ka < m - 1) & ~is_anchor
    trailing = (ka == m - 1) & ~is_anchor
    frac = np.zeros(nrec)
    kb = np.minimum(k, max(m - 2, 0))
    if m > 1:
        frac[between] = (t[between] - t[A[k[between]]]) / dur[k[between]]
    ce, cn = de.copy(), dn.copy()
    if m > 1:
        ce[between] += df_e[kb[between]] * frac[between]
        cn[between] += df_n[kb[between]] * frac[between]
    if cum_under_s is not None and trailing.any():
        tu = cum_under_s - cum_under_s[A[m - 1]]
        ce[trailing] += tail_current_mps[0] * tu[trailing]
        cn[trailing] += tail_current_mps[1] * tu[trailing]
    # records are in runs by origin anchor (those before the first one in its plane too); the
    # corrected and the DR positions are converted together
    geo = enu_m_to_geodetic_runs(np.column_stack([ce, de]), np.column_stack([cn, dn]), np.r_[0, A[1:]],
                                 anchors.lat, anchors.lon, frame_deg)
    (lat, dlat), (lon, dlon) = geo[0].T, geo[1].T
    lat[is_anchor], lon[is_anchor] = anchors.lat[ka[is_anchor]], anchors.lon[ka[is_anchor]]
    dlat[is_anchor], dlon[is_anchor] = lat[is_anchor], lon[is_anchor]
    under = np.asarray(underwater, bool)
    source = np.full(nrec, DEAD_RECKONED, np.int8)
    source[is_anchor & ~under] = GPS
    if anchors.from_fit is not None and len(anchors.from_fit):
        source[is_anchor & ~under & anchors.from_fit[np.maximum(ka, 0)]] = SURFACE_FIT
    source[is_anchor & under] = CORRECTED
    source[between & under] = CORRECTED
    source[between & ~under] = INTERPOLATED
    frame = (geo[2][:, 0], geo[3][:, 0], geo[2][:, 1], geo[3][:, 1]) if frame_deg is not None else (None,) * 4
    return Spread(lat, lon, dlat, dlon, source, ka, df_e, df_n, dur, sig, *frame)
