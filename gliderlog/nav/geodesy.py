"""Geodesy for navigation: NMEA positions, their validity, and local ENU frames (pymap3d).

Degrees in and out, radians only inside. Every local frame is the tangent plane of a point on the
WGS-84 ellipsoid surface (height 0); `origin_lat_deg/origin_lon_deg` may be arrays (one origin per
point) so that each dive can be dead-reckoned in the plane of its own starting fix and still be
converted in one vectorised call (DESIGN: a single plane is 4 m off at 100 km).

pymap3d is the implementation of record. `enu_m_to_geodetic_runs` is its fast form for many
points in few planes (every record of a deployment): it evaluates pymap3d on a small grid only
and a polynomial fitted to it per point, checked against pymap3d to `tol_m`.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d as pm
from numpy.polynomial.chebyshev import chebvander

__all__ = [
    "EARTH_RADIUS_M",
    "NMEA_SENTINEL",
    "deg_to_nmea",
    "nmea_to_deg",
    "position_reject_reason",
    "geodetic_to_enu_m",
    "enu_m_to_geodetic",
    "enu_m_to_geodetic_runs",
    "magnetic_to_true",
    "wrap_lon_deg",
]

NMEA_SENTINEL = 69696969.0  # m_gps_lat/lon value "never set"
EARTH_RADIUS_M = 6371000.0  # mean radius, for small-angle metres <-> degrees where the ellipsoid adds nothing


def deg_to_nmea(deg, decimals: int | None = None) -> np.ndarray:
    """Decimal degrees -> NMEA [-]DDMM.MMMM (sign kept on the whole number); with `decimals`, the
    minutes rounded to that many places and a rounding to 60 carried into the degrees (a value a
    hair under a whole degree would print as 3760.0000, which is no NMEA position)."""
    deg = np.asarray(deg, dtype="float64")
    a = np.abs(deg)
    d = np.floor(a)
    minutes = (a - d) * 60.0
    if decimals is not None:
        minutes = np.round(minutes, decimals)
        carry = minutes >= 60.0
        d, minutes = np.where(carry, d + 1.0, d), np.where(carry, minutes - 60.0, minutes)
    return np.sign(deg) * (d * 100.0 + minutes)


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
    up = -d2 / (2.0 * EARTH_RADIUS_M)  # the sphere's drop: leaves < 0.1 mm within 10 km
    lat, lon, h = pm.enu2geodetic(east_m, north_m, up, lat0, lon0, 0.0)
    for _ in range(2):
        if not np.any(d2 > 1e8):  # beyond 10 km, lower by the residual height too
            break
        up = up - h
        lat, lon, h = pm.enu2geodetic(east_m, north_m, up, lat0, lon0, 0.0)
    return np.asarray(lat, "float64"), np.asarray(lon, "float64")


# the surrogate: boxes beyond this half-width go to pymap3d directly; polynomial degrees tried
_SURROGATE_MAX_HALF_WIDTH_M = 64e3
_SURROGATE_DEGREES = range(2, 7)
_BOX_LAT_DEG = 0.2  # the surrogate's latitude range is snapped to multiples of this
_SMALL_RUN = 32  # runs shorter than this are evaluated together (a loop per run costs more)
_CHUNK = 1 << 16  # points of a long run evaluated together


def _monomials(e, n, degree):
    """e^(d-j) n^j for j <= d <= degree, ordered by (d, j); leading axis the term. Each term of
    degree d is one of degree d - 1 times e (or, the last, times n), written in place."""
    out = np.empty(((degree + 1) * (degree + 2) // 2,) + np.shape(e))
    out[0] = 1.0
    for d in range(1, degree + 1):
        prev, cur = d * (d - 1) // 2, d * (d + 1) // 2
        np.multiply(out[prev:cur], e, out=out[cur:cur + d])
        np.multiply(out[cur - 1], n, out=out[cur + d])
    return out


def _plane_truth(e, n, lat0):
    """pymap3d's (lat - lat0 deg, lon - lon0 deg, up m) of the surface point under (e, n) in the
    plane of (lat0, 0); e, n broadcast against lat0. Longitude of the origin does not matter
    (the ellipsoid is symmetric about its axis), so every plane at one latitude is the same."""
    lat, lon = enu_m_to_geodetic(e, n, lat0, 0.0)
    up = pm.geodetic2enu(lat, lon, 0.0, lat0, 0.0, 0.0)[2]
    return np.stack([lat - lat0, lon, np.asarray(up, "float64")])


def _plane_surrogate(lat_lo, lat_hi, half_width_m, tol_m):
    """Polynomial (lat - lat0, lon - lon0, up) of (e, n) in the plane of latitude lat0, for any
    lat0 in [lat_lo, lat_hi] and |e|, |n| <= half_width_m: a least-squares fit on a Chebyshev grid
    per latitude node, interpolated in lat0 through the nodes. Returns (degree, coefficients(lat0) ->
    (len(lat0), terms, 3)), or None when no degree meets tol_m at the check points."""
    mid, half = 0.5 * (lat_lo + lat_hi), 0.5 * (lat_hi - lat_lo)
    n_lat = 1 if half < 1e-9 else min(4 + int(np.ceil(half / 0.1)), 32)  # nodes 0.2 deg apart or closer
    x_nodes = np.cos(np.pi * (np.arange(n_lat) + 0.5) / n_lat)
    lat_nodes = mid + half * x_nodes
    rng = np.random.default_rng(0)  # check points: anywhere in the box, at latitudes between nodes
    ce, cn = rng.uniform(-half_width_m, half_width_m, (2, 64))
    cx = rng.uniform(-1.0, 1.0, 64) if n_lat > 1 else np.zeros(64)
    check = _plane_truth(ce, cn, mid + half * cx)
    scale = np.array([np.pi / 180 * 6.4e6, np.pi / 180 * 6.4e6, 1.0])[:, None]  # deg -> m, generously
    for degree in _SURROGATE_DEGREES:
        k = degree + 3
        g = half_width_m * np.cos(np.pi * (np.arange(k) + 0.5) / k)
        ge, gn = (a.ravel() for a in np.meshgrid(g, g))
        y = _plane_truth(ge[None, :], gn[None, :], lat_nodes[:, None])  # (3, nodes, grid)
        a = _monomials(ge / half_width_m, gn / half_width_m, degree).T
        coef = np.linalg.lstsq(a, y.transpose(2, 0, 1).reshape(len(ge), -1), rcond=None)[0]
        powers = np.array([d for d in range(degree + 1) for _ in range(d + 1)])
        coef = coef.reshape(-1, 3, n_lat) / half_width_m ** powers[:, None, None]  # metres, not box units
        interp = np.linalg.solve(chebvander(x_nodes, n_lat - 1), coef.reshape(-1, n_lat).T)

        def coefficients(lat0, interp=interp, shape=coef.shape[:2]):
            x = (np.asarray(lat0, "float64") - mid) / half if half >= 1e-9 else np.zeros(np.shape(lat0))
            return (chebvander(x, n_lat - 1) @ interp).reshape(len(x), *shape)

        c = coefficients(mid + half * cx)
        got = np.einsum("ptk,tp->kp", c, _monomials(ce, cn, degree))
        if np.max(np.abs(got - check) * scale) <= tol_m:
            return degree, coefficients
    return None


def _surrogate_box(lat0_deg, half_width_m) -> tuple[float, float, float]:
    """The surrogate's latitude range and half-width for these runs, snapped outward to 0.2 deg
    and to a power of 2 (at least 1 km): a deployment that grows within its box keeps the same
    polynomial, so the positions already derived stay the same to the last bit (a watch pass then
    re-encodes only the replay windows its new segment reaches)."""
    lo = math.floor(float(np.min(lat0_deg)) / _BOX_LAT_DEG) * _BOX_LAT_DEG
    hi = max(math.ceil(float(np.max(lat0_deg)) / _BOX_LAT_DEG) * _BOX_LAT_DEG, lo + _BOX_LAT_DEG)
    w = 2.0 ** math.ceil(math.log2(max(float(np.max(half_width_m)), 1000.0)))
    return max(lo, -90.0), min(hi, 90.0), min(w, _SURROGATE_MAX_HALF_WIDTH_M)


def _rigid_to_frame(lat_deg, lon_deg, frame_deg):
    """Per plane (origin lat/lon): the frame's (east, north) of its origin, shape (2, n), and of its
    east, north and up unit vectors, shape (2, 3, n): the rotation between the two planes."""
    t = np.asarray(pm.geodetic2enu(lat_deg, lon_deg, 0.0, frame_deg[0], frame_deg[1], 0.0)[:2], "float64")
    unit = [pm.uvw2enu(*pm.enu2uvw(*v, lat_deg, lon_deg), frame_deg[0], frame_deg[1])[:2]
            for v in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    return t, np.asarray(unit, "float64").transpose(1, 0, 2)


def enu_m_to_geodetic_runs(east_m, north_m, run_start, origin_lat_deg, origin_lon_deg, frame_deg=None, *,
                           tol_m: float = 1e-4):
    """`enu_m_to_geodetic` for points that come in runs sharing one plane: points
    run_start[j]:run_start[j + 1] (the last run to the end) are in the plane of origin j.
    east_m, north_m: shape (n,) or (n, k) (k sets of points in the same planes). Returns (lat_deg,
    lon_deg, frame_east_m, frame_north_m): the last two are the result in the plane of frame_deg =
    (lat, lon) (as `geodetic_to_enu_m` would give), NaN when no frame is given (read-only: nothing
    is held for them, as for the products in between). Agrees with pymap3d
    to `tol_m` (metres; checked).

    Per run: a polynomial in (e, n) over the box of the largest run (one `_plane_surrogate` for
    every latitude of the origins), lat/lon to it, and the frame's east/north by the rigid
    rotation between the two planes (exact; the run's plane point is lowered to the surface by
    the surrogate's `up`). Runs wider than 64 km go to pymap3d; runs whose points all sit at their
    origin (anchors) copy it."""
    e, n = np.asarray(east_m, "float64"), np.asarray(north_m, "float64")
    shape = e.shape
    e, n = e.reshape(len(e), -1), n.reshape(len(n), -1)  # (records, sets) inside
    lat0, lon0 = np.asarray(origin_lat_deg, "float64"), np.asarray(origin_lon_deg, "float64")
    starts = np.asarray(run_start, np.int64)
    nrec, nrun = len(e), len(starts)
    out = np.full((4 if frame_deg is not None else 2,) + e.shape, np.nan)  # lat, lon[, frame east, north]
    if nrec == 0 or nrun == 0:
        return _with_frame(out, shape)
    lens = np.diff(starts, append=nrec)
    run = np.repeat(np.arange(nrun), lens)
    finite = np.isfinite(e) & np.isfinite(n)
    mag = np.abs(e)
    np.fmax(mag, np.abs(n), out=mag)  # fmax: NaN only where both are
    mag = np.fmax.reduce(mag.T) if mag.shape[1] > 1 else mag[:, 0]  # (a reduction along rows is slow)
    width = np.nan_to_num(np.fmax.reduceat(mag, np.minimum(starts, nrec - 1)))
    width[lens == 0] = 0.0
    at_origin = width == 0.0
    wide = width > _SURROGATE_MAX_HALF_WIDTH_M
    poly = np.flatnonzero(~at_origin & ~wide & np.isfinite(lat0))
    sur = _plane_surrogate(*_surrogate_box(lat0[poly], width[poly]), tol_m) if len(poly) else None
    if sur is None:
        wide[poly] = True
        poly = poly[:0]
    else:
        degree, coefficients = sur
        c = coefficients(lat0[poly])  # (runs, terms, lat/lon/up)
        cc = np.zeros(c.shape[:2] + (4,))
        cc[:, :, :2] = c[:, :, :2]
        cc[:, 0, 0] += lat0[poly]
        cc[:, 0, 1] += lon0[poly]
        if frame_deg is not None:
            # the frame's east/north of the point (e, n, up) of plane j: t_j + R_j (e, n, up)
            t, r = _rigid_to_frame(lat0[poly], lon0[poly], frame_deg)
            cc[:, :, 2:] = c[:, :, 2:3] * r[:, 2].T[:, None, :]
            cc[:, 0, 2:] += t.T
            cc[:, 1, 2:] += r[:, 0].T
            cc[:, 2, 2:] += r[:, 1].T
        row = np.full(nrun, -1)
        row[poly] = np.arange(len(poly))
        for j in poly[lens[poly] >= _SMALL_RUN]:  # long runs one by one, as matrix products
            for a in range(starts[j], starts[j] + lens[j], _CHUNK):  # the monomials of a chunk only:
                b = min(a + _CHUNK, starts[j] + lens[j])  # a deployment's at once were 28 x its records
                m = _monomials(e[a:b], n[a:b], degree)
                out[:, a:b] = (cc[row[j]].T @ m.reshape(len(m), -1)).reshape((4,) + m.shape[1:])[:len(out)]
        short = np.flatnonzero((row >= 0)[run] & (lens < _SMALL_RUN)[run])
        if len(short):  # one batched matrix product, each point with its run's coefficients
            m = _monomials(e[short], n[short], degree).transpose(1, 0, 2)
            out[:, short] = np.matmul(cc[row[run[short]]].transpose(0, 2, 1), m).transpose(1, 0, 2)[:len(out)]
    rec_shape = (-1, 1)
    still = np.flatnonzero(at_origin)
    if len(still):
        i = np.flatnonzero(at_origin[run])
        out[0, i], out[1, i] = (x[run[i]].reshape(rec_shape) for x in (lat0, lon0))
        if frame_deg is not None:
            fe, fn = geodetic_to_enu_m(lat0[still], lon0[still], *frame_deg)
            k = np.searchsorted(still, run[i])
            out[2, i], out[3, i] = fe[k].reshape(rec_shape), fn[k].reshape(rec_shape)
    far = np.flatnonzero(wide[run])
    if len(far):
        la, lo = (np.broadcast_to(x[run[far]].reshape(rec_shape), e[far].shape) for x in (lat0, lon0))
        out[0, far], out[1, far] = enu_m_to_geodetic(e[far], n[far], la, lo)
        if frame_deg is not None:
            out[2, far], out[3, far] = geodetic_to_enu_m(out[0, far], out[1, far], *frame_deg)
    out[:, ~finite] = np.nan
    wrap_lon_deg(out[1])  # the polynomial's longitudes run on over the antimeridian; pymap3d's are wrapped
    return _with_frame(out, shape)


def _with_frame(out, shape):
    """(lat, lon, frame east, frame north) of `out`, each reshaped; a frame-less `out` (2 rows)
    gets NaN for the last two."""
    nan = np.broadcast_to(np.nan, shape)
    return tuple(out.reshape((len(out),) + shape)) + (nan, nan)[:4 - len(out)]


def wrap_lon_deg(lon_deg: np.ndarray) -> np.ndarray:
    """Longitudes (degrees, float array, changed in place and returned) moved by a turn into
    [-180, 180]; those already there are left to the bit (`(x + 180) % 360 - 180` is not)."""
    lon_deg[lon_deg > 180.0] -= 360.0
    lon_deg[lon_deg < -180.0] += 360.0
    return lon_deg


def magnetic_to_true(x_mps, y_mps, mag_var_rad):
    """Rotate a vector from magnetic axes (x = magnetic east, y = magnetic north, as m_water_vx/vy
    and the LMC frame) to true (east, north), with m_gps_mag_var (true = magnetic - mag_var)."""
    c, s = np.cos(mag_var_rad), np.sin(mag_var_rad)
    x_mps, y_mps = np.asarray(x_mps, "float64"), np.asarray(y_mps, "float64")
    return x_mps * c - y_mps * s, x_mps * s + y_mps * c
