"""GPS quality control: every logged fix, whether navigation may use it, and why not.

A fix is a record where `m_gps_lat` or `m_gps_lon` was updated (the other is carried forward).
Checks, in the order their reason is reported: position ("missing", "sentinel", "out_of_range",
"zero_zero"), "status" (m_gps_status != 0; SLOCUM.md: status 0 alone does not make a fix good),
"accuracy" (`gps_accuracy_m` above `accuracy_max_m` where the input carries it), "hdop"
(`m_gps_uncertainty` above `hdop_max`, for HDOP-only inputs), "underwater" (logged underwater too
long after the last surfacing to be that surfacing's late fix), then "speed": the implied speed over
ground between consecutive surviving fixes must not exceed `max_speed_mps`. For each pair that
does, the fix blamed is the one less consistent with its neighbourhood: the median implied speed to
up to `neighbours` surviving fixes on each side, counting only those within `NEIGHBOUR_WINDOW_S`
(the fixes of its own surfacing: a fix hours away, across a dive, is consistent with anything); a tie
there blames the earlier fix, as a stale first fix after surfacing is the usual culprit (SLOCUM.md).
A pair with no such neighbourhood (fixes a dive apart) is judged by all its neighbours, ties
blaming the later. Removal is iterated until every consecutive pair is consistent, so one outlier
never condemns its good neighbours.
`reject_reason` is the first failed check, "" for a valid fix.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from gliderlog.nav.arrays import ffill
from gliderlog.nav.currents import to_datetime
from gliderlog.nav.geodesy import geodetic_to_enu_m, nmea_to_deg, position_reject_reason

__all__ = ["FIX_COLUMNS", "HDOP_MAX_NMEA", "extract_fixes", "speed_outliers"]

HDOP_MAX_NMEA = 100.0  # NMEA GGA gives HDOP as 0.5-99.9

FIX_COLUMNS = ["time", "lat", "lon", "north_m", "east_m", "status", "hdop", "accuracy_m", "surfacing", "valid",
               "reject_reason"]


#: neighbours further apart in time than this do not judge a fix: beyond one surfacing's fixes
#: (minutes apart), the glider has dived between, and any position is consistent with a dive
NEIGHBOUR_WINDOW_S = 900.0


def _neighbour_scores(t: np.ndarray, e: np.ndarray, n: np.ndarray, k: int, window_s: float = np.inf) -> np.ndarray:
    """Median implied speed (m/s) from each point to up to k points on each side, those within
    window_s of it (NaN: none)."""
    m = len(t)
    speeds = []
    for off in [o for j in range(1, k + 1) for o in (-j, j)]:
        idx = np.arange(m) + off
        ok = (idx >= 0) & (idx < m)
        j = np.clip(idx, 0, m - 1)
        dt = np.abs(t[j] - t)
        sp = np.hypot(e[j] - e, n[j] - n) / np.where(dt > 0, dt, np.nan)
        speeds.append(np.where(ok & (dt <= window_s), sp, np.nan))
    if m == 0:
        return np.zeros(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a lone fix has no neighbour: NaN score
        return np.nanmedian(np.vstack(speeds), axis=0)


def speed_outliers(time_s, east_m, north_m, max_speed_mps: float = 3.0, neighbours: int = 2) -> np.ndarray:
    """Boolean mask of fixes (time-ordered, all otherwise valid) rejected by the implied-speed test
    (see module doc). Positions in any local metric frame."""
    t = np.asarray(time_s, "float64")
    e = np.asarray(east_m, "float64")
    n = np.asarray(north_m, "float64")
    bad = np.zeros(len(t), bool)
    while True:
        keep = np.flatnonzero(~bad)
        if len(keep) < 2:
            return bad
        tk, ek, nk = t[keep], e[keep], n[keep]
        dt = np.diff(tk)
        sp = np.hypot(np.diff(ek), np.diff(nk)) / np.where(dt > 0, dt, np.nan)
        pairs = np.flatnonzero(~(sp <= max_speed_mps))
        if len(pairs) == 0:
            return bad
        first, second = pairs, pairs + 1
        near = _neighbour_scores(tk, ek, nk, neighbours, NEIGHBOUR_WINDOW_S)
        score = _neighbour_scores(tk, ek, nk, neighbours)
        judged = np.isfinite(near[first]) & np.isfinite(near[second])
        blame = np.where(judged, np.where(near[second] > near[first], second, first),
                         np.where(score[first] > score[second], first, second))
        bad[keep[np.unique(blame)]] = True


def extract_fixes(time_s, lat_nmea, lon_nmea, *, status=None, hdop=None, accuracy_m=None, surfacing=None,
                  underwater=None, accuracy_max_m: float = 5.0, hdop_max: float | None = None, max_speed_mps: float = 3.0,
                  neighbours: int = 2, uere_m: float = 2.0, origin: tuple[float, float] | None = None):
    """The fixes table (columns `FIX_COLUMNS`, one row per logged fix) and the record index of each
    row. `accuracy_m` (the output column) is the input's own `gps_accuracy_m` where given, else
    HDOP x `uere_m`, else NaN. north_m/east_m are in the frame whose origin is `origin` (lat, lon
    degrees), by default the first valid fix. `surfacing`: surfacing id per record (or None);
    `underwater` (bool per record, optional): a fix logged underwater that no surfacing claims
    (see `dives.fix_surfacing`) is rejected as "underwater"."""
    time_s = np.asarray(time_s, "float64")
    lat_nmea = np.asarray(lat_nmea, "float64")
    lon_nmea = np.asarray(lon_nmea, "float64")
    rec = np.flatnonzero(np.isfinite(lat_nmea) | np.isfinite(lon_nmea))
    la = ffill(lat_nmea)[rec]
    lo = ffill(lon_nmea)[rec]

    def at_fix(col):
        if col is None:
            return np.full(len(rec), np.nan)
        return np.asarray(col, "float64")[rec]

    st = at_fix(status)
    if status is not None and np.isfinite(st).any():
        st_ff = ffill(np.asarray(status, "float64"))[rec]
        st = np.where(np.isfinite(st), st, st_ff)
    hd = at_fix(hdop)
    # NMEA's HDOP runs 0.5-99.9; outside it (the firmware's unset 69696969, 69696968 in float32)
    # the receiver gave no quality: NaN, not an accuracy of thousands of kilometres
    hd = np.where((hd >= 0) & (hd < HDOP_MAX_NMEA), hd, np.nan)
    acc_in = at_fix(accuracy_m)
    reason = position_reject_reason(la, lo)
    ok = reason == ""
    bad_status = ok & np.isfinite(st) & (st != 0)
    reason[bad_status] = "status"
    ok &= ~bad_status
    bad_acc = ok & np.isfinite(acc_in) & (acc_in > accuracy_max_m)
    reason[bad_acc] = "accuracy"
    ok &= ~bad_acc
    if hdop_max is not None:
        bad_hdop = ok & ~np.isfinite(acc_in) & np.isfinite(hd) & (hd > hdop_max)
        reason[bad_hdop] = "hdop"
        ok &= ~bad_hdop
    surf = np.full(len(rec), -1, np.int64) if surfacing is None else np.asarray(surfacing, np.int64)[rec]
    if underwater is not None:
        orphan = ok & np.asarray(underwater, bool)[rec] & (surf < 0)
        reason[orphan] = "underwater"
        ok &= ~orphan
    # a position reject (missing, sentinel, out of range, 0,0) has no position to keep: NaN, and the
    # reason says why; the others (status, accuracy, hdop, underwater, later speed) are real places
    pos_ok = np.isin(reason, ["", "status", "accuracy", "hdop", "underwater"])
    lat = np.where(pos_ok, nmea_to_deg(la), np.nan)
    lon = np.where(pos_ok, nmea_to_deg(lo), np.nan)
    east = np.full(len(rec), np.nan)
    north = np.full(len(rec), np.nan)

    def project(o):
        if pos_ok.any():
            east[pos_ok], north[pos_ok] = geodetic_to_enu_m(lat[pos_ok], lon[pos_ok], *o)

    iv = np.flatnonzero(ok)
    if len(iv):
        # the speed test in any metric frame (a provisional one when no origin is given)
        project(origin if origin is not None else (float(lat[iv[0]]), float(lon[iv[0]])))
        sp_bad = speed_outliers(time_s[rec][iv], east[iv], north[iv], max_speed_mps, neighbours)
        reason[iv[sp_bad]] = "speed"
        ok[iv[sp_bad]] = False
        if origin is None:  # the deployment frame: origin at the first fix that passed every check
            first = np.flatnonzero(ok)[0]
            origin = (float(lat[first]), float(lon[first]))
            project(origin)
    elif origin is not None:
        project(origin)
    accuracy = np.where(np.isfinite(acc_in), acc_in, hd * uere_m)
    time = to_datetime(time_s[rec])
    df = pd.DataFrame({
        "time": time, "lat": lat, "lon": lon, "north_m": north, "east_m": east,
        "status": st, "hdop": hd, "accuracy_m": accuracy, "surfacing": surf,
        "valid": ok, "reject_reason": np.where(ok, "", reason).astype(object),
    })
    df.attrs["origin"] = origin
    return df, rec
