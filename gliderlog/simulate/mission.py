"""Mission physics of `gliderlog simulate`: a synthetic Slocum deployment and its ground truth.

`simulate_mission(days, seed)` flies a glider through a synthetic ocean (`ocean.py`) and returns
what its two computers would have logged, one `Segment` (flight `.dbd` + science `.ebd` table) per
dive, plus the truth the files do not carry. It is a pure function of its arguments.

The model, in the order it happens:

* **Missions and segments.** A deployment is a run of missions (a new one every `mission_days`,
  after a short gap at the surface). A mission's segment 0 opens with the mission-start surface
  interval (`x_dr_state` 0 until the first good fix sets the LMC origin, then 4); every segment is
  one dive (several yos) followed by its surface interval. Long names `glider-YYYY-DDD-M-S` use
  the mission's start day and its number within that day; 8.3 names `MMMMSSSS` a running mission
  counter. A new mission resets the LMC origin, `m_water_vx/vy` (to 0) and the DR bookkeeping.
* **Flight.** Sawtooth yos between `climb_depth_m` and a target depth (capped above the sea floor)
  with cosine-tapered inflections of 2 x `inflection_s`; vertical speed = horizontal speed through
  water x tan(pitch). The glider steers (per half-yo) from its *own* DR position to the next
  waypoint of a box, crabbing against its own current estimate; the true heading wanders about the
  command (AR(1) noise). The compass reads true + magnetic variation + bias (+ noise): so
  `true = m_heading - m_gps_mag_var - compass_bias`. `m_speed` is true speed x (1 + speed_scale_error).
* **Truth.** Position integrates (backward rectangle, the glider's own DR scheme)
  `p_i = p_{i-1} + (U_i (sin th_i, cos th_i) + c_i) (t_i - t_{i-1})` in the ENU tangent plane of
  the start, with `c_i` the current at the glider's depth, time and place; at the surface `U = 0`
  and `c_i` = surface current + wind drift (so `truth.current_*` is always "what moved the glider
  besides its own swimming"). lat/lon lie on the ellipsoid with
  `pymap3d.geodetic2enu(lat, lon, 0, start) == (east_m, north_m)`.
* **GPS** at the surface every `gps_interval_s` after an acquisition delay: noise ~ HDOP x
  `gps_noise_m`, NMEA quantised to 1e-4 minute; the first fix after a dive is stale (100-500 m off,
  status 0) with probability `p_stale`; rare gross outliers (km off, or exactly 0,0, status 0);
  some bad-status fixes (status 1, tens to hundreds of metres off); the sentinel 69696969 with
  status 69 at the first record of the deployment and sometimes at a surfacing. The glider uses
  status-0 fixes except gross outliers (its "reasonable radius" test); stale ones it cannot tell.
* **The glider's navigation** (SLOCUM.md section 4): `m_vx_lmc = m_speed sin(m_heading) +
  m_water_vx`, `m_x_lmc` its forward-Euler integral underwater (`x_i = x_{i-1} + vx_i dt_i`,
  starting from the last fix), GPS in LMC at the surface; at surfacing `m_dr_time` (= surfacing
  record time - first underwater record time) and `m_dr_surf_x_lmc` (the last DR position); at the
  first good fix `m_dr_fix_time`, `m_gps_fix_x_lmc`, `m_dr_x_ini_err` and a provisional
  `m_water_vx = prev + ini_err / dr_time`; at the next good fix (the post-fix)
  `m_dr_postfix_time`, `m_gps_postfix_x_lmc`, `m_dr_x_postfix_drift`,
  `m_dr_x_ta_postfix_drift = -drift fix_time / postfix_time`, `m_dr_x_actual_err = ini_err + ta`
  and the final `m_water_vx = prev + actual_err / dr_time` (prev = the value before this surfacing);
  one record later the m_dr_* are reset (times -1, the rest 0) as real firmware does. Each step is
  computed from the already float32-rounded stored values, so the identities hold on the tables.
* **Science**: sampled every ~`sci_record_s`; a sample measured at flight-clock time tau is stamped
  `sci_m_present_time = tau - sci_lag_s`; CTD and oxygen only underwater.

`ideal=True` removes every error (GPS noise/quantisation/stale/outliers/bad status/sentinels,
compass bias and noise, speed-scale error and noise, depth and pitch noise, wind drift) and makes
the current a constant uniform `ideal_current`; magnetic variation, steering wander and record
jitter remain (they are facts, not errors).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone

import numpy as np
import pandas as pd
from scipy.signal import lfilter

from gliderlog.simulate.gps import (
    NMEA_SENTINEL,
    deg_to_nmea,
    enu_to_geodetic,
    enu_to_lmc,
    geodetic_to_enu,
    lmc_to_enu,
    nmea_to_deg,
    quantize_nmea,
)
from gliderlog.simulate.ocean import CurrentField, Seafloor, WaterColumn
from gliderlog.simulate.tables import Sensor, SensorTable

__all__ = ["FLIGHT_SENSORS", "SCIENCE_SENSORS", "Mission", "Segment", "SimKnobs", "simulate_mission"]

TWO_PI = 2.0 * np.pi

# (name, units, bytes) in file order. Sizes follow real TWR sensor lists, except
# m_gps_num_satellites (4 on real gliders) kept as int16 so the writers' int16 path is exercised.
FLIGHT_SENSORS: list[Sensor] = [Sensor(n, u, s) for n, u, s in [
    ("c_heading", "rad", 4),
    ("c_wpt_lat", "lat", 8),
    ("c_wpt_lon", "lon", 8),
    ("m_altitude", "m", 4),
    ("m_avg_speed", "m/s", 4),
    ("m_battery", "volts", 4),
    ("m_battpos", "in", 4),
    ("m_de_oil_vol", "cc", 4),
    ("m_depth", "m", 4),
    ("m_depth_rate", "m/s", 4),
    ("m_dr_fix_time", "sec", 4),
    ("m_dr_postfix_time", "sec", 4),
    ("m_dr_surf_x_lmc", "m", 4),
    ("m_dr_surf_y_lmc", "m", 4),
    ("m_dr_time", "sec", 4),
    ("m_dr_x_actual_err", "m", 4),
    ("m_dr_x_ini_err", "m", 4),
    ("m_dr_x_postfix_drift", "m", 4),
    ("m_dr_x_ta_postfix_drift", "m", 4),
    ("m_dr_y_actual_err", "m", 4),
    ("m_dr_y_ini_err", "m", 4),
    ("m_dr_y_postfix_drift", "m", 4),
    ("m_dr_y_ta_postfix_drift", "m", 4),
    ("m_gps_fix_x_lmc", "m", 4),
    ("m_gps_fix_y_lmc", "m", 4),
    ("m_gps_lat", "lat", 8),
    ("m_gps_lon", "lon", 8),
    ("m_gps_mag_var", "rad", 4),
    ("m_gps_num_satellites", "nodim", 2),
    ("m_gps_postfix_x_lmc", "m", 4),
    ("m_gps_postfix_y_lmc", "m", 4),
    ("m_gps_status", "enum", 1),
    ("m_gps_uncertainty", "nodim", 4),
    ("m_gps_x_lmc", "m", 4),
    ("m_gps_y_lmc", "m", 4),
    ("m_heading", "rad", 4),
    ("m_lat", "lat", 8),
    ("m_lon", "lon", 8),
    ("m_pitch", "rad", 4),
    ("m_present_time", "timestamp", 8),
    ("m_roll", "rad", 4),
    ("m_speed", "m/s", 4),
    ("m_vacuum", "inHg", 4),
    ("m_vx_lmc", "m/s", 4),
    ("m_vy_lmc", "m/s", 4),
    ("m_water_depth", "m", 4),
    ("m_water_vx", "m/s", 4),
    ("m_water_vy", "m/s", 4),
    ("m_x_lmc", "m", 4),
    ("m_y_lmc", "m", 4),
    ("x_dr_state", "enum", 1),
]]

SCIENCE_SENSORS: list[Sensor] = [Sensor(n, u, s) for n, u, s in [
    ("sci_m_present_time", "timestamp", 8),
    ("sci_oxy4_oxygen", "um", 4),
    ("sci_water_cond", "s/m", 4),
    ("sci_water_pressure", "bar", 4),
    ("sci_water_temp", "degc", 4),
]]

_DR_RESET = {  # what the firmware writes one record after the post-fix
    "m_dr_time": -1.0, "m_dr_fix_time": -1.0, "m_dr_postfix_time": -1.0,
    "m_dr_surf_x_lmc": 0.0, "m_dr_surf_y_lmc": 0.0, "m_gps_fix_x_lmc": 0.0, "m_gps_fix_y_lmc": 0.0,
    "m_dr_x_ini_err": 0.0, "m_dr_y_ini_err": 0.0, "m_dr_x_postfix_drift": 0.0, "m_dr_y_postfix_drift": 0.0,
    "m_dr_x_ta_postfix_drift": 0.0, "m_dr_y_ta_postfix_drift": 0.0,
    "m_dr_x_actual_err": 0.0, "m_dr_y_actual_err": 0.0,
}


@dataclass(frozen=True)
class SimKnobs:
    """Every tunable of the simulation (pass as keyword arguments to `simulate_mission`)."""

    ideal: bool = False
    # flight
    target_depth_m: float = 500.0
    climb_depth_m: float = 3.0
    pitch_deg: float = 26.0
    speed_mps: float = 0.3  # horizontal speed through water
    inflection_s: float = 30.0  # taper at each end of a half-yo; an inflection lasts twice this
    dive_hours: tuple[float, float] = (2.0, 4.0)
    surface_minutes: tuple[float, float] = (10.0, 20.0)
    start_surface_minutes: tuple[float, float] = (6.0, 10.0)
    bottom_clearance_m: float = 30.0
    seafloor_m: tuple[float, float] = (800.0, 350.0)  # base, amplitude
    # instrument errors (all forced to zero by ideal=True)
    mag_var_deg: float = -14.0  # m_gps_mag_var; not an error, kept in ideal mode
    compass_bias_deg: float = 2.0
    compass_noise_deg: float = 0.5
    speed_scale_error: float = 0.05
    speed_noise: float = 0.01
    depth_noise_m: float = 0.05
    pitch_noise_deg: float = 0.3
    # steering (true motion, kept in ideal mode)
    steer_noise_deg: float = 4.0
    steer_tau_s: float = 60.0
    record_jitter_s: float = 0.3
    # GPS
    gps_interval_s: float = 60.0
    gps_acquire_s: tuple[float, float] = (20.0, 90.0)
    gps_noise_m: float = 1.5  # 1-sigma per axis per unit HDOP
    p_stale: float = 0.3
    stale_m: tuple[float, float] = (100.0, 500.0)
    p_outlier: float = 0.01
    outlier_m: tuple[float, float] = (2000.0, 20000.0)
    p_bad_status: float = 0.03
    p_sentinel: float = 0.1
    # environment
    current_scale: float = 1.0
    ideal_current: tuple[float, float] = (0.10, 0.05)  # (u east, v north) m/s in ideal mode
    wind_drift_mps: tuple[float, float] = (0.02, 0.08)
    # plan
    waypoints: tuple[tuple[float, float], ...] | None = None  # (lat, lon); default a box from the start
    box_km: float = 20.0
    waypoint_radius_m: float = 1000.0
    mission_days: float | None = 5.0
    mission_gap_s: tuple[float, float] = (60.0, 180.0)
    mission_name: str = "SIMDEEP.MI"
    first_mission_number: int = 1
    # science
    sci_record_s: float = 2.0
    sci_lag_s: float = 2.5
    # what dive detection without the glider's own state must survive (issue 11); applied in
    # ideal mode too, since a test asks for them explicitly
    log_x_dr_state: bool = True  # False: x_dr_state left out of the flight files (as many exports do)
    surface_depth_offset_m: float = 0.0  # each surface record's m_depth reads + U(0, this): 0.05 m in some, 2-3 m in others
    p_descent_fix: float = 0.0  # per dive: a good fix logged on an underwater record early in the descent
    descent_fix_s: tuple[float, float] = (2.0, 12.0)  # how far into the descent (s after the last surface record)


@dataclass
class Segment:
    name: str  # glider-YYYY-DDD-M-S
    eight3: str  # MMMMSSSS
    flight: SensorTable  # .dbd
    science: SensorTable  # .ebd
    mission: int = 0  # mission index within the deployment (0-based)
    number: int = 0  # segment number within its mission


@dataclass
class Mission:
    """A simulated deployment.

    truth: one row per flight record (all segments, in order): time (datetime64[ns, UTC]), lat, lon,
      north_m, east_m (pymap3d ENU from the start), depth_m, current_u_mps, current_v_mps.
    truth_currents: one row per dive: dive (0-based, = segment order), t_start (first underwater
      record), t_end (last underwater record), u_mps, v_mps = the step-weighted time mean of the
      truth current over the dive's underwater records (weights t_i - t_{i-1}), i.e. exactly
      (true displacement - displacement through water) / time over the underwater steps.
    aux: per flight record, truths the files do not carry: heading_true_rad, speed_true_mps
      (horizontal, through water), pitch_true_rad, underwater, dive (-1 at the surface),
      segment (index into `segments`), mission.
    params: effective parameters (knobs after `ideal`, mag_var_rad, compass_bias_rad, waypoints...).
    """

    segments: list[Segment]
    truth: pd.DataFrame
    truth_currents: pd.DataFrame
    aux: pd.DataFrame = field(default_factory=pd.DataFrame)
    params: dict = field(default_factory=dict)
    glider: str = ""


def _f32(x):
    return np.asarray(x, dtype=np.float64).astype(np.float32).astype(np.float64)


def _f32s(x) -> float:
    return float(np.float32(x))


def _wrap(a):
    return np.mod(a, TWO_PI)


def _parse_time(start) -> float:
    ts = pd.Timestamp(start)
    if ts.tzinfo is None:
        ts = ts.tz_localize("UTC")
    return ts.tz_convert("UTC").value / 1e9


def fileopen_time(t: float) -> str:
    """`Fri_Sep__9_15:36:04_2016` (ctime with spaces as underscores, day space-padded)."""
    d = datetime.fromtimestamp(t, tz=timezone.utc)
    return d.strftime("%a_%b_") + f"{d.day:2d}".replace(" ", "_") + d.strftime("_%H:%M:%S_%Y")


class _Chunk:
    """A run of consecutive flight records of one phase (dive or surface interval)."""

    def __init__(self, t: np.ndarray, seg: int, mission: int):
        n = len(t)
        self.t = t
        self.n = n
        nan = np.full(n, np.nan)
        self.core = {
            "seg": np.full(n, seg, np.int32), "mission": np.full(n, mission, np.int32),
            "dive": np.full(n, -1, np.int32), "under": np.zeros(n, bool), "wpt": np.zeros(n, np.int32),
            "depth": nan.copy(), "pitch": nan.copy(), "heading": nan.copy(), "speed": np.zeros(n),
            "cu": nan.copy(), "cv": nan.copy(), "e": nan.copy(), "n": nan.copy(),
        }
        self.s: dict[str, np.ndarray] = {}

    def col(self, name: str) -> np.ndarray:
        if name not in self.s:
            self.s[name] = np.full(self.n, np.nan)
        return self.s[name]


class _Sim:
    def __init__(self, days, rng, k: SimKnobs, glider, t0, lat0, lon0, record_s, seed=0):
        self.rng, self.k, self.glider, self.seed = rng, k, glider, seed
        # the issue-11 options draw from their own generators, so that a mission with them is the
        # default mission plus exactly that difference
        self.descent_rng = np.random.default_rng([seed, 12])
        self.t0, self.lat0, self.lon0, self.rs = t0, float(lat0), float(lon0), float(record_s)
        self.t_end = t0 + days * 86400.0
        ideal = k.ideal
        self.var = math.radians(k.mag_var_deg)
        self.bias = 0.0 if ideal else math.radians(k.compass_bias_deg)
        self.cnoise = 0.0 if ideal else math.radians(k.compass_noise_deg)
        self.scale = 0.0 if ideal else k.speed_scale_error
        self.snoise = 0.0 if ideal else k.speed_noise
        self.current = (CurrentField.constant(*k.ideal_current, t0=t0) if ideal
                        else CurrentField.random(rng, t0, k.current_scale))
        self.floor = Seafloor.random(rng, *k.seafloor_m)
        self.column = WaterColumn(t0=t0)
        # waypoints in the truth ENU frame (for the plan) as lat/lon
        if k.waypoints:
            self.wpt_ll = np.array(k.waypoints, dtype=float)
        else:
            b = k.box_km * 1000.0
            e = np.array([0.0, b, b, 0.0])
            n = np.array([b, b, 0.0, 0.0])
            la, lo = enu_to_geodetic(e, n, self.lat0, self.lon0)
            self.wpt_ll = np.column_stack([la, lo])
        self.wpt = 0
        # state
        self.t_last = t0
        self.e = self.n = 0.0
        self.heading = rng.uniform(0, TWO_PI)
        self.steer_state = 0.0
        self.x_lmc = self.y_lmc = np.nan
        self.wx = self.wy = 0.0
        self.origin = None
        self.origins: dict[int, tuple[float, float]] = {}
        self.wpt_lmc = None
        self.chunks: list[_Chunk] = []
        self.segs: list[dict] = []
        self.dives: list[dict] = []
        self.wind = (0.0, 0.0)
        self.wind_dir = rng.uniform(0, TWO_PI)

    # ---- helpers -------------------------------------------------------------------------
    def _times(self, t_stop: float, first: float | None = None) -> np.ndarray:
        """Record times after t_last (or starting exactly at `first`) up to t_stop."""
        j = self.k.record_jitter_s
        base = self.t_last if first is None else first
        span = max(t_stop - base, self.rs)
        n = int(span / self.rs * 1.2) + 8
        steps = self.rs + self.rng.uniform(-j, j, n)
        if first is not None:
            steps[0] = 0.0
        t = base + np.cumsum(steps)
        while t[-1] < t_stop:
            more = t[-1] + np.cumsum(self.rs + self.rng.uniform(-j, j, n))
            t = np.concatenate([t, more])
        keep = t <= t_stop
        keep[0] = True
        return t[keep]

    def _ar1(self, n: int, sigma: float, tau: float) -> np.ndarray:
        a = math.exp(-self.rs / tau)
        x = self.rng.standard_normal(n) * sigma * math.sqrt(1 - a * a)
        y, _ = lfilter([1.0], [1.0, -a], x, zi=[a * self.steer_state])
        self.steer_state = float(y[-1])
        return y

    def _advect(self, c: _Chunk, dt, vwe, vwn, depth, surface: bool):
        wind_e, wind_n = self.wind if surface else (0.0, 0.0)
        cu, cv = self.current(c.t, self.e, self.n, depth)
        e = self.e + np.cumsum((vwe + cu + wind_e) * dt)
        n = self.n + np.cumsum((vwn + cv + wind_n) * dt)
        cu, cv = self.current(c.t, e, n, depth)
        cu, cv = cu + wind_e, cv + wind_n
        e = self.e + np.cumsum((vwe + cu) * dt)
        n = self.n + np.cumsum((vwn + cv) * dt)
        c.core.update(cu=cu, cv=cv, e=e, n=n)
        self.e, self.n = float(e[-1]), float(n[-1])

    def _set_origin(self, lat: float, lon: float, mission: int):
        self.origin = (lat, lon)
        self.origins[mission] = (lat, lon)
        e, n = geodetic_to_enu(self.wpt_ll[:, 0], self.wpt_ll[:, 1], lat, lon)
        x, y = enu_to_lmc(e, n, self.var)
        self.wpt_lmc = np.column_stack([x, y])

    def _to_lmc(self, nmea_lat, nmea_lon):
        e, n = geodetic_to_enu(nmea_to_deg(nmea_lat), nmea_to_deg(nmea_lon), *self.origin)
        x, y = enu_to_lmc(e, n, self.var)
        return _f32(x), _f32(y)

    def _command_heading(self, x, y, wx, wy, speed) -> float:
        k = self.k
        for _ in range(len(self.wpt_lmc)):
            dx, dy = self.wpt_lmc[self.wpt, 0] - x, self.wpt_lmc[self.wpt, 1] - y
            if math.hypot(dx, dy) >= k.waypoint_radius_m:
                break
            self.wpt = (self.wpt + 1) % len(self.wpt_lmc)
        beta = math.atan2(dx, dy)
        wp = wx * math.cos(beta) - wy * math.sin(beta)
        return float(_wrap(beta - math.asin(max(-0.8, min(0.8, wp / max(speed, 1e-3))))))

    # ---- phases --------------------------------------------------------------------------
    def _plan_dive(self) -> dict:
        k, rng = self.k, self.rng
        u0 = k.speed_mps * (1 + 0.03 * rng.standard_normal())
        pitch0 = math.radians(k.pitch_deg + 0.5 * rng.standard_normal())
        w = u0 * math.tan(pitch0)
        tau = k.inflection_s
        floor = float(self.floor(self.e, self.n))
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
        start = self.t_last + np.concatenate([[0.0], np.cumsum(dur)[:-1]])
        t_surf = self.t_last + dur.sum()
        surf = rng.uniform(*k.surface_minutes) * 60.0
        return dict(u0=u0, pitch0=pitch0, w=w, tau=tau, z0=z0, z1=z1, dur=dur, start=start,
                    t_surf=t_surf, surf=surf)

    def _dive(self, p: dict, seg: int, mission: int) -> np.ndarray:
        """Fly one dive; return the record times of the surface interval that follows."""
        k, rng = self.k, self.rng
        t_all = self._times(p["t_surf"] + p["surf"])
        td, ts = t_all[t_all < p["t_surf"]], t_all[t_all >= p["t_surf"]]
        if len(ts) < 3:  # always leave a surface interval
            ts = np.concatenate([ts, (ts[-1] if len(ts) else p["t_surf"]) + self.rs * np.arange(1, 4)])
        c = _Chunk(td, seg, mission)
        n = c.n
        dive_no = len(self.dives)
        dt = np.diff(np.concatenate([[self.t_last], td]))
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
        steer = self._ar1(n, math.radians(k.steer_noise_deg), k.steer_tau_s)
        meas = rng.standard_normal(n) * self.cnoise
        snoise = rng.standard_normal(n) * self.snoise
        bounds = np.searchsorted(td, p["start"])
        bounds = np.append(bounds, n)
        heading = np.empty(n)
        cols = {nm: c.col(nm) for nm in ("c_heading", "m_heading", "m_speed", "m_vx_lmc", "m_vy_lmc",
                                         "m_x_lmc", "m_y_lmc")}
        x_prev, y_prev, wx, wy = self.x_lmc, self.y_lmc, self.wx, self.wy
        wpt = c.core["wpt"]
        for h in range(len(p["start"])):
            i0, i1 = int(bounds[h]), int(bounds[h + 1])
            if i0 >= i1:
                continue
            cmd = _f32s(self._command_heading(x_prev, y_prev, wx, wy, p["u0"]))
            cols["c_heading"][i0] = cmd
            wpt[i0:i1] = self.wpt
            th = cmd - self.var - self.bias + steer[i0:i1]
            heading[i0:i1] = _wrap(th)
            mh = _f32(_wrap(th + self.var + self.bias + meas[i0:i1]))
            ms = _f32(speed[i0:i1] * (1 + self.scale) * (1 + snoise[i0:i1]))
            vx = _f32(ms * np.sin(mh) + wx)
            vy = _f32(ms * np.cos(mh) + wy)
            x = x_prev + np.cumsum(vx * dt[i0:i1])
            y = y_prev + np.cumsum(vy * dt[i0:i1])
            cols["m_heading"][i0:i1], cols["m_speed"][i0:i1] = mh, ms
            cols["m_vx_lmc"][i0:i1], cols["m_vy_lmc"][i0:i1] = vx, vy
            cols["m_x_lmc"][i0:i1], cols["m_y_lmc"][i0:i1] = _f32(x), _f32(y)
            x_prev, y_prev = float(x[-1]), float(y[-1])
        c.col("x_dr_state")[:] = 1
        c.core.update(dive=np.full(n, dive_no, np.int32), under=np.ones(n, bool), depth=depth,
                      pitch=pitch, heading=heading, speed=speed)
        self._advect(c, dt, speed * np.sin(heading), speed * np.cos(heading), depth, surface=False)
        if k.p_descent_fix > 0:
            self._descent_fix(c, td[0] - dt[0])
        self.heading = float(heading[-1])
        w = dt / dt.sum()
        self.dives.append(dict(dive=dive_no, t_start=td[0], t_end=td[-1],
                               u_mps=float(np.sum(c.core["cu"] * w)), v_mps=float(np.sum(c.core["cv"] * w)),
                               t_first=td[0], surf_x=_f32s(cols["m_x_lmc"][-1]), surf_y=_f32s(cols["m_y_lmc"][-1])))
        self.chunks.append(c)
        self.t_last = float(td[-1])
        return ts

    def _descent_fix(self, c: _Chunk, t_left: float):
        """With probability p_descent_fix, a good fix logged on an underwater record
        `descent_fix_s` after the last surface record (t_left): the antenna is still out for a
        few seconds of the descent. The firmware restarts its DR there (m_x_lmc = m_gps_x_lmc,
        as on osu684); the glider steered from its DR before the restart (metres apart)."""
        k, r = self.k, self.descent_rng
        if r.uniform() >= k.p_descent_fix or self.origin is None:
            return
        i = min(int(np.searchsorted(c.t, t_left + r.uniform(*k.descent_fix_s))), c.n - 1)
        hdop = 0.9 if k.ideal else float(r.uniform(0.7, 2.2))
        noise = (0.0, 0.0) if k.ideal else tuple(r.standard_normal(2) * hdop * k.gps_noise_m)
        lat, lon = enu_to_geodetic(c.core["e"][i] + noise[0], c.core["n"][i] + noise[1], self.lat0, self.lon0)
        glat, glon = deg_to_nmea(lat), deg_to_nmea(lon)
        if not k.ideal:
            glat, glon = quantize_nmea(glat), quantize_nmea(glon)
        for nm, v in (("m_gps_lat", glat), ("m_gps_lon", glon), ("m_gps_status", 0.0), ("m_gps_uncertainty", _f32s(hdop)),
                      ("m_gps_num_satellites", 9.0), ("m_gps_mag_var", _f32s(self.var))):
            c.col(nm)[i] = v
        gx, gy = self._to_lmc(glat, glon)
        c.col("m_gps_x_lmc")[i], c.col("m_gps_y_lmc")[i] = float(gx), float(gy)
        for nm, g in (("m_x_lmc", float(gx)), ("m_y_lmc", float(gy))):
            x = c.col(nm)
            x[i:] = _f32(x[i:] + (g - x[i]))

    def _surface(self, ts: np.ndarray, seg: int, mission: int, kind: str):
        """A surface interval: drift, GPS, the glider's fix bookkeeping. kind: 'start' | 'dive'."""
        k, rng, ideal = self.k, self.rng, self.k.ideal
        c = _Chunk(ts, seg, mission)
        n = c.n
        dt = np.diff(np.concatenate([[self.t_last], ts]))
        depth = np.clip(np.abs(0.2 + 0.12 * rng.standard_normal(n)), 0.0, 0.7)
        heading = _wrap(self.heading + np.cumsum(rng.standard_normal(n) * math.radians(4.0)))
        pitch = -0.1 + 0.03 * rng.standard_normal(n)
        if ideal:
            self.wind = (0.0, 0.0)
        else:
            self.wind_dir += rng.normal(0, 0.5)
            d = self.wind_dir + rng.normal(0, 0.5)
            m = rng.uniform(*k.wind_drift_mps)
            self.wind = (m * math.sin(d), m * math.cos(d))
        meas = rng.standard_normal(n) * self.cnoise
        c.col("m_heading")[:] = _f32(_wrap(heading + self.var + self.bias + meas))
        c.core.update(depth=depth, pitch=pitch, heading=heading, wpt=np.full(n, self.wpt, np.int32))
        zeros = np.zeros(n)
        self._advect(c, dt, zeros, zeros, np.zeros(n), surface=True)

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
        lat, lon = enu_to_geodetic(c.core["e"][fi] + de, c.core["n"][fi] + dn, self.lat0, self.lon0)
        glat, glon = deg_to_nmea(lat), deg_to_nmea(lon)
        if not ideal:
            glat, glon = quantize_nmea(glat), quantize_nmea(glon)
        glat[zero_zero] = 0.0
        glon[zero_zero] = 0.0
        status = np.where(kinds == 3, 1, 0)
        c.col("m_gps_lat")[fi] = glat
        c.col("m_gps_lon")[fi] = glon
        c.col("m_gps_status")[fi] = status
        c.col("m_gps_uncertainty")[fi] = _f32(hdop)
        c.col("m_gps_num_satellites")[fi] = np.clip(np.round(11 - 2.5 * hdop + rng.normal(0, 1, m)), 3, 12)
        c.col("m_gps_mag_var")[fi] = _f32s(self.var)
        # acquisition status before the first fix; the sentinel
        st = c.col("m_gps_status")
        pre = np.arange(0, fi[0])
        st[pre] = np.where(pre < fi[0] / 2, 2, 1)
        first_ever = len(self.chunks) == 0
        if not ideal and (first_ever or rng.uniform() < k.p_sentinel):
            c.col("m_gps_lat")[0] = c.col("m_gps_lon")[0] = NMEA_SENTINEL
            st[0] = 69

        acc = fi[kinds <= 1]
        state = c.col("x_dr_state")
        if kind == "start":
            state[:] = 0
            if len(acc):
                f0 = acc[0]
                self._set_origin(float(nmea_to_deg(c.col("m_gps_lat")[f0])),
                                 float(nmea_to_deg(c.col("m_gps_lon")[f0])), mission)
                state[f0:] = 4
            for nm in _DR_RESET:
                c.col(nm)[0] = _DR_RESET[nm]
            c.col("m_water_vx")[0] = c.col("m_water_vy")[0] = 0.0
            self.wx = self.wy = 0.0
        if self.origin is not None and len(acc):
            gx, gy = self._to_lmc(c.col("m_gps_lat")[acc], c.col("m_gps_lon")[acc])
            for nm, v in (("m_gps_x_lmc", gx), ("m_gps_y_lmc", gy), ("m_x_lmc", gx), ("m_y_lmc", gy)):
                c.col(nm)[acc] = v
            c.col("m_lat")[acc] = c.col("m_gps_lat")[acc]
            c.col("m_lon")[acc] = c.col("m_gps_lon")[acc]
            self.x_lmc, self.y_lmc = float(gx[-1]), float(gy[-1])
        if kind == "dive":
            dv = self.dives[-1]
            dr_time = _f32s(ts[0] - dv["t_first"])
            sx, sy = dv["surf_x"], dv["surf_y"]
            state[:] = 2
            c.col("m_dr_time")[0] = dr_time
            c.col("m_dr_surf_x_lmc")[0] = sx
            c.col("m_dr_surf_y_lmc")[0] = sy
            wx0, wy0 = self.wx, self.wy
            if len(acc):
                f = acc[0]
                fx, fy = c.col("m_gps_x_lmc")[f], c.col("m_gps_y_lmc")[f]
                fix_time = _f32s(ts[f] - ts[0])
                ix, iy = _f32s(fx - sx), _f32s(fy - sy)
                state[f:] = 3
                for nm, v in (("m_gps_fix_x_lmc", fx), ("m_gps_fix_y_lmc", fy), ("m_dr_fix_time", fix_time),
                              ("m_dr_x_ini_err", ix), ("m_dr_y_ini_err", iy)):
                    c.col(nm)[f] = v
                self.wx, self.wy = _f32s(wx0 + ix / dr_time), _f32s(wy0 + iy / dr_time)
                c.col("m_water_vx")[f], c.col("m_water_vy")[f] = self.wx, self.wy
                if len(acc) > 1:
                    g = acc[1]
                    px, py = c.col("m_gps_x_lmc")[g], c.col("m_gps_y_lmc")[g]
                    post_time = _f32s(ts[g] - ts[f])
                    ddx, ddy = _f32s(px - fx), _f32s(py - fy)
                    tax, tay = _f32s(-ddx * fix_time / post_time), _f32s(-ddy * fix_time / post_time)
                    ax, ay = _f32s(ix + tax), _f32s(iy + tay)
                    state[g:] = 4
                    for nm, v in (("m_gps_postfix_x_lmc", px), ("m_gps_postfix_y_lmc", py),
                                  ("m_dr_postfix_time", post_time), ("m_dr_x_postfix_drift", ddx),
                                  ("m_dr_y_postfix_drift", ddy), ("m_dr_x_ta_postfix_drift", tax),
                                  ("m_dr_y_ta_postfix_drift", tay), ("m_dr_x_actual_err", ax),
                                  ("m_dr_y_actual_err", ay)):
                        c.col(nm)[g] = v
                    self.wx, self.wy = _f32s(wx0 + ax / dr_time), _f32s(wy0 + ay / dr_time)
                    c.col("m_water_vx")[g], c.col("m_water_vy")[g] = self.wx, self.wy
                    if g + 1 < n:
                        for nm, v in _DR_RESET.items():
                            c.col(nm)[g + 1] = v
            else:
                self.x_lmc, self.y_lmc = sx, sy
        self.heading = float(heading[-1])
        self.chunks.append(c)
        self.t_last = float(ts[-1])

    # ---- the deployment --------------------------------------------------------------------
    def run(self) -> Mission:
        k, rng = self.k, self.rng
        mission_idx = 0
        mission_number = k.first_mission_number
        day_counts: dict[tuple[int, int], int] = {}
        done = False
        first = self.t0
        while not done:
            t_m = first
            dday = datetime.fromtimestamp(t_m, tz=timezone.utc)
            key = (dday.year, dday.timetuple().tm_yday)
            m_of_day = day_counts.get(key, 0)
            day_counts[key] = m_of_day + 1
            seg_no = 0
            seg = self._new_segment(mission_idx, mission_number, key, m_of_day, seg_no)
            ts = self._times(t_m + rng.uniform(*k.start_surface_minutes) * 60.0, first=t_m)
            self._surface(ts, seg, mission_idx, "start")
            while True:
                p = self._plan_dive()
                if self.dives and p["t_surf"] + p["surf"] > self.t_end:
                    done = True
                    break
                if seg_no > 0:
                    seg = self._new_segment(mission_idx, mission_number, key, m_of_day, seg_no)
                ts = self._dive(p, seg, mission_idx)
                self._surface(ts, seg, mission_idx, "dive")
                seg_no += 1
                if k.mission_days and self.t_last - t_m >= k.mission_days * 86400.0:
                    break
            if not done:
                mission_idx += 1
                mission_number += 1
                first = self.t_last + rng.uniform(*k.mission_gap_s)
        return self._assemble()

    def _new_segment(self, mission_idx, mission_number, key, m_of_day, seg_no) -> int:
        year, yday = key
        self.segs.append(dict(mission=mission_idx, number=seg_no,
                              name=f"{self.glider}-{year:04d}-{yday:03d}-{m_of_day}-{seg_no}",
                              eight3=f"{mission_number:04d}{seg_no:04d}"))
        return len(self.segs) - 1

    # ---- tables ------------------------------------------------------------------------------
    def _assemble(self) -> Mission:
        k, rng, ideal = self.k, self.rng, self.k.ideal
        chunks = self.chunks
        t = np.concatenate([c.t for c in chunks])
        N = len(t)
        core = {}
        for key in list(chunks[0].core):
            core[key] = np.concatenate([c.core.pop(key) for c in chunks])
        cols: dict[str, np.ndarray] = {}
        for s in FLIGHT_SENSORS:  # popping as we go keeps the peak memory near one copy
            parts = [c.s.pop(s.name) if s.name in c.s else np.full(c.n, np.nan) for c in chunks]
            cols[s.name] = np.concatenate(parts)
        self.chunks = []
        under = core["under"]
        depth = core["depth"]
        cols["m_present_time"] = t
        mdepth = depth if ideal else np.clip(depth + k.depth_noise_m * rng.standard_normal(N), 0.0, None)
        if k.surface_depth_offset_m > 0:  # own generator: the other draws stay those of the default run
            off_rng = np.random.default_rng([self.seed, 11])
            mdepth = mdepth + np.where(under, 0.0, off_rng.uniform(0.0, k.surface_depth_offset_m, N))
        cols["m_depth"] = _f32(mdepth)
        cols["m_depth_rate"] = _f32(np.gradient(cols["m_depth"], t))
        pn = 0.0 if ideal else math.radians(k.pitch_noise_deg)
        cols["m_pitch"] = _f32(core["pitch"] + pn * rng.standard_normal(N))
        cols["m_roll"] = _f32(np.where(under, math.radians(1.5), math.radians(6.0)) * rng.standard_normal(N))
        cols["m_battpos"] = _f32(np.where(under, -0.9 * core["pitch"], 0.2) + 0.01 * rng.standard_normal(N))
        # buoyancy engine: -260 cc diving, +260 climbing, +430 at the surface; pumps through inflections
        frac = np.sqrt(np.clip(np.abs(core["pitch"]) / math.radians(k.pitch_deg), 0.0, 1.0))
        oil = np.where(under, 260.0 * np.sign(core["pitch"]) * frac, 430.0)
        cols["m_de_oil_vol"] = _f32(oil + 2.0 * rng.standard_normal(N))
        idx = np.arange(N)
        days = (t - self.t0) / 86400.0
        cols["m_battery"] = np.where(idx % 10 == 0, _f32(15.2 - 0.03 * days + 0.03 * rng.standard_normal(N)), np.nan)
        cols["m_vacuum"] = np.where(idx % 10 == 5, _f32(7.0 + 0.4 * depth / 1000.0 + 0.02 * rng.standard_normal(N)), np.nan)
        floor = self.floor(core["e"], core["n"])
        alt = floor - depth
        # altimeter: pings every other record below 20 m; the bottom answers within 100 m, and
        # (not in ideal mode) 1 % of pings out of range return a false echo
        ping = under & (depth > 20.0) & (idx % 2 == 0)
        echo = (alt < 100.0) & (rng.uniform(size=N) > 0.1)
        false_echo = ~echo & (rng.uniform(size=N) < (0.0 if ideal else 0.01))
        seen = ping & (echo | false_echo)
        malt = np.where(false_echo, rng.uniform(5.0, 95.0, N), alt + (0.0 if ideal else 0.3) * rng.standard_normal(N))
        cols["m_altitude"] = np.where(seen, _f32(malt), np.nan)
        cols["m_water_depth"] = np.where(seen, _f32(cols["m_depth"] + cols["m_altitude"]), np.nan)
        # m_avg_speed: an hour-long running mean of m_speed over underwater records
        ms = cols["m_speed"]
        avg = np.full(N, np.nan)
        uw = np.flatnonzero(under)
        if len(uw):
            a = math.exp(-self.rs / 3600.0)
            avg[uw] = lfilter([1 - a], [1, -a], ms[uw], zi=[0.0])[0]
        cols["m_avg_speed"] = _f32(avg)
        # waypoint: logged when it changes and at the first record of each segment
        wpt = core["wpt"]
        seg = core["seg"]
        log_w = np.ones(N, bool)
        log_w[1:] = (wpt[1:] != wpt[:-1]) | (seg[1:] != seg[:-1])
        cols["c_wpt_lat"] = np.where(log_w, deg_to_nmea(self.wpt_ll[wpt, 0]), np.nan)
        cols["c_wpt_lon"] = np.where(log_w, deg_to_nmea(self.wpt_ll[wpt, 1]), np.nan)
        # the glider's own position underwater, from LMC (per mission: each has its own origin)
        self._fill_mlat(cols, core, under)
        for s in FLIGHT_SENSORS:
            if s.size == 4:
                cols[s.name] = _f32(cols[s.name])
            elif s.size in (1, 2):
                cols[s.name] = np.round(cols[s.name])

        # truth
        lat, lon = enu_to_geodetic(core["e"], core["n"], self.lat0, self.lon0)
        east, north = geodetic_to_enu(lat, lon, self.lat0, self.lon0)
        time = pd.to_datetime(np.round(t * 1e9).astype("int64"), utc=True)
        truth = pd.DataFrame({
            "time": time, "lat": lat, "lon": lon, "north_m": north, "east_m": east, "depth_m": depth,
            "current_u_mps": core["cu"], "current_v_mps": core["cv"],
        })
        dv = pd.DataFrame(self.dives)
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

        segments = self._split(cols, t, core, depth)
        params = asdict(k)
        params.update(mag_var_rad=self.var, compass_bias_rad=self.bias, speed_scale=1.0 + self.scale,
                      start_lat=self.lat0, start_lon=self.lon0, record_s=self.rs,
                      waypoints_latlon=[tuple(map(float, w)) for w in self.wpt_ll],
                      current=asdict(self.current))
        return Mission(segments=segments, truth=truth, truth_currents=truth_currents, aux=aux,
                       params=params, glider=self.glider)

    def _fill_mlat(self, cols, core, under):
        """m_lat/m_lon underwater: the glider's LMC position converted about its mission's origin."""
        mlat, mlon = cols["m_lat"], cols["m_lon"]
        x, y = cols["m_x_lmc"], cols["m_y_lmc"]
        for mi, origin in self.origins.items():
            sel = under & (core["mission"] == mi) & np.isfinite(x)
            if not sel.any():
                continue
            e, n = lmc_to_enu(x[sel], y[sel], self.var)
            la, lo = enu_to_geodetic(e, n, *origin)
            mlat[sel], mlon[sel] = deg_to_nmea(la), deg_to_nmea(lo)

    def _split(self, cols, t, core, depth) -> list[Segment]:
        k, rng = self.k, self.rng
        seg = core["seg"]
        bounds = np.flatnonzero(np.diff(seg)) + 1
        starts = np.concatenate([[0], bounds])
        ends = np.concatenate([bounds, [len(t)]])
        # science: one clock for the deployment, dropped in the gaps between missions
        tau = self._times_sci(t[0], t[-1])
        near = np.searchsorted(t, tau)
        gap = np.minimum(np.abs(tau - t[np.clip(near, 0, len(t) - 1)]),
                         np.abs(tau - t[np.clip(near - 1, 0, len(t) - 1)]))
        tau = tau[gap < 3 * self.rs]
        zs = np.interp(tau, t, depth)
        temp, sal, cond, oxy = self.column(zs, tau)
        wet = zs > 0.5
        ideal = k.ideal
        def noisy(v, sd):
            return v if ideal else v + sd * rng.standard_normal(len(v))
        sci = {
            "sci_m_present_time": tau - k.sci_lag_s,
            "sci_water_pressure": np.where(wet, _f32(noisy(zs / 0.9929 / 10.0, 2e-4)), np.nan),
            "sci_water_temp": np.where(wet, _f32(noisy(temp, 2e-3)), np.nan),
            "sci_water_cond": np.where(wet, _f32(noisy(cond, 2e-4)), np.nan),
            "sci_oxy4_oxygen": np.where(wet & (np.arange(len(tau)) % 2 == 0), _f32(noisy(oxy, 0.5)), np.nan),
        }
        sseg = np.clip(np.searchsorted(t[starts], tau, side="right") - 1, 0, len(starts) - 1)
        sb = np.searchsorted(sseg, np.arange(len(starts) + 1))
        flight_sensors = [s for s in FLIGHT_SENSORS if k.log_x_dr_state or s.name != "x_dr_state"]
        out = []
        for i, (a, b) in enumerate(zip(starts, ends)):
            meta = self.segs[int(seg[a])]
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

    def _times_sci(self, t_a: float, t_b: float) -> np.ndarray:
        r = self.k.sci_record_s
        n = int((t_b - t_a) / r * 1.1) + 8
        tau = t_a + 0.7 + np.cumsum(r + self.rng.uniform(-0.15, 0.15, n))
        while tau[-1] < t_b:
            tau = np.concatenate([tau, tau[-1] + np.cumsum(r + self.rng.uniform(-0.15, 0.15, n))])
        return tau[tau <= t_b]


def simulate_mission(days: float, seed: int, *, glider: str = "sim_unit_01", start="2025-05-01T00:00:00Z",
                     start_lat: float = 36.70, start_lon: float = -122.40, record_s: float = 4.0,
                     **knobs) -> Mission:
    """Simulate `days` of a Slocum deployment, deterministic for `seed` (numpy Generator).

    Knobs: the fields of `SimKnobs` (unknown names raise TypeError); `ideal=True` turns all
    errors off. The default start is off Monterey Bay; the sea floor undulates between ~450 and ~1150 m.
    """
    if days <= 0:
        raise ValueError("days must be positive")
    k = SimKnobs(**knobs)
    rng = np.random.default_rng(seed)
    sim = _Sim(float(days), rng, k, glider, _parse_time(start), start_lat, start_lon, record_s, seed)
    return sim.run()
