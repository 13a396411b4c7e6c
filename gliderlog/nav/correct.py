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
  slope. Every surface record of the surfacing is anchored on the line, and so is the last
  underwater record before it (the line extrapolated back to the moment the glider came up: the
  next step is pure surface drift). The record before a dive is anchored on the line extrapolated
  to the moment it left. Stale first fixes fall out of the fit and surface drift stays out of the
  dive. Long surfacings get one fit for their first and one for their last `fit_window_s`, the
  valid fixes between them anchoring themselves. A surfacing with one valid fix takes the drift
  of the nearest surfacing fitted with >= 3 fixes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gliderlog.nav.geodesy import enu_m_to_geodetic, enu_m_to_geodetic_runs, geodetic_to_enu_m

__all__ = ["Anchors", "LineFit", "Spread", "robust_line_fit", "linear_anchors", "surface_anchors", "spread",
           "span_discrepancies",
           "SOURCE_NAMES"]

SOURCE_NAMES = np.array(["gps", "corrected", "dead_reckoned", "interpolated"], dtype=object)
GPS, CORRECTED, DEAD_RECKONED, INTERPOLATED = 0, 1, 2, 3


@dataclass
class Anchors:
    """Records with a known position: index (sorted, unique), lat/lon (deg), sigma_m (1-sigma)."""

    index: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    sigma_m: np.ndarray
    info: dict = field(default_factory=dict)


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

    def sigma_at(self, t) -> np.ndarray:
        """Horizontal 1-sigma (m) of the line's position at t."""
        t = np.asarray(t, "float64")
        n = max(self.n_used, 1)
        lever = (t - self.t_mean) ** 2 / self.sxx if self.sxx > 0 else np.zeros(t.shape)
        return np.sqrt(2.0) * self.sigma_m * np.sqrt(1.0 / n + lever)


def _theil_sen(t, y):
    i, j = np.triu_indices(len(t), 1)
    dt = t[j] - t[i]
    ok = dt > 0
    slope = float(np.median((y[j] - y[i])[ok] / dt[ok])) if ok.any() else 0.0
    return float(np.median(y - slope * t)), slope


def _ols(t, y):
    tm = t.mean()
    sxx = float(np.sum((t - tm) ** 2))
    slope = float(np.sum((t - tm) * (y - y.mean())) / sxx) if sxx > 0 else 0.0
    return float(y.mean() - slope * tm), slope


def robust_line_fit(time_s, east_m, north_m, *, accuracy_m=None, reject_min_m: float = 15.0, reject_k: float = 4.0,
                    drift_prior_mps: tuple[float, float] = (0.0, 0.0), max_iter: int = 10) -> LineFit:
    """Straight line in time through one surfacing's fixes, robust to a minority of bad ones (see
    module doc). One fix: the line through it with `drift_prior_mps` as slope. Two: the line
    through both."""
    t = np.asarray(time_s, "float64")
    e = np.asarray(east_m, "float64")
    n = np.asarray(north_m, "float64")
    m = len(t)
    t_ref = float(t[0])
    tt = t - t_ref
    acc = 2.5 if accuracy_m is None or not np.isfinite(accuracy_m).any() else float(np.nanmedian(accuracy_m))
    sig_floor = acc / np.sqrt(2.0)
    if m == 1:
        return LineFit(t_ref, float(e[0]), float(n[0]), float(drift_prior_mps[0]), float(drift_prior_mps[1]),
                       np.ones(1, bool), sig_floor, 1, t_ref, 0.0)
    if m == 2:
        inl = np.ones(2, bool)
        (e0, ve), (n0, vn) = _ols(tt, e), _ols(tt, n)
    else:
        (e0, ve), (n0, vn) = _theil_sen(tt, e), _theil_sen(tt, n)
        inl = np.ones(m, bool)
        for _ in range(max_iter):
            r = np.hypot(e - (e0 + ve * tt), n - (n0 + vn * tt))
            thr = max(reject_min_m, reject_k * 1.4826 * float(np.median(r)))
            new = r <= thr
            if new.sum() < 2:
                break
            (e0, ve), (n0, vn) = _ols(tt[new], e[new]), _ols(tt[new], n[new])
            if np.array_equal(new, inl):
                break
            inl = new
    k = int(inl.sum())
    res = np.concatenate([e[inl] - (e0 + ve * tt[inl]), n[inl] - (n0 + vn * tt[inl])])
    sig = float(np.sqrt(np.sum(res**2) / max(2 * k - 4, 1))) if k > 2 else sig_floor
    tm = float(t[inl].mean())
    return LineFit(t_ref, e0, n0, ve, vn, inl, max(sig, sig_floor), k, tm, float(np.sum((t[inl] - tm) ** 2)))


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
    ids = np.unique(fsurf[fsurf >= 0])
    # each surfacing's fixes in the plane of its first valid fix
    first_of = {s: int(np.flatnonzero(fsurf == s)[0]) for s in ids}
    o = np.array([first_of.get(s, i) for i, s in enumerate(fsurf)], np.int64)
    fe, fn = geodetic_to_enu_m(flat, flon, flat[o], flon[o]) if len(frec) else (np.zeros(0), np.zeros(0))

    # pass 1: fits; pass 2 fills single-fix surfacings' drift from the nearest good fit
    pieces = []  # (surfacing, fit, rec_lo, rec_hi, origin fix index)
    loose = []  # valid fixes anchoring themselves (middle of long surfacings, or no surfacing)
    outliers = []
    for s in ids:
        sel = np.flatnonzero(fsurf == s)
        ts = t[frec[sel]]
        a, b = int(surf_table.i_start.iat[s]), int(surf_table.i_end.iat[s])
        if ts[-1] - ts[0] > 2 * fit_window_s:
            head = sel[ts <= ts[0] + fit_window_s]
            tail = sel[ts >= ts[-1] - fit_window_s]
            groups = [(head, a, int(frec[head[-1]])), (tail, int(frec[tail[0]]), b)]
            loose.extend(sel[(ts > ts[0] + fit_window_s) & (ts < ts[-1] - fit_window_s)].tolist())
        else:
            groups = [(sel, a, b)]
        for g, lo, hi in groups:
            fit = robust_line_fit(t[frec[g]], fe[g], fn[g], accuracy_m=fsig[g], reject_min_m=reject_min_m,
                                  reject_k=reject_k)
            outliers.extend(frec[g][~fit.inliers].tolist())
            pieces.append([int(s), fit, lo, hi, int(o[g[0]]), len(g)])
    loose.extend(np.flatnonzero(fsurf < 0).tolist())
    good = [p for p in pieces if p[1].n_used >= min_fit_fixes]
    if good:
        gt = np.array([p[1].t_mean for p in good])
        for p in pieces:
            if p[5] == 1:
                j = int(np.argmin(np.abs(gt - p[1].t_ref)))
                p[1].ve_mps, p[1].vn_mps = good[j][1].ve_mps, good[j][1].vn_mps

    idx_parts, e_parts, n_parts, o_parts, s_parts = [], [], [], [], []
    fits_info = []
    for s, fit, lo, hi, oi, nf in pieces:
        recs = np.arange(lo, hi + 1)
        # the record where through-water motion ended, just before the surfacing, sits on the line
        # too (the step into the surfacing's first record is pure drift)
        if lo == int(surf_table.i_start.iat[s]) and lo > 0 and moving[lo - 1] and not moving[lo]:
            recs = np.concatenate([[lo - 1], recs])
        pe, pn = fit.at(t[recs])
        idx_parts.append(recs)
        e_parts.append(pe)
        n_parts.append(pn)
        o_parts.append(np.full(len(recs), oi))
        s_parts.append(fit.sigma_at(t[recs]))
        fits_info.append(dict(surfacing=s, n_fixes=nf, n_used=fit.n_used, drift_e_mps=fit.ve_mps,
                              drift_n_mps=fit.vn_mps, sigma_m=fit.sigma_m))
    if loose:
        lz = np.array(sorted(loose), np.int64)
        idx_parts.append(frec[lz])
        e_parts.append(fe[lz])
        n_parts.append(fn[lz])
        o_parts.append(o[lz])
        s_parts.append(fsig[lz])
    if not idx_parts:
        z = np.zeros(0)
        return Anchors(np.zeros(0, np.int64), z, z, z, dict(fits=[], fit_outlier_records=[]))
    idx = np.concatenate(idx_parts)
    oe = np.concatenate(o_parts)
    lat, lon = enu_m_to_geodetic(np.concatenate(e_parts), np.concatenate(n_parts), flat[oe], flon[oe])
    sig = np.concatenate(s_parts)
    order = np.argsort(idx, kind="stable")
    idx, lat, lon, sig = idx[order], lat[order], lon[order], sig[order]
    idx, first = np.unique(idx, return_index=True)
    return Anchors(idx, lat[first], lon[first], sig[first],
                   dict(fits=fits_info, fit_outlier_records=sorted(outliers)))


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
    source[is_anchor & under] = CORRECTED
    source[between & under] = CORRECTED
    source[between & ~under] = INTERPOLATED
    frame = (geo[2][:, 0], geo[3][:, 0], geo[2][:, 1], geo[3][:, 1]) if frame_deg is not None else (None,) * 4
    return Spread(lat, lon, dlat, dlon, source, ka, df_e, df_n, dur, sig, *frame)
