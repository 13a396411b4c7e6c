"""Navigation of one deployment: flight records -> fixes, trajectory, currents and a report.

    result = navigate(records, NavParams())          # method "surface" (default), "linear" or "smoother"

Steps: dives/surfacings (`dives`), GPS QC (`fixes`), true-heading dead reckoning (`deadreckon`),
anchors and linear spreading (`correct`), per-dive currents (`currents`); or, with method
"smoother", the deployment-wide estimate of `smoother` in place of anchors and spreading. Positions are reckoned
per span in the tangent plane of its starting anchor, converted to lat/lon, and only then to the
deployment frame (origin: the first valid fix). Frames carry times as datetime64[ns, UTC].
"""

from __future__ import annotations

import functools

from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from gliderlog.nav import correct, smoother
from gliderlog.nav.arrays import ffill
from gliderlog.nav.currents import dive_currents, glider_current_in_use, glider_currents, running_field, to_datetime
from gliderlog.nav.deadreckon import (
    cumulative_displacement_m,
    moving_steps,
    speed_from_m_speed,
    speed_from_pitch,
    true_heading_rad,
    underwater_time_s,
    water_velocity_mps,
)
from gliderlog.nav.dives import Phases, detect_phases, fix_nav_record, fix_surfacing
from gliderlog.nav.fixes import extract_fixes
from gliderlog.nav.geodesy import enu_m_to_geodetic_runs, geodetic_to_enu_m
from gliderlog.nav.records import FlightRecords

__all__ = ["METHODS", "NavParams", "NavResult", "navigate", "TRAJECTORY_COLUMNS"]

TRAJECTORY_COLUMNS = ["time", "segment", "dive", "phase", "lat", "lon", "north_m", "east_m", "depth_m",
                      "dr_north_m", "dr_east_m", "source", "pos_err_m"]


# the navigation methods, in the order evaluate lists them (the reference first)
METHODS = ("linear", "surface", "smoother")


@dataclass(frozen=True)
class NavParams:
    """Every navigation parameter, with its default.

    method: "surface" (robust per-surfacing drift fits, default), "linear" (the reference method) or
    "smoother" (the whole deployment at once with compass and speed calibration, `nav/smoother/`).
    GPS QC: accuracy_max_m (for inputs with `gps_accuracy_m`), hdop_max (for HDOP-only inputs,
    None = no limit), max_speed_mps (implied speed between fixes), qc_neighbours (fixes per side in
    the blame score), uere_m (metres per unit HDOP for a fix's accuracy_m).
    Heading/speed: declination_deg (positive east; used where m_gps_mag_var was never logged),
    speed_source ("m_speed", or "pitch" = |dz/dt| / tan(|pitch| + angle_of_attack); "pitch" is
    used anyway when m_speed is absent), angle_of_attack_deg, min_pitch_deg, dr_step ("backward":
    record i's velocity over (t_{i-1}, t_i], the simulator's scheme; "forward": over (t_i, t_{i+1}],
    the firmware's).
    Phases: surface_depth_m, min_dive_depth_m, min_surface_s, use_x_dr_state, fix_latency_s (a fix
    logged up to this long into the next descent still belongs to its surfacing).
    max_unknown_dr_fraction: a dive whose underwater time without a known speed and heading
    exceeds this fraction gets no current (NaN) and an "interpolated" track.
    Surface fits: fit_window_s, fit_reject_min_m, fit_reject_k, min_fit_fixes.
    Smoother (method "smoother"): smoother_* are the fields of `smoother.SmootherConfig` (priors and
    observation sigmas, units in the names).
    """

    method: str = "smoother"
    accuracy_max_m: float = 5.0
    hdop_max: float | None = 5.0
    max_speed_mps: float = 3.0
    qc_neighbours: int = 2
    uere_m: float = 2.0
    declination_deg: float = 0.0
    speed_source: str = "m_speed"
    dr_step: str = "backward"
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
    smoother_knot_s: float = 3600.0
    smoother_tide_sigma_mps: float = 0.3
    smoother_current_change_mps: float = 0.03
    smoother_current_curvature_mps: float = 0.01
    smoother_current_sigma_mps: float = 10.0
    smoother_drift_sigma_mps: float = 10.0
    smoother_drift_change_mps: float = 0.3
    smoother_fix_sigma_m: float = 15.0
    smoother_first_fix_sigma_m: float = 60.0
    smoother_dr_sigma_frac: float = 0.005
    smoother_unresolved_current_mps: float = 0.005
    smoother_unresolved_tau_s: float = 1800.0
    smoother_bias_sigma_deg: float = 5.0
    smoother_deviation_sigma_deg: float = 2.0
    smoother_deviation_max_r2: float = 0.5
    smoother_speed_sigma: float = 0.1

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, not {self.method!r}")
        if self.dr_step not in ("backward", "forward"):
            raise ValueError(f"dr_step must be 'backward' or 'forward', not {self.dr_step!r}")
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



def _stats(x) -> dict:
    x = np.asarray([v for v in x if v is not None and np.isfinite(v)], "float64")
    if len(x) == 0:
        return {"n": 0}
    return {"n": int(len(x)), "median": float(np.median(x)), "p90": float(np.percentile(x, 90)),
            "max": float(x.max())}


def _num(x) -> float | None:
    return float(x) if np.isfinite(x) else None


def _surfacing_bounds(dives, surfacings, which):
    """Per dive: (has, i_start, i_end) of its surfacing `which` ("surfacing_before"/"_after")."""
    sid = dives[which].to_numpy()
    has = sid >= 0
    if len(surfacings) == 0:
        return has, np.zeros(len(sid), np.int64), np.zeros(len(sid), np.int64)
    j = np.maximum(sid, 0)
    return has, surfacings.i_start.to_numpy()[j], surfacings.i_end.to_numpy()[j]


def _last_in_surfacing(dives, surfacings, col):
    """Per dive: the last finite, non-zero value of `col` in the surfacing after it (else NaN)."""
    out = np.full(len(dives), np.nan)
    if col is None:
        return out
    c = np.asarray(col, "float64")
    upd = np.isfinite(c) & (c != 0)
    last = np.where(upd, np.arange(len(c)), -1)
    np.maximum.accumulate(last, out=last)
    has, a, b = _surfacing_bounds(dives, surfacings, "surfacing_after")
    j = np.where(has, last[b], -1)
    ok = has & (j >= a)
    out[ok] = c[j[ok]]
    return out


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


# the smoother's record kinds (`SmootherResult.kind`) as trajectory sources
_SMOOTHER_SOURCE = np.array([correct.SURFACE_FIT, correct.INTERPOLATED, correct.CORRECTED, correct.DEAD_RECKONED,
                             correct.INTERPOLATED], np.int8)


def _smoother_stage(t, moving, ve, vn, heading_mag, dive_step, phases, blind, fixes, nav_rec, cum_e, cum_n, origin,
                    params):
    """Method "smoother": (a `correct.Spread` of its positions, one span per dive, and the
    `SmootherResult`). Solved in the deployment frame; each dive's DR is turned by the meridian
    convergence at its nearest valid fix (local north -> the frame's north)."""
    n = len(t)
    dives = phases.dives
    nd = len(dives)
    valid = fixes.valid.to_numpy(bool) & (fixes.surfacing.to_numpy() >= 0)
    conv = np.zeros(nd)
    if origin is not None and valid.any() and nd:
        ft = t[nav_rec[valid]]
        mid = 0.5 * (t[dives.i_start.to_numpy()] + t[dives.i_end.to_numpy()])
        j = np.clip(np.searchsorted(ft, mid), 0, len(ft) - 1)
        j = np.where((j > 0) & (np.abs(ft[np.maximum(j - 1, 0)] - mid) < np.abs(ft[j] - mid)), j - 1, j)
        la, lo = fixes.lat.to_numpy()[valid][j], fixes.lon.to_numpy()[valid][j]
        e0, n0 = geodetic_to_enu_m(la, lo, *origin)
        e1, n1 = geodetic_to_enu_m(la + 1e-3, lo, *origin)
        conv = np.arctan2(e1 - e0, n1 - n0)
    if origin is None:
        valid[:] = False
    sm = smoother.smooth(t, moving, ve, vn, heading_mag, dive_step, dives, phases.surfacings, blind,
                         t[nav_rec[valid]], fixes.east_m.to_numpy()[valid], fixes.north_m.to_numpy()[valid],
                         fixes.accuracy_m.to_numpy(dtype="float64")[valid], fixes.surfacing.to_numpy()[valid], conv,
                         step_shift=1 if params.dr_step == "forward" else 0, config=params.smoother_config())
    if origin is None:  # no fix: nothing is placed
        for a in (sm.east_m, sm.north_m, sm.dr_east_m, sm.dr_north_m, sm.pos_err_m, sm.u_mps, sm.v_mps, sm.err_mps):
            a[:] = np.nan
    nan = np.full(n, np.nan)
    if origin is not None and n:
        lat, lon, _, _ = enu_m_to_geodetic_runs(np.column_stack([sm.east_m, sm.dr_east_m]),
                                                np.column_stack([sm.north_m, sm.dr_north_m]), [0],
                                                [origin[0]], [origin[1]])
        (lat, dlat), (lon, dlon) = lat.T, lon.T
    else:
        lat, lon, dlat, dlon = nan, nan.copy(), nan.copy(), nan.copy()
    span = np.where(phases.dive >= 0, phases.dive, -1)
    dur = sm.duration_s
    sp = correct.Spread(lat, lon, dlat, dlon, _SMOOTHER_SOURCE[sm.kind], span, sm.df_e_m, sm.df_n_m, dur,
                        sm.err_mps * dur, sm.east_m, sm.north_m, sm.dr_east_m, sm.dr_north_m)
    return sp, sm


def navigate(records: FlightRecords, params: NavParams = NavParams()) -> NavResult:
    """Reconstruct the deployment's track and currents (see module doc)."""
    t = np.asarray(records.time_s, "float64")
    n = len(t)
    warnings: list[str] = []
    g = records.get
    lat_n, lon_n = g("m_gps_lat"), g("m_gps_lon")
    fix_record = np.isfinite(lat_n) | np.isfinite(lon_n)
    xs = g("x_dr_state") if (params.use_x_dr_state and records.has("x_dr_state")) else None
    phases = detect_phases(t, g("m_depth"), x_dr_state=xs, fix_record=fix_record,
                           surface_depth_m=params.surface_depth_m, min_dive_depth_m=params.min_dive_depth_m,
                           min_surface_s=params.min_surface_s)
    under = phases.underwater

    fixes, frec = extract_fixes(
        t, lat_n, lon_n, status=g("m_gps_status") if records.has("m_gps_status") else None,
        hdop=g("m_gps_uncertainty") if records.has("m_gps_uncertainty") else None,
        accuracy_m=g("gps_accuracy_m") if records.has("gps_accuracy_m") else None,
        surfacing=fix_surfacing(phases, t, params.fix_latency_s), underwater=under,
        accuracy_max_m=params.accuracy_max_m, hdop_max=params.hdop_max, max_speed_mps=params.max_speed_mps,
        neighbours=params.qc_neighbours, uere_m=params.uere_m)
    origin = fixes.attrs.get("origin")
    if origin is None:
        warnings.append("no valid GPS fix: positions unknown")

    # dead reckoning
    mag_var = g("m_gps_mag_var") if records.has("m_gps_mag_var") else None
    if mag_var is None:
        warnings.append(f"m_gps_mag_var never logged: declination {params.declination_deg} deg used")
    heading = true_heading_rad(g("m_heading"), mag_var, params.declination_deg)
    source = params.speed_source
    if source == "m_speed" and not records.has("m_speed"):
        source = "pitch"
        warnings.append("m_speed absent: speed from depth rate and pitch")
    if source == "m_speed":
        speed = speed_from_m_speed(g("m_speed"))
    else:
        speed = speed_from_pitch(t, g("m_depth"), g("m_pitch"), angle_of_attack_deg=params.angle_of_attack_deg,
                                 min_pitch_deg=params.min_pitch_deg)
    known = np.isfinite(speed) & np.isfinite(heading)
    if not records.has("m_heading"):
        warnings.append("m_heading never logged: no dead reckoning; currents unknown, dives interpolated between fixes")
    ve, vn = water_velocity_mps(speed, heading)
    moving, step_known, _ = moving_steps(under, known.astype(float), known.astype(float), params.dr_step)
    unknown_s = underwater_time_s(t, moving & (step_known < 0.5))  # moving steps of unknown velocity
    moving, ve, vn = moving_steps(under, ve, vn, params.dr_step)
    cum_e, cum_n = cumulative_displacement_m(t, ve, vn, moving)
    cum_u = underwater_time_s(t, moving)
    through_water = float(np.sum(np.where(moving, np.hypot(ve, vn) * np.diff(t, prepend=t[:1]), 0.0))) if n else 0.0

    # a dive whose velocity through water is mostly unknown has no current, and no corrected track
    dives = phases.dives
    blind = np.zeros(len(dives), bool)
    if len(dives):
        i0, i1 = dives.i_start.to_numpy(), dives.i_end.to_numpy()
        before = np.maximum(i0 - 1, 0)
        frac = (unknown_s[i1] - unknown_s[before]) / np.maximum(cum_u[i1] - cum_u[before], 1e-9)
        blind = frac > params.max_unknown_dr_fraction

    # anchors; a fix logged late, in the descent, counts as taken when the glider left the surface
    nav_rec = fix_nav_record(phases, frec, fixes.surfacing.to_numpy())
    sigma = fixes.accuracy_m.to_numpy(dtype="float64")
    valid = fixes.valid.to_numpy(bool)
    flat, flon = fixes.lat.to_numpy(), fixes.lon.to_numpy()
    pos_err = np.full(n, np.nan)  # only the smoother has a posterior
    calibration = None
    if params.method == "smoother":
        hm = moving_steps(under, ffill(g("m_heading")), ffill(g("m_heading")), params.dr_step)[1]
        dive_step = moving_steps(under, phases.dive + 1.0, phases.dive + 1.0, params.dr_step)[1].astype(np.int64) - 1
        sp, sm = _smoother_stage(t, moving, ve, vn, hm, dive_step, phases, blind, fixes, nav_rec, cum_e, cum_n,
                                 origin, params)
        pos_err, calibration = sm.pos_err_m, sm.info
        info = {"fit_outlier_records": sorted(nav_rec[valid & (fixes.surfacing.to_numpy() >= 0)]
                                              [sm.info.pop("downweighted_fix_index")].tolist())}
        span_of_dive = np.arange(len(dives))
        span_tu = sm.duration_s
    else:
        if params.method == "linear":
            anchors = correct.linear_anchors(nav_rec, flat, flon, sigma, valid)
        else:
            anchors = correct.surface_anchors(t, moving, phases.surfacings, nav_rec, fixes.surfacing.to_numpy(), flat,
                                              flon, sigma, valid, fit_window_s=params.fit_window_s,
                                              reject_min_m=params.fit_reject_min_m, reject_k=params.fit_reject_k,
                                              min_fit_fixes=params.min_fit_fixes)
        # the tail (after the last anchor) is dead-reckoned with the last dive's rate (the glider's practice)
        disc = correct.span_discrepancies(t, cum_e, cum_n, anchors)
        df_e, df_n, dur, _ = disc
        k0 = np.searchsorted(anchors.index, dives.i_start.to_numpy(), side="right") - 1
        k0 = k0[(k0 >= 0) & (k0 < len(df_e))]
        tail = (float(df_e[k0[-1]] / dur[k0[-1]]), float(df_n[k0[-1]] / dur[k0[-1]])) if len(k0) else (0.0, 0.0)
        # positions in the deployment frame come with them
        sp = correct.spread(t, cum_e, cum_n, under, anchors, cum_under_s=cum_u, tail_current_mps=tail,
                            frame_deg=origin, discrepancies=disc)
        info = anchors.info or {}
        span_of_dive = sp.span[dives.i_start.to_numpy()] if len(dives) else np.zeros(0, np.int64)
        A = anchors.index
        span_tu = cum_u[A[1:]] - cum_u[A[:-1]] if len(A) > 1 else np.zeros(0)
    if origin is not None:
        east, north, dr_e, dr_n = sp.east_m, sp.north_m, sp.dr_east_m, sp.dr_north_m
    else:
        east = north = dr_e = dr_n = np.full(n, np.nan)
    step = np.hypot(np.diff(east, prepend=east[:1]), np.diff(north, prepend=north[:1])) if n else np.zeros(0)
    along = np.cumsum(np.nan_to_num(step))
    last_valid = nav_rec[valid].max() if valid.any() else None
    total = float(along[last_valid]) if last_valid is not None else 0.0

    wvx = g("m_water_vx") if records.has("m_water_vx") else None
    wvy = g("m_water_vy") if records.has("m_water_vy") else None
    glider_uv = glider_currents(dives, phases.surfacings, wvx, wvy, mag_var, xs, params.declination_deg)
    in_use = glider_current_in_use(dives, wvx, wvy, mag_var, params.declination_deg)
    currents = dive_currents(t, dives, sp.span, sp.df_e_m, sp.df_n_m, sp.duration_s, sp.sigma_m, sp.lat, sp.lon,
                             along, total, glider_uv)
    if calibration is not None:  # the smoother's currents: its posterior, not a span's discrepancy rate
        currents["u_mps"], currents["v_mps"], currents["err_mps"] = sm.u_mps, sm.v_mps, sm.err_mps
        fu, fv = running_field(sm.u_mps, sm.v_mps, total - along[dives.i_end.to_numpy()], total) \
            if len(dives) else (np.zeros(0), np.zeros(0))
        currents["field_u_mps"], currents["field_v_mps"] = fu, fv
    if len(dives):
        i1 = dives.i_end.to_numpy()
        if blind.any():
            currents.loc[blind, ["u_mps", "v_mps", "err_mps"]] = np.nan
            fu, fv = running_field(currents.u_mps.to_numpy(), currents.v_mps.to_numpy(),
                                   total - along[i1], total)
            currents["field_u_mps"], currents["field_v_mps"] = fu, fv
            blind_rec = np.isin(phases.dive, np.flatnonzero(blind)) & (sp.source == correct.CORRECTED)
            sp.source[blind_rec] = correct.INTERPOLATED

    trajectory = pd.DataFrame({
        "time": to_datetime(t),
        "segment": _labels(records.segment_names, records.segment) if records.segment_names
        else np.full(n, None, object),
        "dive": phases.dive, "phase": _labels(["surface", "underwater"], phases.underwater),
        "lat": sp.lat, "lon": sp.lon, "north_m": north, "east_m": east,
        "depth_m": ffill(g("m_depth")), "dr_north_m": dr_n, "dr_east_m": dr_e,
        "source": _labels(correct.SOURCE_NAMES, sp.source), "pos_err_m": pos_err,
    })

    report = _report(params, source, t, phases, fixes, info, span_of_dive, span_tu, sp, currents, through_water,
                     along, total, xs, records, warnings, in_use)
    if calibration is not None:
        report["smoother"] = calibration
    return NavResult(fixes, trajectory, currents, report, origin, phases)


def _report(params, speed_source, t, phases, fixes, info, span_of_dive, span_tu, sp, currents, through_water, along,
            total, xs, records, warnings, glider_in_use) -> dict:
    """The navigation section of report.json. span_of_dive: per dive, the span (of sp's per-span
    discrepancies df_e_m/df_n_m) holding it; span_tu: per span, its underwater time (s)."""
    dives = phases.dives
    nd = len(dives)
    # DR with the previous dive's current, as the glider predicts its surfacing (m_dr_*_ini_err)
    u = currents.u_mps.to_numpy()
    v = currents.v_mps.to_numpy()
    k0 = np.asarray(span_of_dive, np.int64)
    mission_start = np.zeros(nd, bool)
    if xs is not None and nd:
        st = ffill(xs)
        zeros = np.concatenate([[0], np.cumsum(st == 0)])  # state-0 records before each index
        has, a, b = _surfacing_bounds(dives, phases.surfacings, "surfacing_before")
        mission_start = has & (zeros[b + 1] > zeros[a])
    # previous dive's estimate; for the first dive and after a mission start (the glider resets),
    # the current the glider itself carried into the dive, else 0
    pu = np.r_[np.nan, u[:-1]] if nd else np.zeros(0)
    pv = np.r_[np.nan, v[:-1]] if nd else np.zeros(0)
    fresh = mission_start | (np.arange(nd) == 0)
    pu[fresh], pv[fresh] = glider_in_use[0][fresh], glider_in_use[1][fresh]
    pu, pv = np.nan_to_num(pu), np.nan_to_num(pv)
    pred = np.full(nd, np.nan)
    ok = (k0 >= 0) & (k0 < len(sp.df_e_m))
    if ok.any():
        kk = k0[ok]
        tu = span_tu[kk]
        pred[ok] = np.hypot(sp.df_e_m[kk] - pu[ok] * tu, sp.df_n_m[kk] - pv[ok] * tu)
    def logged(name):
        return records.get(name) if records.has(name) else None

    gx = _last_in_surfacing(dives, phases.surfacings, logged("m_dr_x_ini_err"))
    gy = _last_in_surfacing(dives, phases.surfacings, logged("m_dr_y_ini_err"))
    glider_ini = np.hypot(gx, gy)
    shared = np.zeros(nd, bool)
    if ok.any():
        cnt = Counter(k0[ok].tolist())
        shared[ok] = [cnt[k] > 1 for k in k0[ok]]
    rejected = Counter(str(r) for r in fixes.reject_reason if r)
    # columns as numpy/lists first: per-dive pandas access costs more than the rest of the report
    i0, i1 = dives.i_start.to_numpy(), dives.i_end.to_numpy()
    underwater = (t[i1] - t[np.maximum(i0 - 1, 0)]).tolist() if nd else []
    closing = currents.closing_error_m.to_numpy()
    t_start, t_end = [str(x) for x in currents.t_start], [str(x) for x in currents.t_end]
    per_dive = [{
        "dive": d, "t_start": t_start[d], "t_end": t_end[d], "underwater_s": underwater[d],
        "closing_error_m": _num(closing[d]), "prediction_error_m": _num(pred[d]),
        "glider_ini_err_m": _num(glider_ini[d]), "shares_span": bool(shared[d]),
    } for d in range(nd)]
    return {
        "method": params.method,
        "speed_source": speed_source,
        "parameters": asdict(params),
        "records": int(len(t)),
        "dives": int(nd),
        "surfacings": int(len(phases.surfacings)),
        "fixes": {"total": int(len(fixes)), "valid": int(fixes.valid.sum()), "rejected": dict(rejected)},
        "surface_fit_outliers": len(info.get("fit_outlier_records", [])),
        "distance_over_ground_m": float(along[-1]) if len(along) else 0.0,
        "distance_to_last_fix_m": float(total),
        "distance_through_water_m": through_water,
        "closing_error_m": _stats(currents.closing_error_m),
        "prediction_error_m": _stats(pred),
        "glider_ini_err_m": _stats(glider_ini),
        "per_dive": per_dive,
        "warnings": warnings,
    }
