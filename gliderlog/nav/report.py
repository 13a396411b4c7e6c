"""The navigation section of report.json, from the stages' results (`nav/stages.py`)."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from gliderlog.nav.arrays import ffill
from gliderlog.nav.deadreckon import dive_step_bounds
from gliderlog.nav.stages import dr_state, logged

if TYPE_CHECKING:
    from gliderlog.nav.dives import Phases
    from gliderlog.nav.methods.base import Correction
    from gliderlog.nav.navigate import NavParams
    from gliderlog.nav.records import FlightRecords
    from gliderlog.nav.stages import Currents, DeadReckoning, Fixes, Track

__all__ = ["navigation_report"]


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


def _prediction_errors(records, phases, correction, currents, params) -> np.ndarray:
    """Per dive: how far DR with the previous dive's current misses the surfacing, as the glider
    predicts it (m_dr_*_ini_err). For the first dive and after a mission start (the glider
    resets), the current the glider itself carried into the dive, else 0. The DR is the one the
    method's currents are relative to: raw for a method whose current is its span's raw
    discrepancy rate; for one with currents of its own (the smoother's, against DR with its compass
    and speed calibration) that DR misses by the dive's current x its moving time. The raw
    discrepancy there would charge the calibration's error to the prediction (5 % of a 4 km dive
    is 200 m) where the method knows and removes it."""
    dives = phases.dives
    nd = len(dives)
    sp = correction.spread
    u = currents.table.u_mps.to_numpy()
    v = currents.table.v_mps.to_numpy()
    k0 = np.asarray(correction.span_of_dive, np.int64)
    mission_start = np.zeros(nd, bool)
    xs = dr_state(records, params)
    if xs is not None and nd:
        st = ffill(xs)
        zeros = np.concatenate([[0], np.cumsum(st == 0)])  # state-0 records before each index
        has, a, b = _surfacing_bounds(dives, phases.surfacings, "surfacing_before")
        mission_start = has & (zeros[b + 1] > zeros[a])
    pu = np.r_[np.nan, u[:-1]] if nd else np.zeros(0)
    pv = np.r_[np.nan, v[:-1]] if nd else np.zeros(0)
    fresh = mission_start | (np.arange(nd) == 0)
    pu[fresh], pv[fresh] = currents.glider_in_use[0][fresh], currents.glider_in_use[1][fresh]
    pu, pv = np.nan_to_num(pu), np.nan_to_num(pv)
    pred = np.full(nd, np.nan)
    ok = (k0 >= 0) & (k0 < len(sp.df_e_m))
    if ok.any():
        kk = k0[ok]
        tu = correction.span_moving_s[kk]
        if correction.currents_mps is None:
            de, dn = sp.df_e_m[kk], sp.df_n_m[kk]
        else:
            de, dn = u[ok] * tu, v[ok] * tu
        pred[ok] = np.hypot(de - pu[ok] * tu, dn - pv[ok] * tu)
    return pred


def _shares_span(correction) -> np.ndarray:
    """Per dive: whether another dive lies in its span (a surfacing between them had no usable fix)."""
    k0 = np.asarray(correction.span_of_dive, np.int64)
    ok = (k0 >= 0) & (k0 < len(correction.spread.df_e_m))
    shared = np.zeros(len(k0), bool)
    if ok.any():
        cnt = Counter(k0[ok].tolist())
        shared[ok] = [cnt[k] > 1 for k in k0[ok]]
    return shared


def _clock_warning(records: FlightRecords) -> list[str]:
    """What navigation left out for a clock that did not advance (records in time order only)."""
    if not records.clock_dropped:
        return []
    n = sum(records.clock_dropped.values())
    where = sorted(records.clock_dropped)
    names = ", ".join(where[:3]) + (f" and {len(where) - 3} more" if len(where) > 3 else "")
    return [f"{n} record(s) left out: the clock did not advance (stepped back up to {records.clock_back_s:.0f} s, "
            f"or repeated a time) in {names}"]


def _rfc3339(times: pd.Series) -> list[str | None]:
    """UTC times as the report's others are written ("...T00:07:09.031004928Z"), None for NaT."""
    return [None if pd.isna(x) else x.isoformat().replace("+00:00", "Z") for x in times]


def navigation_report(params: NavParams, records: FlightRecords, phases: Phases, fixes: Fixes, dr: DeadReckoning,
                      correction: Correction, track: Track, currents: Currents) -> dict:
    dives = phases.dives
    nd = len(dives)
    t = dr.time_s
    pred = _prediction_errors(records, phases, correction, currents, params)
    gx = _last_in_surfacing(dives, phases.surfacings, logged(records, "m_dr_x_ini_err"))
    gy = _last_in_surfacing(dives, phases.surfacings, logged(records, "m_dr_y_ini_err"))
    glider_ini = np.hypot(gx, gy)
    shared = _shares_span(correction)
    rejected = Counter(str(r) for r in fixes.table.reject_reason if r)
    # columns as numpy/lists first: per-dive pandas access costs more than the rest of the report
    left, came_up = dive_step_bounds(dives.i_start.to_numpy(), dives.i_end.to_numpy(), len(t), params.dr_step)
    underwater = (t[came_up] - t[left]).tolist() if nd else []
    cur = currents.table
    closing = cur.closing_error_m.to_numpy()
    t_start, t_end = _rfc3339(cur.t_start), _rfc3339(cur.t_end)
    per_dive = [{
        "dive": d, "t_start": t_start[d], "t_end": t_end[d], "underwater_s": underwater[d],
        "closing_error_m": _num(closing[d]), "prediction_error_m": _num(pred[d]),
        "glider_ini_err_m": _num(glider_ini[d]), "shares_span": bool(shared[d]),
    } for d in range(nd)]
    along = track.along_m
    return {
        "method": params.method,
        "speed_source": dr.speed_source,
        # for a deployment that never logged m_gps_mag_var, the median over its records (the warnings
        # say whence); null where it was logged
        "declination_deg": None if records.has("m_gps_mag_var")
        else float(np.median(dr.declination_deg)) if np.size(dr.declination_deg) else 0.0,
        "parameters": asdict(params),
        "records": int(len(t)),
        "dives": int(nd),
        "surfacings": int(len(phases.surfacings)),
        "fixes": {"total": int(len(fixes.table)), "valid": int(fixes.table.valid.sum()), "rejected": dict(rejected)},
        "surface_fit_outliers": len(correction.fit_outlier_records),
        "distance_over_ground_m": float(along[-1]) if len(along) else 0.0,
        "distance_to_last_fix_m": float(track.to_last_fix_m),
        "distance_through_water_m": dr.through_water_m,
        "closing_error_m": _stats(cur.closing_error_m),
        "prediction_error_m": _stats(pred),
        "glider_ini_err_m": _stats(glider_ini),
        "per_dive": per_dive,
        "clock_dropped": {"records": sum(records.clock_dropped.values()), "largest_step_back_s": records.clock_back_s,
                          "per_segment": records.clock_dropped},
        # no record at all (every log rejected, or none with records): one note, not one per sensor never read
        "warnings": (_clock_warning(records) + fixes.warnings + dr.warnings) if len(records) else
        ["no flight record decoded (every log rejected, or none holding records): the tables are empty"],
        **correction.report,
    }
