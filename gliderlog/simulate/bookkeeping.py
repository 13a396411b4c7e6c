"""The glider's own navigation (SLOCUM.md section 4), as its flight computer logs it.

`m_vx_lmc = m_speed sin(m_heading) + m_water_vx`, `m_x_lmc` its forward-Euler integral underwater
(`x_i = x_{i-1} + vx_i (s_{i+1} - s_i)`, s = the logged m_present_secs_into_mission: record i's
velocity over the cycle after it, so the logged position is where the glider will be at the next
record), starting from the last fix, restarting at any fix logged underwater, GPS in LMC at the
surface. LMC = the UTM grid about the mission's first good fix rotated by the magnetic variation.
Times are mission-clock differences; at surfacing `m_dr_time` (= surfacing record time - first
underwater record time) and `m_dr_surf_x_lmc` (the last DR position); at the first good fix
`m_dr_fix_time`, `m_gps_fix_x_lmc`, `m_dr_x_ini_err` and a provisional `m_water_vx = prev +
ini_err / dr_time`; at the next good fix (the post-fix) `m_dr_postfix_time`, `m_gps_postfix_x_lmc`,
`m_dr_x_postfix_drift`, `m_dr_x_ta_postfix_drift = -drift fix_time / postfix_time`,
`m_dr_x_actual_err = ini_err + ta` and the final `m_water_vx = prev + actual_err / dr_time` (prev =
the value before this surfacing); one record later the m_dr_* are reset (times -1, the rest 0) as
real firmware does. Each step is computed from the already float32-rounded stored values, so the
identities hold on the tables. A new mission resets the LMC origin, `m_water_vx/vy` (to 0) and the
bookkeeping. `x_dr_state`: 0 until the mission's first good fix sets the origin, then 4; 1
underwater; 2 awaiting fix, 3 awaiting post-fix, 4 awaiting dive.
"""

from __future__ import annotations

import numpy as np

# the firmware's LMC frame as nav/lmc.py has it (measured on real logs: m_gps_x_lmc to 0.1 mm)
from gliderlog.nav.lmc import latlon_to_lmc_m, lmc_to_latlon_deg
from gliderlog.simulate.gps import deg_to_nmea, nmea_to_deg
from gliderlog.simulate.model import DR_RESET, Chunk, f32, f32s, mission_clock_s

__all__ = ["set_origin", "to_lmc", "surfacing_bookkeeping", "fill_m_lat_lon"]


def set_origin(sim, lat: float, lon: float, mission: int):
    """The mission's first good fix becomes the LMC origin; the waypoints are steered to in LMC."""
    sim.origin = (lat, lon)
    sim.origins[mission] = (lat, lon)
    x, y = latlon_to_lmc_m(sim.wpt_ll[:, 0], sim.wpt_ll[:, 1], lat, lon, sim.var, method="utm")
    sim.wpt_lmc = np.column_stack([x, y])


def to_lmc(sim, nmea_lat, nmea_lon):
    """A fix in the firmware's LMC: UTM grid offsets from the origin (the origin's zone) rotated by the
    magnetic variation (grid convergence not removed, as real firmware; nav/lmc.py)."""
    x, y = latlon_to_lmc_m(nmea_to_deg(nmea_lat), nmea_to_deg(nmea_lon), *sim.origin, sim.var, method="utm")
    return f32(x), f32(y)


def surfacing_bookkeeping(sim, c: Chunk, ts: np.ndarray, acc: np.ndarray, mission: int, kind: str) -> None:
    """x_dr_state, LMC fixes and the m_dr_* / m_water_v* chain of a surface interval (kind 'start':
    a mission's first, which sets the origin; 'dive': after a dive). acc: indices of the fixes the
    glider accepts."""
    n = c.n
    state = c.col("x_dr_state")
    if kind == "start":
        state[:] = 0
        if len(acc):
            f0 = acc[0]
            set_origin(sim, float(nmea_to_deg(c.col("m_gps_lat")[f0])),
                             float(nmea_to_deg(c.col("m_gps_lon")[f0])), mission)
            state[f0:] = 4
        for nm in DR_RESET:
            c.col(nm)[0] = DR_RESET[nm]
        c.col("m_water_vx")[0] = c.col("m_water_vy")[0] = 0.0
        sim.wx = sim.wy = 0.0
    if sim.origin is not None and len(acc):
        gx, gy = to_lmc(sim, c.col("m_gps_lat")[acc], c.col("m_gps_lon")[acc])
        for nm, v in (("m_gps_x_lmc", gx), ("m_gps_y_lmc", gy), ("m_x_lmc", gx), ("m_y_lmc", gy)):
            c.col(nm)[acc] = v
        c.col("m_lat")[acc] = c.col("m_gps_lat")[acc]
        c.col("m_lon")[acc] = c.col("m_gps_lon")[acc]
        sim.x_lmc, sim.y_lmc = float(gx[-1]), float(gy[-1])
    if kind == "dive":
        dv = sim.dives[-1]
        clock = mission_clock_s(sim, ts)  # the firmware's m_dr_* times are mission-clock differences
        dr_time = f32s(clock[0] - mission_clock_s(sim, dv["t_first"]))
        sx, sy = dv["surf_x"], dv["surf_y"]
        state[:] = 2
        c.col("m_dr_time")[0] = dr_time
        c.col("m_dr_surf_x_lmc")[0] = sx
        c.col("m_dr_surf_y_lmc")[0] = sy
        wx0, wy0 = sim.wx, sim.wy
        if len(acc):
            f = acc[0]
            fx, fy = c.col("m_gps_x_lmc")[f], c.col("m_gps_y_lmc")[f]
            fix_time = f32s(clock[f] - clock[0])
            ix, iy = f32s(fx - sx), f32s(fy - sy)
            state[f:] = 3
            for nm, v in (("m_gps_fix_x_lmc", fx), ("m_gps_fix_y_lmc", fy), ("m_dr_fix_time", fix_time),
                          ("m_dr_x_ini_err", ix), ("m_dr_y_ini_err", iy)):
                c.col(nm)[f] = v
            sim.wx, sim.wy = f32s(wx0 + ix / dr_time), f32s(wy0 + iy / dr_time)
            c.col("m_water_vx")[f], c.col("m_water_vy")[f] = sim.wx, sim.wy
            if len(acc) > 1:
                g = acc[1]
                px, py = c.col("m_gps_x_lmc")[g], c.col("m_gps_y_lmc")[g]
                post_time = f32s(clock[g] - clock[f])
                ddx, ddy = f32s(px - fx), f32s(py - fy)
                tax, tay = f32s(-ddx * fix_time / post_time), f32s(-ddy * fix_time / post_time)
                ax, ay = f32s(ix + tax), f32s(iy + tay)
                state[g:] = 4
                for nm, v in (("m_gps_postfix_x_lmc", px), ("m_gps_postfix_y_lmc", py),
                              ("m_dr_postfix_time", post_time), ("m_dr_x_postfix_drift", ddx),
                              ("m_dr_y_postfix_drift", ddy), ("m_dr_x_ta_postfix_drift", tax),
                              ("m_dr_y_ta_postfix_drift", tay), ("m_dr_x_actual_err", ax),
                              ("m_dr_y_actual_err", ay)):
                    c.col(nm)[g] = v
                sim.wx, sim.wy = f32s(wx0 + ax / dr_time), f32s(wy0 + ay / dr_time)
                c.col("m_water_vx")[g], c.col("m_water_vy")[g] = sim.wx, sim.wy
                if g + 1 < n:
                    for nm, v in DR_RESET.items():
                        c.col(nm)[g + 1] = v
        else:
            sim.x_lmc, sim.y_lmc = sx, sy

def fill_m_lat_lon(sim, cols, core, under):
    """m_lat/m_lon underwater: the glider's LMC position converted about its mission's origin."""
    mlat, mlon = cols["m_lat"], cols["m_lon"]
    x, y = cols["m_x_lmc"], cols["m_y_lmc"]
    for mi, origin in sim.origins.items():
        sel = under & (core["mission"] == mi) & np.isfinite(x)
        if not sel.any():
            continue
        la, lo = lmc_to_latlon_deg(x[sel], y[sel], *origin, sim.var, method="utm")
        mlat[sel], mlon[sel] = deg_to_nmea(la), deg_to_nmea(lo)
