"""The glider's own navigation, reproduced from its logged sensors (SLOCUM.md section 4).

What the Slocum flight computer computes on board, as pure vectorised numpy, so that navigation can
put its own figures beside the glider's: the LMC dead reckoning (`m_x_lmc/m_y_lmc`) and the
surfacing bookkeeping that turns the dive's DR error into the next `m_water_vx/vy`; the LMC frame
itself (lat/lon <-> LMC) is `gliderlog.nav.lmc`. Conventions measured on the real full-resolution osu684 flight files
(mousebrains__dbd2netcdf-python, mission 0133; tests/test_nav_glider_real.py):

* **Velocity** `m_vx_lmc = m_speed sin(m_heading) + m_water_vx`, `m_vy_lmc = m_speed cos(m_heading)
  + m_water_vy`, from the same record's values carried forward (matches to 1e-5 m/s on every
  underwater record but the first of a dive, which logs the stale surface value).
* **Clock.** The firmware's DR clock is `m_present_secs_into_mission`, not `m_present_time`: the
  latter runs ~0.06 % faster (4.002 s per 4 s cycle; ~4.9 s over a 2.3 h dive). `m_dr_time`,
  `m_dr_fix_time` and `m_dr_postfix_time` are differences of the mission clock too (to float32).
* **Step.** Forward Euler with the record's velocity held over the cycle that *follows* it:
  `x_i = x_{i-1} + vx_i (s_{i+1} - s_i)` (s = mission clock), so the logged position is where the
  glider will be at the next record. The backward form `vx_i (s_i - s_{i-1})` is metres off around
  long cycles; the forward form leaves 2-10 cm after a 2.3 h dive (the firmware's internal time of
  the DR update slips within a cycle after overruns; that is the residual).
* **Restart.** Wherever the glider has an accepted fix it sets `m_x_lmc = m_gps_x_lmc` (also on the
  first underwater record when a fix is logged there); integration runs only while
  `x_dr_state == 1` (underwater); in between it holds.
* **Frame.** The UTM grid about the mission's first good fix, rotated by `m_gps_mag_var` (`gliderlog.nav.lmc`).
* **Bookkeeping** at each surfacing (end of an `x_dr_state == 1` run): `m_dr_time = s[surf] -
  s[first underwater record]`; `m_dr_surf_x_lmc` = DR of the last underwater record; the fix is the
  record where the state turns 3 (`m_dr_fix_time = s[fix] - s[surf]`, `m_dr_x_ini_err = fix -
  surf`, `m_water_vx = prev + ini_err / dr_time`); the post-fix is the record where it turns 4 (not
  the next fix: osu684 waits ~12 minutes), `m_dr_x_postfix_drift = postfix - fix`,
  `m_dr_x_ta_postfix_drift = -drift fix_time / postfix_time`, `m_dr_x_actual_err = ini_err + ta`,
  final `m_water_vx = prev + actual_err / dr_time`; prev = the value the dive used.

Units are in the names: `_s` seconds, `_m` metres, `_mps` m/s, `_rad`, `_deg`. x/y are LMC axes
(x = magnetic east, y = magnetic north).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from gliderlog.nav.arrays import ffill, prev_index, runs
from gliderlog.nav.lmc import latlon_to_lmc_m
from gliderlog.nav.records import FlightRecords

__all__ = [
    "UNDERWATER_STATE",
    "firmware_steps_s",
    "lmc_velocity_mps",
    "firmware_dead_reckon_lmc",
    "glider_fixes_lmc",
    "mission_origin_index",
    "dive_runs",
    "glider_dead_reckoning",
    "recompute_surfacing_bookkeeping",
    "glider_surfacing_report",
]

UNDERWATER_STATE = 1  # x_dr_state: 0 mission start, 1 underwater, 2 awaiting fix, 3 awaiting post-fix, 4 awaiting dive

# ---------------------------------------------------------------------------------------------
# dead reckoning


def firmware_steps_s(time_s, mission_clock_s=None, *, step: str = "forward") -> np.ndarray:
    """The time step (s) each record's velocity is integrated over.

    step="forward" (real firmware): dt_i = s_{i+1} - s_i; "backward" (the simulator's old scheme):
    dt_i = s_i - s_{i-1}. s = `mission_clock_s` (m_present_secs_into_mission, carried forward)
    where given and increasing, else `time_s` (a new mission resets the mission clock). The open
    end (last record forward, first backward) takes 0.
    """
    t = np.asarray(time_s, "float64")
    n = len(t)
    if n == 0:
        return t.copy()
    dt_t = np.diff(t)
    dt = dt_t
    if mission_clock_s is not None:
        s = np.asarray(mission_clock_s, "float64")
        ds = np.diff(s)
        ok = np.isfinite(s[1:]) & np.isfinite(s[:-1]) & (ds > 0)
        dt = np.where(ok, ds, dt_t)
    if step == "forward":
        return np.concatenate([dt, [0.0]])
    if step == "backward":
        return np.concatenate([[0.0], dt])
    raise ValueError(f"step must be 'forward' or 'backward', not {step!r}")


def lmc_velocity_mps(m_speed_mps, m_heading_rad, m_water_vx_mps, m_water_vy_mps) -> tuple[np.ndarray, np.ndarray]:
    """(vx, vy) in LMC (magnetic) axes, m/s: m_speed (sin, cos)(m_heading) + m_water_v, each sensor
    carried forward as the glider holds it. The firmware does not clamp negative m_speed, nor does
    this. A current never logged counts as 0; speed/heading unknown give NaN."""
    sp = ffill(m_speed_mps)
    hd = ffill(m_heading_rad)
    wx = np.nan_to_num(ffill(m_water_vx_mps))
    wy = np.nan_to_num(ffill(m_water_vy_mps))
    return sp * np.sin(hd) + wx, sp * np.cos(hd) + wy


def firmware_dead_reckon_lmc(steps_s, vx_mps, vy_mps, underwater, restart_x_m, restart_y_m) -> tuple[np.ndarray, np.ndarray]:
    """The glider's LMC dead reckoning, (x_m, y_m) per record.

    Where `restart_x_m/restart_y_m` are finite (a fix in LMC) the position is set to them; from
    there each later `underwater` record adds v_i * steps_s[i] (`firmware_steps_s`); other records
    hold the position. NaN before the first restart, and where a velocity is unknown (until the
    next restart). Cumulative sums make each restart a difference of two entries (no loop).
    """
    vx = np.asarray(vx_mps, "float64")
    vy = np.asarray(vy_mps, "float64")
    rx = np.asarray(restart_x_m, "float64")
    ry = np.asarray(restart_y_m, "float64")
    n = len(vx)
    restart = np.isfinite(rx) & np.isfinite(ry)
    w = np.where(np.asarray(underwater, bool) & ~restart, np.asarray(steps_s, "float64"), 0.0)
    with np.errstate(invalid="ignore"):
        cx = np.cumsum(np.where(w != 0, vx * w, 0.0))
        cy = np.cumsum(np.where(w != 0, vy * w, 0.0))
        bad = np.cumsum((w != 0) & ~(np.isfinite(vx) & np.isfinite(vy)))
    r = prev_index(n, np.flatnonzero(restart))
    has = r >= 0
    rr = np.maximum(r, 0)
    x = np.where(has, rx[rr] + cx - cx[rr], np.nan)
    y = np.where(has, ry[rr] + cy - cy[rr], np.nan)
    unknown = has & (bad != bad[rr])
    x[unknown] = np.nan
    y[unknown] = np.nan
    return x, y


# ---------------------------------------------------------------------------------------------
# working on a deployment's FlightRecords


def mission_origin_index(fr: FlightRecords) -> int:
    """Index of the first good fix (m_gps_status 0, a valid position) that is not the first record
    of its segment file (that record repeats the previous file's values, SLOCUM.md section 2.5).
    -1 if there is none."""
    from gliderlog.nav.geodesy import position_reject_reason

    ok = position_reject_reason(fr.get("m_gps_lat"), fr.get("m_gps_lon")) == ""
    status = fr.get("m_gps_status")
    ok &= ~np.isfinite(status) | (status == 0)
    first_of_segment = np.r_[True, fr.segment[1:] != fr.segment[:-1]] if len(fr) else np.zeros(0, bool)
    idx = np.flatnonzero(ok & ~first_of_segment)
    return int(idx[0]) if len(idx) else -1


def glider_fixes_lmc(fr: FlightRecords, *, origin_index: int | None = None, method: str = "utm",
                     mag_var_rad: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Good fixes (status 0, valid position, not a segment's repeated first record) in the glider's
    LMC: (x_m, y_m) per record, NaN where there is none. Origin: `origin_index` (default
    `mission_origin_index`); mag var: `mag_var_rad` or m_gps_mag_var at the origin (carried)."""
    from gliderlog.nav.geodesy import nmea_to_deg, position_reject_reason

    n = len(fr)
    o = mission_origin_index(fr) if origin_index is None else origin_index
    if o < 0:
        return np.full(n, np.nan), np.full(n, np.nan)
    lat = nmea_to_deg(fr.get("m_gps_lat"))
    lon = nmea_to_deg(fr.get("m_gps_lon"))
    if mag_var_rad is None:
        mv = ffill(fr.get("m_gps_mag_var"))[o]
        mag_var_rad = float(mv) if np.isfinite(mv) else 0.0
    status = fr.get("m_gps_status")
    ok = (position_reject_reason(fr.get("m_gps_lat"), fr.get("m_gps_lon")) == "") & (~np.isfinite(status) | (status == 0))
    ok &= np.r_[False, fr.segment[1:] == fr.segment[:-1]] if n else ok
    ok &= np.arange(n) >= o
    x = np.full(n, np.nan)
    y = np.full(n, np.nan)
    x[ok], y[ok] = latlon_to_lmc_m(lat[ok], lon[ok], float(lat[o]), float(lon[o]), mag_var_rad, method=method)
    return x, y


def dive_runs(x_dr_state) -> tuple[np.ndarray, np.ndarray]:
    """(first_index, surfacing_index) of every run of x_dr_state == 1 (carried forward);
    surfacing_index is the first record after the run (== len when the log ends underwater)."""
    return runs(ffill(x_dr_state) == UNDERWATER_STATE)


def glider_dead_reckoning(fr: FlightRecords, *, mission_clock_s=None, restart_x_m=None, restart_y_m=None,
                          step: str = "forward") -> tuple[np.ndarray, np.ndarray]:
    """The glider's own DR (x_m, y_m in LMC) over a deployment, from m_speed, m_heading,
    m_water_vx/vy and x_dr_state. Clock: `mission_clock_s`, else the m_present_secs_into_mission
    sensor when present, else time_s. Restarts: given, else m_gps_x/y_lmc when logged, else our
    `glider_fixes_lmc` (UTM method)."""
    if mission_clock_s is None and fr.has("m_present_secs_into_mission"):
        mission_clock_s = ffill(fr.get("m_present_secs_into_mission"))
    steps = firmware_steps_s(fr.time_s, mission_clock_s, step=step)
    vx, vy = lmc_velocity_mps(fr.get("m_speed"), fr.get("m_heading"), fr.get("m_water_vx"), fr.get("m_water_vy"))
    if restart_x_m is None:
        if fr.has("m_gps_x_lmc"):
            restart_x_m, restart_y_m = fr.get("m_gps_x_lmc").copy(), fr.get("m_gps_y_lmc").copy()
            o = mission_origin_index(fr)
            restart_x_m[: max(o, 0)] = np.nan  # before the origin: another mission's frame
            restart_y_m[: max(o, 0)] = np.nan
        else:
            restart_x_m, restart_y_m = glider_fixes_lmc(fr)
    underwater = ffill(fr.get("x_dr_state")) == UNDERWATER_STATE
    return firmware_dead_reckon_lmc(steps, vx, vy, underwater, restart_x_m, restart_y_m)


def _first(mask: np.ndarray, lo: int, hi: int) -> int:
    k = np.flatnonzero(mask[lo:hi])
    return lo + int(k[0]) if len(k) else -1


def recompute_surfacing_bookkeeping(fr: FlightRecords, dr_x_m, dr_y_m, fix_x_m, fix_y_m, *,
                                    mission_clock_s=None, water_vx_mps=None, water_vy_mps=None) -> pd.DataFrame:
    """The firmware's surfacing chain recomputed, one row per surfacing (end of a dive run).

    dr_x/y_m: the DR positions (ours or m_x/y_lmc); fix_x/y_m: fixes in LMC (NaN elsewhere).
    The fix / post-fix are the records where x_dr_state turns 3 / 4 (carrying a fix); without
    x_dr_state, the first fix after surfacing and the last before the next dive. prev water
    velocity = the carried m_water_vx/vy (or the arrays given) on the dive's last record.
    Columns (LMC, magnetic axes): dive_start_index, surface_index, fix_index, postfix_index,
    dr_time_s, dr_surf_x_m, dr_surf_y_m, fix_time_s, fix_x_m, fix_y_m, ini_err_x_m, ini_err_y_m,
    postfix_time_s, postfix_x_m, postfix_y_m, postfix_drift_x_m, postfix_drift_y_m,
    ta_postfix_drift_x_m, ta_postfix_drift_y_m, actual_err_x_m, actual_err_y_m,
    water_vx_prev_mps, water_vy_prev_mps, water_vx_initial_mps, water_vy_initial_mps,
    water_vx_final_mps, water_vy_final_mps. NaN where a step did not happen.
    """
    n = len(fr)
    if mission_clock_s is None and fr.has("m_present_secs_into_mission"):
        mission_clock_s = ffill(fr.get("m_present_secs_into_mission"))
    clock = np.asarray(fr.time_s if mission_clock_s is None else mission_clock_s, "float64")
    state = ffill(fr.get("x_dr_state"))
    have_state = np.isfinite(state).any()
    wx = ffill(fr.get("m_water_vx") if water_vx_mps is None else water_vx_mps)
    wy = ffill(fr.get("m_water_vy") if water_vy_mps is None else water_vy_mps)
    fx, fy = np.asarray(fix_x_m, "float64"), np.asarray(fix_y_m, "float64")
    dx, dy = np.asarray(dr_x_m, "float64"), np.asarray(dr_y_m, "float64")
    has_fix = np.isfinite(fx) & np.isfinite(fy)
    prev_state = np.r_[np.nan, state[:-1]]
    turns3 = has_fix & (state == 3) & (prev_state != 3)
    turns4 = has_fix & (state == 4) & (prev_state == 3)
    starts, ends = dive_runs(fr.get("x_dr_state"))
    rows = []
    for k, (a, s) in enumerate(zip(starts, ends)):
        if s >= n:
            continue
        nxt = int(starts[k + 1]) if k + 1 < len(starts) else n
        row = dict(dive_start_index=int(a), surface_index=int(s), fix_index=-1, postfix_index=-1)
        dr_time = clock[s] - clock[a]
        sx, sy = dx[s - 1], dy[s - 1]
        px, py = wx[s - 1], wy[s - 1]
        row.update(dr_time_s=dr_time, dr_surf_x_m=sx, dr_surf_y_m=sy, water_vx_prev_mps=px, water_vy_prev_mps=py)
        f = _first(turns3, s, nxt) if have_state else _first(has_fix, s, nxt)
        g = -1
        if f >= 0:
            if have_state:
                g = _first(turns4, f + 1, nxt)
            else:
                later = np.flatnonzero(has_fix[f + 1:nxt])
                g = f + 1 + int(later[-1]) if len(later) else -1
        nan = np.nan
        fix_time = ix = iy = nan
        if f >= 0:
            fix_time = clock[f] - clock[s]
            ix, iy = fx[f] - sx, fy[f] - sy
            row.update(fix_index=f, fix_x_m=fx[f], fix_y_m=fy[f])
        row.update(fix_time_s=fix_time, ini_err_x_m=ix, ini_err_y_m=iy,
                   water_vx_initial_mps=px + ix / dr_time, water_vy_initial_mps=py + iy / dr_time)
        post_time = ddx = ddy = tax = tay = ax = ay = nan
        if g >= 0:
            post_time = clock[g] - clock[f]
            ddx, ddy = fx[g] - fx[f], fy[g] - fy[f]
            tax, tay = -ddx * fix_time / post_time, -ddy * fix_time / post_time
            ax, ay = ix + tax, iy + tay
            row.update(postfix_index=g, postfix_x_m=fx[g], postfix_y_m=fy[g])
        row.update(postfix_time_s=post_time, postfix_drift_x_m=ddx, postfix_drift_y_m=ddy,
                   ta_postfix_drift_x_m=tax, ta_postfix_drift_y_m=tay, actual_err_x_m=ax, actual_err_y_m=ay,
                   water_vx_final_mps=px + ax / dr_time, water_vy_final_mps=py + ay / dr_time)
        rows.append(row)
    cols = ["dive_start_index", "surface_index", "fix_index", "postfix_index", "dr_time_s", "dr_surf_x_m",
            "dr_surf_y_m", "fix_time_s", "fix_x_m", "fix_y_m", "ini_err_x_m", "ini_err_y_m", "postfix_time_s",
            "postfix_x_m", "postfix_y_m", "postfix_drift_x_m", "postfix_drift_y_m", "ta_postfix_drift_x_m",
            "ta_postfix_drift_y_m", "actual_err_x_m", "actual_err_y_m", "water_vx_prev_mps", "water_vy_prev_mps",
            "water_vx_initial_mps", "water_vy_initial_mps", "water_vx_final_mps", "water_vy_final_mps"]
    return pd.DataFrame(rows, columns=cols)


def glider_surfacing_report(fr: FlightRecords) -> pd.DataFrame:
    """The glider's own logged figures, one row per surfacing (end of an x_dr_state == 1 run).

    Columns: surface_index, dive_start_time_s, surface_time_s (m_present_time), segment (name),
    m_dr_time, m_dr_surf_x_lmc, m_dr_surf_y_lmc, m_dr_fix_time, m_gps_fix_x_lmc, m_gps_fix_y_lmc,
    m_dr_x_ini_err, m_dr_y_ini_err, m_dr_postfix_time, m_dr_x_postfix_drift, m_dr_y_postfix_drift,
    m_dr_x_ta_postfix_drift, m_dr_y_ta_postfix_drift, m_dr_x_actual_err, m_dr_y_actual_err,
    water_vx_before_mps / water_vy_before_mps (the current the dive used), water_vx_initial_mps
    (after the first fix), water_vx_after_mps (what the next dive uses: the carried value at the
    next dive's start, or the log's end), dr_ini_err_m / dr_actual_err_m (magnitudes).
    Each m_dr_* figure is the first value in the surface window that is not the firmware's reset
    (m_dr_time > 0, fix/postfix time >= 0); NaN when the window does not log it (e.g. the log ends
    before the post-fix). Figures are in LMC (magnetic) axes.
    """
    n = len(fr)
    starts, ends = dive_runs(fr.get("x_dr_state"))
    wx, wy = ffill(fr.get("m_water_vx")), ffill(fr.get("m_water_vy"))
    dr_time = fr.get("m_dr_time")
    fix_time = fr.get("m_dr_fix_time")
    post_time = fr.get("m_dr_postfix_time")
    rows = []
    for k, (a, s) in enumerate(zip(starts, ends)):
        if s >= n:
            continue
        nxt = int(starts[k + 1]) if k + 1 < len(starts) else n
        row = dict(surface_index=int(s), dive_start_time_s=float(fr.time_s[a]), surface_time_s=float(fr.time_s[s]),
                   segment=fr.segment_names[int(fr.segment[s])] if fr.segment_names else "")
        i = _first(np.nan_to_num(dr_time, nan=-1.0) > 0, s, nxt)
        for name in ("m_dr_time", "m_dr_surf_x_lmc", "m_dr_surf_y_lmc"):
            row[name] = fr.get(name)[i] if i >= 0 else np.nan
        f = _first(np.nan_to_num(fix_time, nan=-1.0) >= 0, s, nxt)
        for name in ("m_dr_fix_time", "m_gps_fix_x_lmc", "m_gps_fix_y_lmc", "m_dr_x_ini_err", "m_dr_y_ini_err"):
            row[name] = fr.get(name)[f] if f >= 0 else np.nan
        g = _first(np.nan_to_num(post_time, nan=-1.0) >= 0, s, nxt)
        for name in ("m_dr_postfix_time", "m_dr_x_postfix_drift", "m_dr_y_postfix_drift", "m_dr_x_ta_postfix_drift",
                     "m_dr_y_ta_postfix_drift", "m_dr_x_actual_err", "m_dr_y_actual_err"):
            row[name] = fr.get(name)[g] if g >= 0 else np.nan
        row.update(water_vx_before_mps=wx[s - 1], water_vy_before_mps=wy[s - 1],
                   water_vx_initial_mps=wx[f] if f >= 0 else np.nan, water_vy_initial_mps=wy[f] if f >= 0 else np.nan,
                   water_vx_after_mps=wx[nxt - 1], water_vy_after_mps=wy[nxt - 1])
        row["dr_ini_err_m"] = math.hypot(row["m_dr_x_ini_err"], row["m_dr_y_ini_err"])
        row["dr_actual_err_m"] = math.hypot(row["m_dr_x_actual_err"], row["m_dr_y_actual_err"])
        rows.append(row)
    cols = ["surface_index", "dive_start_time_s", "surface_time_s", "segment", "m_dr_time", "m_dr_surf_x_lmc",
            "m_dr_surf_y_lmc", "m_dr_fix_time", "m_gps_fix_x_lmc", "m_gps_fix_y_lmc", "m_dr_x_ini_err",
            "m_dr_y_ini_err", "m_dr_postfix_time", "m_dr_x_postfix_drift", "m_dr_y_postfix_drift",
            "m_dr_x_ta_postfix_drift", "m_dr_y_ta_postfix_drift", "m_dr_x_actual_err", "m_dr_y_actual_err",
            "water_vx_before_mps", "water_vy_before_mps", "water_vx_initial_mps", "water_vy_initial_mps",
            "water_vx_after_mps", "water_vy_after_mps", "dr_ini_err_m", "dr_actual_err_m"]
    return pd.DataFrame(rows, columns=cols)
