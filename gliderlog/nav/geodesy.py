"""Geodesy for navigation: NMEA positions, their validity, and local ENU frames (pymap3d).

Degrees in and out, radians only inside. Every local frame is the tangent plane of a point on the
WGS-84 ellipsoid surface (height 0); `origin_lat_deg/origin_lon_deg` may be arrays (one origin per
point) so that each dive can be dead-reckoned in the plane of its own starting fix and still be
converted in one vectorised call (DESIGN: a single plane is 4 m off at 100 km).
"""

from __future__ import annotations

import numpy as np
import pymap3d as pm

__all__ = [
    "NMEA_SENTINEL",
    "nmea_to_deg",
    "position_reject_reason",
    "geodetic_to_enu_m",
    "enu_m_to_geodetic",
    "magnetic_to_true",
]

NMEA_SENTINEL = 69696969.0  # m_gps_lat/lon value "never set"
_R_EARTH_M = 6371000.0


def nmea_to_deg(x) -> np.ndarray:
    """NMEA [-]DDMM.MMMM -> decimal degrees: trunc(x/100) + (x - 100 trunc(x/100))/60 (sign kept)."""
    x = np.asarray(x, dtype="float64")
    d = np.trunc(x / 100.0)
    return d + (x - 100.0 * d) / 60.0


def position_reject_reason(lat_nmea, lon_nmea) -> np.ndarray:
    """Why each NMEA position cannot be a fix ("" when it can), checked in this order:
    "missing" (NaN), "sentinel" (69696969), "out_of_range" (|lat| > 90 or |lon| > 180 in degrees,
    or minutes >= 60), "zero_zero" (exactly 0, 0)."""
    lat_nmea = np.asarray(lat_nmea, dtype="float64")
    lon_nmea = np.asarray(lon_nmea, dtype="float64")
    out = np.full(lat_nmea.shape, "", dtype=object)
    with np.errstate(invalid="ignore"):
        missing = ~(np.isfinite(lat_nmea) & np.isfinite(lon_nmea))
        sentinel = (lat_nmea == NMEA_SENTINEL) | (lon_nmea == NMEA_SENTINEL)
        lat, lon = nmea_to_deg(lat_nmea), nmea_to_deg(lon_nmea)
        minutes_bad = (np.abs(lat_nmea - 100.0 * np.trunc(lat_nmea / 100.0)) >= 60.0) | (
            np.abs(lon_nmea - 100.0 * np.trunc(lon_nmea / 100.0)) >= 60.0
        )
        out_of_range = (np.abs(lat) > 90.0) | (np.abs(lon) > 180.0) | minutes_bad
        zero = (lat_nmea == 0.0) & (lon_nmea == 0.0)
    # later assignments win: the most basic reason is reported
    out[zero] = "zero_zero"
    out[out_of_range] = "out_of_range"
    out[sentinel] = "sentinel"
    out[missing] = "missing"
    return out


def geodetic_to_enu_m(lat_deg, lon_deg, origin_lat_deg, origin_lon_deg):
    """(lat, lon) in degrees on the ellipsoid surface -> (east_m, north_m) in the tangent plane at
    the origin(s). Broadcasts over arrays of points and of origins."""
    e, n, _ = pm.geodetic2enu(np.asarray(lat_deg, "float64"), np.asarray(lon_deg, "float64"), 0.0,
                              np.asarray(origin_lat_deg, "float64"), np.asarray(origin_lon_deg, "float64"), 0.0)
    return np.asarray(e, "float64"), np.asarray(n, "float64")


def enu_m_to_geodetic(east_m, north_m, origin_lat_deg, origin_lon_deg):
    """(east_m, north_m) in the tangent plane at the origin(s) -> (lat_deg, lon_deg) of the point on
    the ellipsoid surface below it, chosen so that `geodetic_to_enu_m` gives (east_m, north_m)
    back (to well under a millimetre at 100 km): the plane point is lowered by its height."""
    east_m = np.asarray(east_m, "float64")
    north_m = np.asarray(north_m, "float64")
    lat0 = np.asarray(origin_lat_deg, "float64")
    lon0 = np.asarray(origin_lon_deg, "float64")
    d2 = east_m * east_m + north_m * north_m
    up = -d2 / (2.0 * _R_EARTH_M)  # the sphere's drop: leaves < 0.1 mm within 10 km
    lat, lon, h = pm.enu2geodetic(east_m, north_m, up, lat0, lon0, 0.0)
    for _ in range(2):
        if not np.any(d2 > 1e8):  # beyond 10 km, lower by the residual height too
            break
        up = up - h
        lat, lon, h = pm.enu2geodetic(east_m, north_m, up, lat0, lon0, 0.0)
    return np.asarray(lat, "float64"), np.asarray(lon, "float64")


def magnetic_to_true(x_mps, y_mps, mag_var_rad):
    """Rotate a vector from magnetic axes (x = magnetic east, y = magnetic north, as m_water_vx/vy
    and the LMC frame) to true (east, north), with m_gps_mag_var (true = magnetic - mag_var)."""
    c, s = np.cos(mag_var_rad), np.sin(mag_var_rad)
    x_mps, y_mps = np.asarray(x_mps, "float64"), np.asarray(y_mps, "float64")
    return x_mps * c - y_mps * s, x_mps * s + y_mps * c
