"""gliderlog.nav.correct: the linear spreading formula, robust surface fits, surface anchors."""

import numpy as np
import pytest

from gliderlog.nav.correct import linear_anchors, robust_line_fit, spread, surface_anchors
from gliderlog.nav.deadreckon import cumulative_displacement_m, moving_steps
from gliderlog.nav.dives import detect_phases
from gliderlog.nav.geodesy import enu_m_to_geodetic, geodetic_to_enu_m

LAT0, LON0 = 36.7, -122.4


def test_linear_spreading_is_the_reference_formula():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(3.5, 4.5, 400))
    under = np.zeros(400, bool)
    under[50:350] = True
    ve = np.where(under, 0.3 + 0.02 * rng.standard_normal(400), 0.0)
    vn = np.where(under, -0.1 + 0.02 * rng.standard_normal(400), 0.0)
    cum_e, cum_n = cumulative_displacement_m(t, ve, vn, under)
    # fixes at records 10 (before the dive) and 380 (after it); the second 250 m from where DR puts it
    fix_rec = np.array([10, 380])
    dr_e = cum_e[380] - cum_e[10]
    dr_n = cum_n[380] - cum_n[10]
    b_lat, b_lon = enu_m_to_geodetic(dr_e + 200.0, dr_n - 150.0, LAT0, LON0)
    anchors = linear_anchors(fix_rec, np.array([LAT0, b_lat]), np.array([LON0, b_lon]), np.array([3.0, 4.0]),
                             np.array([True, True]))
    sp = spread(t, cum_e, cum_n, under, anchors)
    e, n = geodetic_to_enu_m(sp.lat, sp.lon, LAT0, LON0)
    i = np.arange(11, 380)
    frac = (t[i] - t[10]) / (t[380] - t[10])
    np.testing.assert_allclose(e[i], cum_e[i] - cum_e[10] + 200.0 * frac, atol=1e-6)
    np.testing.assert_allclose(n[i], cum_n[i] - cum_n[10] - 150.0 * frac, atol=1e-6)
    assert sp.df_e_m[0] == pytest.approx(200.0, abs=1e-6) and sp.df_n_m[0] == pytest.approx(-150.0, abs=1e-6)
    assert sp.sigma_m[0] == pytest.approx(5.0)
    # uncorrected DR restarted at the fix
    de, dn = geodetic_to_enu_m(sp.dr_lat, sp.dr_lon, LAT0, LON0)
    np.testing.assert_allclose(de[i], cum_e[i] - cum_e[10], atol=1e-6)
    src = sp.source
    assert (src[[10, 380]] == 0).all()  # gps
    assert (src[50:350] == 1).all()  # corrected
    assert (src[11:50] == 3).all() and (src[350:380] == 3).all()  # surface between fixes: interpolated
    assert (src[:10] == 2).all() and (src[381:] == 2).all()  # outside the fixes: dead reckoned


def test_tail_dead_reckons_with_the_given_current():
    t = np.arange(0.0, 400.0, 4.0)
    under = t > 100
    cum_e, cum_n = cumulative_displacement_m(t, np.full(len(t), 0.3), np.zeros(len(t)), under)
    cum_u = np.cumsum(np.where(under, np.diff(t, prepend=0.0), 0.0))
    anchors = linear_anchors(np.array([5]), np.array([LAT0]), np.array([LON0]), np.array([3.0]), np.array([True]))
    sp = spread(t, cum_e, cum_n, under, anchors, cum_under_s=cum_u, tail_current_mps=(0.0, 0.1))
    e, n = geodetic_to_enu_m(sp.lat, sp.lon, LAT0, LON0)
    # to the geodesy surrogate's 0.1 mm (its box is snapped to 1 km and 0.2 deg, so not exact at 89 m)
    assert e[-1] == pytest.approx(0.3 * (t[-1] - 100.0), abs=1e-4)
    assert n[-1] == pytest.approx(0.1 * (t[-1] - 100.0), abs=1e-4)


def test_robust_fit_ignores_a_stale_first_fix():
    t = 1000.0 + 60.0 * np.arange(10)
    e = 5.0 + 0.12 * (t - 1000.0)
    n = -3.0 + 0.07 * (t - 1000.0)
    e[0] += 300.0  # stale: where the glider was minutes ago, or worse
    n[0] -= 120.0
    fit = robust_line_fit(t, e, n)
    assert fit.inliers.tolist() == [False] + [True] * 9
    assert fit.ve_mps == pytest.approx(0.12, abs=1e-9) and fit.vn_mps == pytest.approx(0.07, abs=1e-9)
    pe, pn = fit.at(900.0)  # extrapolated to when the glider came up, 100 s before the first fix
    assert pe == pytest.approx(5.0 - 12.0, abs=1e-6) and pn == pytest.approx(-3.0 - 7.0, abs=1e-6)


def test_robust_fit_with_noise_and_few_fixes():
    rng = np.random.default_rng(0)
    t = 60.0 * np.arange(15)
    e = 0.1 * t + 3.0 * rng.standard_normal(15)
    n = -0.05 * t + 3.0 * rng.standard_normal(15)
    e[[0, 7]] += [250.0, -180.0]
    fit = robust_line_fit(t, e, n)
    assert not fit.inliers[0] and not fit.inliers[7] and fit.inliers.sum() == 13
    assert fit.ve_mps == pytest.approx(0.1, abs=0.01) and fit.vn_mps == pytest.approx(-0.05, abs=0.01)
    one = robust_line_fit(t[:1], e[:1], n[:1], drift_prior_mps=(0.2, 0.0))
    assert one.at(t[0] + 10.0) == pytest.approx((e[0] + 2.0, n[0]))
    two = robust_line_fit(t[1:3], e[1:3], n[1:3])
    assert two.at(t[1]) == pytest.approx((e[1], n[1])) and two.at(t[2]) == pytest.approx((e[2], n[2]))


@pytest.mark.parametrize("step", ["backward", "forward"])
def test_surface_anchors_extrapolate_to_leaving_and_regaining_the_surface(step):
    """The anchors bracket exactly the moving steps: backward, the last surface record and the last
    underwater one; forward (a record's velocity over the step after it), the first underwater
    record (the step into it is still surface drift) and the first surface record."""
    # surface 0-600 s drifting east 0.2 m/s, dive 600-4000 s, surface 4000-4600 s drifting north 0.1 m/s
    t = np.arange(0.0, 4600.0, 4.0)
    z = np.where((t >= 600) & (t < 4000), 50.0, 0.2)
    fix = np.zeros(len(t), bool)
    first = np.flatnonzero(t >= 100)[0]
    fix[first:np.flatnonzero(t >= 500)[0]:15] = True
    fix[np.flatnonzero(t >= 4080)[0]::15] = True
    ph = detect_phases(t, z, fix_record=fix)
    fr = np.flatnonzero(fix)
    fe = np.where(t[fr] < 600, 0.2 * t[fr], 1000.0)
    fn = np.where(t[fr] < 600, 0.0, 500.0 + 0.1 * (t[fr] - 4000.0))
    fe[fr == fr[fr > 1000][0]] += 300.0  # the first fix after the dive is stale
    lat, lon = enu_m_to_geodetic(fe, fn, LAT0, LON0)
    moving = moving_steps(ph.underwater, t, t, step)[0]
    a = surface_anchors(t, moving, ph.surfacings, fr, ph.surfacing[fr], lat, lon, np.full(len(fr), 3.0),
                        np.ones(len(fr), bool))
    e, n = geodetic_to_enu_m(a.lat, a.lon, LAT0, LON0)
    shift = 1 if step == "forward" else 0
    left = np.flatnonzero(t < 600)[-1] + shift  # the dive's moving steps: (t[left], t[came_up]]
    came_up = np.flatnonzero(t < 4000)[-1] + shift
    assert moving[left + 1] and not moving[left] and moving[came_up] and not moving[came_up + 1]
    j = np.searchsorted(a.index, [left, came_up])
    assert a.index[j].tolist() == [left, came_up]
    assert e[j[0]] == pytest.approx(0.2 * t[left], abs=1e-3) and n[j[0]] == pytest.approx(0.0, abs=1e-3)
    assert e[j[1]] == pytest.approx(1000.0, abs=1e-3)
    assert n[j[1]] == pytest.approx(500.0 + 0.1 * (t[came_up] - 4000.0), abs=1e-3)
    assert a.info["fit_outlier_records"] == [int(fr[fr > 1000][0])]
    inside = np.flatnonzero(ph.underwater)
    assert not np.isin(inside[(inside != left) & (inside != came_up)], a.index).any()
