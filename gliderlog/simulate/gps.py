"""Coordinate helpers the simulator shares with its tests: NMEA <-> degrees, ENU <-> geodetic on
the ellipsoid surface (pymap3d), true ENU <-> the glider's magnetic LMC axes."""

from __future__ import annotations

import numpy as np
import pymap3d as pm

# the NMEA conventions are the navigation's own, re-exported here for the simulator's modules
from gliderlog.nav.geodesy import EARTH_RADIUS_M, NMEA_SENTINEL, deg_to_nmea, nmea_to_deg  # noqa: F401 (re-exported)


def quantize_nmea(x, decimals: int = 4) -> np.ndarray:
    """Round the minutes of an NMEA value to `decimals` places (a GPS receiver's resolution)."""
    x = np.asarray(x, dtype=float)
    a = np.abs(x)
    d = np.floor(a / 100.0)
    m = np.round(a - d * 100.0, decimals)
    carry = m >= 60.0  # 59.99996' is 1 degree and 0.0000', not 60.0000'
    return np.sign(x) * (np.where(carry, d + 1.0, d) * 100.0 + np.where(carry, m - 60.0, m))


def enu_to_geodetic(east, north, lat0: float, lon0: float):
    """(east, north) in the tangent plane at (lat0, lon0, h=0) -> (lat, lon) of the point on the
    ellipsoid surface, chosen so that pymap3d.geodetic2enu(lat, lon, 0, lat0, lon0, 0) returns
    (east, north) again (to well below a millimetre)."""
    east = np.asarray(east, dtype=float)
    north = np.asarray(north, dtype=float)
    up = -(east * east + north * north) / (2.0 * EARTH_RADIUS_M)
    for _ in range(2):
        lat, lon, h = pm.enu2geodetic(east, north, up, lat0, lon0, 0.0)
        up = up - h
    lat, lon, _ = pm.enu2geodetic(east, north, up, lat0, lon0, 0.0)
    return np.asarray(lat, float), np.asarray(lon, float)


def geodetic_to_enu(lat, lon, lat0: float, lon0: float):
    e, n, _ = pm.geodetic2enu(np.asarray(lat, float), np.asarray(lon, float), 0.0, lat0, lon0, 0.0)
    return np.asarray(e, float), np.asarray(n, float)


def enu_to_lmc(east, north, mag_var: float):
    """True east/north -> LMC x/y whose +y is magnetic north (m_heading = true + m_gps_mag_var)."""
    c, s = np.cos(mag_var), np.sin(mag_var)
    east, north = np.asarray(east, float), np.asarray(north, float)
    return east * c + north * s, -east * s + north * c


def lmc_to_enu(x, y, mag_var: float):
    """Inverse of `enu_to_lmc`: rotate magnetic-axes vectors to true east/north."""
    c, s = np.cos(mag_var), np.sin(mag_var)
    x, y = np.asarray(x, float), np.asarray(y, float)
    return x * c - y * s, x * s + y * c
