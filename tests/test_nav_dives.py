"""gliderlog.nav.dives: dives and surfacings from depth, fixes and x_dr_state."""

import numpy as np

from gliderlog.nav.dives import detect_phases


def _profile():
    """surface 10 min (fix at 5 min), dive to 100 m with a yo top at 5 m, surface 10 min (fixes), dive, surface."""
    t = np.arange(0.0, 4 * 3600.0, 4.0)
    z = np.full(len(t), 0.3)
    dive1 = (t >= 600) & (t < 6000)
    dive2 = (t >= 6600) & (t < 12000)
    for d, a, b in ((dive1, 600, 6000), (dive2, 6600, 12000)):
        s = (t[d] - a) / (b - a)
        z[d] = 100 * np.abs(np.sin(2 * np.pi * s)) + 5 * (1 - np.abs(np.sin(2 * np.pi * s))) * (s > 0.05) * (s < 0.95)
    fix = np.zeros(len(t), bool)
    fix[np.searchsorted(t, [300.0, 6100.0, 6300.0, 12200.0])] = True
    return t, z, fix, dive1, dive2


def test_depth_only():
    t, z, fix, dive1, dive2 = _profile()
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.dives) == 2 and len(ph.surfacings) == 3
    # a dive starts and ends in water shallower than 1 m: what counts is depth > 1 m
    np.testing.assert_array_equal(ph.underwater, z > 1.0)
    assert ph.dives.surfacing_before.tolist() == [0, 1] and ph.dives.surfacing_after.tolist() == [1, 2]
    assert (ph.dive[ph.underwater] >= 0).all() and (ph.dive[~ph.underwater] == -1).all()
    assert set(ph.phase) == {"surface", "underwater"}


def test_shallow_excursions_and_yo_tops():
    t, z, fix, *_ = _profile()
    z = z.copy()
    z[(t > 100) & (t < 140)] = 2.0  # bobbing at the surface, never a dive
    i = np.flatnonzero(t > 3000)[0]
    z[i:i + 5] = 0.8  # a yo top nearly breaking surface, no fix: still the same dive
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.dives) == 2
    assert not ph.underwater[(t > 100) & (t < 140)].any()
    assert ph.underwater[i:i + 5].all()


def test_x_dr_state_decides_where_logged():
    t, z, fix, dive1, dive2 = _profile()
    st = np.full(len(t), np.nan)
    under = dive1 | dive2
    # logged on change only, like real files
    change = np.r_[True, under[1:] != under[:-1]]
    st[change] = np.where(under[change], 1.0, 4.0)
    ph = detect_phases(t, z, x_dr_state=st, fix_record=fix)
    np.testing.assert_array_equal(ph.underwater, under)


def test_surface_only_no_depth_and_mid_dive_starts():
    t = np.arange(0.0, 600.0, 4.0)
    ph = detect_phases(t, np.full(len(t), 0.2))
    assert len(ph.dives) == 0 and len(ph.surfacings) == 1 and not ph.underwater.any()
    ph = detect_phases(t, None)
    assert len(ph.dives) == 0 and not ph.underwater.any()
    ph = detect_phases(t, np.full(len(t), np.nan))
    assert len(ph.dives) == 0
    # records that begin and end underwater: one dive without surfacings
    ph = detect_phases(t, np.full(len(t), 50.0))
    assert ph.dives.surfacing_before.tolist() == [-1] and ph.dives.surfacing_after.tolist() == [-1]
    assert len(ph.surfacings) == 0
    ph = detect_phases(np.zeros(0), np.zeros(0))
    assert len(ph.dives) == 0 and len(ph.surfacings) == 0


def test_a_fix_logged_late_in_the_descent_belongs_to_its_surfacing():
    from gliderlog.nav.dives import fix_nav_record, fix_surfacing

    t, z, fix, dive1, dive2 = _profile()
    late = np.flatnonzero(dive1)[20]  # 80 s into the first dive, as decimated .sbd files log it
    very_late = np.flatnonzero(dive1)[400]  # half an hour in: nobody's
    fix[[late, very_late]] = True
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.dives) == 2  # the late fix does not split the dive
    sid = fix_surfacing(ph, t, latency_s=600.0)
    assert sid[late] == 0 and sid[very_late] == -1
    rec = np.flatnonzero(fix)
    placed = fix_nav_record(ph, rec, sid[rec])
    assert placed[rec == late][0] == ph.surfacings.i_end.iat[0]
    assert (placed[rec != late] == rec[rec != late]).all()


def test_fix_without_its_own_depth_is_at_the_surface():
    """Decimated files log depth underwater only: the last depth carried over a surfacing's fixes
    (3.3 m, climbing) must not make them underwater."""
    t = np.arange(0.0, 2000.0, 10.0)
    z = np.where((t > 100) & (t < 1500), 20.0, np.nan)
    z[(t > 100) & (t < 1500)] = 3.0 + 20.0 * np.sin(np.pi * (t[(t > 100) & (t < 1500)] - 100) / 1400)
    fix = (t < 100) | (t > 1500)
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.dives) == 1 and len(ph.surfacings) == 2
    assert not ph.underwater[fix].any()


def test_a_fix_logged_without_depth_deep_in_the_descent_does_not_make_a_surfacing():
    """usf-sam .sbd logs a fix 10 minutes into the descent on a record without depth, 17 s from
    logged depths of 16.8 and 13.0 m: no glider reaches the surface and back in that time, so it
    is underwater (a late fix of the surfacing before), not a one-record surfacing splitting the
    dive. A fix far in time from any logged depth stays at the surface."""
    from gliderlog.nav.dives import fix_surfacing

    t, z, fix, dive1, dive2 = _profile()
    z = z.copy()
    deep = np.flatnonzero(dive1)[140]  # 560 s into the first dive
    z[deep] = np.nan
    fix[deep] = True
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.dives) == 2 and len(ph.surfacings) == 3
    assert ph.underwater[deep]
    assert fix_surfacing(ph, t, latency_s=600.0)[deep] == 0
    # the same fix with the depths around it unlogged for minutes: it may be a surfacing
    gap = np.flatnonzero(dive1)[100:180]
    z[gap] = np.nan
    ph = detect_phases(t, z, fix_record=fix)
    assert not ph.underwater[deep]


def _glider_day(offsets: bool, surface_s: float = 180.0, fix_every_s: float = 15.0, seed: int = 3):
    """Two-hour dives to 150 m at 0.15 m/s and short surfacings with fixes every fix_every_s;
    with `offsets`, the depth sensor reads 0.05 m at some surface records and 2-3 m at others
    (as a real deployment's did), and no x_dr_state is logged."""
    rng = np.random.default_rng(seed)
    dt, dive_s = 4.0, 7200.0
    t, z, fix, truth_surface = [], [], [], []
    t0 = 0.0
    for k in range(12):
        ts = t0 + np.arange(0.0, surface_s, dt)
        zs = np.where(rng.random(len(ts)) < 0.5, 0.05, rng.uniform(2.0, 3.0, len(ts))) if offsets else np.full(len(ts), 0.2)
        fs = np.zeros(len(ts), bool)
        fs[(np.round((ts - t0 - 20.0) / fix_every_s) * fix_every_s + t0 + 20.0 - ts == 0) & (ts - t0 >= 20.0)] = True
        td = ts[-1] + dt + np.arange(0.0, dive_s, dt)
        s = (td - td[0]) / dive_s
        zd = 150.0 * np.abs(np.sin(2 * np.pi * s)) + 1.5
        t += [ts, td]; z += [zs, zd]; fix += [fs, np.zeros(len(td), bool)]
        truth_surface += [np.ones(len(ts), bool), np.zeros(len(td), bool)]
        t0 = td[-1] + dt
    return np.concatenate(t), np.concatenate(z), np.concatenate(fix), np.concatenate(truth_surface)


def test_surfacings_with_a_depth_offset_and_no_x_dr_state_are_found_from_their_fixes():
    t, z, fix, surface = _glider_day(offsets=True)
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.surfacings) == 12 and len(ph.dives) == 12  # not one day-long "dive"
    assert not ph.underwater[fix].any()  # a surfacing with fixes is never inside a dive
    # every true surface record is surface except the few where the ascent/descent is still shallow
    assert (ph.underwater == ~surface).mean() > 0.995


def test_one_minute_surfacings_are_kept():
    t, z, fix, surface = _glider_day(offsets=True, surface_s=60.0, fix_every_s=10.0)
    ph = detect_phases(t, z, fix_record=fix)
    assert len(ph.surfacings) == 12 and not ph.underwater[fix].any()


def test_without_offsets_the_depth_rule_is_unchanged():
    t, z, fix, surface = _glider_day(offsets=False)
    ph = detect_phases(t, z, fix_record=fix)
    np.testing.assert_array_equal(ph.underwater, z > 1.0)


def test_x_dr_state_is_not_carried_into_segments_that_do_not_log_it():
    """A full-resolution segment logs x_dr_state and ends at the surface (state 4); the decimated
    segments after it do not log the sensor. Its last state is no knowledge of theirs: their yo
    tops (2 m, above the 3 m a dive must reach, below the 1 m of the surface) stay in one dive,
    as depth alone says (amadeus: .dbd then .sbd; the carried 4 made each yo top a surfacing).
    A later segment that logs the state starts unknown, until its first logged value."""
    from gliderlog.nav.navigate import NavParams as Params
    from gliderlog.nav.records import concat_segments
    from gliderlog.nav.stages import find_phases

    t0 = np.arange(0.0, 600.0, 4.0)  # segment A: surface, state logged
    a = {"m_depth": np.full(len(t0), 0.2), "x_dr_state": np.full(len(t0), np.nan)}
    a["x_dr_state"][[0, 50]] = [3.0, 4.0]
    t1 = np.arange(600.0, 4200.0, 4.0)  # segment B: one dive of yos with 2 m tops, no state sensor
    s = (t1 - 600.0) / 3600.0
    z = 2.0 + 60.0 * np.abs(np.sin(3 * np.pi * s))
    z[:10], z[-10:] = np.linspace(0.2, 2.0, 10), np.linspace(2.0, 0.2, 10)
    b = {"m_depth": z}
    t2 = np.arange(4200.0, 4800.0, 4.0)  # segment C: the surface again, the state sensor logged, no value
    c = {"m_depth": np.full(len(t2), 0.2), "x_dr_state": np.full(len(t2), np.nan)}
    records = concat_segments([("a", t0, a), ("b", t1, b), ("c", t2, c)])
    ph = find_phases(records, Params())
    assert len(ph.dives) == 1, ph.dives
    dive_b = (records.segment == 1) & (records.get("m_depth") > 1.0)
    assert ph.underwater[dive_b].all()
    assert not ph.underwater[records.segment == 2].any()
