"""The stages of `navigate` around the method, each a function returning a small dataclass.

Before the method: records -> `Phases` (`find_phases`) -> checked `Fixes` (`check_fixes`) ->
`DeadReckoning` (`dead_reckon`). After it (`methods.Correction`): its pos_err_m widened by the
current's depth structure (`with_depth_structure`), positions in the deployment frame and the
distance along them (`place_track` -> `Track`), then the per-dive currents (`estimate_currents` ->
`Currents`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from gliderlog.nav.arrays import ffill
from gliderlog.nav.currents import dive_currents, glider_current_in_use, glider_currents, running_field
from gliderlog.nav.deadreckon import (
    cumulative_displacement_m,
    dive_step_bounds,
    moving_steps,
    speed_from_m_speed,
    speed_from_pitch,
    true_heading_rad,
    underwater_time_s,
    water_velocity_mps,
)
from gliderlog.nav.declination import declination_deg
from gliderlog.nav.depth_structure import depth_structure_sigma_m
from gliderlog.nav.dives import Phases, detect_phases, fix_nav_record, fix_surfacing
from gliderlog.nav.fixes import extract_fixes
from gliderlog.nav.records import FlightRecords

if TYPE_CHECKING:
    from gliderlog.nav.methods.base import Correction
    from gliderlog.nav.navigate import NavParams

__all__ = ["Fixes", "DeadReckoning", "Track", "Currents", "logged", "dr_state", "find_phases", "check_fixes",
           "dead_reckon", "with_depth_structure", "place_track", "estimate_currents"]


def logged(records: FlightRecords, name: str) -> np.ndarray | None:
    """A sensor, or None when the deployment never logged it (`records.get` would give NaN)."""
    return records.get(name) if records.has(name) else None


def dr_state(records: FlightRecords, params: NavParams) -> np.ndarray | None:
    """x_dr_state where logged and trusted (`use_x_dr_state`), else None."""
    return logged(records, "x_dr_state") if params.use_x_dr_state else None


def find_phases(records: FlightRecords, params: NavParams) -> Phases:
    t = np.asarray(records.time_s, "float64")
    fix_record = np.isfinite(records.get("m_gps_lat")) | np.isfinite(records.get("m_gps_lon"))
    return detect_phases(t, records.get("m_depth"), x_dr_state=dr_state(records, params),
                         state_carried=records.carried("x_dr_state"), fix_record=fix_record,
                         surface_depth_m=params.surface_depth_m, min_dive_depth_m=params.min_dive_depth_m,
                         min_surface_s=params.min_surface_s)


@dataclass(frozen=True)
class Fixes:
    """Every GPS fix with its QC verdict (`table`: fixes.parquet), the record navigation places
    each at (`record`; a fix logged late, in the descent, counts as taken when the glider left the
    surface) and the deployment frame's origin (the first valid fix; None without one)."""

    table: pd.DataFrame
    record: np.ndarray
    origin: tuple[float, float] | None
    warnings: list[str] = field(default_factory=list)

    @property
    def valid(self) -> np.ndarray:
        return self.table.valid.to_numpy(bool)


def check_fixes(records: FlightRecords, phases: Phases, params: NavParams) -> Fixes:
    t = np.asarray(records.time_s, "float64")
    table, frec = extract_fixes(
        t, records.get("m_gps_lat"), records.get("m_gps_lon"), status=logged(records, "m_gps_status"),
        hdop=logged(records, "m_gps_uncertainty"), accuracy_m=logged(records, "gps_accuracy_m"),
        surfacing=fix_surfacing(phases, t, params.fix_latency_s), underwater=phases.underwater,
        accuracy_max_m=params.accuracy_max_m, hdop_max=params.hdop_max, max_speed_mps=params.max_speed_mps,
        neighbours=params.qc_neighbours, uere_m=params.uere_m)
    origin = table.attrs.get("origin")
    warnings = ["no valid GPS fix: positions unknown"] if origin is None else []
    return Fixes(table, fix_nav_record(phases, frec, table.surfacing.to_numpy()), origin, warnings)


@dataclass(frozen=True)
class DeadReckoning:
    """True-heading dead reckoning. Per record, for the step (t_{i-1}, t_i] that ends at it
    (`deadreckon.moving_steps`): moving (the glider swims), ve/vn_mps (through water, 0 where
    unknown), heading_mag_rad (the compass reading, for the smoother's deviation); cumulative
    `cum_east_north_m` and `cum_moving_s` when asked for (a current c moves the glider c x a
    difference; only the anchor methods read them, so they are not three more arrays per record
    held while the smoother runs). Per dive: blind (too much of it without a known speed and
    heading: no current, no corrected track). declination_deg: per record, what turned headings
    where the deployment never logged m_gps_mag_var (`declination`; else 0, unused)."""

    time_s: np.ndarray
    moving: np.ndarray
    ve_mps: np.ndarray
    vn_mps: np.ndarray
    heading_mag_rad: np.ndarray
    through_water_m: float | None  # None: no speed known under water
    blind: np.ndarray
    speed_source: str | None  # the one used: "pitch" where m_speed is absent, None with neither
    declination_deg: np.ndarray | float = 0.0
    warnings: list[str] = field(default_factory=list)

    def cum_east_north_m(self) -> tuple[np.ndarray, np.ndarray]:
        return cumulative_displacement_m(self.time_s, self.ve_mps, self.vn_mps, self.moving)

    def cum_moving_s(self) -> np.ndarray:
        return underwater_time_s(self.time_s, self.moving)

    def without_steps(self) -> DeadReckoning:
        """This DR with its per-step arrays emptied: the method is their only reader, and the
        stages after it (currents, tables, report) need the times, blind dives and totals."""
        empty = np.zeros(0)
        return replace(self, moving=np.zeros(0, bool), ve_mps=empty, vn_mps=empty, heading_mag_rad=empty)


def dead_reckon(records: FlightRecords, phases: Phases, params: NavParams, fixes: Fixes | None = None) -> DeadReckoning:
    """fixes: where the IGRF's declination is taken (the valid ones), for records without m_gps_mag_var."""
    t = np.asarray(records.time_s, "float64")
    g = records.get
    warnings = []
    mag_var = logged(records, "m_gps_mag_var")
    decl = 0.0  # unused where m_gps_mag_var is logged: it is carried to every record
    if mag_var is None:
        at = fixes.record[fixes.valid] if fixes is not None else np.zeros(0, np.int64)
        table = fixes.table[fixes.valid] if fixes is not None else None
        decl, source = declination_deg(params.declination_deg, t, t[at],
                                       table.lat.to_numpy(float) if table is not None else [],
                                       table.lon.to_numpy(float) if table is not None else [])
        warnings.append(f"m_gps_mag_var never logged: declination {source} (set [navigation] "
                        "declination_deg in the pipeline to override)")
    heading = true_heading_rad(g("m_heading"), mag_var, decl)
    # nor the last full log's heading over a segment whose log leaves it out: a dive on one fixed
    # heading, its error called current
    no_compass = ~records.carried("m_heading")
    if no_compass.any() and records.has("m_heading"):
        heading[no_compass] = np.nan
        warnings.append(f"m_heading not in the logs of {int(np.unique(records.segment[no_compass]).size)} "
                        "segment(s): no dead reckoning for their dives; currents unknown, tracks between fixes")
    source = params.speed_source
    no_dr = "no dead reckoning; currents unknown, dives interpolated between fixes"

    def pitch_speed():
        return speed_from_pitch(t, g("m_depth"), g("m_pitch"), angle_of_attack_deg=params.angle_of_attack_deg,
                                min_pitch_deg=params.min_pitch_deg)

    if source == "m_speed" and not records.has("m_speed"):
        source = "pitch"
        if records.has("m_pitch"):
            warnings.append("m_speed absent: speed from depth rate and pitch")
    if source == "pitch" and not records.has("m_pitch"):
        warnings.append(f"{'m_speed and m_pitch' if params.speed_source == 'm_speed' else 'm_pitch (speed_source pitch)'}"
                        f" never logged: no speed, so {no_dr}")
        source = None
    if source == "m_speed":
        speed = speed_from_m_speed(g("m_speed"))
        # a segment whose log does not carry m_speed (a decimated .sbd after full .dbd) is not given
        # the last full log's value (~0 m/s where that log ended at the surface): its speed comes
        # from depth rate and pitch, or is unknown
        lacking = ~records.carried("m_speed")
        if lacking.any():
            n = int(np.unique(records.segment[lacking]).size)
            if records.has("m_pitch"):
                speed[lacking] = pitch_speed()[lacking]
                warnings.append(f"m_speed not in the logs of {n} segment(s): their speed from depth rate and pitch")
            else:
                speed[lacking] = np.nan
                warnings.append(f"m_speed not in the logs of {n} segment(s), m_pitch never logged: no speed there, "
                                "so no dead reckoning for their dives")
    elif source == "pitch":
        speed = pitch_speed()
    else:
        speed = np.full(len(t), np.nan)
    known = np.isfinite(speed) & np.isfinite(heading)
    if not records.has("m_heading"):
        warnings.append(f"m_heading never logged: {no_dr}")
    under = phases.underwater
    ve, vn = water_velocity_mps(speed, heading)
    moving, step_known, _ = moving_steps(under, known.astype(float), known.astype(float), params.dr_step)
    unknown_s = underwater_time_s(t, moving & (step_known < 0.5))  # moving steps of unknown velocity
    moving, ve, vn = moving_steps(under, ve, vn, params.dr_step)
    cum_s = underwater_time_s(t, moving)
    # swum whether or not the heading is known (an export without headings still swam it)
    swims = moving_steps(under, np.abs(np.nan_to_num(speed)), np.isfinite(speed).astype(float), params.dr_step)
    through_water = None if moving.any() and not np.any(moving & (swims[2] > 0.5)) else \
        float(np.sum(np.where(moving, swims[1] * np.diff(t, prepend=t[:1]), 0.0)))
    hm = ffill(g("m_heading"))
    heading_mag = moving_steps(under, hm, hm, params.dr_step)[1]

    dives = phases.dives
    blind = np.zeros(len(dives), bool)
    if len(dives):
        before, end = dive_step_bounds(dives.i_start.to_numpy(), dives.i_end.to_numpy(), len(t), params.dr_step)
        frac = (unknown_s[end] - unknown_s[before]) / np.maximum(cum_s[end] - cum_s[before], 1e-9)
        blind = frac > params.max_unknown_dr_fraction
    return DeadReckoning(t, moving, ve, vn, heading_mag, through_water, blind, source, decl, warnings)


@dataclass(frozen=True)
class Track:
    """Per record: the corrected and the raw DR positions in the deployment frame (NaN without a
    valid fix) and the distance over ground along them. to_last_fix_m: that distance at the last
    valid fix (0 without one)."""

    east_m: np.ndarray
    north_m: np.ndarray
    dr_east_m: np.ndarray
    dr_north_m: np.ndarray
    along_m: np.ndarray
    to_last_fix_m: float


def with_depth_structure(correction: Correction, records: FlightRecords, phases: Phases,
                         params: NavParams) -> Correction:
    """The method's pos_err_m (its posterior of a track whose currents are depth means) with what
    the current's depth structure adds mid-yo (`depth_structure`), the two independent. The
    structure is taken as depth_structure_mps plus depth_structure_fraction of the dive's own
    current (in quadrature): a strong flow is seldom uniform with depth. A method without a
    posterior (NaN) stays without one."""
    pe = correction.pos_err_m
    if not np.isfinite(pe).any():
        return correction
    nd = len(phases.dives)
    speed = np.zeros(nd)
    if correction.currents_mps is not None and nd:
        u, v, _ = correction.currents_mps
        speed = np.nan_to_num(np.hypot(u, v), nan=0.0)
    sigma = np.hypot(params.depth_structure_mps, params.depth_structure_fraction * speed)
    ds = depth_structure_sigma_m(records.time_s, ffill(records.get("m_depth")), phases.dive, sigma)
    return replace(correction, pos_err_m=np.sqrt(pe * pe + ds * ds))


def place_track(correction: Correction, fixes: Fixes) -> Track:
    sp = correction.spread
    n = len(sp.lat)
    if fixes.origin is not None:
        east, north, dr_e, dr_n = sp.east_m, sp.north_m, sp.dr_east_m, sp.dr_north_m
    else:
        east = north = dr_e = dr_n = np.full(n, np.nan)
    step = np.hypot(np.diff(east, prepend=east[:1]), np.diff(north, prepend=north[:1])) if n else np.zeros(0)
    along = np.cumsum(np.nan_to_num(step))
    valid = fixes.valid
    total = float(along[fixes.record[valid].max()]) if valid.any() else 0.0
    return Track(east, north, dr_e, dr_n, along, total)


@dataclass(frozen=True)
class Currents:
    """The currents table (one row per dive, `currents.CURRENT_COLUMNS`) and, per dive, the
    current the glider itself carried into it (east, north m/s: its prediction of the surfacing)."""

    table: pd.DataFrame
    glider_in_use: tuple[np.ndarray, np.ndarray]


def estimate_currents(records: FlightRecords, phases: Phases, dr: DeadReckoning, correction: Correction,
                      track: Track, params: NavParams) -> Currents:
    dives = phases.dives
    sp = correction.spread
    wvx, wvy = logged(records, "m_water_vx"), logged(records, "m_water_vy")
    mag_var = logged(records, "m_gps_mag_var")
    glider_uv = glider_currents(dives, phases.surfacings, wvx, wvy, mag_var, dr_state(records, params),
                                dr.declination_deg)
    in_use = glider_current_in_use(dives, wvx, wvy, mag_var, dr.declination_deg)
    total = track.to_last_fix_m
    table = dive_currents(dr.time_s, dives, correction.span_of_dive, sp.df_e_m, sp.df_n_m, sp.duration_s, sp.sigma_m,
                          sp.lat, sp.lon, track.along_m, total, glider_uv)

    def running(u, v):  # the reference method's running field of these currents
        return running_field(u, v, total - track.along_m[dives.i_end.to_numpy()], total) if len(dives) \
            else (np.zeros(0), np.zeros(0))

    if correction.currents_mps is not None:  # the method's own currents, not a span's discrepancy rate
        u, v, err = correction.currents_mps
        table["u_mps"], table["v_mps"], table["err_mps"] = u, v, err
        table["field_u_mps"], table["field_v_mps"] = running(u, v)
    if len(dives) and dr.blind.any():
        # a dive without dead reckoning has no closing error either: the fix-DR discrepancy was
        # the whole distance it went (4.4 km per dive with no m_heading)
        table.loc[dr.blind, ["u_mps", "v_mps", "err_mps", "closing_error_m"]] = np.nan
        table["field_u_mps"], table["field_v_mps"] = running(table.u_mps.to_numpy(), table.v_mps.to_numpy())
    return Currents(table, in_use)
