"""Depth-averaged currents, one row per dive, from the correction's spans.

u_mps, v_mps (true east, north) = the discrepancy of the span that holds the dive / the span's
duration: for `surface` the span is exactly the dive's underwater time (its ends are extrapolated
to when the glider left and regained the surface); for `linear` it runs from the last valid fix
before the dive to the first after it (the reference method's discrepancy rate). A span that holds
several dives (a surfacing without a usable fix) gives each of them its rate. The row also holds
the glider's own estimate (m_water_vx/vy as last logged in the surfacing after the dive, rotated
from magnetic to true axes by m_gps_mag_var) and the reference method's running field
(`running_field`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gliderlog.nav.arrays import ffill
from gliderlog.nav.deadreckon import magnetic_variation_rad
from gliderlog.nav.geodesy import magnetic_to_true, wrap_lon_deg

__all__ = ["CURRENT_COLUMNS", "dive_currents", "glider_currents", "glider_current_in_use", "running_field",
           "to_datetime"]

CURRENT_COLUMNS = ["dive", "t_start", "t_end", "time_uv", "lat_uv", "lon_uv", "u_mps", "v_mps", "err_mps",
                   "closing_error_m", "glider_u_mps", "glider_v_mps", "field_u_mps", "field_v_mps"]


def to_datetime(time_s) -> pd.DatetimeIndex:
    """Seconds since 1970 -> datetime64[ns, UTC] (NaN -> NaT), through int64 nanoseconds (pandas
    would take the slow object path for floats or ints)."""
    t = np.asarray(time_s, "float64")
    ok = np.isfinite(t)
    ns = np.round(np.where(ok, t, 0.0) * 1e9).astype("int64")
    ns[~ok] = np.iinfo(np.int64).min  # NaT
    return pd.DatetimeIndex(ns.view("datetime64[ns]"), tz="UTC")


def glider_currents(dives: pd.DataFrame, surfacings: pd.DataFrame, water_vx, water_vy, mag_var_rad,
                    x_dr_state=None, declination_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The glider's own current for each dive: the last m_water_vx/vy update in the surfacing
    after it (not counting records in x_dr_state 0, where a new mission resets it), rotated to
    true east/north. NaN where absent."""
    nd = len(dives)
    u = np.full(nd, np.nan)
    v = np.full(nd, np.nan)
    if water_vx is None or water_vy is None:
        return u, v
    vx = np.asarray(water_vx, "float64")
    vy = np.asarray(water_vy, "float64")
    upd = np.isfinite(vx) & np.isfinite(vy)
    if x_dr_state is not None:
        upd &= ~(ffill(np.asarray(x_dr_state, "float64")) == 0)
    if not upd.any():
        return u, v
    mv = magnetic_variation_rad(mag_var_rad, len(vx), declination_deg)
    last_upd = np.where(upd, np.arange(len(vx)), -1)
    np.maximum.accumulate(last_upd, out=last_upd)
    sa = dives.surfacing_after.to_numpy()
    has = sa >= 0
    ends = np.where(has, surfacings.i_end.to_numpy()[np.maximum(sa, 0)] if len(surfacings) else 0, 0)
    starts = np.where(has, surfacings.i_start.to_numpy()[np.maximum(sa, 0)] if len(surfacings) else 0, 0)
    j = np.where(has, last_upd[ends], -1)
    ok = has & (j >= starts)
    jj = j[ok]
    e, n = magnetic_to_true(vx[jj], vy[jj], mv[jj])
    u[ok], v[ok] = e, n
    return u, v


def glider_current_in_use(dives: pd.DataFrame, water_vx, water_vy, mag_var_rad,
                          declination_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Per dive, the current the glider's own DR uses during it: m_water_vx/vy as last logged
    before the dive's first record, rotated to true east/north (NaN where never logged)."""
    nd = len(dives)
    u = np.full(nd, np.nan)
    v = np.full(nd, np.nan)
    if water_vx is None or water_vy is None or nd == 0:
        return u, v
    vx = np.asarray(water_vx, "float64")
    vy = np.asarray(water_vy, "float64")
    upd = np.isfinite(vx) & np.isfinite(vy)
    last = np.where(upd, np.arange(len(vx)), -1)
    np.maximum.accumulate(last, out=last)
    i0 = dives.i_start.to_numpy()
    j = np.where(i0 > 0, last[np.maximum(i0 - 1, 0)], -1)
    ok = j >= 0
    mv = magnetic_variation_rad(mag_var_rad, len(vx), declination_deg)
    u[ok], v[ok] = magnetic_to_true(vx[j[ok]], vy[j[ok]], mv[j[ok]])
    return u, v


def running_field(u_mps, v_mps, dist_to_end_m, total_m) -> tuple[np.ndarray, np.ndarray]:
    """The reference method's current-field update, in dive order, as the seed states it:
    field <- (distance_to_end / total_distance) x (discrepancy rate) + field. A sum, not a mean: it
    grows with the dives beyond any one dive's current, and is kept for comparison with the
    reference. Unknown rates add 0; before the first known one there is no field (NaN)."""
    u_mps, v_mps = np.asarray(u_mps, "float64"), np.asarray(v_mps, "float64")
    w = np.clip(np.asarray(dist_to_end_m, "float64") / total_m, 0.0, 1.0) if total_m > 0 else np.zeros(len(u_mps))
    known = np.logical_or.accumulate(np.isfinite(u_mps) & np.isfinite(v_mps))
    fu, fv = np.cumsum(np.nan_to_num(w * u_mps)), np.cumsum(np.nan_to_num(w * v_mps))
    return np.where(known, fu, np.nan), np.where(known, fv, np.nan)


def dive_currents(time_s, dives: pd.DataFrame, span_of_dive, df_e_m, df_n_m, duration_s, sigma_m, lat, lon,
                  along_track_m, total_track_m, glider_uv=None) -> pd.DataFrame:
    """The currents table (`CURRENT_COLUMNS`) from the correction's spans (`correct.Spread`: per
    span df_e_m ... sigma_m; span_of_dive the span holding each dive, -1 for none), the
    reconstructed lat/lon per record and the along-track distance per record."""
    t = np.asarray(time_s, "float64")
    i0 = dives.i_start.to_numpy()
    i1 = dives.i_end.to_numpy()
    nd = len(dives)
    ns = len(df_e_m)
    k = np.asarray(span_of_dive, np.int64)
    ok = (k >= 0) & (k < ns)
    kk = np.where(ok, k, 0)
    dur = np.where(ok, np.asarray(duration_s)[kk] if ns else np.nan, np.nan)
    u = np.where(ok, np.asarray(df_e_m)[kk] / dur if ns else np.nan, np.nan)
    v = np.where(ok, np.asarray(df_n_m)[kk] / dur if ns else np.nan, np.nan)
    err = np.where(ok, np.asarray(sigma_m)[kk] / dur if ns else np.nan, np.nan)
    closing = np.where(ok, np.hypot(np.asarray(df_e_m)[kk], np.asarray(df_n_m)[kk]) if ns else np.nan, np.nan)
    t_uv = 0.5 * (t[i0] + t[i1]) if nd else np.zeros(0)
    if nd and len(t) > 1:
        j = np.clip(np.searchsorted(t, t_uv), 1, len(t) - 1)
        w = (t_uv - t[j - 1]) / np.where(t[j] > t[j - 1], t[j] - t[j - 1], 1.0)
        lat_uv = lat[j - 1] + w * (lat[j] - lat[j - 1])
        d_lon = wrap_lon_deg(lon[j] - lon[j - 1])  # two records either side of the antimeridian
        lon_uv = wrap_lon_deg(lon[j - 1] + w * d_lon)
    else:  # no dive, or a deployment of one record (all its others dropped as impossible)
        lat_uv, lon_uv = np.asarray(lat, "float64")[i0], np.asarray(lon, "float64")[i0]
    gu, gv = glider_uv if glider_uv is not None else (np.full(nd, np.nan), np.full(nd, np.nan))
    fu, fv = running_field(u, v, total_track_m - np.asarray(along_track_m)[i1] if nd else np.zeros(0), total_track_m)
    return pd.DataFrame({
        "dive": dives.dive.to_numpy().astype("int64"), "t_start": to_datetime(t[i0]), "t_end": to_datetime(t[i1]),
        "time_uv": to_datetime(t_uv), "lat_uv": lat_uv, "lon_uv": lon_uv, "u_mps": u, "v_mps": v, "err_mps": err,
        "closing_error_m": closing, "glider_u_mps": gu, "glider_v_mps": gv, "field_u_mps": fu, "field_v_mps": fv,
    })
