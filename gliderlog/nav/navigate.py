"""Navigation of one deployment: flight records -> fixes, trajectory, currents and a report.

    result = navigate(records, NavParams())          # method "surface" (default), "linear" or "smoother"

Stages (`stages`), each a function returning a small dataclass: dives/surfacings (`dives`), GPS QC
(`fixes`), true-heading dead reckoning (`deadreckon`); then the method (`methods`, registered in
`methods/__init__.py`): anchors and linear spreading (`correct`) for "linear" and "surface", or the
deployment-wide estimate of `smoother`; then positions in the deployment frame, per-dive currents
(`currents`) and the report (`report`). Positions are reckoned per span in the tangent plane of its
starting anchor, converted to lat/lon, and only then to the deployment frame (origin: the first
valid fix). Frames carry times as datetime64[ns, UTC].
"""

from __future__ import annotations

import functools

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from gliderlog.nav import smoother
from gliderlog.nav.arrays import ffill
from gliderlog.nav.correct import CORRECTED, INTERPOLATED, SOURCE_NAMES
from gliderlog.nav.currents import to_datetime
from gliderlog.nav.declination import IGRF
from gliderlog.nav.dives import Phases
from gliderlog.nav.methods import METHODS
from gliderlog.nav.methods.base import Correction
from gliderlog.nav.records import FlightRecords
from gliderlog.nav.report import navigation_report
from gliderlog.nav.stages import (
    DeadReckoning,
    Track,
    check_fixes,
    dead_reckon,
    estimate_currents,
    find_phases,
    place_track,
    with_depth_structure,
)

__all__ = ["METHODS", "NavParams", "NavResult", "navigate", "SENSORS", "TRAJECTORY_COLUMNS"]

# the sensors `navigate` reads (its stages, methods and report): reading only these back keeps a
# deployment's records a third of all NAV_SENSORS (tests/test_nav_inputs.py holds navigate to it)
SENSORS = ("m_depth", "m_pitch", "m_heading", "m_speed", "m_gps_lat", "m_gps_lon", "m_gps_status", "m_gps_uncertainty",
           "gps_accuracy_m", "m_gps_mag_var", "x_dr_state", "m_water_vx", "m_water_vy", "m_dr_x_ini_err",
           "m_dr_y_ini_err")

TRAJECTORY_COLUMNS = ["time", "segment", "dive", "phase", "lat", "lon", "north_m", "east_m", "depth_m",
                      "dr_north_m", "dr_east_m", "source", "pos_err_m"]


@dataclass(frozen=True)
class NavParams:
    """Every navigation parameter, with its default.

    method: "surface" (robust per-surfacing drift fits, default), "linear" (the reference method) or
    "smoother" (the whole deployment at once with compass and speed calibration, `nav/smoother/`).
    GPS QC: accuracy_max_m (for inputs with `gps_accuracy_m`), hdop_max (for HDOP-only inputs,
    None = no limit), max_speed_mps (implied speed between fixes), qc_neighbours (fixes per side in
    the blame score), uere_m (metres per unit HDOP for a fix's accuracy_m).
    Heading/speed: declination_deg (positive east, used where m_gps_mag_var was never logged;
    "igrf": the IGRF's at each valid fix on the first record's date, interpolated in time),
    speed_source ("m_speed", or "pitch" = |dz/dt| / tan(|pitch| + angle_of_attack); "pitch" is
    used anyway when m_speed is absent), angle_of_attack_deg, min_pitch_deg, dr_step ("forward":
    record i's velocity over (t_i, t_{i+1}], the firmware's rule and the simulator's; "backward":
    over (t_{i-1}, t_i]).
    Phases: surface_depth_m, min_dive_depth_m, min_surface_s, use_x_dr_state, fix_latency_s (a fix
    logged up to this long into the next descent still belongs to its surfacing).
    max_unknown_dr_fraction: a dive whose underwater time without a known speed and heading
    exceeds this fraction gets no current (NaN) and an "interpolated" track.
    Surface fits: fit_window_s, fit_reject_min_m, fit_reject_k, min_fit_fixes.
    depth_structure_mps, depth_structure_fraction: the current's RMS departure from its depth mean
    over the column a dive crosses (per axis), this much plus this fraction of the dive's current;
    widens a method's pos_err_m mid-yo, the more the longer a yo takes (`depth_structure`).
    Smoother (method "smoother"): smoother_* are the fields of `smoother.SmootherConfig` (priors and
    observation sigmas, units in the names).
    """

    method: str = "smoother"
    accuracy_max_m: float = 5.0
    hdop_max: float | None = 5.0
    max_speed_mps: float = 3.0
    qc_neighbours: int = 2
    uere_m: float = 2.0
    declination_deg: float | str = IGRF
    speed_source: str = "m_speed"
    dr_step: str = "forward"
    angle_of_attack_deg: float = 0.0
    min_pitch_deg: float = 5.0
    surface_depth_m: float = 1.0
    min_dive_depth_m: float = 3.0
    min_surface_s: float = 60.0
    use_x_dr_state: bool = True
    fix_latency_s: float = 600.0
    max_unknown_dr_fraction: float = 0.1
    fit_window_s: float = 1200.0
    fit_reject_min_m: float = 15.0
    fit_reject_k: float = 4.0
    min_fit_fixes: int = 3
    depth_structure_mps: float = 0.005
    depth_structure_fraction: float = 0.1
    smoother_knot_s: float = 3600.0
    smoother_tide_sigma_mps: float = 0.3
    smoother_current_change_mps: float = 0.03
    smoother_current_curvature_mps: float = 0.01
    smoother_current_sigma_mps: float = 10.0
    smoother_unmeasured_current_sigma_mps: float = 0.3
    smoother_drift_sigma_mps: float = 10.0
    smoother_drift_change_mps: float = 0.3
    smoother_drift_rate_mps2: float = 1e-5
    smoother_drift_piece_s: float = 3600.0
    smoother_fix_sigma_m: float = 15.0
    smoother_first_fix_sigma_m: float = 60.0
    smoother_dr_sigma_frac: float = 0.005
    smoother_bias_sigma_deg: float = 5.0
    smoother_deviation_sigma_deg: float = 2.0
    smoother_deviation_max_r2: float = 0.5
    smoother_speed_sigma: float = 0.1

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, not {self.method!r}")
        if self.dr_step not in ("backward", "forward"):
            raise ValueError(f"dr_step must be 'backward' or 'forward', not {self.dr_step!r}")
        if isinstance(self.declination_deg, str) and self.declination_deg != IGRF:
            raise ValueError(f"declination_deg must be a number (degrees east) or {IGRF!r}, not {self.declination_deg!r}")
        if self.speed_source not in ("m_speed", "pitch"):
            raise ValueError(f"speed_source must be 'm_speed' or 'pitch', not {self.speed_source!r}")

    def smoother_config(self) -> smoother.SmootherConfig:
        return smoother.SmootherConfig(**{k[len("smoother_"):]: v for k, v in asdict(self).items()
                                          if k.startswith("smoother_")})


@dataclass
class NavResult:
    fixes: pd.DataFrame
    trajectory: pd.DataFrame
    currents: pd.DataFrame
    report: dict
    origin: tuple[float, float] | None = None
    phases: Phases | None = field(default=None, repr=False)


def navigate(records: FlightRecords, params: NavParams = NavParams()) -> NavResult:
    """Reconstruct the deployment's track and currents (see module doc)."""
    phases = find_phases(records, params)
    fixes = check_fixes(records, phases, params)
    dr = dead_reckon(records, phases, params, fixes)
    correction = with_depth_structure(METHODS[params.method](phases, fixes, dr, params), records, phases, params)
    dr = dr.without_steps()  # 4 arrays x records, not held while the tables are made
    track = place_track(correction, fixes)
    currents = estimate_currents(records, phases, dr, correction, track, params)
    report = navigation_report(params, records, phases, fixes, dr, correction, track, currents)
    trajectory = trajectory_table(records, phases, dr, correction, track)  # last: its strings are the largest
    return NavResult(fixes.table, trajectory, currents.table, report, fixes.origin, phases)


@functools.cache
def _str_dtype():
    """What this pandas makes of a column of str (asked once, when first needed)."""
    return pd.Series(["-"]).dtype


def _labels(labels, codes):
    """The column labels[codes], of the dtype pandas gives str columns. With Arrow-backed strings
    it is taken in Arrow: pandas would convert one Python object per record."""
    labels = [str(x) for x in labels]
    codes = np.asarray(codes).astype(np.int32)
    dtype = _str_dtype()
    if isinstance(dtype, pd.StringDtype) and dtype.storage == "pyarrow":
        return pd.array(pc.take(pa.array(labels, pa.large_string()), pa.array(codes)), dtype=dtype)
    return np.asarray(labels, dtype=object)[codes]


def trajectory_table(records: FlightRecords, phases: Phases, dr: DeadReckoning, correction: Correction,
                     track: Track) -> pd.DataFrame:
    """trajectory.parquet: one row per flight record (`TRAJECTORY_COLUMNS`)."""
    sp = correction.spread
    source = sp.source
    dr_north, dr_east = track.dr_north_m, track.dr_east_m
    if len(phases.dives) and dr.blind.any():  # a blind dive's track is interpolated, whatever the method made of it
        in_blind = np.isin(phases.dive, np.flatnonzero(dr.blind))
        source = source.copy()
        source[in_blind & (source == CORRECTED)] = INTERPOLATED
        # and it has no dead reckoning: the DR held its start (a "DR track" drawn where there was none)
        dr_north, dr_east = np.where(in_blind, np.nan, dr_north), np.where(in_blind, np.nan, dr_east)
    return pd.DataFrame({
        "time": to_datetime(dr.time_s),
        "segment": _labels(records.segment_names, records.segment) if records.segment_names
        else np.full(len(dr.time_s), None, object),
        "dive": phases.dive, "phase": _labels(["surface", "underwater"], phases.underwater),
        "lat": sp.lat, "lon": sp.lon, "north_m": track.north_m, "east_m": track.east_m,
        "depth_m": ffill(records.get("m_depth")), "dr_north_m": dr_north, "dr_east_m": dr_east,
        "source": _labels(SOURCE_NAMES, source), "pos_err_m": correction.pos_err_m,
    }, copy=False)  # the method's arrays as they are: a copy is 13 columns x records (200 MiB per 90 days)
