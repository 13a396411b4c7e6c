"""gliderlog.nav.geodesy: NMEA, position validity, local frames, magnetic -> true axes."""

import math

import numpy as np
import pytest

from gliderlog.nav.geodesy import (
    NMEA_SENTINEL,
    deg_to_nmea,
    enu_m_to_geodetic,
    enu_m_to_geodetic_runs,
    geodetic_to_enu_m,
    magnetic_to_true,
    nmea_to_deg,
    position_reject_reason,
)


def test_nmea_to_degrees_keeps_the_sign():
    got = nmea_to_deg([3642.0, -12224.0, 4130.5, -3.0, 0.0, -0.3])
    np.testing.assert_allclose(got, [36.7, -122.4, 41 + 30.5 / 60, -0.05, 0.0, -0.005], atol=1e-12)


def test_degrees_to_nmea_rounded_carries_sixty_minutes_into_the_degree():
    """38 - 1e-9 degrees is 37 deg 59.99999994': printed to 4 places it must read 3800.0000, not
    3760.0000 (a goto list or a simulated log holding it would be no valid position). The
    simulator's receiver rounding carries the same way."""
    from gliderlog.simulate.gps import quantize_nmea

    deg = np.array([38.0 - 1e-9, -(122.0 - 1e-9), 36.5, -0.25, 12.0 + 1e-12])
    got = deg_to_nmea(deg, 4)
    np.testing.assert_allclose(got, [3800.0, -12200.0, 3630.0, -15.0, 1200.0], atol=1e-9)
    assert (position_reject_reason(got[[0, 2, 3]], got[[1, 1, 1]]) == "").all()
    assert [f"{x:.4f}" for x in got[:2]] == ["3800.0000", "-12200.0000"]
    np.testing.assert_allclose(deg_to_nmea(deg), [3759.99999994, -12159.99999994, 3630.0, -15.0, 1200.0], atol=1e-6)
    np.testing.assert_allclose(quantize_nmea(deg_to_nmea(deg)), got, atol=1e-9)
    np.testing.assert_allclose(nmea_to_deg(got), np.round(deg, 6), atol=1e-8)


def test_reject_reasons():
    lat = [3642.0, NMEA_SENTINEL, 0.0, 9130.0, 3642.0, np.nan, 3675.0]
    lon = [-12224.0, NMEA_SENTINEL, 0.0, -12224.0, 18130.0, -12224.0, -12224.0]
    assert position_reject_reason(lat, lon).tolist() == [
        "", "sentinel", "zero_zero", "out_of_range", "out_of_range", "missing", "out_of_range"]
    # only one of the pair zero is a real place (on the equator or the Greenwich meridian)
    assert position_reject_reason([0.0, 3642.0], [-12224.0, 0.0]).tolist() == ["", ""]


@pytest.mark.parametrize("dist_m", [10.0, 10_000.0, 100_000.0])
def test_local_frame_round_trip(dist_m):
    ang = np.linspace(0, 2 * np.pi, 9)
    e, n = dist_m * np.sin(ang), dist_m * np.cos(ang)
    lat, lon = enu_m_to_geodetic(e, n, 36.7, -122.4)
    e2, n2 = geodetic_to_enu_m(lat, lon, 36.7, -122.4)
    np.testing.assert_allclose(e2, e, atol=1e-4)
    np.testing.assert_allclose(n2, n, atol=1e-4)


def test_per_point_origins_broadcast():
    lat0 = np.array([36.7, 10.0, -60.0])
    lon0 = np.array([-122.4, 20.0, 150.0])
    lat, lon = enu_m_to_geodetic(np.array([100.0, 0.0, -50.0]), np.array([0.0, 200.0, 5.0]), lat0, lon0)
    e, n = geodetic_to_enu_m(lat, lon, lat0, lon0)
    np.testing.assert_allclose(e, [100.0, 0.0, -50.0], atol=1e-6)
    np.testing.assert_allclose(n, [0.0, 200.0, 5.0], atol=1e-6)
    # 1 km north is ~0.009 degrees of latitude
    lat, _ = enu_m_to_geodetic(0.0, 1000.0, 0.0, 0.0)
    assert lat == pytest.approx(1000.0 / 110574.0, rel=1e-4)


@pytest.mark.parametrize("lat0", [0.0, 36.7, -45.0, 60.0, 75.0])
@pytest.mark.parametrize("half_width_m", [1_000.0, 50_000.0])
def test_runs_surrogate_matches_pymap3d(lat0, half_width_m):
    # runs of points in planes of origins spread over a degree, two sets of points at once
    rng = np.random.default_rng(7)
    lat_o, lon_o = lat0 + rng.uniform(-0.5, 0.5, 30), -122.4 + rng.uniform(-1.0, 1.0, 30)
    lens = rng.integers(1, 120, 30)
    run = np.repeat(np.arange(30), lens)
    e, n = rng.uniform(-half_width_m, half_width_m, (2, len(run), 2))
    frame = (lat0 + 0.3, -122.0)
    lat, lon, fe, fn = enu_m_to_geodetic_runs(e, n, np.r_[0, np.cumsum(lens)[:-1]], lat_o, lon_o, frame)
    ref_lat, ref_lon = enu_m_to_geodetic(e, n, lat_o[run, None], lon_o[run, None])
    de, dn = geodetic_to_enu_m(lat, lon, ref_lat, ref_lon)
    assert np.hypot(de, dn).max() < 1e-3
    ref_e, ref_n = geodetic_to_enu_m(ref_lat, ref_lon, *frame)
    assert np.hypot(fe - ref_e, fn - ref_n).max() < 1e-3
    # without a frame (nothing held for it): the same lat/lon to the bit
    lat2, lon2, fe2, fn2 = enu_m_to_geodetic_runs(e, n, np.r_[0, np.cumsum(lens)[:-1]], lat_o, lon_o)
    assert np.array_equal(lat2, lat) and np.array_equal(lon2, lon)
    assert fe2.shape == fn2.shape == lat.shape and np.isnan(fe2).all() and np.isnan(fn2).all()


def test_runs_surrogate_edges():
    # no frame; a NaN point stays NaN; a run wider than the surrogate's box goes to pymap3d
    e = np.array([0.0, 10.0, np.nan, 200_000.0, 5.0])
    n = np.array([0.0, -20.0, 1.0, 100.0, 5.0])
    lat, lon, fe, fn = enu_m_to_geodetic_runs(e, n, [0, 3], [36.7, 37.0], [-122.4, -122.0])
    assert np.isnan(fe).all() and np.isnan(fn).all()  # no frame asked for: one shape, NaN
    assert np.isnan(lat[2]) and np.isnan(lon[2])
    ok = [0, 1, 3, 4]
    ref_lat, ref_lon = enu_m_to_geodetic(e[ok], n[ok], [36.7, 36.7, 37.0, 37.0], [-122.4, -122.4, -122.0, -122.0])
    de, dn = geodetic_to_enu_m(lat[ok], lon[ok], ref_lat, ref_lon)
    assert np.hypot(de, dn).max() < 1e-3


@pytest.mark.parametrize("lon0", [179.99, -179.99])
def test_runs_over_the_antimeridian_give_longitudes_within_180(lon0):
    """A glider working across 180 deg: the positions either side of it are pymap3d's, in
    [-180, 180] (the polynomial's ran on to 180.02 and -180.02 degrees east, and so did the
    trajectory's lon)."""
    e = np.linspace(-3_000.0, 3_000.0, 200)
    n = np.zeros_like(e)
    lat, lon, _, _ = enu_m_to_geodetic_runs(e, n, [0], [-17.0], [lon0])
    assert np.abs(lon).max() <= 180.0
    assert (lon > 0).any() and (lon < 0).any()
    ref_lat, ref_lon = enu_m_to_geodetic(e, n, -17.0, lon0)
    de, dn = geodetic_to_enu_m(lat, lon, ref_lat, ref_lon)
    assert np.hypot(de, dn).max() < 1e-3


def test_magnetic_to_true_axes():
    var = math.radians(-14.0)  # m_gps_mag_var off Monterey: declination 14 deg east
    # a current flowing to magnetic north flows to true 14 deg (east of north)
    e, n = magnetic_to_true(0.0, 1.0, var)
    assert math.degrees(math.atan2(e, n)) == pytest.approx(14.0)
    # consistent with true heading = m_heading - m_gps_mag_var
    hm = math.radians(30.0)
    e, n = magnetic_to_true(math.sin(hm), math.cos(hm), var)
    assert math.atan2(e, n) == pytest.approx(hm - var)
