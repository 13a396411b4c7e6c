"""What the simulator's modules share: its knobs, the sensor lists it logs, the shapes it returns
(`Mission`, `Segment`) and the run of records (`Chunk`) each phase fills."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np
import pandas as pd

from gliderlog.simulate.tables import Sensor, SensorTable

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
    ("m_present_secs_into_mission", "sec", 4),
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

DR_RESET = {  # what the firmware writes one record after the post-fix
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
    mission_clock_drift: float = 0.0  # m_present_time runs this fraction faster than m_present_secs_into_mission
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


def f32(x):
    return np.asarray(x, dtype=np.float64).astype(np.float32).astype(np.float64)


def f32s(x) -> float:
    return float(np.float32(x))


def wrap(a):
    return np.mod(a, TWO_PI)


def parse_time(start) -> float:
    ts = pd.Timestamp(start)
    if ts.tzinfo is None:
        ts = ts.tz_localize("UTC")
    return ts.tz_convert("UTC").value / 1e9


def fileopen_time(t: float) -> str:
    """`Fri_Sep__9_15:36:04_2016` (ctime with spaces as underscores, day space-padded)."""
    d = datetime.fromtimestamp(t, tz=timezone.utc)
    return d.strftime("%a_%b_") + f"{d.day:2d}".replace(" ", "_") + d.strftime("_%H:%M:%S_%Y")


class Chunk:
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
            "cu": nan.copy(), "cv": nan.copy(), "e": nan.copy(), "n": nan.copy(), "lat": nan.copy(), "lon": nan.copy(),
        }
        self.s: dict[str, np.ndarray] = {}

    def col(self, name: str) -> np.ndarray:
        if name not in self.s:
            self.s[name] = np.full(self.n, np.nan)
        return self.s[name]


def record_times(sim, t_stop: float, first: float | None = None) -> np.ndarray:
    """Flight record times after sim.t_last (or starting exactly at `first`) up to t_stop: every
    `record_s` give or take `record_jitter_s`."""
    j = sim.k.record_jitter_s
    base = sim.t_last if first is None else first
    span = max(t_stop - base, sim.rs)
    n = int(span / sim.rs * 1.2) + 8
    steps = sim.rs + sim.rng.uniform(-j, j, n)
    if first is not None:
        steps[0] = 0.0
    t = base + np.cumsum(steps)
    while t[-1] < t_stop:
        more = t[-1] + np.cumsum(sim.rs + sim.rng.uniform(-j, j, n))
        t = np.concatenate([t, more])
    keep = t <= t_stop
    keep[0] = True
    return t[keep]


def mission_clock_s(sim, t) -> np.ndarray:
    """m_present_secs_into_mission at flight-clock times t, as logged (float32): seconds since the
    current mission's first record, running `mission_clock_drift` slower than m_present_time (on
    osu684 m_present_time runs ~6e-4 fast; default 0). The firmware times its DR and m_dr_* by it."""
    return f32((np.asarray(t, float) - sim.t_mission) / (1.0 + sim.k.mission_clock_drift))
