"""The truth: how the glider really moves, and the tables of it `simulate_mission` returns.

Position integrates (backward rectangle, the glider's own DR scheme)
`p_i = p_{i-1} + (U_i (sin th_i, cos th_i) + c_i) (t_i - t_{i-1})` in the ENU tangent plane of the
start, with `c_i` the current at the glider's depth, time and place; at the surface `U = 0` and
`c_i` = surface current + wind drift (so `truth.current_*` is always "what moved the glider besides
its own swimming"). lat/lon lie on the ellipsoid with `pymap3d.geodetic2enu(lat, lon, 0, start) ==
(east_m, north_m)`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gliderlog.simulate.gps import enu_to_geodetic, geodetic_to_enu
from gliderlog.simulate.model import Chunk

__all__ = ["advect", "truth_tables"]


def advect(sim, c: Chunk, dt, vwe, vwn, depth, surface: bool):
    wind_e, wind_n = sim.wind if surface else (0.0, 0.0)
    cu, cv = sim.current(c.t, sim.e, sim.n, depth)
    e = sim.e + np.cumsum((vwe + cu + wind_e) * dt)
    n = sim.n + np.cumsum((vwn + cv + wind_n) * dt)
    cu, cv = sim.current(c.t, e, n, depth)
    cu, cv = cu + wind_e, cv + wind_n
    e = sim.e + np.cumsum((vwe + cu) * dt)
    n = sim.n + np.cumsum((vwn + cv) * dt)
    c.core.update(cu=cu, cv=cv, e=e, n=n)
    sim.e, sim.n = float(e[-1]), float(n[-1])


def truth_tables(sim, t, core) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(truth, truth_currents, aux) of the whole deployment (see `Mission`)."""
    depth, under, seg = core["depth"], core["under"], core["seg"]
    lat, lon = enu_to_geodetic(core["e"], core["n"], sim.lat0, sim.lon0)
    east, north = geodetic_to_enu(lat, lon, sim.lat0, sim.lon0)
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
