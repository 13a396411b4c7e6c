"""gliderlog.nav.navigate on simulated missions: contracts, exactness, accuracy against truth."""

import json

import numpy as np
import pyarrow as pa
import pytest

from gliderlog.nav.geodesy import geodetic_to_enu_m
from gliderlog.nav.navigate import TRAJECTORY_COLUMNS, NavParams, navigate
from gliderlog.nav.records import FlightRecords, concat_segments
from gliderlog.schemas import arrow_schema
from gliderlog.simulate.mission import simulate_mission

METHODS = ("linear", "surface")


def records_of(mission, drop=()):
    return concat_segments([(s.name, s.flight.columns["m_present_time"],
                             {k: v for k, v in s.flight.columns.items() if k not in drop}) for s in mission.segments])


def truth_enu(mission, origin):
    return geodetic_to_enu_m(mission.truth.lat.to_numpy(), mission.truth.lon.to_numpy(), *origin)


def current_errors(result, mission):
    c, tc = result.currents, mission.truth_currents
    assert len(c) == len(tc)
    assert (np.abs((c.t_start - tc.t_start).dt.total_seconds()) < 1e-3).all()
    return np.hypot(c.u_mps - tc.u_mps, c.v_mps - tc.v_mps).to_numpy()


# ---------------------------------------------------------------- exactness (ideal mode)

@pytest.fixture(scope="module")
def meridian_mission():
    """Ideal mode flown along one meridian, where a DR reckoned in each dive's tangent plane is the
    simulator's ellipsoid truth (measured 5 mm, 1.1e-6 m/s)."""
    return simulate_mission(2, 11, ideal=True, ideal_current=(0.0, 0.1),
                            waypoints=((36.70, -122.40), (36.88, -122.40)))


@pytest.mark.parametrize("method", METHODS)
def test_ideal_mission_is_recovered_exactly(meridian_mission, method):
    m = meridian_mission
    res = navigate(records_of(m), NavParams(method=method))
    te, tn = truth_enu(m, res.origin)
    tr = res.trajectory
    err = np.hypot(tr.east_m - te, tr.north_m - tn).to_numpy()
    between_fixes = (tr.source != "dead_reckoned").to_numpy()
    assert err[m.aux.underwater.to_numpy()].max() < 0.05
    assert err[between_fixes].max() < 0.05
    if method == "surface":  # the drift fits also place the records before the first / after the last fix
        assert err.max() < 0.05
    assert current_errors(res, m).max() < 1e-5
    assert res.report["fixes"]["valid"] == res.report["fixes"]["total"]


@pytest.mark.parametrize("method", METHODS)
def test_ideal_default_geometry_within_1mm_per_s(method):
    """Default box (20 km east): a dive flown east along a parallel (true heading 90 deg, as the
    simulator's ellipsoid truth flies it) bends north out of its start's tangent plane by
    L^2 tan(lat) / (2 R); the spreading removes that at the end, leaving L^2 tan(lat) / (8 R) mid-dive:
    0.46 m for the longest, 5.6 km east (measured 0.459 m), and 1.3e-4 m/s of current."""
    m = simulate_mission(2, 1, ideal=True)
    res = navigate(records_of(m), NavParams(method=method))
    assert current_errors(res, m).max() < 3e-4
    te, tn = truth_enu(m, res.origin)
    err = np.hypot(res.trajectory.east_m - te, res.trajectory.north_m - tn).to_numpy()
    assert err[m.aux.underwater.to_numpy()].max() < 0.6


# ---------------------------------------------------------------- against truth (default errors)

SEEDS = (1, 2, 3)


@pytest.fixture(scope="module")
def realistic():
    out = []
    for seed in SEEDS:
        m = simulate_mission(10, seed)
        r = records_of(m)
        out.append((m, r, {meth: navigate(r, NavParams(method=meth)) for meth in METHODS}))
    return out


def _dive_position_errors(m, res):
    te, tn = truth_enu(m, res.origin)
    under = m.aux.underwater.to_numpy()
    tr = res.trajectory
    best = np.hypot(tr.east_m - te, tr.north_m - tn).to_numpy()[under]
    raw = np.hypot(tr.dr_east_m - te, tr.dr_north_m - tn).to_numpy()[under]
    return best, raw


# The README's accuracy table (benchmarks/accuracy.py, 5 seeds x 10 days) with a 15 % margin, for
# underwater position error against truth (RMS, p95, max, m) and per-dive current error (RMS, m/s).
# These 3 seeds measured (2026-12, forward DR step): surface 60.8 / 121.3 / 225.9 m, 1.78 cm/s; linear
# 68.7 / 139.5 / 241.1 m, 1.84 cm/s. An error that doubles fails.
README_ACCURACY = {  # method: (RMS m, p95 m, max m, current RMS m/s)
    "linear": (69.3, 134.8, 241.1, 0.0182),
    "surface": (62.3, 119.5, 225.9, 0.0179),
}
MARGIN = 1.15


def _pooled(realistic, method):
    pos, raw, cur = [], [], []
    for m, _, res in realistic:
        best, dr = _dive_position_errors(m, res[method])
        pos.append(best), raw.append(dr), cur.append(current_errors(res[method], m))
    return np.concatenate(pos), np.concatenate(raw), np.concatenate(cur)


@pytest.mark.parametrize("method", METHODS)
def test_position_error_within_the_readme_ceilings(realistic, method):
    pos, _, _ = _pooled(realistic, method)
    got = (float(np.sqrt(np.mean(pos**2))), float(np.percentile(pos, 95)), float(pos.max()))
    ceiling = tuple(MARGIN * x for x in README_ACCURACY[method][:3])
    assert all(g < c for g, c in zip(got, ceiling)), f"{method}: RMS, p95, max {got} m, ceilings {ceiling} m"


@pytest.mark.parametrize("method", METHODS)
def test_current_error_within_the_readme_ceiling(realistic, method):
    _, _, cur = _pooled(realistic, method)
    rms, ceiling = float(np.sqrt(np.mean(cur**2))), MARGIN * README_ACCURACY[method][3]
    assert rms < ceiling, f"{method}: current RMS {rms:.4f} m/s, ceiling {ceiling:.4f} m/s"


def test_surface_beats_linear_beats_raw_dr(realistic):
    """The ordering of the README's table, per seed and pooled: position RMS surface < linear < raw
    dead reckoning; current RMS surface < linear < no current at all, and below the glider's own."""
    rms = lambda a: float(np.sqrt(np.nanmean(a**2)))  # noqa: E731
    per_seed = []
    for m, _, res in realistic:
        sur, _ = _dive_position_errors(m, res["surface"])
        lin, raw = _dive_position_errors(m, res["linear"])
        per_seed.append((rms(sur), rms(lin), rms(raw)))
    assert all(s < l < r for s, l, r in per_seed), f"position RMS (surface, linear, raw DR) per seed: {per_seed}"
    tc = [m.truth_currents for m, _, _ in realistic]
    cur = {meth: rms(_pooled(realistic, meth)[2]) for meth in METHODS}
    cur["none"] = rms(np.concatenate([np.hypot(t.u_mps, t.v_mps).to_numpy() for t in tc]))  # DR alone knows no current
    cur["glider"] = rms(np.concatenate([
        np.hypot(res["surface"].currents.glider_u_mps - t.u_mps, res["surface"].currents.glider_v_mps - t.v_mps).to_numpy()
        for (_, _, res), t in zip(realistic, tc)]))
    assert cur["surface"] < cur["linear"] < cur["none"] and cur["surface"] < cur["glider"], cur


def test_surface_fits_remove_the_worst_dives_stale_first_fixes(realistic):
    """Worst dive's current error: the surface fits remove stale first fixes, the linear method cannot."""
    worst = {meth: float(np.max(_pooled(realistic, meth)[2])) for meth in METHODS}
    assert worst["surface"] < worst["linear"], worst


def test_outputs_follow_the_contracts(realistic):
    m, r, res = realistic[0]
    out = res["surface"]
    assert list(out.trajectory.columns) == TRAJECTORY_COLUMNS and len(out.trajectory) == len(r)
    for name, df in (("fixes", out.fixes), ("trajectory", out.trajectory), ("currents", out.currents)):
        schema = arrow_schema(name)
        assert list(df.columns) == schema.names
        pa.Table.from_pandas(df, schema=schema, preserve_index=False)  # raises on a mistyped column
    tr = out.trajectory
    assert set(tr.source) <= {"gps", "surface_fit", "corrected", "dead_reckoned", "interpolated"}
    assert "surface_fit" in set(tr.source)  # the surface method places surface records on drift fits
    assert (tr.source == "gps").sum() <= out.fixes.valid.sum()  # "gps" is a fix's own position, no more
    assert set(tr.phase) == {"surface", "underwater"}
    assert tr.segment.iloc[0] == m.segments[0].name and tr.segment.iloc[-1] == m.segments[-1].name
    assert str(tr.time.dtype) == "datetime64[ns, UTC]"
    # dives numbered like the simulator's; no dive id at the surface
    assert tr.dive.max() + 1 == len(m.truth_currents)
    np.testing.assert_array_equal(tr.phase == "underwater", m.aux.underwater)
    # origin = first valid fix
    f = out.fixes
    first = f[f.valid].iloc[0]
    assert first.north_m == pytest.approx(0.0, abs=1e-9) and first.east_m == pytest.approx(0.0, abs=1e-9)
    assert f.surfacing.min() >= 0
    # rejects with reasons: the simulator's sentinels, 0,0 and bad-status fixes are all caught
    reasons = out.report["fixes"]["rejected"]
    assert {"sentinel", "status", "zero_zero"} <= set(reasons)
    assert (f.reject_reason[~f.valid] != "").all() and (f.reject_reason[f.valid] == "").all()
    rep = json.loads(json.dumps(out.report))
    assert rep["dives"] == len(m.truth_currents) and len(rep["per_dive"]) == rep["dives"]
    assert rep["prediction_error_m"]["n"] > 0 and rep["closing_error_m"]["median"] > 0
    c = out.currents
    assert c.glider_u_mps.notna().all() and c.lat_uv.notna().all()
    assert (c.t_start < c.time_uv).all() and (c.time_uv < c.t_end).all()
    assert (c.err_mps > 0).all() and (c.err_mps < 0.005).all()


def test_prediction_error_is_the_glider_figure():
    """DR with the previous dive's current predicts the surfacing (the glider logs the miss as
    m_dr_x/y_ini_err). Ideal mode, constant current: the first dive (no current known yet) misses
    by its whole drift, the glider's figure for the linear method's fix-to-fix spans to the grid
    convergence its firmware ignores (its LMC is the UTM grid rotated by the mag var, 0.36 deg off
    true north here: measured 692.59 m against the glider's 691.58 m); later dives miss by nothing
    with the surface method and by the surface drift between fix and dive with the linear one."""
    m = simulate_mission(1, 5, ideal=True, ideal_current=(0.0, 0.1), waypoints=((36.70, -122.40), (36.88, -122.40)))
    r = records_of(m)
    lin = navigate(r, NavParams(method="linear")).report["per_dive"]
    sur = navigate(r, NavParams(method="surface")).report["per_dive"]
    assert lin[0]["prediction_error_m"] > 100.0
    assert lin[0]["prediction_error_m"] == pytest.approx(lin[0]["glider_ini_err_m"], rel=3e-3)
    assert all(p["prediction_error_m"] < 0.1 for p in sur[1:])
    assert all(1.0 < p["prediction_error_m"] < 20.0 for p in lin[1:])


# ---------------------------------------------------------------- robustness

@pytest.fixture(scope="module")
def short_mission():
    return simulate_mission(1, 3)


def test_pitch_speed_and_declination_fallbacks(short_mission):
    m = short_mission
    res = navigate(records_of(m, drop=("m_speed", "m_gps_mag_var")),
                   NavParams(declination_deg=-np.degrees(m.params["mag_var_rad"])))
    assert res.report["speed_source"] == "pitch" and len(res.report["warnings"]) == 2
    base = navigate(records_of(m))
    # speed from depth rate and pitch against m_speed: measured 0.014 (u) and 0.013 m/s (v) at worst
    du = float(np.nanmax(np.abs(res.currents.u_mps - base.currents.u_mps)))
    dv = float(np.nanmax(np.abs(res.currents.v_mps - base.currents.v_mps)))
    assert res.currents.u_mps.notna().all() and res.currents.v_mps.notna().all()
    assert du < 0.02 and dv < 0.02, f"|du| {du:.4f}, |dv| {dv:.4f} m/s; ceiling 0.02"
    # the glider's own currents are rotated by the declination instead: the same figures
    np.testing.assert_allclose(res.currents.glider_u_mps, base.currents.glider_u_mps, atol=1e-6)


@pytest.mark.parametrize("method", ["surface", "linear", "smoother"])
def test_without_a_compass_there_is_no_current(short_mission, method):
    """No m_heading: no dead reckoning, so neither a current nor a closing error (how far DR
    missed the next surfacing: it had been the whole distance each dive went, 4.4 km)."""
    res = navigate(records_of(short_mission, drop=("m_heading",)), NavParams(method=method))
    assert len(res.currents) and res.currents.u_mps.isna().all() and res.currents.closing_error_m.isna().all()
    assert res.report["closing_error_m"] == {"n": 0}
    assert "m_heading never logged" in " ".join(res.report["warnings"])
    under = res.trajectory[res.trajectory.phase == "underwater"]
    assert "corrected" not in set(under.source) and "interpolated" in set(under.source)
    # nor a dead-reckoned track: dr_* held each dive's start, which the replay drew as one
    assert under.dr_north_m.isna().all() and under.dr_east_m.isna().all()


def test_sparse_sensors_are_carried_forward():
    m = simulate_mission(2, 4, ideal=True, ideal_current=(0.0, 0.1), waypoints=((36.70, -122.40), (36.88, -122.40)))
    parts = []
    for s in m.segments:
        cols = dict(s.flight.columns)
        for name in ("m_heading", "m_speed", "m_depth"):
            v = cols[name].copy()
            v[np.arange(len(v)) % 3 != 0] = np.nan  # like a decimated .sbd
            cols[name] = v
        parts.append((s.name, cols["m_present_time"], cols))
    res = navigate(concat_segments(parts))
    assert current_errors(res, m).max() < 2e-3


def test_last_fix_logged_in_the_descent_like_decimated_files():
    """.sbd files log the surfacing's last fix late, metres into the next dive (usf-bass): it must
    neither split the dive nor be taken as a position underwater."""
    m = simulate_mission(2, 6)
    r = records_of(m)
    base = navigate(r)
    lat, lon = r.sensors["m_gps_lat"].copy(), r.sensors["m_gps_lon"].copy()
    under = m.aux.underwater.to_numpy()
    starts = np.flatnonzero(under[1:] & ~under[:-1]) + 1
    for s in starts:
        last = np.flatnonzero(np.isfinite(lat[:s]))[-1]
        lat[s + 20], lon[s + 20] = lat[last], lon[last]  # ~80 s and ~10 m down
        lat[last] = lon[last] = np.nan
    r.sensors["m_gps_lat"], r.sensors["m_gps_lon"] = lat, lon
    res = navigate(r)
    assert len(res.currents) == len(m.truth_currents)
    assert (res.fixes.reject_reason != "underwater").all()
    err = current_errors(res, m)
    assert np.sqrt(np.mean(err**2)) < np.sqrt(np.mean(current_errors(base, m) ** 2)) + 0.002


def test_no_fixes_surface_only_and_a_missing_segment(short_mission):
    m = short_mission
    res = navigate(records_of(m, drop=("m_gps_lat", "m_gps_lon")))
    assert len(res.fixes) == 0 and res.trajectory.lat.isna().all() and res.currents.u_mps.isna().all()
    assert "no valid GPS fix" in res.report["warnings"][0]
    # no fix to close a dive on: no closing error either (the smoother had reported its DR's)
    assert res.currents.closing_error_m.isna().all() and res.report["closing_error_m"]["n"] == 0
    json.dumps(res.report)
    # a segment cut to its opening surface interval (before the first dive)
    s0 = m.segments[0]
    cols = s0.flight.columns
    n0 = int(np.argmax(cols["x_dr_state"] == 1))
    part = {k: v[:n0] for k, v in cols.items()}
    res = navigate(concat_segments([(s0.name, part["m_present_time"], part)]))
    assert len(res.currents) == 0 and res.trajectory.lat.notna().all()
    assert set(res.trajectory.phase) == {"surface"} and set(res.trajectory.dive) == {-1}
    # without x_dr_state, and with a whole segment missing in the middle
    parts = [(s.name, s.flight.columns["m_present_time"],
              {k: v for k, v in s.flight.columns.items() if k != "x_dr_state"})
             for i, s in enumerate(m.segments) if i != 3]
    res = navigate(concat_segments(parts))
    assert len(res.currents) == len(m.truth_currents) - 1
    assert res.currents.u_mps.notna().sum() >= len(res.currents) - 1
    # nothing at all
    res = navigate(concat_segments([]))
    assert len(res.trajectory) == 0 and len(res.currents) == 0


@pytest.mark.parametrize("method", ["linear", "surface", "smoother"])
def test_a_deployment_of_one_record_under_water_is_navigated(method):
    """A log whose tail is corrupt and whose other record has no time leaves one record, logged
    underwater (x_dr_state 1): a dive of that one record. Placing its current had indexed past it
    (an internal error, benchmarks/fuzz.py --seed 211)."""
    t = np.array([1746066524.65])
    cols = {"m_present_time": t, "m_depth": np.array([0.08]), "m_heading": np.array([0.2]),
            "m_pitch": np.array([-0.02]), "m_speed": np.array([0.01]), "x_dr_state": np.array([1.0])}
    res = navigate(concat_segments([("sim_unit_01-2025-121-0-1", t, cols)]), NavParams(method=method))
    assert len(res.trajectory) == 1 and len(res.currents) == 1
    assert np.isnan(res.currents.u_mps.iloc[0])  # no fix: no current


def test_declination_from_the_igrf_where_the_logs_never_carry_it(short_mission):
    """A log without m_gps_mag_var (decimated sbd, CSV exports) was navigated with headings taken
    as true: off Monterey that is 12.7 deg, and every dive's current then holds the glider's own
    speed turned by it (a dive's spread corrects the track, not the current). The IGRF's
    declination at the first fix (the simulator logs -14 deg there) brings the currents back; a
    number in the pipeline still wins."""
    from gliderlog.nav.declination import declination_deg

    may_2025, sep_2019 = 1746057600.0, 1568000000.0
    d, how = declination_deg("igrf", [may_2025], [may_2025], [36.7], [-122.4])
    assert d[0] == pytest.approx(12.74, abs=0.05) and "IGRF-14" in how
    assert declination_deg("igrf", [sep_2019], [sep_2019], [27.5], [-83.0])[0][0] == pytest.approx(-5.3, abs=0.05)
    # a transect: each record takes the declination of the fixes either side, in time
    t = sep_2019 + np.array([0.0, 50.0, 100.0, 150.0, 200.0])
    d, how = declination_deg("igrf", t, [t[1], t[3]], [27.5, 36.7], [-83.0, -122.4])
    assert d[0] == d[1] < d[2] < d[3] == d[4] and "to" in how
    assert not declination_deg("igrf", t, [], [], [])[0].any()
    assert declination_deg("igrf", t, [], [], [])[1] == "+0.0 deg: no valid fix to place the IGRF at"
    assert (declination_deg(-3.5, t, [t[1]], [27.5], [-83.0])[0] == -3.5).all()
    far = declination_deg("igrf", [2.5e9], [2.5e9], [36.7], [-122.4])  # 2049: the model's last date, said so
    assert np.isfinite(far[0]).all() and "last date" in far[1]
    with pytest.raises(ValueError, match="declination_deg"):
        NavParams(declination_deg="wmm")

    m = short_mission
    records = records_of(m, drop=("m_gps_mag_var",))
    cur = {}
    for label, params in (("igrf", NavParams(method="linear")), ("zero", NavParams(method="linear", declination_deg=0.0))):
        res = navigate(records, params)
        cur[label] = float(np.sqrt(np.nanmean(current_errors(res, m) ** 2)))
        if label == "igrf":
            assert res.report["declination_deg"] == pytest.approx(12.74, abs=0.1)
            assert any("declination +12.7 deg, IGRF-14 at the valid fixes, 2025-05-01" in w
                       for w in res.report["warnings"]), res.report["warnings"]
    assert cur["igrf"] < 0.4 * cur["zero"], cur  # measured 1.5 against 6.2 cm/s
    # a log with m_gps_mag_var turns every heading by it: no declination is looked up or reported
    logged = navigate(records_of(m), NavParams(method="linear")).report
    assert logged["declination_deg"] is None and not any("mag_var" in w for w in logged["warnings"])


def test_records_left_out_for_a_clock_stepping_back_are_counted_and_said(short_mission):
    """A clock set back 30 minutes mid-segment: the records until it passes its old time again are
    left out (time must increase), and the report says how many, where and by how much; they
    had gone without a word (449 records of a day's mission in the review)."""
    parts = []
    for i, s in enumerate(short_mission.segments):
        c = {k: v.copy() for k, v in s.flight.columns.items()}
        if i == 1:
            k = len(c["m_present_time"]) // 2
            c["m_present_time"][k:] -= 1800.0
        parts.append((s.name, c["m_present_time"], c))
    records = concat_segments(parts)
    t1 = short_mission.segments[1].flight.columns["m_present_time"]
    k = len(t1) // 2
    expected = int(np.sum(t1[k:] - 1800.0 <= t1[k - 1]))
    assert records.clock_dropped == {short_mission.segments[1].name: expected} and expected > 100
    assert records.clock_back_s == pytest.approx(1800.0 + t1[k - 1] - t1[k], abs=1e-6)
    rep = navigate(records, NavParams()).report
    assert rep["clock_dropped"]["records"] == expected
    assert any(f"{expected} record(s) left out" in w and short_mission.segments[1].name in w for w in rep["warnings"])
    clean = navigate(concat_segments([(s.name, s.flight.columns["m_present_time"], s.flight.columns)
                                      for s in short_mission.segments]), NavParams()).report
    assert clean["clock_dropped"]["records"] == 0 and not any("clock" in w for w in clean["warnings"])


def test_a_dive_s_mid_point_between_records_either_side_of_the_antimeridian():
    """lat_uv/lon_uv are interpolated at mid-dive between two records; across 180 deg the
    longitudes' mean was 0 deg (the other side of the Earth)."""
    import pandas as pd

    from gliderlog.nav.currents import dive_currents

    t = np.array([0.0, 100.0, 200.0, 300.0])
    lat = np.array([-17.0, -17.0, -17.0, -17.0])
    lon = np.array([179.998, 179.999, -179.999, -179.998])
    dives = pd.DataFrame({"dive": [0], "i_start": [0], "i_end": [3]})
    c = dive_currents(t, dives, [-1], [], [], [], [], lat, lon, np.zeros(4), 0.0)
    assert abs(c.lon_uv.iloc[0]) == pytest.approx(180.0, abs=1e-9)


def test_distance_through_water_needs_speed_not_heading():
    """The report's distance through water is the speed's integral under water: an export without
    headings (no dead reckoning) still swam it (it read 0 m there, and a dive without headings
    counted for nothing). With no speed known either, it is null, not 0."""
    m = simulate_mission(1, 3)
    full = navigate(records_of(m), NavParams(method="linear")).report["distance_through_water_m"]
    blind = navigate(records_of(m, drop=("m_heading",)), NavParams(method="linear")).report
    assert blind["distance_through_water_m"] == pytest.approx(full, rel=1e-9)
    assert full > 10_000
    none = navigate(records_of(m, drop=("m_heading", "m_speed", "m_pitch")), NavParams(method="linear")).report
    assert none["distance_through_water_m"] is None


@pytest.mark.parametrize("method", ["linear", "smoother"])
def test_no_speed_at_all_is_no_dead_reckoning_not_a_glider_standing_still(method):
    """Neither m_speed nor m_pitch logged: nothing says how fast the glider swam. Taken as 0 m/s,
    every dive's ground track became its "current" (0.30 m/s north for a true 0.02); the dives
    are blind instead, as without headings: no current, the track between the fixes, said."""
    m = simulate_mission(1, 3)
    res = navigate(records_of(m, drop=("m_speed", "m_pitch")), NavParams(method=method))
    assert res.currents.u_mps.isna().all() and res.currents.v_mps.isna().all()
    said = [w for w in res.report["warnings"] if "speed" in w]
    assert said == ["m_speed and m_pitch never logged: no speed, so no dead reckoning; currents unknown, dives "
                    "interpolated between fixes"], said
    assert res.report["speed_source"] is None
    assert res.trajectory.lat.notna().all()
    # speed from pitch asked for, m_speed logged, no pitch: what is missing is the pitch
    res = navigate(records_of(m, drop=("m_pitch",)), NavParams(method=method, speed_source="pitch"))
    assert [w for w in res.report["warnings"] if "speed" in w or "pitch" in w] == [
        "m_pitch (speed_source pitch) never logged: no speed, so no dead reckoning; currents unknown, dives "
        "interpolated between fixes"]


def test_distance_through_water_of_a_deployment_that_never_dives_is_0_m():
    m = simulate_mission(1, 3)
    r = records_of(m)
    surface = r.time_s < r.time_s[0] + 300.0  # its first minutes, at the surface
    assert not (r.get("m_depth")[surface] > 1.0).any()
    part = FlightRecords(r.time_s[surface], r.segment[surface], r.segment_names,
                         {k: v[surface] for k, v in r.sensors.items()})
    assert navigate(part, NavParams(method="linear")).report["distance_through_water_m"] == 0.0


def test_segments_whose_logs_lack_m_speed_take_their_speed_from_pitch():
    """A deployment of full-resolution logs (with m_speed) and decimated ones without it (amadeus:
    .dbd then .sbd): m_speed was carried from the last full log into the next, and a log that
    ended at the surface left ~0 m/s, so those dives' whole ground track became their current.
    Where a segment's log does not carry m_speed, its speed comes from depth rate and pitch, said."""
    m = simulate_mission(1, 3)
    parts = [(s.name, s.flight.columns["m_present_time"],
              {k: v for k, v in s.flight.columns.items() if not (k == "m_speed" and i % 2)})
             for i, s in enumerate(m.segments)]
    mixed = navigate(concat_segments(parts), NavParams(method="linear"))
    full = navigate(records_of(m), NavParams(method="linear"))
    pitch = navigate(records_of(m, drop=("m_speed",)), NavParams(method="linear"))
    cur = mixed.currents
    both = cur.u_mps.notna()
    assert both.sum() >= 4
    seg_of_dive = mixed.trajectory.segment.to_numpy()[mixed.phases.dives.i_start.to_numpy()]
    lacking = np.isin(seg_of_dive, [s.name for i, s in enumerate(m.segments) if i % 2])
    assert lacking[both.to_numpy()].any()
    # each dive's current is the one its own speed source gives (m_speed where logged, pitch where not)
    want_u = np.where(lacking, pitch.currents.u_mps, full.currents.u_mps)
    want_v = np.where(lacking, pitch.currents.v_mps, full.currents.v_mps)
    np.testing.assert_allclose(cur.u_mps[both], want_u[both], atol=0.01)
    np.testing.assert_allclose(cur.v_mps[both], want_v[both], atol=0.01)
    assert any("m_speed" in w and "pitch" in w for w in mixed.report["warnings"]), mixed.report["warnings"]


def test_segments_whose_logs_lack_m_heading_have_no_dead_reckoning():
    """Decimated logs sometimes leave m_heading out (SLOCUM.md): the last full log's heading was
    carried over a whole segment without one, a dive reckoned on one fixed heading and its error
    called current. Such a segment's dives are blind (no current, the track between the fixes),
    said; the other segments' dives are as before."""
    m = simulate_mission(1, 3)
    odd = {s.name for i, s in enumerate(m.segments) if i % 2}
    parts = [(s.name, s.flight.columns["m_present_time"],
              {k: v for k, v in s.flight.columns.items() if not (k == "m_heading" and s.name in odd)})
             for s in m.segments]
    mixed = navigate(concat_segments(parts), NavParams(method="linear"))
    full = navigate(records_of(m), NavParams(method="linear"))
    seg_of_dive = mixed.trajectory.segment.to_numpy()[mixed.phases.dives.i_start.to_numpy()]
    lacking = np.isin(seg_of_dive, list(odd))
    assert lacking.any() and (~lacking).any()
    assert mixed.currents.u_mps[lacking].isna().all()
    np.testing.assert_allclose(mixed.currents.u_mps[~lacking], full.currents.u_mps[~lacking], atol=1e-9)
    assert any("m_heading not in the logs of" in w for w in mixed.report["warnings"]), mixed.report["warnings"]
