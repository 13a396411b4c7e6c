"""The glider's own navigation (gliderlog/nav/glider.py and lmc.py) reproduced from real and simulated logs.

osu684 (mousebrains__dbd2netcdf-python, mission 0133): two ~2.3 h dives with fixes at both ends, all
DR sensors at full resolution, mag var +3.1 deg. k_999 (smerckel__dbdreader/01600001.dcd): a
surface transit (on a vessel, ~14 m/s, x_dr_state 4 throughout: no dive), mag var -18.2 deg.
Figures measured when these tests were written are quoted in the assertions' comments.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gliderlog.nav import deadreckon
from gliderlog.nav import glider as G
from gliderlog.nav import lmc
from gliderlog.nav.arrays import ffill, ffill_bfill, prev_index
from gliderlog.nav.geodesy import geodetic_to_enu_m, magnetic_to_true, nmea_to_deg
from gliderlog.nav.records import FlightRecords, concat_segments

# sensors the glider's navigation needs beyond gliderlog.nav.inputs.NAV_SENSORS
EXTRA = ["m_present_secs_into_mission", "m_gps_x_lmc", "m_gps_y_lmc"]


def _ingest(real_logs: Path, folder: str, tmp_path: Path, glider: str):
    from gliderlog.cli import main
    from gliderlog.nav.inputs import flight_records

    out = tmp_path / folder
    main(["ingest", str(real_logs / folder), "--out", str(out), "--quiet"])
    raws = sorted(out.glob(f"{glider}-*/raw"))
    assert raws, f"no {glider} deployment ingested"
    fr, used = flight_records(raws[0])
    _augment(raws[0], fr, used, EXTRA)
    return fr


def _augment(raw: Path, fr: FlightRecords, used: dict[str, str], names: list[str]) -> None:
    """Add sensors flight_records does not project, aligned on m_present_time."""
    times, cols = [], {n: [] for n in names}
    for name in used.values():
        path = raw / name
        have = set(pq.read_schema(path).names)
        table = pq.read_table(path, columns=["m_present_time", *[n for n in names if n in have]])
        t = table.column("m_present_time").to_numpy(zero_copy_only=False).astype("float64")
        times.append(t)
        for n in names:
            cols[n].append(table.column(n).to_numpy(zero_copy_only=False).astype("float64") if n in have
                           else np.full(len(t), np.nan))
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    k = np.clip(np.searchsorted(t[order], fr.time_s), 0, len(t) - 1)
    assert np.array_equal(t[order][k], fr.time_s)
    for n in names:
        fr.sensors[n] = np.concatenate(cols[n])[order][k]


@pytest.fixture(scope="module")
def osu684(real_logs, tmp_path_factory):
    return _ingest(real_logs, "mousebrains__dbd2netcdf-python", tmp_path_factory.mktemp("osu684"), "osu684")


@pytest.fixture(scope="module")
def k999(real_logs, tmp_path_factory):
    return _ingest(real_logs, "smerckel__dbdreader", tmp_path_factory.mktemp("k999"), "k_999")


def _underwater_logged(fr):
    return (ffill(fr.get("x_dr_state")) == 1) & np.isfinite(fr.get("m_x_lmc"))


# ---------------------------------------------------------------------------------------------
# osu684: the firmware's DR


def test_osu684_firmware_dr_reproduces_m_x_lmc(osu684):
    fr = osu684
    x, y = G.glider_dead_reckoning(fr)  # mission clock, forward step, restarts at m_gps_x/y_lmc
    u = _underwater_logged(fr)
    assert u.sum() > 4000
    err = np.hypot(x - fr.get("m_x_lmc"), y - fr.get("m_y_lmc"))[u]
    # measured: max 0.096 m, 99th percentile 0.048 m, median 0.024 m over 4,141 underwater records
    # (two 2.3 h dives, ~1.3 km travelled each); the residual is the firmware's intra-cycle timing
    # after cycle overruns.
    assert np.max(err) < 0.15
    assert np.median(err) < 0.04
    # the velocity identity itself, record by record (all but the first record of each dive, which
    # logs the stale surface value)
    vx, vy = G.lmc_velocity_mps(fr.get("m_speed"), fr.get("m_heading"), fr.get("m_water_vx"), fr.get("m_water_vy"))
    ok = u & np.isfinite(fr.get("m_vx_lmc"))
    first = np.zeros(len(fr), bool)
    first[G.dive_runs(fr.get("x_dr_state"))[0]] = True
    dv = np.hypot(vx - fr.get("m_vx_lmc"), vy - fr.get("m_vy_lmc"))[ok & ~first]
    assert np.max(dv) < 1e-5


def test_osu684_index_and_clock_conventions_matter(osu684):
    """The backward step, or m_present_time as the clock, are metres off: the conventions are real."""
    fr = osu684
    u = _underwater_logged(fr)

    def worst(**kw):
        x, y = G.glider_dead_reckoning(fr, **kw)
        return float(np.max(np.hypot(x - fr.get("m_x_lmc"), y - fr.get("m_y_lmc"))[u]))

    assert worst() < 0.15
    assert worst(step="backward") > 2.0  # measured 2.9 m
    assert worst(mission_clock_s=fr.time_s) > 1.0  # measured 1.3 m: m_present_time runs 0.06 % fast
    s = fr.get("m_present_secs_into_mission")
    a, b = G.dive_runs(fr.get("x_dr_state"))
    drift = (fr.time_s[b[0]] - fr.time_s[a[0]]) - (s[b[0]] - s[a[0]])
    assert 4.0 < drift < 6.0  # measured 4.73 s over the first 8,210 s dive


def test_osu684_lmc_frame_utm_vs_enu(osu684):
    fr = osu684
    gx, gy = fr.get("m_gps_x_lmc"), fr.get("m_gps_y_lmc")
    o = G.mission_origin_index(fr)
    assert gx[o] == 0.0 and gy[o] == 0.0  # the origin is the first good fix of the mission
    fx, fy = G.glider_fixes_lmc(fr, method="utm")
    ok = np.isfinite(gx) & np.isfinite(fx)
    assert ok.sum() >= 50
    utm = np.hypot(fx - gx, fy - gy)[ok]
    assert np.max(utm) < 1e-3  # measured 6e-5 m: the firmware's LMC is the UTM grid rotated by mag var
    ex, ey = G.glider_fixes_lmc(fr, method="enu")
    enu = np.hypot(ex - gx, ey - gy)[ok]
    dist = np.hypot(gx, gy)[ok]
    # measured: max 9.97 m, median 5.8 m, fixes up to 1.96 km from the origin: pymap3d ENU rotated by
    # mag var misses the UTM grid convergence (0.29 deg here) and scale (0.9997)
    assert 5.0 < np.max(enu) < 15.0
    assert np.max(enu / np.maximum(dist, 1.0)) < 0.0065
    # the round trip lat/lon -> LMC -> lat/lon
    lat, lon = nmea_to_deg(fr.get("m_gps_lat")), nmea_to_deg(fr.get("m_gps_lon"))
    mv = float(ffill(fr.get("m_gps_mag_var"))[o])
    for method in ("utm", "enu"):
        x, y = lmc.latlon_to_lmc_m(lat[ok], lon[ok], lat[o], lon[o], mv, method=method)
        la, lo = lmc.lmc_to_latlon_deg(x, y, lat[o], lon[o], mv, method=method)
        e, n = geodetic_to_enu_m(la, lo, lat[ok], lon[ok])
        assert np.max(np.hypot(e, n)) < 1e-3
    # the firmware's own restarts are reproducible from our conversion alone
    x, y = G.glider_dead_reckoning(fr, restart_x_m=fx, restart_y_m=fy)
    u = _underwater_logged(fr)
    assert np.max(np.hypot(x - fr.get("m_x_lmc"), y - fr.get("m_y_lmc"))[u]) < 0.15


# ---------------------------------------------------------------------------------------------
# osu684: the surfacing bookkeeping


def test_osu684_bookkeeping_chain_reproduces_logged_figures(osu684):
    fr = osu684
    rep = G.glider_surfacing_report(fr)
    assert len(rep) == 2  # the two dives (segments 0 and 2)
    assert list(rep.segment) == ["osu684-2025-038-0-0", "osu684-2025-038-0-2"]

    # from the glider's own DR and fixes: float32 rounding only
    b = G.recompute_surfacing_bookkeeping(fr, fr.get("m_x_lmc"), fr.get("m_y_lmc"), fr.get("m_gps_x_lmc"), fr.get("m_gps_y_lmc"))
    assert len(b) == 2
    np.testing.assert_allclose(b.dr_time_s, rep.m_dr_time, atol=2e-3)  # mission-clock differences
    np.testing.assert_allclose(b.fix_time_s, rep.m_dr_fix_time, atol=2e-3)
    np.testing.assert_allclose(b.dr_surf_x_m, rep.m_dr_surf_x_lmc, atol=1e-4)
    np.testing.assert_allclose(b.ini_err_x_m, rep.m_dr_x_ini_err, atol=1e-3)
    np.testing.assert_allclose(b.ini_err_y_m, rep.m_dr_y_ini_err, atol=1e-3)
    np.testing.assert_allclose(b.water_vx_prev_mps, rep.water_vx_before_mps, atol=1e-7)
    np.testing.assert_allclose(b.water_vx_initial_mps, rep.water_vx_initial_mps, atol=1e-6)
    np.testing.assert_allclose(b.water_vy_initial_mps, rep.water_vy_initial_mps, atol=1e-6)
    # the post-fix is the x_dr_state 3 -> 4 fix, ~12 min after the first (only dive 0's is logged)
    d0, l0 = b.iloc[0], rep.iloc[0]
    assert abs(d0.postfix_time_s - l0.m_dr_postfix_time) < 2e-3  # 734.45 s
    for ours, theirs in (("postfix_drift_x_m", "m_dr_x_postfix_drift"), ("postfix_drift_y_m", "m_dr_y_postfix_drift"),
                         ("ta_postfix_drift_x_m", "m_dr_x_ta_postfix_drift"), ("ta_postfix_drift_y_m", "m_dr_y_ta_postfix_drift"),
                         ("actual_err_x_m", "m_dr_x_actual_err"), ("actual_err_y_m", "m_dr_y_actual_err")):
        assert abs(d0[ours] - l0[theirs]) < 1e-3, (ours, d0[ours], l0[theirs])
    assert abs(d0.water_vx_final_mps - l0.water_vx_after_mps) < 1e-6  # 0.032164
    assert abs(d0.water_vy_final_mps - l0.water_vy_after_mps) < 1e-6  # 0.029438
    assert math.isnan(b.actual_err_x_m.iloc[1]) and math.isnan(rep.m_dr_x_actual_err.iloc[1])  # log ends first
    # the logged figures: DR ~850 m off after 2.3 h (the dive used the previous mission's current)
    assert 800 < rep.dr_ini_err_m.iloc[0] < 900  # 843.7 m
    assert 800 < rep.dr_ini_err_m.iloc[1] < 850  # 820.6 m

    # entirely from our side: our firmware DR and our UTM conversion of m_gps_lat/lon
    fx, fy = G.glider_fixes_lmc(fr)
    x, y = G.glider_dead_reckoning(fr, restart_x_m=fx, restart_y_m=fy)
    c = G.recompute_surfacing_bookkeeping(fr, x, y, fx, fy)
    # the DR residual (<= 0.1 m) carries into ini_err, divided by dr_time into the current
    np.testing.assert_allclose(c.ini_err_x_m, rep.m_dr_x_ini_err, atol=0.1)
    np.testing.assert_allclose(c.ini_err_y_m, rep.m_dr_y_ini_err, atol=0.1)
    assert abs(c.actual_err_x_m.iloc[0] - l0.m_dr_x_actual_err) < 0.1
    np.testing.assert_allclose(c.water_vx_initial_mps, rep.water_vx_initial_mps, atol=2e-5)
    np.testing.assert_allclose(c.water_vy_initial_mps, rep.water_vy_initial_mps, atol=2e-5)
    assert abs(c.water_vx_final_mps.iloc[0] - l0.water_vx_after_mps) < 2e-5


# ---------------------------------------------------------------------------------------------
# "our DR": the true-north dead reckoning of gliderlog/nav/deadreckon.py


def _forward_displacement(time_s, ve, vn, under):
    """deadreckon.cumulative_displacement_m integrates v_i over (t_{i-1}, t_i]; the firmware holds v_i
    over (t_i, t_{i+1}]: feed it the previous record's velocity. Returns D with D[i] = the
    displacement up to the firmware's position at record i (minus that at any restart r: D[i] - D[r])."""
    from gliderlog.nav.deadreckon import cumulative_displacement_m

    t = np.append(time_s, time_s[-1])
    shift = lambda a: np.r_[0.0, a]  # noqa: E731
    de, dn = cumulative_displacement_m(t, shift(ve), shift(vn), np.r_[False, under])
    return de[1:], dn[1:]


def test_our_true_north_dr_reproduces_m_x_lmc(osu684):
    dr = deadreckon
    fr = osu684
    mv = ffill_bfill(fr.get("m_gps_mag_var"))
    s = ffill(fr.get("m_present_secs_into_mission"))
    heading_true = dr.true_heading_rad(fr.get("m_heading"), fr.get("m_gps_mag_var"))
    speed = ffill(fr.get("m_speed"))  # as the firmware: no clamping (osu684 logs no negative speed underwater)
    ve, vn = dr.water_velocity_mps(speed, heading_true)
    ce, cn = magnetic_to_true(np.nan_to_num(ffill(fr.get("m_water_vx"))), np.nan_to_num(ffill(fr.get("m_water_vy"))), mv)
    gx, gy = fr.get("m_gps_x_lmc").copy(), fr.get("m_gps_y_lmc").copy()
    o = G.mission_origin_index(fr)
    gx[:o] = gy[:o] = np.nan
    restart = np.isfinite(gx)
    under = (ffill(fr.get("x_dr_state")) == 1) & ~restart
    de, dn = _forward_displacement(s, ve + ce, vn + cn, under)
    r = np.maximum(prev_index(len(fr), np.flatnonzero(restart)), 0)
    # our displacement in true axes, rotated into LMC (magnetic) axes, added to the restart fix
    c, sn = np.cos(mv), np.sin(mv)
    ex, nx = de - de[r], dn - dn[r]
    x = gx[r] + ex * c + nx * sn
    y = gy[r] - ex * sn + nx * c
    u = _underwater_logged(fr)
    err = np.hypot(x - fr.get("m_x_lmc"), y - fr.get("m_y_lmc"))[u]
    assert np.max(err) < 0.15  # measured 0.096 m, the same as the firmware-convention integration
    # with m_heading taken as true (and the current left in magnetic axes) the DR misses by
    # 2 sin(3.1 deg / 2) x the distance swum: tens to a hundred metres after a dive
    ve2, vn2 = dr.water_velocity_mps(speed, ffill(fr.get("m_heading")))
    de2, dn2 = _forward_displacement(s, ve2 + ffill(fr.get("m_water_vx")), vn2 + ffill(fr.get("m_water_vy")), under)
    x2, y2 = gx[r] + (de2 - de2[r]) * c + (dn2 - dn2[r]) * sn, gy[r] - (de2 - de2[r]) * sn + (dn2 - dn2[r]) * c
    err2 = np.hypot(x2 - fr.get("m_x_lmc"), y2 - fr.get("m_y_lmc"))[u]
    assert np.max(err2) > 50.0  # measured 127 m


def test_k999_true_north_makes_dr_land_on_the_fixes(k999):
    """k_999 never dives (a vessel transit, x_dr_state 4), so there is no compass DR to check. What it
    does have is the glider's LMC velocity (m_vx/vy_lmc, magnetic axes, from GPS) and true fixes at
    mag var -18.2 deg. Fed to our true-north DR as speed + magnetic heading, it lands near the true
    (pymap3d ENU) fixes; the same DR taking the magnetic heading as true misses by kilometres."""
    dr = deadreckon
    fr = k999
    lat, lon = nmea_to_deg(fr.get("m_gps_lat")), nmea_to_deg(fr.get("m_gps_lon"))
    ok = np.isfinite(lat) & np.isfinite(fr.get("m_gps_x_lmc")) & (fr.get("m_gps_status") == 0)
    idx = np.flatnonzero(ok)
    assert len(idx) > 200
    mv = float(ffill_bfill(fr.get("m_gps_mag_var"))[idx[0]])
    assert abs(math.degrees(mv) + 18.2) < 0.05
    # the frame: UTM about the implied origin reproduces m_gps_x_lmc; ENU rotated by mag var does not
    olat, olon = lmc.estimate_lmc_origin_deg(lat[idx], lon[idx], fr.get("m_gps_x_lmc")[idx], fr.get("m_gps_y_lmc")[idx], mv)
    ux, uy = lmc.latlon_to_lmc_m(lat[idx], lon[idx], olat, olon, mv, method="utm")
    utm_res = np.hypot(ux - fr.get("m_gps_x_lmc")[idx], uy - fr.get("m_gps_y_lmc")[idx])
    assert np.max(utm_res) < 0.01  # measured 7e-4 m over 2.3-14.3 km from the origin (ENU: 85 m)
    # DR: speed and magnetic heading of the glider's LMC velocity, true heading = magnetic - mag var
    vx, vy = ffill(fr.get("m_vx_lmc")), ffill(fr.get("m_vy_lmc"))
    speed = np.hypot(vx, vy)
    heading_mag = np.arctan2(vx, vy)
    s = ffill(fr.get("m_present_secs_into_mission"))
    moving = np.zeros(len(fr), bool)
    moving[idx[0]:idx[-1]] = True
    e_fix, n_fix = geodetic_to_enu_m(lat[idx], lon[idx], lat[idx[0]], lon[idx[0]])
    travelled = float(np.hypot(e_fix[-1], n_fix[-1]))

    def miss(heading):
        ve, vn = dr.water_velocity_mps(speed, heading)
        de, dn = _forward_displacement(s, ve, vn, moving)
        return np.hypot(de[idx] - de[idx[0]] - e_fix, dn[idx] - dn[idx[0]] - n_fix)

    true_miss = miss(dr.true_heading_rad(heading_mag, fr.get("m_gps_mag_var")))
    as_if_true = miss(heading_mag)
    # measured: travelled 12.4 km; true axes miss 81 m at most (0.7 %, the GPS velocity's own
    # error), magnetic-as-true misses 3.85 km at the end (~2 sin(9.1 deg) x 12.4 km)
    assert travelled > 10_000
    assert np.max(true_miss) < 0.015 * travelled
    assert as_if_true[-1] > 0.25 * travelled
    assert as_if_true[-1] > 10 * true_miss[-1]


# ---------------------------------------------------------------------------------------------
# the simulator follows the firmware: its logged DR, bookkeeping and currents are what this module's
# firmware model (fitted to osu684 above) computes from the simulated sensors


@pytest.fixture(scope="module")
def sim_records():
    from gliderlog.simulate.mission import simulate_mission

    m = simulate_mission(1.5, 21, p_descent_fix=0.5)
    parts = [(seg.name, seg.flight.columns["m_present_time"], dict(seg.flight.columns)) for seg in m.segments]
    return m, concat_segments(parts)


def test_simulator_follows_the_firmware(sim_records):
    m, fr = sim_records
    # DR: the firmware model's defaults (mission clock, forward step, restarts at m_gps_x/y_lmc)
    x, y = G.glider_dead_reckoning(fr)
    u = _underwater_logged(fr)
    assert u.sum() > 1000
    err = np.hypot(x - fr.get("m_x_lmc"), y - fr.get("m_y_lmc"))[u]
    assert np.max(err) < 0.01  # measured 1.0 mm: float32 storage only (osu684: 0.096 m)
    vx, vy = G.lmc_velocity_mps(fr.get("m_speed"), fr.get("m_heading"), fr.get("m_water_vx"), fr.get("m_water_vy"))
    assert np.max(np.hypot(vx - fr.get("m_vx_lmc"), vy - fr.get("m_vy_lmc"))[u]) < 1e-5
    # ... and the other conventions are measurably not the simulator's
    xb, yb = G.glider_dead_reckoning(fr, step="backward")
    assert np.max(np.hypot(xb - fr.get("m_x_lmc"), yb - fr.get("m_y_lmc"))[u]) > 20 * np.max(err)  # measured 0.22 m
    # a fix logged on an underwater record restarts the DR there (as on osu684)
    under_fix = u & np.isfinite(fr.get("m_gps_x_lmc"))
    assert under_fix.sum() >= 3
    assert np.all(fr.get("m_x_lmc")[under_fix] == fr.get("m_gps_x_lmc")[under_fix])
    # the frame: our UTM conversion of m_gps_lat/lon reproduces m_gps_x/y_lmc; ENU rotated by the mag var does not
    gx, gy = fr.get("m_gps_x_lmc"), fr.get("m_gps_y_lmc")
    fx, fy = G.glider_fixes_lmc(fr, method="utm")
    ok = np.isfinite(gx) & np.isfinite(fx)
    assert ok.sum() >= 50
    assert np.max(np.hypot(fx - gx, fy - gy)[ok]) < 0.01  # measured 1.0 mm (float32)
    ex, ey = G.glider_fixes_lmc(fr, method="enu")
    assert np.max(np.hypot(ex - gx, ey - gy)[ok]) > 10.0  # grid convergence 0.36 deg here: measured 138 m at ~22 km
    # the surfacing chain recomputed from our DR and the accepted fixes reproduces the logged one
    rep = G.glider_surfacing_report(fr)
    b = G.recompute_surfacing_bookkeeping(fr, x, y, gx, gy)
    assert len(rep) == len(b) >= 5
    both = np.isfinite(rep.m_dr_x_actual_err.to_numpy())
    assert both.sum() >= 5
    np.testing.assert_allclose(b.dr_time_s, rep.m_dr_time, atol=2e-3)
    np.testing.assert_allclose(b.fix_time_s, rep.m_dr_fix_time, atol=2e-3)
    np.testing.assert_allclose(b.postfix_time_s[both], rep.m_dr_postfix_time[both], atol=2e-3)
    np.testing.assert_allclose(b.dr_surf_x_m, rep.m_dr_surf_x_lmc, atol=0.01)
    np.testing.assert_allclose(b.dr_surf_y_m, rep.m_dr_surf_y_lmc, atol=0.01)
    np.testing.assert_allclose(b.ini_err_x_m, rep.m_dr_x_ini_err, atol=0.01)
    np.testing.assert_allclose(b.ini_err_y_m, rep.m_dr_y_ini_err, atol=0.01)
    np.testing.assert_allclose(b.actual_err_x_m[both], rep.m_dr_x_actual_err[both], atol=0.01)
    np.testing.assert_allclose(b.actual_err_y_m[both], rep.m_dr_y_actual_err[both], atol=0.01)
    np.testing.assert_allclose(b.water_vx_initial_mps, rep.water_vx_initial_mps, atol=1e-6)
    np.testing.assert_allclose(b.water_vy_initial_mps, rep.water_vy_initial_mps, atol=1e-6)
    np.testing.assert_allclose(b.water_vx_final_mps[both], rep.water_vx_after_mps[both], atol=1e-6)  # measured 1e-7
    np.testing.assert_allclose(b.water_vy_final_mps[both], rep.water_vy_after_mps[both], atol=1e-6)
    # the glider's underwater m_lat/m_lon is its LMC position back through the same frame
    o = G.mission_origin_index(fr)
    lat, lon = nmea_to_deg(fr.get("m_gps_lat")), nmea_to_deg(fr.get("m_gps_lon"))
    mv = m.params["mag_var_rad"]
    la, lo = lmc.lmc_to_latlon_deg(fr.get("m_x_lmc")[u], fr.get("m_y_lmc")[u], lat[o], lon[o], mv)
    e, n = geodetic_to_enu_m(nmea_to_deg(fr.get("m_lat")[u]), nmea_to_deg(fr.get("m_lon")[u]), la, lo)
    assert np.max(np.hypot(e, n)) < 0.01
