"""Flight: the dive plan, the sawtooth it flies and the glider's steering and instruments underwater.

A dive is `n_yos` yos between `climb_depth_m` and a target depth (capped above the sea floor), with
cosine-tapered inflections of 2 x `inflection_s`; vertical speed = horizontal speed through water x
tan(pitch). The glider steers per half-yo from its own DR position to the next waypoint, crabbing
against its own current estimate; the true heading wanders about the command (AR(1) noise). The
compass reads true + magnetic variation + bias (+ noise); `m_speed` is true speed x (1 +
speed_scale_error) (+ noise).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from gliderlog.simulate.bookkeeping import to_lmc
from gliderlog.simulate.gps import deg_to_nmea, enu_to_geodetic, quantize_nmea
from gliderlog.simulate.model import Chunk, f32, f32s, mission_clock_s, record_times, wrap
from gliderlog.simulate.truth import advect

__all__ = ["plan_dive", "fly_dive"]


def steering_noise(sim, n: int, sigma: float, tau: float) -> np.ndarray:
    a = math.exp(-sim.rs / tau)
    x = sim.rng.standard_normal(n) * sigma * math.sqrt(1 - a * a)
    y, _ = lfilter([1.0], [1.0, -a], x, zi=[a * sim.steer_state])
    sim.steer_state = float(y[-1])
    return y


def command_heading(sim, x, y, wx, wy, speed) -> float:
    k = sim.k
    for _ in range(len(sim.wpt_lmc)):
        dx, dy = sim.wpt_lmc[sim.wpt, 0] - x, sim.wpt_lmc[sim.wpt, 1] - y
        if math.hypot(dx, dy) >= k.waypoint_radius_m:
            break
        sim.wpt = (sim.wpt + 1) % len(sim.wpt_lmc)
    beta = math.atan2(dx, dy)
    wp = wx * math.cos(beta) - wy * math.sin(beta)
    return float(wrap(beta - math.asin(max(-0.8, min(0.8, wp / max(speed, 1e-3))))))


def plan_dive(sim) -> dict:
    k, rng = sim.k, sim.rng
    u0 = k.speed_mps * (1 + 0.03 * rng.standard_normal())
    pitch0 = math.radians(k.pitch_deg + 0.5 * rng.standard_normal())
    w = u0 * math.tan(pitch0)
    tau = k.inflection_s
    floor = float(sim.floor(sim.e, sim.n))
    target = min(k.target_depth_m * (1 + 0.03 * rng.standard_normal()), floor - k.bottom_clearance_m)
    target = max(target, k.climb_depth_m + 2 * w * tau + 5.0)
    top = k.climb_depth_m
    yo = 2 * ((target - top) / w + tau)
    n_yos = int(np.clip(round(rng.uniform(*k.dive_hours) * 3600.0 / yo), 1, 200))
    z0 = [0.0]
    z1 = [target]
    for _ in range(n_yos - 1):
        z0 += [target, top]
        z1 += [top, target]
    z0.append(target)
    z1.append(0.0)
    z0, z1 = np.array(z0), np.array(z1)
    dur = np.abs(z1 - z0) / w + tau
    start = sim.t_last + np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    t_surf = sim.t_last + dur.sum()
    surf = rng.uniform(*k.surface_minutes) * 60.0
    return dict(u0=u0, pitch0=pitch0, w=w, tau=tau, z0=z0, z1=z1, dur=dur, start=start,
                t_surf=t_surf, surf=surf)


def fly_dive(sim, p: dict, seg: int, mission: int) -> np.ndarray:
    """Fly one dive; return the record times of the surface interval that follows."""
    k, rng = sim.k, sim.rng
    t_all = record_times(sim, p["t_surf"] + p["surf"])
    td, ts = t_all[t_all < p["t_surf"]], t_all[t_all >= p["t_surf"]]
    if len(ts) < 3:  # always leave a surface interval
        ts = np.concatenate([ts, (ts[-1] if len(ts) else p["t_surf"]) + sim.rs * np.arange(1, 4)])
    c = Chunk(td, seg, mission)
    n = c.n
    dive_no = len(sim.dives)
    # the firmware's DR: record i's velocity over the cycle after it, timed by its logged mission
    # clock (m_present_secs_into_mission, float32); the dive's last cycle ends at the first surface record
    dt_dr = np.diff(mission_clock_s(sim, np.concatenate([td, ts[:1]])))
    j = np.clip(np.searchsorted(p["start"], td, side="right") - 1, 0, len(p["start"]) - 1)
    s = td - p["start"][j]
    dur, tau = p["dur"][j], p["tau"]
    up = s < tau
    down = s > dur - tau
    r = np.where(up, 0.5 * (1 - np.cos(np.pi * np.clip(s, 0, tau) / tau)),
                 np.where(down, 0.5 * (1 - np.cos(np.pi * np.clip(dur - s, 0, tau) / tau)), 1.0))

    def ramp_int(x):
        return x / 2 - tau / (2 * np.pi) * np.sin(np.pi * x / tau)

    F = np.where(up, ramp_int(np.clip(s, 0, tau)),
                 np.where(down, (dur - tau) - ramp_int(np.clip(dur - s, 0, tau)), tau / 2 + (s - tau)))
    sign = np.sign(p["z1"] - p["z0"])[j]
    depth = np.clip(p["z0"][j] + sign * p["w"] * F, 0.0, None)
    pitch = -sign * p["pitch0"] * r + math.radians(0.5) * rng.standard_normal(n) * r
    speed = p["u0"] * r
    steer = steering_noise(sim, n, math.radians(k.steer_noise_deg), k.steer_tau_s)
    meas = rng.standard_normal(n) * sim.cnoise
    snoise = rng.standard_normal(n) * sim.snoise
    bounds = np.searchsorted(td, p["start"])
    bounds = np.append(bounds, n)
    heading = np.empty(n)
    cols = {nm: c.col(nm) for nm in ("c_heading", "m_heading", "m_speed", "m_vx_lmc", "m_vy_lmc",
                                     "m_x_lmc", "m_y_lmc")}
    x_prev, y_prev, wx, wy = sim.x_lmc, sim.y_lmc, sim.wx, sim.wy
    wpt = c.core["wpt"]
    for h in range(len(p["start"])):
        i0, i1 = int(bounds[h]), int(bounds[h + 1])
        if i0 >= i1:
            continue
        cmd = f32s(command_heading(sim, x_prev, y_prev, wx, wy, p["u0"]))
        cols["c_heading"][i0] = cmd
        wpt[i0:i1] = sim.wpt
        th = cmd - sim.var - sim.bias + steer[i0:i1]
        heading[i0:i1] = wrap(th)
        mh = f32(wrap(th + sim.var + sim.bias + meas[i0:i1]))
        ms = f32(speed[i0:i1] * (1 + sim.scale) * (1 + snoise[i0:i1]))
        vx = f32(ms * np.sin(mh) + wx)
        vy = f32(ms * np.cos(mh) + wy)
        x = x_prev + np.cumsum(vx * dt_dr[i0:i1])
        y = y_prev + np.cumsum(vy * dt_dr[i0:i1])
        cols["m_heading"][i0:i1], cols["m_speed"][i0:i1] = mh, ms
        cols["m_vx_lmc"][i0:i1], cols["m_vy_lmc"][i0:i1] = vx, vy
        cols["m_x_lmc"][i0:i1], cols["m_y_lmc"][i0:i1] = f32(x), f32(y)
        x_prev, y_prev = float(x[-1]), float(y[-1])
    c.col("x_dr_state")[:] = 1
    c.core.update(dive=np.full(n, dive_no, np.int32), under=np.ones(n, bool), depth=depth,
                  pitch=pitch, heading=heading, speed=speed)
    t_left = sim.t_last  # the last surface record
    advect(sim, c, speed * np.sin(heading), speed * np.cos(heading), depth, surface=False)
    if k.p_descent_fix > 0:
        descent_fix(sim, c, t_left)
    sim.heading = float(heading[-1])
    # the dive's current: the mean over its underwater records' cycles, (t_i, t_{i+1}] (the last
    # ends at the first surface record), each weighted by its length as it moved the glider
    dt_fwd = np.diff(np.concatenate([td, ts[:1]]))
    w = dt_fwd / dt_fwd.sum()
    sim.dives.append(dict(dive=dive_no, t_start=td[0], t_end=td[-1],
                           u_mps=float(np.sum(c.core["cu"] * w)), v_mps=float(np.sum(c.core["cv"] * w)),
                           t_first=td[0], surf_x=f32s(cols["m_x_lmc"][-1]), surf_y=f32s(cols["m_y_lmc"][-1])))
    sim.chunks.append(c)
    sim.t_last = float(td[-1])
    return ts


def descent_fix(sim, c: Chunk, t_left: float):
    """With probability p_descent_fix, a good fix logged on an underwater record
    `descent_fix_s` after the last surface record (t_left): the antenna is still out for a
    few seconds of the descent. The firmware restarts its DR there (m_x_lmc = m_gps_x_lmc,
    as on osu684); the glider steered from its DR before the restart (metres apart)."""
    k, r = sim.k, sim.descent_rng
    if r.uniform() >= k.p_descent_fix or sim.origin is None:
        return
    i = min(int(np.searchsorted(c.t, t_left + r.uniform(*k.descent_fix_s))), c.n - 1)
    hdop = 0.9 if k.ideal else float(r.uniform(0.7, 2.2))
    noise = (0.0, 0.0) if k.ideal else tuple(r.standard_normal(2) * hdop * k.gps_noise_m)
    lat, lon = enu_to_geodetic(noise[0], noise[1], c.core["lat"][i], c.core["lon"][i])
    glat, glon = deg_to_nmea(lat), deg_to_nmea(lon)
    if not k.ideal:
        glat, glon = quantize_nmea(glat), quantize_nmea(glon)
    for nm, v in (("m_gps_lat", glat), ("m_gps_lon", glon), ("m_gps_status", 0.0), ("m_gps_uncertainty", f32s(hdop)),
                  ("m_gps_num_satellites", 9.0), ("m_gps_mag_var", f32s(sim.var))):
        c.col(nm)[i] = v
    gx, gy = to_lmc(sim, glat, glon)
    c.col("m_gps_x_lmc")[i], c.col("m_gps_y_lmc")[i] = float(gx), float(gy)
    for nm, g in (("m_x_lmc", float(gx)), ("m_y_lmc", float(gy))):
        x = c.col(nm)
        x[i:] = f32(x[i:] + (g - x[i]))
