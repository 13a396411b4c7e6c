"""The glider's LMC frame (SLOCUM.md section 4): lat/lon <-> the flight computer's local mission
coordinates, as pure vectorised numpy. Measured on the real full-resolution osu684 flight files
(mousebrains__dbd2netcdf-python, mission 0133; tests/test_nav_glider_real.py):

LMC = the UTM grid (zone of the origin, WGS-84) about the mission's first good fix, rotated by
`m_gps_mag_var`: `x = dE cos(v) + dN sin(v)`, `y = -dE sin(v) + dN cos(v)` (the firmware's
`x_utm_to_lmc_00/01/10/11` are exactly cos v, sin v, -sin v, cos v). Grid convergence is NOT
removed, so a true-north ENU frame rotated by mag_var (pymap3d) is off by the convergence angle
(0.29 deg on osu684: ~10 m at 2 km); `latlon_to_lmc_m(..., method="utm")` reproduces
`m_gps_x_lmc` to 0.1 mm; the simulator builds its LMC the same way.

x/y are LMC axes (x = magnetic east, y = magnetic north); units are in the names.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "utm_zone_central_lon_deg",
    "utm_forward_m",
    "utm_inverse_deg",
    "latlon_to_lmc_m",
    "lmc_to_latlon_deg",
    "estimate_lmc_origin_deg",
]

_A_M = 6378137.0
_F = 1.0 / 298.257223563
_K0 = 0.9996
_N = _F / (2.0 - _F)
_AA_M = _A_M / (1.0 + _N) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0)
_ALPHA = (_N / 2 - 2 * _N**2 / 3 + 5 * _N**3 / 16 + 41 * _N**4 / 180,
          13 * _N**2 / 48 - 3 * _N**3 / 5 + 557 * _N**4 / 1440,
          61 * _N**3 / 240 - 103 * _N**4 / 140,
          49561 * _N**4 / 161280)
_BETA = (_N / 2 - 2 * _N**2 / 3 + 37 * _N**3 / 96 - _N**4 / 360,
         _N**2 / 48 + _N**3 / 15 - 437 * _N**4 / 1440,
         17 * _N**3 / 480 - 37 * _N**4 / 840,
         4397 * _N**4 / 161280)
_DELTA = (2 * _N - 2 * _N**2 / 3 - 2 * _N**3 + 116 * _N**4 / 45,
          7 * _N**2 / 3 - 8 * _N**3 / 5 - 227 * _N**4 / 45,
          56 * _N**3 / 15 - 136 * _N**4 / 35,
          4279 * _N**4 / 630)


def utm_zone_central_lon_deg(lon_deg: float) -> float:
    """Central meridian (deg) of the standard 6-degree UTM zone holding `lon_deg`."""
    zone = int(math.floor((float(lon_deg) + 180.0) / 6.0)) % 60 + 1
    return -183.0 + 6.0 * zone


def utm_forward_m(lat_deg, lon_deg, central_lon_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """WGS-84 transverse Mercator (Krueger series, sub-mm within a zone): (easting_m with the 500 km
    false easting, northing_m from the equator, no false northing)."""
    phi = np.radians(np.asarray(lat_deg, "float64"))
    dl = np.radians(np.asarray(lon_deg, "float64") - central_lon_deg)
    c = 2.0 * math.sqrt(_N) / (1.0 + _N)
    t = np.sinh(np.arctanh(np.sin(phi)) - c * np.arctanh(c * np.sin(phi)))
    xi = np.arctan2(t, np.cos(dl))
    eta = np.arctanh(np.sin(dl) / np.sqrt(1.0 + t * t))
    e, nn = eta.copy(), xi.copy()
    for j, a in enumerate(_ALPHA, start=1):
        e = e + a * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
        nn = nn + a * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
    return 500000.0 + _K0 * _AA_M * e, _K0 * _AA_M * nn


def utm_inverse_deg(easting_m, northing_m, central_lon_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `utm_forward_m`: (lat_deg, lon_deg)."""
    xi = np.asarray(northing_m, "float64") / (_K0 * _AA_M)
    eta = (np.asarray(easting_m, "float64") - 500000.0) / (_K0 * _AA_M)
    xp, ep = xi.copy(), eta.copy()
    for j, b in enumerate(_BETA, start=1):
        xp = xp - b * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
        ep = ep - b * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
    chi = np.arcsin(np.sin(xp) / np.cosh(ep))
    phi = chi.copy()
    for j, d in enumerate(_DELTA, start=1):
        phi = phi + d * np.sin(2 * j * chi)
    lon = central_lon_deg + np.degrees(np.arctan2(np.sinh(ep), np.cos(xp)))
    return np.degrees(phi), lon


def _rotate_to_lmc(de, dn, mag_var_rad):
    c, s = np.cos(mag_var_rad), np.sin(mag_var_rad)
    return de * c + dn * s, -de * s + dn * c


def _rotate_from_lmc(x, y, mag_var_rad):
    c, s = np.cos(mag_var_rad), np.sin(mag_var_rad)
    return x * c - y * s, x * s + y * c


def latlon_to_lmc_m(lat_deg, lon_deg, origin_lat_deg: float, origin_lon_deg: float, mag_var_rad,
                    *, method: str = "utm") -> tuple[np.ndarray, np.ndarray]:
    """(lat, lon) in degrees -> the glider's LMC (x_m, y_m) about the origin fix.

    method="utm": the firmware's frame, UTM grid offsets from the origin in the origin's zone,
    rotated by mag_var (reproduces m_gps_x_lmc to ~0.1 mm on osu684). method="enu": pymap3d's
    true-north tangent plane at the origin rotated by mag_var (the simulator's old frame; differs from
    the firmware's by the UTM grid convergence and scale, metres per kilometre from the origin).
    """
    mv = np.asarray(mag_var_rad, "float64")
    if method == "utm":
        lon0 = utm_zone_central_lon_deg(origin_lon_deg)
        e, n = utm_forward_m(lat_deg, lon_deg, lon0)
        e0, n0 = utm_forward_m(origin_lat_deg, origin_lon_deg, lon0)
        return _rotate_to_lmc(e - e0, n - n0, mv)
    if method == "enu":
        from gliderlog.nav.geodesy import geodetic_to_enu_m

        e, n = geodetic_to_enu_m(lat_deg, lon_deg, origin_lat_deg, origin_lon_deg)
        return _rotate_to_lmc(e, n, mv)
    raise ValueError(f"method must be 'utm' or 'enu', not {method!r}")


def lmc_to_latlon_deg(x_m, y_m, origin_lat_deg: float, origin_lon_deg: float, mag_var_rad,
                      *, method: str = "utm") -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `latlon_to_lmc_m`: LMC (x_m, y_m) -> (lat_deg, lon_deg)."""
    de, dn = _rotate_from_lmc(np.asarray(x_m, "float64"), np.asarray(y_m, "float64"), np.asarray(mag_var_rad, "float64"))
    if method == "utm":
        lon0 = utm_zone_central_lon_deg(origin_lon_deg)
        e0, n0 = utm_forward_m(origin_lat_deg, origin_lon_deg, lon0)
        return utm_inverse_deg(e0 + de, n0 + dn, lon0)
    if method == "enu":
        from gliderlog.nav.geodesy import enu_m_to_geodetic

        return enu_m_to_geodetic(de, dn, origin_lat_deg, origin_lon_deg)
    raise ValueError(f"method must be 'utm' or 'enu', not {method!r}")


def estimate_lmc_origin_deg(lat_deg, lon_deg, x_lmc_m, y_lmc_m, mag_var_rad: float,
                            *, method: str = "utm") -> tuple[float, float]:
    """The LMC origin (lat_deg, lon_deg) implied by fixes and their logged m_gps_x/y_lmc, for files
    that do not hold the mission's first fix: the mean over fixes of (fix - rotated-back LMC),
    taken in the frame of the first fix, refined once."""
    lat = np.asarray(lat_deg, "float64")
    lon = np.asarray(lon_deg, "float64")
    x = np.asarray(x_lmc_m, "float64")
    y = np.asarray(y_lmc_m, "float64")
    ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        raise ValueError("no fix with both lat/lon and LMC position")
    lat, lon, x, y = lat[ok], lon[ok], x[ok], y[ok]
    olat, olon = float(lat[0]), float(lon[0])
    for _ in range(3):  # origin = the point whose LMC makes the fixes land on their logged x/y
        fx, fy = latlon_to_lmc_m(lat, lon, float(olat), float(olon), mag_var_rad, method=method)
        dx, dy = float(np.mean(fx - x)), float(np.mean(fy - y))
        olat, olon = lmc_to_latlon_deg(dx, dy, float(olat), float(olon), mag_var_rad, method=method)
    return float(olat), float(olon)
