"""Surface intervals: drift at the surface (current + wind) and what the GPS logs.

GPS fixes every `gps_interval_s` after an acquisition delay: noise ~ HDOP x `gps_noise_m`, NMEA
quantised to 1e-4 minute; the first fix after a dive is stale (100-500 m off, status 0) with
probability `p_stale`; rare gross outliers (km off, or exactly 0,0, status 0); some bad-status fixes
(status 1, tens to hundreds of metres off); the sentinel 69696969 with status 69 at the first
record of the deployment and sometimes at a surfacing. The glider uses status-0 fixes except gross
outliers (its "reasonable radius" test); stale ones it cannot tell.
"""

from __future__ import annotations

import math

import numpy as np

from gliderlog.simulate.bookkeeping import surfacing_bookkeeping
from gliderlog.simulate.gps import NMEA_SENTINEL, deg_to_nmea, enu_to_geodetic, quantize_nmea
from gliderlog.simulate.model import TWO_PI, Chunk, f32, f32s, wrap
from gliderlog.simulate.truth import advect

__all__ = ["surface_interval"]


def surface_interval(sim, ts: np.ndarray, seg: int, mission: int, kind: str):
    """A surface interval: drift, GPS, the glider's fix bookkeeping. kind: 'start' | 'dive'."""
    k, rng, ideal = sim.k, sim.rng, sim.k.ideal
    c = Chunk(ts, seg, mission)
    n = c.n
    depth = np.clip(np.abs(0.2 + 0.12 * rng.standard_normal(n)), 0.0, 0.7)
    heading = wrap(sim.heading + np.cumsum(rng.standard_normal(n) * math.radians(4.0)))
    pitch = -0.1 + 0.03 * rng.standard_normal(n)
    if ideal:
        sim.wind = (0.0, 0.0)
    else:
        sim.wind_dir += rng.normal(0, 0.5)
        d = sim.wind_dir + rng.normal(0, 0.5)
        m = rng.uniform(*k.wind_drift_mps)
        sim.wind = (m * math.sin(d), m * math.cos(d))
    meas = rng.standard_normal(n) * sim.cnoise
    c.col("m_heading")[:] = f32(wrap(heading + sim.var + sim.bias + meas))
    c.core.update(depth=depth, pitch=pitch, heading=heading, wpt=np.full(n, sim.wpt, np.int32))
    zeros = np.zeros(n)
    advect(sim, c, zeros, zeros, np.zeros(n), surface=True)

    # --- GPS fixes -----------------------------------------------------------------
    t0s = ts[0]
    acq = 30.0 if ideal else rng.uniform(*k.gps_acquire_s)
    acq = min(acq, 0.5 * (ts[-1] - t0s))  # a short (1-minute) surfacing still gets its fixes
    nf = int((ts[-1] - t0s) / k.gps_interval_s) + 2
    jit = np.zeros(nf) if ideal else rng.uniform(-8.0, 8.0, nf)
    jit[0] = 0.0
    ft = t0s + acq + k.gps_interval_s * np.arange(nf) + jit
    fi = np.unique(np.searchsorted(ts, ft[ft <= ts[-1]]))
    fi = fi[(fi > 0) & (fi < n)]
    if len(fi) == 0:
        fi = np.array([n - 1])
    m = len(fi)
    kinds = np.zeros(m, np.int8)  # 0 good, 1 stale, 2 outlier (km or 0,0), 3 bad status
    hdop = np.full(m, 0.9) if ideal else rng.uniform(0.7, 2.2, m)
    de = np.zeros(m)
    dn = np.zeros(m)
    zero_zero = np.zeros(m, bool)
    if not ideal:
        de = rng.standard_normal(m) * hdop * k.gps_noise_m
        dn = rng.standard_normal(m) * hdop * k.gps_noise_m
        u = rng.uniform(size=m)
        kinds[u < k.p_outlier] = 2
        kinds[(u >= k.p_outlier) & (u < k.p_outlier + k.p_bad_status)] = 3
        if kind == "dive" and rng.uniform() < k.p_stale:
            kinds[0] = 1
        if kind == "start":
            kinds[0] = 0
        ang = rng.uniform(0, TWO_PI, m)
        off = np.where(kinds == 1, rng.uniform(*k.stale_m, m),
                       np.where(kinds == 2, rng.uniform(*k.outlier_m, m),
                                np.where(kinds == 3, rng.uniform(30.0, 300.0, m), 0.0)))
        de, dn = de + off * np.sin(ang), dn + off * np.cos(ang)
        zero_zero = (kinds == 2) & (rng.uniform(size=m) < 1 / 3)
        hdop = np.where(kinds == 3, rng.uniform(4.0, 15.0, m), hdop)
    lat, lon = enu_to_geodetic(de, dn, c.core["lat"][fi], c.core["lon"][fi])  # off the truth, in its local axes
    glat, glon = deg_to_nmea(lat), deg_to_nmea(lon)
    if not ideal:
        glat, glon = quantize_nmea(glat), quantize_nmea(glon)
    glat[zero_zero] = 0.0
    glon[zero_zero] = 0.0
    status = np.where(kinds == 3, 1, 0)
    c.col("m_gps_lat")[fi] = glat
    c.col("m_gps_lon")[fi] = glon
    c.col("m_gps_status")[fi] = status
    c.col("m_gps_uncertainty")[fi] = f32(hdop)
    c.col("m_gps_num_satellites")[fi] = np.clip(np.round(11 - 2.5 * hdop + rng.normal(0, 1, m)), 3, 12)
    c.col("m_gps_mag_var")[fi] = f32s(sim.var)
    # acquisition status before the first fix; the sentinel
    st = c.col("m_gps_status")
    pre = np.arange(0, fi[0])
    st[pre] = np.where(pre < fi[0] / 2, 2, 1)
    first_ever = len(sim.chunks) == 0
    if not ideal and (first_ever or rng.uniform() < k.p_sentinel):
        c.col("m_gps_lat")[0] = c.col("m_gps_lon")[0] = NMEA_SENTINEL
        st[0] = 69

    surfacing_bookkeeping(sim, c, ts, fi[kinds <= 1], mission, kind)
    sim.heading = float(heading[-1])
    sim.chunks.append(c)
    sim.t_last = float(ts[-1])
