"""gliderlog.nav.currents.running_field: the reference method's current-field update (DESIGN.md,
`field_u_mps`/`field_v_mps`), as the seed states it."""

import numpy as np

from gliderlog.nav.currents import running_field


def test_each_dive_adds_its_rate_weighted_by_the_distance_still_to_go():
    u = np.array([0.1, 0.2, -0.1])
    v = np.array([0.0, 0.1, 0.1])
    to_end = np.array([900.0, 500.0, 0.0])
    fu, fv = running_field(u, v, to_end, 1000.0)
    np.testing.assert_allclose(fu, [0.09, 0.09 + 0.1, 0.19])
    np.testing.assert_allclose(fv, [0.0, 0.05, 0.05])


def test_no_field_before_a_rate_is_known():
    """Dives without a current (no fix on one side, no compass) add nothing; before the first
    known one there is no field at all: null, not a measured 0 m/s."""
    u = np.array([np.nan, np.nan, 0.2, np.nan, 0.1])
    v = np.array([np.nan, np.nan, -0.1, np.nan, 0.0])
    fu, fv = running_field(u, v, np.array([1000.0, 800.0, 500.0, 400.0, 200.0]), 1000.0)
    assert np.isnan(fu[:2]).all() and np.isnan(fv[:2]).all()
    np.testing.assert_allclose(fu[2:], [0.1, 0.1, 0.12])
    np.testing.assert_allclose(fv[2:], [-0.05, -0.05, -0.05])
    fu, fv = running_field(np.full(3, np.nan), np.full(3, np.nan), np.ones(3), 1.0)
    assert np.isnan(fu).all() and np.isnan(fv).all()
