"""Profile splitting on depth series with known casts: stalls, hovering, surface waves, gaps."""

from __future__ import annotations

import numpy as np

from gliderlog.export.profiles import ProfileParams, split_profiles

DT = 2.0  # s between records, as the science computer logs the CTD
RATE = 0.15  # m/s vertical speed


def _leg(z0, z1, rate=RATE):
    n = max(int(abs(z1 - z0) / rate / DT), 1)
    return np.linspace(z0, z1, n, endpoint=False)


def _hold(z, seconds, wobble=0.0):
    n = int(seconds / DT)
    return z + wobble * np.sin(np.arange(n) * DT * 2 * np.pi / 60.0)


def _series(*parts, noise=0.03, seed=0):
    z = np.concatenate(parts)
    z = z + np.random.default_rng(seed).normal(0, noise, len(z))
    return np.arange(len(z)) * DT, z


def test_dives_with_a_stall_and_a_hover_give_one_cast_each_way():
    t, z = _series(
        _hold(0.3, 300, wobble=0.4),                       # at the surface, in waves
        _leg(0.3, 50), _hold(50, 600), _leg(50, 100),       # down, a 10-minute stall at 50 m, down again
        _leg(100, 0.3),                                     # up
        _hold(0.3, 300, wobble=0.4),
        _leg(0.3, 100), _hold(100, 900, wobble=0.5),       # down, hovering 15 minutes at the bottom
        _leg(100, 0.3),
        _hold(0.3, 300, wobble=0.4),
    )
    p = split_profiles(t, z)
    assert list(p.direction) == [1, -1, 1, -1]
    for a, b in zip(p.start, p.stop):
        assert np.ptp(z[a:b]) > 95  # each cast runs the full 100 m: the stall did not split the first
        assert z[a:b].min() < 2.0
    # the stall is inside the first down cast, the hover in no cast
    stall = (t > 300 + 50 / RATE + 60) & (t < 300 + 50 / RATE + 540)
    inside = np.zeros(len(t), bool)
    for a, b in zip(p.start, p.stop):
        inside[a:b] = True
    assert inside[stall].all()
    hover_mid = np.flatnonzero(np.abs(z - 100) < 0.8)
    hover_mid = hover_mid[(hover_mid > p.stop[1]) & (hover_mid < p.start[3])]
    assert len(hover_mid) > 300 and not inside[hover_mid[50:-50]].any()
    # neither the surface time before a descent nor after an ascent is part of it
    assert not inside[: int(250 / DT)].any() and not inside[-int(250 / DT):].any()


def test_yos_below_the_surface_are_profiles_too():
    t, z = _series(_leg(0.3, 80), _leg(80, 20), _leg(20, 80), _leg(80, 0.3))
    p = split_profiles(t, z)
    assert list(p.direction) == [1, -1, 1, -1]
    assert [round(z[a]) for a in p.start[1:]] == [80, 20, 80]


def test_surface_waves_and_small_wiggles_are_no_profiles():
    t, z = _series(_hold(0.5, 3600, wobble=0.8))
    assert len(split_profiles(t, z)) == 0


def test_a_gap_in_the_records_ends_a_cast():
    t, z = _series(_leg(0.3, 200), _leg(200, 0.3))
    keep = (t < 200) | (t > 200 + 800)  # 13 minutes of the descent (30 m to 150 m) lost
    p = split_profiles(t[keep], z[keep], ProfileParams(max_gap_s=600))
    assert list(p.direction) == [1, 1, -1]
    assert all(np.diff(t[keep][p.start[i]:p.stop[i]]).max() < 600 for i in range(len(p)))


def test_records_without_depth_are_skipped_not_split_on():
    t, z = _series(_leg(0.3, 100), _leg(100, 0.3))
    z[::7] = np.nan
    p = split_profiles(t, z)
    assert list(p.direction) == [1, -1]
