"""gliderlog.nav.fixes: GPS quality control on hand-made fixes."""

import numpy as np
import pytest

from gliderlog.nav.fixes import FIX_COLUMNS, extract_fixes, speed_outliers
from gliderlog.simulate.gps import NMEA_SENTINEL, deg_to_nmea, enu_to_geodetic

LAT0, LON0 = 36.7, -122.4


def _records(points, n_pad=3):
    """points: (t, east_m, north_m, status, hdop) -> per-record arrays with a few records between fixes."""
    t, lat, lon, st, hd = [], [], [], [], []
    for k, (tk, e, n, s, h) in enumerate(points):
        for j in range(n_pad):  # records without a fix before each fix
            t.append(tk - 4.0 * (n_pad - j))
            lat.append(np.nan), lon.append(np.nan), st.append(np.nan), hd.append(np.nan)
        la, lo = enu_to_geodetic(e, n, LAT0, LON0)
        t.append(tk)
        lat.append(float(deg_to_nmea(la))), lon.append(float(deg_to_nmea(lo))), st.append(s), hd.append(h)
    return np.array(t), np.array(lat), np.array(lon), np.array(st), np.array(hd)


def _surfacing(t0, n=8, drift=(0.1, 0.05), e0=0.0, n0=0.0):
    return [(t0 + 60.0 * k, e0 + drift[0] * 60 * k, n0 + drift[1] * 60 * k, 0, 1.0) for k in range(n)]


def test_columns_and_good_fixes_all_valid():
    t, lat, lon, st, hd = _records(_surfacing(1000.0))
    df, rec = extract_fixes(t, lat, lon, status=st, hdop=hd)
    assert list(df.columns) == FIX_COLUMNS
    assert len(df) == 8 and df.valid.all() and (df.reject_reason == "").all()
    assert str(df.time.dtype) == "datetime64[ns, UTC]"
    np.testing.assert_array_equal(rec, np.flatnonzero(np.isfinite(lat)))
    # frame origin = first valid fix; positions reproduced to the NMEA precision
    assert df.north_m.iat[0] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(df.east_m, 6.0 * np.arange(8), atol=0.01)
    np.testing.assert_allclose(df.accuracy_m, 2.0)  # HDOP 1 x uere_m 2


def test_rejects_sentinel_zero_zero_status_hdop_and_outlier_but_keeps_neighbours():
    pts = _surfacing(1000.0, n=10)
    pts[3] = (pts[3][0], pts[3][1] + 3000.0, pts[3][2], 0, 1.0)  # gross outlier, status 0
    pts[6] = (pts[6][0], pts[6][1] + 80.0, pts[6][2], 1, 9.0)  # bad status
    pts[8] = (pts[8][0], pts[8][1], pts[8][2], 0, 12.0)  # poor HDOP
    t, lat, lon, st, hd = _records(pts)
    # sentinel at the very first record, exactly 0,0 with status 0 later
    lat = np.r_[NMEA_SENTINEL, lat]
    lon = np.r_[NMEA_SENTINEL, lon]
    st = np.r_[69.0, st]
    hd = np.r_[np.nan, hd]
    t = np.r_[t[0] - 10.0, t]
    i00 = np.flatnonzero(np.isfinite(lat))[5]
    lat[i00] = lon[i00] = 0.0
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd, hdop_max=5.0)
    reasons = df.reject_reason.tolist()
    assert reasons == ["sentinel", "", "", "", "speed", "zero_zero", "", "status", "", "hdop", ""]
    assert df.valid.sum() == 6
    no_position = df.reject_reason.isin(["sentinel", "zero_zero"]).to_numpy()
    assert no_position.sum() == 2
    assert np.isnan(df.lat[no_position]).all() and np.isnan(df.lon[no_position]).all()
    assert np.isfinite(df.lat[~no_position]).all() and np.isfinite(df.lon[~no_position]).all()


def test_stale_first_fix_after_a_dive_is_blamed_not_its_good_successor():
    first = _surfacing(0.0, n=8)
    second = _surfacing(10_800.0, n=8, e0=1500.0, n0=2000.0)
    second[0] = (second[0][0], second[0][1] + 400.0, second[0][2] - 50.0, 0, 1.0)  # stale by 400 m
    t, lat, lon, st, hd = _records(first + second)
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd)
    assert df.reject_reason.tolist() == [""] * 8 + ["speed"] + [""] * 7


def test_two_outliers_in_a_row_and_iteration():
    t = np.arange(12) * 60.0
    e = 0.1 * t
    n = np.zeros(12)
    e[5] += 5000.0
    e[6] += 5020.0  # a consistent pair of outliers
    bad = speed_outliers(t, e, n, 3.0)
    assert bad.tolist() == [False] * 5 + [True, True] + [False] * 5


def test_accuracy_limit_applies_where_given():
    t, lat, lon, st, hd = _records(_surfacing(0.0, n=5))
    acc = np.where(np.isfinite(lat), 2.0, np.nan)
    acc[np.flatnonzero(np.isfinite(lat))[2]] = 25.0
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd, accuracy_m=acc, accuracy_max_m=5.0, hdop_max=0.5)
    # accuracy in metres wins over HDOP where both are present
    assert df.reject_reason.tolist() == ["", "", "accuracy", "", ""]
    assert df.accuracy_m.tolist() == [2.0, 2.0, 25.0, 2.0, 2.0]


def test_status_not_logged_and_lat_without_lon():
    t = np.array([0.0, 4.0, 8.0, 12.0])
    la, lo = enu_to_geodetic(np.zeros(4), np.arange(4.0), LAT0, LON0)
    lat = deg_to_nmea(la)
    lon = np.array([float(deg_to_nmea(lo[0])), np.nan, np.nan, np.nan])  # lon updated once
    df, rec = extract_fixes(t, lat, lon)
    assert len(df) == 4 and df.valid.all()
    np.testing.assert_allclose(df.north_m, np.arange(4.0), atol=1e-6)
    assert df.status.isna().all()


def test_no_fixes_at_all():
    t = np.arange(10.0)
    df, rec = extract_fixes(t, np.full(10, np.nan), np.full(10, np.nan))
    assert list(df.columns) == FIX_COLUMNS and len(df) == 0 and len(rec) == 0


def test_fix_logged_underwater_without_a_surfacing_is_rejected():
    t, lat, lon, st, hd = _records(_surfacing(0.0, n=4))
    under = np.zeros(len(t), bool)
    last = np.flatnonzero(np.isfinite(lat))[-1]
    under[last:] = True
    surf = np.where(under, -1, 0)
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd, surfacing=surf, underwater=under)
    assert df.reject_reason.tolist() == ["", "", "", "underwater"]
    surf[last] = 0  # claimed by the surfacing it was taken in
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd, surfacing=surf, underwater=under)
    assert df.valid.all() and df.surfacing.tolist() == [0, 0, 0, 0]


def test_origin_is_the_first_fix_that_passes_every_check():
    pts = _surfacing(1000.0, n=6)
    pts[0] = (pts[0][0], pts[0][1] + 1600.0, pts[0][2], 0, 1.0)  # power-on fix far off
    t, lat, lon, st, hd = _records(pts)
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd)
    assert df.reject_reason.tolist() == ["speed"] + [""] * 5
    assert df.north_m.iat[1] == pytest.approx(0.0, abs=1e-9) and df.east_m.iat[1] == pytest.approx(0.0, abs=1e-9)
    assert df.attrs["origin"] == (df.lat.iat[1], df.lon.iat[1])
    assert df.east_m.iat[0] == pytest.approx(1600.0 - 6.0, abs=0.05)  # rejected fixes keep a position


def test_a_stale_first_fix_of_a_short_surfacing_is_blamed_not_its_one_good_successor():
    """Surfacings of a minute or two give two fixes: the pair's neighbours across the dives either
    side (hours away) are consistent with both, so they cannot tell which is wrong; the stale one is
    the first (it had been a coin toss: the good fix was rejected and the stale one kept)."""
    pts = []
    for k in range(6):
        t0, e0, n0 = 7200.0 * k, 900.0 * k, -400.0 * k
        pts += _surfacing(t0, n=2, e0=e0, n0=n0)
    stale = [2, 6, 10]  # the first fix of surfacings 1, 3 and 5, 300-450 m off
    for i, off in zip(stale, (300.0, 450.0, 380.0)):
        pts[i] = (pts[i][0], pts[i][1] + off, pts[i][2] - 0.3 * off, 0, 1.0)
    t, lat, lon, st, hd = _records(pts)
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd)
    assert np.flatnonzero(df.reject_reason == "speed").tolist() == stale


def test_an_unset_hdop_is_no_hdop():
    """m_gps_uncertainty holds the firmware's "never set" 69696969 (69696968 as the float32 it is
    logged in) on some gliders (amadeus, unit_997): no HDOP, not one of 70 million. The fix keeps
    its verdict from the other checks; the table says NaN, not an accuracy of 139,393 km, and
    an HDOP limit does not reject it for that."""
    pts = _surfacing(1000.0, n=4)
    pts[1] = pts[1][:4] + (float(np.float32(NMEA_SENTINEL)),)
    pts[2] = pts[2][:4] + (NMEA_SENTINEL,)
    pts[3] = pts[3][:4] + (-1.0,)
    t, lat, lon, st, hd = _records(pts)
    df, _ = extract_fixes(t, lat, lon, status=st, hdop=hd, hdop_max=5.0)
    assert df.valid.all(), df.reject_reason.tolist()
    assert df.hdop.iat[0] == 1.0 and df.hdop.iloc[1:].isna().all()
    assert df.accuracy_m.iat[0] == 2.0 and df.accuracy_m.iloc[1:].isna().all()
