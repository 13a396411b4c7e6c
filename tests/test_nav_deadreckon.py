"""gliderlog.nav.deadreckon: true heading, speed, integration over record steps."""

import math

import numpy as np
import pytest

from gliderlog.nav.deadreckon import (
    cumulative_displacement_m,
    speed_from_m_speed,
    speed_from_pitch,
    true_heading_rad,
    underwater_time_s,
    water_velocity_mps,
)


def test_true_heading_uses_mag_var_carried_both_ways():
    hm = np.full(6, math.radians(90.0))
    mv = np.array([np.nan, np.nan, math.radians(-14.0), np.nan, math.radians(-13.0), np.nan])
    h = np.degrees(true_heading_rad(hm, mv))
    np.testing.assert_allclose(h, [104, 104, 104, 104, 103, 103])


def test_declination_when_mag_var_absent():
    h = true_heading_rad(np.full(3, 0.0), None, declination_deg=14.0)
    np.testing.assert_allclose(np.degrees(h), 14.0)
    h = true_heading_rad(np.full(3, 0.0), np.full(3, np.nan), declination_deg=-5.0)
    np.testing.assert_allclose(np.degrees(h), -5.0)


def test_sensors_carried_over_gaps():
    heading = np.array([0.0, np.nan, np.nan, math.pi / 2, np.nan])
    speed = speed_from_m_speed(np.array([0.3, np.nan, -0.1, np.nan, 0.5]))
    np.testing.assert_allclose(speed, [0.3, 0.3, 0.0, 0.0, 0.5])
    ve, vn = water_velocity_mps(speed, true_heading_rad(heading, np.zeros(5)))
    np.testing.assert_allclose(vn, [0.3, 0.3, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ve, [0.0, 0.0, 0.0, 0.0, 0.5], atol=1e-12)


def test_backward_rectangle_only_underwater():
    t = np.array([0.0, 10.0, 30.0, 60.0, 100.0])
    ve = np.array([9.0, 1.0, 2.0, 3.0, 9.0])
    under = np.array([False, True, True, True, False])
    e, n = cumulative_displacement_m(t, ve, np.zeros(5), under)
    np.testing.assert_allclose(e, [0, 10, 50, 140, 140])
    np.testing.assert_allclose(underwater_time_s(t, under), [0, 10, 30, 60, 60])


def test_speed_from_pitch_and_angle_of_attack():
    t = np.arange(0.0, 100.0, 4.0)
    pitch = np.full(len(t), math.radians(-26.0))
    w = 0.15
    z = w * t
    u = speed_from_pitch(t, z, pitch)
    np.testing.assert_allclose(u, w / math.tan(math.radians(26.0)))
    u3 = speed_from_pitch(t, z, pitch, angle_of_attack_deg=3.0)
    np.testing.assert_allclose(u3, w / math.tan(math.radians(29.0)))
    assert u3[0] < u[0]  # the glide path is steeper than the body: less horizontal speed
    flat = speed_from_pitch(t, z, np.full(len(t), math.radians(2.0)))
    np.testing.assert_allclose(flat, 0.0)
    assert np.isnan(speed_from_pitch(t, np.full(len(t), np.nan), pitch)).all()  # no depth: speed unknown, not 0
    assert np.isnan(speed_from_pitch(t, z, np.full(len(t), np.nan))).all()  # no pitch: the same


def test_forward_rule_holds_each_velocity_over_the_following_step():
    from gliderlog.nav.deadreckon import moving_steps

    t = np.array([0.0, 10.0, 30.0, 60.0, 100.0])
    ve = np.array([9.0, 1.0, 2.0, 3.0, 9.0])
    under = np.array([False, True, True, True, False])
    moving, fe, fn = moving_steps(under, ve, np.zeros(5), "forward")
    e, _ = cumulative_displacement_m(t, fe, fn, moving)
    np.testing.assert_allclose(e, [0, 0, 20, 80, 200])  # 1 x 20 + 2 x 30 + 3 x 40
    np.testing.assert_allclose(underwater_time_s(t, moving), [0, 0, 20, 50, 90])


def test_speed_from_pitch_takes_the_pitch_of_the_direction_of_travel():
    """Decimated files log pitch once in a few minutes: a climb's +25 deg carried into the next
    descent (flown at -16 deg) would make its speed 0.1/tan(25) instead of 0.1/tan(16). Each
    record takes the last pitch logged while moving the same way."""
    t = np.arange(0.0, 3600.0, 4.0)
    leg = 240.0
    down = (t // leg) % 2 == 0
    w = 0.1
    z = np.cumsum(np.where(down, w, -w) * 4.0)
    truth = np.where(down, math.radians(-16.0), math.radians(25.0))
    logged = np.full(len(t), np.nan)
    # one pitch a leg, logged 3 minutes into it
    at = np.flatnonzero(((t % leg) == 180.0))
    logged[at] = truth[at]
    u = speed_from_pitch(t, z, logged)
    legs_after_first_two = t >= 2 * leg
    inner = legs_after_first_two & (np.abs((t % leg) - leg / 2) < leg / 2 - 12)  # away from the turns
    want = w / np.tan(np.abs(truth))
    np.testing.assert_allclose(u[inner], want[inner], rtol=1e-6)
    # the old rule, the last pitch logged whatever the direction, is wrong by up to half
    from gliderlog.nav.arrays import ffill_bfill
    stale = w / np.tan(np.abs(ffill_bfill(logged)))
    assert np.max(np.abs(stale[inner] / want[inner] - 1)) > 0.4


def test_speed_from_pitch_over_sparse_depths_integrates_to_the_glide():
    """Decimated files log depth on a record in three, and the records come in bursts (a short
    step, then a long one). Whatever the DR rule, the distance reckoned from speed x step must be
    the descent over the glide slope. With the depth carried forward its rate was all in the records
    next to each new value, so the rule chose which steps weighted it: -64 % backward, +150 % forward
    here (usf-sam: 41.2 and 48.7 km through water; 37.8 km either way now)."""
    from gliderlog.nav.deadreckon import moving_steps

    steps = np.tile([2.0, 2.0, 26.0], 200)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    w, pitch = 0.15, math.radians(-22.0)
    depth = np.full(len(t), np.nan)
    logged = np.arange(len(t)) % 3 == 2  # the records before each long step
    depth[logged] = 5.0 + w * t[logged]
    u = speed_from_pitch(t, depth, np.full(len(t), pitch))
    under = np.ones(len(t), bool)
    span = (t > t[logged][0]) & (t <= t[logged][-1])  # between the first and the last logged depth
    want = w * (t[logged][-1] - t[logged][0]) / math.tan(abs(pitch))
    for rule in ("backward", "forward"):
        moving, ve, vn = moving_steps(under, u, np.zeros(len(t)), rule)
        e, _ = cumulative_displacement_m(t, ve, vn, moving & span)
        assert e[-1] == pytest.approx(want, rel=0.01), rule
