"""Mission physics of the simulator: behaviour a navigation benchmark relies on.

Checked on the tables exactly as the writers receive them: the SLOCUM.md section 4 identities,
the heading convention, dive geometry, surface intervals and GPS errors, and the truth contracts.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pymap3d as pm
import pytest

from gliderlog.nav.lmc import latlon_to_lmc_m, lmc_to_latlon_deg
from gliderlog.simulate.gps import enu_to_lmc, nmea_to_deg
from gliderlog.simulate.mission import FLIGHT_SENSORS, SCIENCE_SENSORS, simulate_mission

TRUTH_COLUMNS = ["time", "lat", "lon", "north_m", "east_m", "depth_m", "current_u_mps", "current_v_mps"]


def flight_frame(mission) -> pd.DataFrame:
    df = pd.concat([pd.DataFrame(s.flight.columns) for s in mission.segments], ignore_index=True)
    for key in ("underwater", "dive", "segment", "mission", "heading_true_rad", "speed_true_mps", "pitch_true_rad"):
        df["aux_" + key] = mission.aux[key].to_numpy()
    return df


def wrap_pi(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def mission():
    return simulate_mission(2.0, 7)


@pytest.fixture(scope="module")
def flight(mission):
    return flight_frame(mission)


@pytest.fixture(scope="module")
def ideal():
    return simulate_mission(1.0, 7, ideal=True)


# ---- shape and contracts ---------------------------------------------------------------------

def test_deterministic_per_seed():
    a, b, c = simulate_mission(0.5, 11), simulate_mission(0.5, 11), simulate_mission(0.5, 12)
    assert [s.name for s in a.segments] == [s.name for s in b.segments]
    for sa, sb in zip(a.segments, b.segments):
        assert sa.flight.header == sb.flight.header and sa.science.header == sb.science.header
        for tab_a, tab_b in ((sa.flight, sb.flight), (sa.science, sb.science)):
            for name, col in tab_a.columns.items():
                np.testing.assert_array_equal(col, tab_b.columns[name], err_msg=name)
    pd.testing.assert_frame_equal(a.truth, b.truth)
    pd.testing.assert_frame_equal(a.truth_currents, b.truth_currents)
    assert not np.array_equal(a.truth["lat"].to_numpy()[:500], c.truth["lat"].to_numpy()[:500])


def test_truth_tables_contract(mission, flight):
    truth = mission.truth
    assert list(truth.columns) == TRUTH_COLUMNS
    assert str(truth["time"].dtype) == "datetime64[ns, UTC]"
    assert len(truth) == len(flight)
    t = flight["m_present_time"].to_numpy()
    np.testing.assert_allclose(truth["time"].astype("int64").to_numpy() / 1e9, t, atol=1e-6)
    assert np.all(np.diff(t) > 0)
    # north/east are pymap3d geodetic -> ENU anchored at the start
    p = mission.params
    e, n, _ = pm.geodetic2enu(truth["lat"], truth["lon"], 0.0, p["start_lat"], p["start_lon"], 0.0)
    np.testing.assert_allclose(truth["east_m"], e, atol=1e-3)
    np.testing.assert_allclose(truth["north_m"], n, atol=1e-3)
    assert abs(truth["north_m"].iloc[0]) < 1e-6 and abs(truth["east_m"].iloc[0]) < 1e-6
    # the truth moves by through-water velocity + the current column, each record's held over the
    # cycle after it (the firmware's rule), in the local true axes (headings from local north)
    dt = np.diff(t)
    u = flight["aux_speed_true_mps"].to_numpy()[:-1]
    th = flight["aux_heading_true_rad"].to_numpy()[:-1]
    de = (u * np.sin(th) + truth["current_u_mps"].to_numpy()[:-1]) * dt
    dn = (u * np.cos(th) + truth["current_v_mps"].to_numpy()[:-1]) * dt
    lat, lon = truth["lat"].to_numpy(), truth["lon"].to_numpy()
    step_e, step_n, _ = pm.geodetic2enu(lat[1:], lon[1:], 0.0, lat[:-1], lon[:-1], 0.0)
    np.testing.assert_allclose(step_e, de, atol=1e-5)
    np.testing.assert_allclose(step_n, dn, atol=1e-5)
    # ... not the start plane's north: 20 km east of the start that is 2.3 mrad off (3 mm a step)
    far = np.abs(truth["east_m"].to_numpy()[:-1]) > 15e3
    if far.any():
        assert np.max(np.abs(np.diff(truth["east_m"]) - de)[far]) > 1e-3
    tc = mission.truth_currents
    assert list(tc.columns) == ["dive", "t_start", "t_end", "u_mps", "v_mps"]
    assert str(tc["t_start"].dtype) == "datetime64[ns, UTC]" and str(tc["t_end"].dtype) == "datetime64[ns, UTC]"
    assert tc["dive"].tolist() == list(range(len(mission.segments)))


def test_segments_names_headers_and_sensor_sizes(mission):
    segs = mission.segments
    assert len(segs) >= 8
    for i, s in enumerate(segs):
        assert re.fullmatch(r"sim_unit_01-\d{4}-\d{3}-\d+-\d+", s.name)
        assert s.name.split("-")[-1] == str(s.number)  # not zero padded
        assert re.fullmatch(r"\d{8}", s.eight3) and int(s.eight3[4:]) == s.number
        for tab, ext in ((s.flight, "dbd"), (s.science, "ebd")):
            h = tab.header
            assert h["the8x3_filename"] == s.eight3 and h["full_filename"] == s.name
            assert h["filename_extension"] == ext and h["mission_name"]
            assert re.fullmatch(r"[A-Z][a-z]{2}_[A-Z][a-z]{2}_[_\d]\d_\d\d:\d\d:\d\d_\d{4}", h["fileopen_time"])
        t0 = s.flight.columns["m_present_time"][0]
        assert s.flight.header["fileopen_time"] == pd.Timestamp(t0, unit="s").strftime("%a_%b_") + \
            f"{pd.Timestamp(t0, unit='s').day:2d}".replace(" ", "_") + pd.Timestamp(t0, unit="s").strftime("_%H:%M:%S_%Y")
        assert [x.name for x in s.flight.sensors] == [x.name for x in FLIGHT_SENSORS]
        assert [x.name for x in s.science.sensors] == [x.name for x in SCIENCE_SENSORS]
        for tab in (s.flight, s.science):
            for sensor in tab.sensors:
                col = tab.columns[sensor.name]
                assert col.dtype == np.float64
                v = col[np.isfinite(col)]
                if sensor.size == 4:
                    np.testing.assert_array_equal(v, v.astype(np.float32).astype(np.float64), err_msg=sensor.name)
                elif sensor.size in (1, 2):
                    info = np.iinfo(sensor.dtype)
                    assert np.all(v == np.round(v)) and np.all((v > info.min) & (v <= info.max)), sensor.name
    sizes = {x.name: x.size for x in FLIGHT_SENSORS}
    assert sizes["m_present_time"] == sizes["m_gps_lat"] == sizes["m_lat"] == 8
    assert sizes["x_dr_state"] == sizes["m_gps_status"] == 1 and 2 in sizes.values()
    # the mission of segment 0 starts in state 0 with m_water 0 and the DR bookkeeping reset
    f0 = segs[0].flight.columns
    assert f0["x_dr_state"][0] == 0 and f0["m_water_vx"][0] == 0 and f0["m_dr_time"][0] == -1


def test_sparse_sensors_are_sparse(flight):
    under = flight["aux_underwater"].to_numpy()
    assert flight["m_gps_lat"][under].isna().all()
    assert flight["m_gps_mag_var"][under].isna().all() and flight["m_gps_mag_var"][~under].notna().any()
    assert 0 < flight["m_water_vx"].notna().sum() < 0.01 * len(flight)
    assert 0 < flight["m_altitude"].notna().sum() < 0.5 * len(flight)
    assert flight["m_speed"][~under].isna().all() and flight["m_speed"][under].notna().all()
    assert flight["m_depth"].notna().all() and flight["m_heading"].notna().all()


# ---- flight ------------------------------------------------------------------------------------

def test_dive_geometry_speed_and_pitch(mission, flight):
    under = flight["aux_underwater"].to_numpy()
    steady = under & (flight["aux_speed_true_mps"] > 0.9 * flight["aux_speed_true_mps"][under].max()).to_numpy()
    speed = flight["aux_speed_true_mps"][steady]
    assert 0.28 < speed.mean() < 0.32
    assert 24.5 < np.degrees(np.abs(flight["m_pitch"][steady])).median() < 27.5
    ratio = (flight["m_speed"][steady] / speed).median()
    assert ratio == pytest.approx(1.05, abs=0.01)  # the firmware's speed-scale error
    w = np.abs(flight["m_depth_rate"][steady]).median()
    assert w == pytest.approx(0.3 * np.tan(np.radians(26.0)), rel=0.1)
    depth = mission.truth["depth_m"]
    assert 450 < depth.max() < 560
    # several yos per dive: between the climb depth and the target, 2-4 h underwater
    tc = mission.truth_currents
    hours = (tc["t_end"] - tc["t_start"]).dt.total_seconds() / 3600
    assert hours.between(1.5, 4.5).all()
    for dive, g in flight[under].groupby("aux_dive"):
        z = g["m_depth"].to_numpy()
        assert z.max() > 400
        assert len(z) > 1000  # ~4 s records


def test_surface_intervals_and_fixes(flight):
    for seg, g in flight.groupby("aux_segment"):
        under = g["aux_underwater"].to_numpy()
        last = np.flatnonzero(under)[-1]
        surf = g.iloc[last + 1:]
        t = surf["m_present_time"].to_numpy()
        minutes = (t[-1] - t[0] + 4.0) / 60
        assert 9.5 <= minutes <= 20.5
        good = surf[(surf["m_gps_status"] == 0)]
        assert len(good) >= 6
        gap = np.diff(good["m_present_time"].to_numpy())
        assert np.median(gap) == pytest.approx(60, abs=12)
        assert (surf["x_dr_state"].iloc[0] == 2) and np.isfinite(surf["m_dr_time"].iloc[0])


def test_heading_is_magnetic_with_compass_bias(mission, flight):
    var = flight["m_gps_mag_var"].ffill().bfill().to_numpy()
    assert np.allclose(var, np.radians(-14.0), atol=1e-6)
    under = flight["aux_underwater"].to_numpy()
    true_from_file = flight["m_heading"].to_numpy() - var
    err = wrap_pi(true_from_file - flight["aux_heading_true_rad"].to_numpy())[under]
    bias = mission.params["compass_bias_rad"]
    assert bias == pytest.approx(np.radians(2.0))
    assert np.median(err) == pytest.approx(bias, abs=np.radians(0.1))
    assert np.all(np.abs(err - bias) < np.radians(2.5))  # compass noise only
    # the glider steers with c_heading (magnetic): m_heading wanders about it
    c = flight["c_heading"].ffill().to_numpy()
    assert np.degrees(np.abs(wrap_pi(flight["m_heading"].to_numpy() - c))[under]).mean() < 8


# ---- the glider's own navigation (SLOCUM.md section 4) -----------------------------------------

def test_vx_lmc_identity(flight):
    under = flight["aux_underwater"].to_numpy()
    wx = flight.groupby("aux_mission")["m_water_vx"].ffill().to_numpy()
    wy = flight.groupby("aux_mission")["m_water_vy"].ffill().to_numpy()
    sp, hd = flight["m_speed"].to_numpy(), flight["m_heading"].to_numpy()
    np.testing.assert_allclose(flight["m_vx_lmc"][under], (sp * np.sin(hd) + wx)[under], atol=2e-7)
    np.testing.assert_allclose(flight["m_vy_lmc"][under], (sp * np.cos(hd) + wy)[under], atol=2e-7)


def test_x_lmc_is_forward_euler_of_vx_lmc(flight):
    """The firmware's step: record i's velocity over the cycle after it, timed by the logged mission
    clock (m_present_secs_into_mission), so m_x_lmc is where the glider will be at the next record."""
    under = flight["aux_underwater"].to_numpy()
    s = flight["m_present_secs_into_mission"].to_numpy()
    t = flight["m_present_time"].to_numpy()
    assert np.all(np.isfinite(s)) and np.all(s >= 0)
    starts = np.r_[0, np.flatnonzero(np.diff(flight["aux_mission"].to_numpy())) + 1]
    assert np.all(s[starts] == 0)
    np.testing.assert_allclose(s, t - np.repeat(t[starts], np.diff(np.r_[starts, len(t)])), atol=0.04)
    for xn, vn in (("m_x_lmc", "m_vx_lmc"), ("m_y_lmc", "m_vy_lmc")):
        prev = flight.groupby("aux_mission")[xn].transform(lambda s: s.ffill().shift(1)).to_numpy()
        x, v = flight[xn].to_numpy(), flight[vn].to_numpy()
        i = np.flatnonzero(under)
        np.testing.assert_allclose(x[i] - prev[i], v[i] * (s[i + 1] - s[i]), atol=5e-3)
    # DR restarts from the last good fix: the record before each dive's first step holds a GPS x
    starts = np.flatnonzero(under[1:] & ~under[:-1]) + 1
    last_x = flight.groupby("aux_mission")["m_gps_x_lmc"].ffill().to_numpy()
    prev_x = flight["m_x_lmc"].ffill().to_numpy()
    np.testing.assert_allclose(prev_x[starts - 1], last_x[starts - 1])


def test_water_velocity_update_chain(flight):
    f = flight
    surfacings = np.flatnonzero((f["x_dr_state"] == 2).to_numpy() & (f["x_dr_state"].shift(1) == 1).to_numpy())
    assert len(surfacings) >= 8
    wprev_all = {ax: f.groupby("aux_mission")[f"m_water_v{ax}"].ffill().to_numpy() for ax in "xy"}
    checked = 0
    for b in surfacings:
        seg = f.iloc[b:]
        seg = seg[seg["aux_segment"] == f["aux_segment"].iloc[b]]
        dr_time = f["m_dr_time"].iloc[b]
        first_under = f.index[(f["aux_dive"] == f["aux_dive"].iloc[b - 1])][0]
        clock = f["m_present_secs_into_mission"]
        assert dr_time == pytest.approx(clock.iloc[b] - clock.iloc[first_under], abs=2e-3)
        fix = seg.index[seg["x_dr_state"] == 3]
        post = seg.index[(seg["x_dr_state"] == 4)]
        if not len(fix) or not len(post):
            continue
        fi, gi = fix[0], post[0]
        for ax in "xy":
            surf = f[f"m_dr_surf_{ax}_lmc"].iloc[b]
            assert surf == f[f"m_{ax}_lmc"].iloc[b - 1]
            wprev = wprev_all[ax][b - 1]
            ini = f[f"m_dr_{ax}_ini_err"][fi]
            assert ini == pytest.approx(f[f"m_gps_fix_{ax}_lmc"][fi] - surf, abs=2e-3)
            assert f[f"m_gps_fix_{ax}_lmc"][fi] == f[f"m_gps_{ax}_lmc"][fi]
            assert f[f"m_water_v{ax}"][fi] == pytest.approx(wprev + ini / dr_time, abs=1e-6)
            fix_time, post_time = f["m_dr_fix_time"][fi], f["m_dr_postfix_time"][gi]
            assert fix_time == pytest.approx(clock[fi] - clock[b], abs=1e-3)
            assert post_time == pytest.approx(clock[gi] - clock[fi], abs=1e-3)
            drift = f[f"m_dr_{ax}_postfix_drift"][gi]
            assert drift == pytest.approx(f[f"m_gps_postfix_{ax}_lmc"][gi] - f[f"m_gps_fix_{ax}_lmc"][fi], abs=2e-3)
            ta = f[f"m_dr_{ax}_ta_postfix_drift"][gi]
            assert ta == pytest.approx(-drift * fix_time / post_time, abs=1e-3)
            actual = f[f"m_dr_{ax}_actual_err"][gi]
            assert actual == pytest.approx(ini + ta, abs=1e-3)
            assert f[f"m_water_v{ax}"][gi] == pytest.approx(wprev + actual / dr_time, abs=1e-6)
            # the next dive uses it
            nxt = f.index[(f.index > gi) & f["aux_underwater"]]
            if len(nxt):
                assert wprev_all[ax][nxt[0]] == f[f"m_water_v{ax}"][gi]
        # one record later the firmware resets its bookkeeping
        assert f["m_dr_time"][gi + 1] == -1 and f["m_dr_x_ini_err"][gi + 1] == 0
        checked += 1
    assert checked >= 0.8 * len(surfacings)


def test_glider_positions_follow_lmc_and_gps(mission, flight):
    f = flight
    under = f["aux_underwater"].to_numpy()
    surf_fix = (~under) & f["m_x_lmc"].notna().to_numpy()
    np.testing.assert_array_equal(f["m_lat"][surf_fix], f["m_gps_lat"][surf_fix])
    # LMC is the firmware's: the UTM grid about the mission's first fix rotated by the mag var, for
    # the fixes and for m_lat/m_lon underwater (the LMC position converted back)
    var = mission.params["mag_var_rad"]
    first = f[(f["x_dr_state"] == 4) & f["m_gps_lat"].notna()].iloc[0]
    lat0, lon0 = nmea_to_deg(first["m_gps_lat"]), nmea_to_deg(first["m_gps_lon"])
    assert first["m_x_lmc"] == 0 and first["m_y_lmc"] == 0
    m0 = (f["aux_mission"] == 0).to_numpy()
    fix = m0 & f["m_gps_x_lmc"].notna().to_numpy()
    gx, gy = latlon_to_lmc_m(nmea_to_deg(f["m_gps_lat"][fix]), nmea_to_deg(f["m_gps_lon"][fix]), lat0, lon0, var)
    assert np.max(np.hypot(gx - f["m_gps_x_lmc"][fix], gy - f["m_gps_y_lmc"][fix])) < 0.01  # float32
    sel = under & m0
    la, lo = lmc_to_latlon_deg(f["m_x_lmc"][sel], f["m_y_lmc"][sel], lat0, lon0, var)
    e2, n2, _ = pm.geodetic2enu(nmea_to_deg(f["m_lat"][sel]), nmea_to_deg(f["m_lon"][sel]), 0.0, la, lo, 0.0)
    assert np.max(np.hypot(e2, n2)) < 0.01
    # the glider's DR error at surfacing is hundreds of metres (SLOCUM.md section 5), not 0 or km
    ini = np.hypot(f["m_dr_x_ini_err"], f["m_dr_y_ini_err"])[f["m_dr_fix_time"] > 0]
    assert 100 < ini.iloc[1:].median() < 1500


def test_truth_currents_are_dive_means(mission, flight):
    truth = mission.truth
    t = flight["m_present_time"].to_numpy()
    dt = np.r_[np.diff(t), 0.0]  # each record's current moves the glider over the cycle after it
    for row in mission.truth_currents.itertuples():
        sel = (flight["aux_dive"] == row.dive).to_numpy()
        assert truth["time"][sel].iloc[0] == row.t_start and truth["time"][sel].iloc[-1] == row.t_end
        w = dt[sel] / dt[sel].sum()
        assert row.u_mps == pytest.approx(np.sum(truth["current_u_mps"][sel] * w), abs=1e-12)
        assert row.v_mps == pytest.approx(np.sum(truth["current_v_mps"][sel] * w), abs=1e-12)
        assert row.u_mps == pytest.approx(truth["current_u_mps"][sel].mean(), abs=2e-3)
    # the current varies: in time (tide), between dives, and with depth
    tc = mission.truth_currents
    assert np.std(np.hypot(tc["u_mps"], tc["v_mps"])) > 0.005
    under = flight["aux_underwater"].to_numpy()
    z = truth["depth_m"].to_numpy()
    shallow, deep = under & (z < 50), under & (z > 400)
    assert abs(truth["current_u_mps"][shallow].mean() - truth["current_u_mps"][deep].mean()) + \
        abs(truth["current_v_mps"][shallow].mean() - truth["current_v_mps"][deep].mean()) > 0.01


def test_gps_errors_present_when_not_ideal():
    m = simulate_mission(4.0, 3)
    f = flight_frame(m)
    t = m.truth
    fixes = f["m_gps_lat"].notna().to_numpy()
    status = f["m_gps_status"].to_numpy()
    assert np.any((f["m_gps_lat"] == 69696969).to_numpy() & (status == 69))
    assert np.any(fixes & (status == 1))
    good = fixes & (status == 0) & (f["m_gps_lat"] != 69696969).to_numpy()
    lat, lon = nmea_to_deg(f["m_gps_lat"][good]), nmea_to_deg(f["m_gps_lon"][good])
    e, n, _ = pm.geodetic2enu(lat, lon, 0.0, t["lat"][good], t["lon"][good], 0.0)
    err = np.hypot(e, n)
    assert np.median(err) < 6  # a few metres of noise
    assert np.any((err > 100) & (err < 520))  # stale first fixes flagged good
    # stale fixes are first fixes after a surfacing
    under = f["aux_underwater"].to_numpy()
    surfacings = np.flatnonzero(~under[1:] & under[:-1]) + 1
    good_idx = np.flatnonzero(good)
    first_after = set(good_idx[np.searchsorted(good_idx, surfacings)[np.searchsorted(good_idx, surfacings) < len(good_idx)]])
    stale = good_idx[(err > 100) & (err < 520)]
    assert set(stale) <= first_after
    assert (np.any(err > 1500) or np.any((lat == 0) & (lon == 0)))  # gross outliers exist over 4 days


def test_ideal_mode_has_no_errors(ideal):
    f = flight_frame(ideal)
    t = ideal.truth
    status = f["m_gps_status"].to_numpy()
    fixes = f["m_gps_lat"].notna().to_numpy()
    assert not np.any(status == 69) and not np.any(f["m_gps_lat"] == 69696969)
    assert np.all(status[fixes] == 0)
    lat, lon = nmea_to_deg(f["m_gps_lat"][fixes]), nmea_to_deg(f["m_gps_lon"][fixes])
    assert np.max(np.abs(lat - t["lat"][fixes])) < 1e-9 and np.max(np.abs(lon - t["lon"][fixes])) < 1e-9
    assert ideal.params["compass_bias_rad"] == 0 and ideal.params["speed_scale"] == 1.0
    under = f["aux_underwater"].to_numpy()
    var = ideal.params["mag_var_rad"]
    err = wrap_pi(f["m_heading"].to_numpy() - var - f["aux_heading_true_rad"].to_numpy())[under]
    assert np.max(np.abs(err)) < 1e-6
    np.testing.assert_allclose(f["m_speed"][under], f["aux_speed_true_mps"][under], atol=1e-7)
    np.testing.assert_allclose(f["m_depth"], t["depth_m"], atol=1e-4)
    u, v = ideal.params["ideal_current"]
    assert np.allclose(t["current_u_mps"], u) and np.allclose(t["current_v_mps"], v)
    np.testing.assert_allclose(ideal.truth_currents["u_mps"], u, atol=1e-12)
    # the glider's own current estimate, in magnetic axes, is off by a few mm/s even so: its DR takes
    # the UTM grid (rotated by the mag var) for true north, and the grid converges 0.36 deg from it
    # here (0.6 deg east of zone 10's central meridian): 0.3 m/s x 6.3 mrad = 1.9 mm/s, heading-
    # dependent (measured max 2.6 mm/s); the bookkeeping also leaves one record of surface drift in
    final = f["m_water_vx"].notna() & (f["x_dr_state"] == 4)
    wx, wy = f["m_water_vx"][final].to_numpy(), f["m_water_vy"][final].to_numpy()
    ex, ey = enu_to_lmc(u, v, var)
    assert np.max(np.abs(wx - ex)) < 4e-3 and np.max(np.abs(wy - ey)) < 4e-3


def test_science_clock_lags_and_profile(mission, flight):
    lag = mission.params["sci_lag_s"]
    sci = pd.concat([pd.DataFrame(s.science.columns) for s in mission.segments], ignore_index=True)
    st = sci["sci_m_present_time"].to_numpy()
    assert np.all(np.diff(st) > 0)
    assert np.median(np.diff(st)) == pytest.approx(2.0, abs=0.2)
    wet = sci["sci_water_pressure"].notna().to_numpy()
    z_sci = sci["sci_water_pressure"][wet].to_numpy() * 10 * 0.9929
    z_truth = np.interp(st[wet] + lag, flight["m_present_time"], mission.truth["depth_m"])
    assert np.median(np.abs(z_sci - z_truth)) < 0.05
    z_nolag = np.interp(st[wet], flight["m_present_time"], mission.truth["depth_m"])
    assert np.median(np.abs(z_sci - z_nolag)) > 0.2
    temp, cond = sci["sci_water_temp"][wet], sci["sci_water_cond"][wet]
    assert temp.max() > 14 and temp.min() < 8 and cond.between(2.5, 5.5).all()
    assert sci["sci_oxy4_oxygen"].notna().any()
    for s in mission.segments:  # each science file spans its flight file
        ft, stt = s.flight.columns["m_present_time"], s.science.columns["sci_m_present_time"] + lag
        assert stt.min() >= ft.min() - 1e-6 and stt.max() <= ft.max() + 5.0  # up to one record past


def test_missions_restart_lmc_and_names():
    m = simulate_mission(3.0, 5, mission_days=1.0)
    assert len({s.mission for s in m.segments}) >= 2
    f = flight_frame(m)
    for mi, g in f.groupby("aux_mission"):
        seg0 = [s for s in m.segments if s.mission == mi][0]
        assert seg0.number == 0 and seg0.flight.columns["x_dr_state"][0] == 0
        assert g["m_water_vx"].iloc[0] == 0
        origin = g[(g["x_dr_state"] == 4) & g["m_gps_x_lmc"].notna()].iloc[0]
        assert origin["m_gps_x_lmc"] == 0 and origin["m_gps_y_lmc"] == 0
    mission_numbers = [int(s.eight3[:4]) for s in m.segments]
    assert mission_numbers == sorted(mission_numbers) and len(set(mission_numbers)) >= 2
    # long names carry the mission's start day; a later mission can start on the same day
    for s in m.segments:
        year, day = s.name.split("-")[1:3]
        assert s.flight.header["full_filename"] == s.name and len(day) == 3


@pytest.mark.slow
def test_thirty_days_keep_to_the_waypoint_box():
    """A 30-day mission spans 29-30 days and the glider keeps working its waypoint box rather than
    drifting away. (How fast the simulator runs is benchmarks/' business, not a test's: a shared CPU
    makes any time bound flaky.)"""
    m = simulate_mission(30.0, 2)
    days = (m.truth["time"].iloc[-1] - m.truth["time"].iloc[0]).total_seconds() / 86400
    assert 29 < days <= 30
    assert np.hypot(m.truth["east_m"], m.truth["north_m"]).max() < 60e3
