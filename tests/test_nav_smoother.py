"""Method "smoother" (gliderlog.nav.smoother): exactness, calibration recovery, robustness, contracts."""

import json

import numpy as np
import pyarrow as pa
import pytest
import scipy.sparse as sp

from gliderlog.evaluate.truth import horizontal_error_m, truth_positions
from gliderlog.nav.navigate import TRAJECTORY_COLUMNS, NavParams, navigate
from gliderlog.nav.records import concat_segments
from gliderlog.nav.smoother import SmootherConfig, posterior, quadratic_forms
from gliderlog.nav.smoother.banded import factor
from gliderlog.nav.smoother.system import partial_sums
from gliderlog.schemas import arrow_schema
from gliderlog.simulate.mission import simulate_mission
from tests.test_nav_navigate import current_errors, records_of, truth_enu

SMOOTHER = NavParams(method="smoother")
MERIDIAN = ((36.70, -122.40), (36.88, -122.40))


def track_errors(res, m):
    te, tn = truth_enu(m, res.origin)
    return np.hypot(res.trajectory.east_m - te, res.trajectory.north_m - tn).to_numpy()


def with_errors(m, bias_deg=0.0, speed_scale=1.0, edit=None):
    """The mission's flight records with a compass bias (m_heading reads true + bias) and a speed
    scale (m_speed = true x scale) laid on; the truth is unchanged. edit(columns) may change more."""
    parts = []
    for s in m.segments:
        c = dict(s.flight.columns)
        c["m_heading"] = np.mod(c["m_heading"] + np.radians(bias_deg), 2 * np.pi)
        c["m_speed"] = c["m_speed"] * speed_scale
        parts.append((s.name, c["m_present_time"], c))
    r = concat_segments(parts)
    if edit is not None:
        edit(r)
    return r


@pytest.fixture(scope="module")
def meridian():
    return simulate_mission(2, 11, ideal=True, ideal_current=(0.0, 0.1), waypoints=MERIDIAN)


def test_ideal_mission_is_recovered_exactly(meridian):
    res = navigate(records_of(meridian), SMOOTHER)
    assert current_errors(res, meridian).max() < 3e-5  # measured 7.6e-6 m/s
    assert np.nanmax(track_errors(res, meridian)) < 0.1  # measured 0.027 m
    assert res.trajectory.pos_err_m.notna().all() and (res.trajectory.pos_err_m > 0).all()


def test_ideal_default_geometry_within_1mm_per_s():
    """The default box (20 km east): the smoother turns each dive's DR by the meridian convergence
    at its position (true headings are from the local north, as in the simulator's ellipsoid truth);
    what is left is a dive's bend out of its tangent plane, as for the other methods (measured
    0.60 m, 2.9e-4 m/s, compass bias -0.012 deg)."""
    m = simulate_mission(2, 1, ideal=True)
    res = navigate(records_of(m), SMOOTHER)
    assert current_errors(res, m).max() < 6e-4
    assert np.nanmax(track_errors(res, m)) < 1.0


@pytest.fixture(scope="module")
def calibration():
    """10 days in the default box, no error but a 2 deg compass bias and a 5 % fast m_speed."""
    m = simulate_mission(10, 2, ideal=True, ideal_current=(0.10, 0.05))
    return m, navigate(with_errors(m, 2.0, 1.05), SMOOTHER)


def test_known_compass_bias_and_speed_scale_are_recovered(calibration):
    m, res = calibration
    s = res.report["smoother"]
    assert s["compass_bias_deg"] == pytest.approx(2.0, abs=0.2), s
    assert s["speed_factor"] * 1.05 == pytest.approx(1.0, abs=0.002), s
    assert abs(s["compass_bias_deg"] - 2.0) < 3 * s["compass_bias_err_deg"]
    # with the calibration the currents and the track are nearly exact again; linear cannot do it
    lin = navigate(with_errors(m, 2.0, 1.05), NavParams(method="linear"))
    err, err_lin = current_errors(res, m), current_errors(lin, m)
    assert np.sqrt(np.mean(err**2)) < 0.002 < np.sqrt(np.mean(err_lin**2))
    assert np.nanmax(track_errors(res, m)[m.aux.underwater.to_numpy()]) < 15.0


def test_the_current_error_given_the_calibration_is_the_dives_own_share(calibration):
    """Per dive in the report: err_mps with the compass and speed calibration known, below err_mps
    where the calibration is estimated; the known 2 deg / 5 % errors are recovered so well here
    that the dives' current errors lie within it too."""
    m, res = calibration
    given = np.array(res.report["smoother"]["err_given_calibration_mps"], float)
    err = res.currents["err_mps"].to_numpy(float)
    ok = np.isfinite(err)
    assert ok.sum() > 50 and np.array_equal(np.isfinite(given), ok)
    assert np.all(given[ok] < err[ok]) and np.median(given[ok]) < 0.5 * np.median(err[ok])
    assert np.median(current_errors(res, m)) < np.median(given[ok])


def test_the_report_carries_the_calibration(calibration):
    _, res = calibration
    rep = json.loads(json.dumps(res.report))
    s = rep["smoother"]
    for k in ("compass_bias_deg", "compass_bias_err_deg", "deviation_cos_deg", "deviation_sin_deg",
              "deviation_cos_err_deg", "deviation_sin_err_deg", "speed_factor", "speed_factor_err"):
        assert np.isfinite(s[k]), k
    assert s["deviation_estimated"] and s["heading_r2"] < 0.5  # the box spreads headings round the compass
    assert rep["method"] == "smoother" and rep["parameters"]["smoother_knot_s"] == 3600.0
    assert s["converged"] and s["iterations"] < SmootherConfig().max_iter


def test_no_deviation_on_a_back_and_forth_line(meridian):
    """On one line a one-cycle deviation looks like a constant current: it is held at 0."""
    s = navigate(records_of(meridian), SMOOTHER).report["smoother"]
    assert not s["deviation_estimated"] and s["heading_r2"] > 0.9
    assert s["deviation_cos_deg"] == 0.0 or abs(s["deviation_cos_deg"]) < 1e-6


def _bad_fixes(r, m, stale_m=150.0, outlier_m=120.0):
    """The first fix of every surfacing (after the first) moved stale_m east, and the middle fix of
    every third surfacing outlier_m north: within the fix QC's speed limit, so both reach navigation."""
    lat = r.sensors["m_gps_lat"]
    rec = np.flatnonzero(np.isfinite(lat))
    under = m.aux.underwater.to_numpy()
    group = np.cumsum(np.r_[True, under[rec[1:] - 1].astype(bool) | (np.diff(rec) > 50)])
    for g in np.unique(group)[1:]:
        sel = rec[group == g]
        if len(sel) < 3:
            continue
        # NMEA minutes: 1' of latitude is 1852 m
        r.sensors["m_gps_lon"][sel[0]] -= stale_m / (1852.0 * np.cos(np.radians(36.8)))
        if g % 3 == 0:
            r.sensors["m_gps_lat"][sel[len(sel) // 2]] += outlier_m / 1852.0


def test_stale_first_fixes_and_outliers_are_outvoted(meridian):
    m = meridian
    clean = navigate(records_of(m), SMOOTHER)
    r = records_of(m)
    _bad_fixes(r, m)
    res = navigate(r, SMOOTHER)
    assert res.fixes.valid.sum() == clean.fixes.valid.sum()  # QC lets them through
    err = current_errors(res, m)
    assert err.max() < 0.002, err.max()
    assert np.nanmax(track_errors(res, m)) < 10.0
    assert res.report["surface_fit_outliers"] > 0  # the outliers are down-weighted and said so
    lin = navigate(r, NavParams(method="linear"))
    assert np.sqrt(np.mean(current_errors(lin, m) ** 2)) > 5 * np.sqrt(np.mean(err**2))


def test_one_surfacing_no_fixes_no_heading_are_graceful():
    m = simulate_mission(1, 3)
    # one surfacing: the opening surface interval and the first dive only
    s0 = m.segments[0]
    cols = s0.flight.columns
    res = navigate(concat_segments([(s0.name, cols["m_present_time"], cols)]), SMOOTHER)
    tr = res.trajectory
    assert tr.east_m.notna().all() and np.isfinite(res.currents.u_mps).all()
    assert (tr.pos_err_m[tr.phase == "underwater"] > tr.pos_err_m[tr.phase == "surface"].max()).any()
    json.dumps(res.report)
    # no fixes: nothing placed, no current, no crash
    res = navigate(records_of(m, drop=("m_gps_lat", "m_gps_lon")), SMOOTHER)
    assert res.trajectory.lat.isna().all() and res.currents.u_mps.isna().all()
    assert res.trajectory.pos_err_m.isna().all()
    json.dumps(res.report)
    # no compass: no current, the track interpolated between surfacings
    res = navigate(records_of(m, drop=("m_heading",)), SMOOTHER)
    assert res.currents.u_mps.isna().all() and res.trajectory.lat.notna().all()
    under = res.trajectory[res.trajectory.phase == "underwater"]
    assert set(under.source) == {"interpolated"}
    # nothing at all
    res = navigate(concat_segments([]), SMOOTHER)
    assert len(res.trajectory) == 0 and len(res.currents) == 0


def test_a_dive_no_fix_brackets_has_no_current():
    """The current of a dive before the first fix or after the last is the prior's, not a
    measurement: NaN, as the linear method has it, with its err_mps and closing error. A
    deployment of one fix had every dive's current at 0 +- 2.8 m/s (and the DAC export passed
    the zeros on); the last dive of a mission whose last surfacing got no fix, likewise."""
    m = simulate_mission(1, 3)
    r = records_of(m)
    valid = np.flatnonzero(np.isfinite(r.sensors["m_gps_lat"]))
    one = records_of(m)
    keep = valid[len(valid) // 2]
    for name in ("m_gps_lat", "m_gps_lon"):
        v = one.sensors[name][keep]
        one.sensors[name][:] = np.nan
        one.sensors[name][keep] = v
    c = navigate(one, SMOOTHER).currents
    assert len(c) > 3 and c.u_mps.isna().all() and c.err_mps.isna().all() and c.closing_error_m.isna().all()
    # the fixes of the last surfacing gone: its dive has no current, the others theirs
    full = navigate(r, SMOOTHER).currents
    last_dive_end = full.t_end.iloc[-1].timestamp()
    late = r.time_s > last_dive_end
    for name in ("m_gps_lat", "m_gps_lon"):
        r.sensors[name][late] = np.nan
    c = navigate(r, SMOOTHER).currents
    assert np.isnan(c.u_mps.iloc[-1]) and np.isnan(c.closing_error_m.iloc[-1])
    assert np.isfinite(c.u_mps.iloc[:-1]).all() and np.isfinite(full.u_mps).all()


def test_a_short_mission_s_errors_hold_the_calibration_it_cannot_yet_estimate():
    """Under MIN_CALIBRATION_DIVES the compass bias and speed factor are held at 0 for the solve,
    but they are not known: err_mps holds their priors. It had held them as exact: a 1-day
    mission's currents, off by the simulator's sensor errors (1.8 cm/s), had err_mps of 0.2 cm/s,
    no dive within 1 sigma (now all, at about twice the error: the priors are wider than the
    simulator's errors)."""
    m = simulate_mission(1, 4)
    res = navigate(records_of(m), SMOOTHER)
    s = res.report["smoother"]
    assert not s["calibrated"] and abs(s["speed_factor"] - 1.0) < 1e-9 and abs(s["compass_bias_deg"]) < 1e-9
    assert 0.02 < s["speed_factor_err"] <= SmootherConfig().speed_sigma  # the prior, a little narrowed (0.069)
    ce, err = current_errors(res, m), res.currents.err_mps.to_numpy()
    assert np.mean(ce <= err) >= 0.6, (ce, err)
    assert np.median(err) < 4 * np.median(ce)


def test_outputs_follow_the_contracts():
    m = simulate_mission(2, 5)
    res = navigate(records_of(m), SMOOTHER)
    assert list(res.trajectory.columns) == TRAJECTORY_COLUMNS
    for name, df in (("fixes", res.fixes), ("trajectory", res.trajectory), ("currents", res.currents)):
        schema = arrow_schema(name)
        assert list(df.columns) == schema.names
        pa.Table.from_pandas(df, schema=schema, preserve_index=False)
    tr, c = res.trajectory, res.currents
    assert set(tr.source) <= {"surface_fit", "corrected", "dead_reckoned", "interpolated"}
    assert (c.err_mps > 0).all() and (c.err_mps < 0.05).all() and (tr.pos_err_m > 0).all()
    # the other methods have no posterior: NaN, not a made-up figure
    assert navigate(records_of(m), NavParams(method="surface")).trajectory.pos_err_m.isna().all()


@pytest.mark.parametrize("columns_per_block", [7, None])  # several blocks, the last one short; one block
def test_posterior_variances_equal_a_dense_inverse(columns_per_block, monkeypatch):
    if columns_per_block:
        monkeypatch.setattr(posterior, "_BLOCK_BYTES", 8 * 56 * columns_per_block)  # 56 band unknowns
    rng = np.random.default_rng(0)
    n = 60
    a = sp.vstack([sp.random(200, n, density=0.05, random_state=1) + sp.eye(200, n),
                   sp.csr_matrix(rng.standard_normal((10, n)))])
    h = (a.T @ a).tocsc()
    lin = sp.random(30, n, density=0.2, random_state=2).tocsr()
    got = quadratic_forms(h, lin, rng.permutation(n - 4).astype(float), ng=4)
    want = np.einsum("ij,ji->i", lin.toarray(), np.linalg.solve(h.toarray(), lin.toarray().T))
    np.testing.assert_allclose(got, want, rtol=1e-9)


def _banded_problem(n=80, width=5, ng=3, seed=3):
    """A normal matrix banded in the time order of its first n unknowns (shuffled in H's own order),
    bordered by ng dense unknowns, as the smoother's is."""
    rng = np.random.default_rng(seed)
    t = rng.permutation(n).astype(float)  # unknown i sits at time t[i]
    at = np.argsort(t)
    rows = []
    for k in range(n - width):  # each row couples width + 1 unknowns neighbouring in time, and the border
        r = np.zeros(n + ng)
        r[at[k:k + width + 1]] = rng.standard_normal(width + 1)
        r[n:] = rng.standard_normal(ng)
        rows.append(r)
    a = np.vstack(rows + [np.eye(n + ng)])
    return sp.csc_matrix(a.T @ a), t, at


def test_the_band_of_the_inverse_is_the_dense_inverse_there():
    from gliderlog.nav.smoother.banded import factor

    h, t, at = _banded_problem()
    n = len(t)
    f = factor(h, t, 3)
    band = f.band_of_inverse()
    inv = np.linalg.inv(h.toarray()[:n, :n][np.ix_(f.perm, f.perm)])
    assert band.shape[0] - 1 == 5
    for d in range(band.shape[0]):
        np.testing.assert_allclose(band[d, :n - d], np.diag(inv, -d), rtol=1e-10, atol=1e-14)


def test_posterior_variances_of_local_and_wide_functionals_equal_a_dense_inverse():
    """Rows within the band's width take the band of the inverse; the rest the triangular sweep."""
    h, t, at = _banded_problem()
    n = len(t)
    rng = np.random.default_rng(4)
    lin = np.zeros((40, n + 3))
    for i in range(40):
        k = rng.integers(0, n - 5)
        span = 5 if i % 4 else 30  # one row in four reaches past the band
        cols = at[np.unique(np.r_[k, min(k + span, n - 1), rng.integers(k, min(k + span, n - 1) + 1, 3)])]
        lin[i, cols] = rng.standard_normal(len(cols))
        lin[i, n + i % 3] = rng.standard_normal()
    got = quadratic_forms(h, sp.csr_matrix(lin), t, ng=3)
    want = np.einsum("ij,ji->i", lin, np.linalg.solve(h.toarray(), lin.T))
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # given the last 2 border unknowns: the inverse of H without their rows and columns
    keep = n + 1
    got = quadratic_forms(h, sp.csr_matrix(lin), t, ng=3, given=2)
    want = np.einsum("ij,ji->i", lin[:, :keep], np.linalg.solve(h.toarray()[:keep, :keep], lin[:, :keep].T))
    np.testing.assert_allclose(got, want, rtol=1e-9)
    assert np.all(got < np.einsum("ij,ji->i", lin, np.linalg.solve(h.toarray(), lin.T)))


def test_partial_sums_by_chunks_are_one_cumulative_sum():
    """Each dive's sums up to its evaluation records, made a chunk of records at a time, are the
    very numbers (not just close) of one cumulative sum over all records, across chunk edges."""
    rng = np.random.default_rng(5)
    n = 3 * (1 << 16) + 123
    cols = rng.standard_normal((3, n)) * rng.uniform(0, 1e4, n)
    start = np.sort(rng.integers(0, n - 1, 40))
    rec = np.sort(rng.integers(start[:, None], n, (40, 5)), axis=1)
    got = partial_sums(lambda rows: cols[:, rows], n, start, rec)
    cs = np.cumsum(cols, axis=1)
    want = np.stack([c[rec] - c[start][:, None] for c in cs], -1)
    assert got.shape == (40, 5, 3)
    assert np.array_equal(got, want)
    assert partial_sums(lambda rows: (), n, start, rec).shape == (40, 5, 0)


def test_banded_factor_solves_and_gives_the_log_determinant():
    """The smoother's one factorisation (band in time order, dense border) against dense algebra,
    on a matrix whose band unknowns are shuffled: `factor` orders them by their times."""
    rng = np.random.default_rng(3)
    m, ng = 80, 6
    band = sp.diags([rng.uniform(1, 2, m)] + [rng.uniform(-0.3, 0.3, m - k) for k in (1, 2, 3)], [0, 1, 2, 3])
    # rows like a dive's: a few neighbouring band unknowns and every border one (the globals)
    dive = sp.hstack([sp.diags([rng.standard_normal(m), rng.standard_normal(m - 1)], [0, 1]),
                      sp.csr_matrix(rng.standard_normal((m, ng)))])
    a = sp.vstack([sp.block_diag([band, sp.eye(ng)]), dive]).tocsr()
    q = np.r_[rng.permutation(m), np.arange(m, m + ng)]  # unknown i of h is unknown q[i] in time order
    h = (a.T @ a).tocsr()[q][:, q]
    f = factor(h, q[:m].astype(float), ng)
    assert f.cb.shape[0] <= 4  # the band found: 3 off-diagonals
    rhs = rng.standard_normal(m + ng)
    np.testing.assert_allclose(f.solve(rhs), np.linalg.solve(h.toarray(), rhs), rtol=1e-9, atol=1e-12)
    assert f.logdet() == pytest.approx(np.linalg.slogdet(h.toarray())[1], rel=1e-12)


def test_the_deployment_sets_its_own_dead_reckoning_noise(calibration):
    """Empirical Bayes: a clean mission keeps the priors' noise (factors 1); the same mission with
    each segment's speed off by a random 10 % (1 sigma; a pitch-derived speed, a fouled hull) has
    its DR noise raised by the marginal likelihood (measured x8), and its pos_err_m still covers
    the truth (86 % of underwater records within 1 sigma, the track erring 30 m RMS)."""
    m, res = calibration
    s = res.report["smoother"]
    assert (s["current_noise_factor"], s["dr_noise_factor"]) == (1.0, 1.0)
    rng = np.random.default_rng(7)
    scale = 1.0 + rng.normal(0.0, 0.10, len(m.segments))

    def noisy(r):
        r.sensors["m_speed"] *= scale[r.segment]

    r = with_errors(m, 0.0, 1.0, edit=noisy)
    noisy_res = navigate(r, SMOOTHER)
    s = noisy_res.report["smoother"]
    assert s["dr_noise_factor"] >= 4.0, s
    under = m.aux.underwater.to_numpy()
    err = track_errors(noisy_res, m)[under]
    sig = noisy_res.trajectory.pos_err_m.to_numpy()[under]
    share = np.mean(err <= sig)
    assert 0.6 <= share <= 0.9, share


def test_surfacings_further_apart_than_max_tie_tie_nothing(meridian):
    """A clock that jumps 100 days during a surfacing (records kept: they are plausible) must not tie
    the surfacings either side: that row had the normal matrix's band span the 2,400 knots between
    them (5 minutes and 0.9 GiB for a day of logs). The dive after the jump is left unclosed (no current, dead-reckoned from its start) and every other dive is as exact as ever."""
    assert 100 * 86400.0 > SmootherConfig().max_tie_s
    jump = 100 * 86400.0
    half = len(meridian.segments) // 2

    def later(r):
        k = np.searchsorted(r.time_s, float(meridian.segments[half].flight.columns["m_present_time"][0]))
        r.time_s[k:] += jump
        r.sensors["m_present_time"][k:] += jump

    r = with_errors(meridian, edit=later)
    res = navigate(r, NavParams(method="smoother"))
    c = res.currents
    t0 = (c.t_start.astype("int64") / 1e9).to_numpy()
    t1 = (c.t_end.astype("int64") / 1e9).to_numpy()
    across = np.flatnonzero(t0[1:] - t1[:-1] > jump / 2) + 1  # the dive from the surfacing the jump is in
    assert len(across) == 1 and np.isnan(c.u_mps.iloc[across[0]]), c[["dive", "t_start", "t_end", "u_mps"]]
    rest = np.setdiff1d(np.arange(len(c)), across)
    assert np.nanmax(np.hypot(c.u_mps.to_numpy()[rest] - 0.0, c.v_mps.to_numpy()[rest] - 0.1)) < 1e-3


@pytest.mark.parametrize("gap_d", [4.95, 20.0])
def test_a_gap_in_the_records_at_the_surface_leaves_the_next_dive_tied(meridian, gap_d):
    """Records that stop mid-surfacing for days (the glider on deck, files missing) and resume
    there before it dives: the dive after is an ordinary one, closed, its current as exact as the
    others'. It was left unclosed (current NaN) once the gap, the surfacing and the dive together
    passed max_tie_s: a gap of 4.95 days blanked a dive that one of 4.5 kept."""
    under = meridian.aux.underwater.to_numpy()
    t_all = meridian.aux.time.astype("int64").to_numpy() / 1e9
    half = len(meridian.segments) // 2
    k0 = np.searchsorted(t_all, float(meridian.segments[half].flight.columns["m_present_time"][0]))
    last = k0 - 1 - np.argmax(under[:k0][::-1] == 0)  # the surfacing before segment `half` dives
    first = last - np.argmax(under[:last + 1][::-1])
    cut = t_all[(first + last) // 2]  # its middle (12 minutes at the surface; a dive of 2 h after)

    def later(r):
        k = np.searchsorted(r.time_s, cut)
        r.time_s[k:] += gap_d * 86400.0
        r.sensors["m_present_time"][k:] += gap_d * 86400.0

    res = navigate(with_errors(meridian, edit=later), SMOOTHER)
    c = res.currents
    assert len(c) == len(meridian.truth_currents) and c.u_mps.notna().all(), c[["dive", "t_start", "u_mps"]]
    assert np.hypot(c.u_mps - 0.0, c.v_mps - 0.1).max() < 1e-3


def test_prediction_at_surfacing_uses_the_calibrated_dr(calibration):
    """A constant current: DR with the calibration and the previous dive's current predicts each
    surfacing; raw DR would miss by the 5 % speed and 2 deg compass errors (~hundreds of metres).
    (The first dive and the one after the mission restart use the glider's own current, as the
    glider does: those miss by the current's whole drift.)"""
    m, res = calibration
    pred = np.array([d["prediction_error_m"] for d in res.report["per_dive"]], float)
    closing = res.currents.closing_error_m.to_numpy(float)
    assert np.nanmedian(closing) > 100.0  # the raw DR's miss, what the calibration removes
    assert np.median(pred) < 2.0 and np.sum(pred > 15.0) <= 2, pred


def test_a_long_surfacing_drifts_along_a_curve_not_a_line():
    """1-3 h at the surface, the tide turns the surface current: one constant drift per surfacing
    missed the path most at its ends, where the dives begin and end (15.8 m median, 66 m at worst,
    here); the drift's rate of change within a surfacing follows it."""
    m = simulate_mission(3, 4, surface_minutes=(60.0, 180.0))
    res = navigate(records_of(m), SMOOTHER)
    tr = res.trajectory
    lat_t, lon_t = truth_positions(m.truth, records_of(m).time_s)
    err = horizontal_error_m(tr["lat"].to_numpy(), tr["lon"].to_numpy(), lat_t, lon_t)
    s = res.phases.surfacings
    ends = np.r_[s.i_start.to_numpy()[1:], s.i_end.to_numpy()[:-1]]  # the first surfacing starts no dive's end
    assert len(s) >= 10
    assert np.nanmedian(err[ends]) < 5.0 and np.nanmax(err[ends]) < 15.0, err[ends]


@pytest.mark.parametrize("hours", [10, 48])
def test_a_deployment_that_starts_with_hours_at_the_surface(hours):
    """The first dive starts from a surfacing of 10 or 48 hours (a glider left drifting before its
    mission). Its drift bends, in metres at the departure, so the problem stays well conditioned
    (one straight drift missed the departure: 61 m track RMS after 10 h); past 3 hours it drifts in
    pieces joined in position and drift, so the surface track follows its fixes (one bend over the
    whole surfacing: 58 m RMS at the surface after 10 h, 233 m after 48 h with most fixes set aside,
    and 70 m underwater) and the dives are placed as after a short one."""
    m = simulate_mission(4, 2, start_surface_minutes=(60.0 * hours, 60.0 * hours))
    short = simulate_mission(4, 2, start_surface_minutes=(8.0, 8.0))
    rms = []
    for mission in (m, short):
        res = navigate(records_of(mission), SMOOTHER)
        err = track_errors(res, mission)
        under = mission.aux.underwater.to_numpy()
        rms.append(np.sqrt(np.nanmean(err[under] ** 2)))
        if mission is m:
            surface = err[(res.trajectory.phase == "surface").to_numpy()]
            assert np.sqrt(np.nanmean(surface ** 2)) < 10.0, np.nanpercentile(surface, [50, 95, 100])
            assert res.report["smoother"]["fixes_downweighted"] < 0.05 * res.report["smoother"]["fixes"]
            assert len(res.report["smoother"]["surface_drift_mps"]) == len(res.phases.surfacings)
    assert rms[0] < 1.2 * rms[1] + 2.0, rms


def test_a_clock_jump_inside_a_long_surfacing_leaves_the_track_on_its_fixes():
    """Two days at the surface whose records jump 100 days after 6 hours (a clock set wrong, files
    missing): one bent drift from the first record to the last could follow neither side (fix
    residuals 524 m RMS, 2,339 of the fixes set aside); in pieces, with the gap one of its own,
    each side keeps its own drift."""
    m = simulate_mission(4, 2, start_surface_minutes=(2880.0, 2880.0))
    r = records_of(m)
    k = np.searchsorted(r.time_s, r.time_s[0] + 6 * 3600.0)
    r.time_s[k:] += 100 * 86400.0
    r.sensors["m_present_time"][k:] += 100 * 86400.0
    res = navigate(r, SMOOTHER)
    tr, f = res.trajectory, res.fixes[res.fixes.valid]
    at = np.searchsorted(tr.time.to_numpy(), f.time.to_numpy())
    err = horizontal_error_m(tr.lat.to_numpy()[at], tr.lon.to_numpy()[at], f.lat.to_numpy(), f.lon.to_numpy())
    assert np.sqrt(np.mean(err ** 2)) < 20.0, np.percentile(err, [50, 95, 100])  # measured 3.2 m (10.0 with the gap drifting as the piece before)
    assert res.report["smoother"]["fixes_downweighted"] < 0.01 * len(f)
    assert np.isfinite(tr.pos_err_m).all()


def test_a_heading_less_deployment_places_a_surfacing_without_fixes_at_the_glider_s_pace():
    """A log without m_heading (the glider_export CSV carries none) leaves every dive blind: the
    smoother tied each blind dive's ends only loosely, each on its own, so that a surfacing whose
    fixes are withheld was pulled towards the nearer of its neighbours (withheld-fix RMS 1.24x
    linear's on 6 days of such CSV). The velocity over ground carrying on from one blind dive to
    the next places it as the glider's pace does: no worse than linear's time interpolation."""
    from gliderlog.evaluate.withhold import deny, errors_at, plan

    m = simulate_mission(4, 3)
    records = records_of(m, drop=("m_heading",))
    full = navigate(records, NavParams(method="linear"))
    p = plan(records, full.fixes, full.phases, 4)
    rms = {}
    for method in ("linear", "smoother"):
        errs = []
        for r in range(4):
            denied = deny(records, p.record[p.withheld(r)])
            tr = navigate(denied, NavParams(method=method)).trajectory
            rows = p.scored_in(r)
            errs.append(errors_at(tr, p.nav_record[rows], p.lat[rows], p.lon[rows]))
        e = np.concatenate(errs)
        rms[method] = float(np.sqrt(np.nanmean(e ** 2)))
    assert rms["smoother"] <= rms["linear"]


def _dead_reckoned_errors(m, keep: np.ndarray):
    """(result, error and pos_err_m per record, which are dead-reckoned) of the smoother on the kept records."""
    res = navigate(_records_kept(m, keep), SMOOTHER)
    te, tn = truth_enu(m, res.origin)
    tr = res.trajectory
    err = np.hypot(tr.east_m - te[keep], tr.north_m - tn[keep]).to_numpy()
    return res, err, tr.pos_err_m.to_numpy(), (tr.source == "dead_reckoned").to_numpy()


def _records_kept(m, keep: np.ndarray):
    """The mission's flight records where `keep` (over all its records, in order)."""
    parts, o = [], 0
    for s in m.segments:
        c = s.flight.columns
        k = keep[o:o + len(c["m_present_time"])]
        o += len(k)
        if k.any():
            parts.append((s.name, c["m_present_time"][k], {name: v[k] for name, v in c.items()}))
    return concat_segments(parts)


@pytest.mark.parametrize("end", ["log ends underwater", "log starts underwater"])
def test_an_open_dive_carries_the_error_of_its_current_and_calibration(end):
    """A dive with a surfacing at one end only (the glider still down in a watch pass, a log that
    starts mid-dive) is reckoned from that surfacing with the calibrated DR and the current of its
    neighbours: its pos_err_m must hold their uncertainty too. It held the surfacing's alone: 18 %
    and 23 % of such records within 1 sigma, 15-40x too small on a longer dive."""
    m = simulate_mission(2, 5)
    under = m.aux.underwater.to_numpy().astype(int)
    starts, ends = np.flatnonzero(np.diff(under) == 1) + 1, np.flatnonzero(np.diff(under) == -1) + 1

    def mid(j):
        return (starts[j] + ends[ends > starts[j]][0]) // 2

    keep = np.zeros(len(under), bool)
    keep[slice(0, mid(-2)) if end == "log ends underwater" else slice(mid(1), None)] = True
    res, err, sig, dr = _dead_reckoned_errors(m, keep)
    assert dr.sum() > 500
    assert np.mean(err[dr] <= sig[dr]) >= 0.6, (np.median(err[dr]), np.median(sig[dr]))
    assert np.median(sig[dr]) < 5 * np.median(err[dr])  # measured 2.8x and 2.1x


def test_a_log_of_its_first_dive_only_bounds_pos_err_by_the_ocean_s_currents():
    """The first dive after a launch, the glider still down (a watch pass an hour in): no dive has
    measured the current, whose 10 m/s prior (there only to keep empty knots defined) gave
    pos_err_m of 23 km for an error of 314 m. Where nothing measures the current the prior is the
    open ocean's (0.3 m/s); the track itself does not move."""
    m = simulate_mission(1, 7)
    under = m.aux.underwater.to_numpy().astype(int)
    start = np.flatnonzero(np.diff(under) == 1)[0] + 1
    end = start + np.flatnonzero(under[start:] == 0)[0]
    keep = np.arange(len(under)) < (start + end) // 2
    cut = _records_kept(m, keep)
    res, err, sig, dr = _dead_reckoned_errors(m, keep)
    tr = res.trajectory
    assert dr.sum() > 500 and res.currents.u_mps.isna().all()
    assert np.mean(err[dr] <= sig[dr]) >= 0.6, (np.median(err[dr]), np.median(sig[dr]))
    assert np.median(sig[dr]) < 5 * np.median(err[dr]), (np.median(err[dr]), np.median(sig[dr]))  # 2.3x; was 75x
    wide = navigate(cut, NavParams(method="smoother", smoother_unmeasured_current_sigma_mps=10.0)).trajectory
    assert np.array_equal(wide.east_m, tr.east_m, equal_nan=True) and np.array_equal(wide.north_m, tr.north_m, equal_nan=True)
