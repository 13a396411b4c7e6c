"""What the current's depth structure adds to pos_err_m: a function of depth within each yo that
grows with the time a yo takes, and a calibrated pos_err_m for gliders whose yos take long."""

import numpy as np
import pytest

from gliderlog.evaluate.truth import horizontal_error_m, truth_positions
from gliderlog.nav.depth_structure import depth_structure_sigma_m
from gliderlog.nav.navigate import NavParams, navigate
from gliderlog.simulate.mission import simulate_mission
from tests.test_nav_navigate import records_of


def _yos(depth_m: float, w_mps: float, n_yos: int, record_s: float = 4.0):
    """A dive of n_yos V-shaped yos from the surface to depth_m at w_mps, between two surface
    records: (time_s, depth_m, dive)."""
    half = depth_m / w_mps
    t = np.arange(0.0, 2 * half * n_yos + record_s / 2, record_s)
    z = depth_m - np.abs((t % (2 * half)) - half) * w_mps
    t = np.r_[-60.0, t, t[-1] + 60.0]
    z = np.r_[0.0, z, 0.0]
    dive = np.r_[-1, np.zeros(len(t) - 2, np.int64), -1]
    return t, z, dive


def test_zero_at_the_surface_and_the_yo_bottom_peaked_between_and_growing_with_the_crossing_time():
    sigma = 0.01
    t, z, dive = _yos(500.0, 0.15, 2)
    s = depth_structure_sigma_m(t, z, dive, sigma)
    assert s[0] == 0.0 and s[-1] == 0.0  # the surface records: not in a dive
    under = dive >= 0
    assert s[under & (z < 5.0)].max() < 1.0 and s[under & (z > 495.0)].max() < 1.0
    mid = under & (np.abs(z - 250.0) < 5.0)
    # a linear shear of sigma RMS per axis: sqrt(12)/8 sigma D/w at mid-depth, both axes
    peak = np.sqrt(2.0) * np.sqrt(12.0) / 8.0 * sigma * 500.0 / 0.15
    assert s[mid] == pytest.approx(peak, rel=0.02)
    # the same column crossed at half the vertical speed: twice the error; a shelf glider's 30 m yos
    # at the same speed: a sixteenth of the deep one's, however many yos the dive has
    t2, z2, d2 = _yos(500.0, 0.075, 2)
    assert depth_structure_sigma_m(t2, z2, d2, sigma).max() == pytest.approx(2 * s.max(), rel=0.02)
    t3, z3, d3 = _yos(30.0, 0.15, 40)
    assert depth_structure_sigma_m(t3, z3, d3, sigma).max() == pytest.approx(s.max() * 30.0 / 500.0, rel=0.05)


def test_sigma_per_dive_and_no_dive():
    t1, z1, d1 = _yos(200.0, 0.1, 1)
    t = np.r_[t1, t1 + t1[-1] + 100.0]
    z = np.r_[z1, z1]
    dive = np.r_[d1, np.where(d1 >= 0, 1, -1)]
    s = depth_structure_sigma_m(t, z, dive, np.array([0.01, 0.02]))
    n = len(t1)
    assert s[n:].max() == pytest.approx(2 * s[:n].max(), rel=1e-9)
    assert not depth_structure_sigma_m(t1, z1, np.full(len(t1), -1), 0.01).any()
    assert not depth_structure_sigma_m(t1, np.full(len(t1), np.nan), d1, 0.01).any()  # no depth: no structure seen


def test_navigate_adds_it_to_the_posterior_under_water_only():
    m = simulate_mission(2, 7)
    records = records_of(m)
    none = navigate(records, NavParams(depth_structure_mps=0.0, depth_structure_fraction=0.0)).trajectory
    got = navigate(records, NavParams()).trajectory
    surface = (got.phase == "surface").to_numpy()
    a, b = none.pos_err_m.to_numpy(), got.pos_err_m.to_numpy()
    assert np.array_equal(a[surface], b[surface], equal_nan=True)
    under = ~surface & np.isfinite(a)
    assert (b[under] >= a[under]).all() and (b[under] > a[under] + 1.0).mean() > 0.5
    np.testing.assert_array_equal(got.north_m, none.north_m)  # the track itself is the method's
    assert navigate(records, NavParams(method="surface")).trajectory.pos_err_m.isna().all()


def test_pos_err_covers_a_glider_whose_yos_take_long():
    """An 18-degree glide takes 1.5x as long to cross the column as the default 26: the track errs
    1.5x as much mid-yo (29-33 m RMS against 19-22). A pos_err_m that grew with the dive's time only
    (a bridge of 5 mm/s over the dive: before this model) covered 35-41 % of the records; now about
    half to three fifths, as for the default glider's 72-76 %, shallow and fast ones more."""
    inside, n = 0, 0
    for seed in (1, 2):
        m = simulate_mission(6, seed, pitch_deg=18.0)
        records = records_of(m)
        tr = navigate(records, NavParams()).trajectory
        lat_t, lon_t = truth_positions(m.truth, records.time_s)
        under = (tr.phase == "underwater").to_numpy() & np.isfinite(lat_t)
        err = horizontal_error_m(tr.lat.to_numpy()[under], tr.lon.to_numpy()[under], lat_t[under], lon_t[under])
        inside += int(np.sum(err <= tr.pos_err_m.to_numpy()[under]))
        n += int(under.sum())
    assert inside / n >= 0.48
