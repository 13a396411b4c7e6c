"""A long surfacing's drift in pieces (gliderlog.nav.smoother.pieces): where it is cut."""

import numpy as np

from gliderlog.nav.smoother.pieces import drift_pieces

HOUR = 3600.0


def test_a_long_surfacing_is_cut_into_equal_joined_pieces_and_a_short_one_is_not():
    t = np.arange(0.0, 12 * HOUR, 4.0)  # records every 4 s
    # surfacing 0: 10 minutes; 1: 10 hours (drift from its first record to its last); 2: 2 hours
    lo = np.searchsorted(t, [0.0, 1 * HOUR, 11 * HOUR])
    hi = np.searchsorted(t, [600.0, 11 * HOUR - 100.0, 12 * HOUR]) - 1
    ta, td = t[lo], t[hi]
    pc = drift_pieces(t, lo, hi, ta, td, 3 * HOUR)
    assert pc.surfacing.tolist() == [0, 1, 1, 1, 1, 2]
    assert pc.joined.tolist() == [False, True, True, True, False, False]
    assert pc.first.tolist() == [0, 1, 5] and pc.last.tolist() == [0, 4, 5]
    # the pieces hold every record of their surfacing, once, in order
    assert np.array_equal(np.concatenate([np.arange(a, b + 1) for a, b in zip(pc.lo, pc.hi)]),
                          np.concatenate([np.arange(a, b + 1) for a, b in zip(lo, hi)]))
    # each piece's drift ends where the next's begins; the cut surfacing's pieces are equal in time
    assert np.array_equal(pc.td[1:4], pc.ta[2:5]) and pc.ta[1] == ta[1] and pc.td[4] == td[1]
    assert np.allclose(pc.td[1:5] - pc.ta[1:5], (td[1] - ta[1]) / 4, atol=4.0)
    # the others are as given
    for s, k in ((0, 0), (2, 5)):
        assert (pc.lo[k], pc.hi[k], pc.ta[k], pc.td[k]) == (lo[s], hi[s], ta[s], td[s])
    # fixes go to the piece they fall in, clipped to their own surfacing's
    fix_s = np.array([0, 1, 1, 1, 2])
    fix_t = np.array([300.0, 1 * HOUR + 10.0, 5 * HOUR, 11 * HOUR - 200.0, 11.5 * HOUR])
    assert pc.of_fixes(fix_s, fix_t).tolist() == [0, 1, 2, 4, 5]


def test_a_gap_in_a_surfacings_records_is_a_piece_of_its_own():
    """A surfacing whose records stop for 100 days (files missing, a clock jump): the cuts that fall
    in the gap meet at the first record after it; the gap is a piece from the last record before
    it, so that each side's records keep a drift of their own (one drift from the first fixes to
    the far side of the gap could not also follow those fixes: a real deployment's 32-hour gap
    left them 36-68 m off); no piece is empty."""
    t = np.r_[np.arange(0.0, HOUR, 4.0), 100 * 86400.0 + np.arange(0.0, HOUR, 4.0)]
    n1 = int(np.sum(t < HOUR))
    pc = drift_pieces(t, np.array([0]), np.array([len(t) - 1]), t[:1], t[-1:], 3 * HOUR)
    assert pc.lo.tolist() == [0, n1 - 1, n1] and pc.hi.tolist() == [n1 - 2, n1 - 1, len(t) - 1]
    assert pc.td[0] == pc.ta[1] == t[n1 - 1] and pc.td[1] == pc.ta[2] == t[n1]
    assert pc.joined.tolist() == [True, True, False]
    # a gap shorter than a piece cuts nothing
    short = drift_pieces(t, np.array([0]), np.array([len(t) - 1]), t[:1], t[-1:], 200 * 86400.0)
    assert short.lo.tolist() == [0]


def test_no_surfacings():
    pc = drift_pieces(np.arange(10.0), np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0), 3 * HOUR)
    assert len(pc.lo) == 0 and len(pc.first) == 0 and pc.of_fixes([], []).size == 0
