"""The truth: how the glider really moves, and the tables of it `simulate_mission` returns.

The glider holds each record's true velocity over the cycle that follows it, (t_i, t_{i+1}]:
`p_{i+1} = p_i + (U_i (sin th_i, cos th_i) + c_i) (t_{i+1} - t_i)`, integrated on the ellipsoid with
th_i from the local true north, `c_i` the current at the glider's depth, time and place; at the
surface `U = 0` and `c_i` = surface current + wind drift (so `truth.current_*` is always "what moved
the glider besides its own swimming"). east_m/north_m are pymap3d's ENU of lat/lon about the start:
`pymap3d.geodetic2enu(lat, lon, 0, start) == (east_m, north_m)`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gliderlog.simulate.gps import geodetic_to_enu
from gliderlog.simulate.model import Chunk

__all__ = ["advect", "truth_tables"]


# WGS-84, for the local metric of the truth's integration on the ellipsoid
_A_M = 6378137.0
_E2 = 6.69437999014e-3


def _step_deg(lat_deg, de_m, dn_m):
    """(dlat, dlon) in degrees of a small step (de_m east, dn_m north in the local true axes) taken at
    latitude lat_deg on the ellipsoid surface: north over the meridian radius M, east over the
    parallel's radius N cos(lat)."""
    phi = np.radians(lat_deg)
    w = 1.0 - _E2 * np.sin(phi) ** 2
    m_radius = _A_M * (1.0 - _E2) / w**1.5
    n_radius = _A_M / np.sqrt(w)
    return np.degrees(dn_m / m_radius), np.degrees(de_m / (n_radius * np.cos(phi)))


def _integrate(sim, dt, ve, vn):
    """lat/lon of each record: the step into record i moves the glider by the previous record's true
    velocity (ve, vn, m/s, local true axes) over dt[i] (the firmware's rule, and what a glider holding
    a heading for a cycle does). Each step's metric is taken at its mid-latitude, estimated from a
    first pass with the start's: a 1.2 m step is then exact to well under a micrometre."""
    se = np.concatenate([[sim.v_last[0]], ve[:-1]]) * dt
    sn = np.concatenate([[sim.v_last[1]], vn[:-1]]) * dt
    lat_mid = np.full(len(dt), sim.lat)
    for _ in range(2):
        dlat, dlon = _step_deg(lat_mid, se, sn)
        lat = sim.lat + np.cumsum(dlat)
        lat_mid = lat - 0.5 * dlat
    return lat, sim.lon + np.cumsum(dlon)


def advect(sim, c: Chunk, vwe, vwn, depth, surface: bool):
    """Move the truth through a chunk: through-water velocity (vwe, vwn; true axes) + the current at
    the glider's depth, time and place (+ wind drift at the surface). Headings are from the local
    true north at the glider's position (integrated on the ellipsoid, not in the start's tangent
    plane, whose north is 2.3 mrad off 20 km east). The current of record i is looked up at the
    record's position, found by a first pass with the current at the chunk's start."""
    wind_e, wind_n = sim.wind if surface else (0.0, 0.0)
    dt = np.diff(np.concatenate([[sim.t_last], c.t]))
    cu, cv = sim.current(c.t, sim.e, sim.n, depth)
    for _ in range(2):
        ve, vn = vwe + cu + wind_e, vwn + cv + wind_n
        lat, lon = _integrate(sim, dt, ve, vn)
        e, n = geodetic_to_enu(lat, lon, sim.lat0, sim.lon0)
        cu, cv = sim.current(c.t, e, n, depth)
    # the last lookup is at the final positions; the positions use the previous lookup (<1 mm/s apart)
    cu, cv = cu + wind_e, cv + wind_n
    ve, vn = vwe + cu, vwn + cv
    lat, lon = _integrate(sim, dt, ve, vn)
    e, n = geodetic_to_enu(lat, lon, sim.lat0, sim.lon0)
    c.core.update(cu=cu, cv=cv, e=e, n=n, lat=lat, lon=lon)
    sim.e, sim.n, sim.lat, sim.lon = float(e[-1]), float(n[-1]), float(lat[-1]), float(lon[-1])
    sim.v_last = (float(ve[-1]), float(vn[-1]))


def truth_tables(sim, t, core) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(truth, truth_currents, aux) of the whole deployment (see `Mission`)."""
    depth, under, seg = core["depth"], core["under"], core["seg"]
    lat, lon = core["lat"], core["lon"]
    east, north = core["e"], core["n"]
    time = pd.to_datetime(np.round(t * 1e9).astype("int64"), utc=True)
    truth = pd.DataFrame({
        "time": time, "lat": lat, "lon": lon, "north_m": north, "east_m": east, "depth_m": depth,
        "current_u_mps": core["cu"], "current_v_mps": core["cv"],
    })
    dv = pd.DataFrame(sim.dives)
    truth_currents = pd.DataFrame({
        "dive": dv["dive"].astype("int64"),
        "t_start": pd.to_datetime(np.round(dv["t_start"].to_numpy() * 1e9).astype("int64"), utc=True),
        "t_end": pd.to_datetime(np.round(dv["t_end"].to_numpy() * 1e9).astype("int64"), utc=True),
        "u_mps": dv["u_mps"].astype(float), "v_mps": dv["v_mps"].astype(float),
    })
    aux = pd.DataFrame({
        "time": time, "heading_true_rad": core["heading"], "speed_true_mps": core["speed"],
        "pitch_true_rad": core["pitch"], "underwater": under, "dive": core["dive"],
        "segment": seg, "mission": core["mission"],
    })
    return truth, truth_currents, aux
