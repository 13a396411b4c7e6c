"""The flight and science logs: every sensor the phases do not set, and the cut into segment files.

Science is sampled every ~`sci_record_s`; a sample measured at flight-clock time tau is stamped
`sci_m_present_time = tau - sci_lag_s`; CTD and oxygen only underwater.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from gliderlog.simulate.bookkeeping import fill_m_lat_lon
from gliderlog.simulate.gps import deg_to_nmea
from gliderlog.simulate.model import FLIGHT_SENSORS, SCIENCE_SENSORS, Segment, f32, fileopen_time
from gliderlog.simulate.tables import SensorTable

__all__ = ["flight_columns", "split_segments"]


def flight_columns(sim) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(t, core, cols): the phases' chunks joined (emptying sim.chunks) and completed with the
    sensors derived per record (depth, attitude, engine, battery, altimeter, waypoints, m_lat/m_lon),
    each rounded to its logged size."""
    k, rng, ideal = sim.k, sim.rng, sim.k.ideal
    chunks = sim.chunks
    t = np.concatenate([c.t for c in chunks])
    N = len(t)
    core = {}
    for key in list(chunks[0].core):
        core[key] = np.concatenate([c.core.pop(key) for c in chunks])
    cols: dict[str, np.ndarray] = {}
    for s in FLIGHT_SENSORS:  # popping as we go keeps the peak memory near one copy
        parts = [c.s.pop(s.name) if s.name in c.s else np.full(c.n, np.nan) for c in chunks]
        cols[s.name] = np.concatenate(parts)
    sim.chunks = []
    under = core["under"]
    depth = core["depth"]
    cols["m_present_time"] = t
    starts = np.asarray(sim.mission_starts)[core["mission"]]
    cols["m_present_secs_into_mission"] = f32((t - starts) / (1.0 + k.mission_clock_drift))  # = model.mission_clock_s
    mdepth = depth if ideal else np.clip(depth + k.depth_noise_m * rng.standard_normal(N), 0.0, None)
    if k.surface_depth_offset_m > 0:  # own generator: the other draws stay those of the default run
        off_rng = np.random.default_rng([sim.seed, 11])
        mdepth = mdepth + np.where(under, 0.0, off_rng.uniform(0.0, k.surface_depth_offset_m, N))
    cols["m_depth"] = f32(mdepth)
    cols["m_depth_rate"] = f32(np.gradient(cols["m_depth"], t))
    pn = 0.0 if ideal else math.radians(k.pitch_noise_deg)
    cols["m_pitch"] = f32(core["pitch"] + pn * rng.standard_normal(N))
    cols["m_roll"] = f32(np.where(under, math.radians(1.5), math.radians(6.0)) * rng.standard_normal(N))
    cols["m_battpos"] = f32(np.where(under, -0.9 * core["pitch"], 0.2) + 0.01 * rng.standard_normal(N))
    # buoyancy engine: -260 cc diving, +260 climbing, +430 at the surface; pumps through inflections
    frac = np.sqrt(np.clip(np.abs(core["pitch"]) / math.radians(k.pitch_deg), 0.0, 1.0))
    oil = np.where(under, 260.0 * np.sign(core["pitch"]) * frac, 430.0)
    cols["m_de_oil_vol"] = f32(oil + 2.0 * rng.standard_normal(N))
    idx = np.arange(N)
    days = (t - sim.t0) / 86400.0
    cols["m_battery"] = np.where(idx % 10 == 0, f32(15.2 - 0.03 * days + 0.03 * rng.standard_normal(N)), np.nan)
    cols["m_vacuum"] = np.where(idx % 10 == 5, f32(7.0 + 0.4 * depth / 1000.0 + 0.02 * rng.standard_normal(N)), np.nan)
    floor = sim.floor(core["e"], core["n"])
    alt = floor - depth
    # altimeter: pings every other record below 20 m; the bottom answers within 100 m, and
    # (not in ideal mode) 1 % of pings out of range return a false echo
    ping = under & (depth > 20.0) & (idx % 2 == 0)
    echo = (alt < 100.0) & (rng.uniform(size=N) > 0.1)
    false_echo = ~echo & (rng.uniform(size=N) < (0.0 if ideal else 0.01))
    seen = ping & (echo | false_echo)
    malt = np.where(false_echo, rng.uniform(5.0, 95.0, N), alt + (0.0 if ideal else 0.3) * rng.standard_normal(N))
    cols["m_altitude"] = np.where(seen, f32(malt), np.nan)
    cols["m_water_depth"] = np.where(seen, f32(cols["m_depth"] + cols["m_altitude"]), np.nan)
    # m_avg_speed: an hour-long running mean of m_speed over underwater records
    ms = cols["m_speed"]
    avg = np.full(N, np.nan)
    uw = np.flatnonzero(under)
    if len(uw):
        a = math.exp(-sim.rs / 3600.0)
        avg[uw] = lfilter([1 - a], [1, -a], ms[uw], zi=[0.0])[0]
    cols["m_avg_speed"] = f32(avg)
    # waypoint: logged when it changes and at the first record of each segment
    wpt = core["wpt"]
    seg = core["seg"]
    log_w = np.ones(N, bool)
    log_w[1:] = (wpt[1:] != wpt[:-1]) | (seg[1:] != seg[:-1])
    cols["c_wpt_lat"] = np.where(log_w, deg_to_nmea(sim.wpt_ll[wpt, 0]), np.nan)
    cols["c_wpt_lon"] = np.where(log_w, deg_to_nmea(sim.wpt_ll[wpt, 1]), np.nan)
    # the glider's own position underwater, from LMC (per mission: each has its own origin)
    fill_m_lat_lon(sim, cols, core, under)
    for s in FLIGHT_SENSORS:
        if s.size == 4:
            cols[s.name] = f32(cols[s.name])
        elif s.size in (1, 2):
            cols[s.name] = np.round(cols[s.name])
    return t, core, cols


def split_segments(sim, cols, t, core, depth) -> list[Segment]:
    k, rng = sim.k, sim.rng
    seg = core["seg"]
    bounds = np.flatnonzero(np.diff(seg)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(t)]])
    # science: one clock for the deployment, dropped in the gaps between missions
    tau = science_times(sim, t[0], t[-1])
    near = np.searchsorted(t, tau)
    gap = np.minimum(np.abs(tau - t[np.clip(near, 0, len(t) - 1)]),
                     np.abs(tau - t[np.clip(near - 1, 0, len(t) - 1)]))
    tau = tau[gap < 3 * sim.rs]
    zs = np.interp(tau, t, depth)
    temp, sal, cond, oxy = sim.column(zs, tau)
    wet = zs > 0.5
    ideal = k.ideal
    def noisy(v, sd):
        return v if ideal else v + sd * rng.standard_normal(len(v))
    sci = {
        "sci_m_present_time": tau - k.sci_lag_s,
        "sci_water_pressure": np.where(wet, f32(noisy(zs / 0.9929 / 10.0, 2e-4)), np.nan),
        "sci_water_temp": np.where(wet, f32(noisy(temp, 2e-3)), np.nan),
        "sci_water_cond": np.where(wet, f32(noisy(cond, 2e-4)), np.nan),
        "sci_oxy4_oxygen": np.where(wet & (np.arange(len(tau)) % 2 == 0), f32(noisy(oxy, 0.5)), np.nan),
    }
    sseg = np.clip(np.searchsorted(t[starts], tau, side="right") - 1, 0, len(starts) - 1)
    sb = np.searchsorted(sseg, np.arange(len(starts) + 1))
    flight_sensors = [s for s in FLIGHT_SENSORS if k.log_x_dr_state or s.name != "x_dr_state"]
    out = []
    for i, (a, b) in enumerate(zip(starts, ends)):
        meta = sim.segs[int(seg[a])]
        header = dict(the8x3_filename=meta["eight3"], full_filename=meta["name"], filename_extension="dbd",
                      mission_name=k.mission_name, fileopen_time=fileopen_time(float(t[a])))
        flight = SensorTable(list(flight_sensors), {s.name: cols[s.name][a:b] for s in flight_sensors}, header)
        sa, sbnd = sb[i], sb[i + 1]
        sh = dict(header, filename_extension="ebd")
        if sbnd > sa:
            sh["fileopen_time"] = fileopen_time(float(sci["sci_m_present_time"][sa]))
        science = SensorTable(list(SCIENCE_SENSORS), {s.name: sci[s.name][sa:sbnd] for s in SCIENCE_SENSORS}, sh)
        out.append(Segment(name=meta["name"], eight3=meta["eight3"], flight=flight, science=science,
                           mission=meta["mission"], number=meta["number"]))
    return out


def science_times(sim, t_a: float, t_b: float) -> np.ndarray:
    r = sim.k.sci_record_s
    n = int((t_b - t_a) / r * 1.1) + 8
    tau = t_a + 0.7 + np.cumsum(r + sim.rng.uniform(-0.15, 0.15, n))
    while tau[-1] < t_b:
        tau = np.concatenate([tau, tau[-1] + np.cumsum(r + sim.rng.uniform(-0.15, 0.15, n))])
    return tau[tau <= t_b]
