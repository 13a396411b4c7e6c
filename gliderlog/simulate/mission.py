"""Mission physics of `gliderlog simulate`: a synthetic Slocum deployment and its ground truth.

`simulate_mission(days, seed)` flies a glider through a synthetic ocean (`ocean.py`) and returns
what its two computers would have logged, one `Segment` (flight `.dbd` + science `.ebd` table) per
dive, plus the truth the files do not carry. It is a pure function of its arguments.

A deployment is a run of missions (a new one every `mission_days`, after a short gap at the
surface). A mission's segment 0 opens with the mission-start surface interval; every segment is one
dive (several yos) followed by its surface interval. Long names `glider-YYYY-DDD-M-S` use the
mission's start day and its number within that day; 8.3 names `MMMMSSSS` a running mission counter.
This module keeps the state and the order of events; each concern has its module:

* `flight.py`: the dive plan, the sawtooth, steering, compass and speed sensors underwater;
* `surface.py`: surface drift and the GPS (noise, stale first fixes, outliers, sentinels);
* `bookkeeping.py`: the glider's own navigation (LMC, DR, x_dr_state, m_dr_*, m_water_v*);
* `truth.py`: how the glider really moves, and the truth tables;
* `logs.py`: the remaining sensors and the cut into segment files, with the science logs;
* `model.py`: the knobs, sensor lists and returned shapes.

`ideal=True` removes every error (GPS noise/quantisation/stale/outliers/bad status/sentinels,
compass bias and noise, speed-scale error and noise, depth and pitch noise, wind drift) and makes
the current a constant uniform `ideal_current`; magnetic variation, steering wander and record
jitter remain (they are facts, not errors).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from datetime import datetime, timezone

import numpy as np

from gliderlog.simulate.flight import fly_dive, plan_dive
from gliderlog.simulate.gps import enu_to_geodetic
from gliderlog.simulate.logs import flight_columns, split_segments
from gliderlog.simulate.model import (  # noqa: F401 (FLIGHT_SENSORS... are this module's public API)
    FLIGHT_SENSORS,
    SCIENCE_SENSORS,
    TWO_PI,
    Chunk,
    Mission,
    Segment,
    SimKnobs,
    fileopen_time,
    parse_time,
    record_times,
)
from gliderlog.simulate.ocean import CurrentField, Seafloor, WaterColumn
from gliderlog.simulate.surface import surface_interval
from gliderlog.simulate.truth import truth_tables

__all__ = ["FLIGHT_SENSORS", "SCIENCE_SENSORS", "Mission", "Segment", "SimKnobs", "simulate_mission"]


class _Sim:
    """The state of one simulated deployment while it is flown (the phase modules read and advance it)."""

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
        self.e = self.n = 0.0  # the truth's position: ENU about the start (for the ocean's fields)
        self.lat, self.lon = self.lat0, self.lon0  # ... and on the ellipsoid (what it integrates)
        self.v_last = (0.0, 0.0)  # the last record's true velocity, held over the cycle after it
        self.t_mission = t0  # the current mission's first record: m_present_secs_into_mission = 0
        self.mission_starts: list[float] = []
        self.heading = rng.uniform(0, TWO_PI)
        self.steer_state = 0.0
        self.x_lmc = self.y_lmc = np.nan
        self.wx = self.wy = 0.0
        self.origin = None
        self.origins: dict[int, tuple[float, float]] = {}
        self.wpt_lmc = None
        self.chunks: list[Chunk] = []
        self.segs: list[dict] = []
        self.dives: list[dict] = []
        self.wind = (0.0, 0.0)
        self.wind_dir = rng.uniform(0, TWO_PI)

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
            self.t_mission = t_m
            self.mission_starts.append(t_m)
            dday = datetime.fromtimestamp(t_m, tz=timezone.utc)
            key = (dday.year, dday.timetuple().tm_yday)
            m_of_day = day_counts.get(key, 0)
            day_counts[key] = m_of_day + 1
            seg_no = 0
            seg = self._new_segment(mission_idx, mission_number, key, m_of_day, seg_no)
            ts = record_times(self, t_m + rng.uniform(*k.start_surface_minutes) * 60.0, first=t_m)
            surface_interval(self, ts, seg, mission_idx, "start")
            while True:
                p = plan_dive(self)
                if self.dives and p["t_surf"] + p["surf"] > self.t_end:
                    done = True
                    break
                if seg_no > 0:
                    seg = self._new_segment(mission_idx, mission_number, key, m_of_day, seg_no)
                ts = fly_dive(self, p, seg, mission_idx)
                surface_interval(self, ts, seg, mission_idx, "dive")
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

    def _assemble(self) -> Mission:
        t, core, cols = flight_columns(self)
        truth, truth_currents, aux = truth_tables(self, t, core)
        segments = split_segments(self, cols, t, core, core["depth"])
        params = asdict(self.k)
        params.update(mag_var_rad=self.var, compass_bias_rad=self.bias, speed_scale=1.0 + self.scale,
                      start_lat=self.lat0, start_lon=self.lon0, record_s=self.rs,
                      waypoints_latlon=[tuple(map(float, w)) for w in self.wpt_ll],
                      current=asdict(self.current))
        return Mission(segments=segments, truth=truth, truth_currents=truth_currents, aux=aux,
                       params=params, glider=self.glider)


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
    sim = _Sim(float(days), rng, k, glider, parse_time(start), start_lat, start_lon, record_s, seed)
    return sim.run()
