"""Checkpoints, re-planning and the current-map update (issue 15, the seed's 4.3-4.4)."""

from __future__ import annotations

import numpy as np
import pytest

from gliderlog.plan.field import AnalyticField
from gliderlog.plan.route import plan_route
from gliderlog.plan.uncertainty import _replan, checkpoints, monte_carlo

BAND = AnalyticField([{"kind": "band", "direction_deg": 90, "speed_mps": -0.08, "width_m": 1500},
                      {"kind": "band", "direction_deg": 90, "speed_mps": 0.12, "width_m": 1500, "north_m": 3500}])
B = np.array([11e3, 0.0])


@pytest.fixture(scope="module")
def plan():
    return plan_route([0.0, 0.0], B, BAND, 0.35, 4).best


def test_checkpoints_split_the_plan_evenly_in_time(plan):
    pts, t, s = checkpoints(plan, 3)
    assert t == pytest.approx(plan.time_s * np.array([0.25, 0.5, 0.75]))
    assert np.all(np.diff(s) > 0) and pts.shape == (3, 2)


def test_without_deviations_every_mode_arrives_as_planned(plan):
    mc = monte_carlo(plan, B, BAND, 0.35, 4, 3, 0.0, 2)
    for mode in ("blind", "replan", "replan_updated"):
        times = np.array(mc["modes"][mode]["arrival_s"])
        # blind: exactly the plan; a re-plan from a point of the plan has the plan's remainder as a
        # start and may only add waypoints to it, so it is never slower (here 0.4 % faster)
        assert times == pytest.approx(plan.time_s, rel=1e-2), mode
        assert np.all(times <= plan.time_s * (1 + 1e-6)), mode
    assert mc["modes"]["blind"]["arrival_s"] == pytest.approx([plan.time_s] * 2, rel=1e-6)


def test_deviations_give_a_distribution_and_replanning_beats_following_blindly(plan):
    mc = monte_carlo(plan, B, BAND, 0.35, 4, 2, 800.0, 8, seed=3)
    blind, replan = (np.array(mc["modes"][m]["arrival_s"]) for m in ("blind", "replan"))
    assert len(blind) == len(replan) == 8 and np.std(blind) > 0
    assert replan.mean() < blind.mean()
    s = mc["modes"]["blind"]
    assert s["p05_s"] <= s["p50_s"] <= s["p95_s"] and s["min_s"] <= s["mean_s"] <= s["max_s"]
    assert np.all(np.hypot(*mc["displacements_m"].reshape(-1, 2).T) <= 800.0)


def test_map_update_books_a_steady_push_as_current_and_uses_it():
    still = AnalyticField([{"kind": "uniform"}])
    ev = plan_route([0.0, 0.0], [12e3, 0.0], still, 0.3, 2).best
    push = np.array([[400.0, 0.0], [400.0, 0.0]])  # the glider keeps arriving 400 m ahead: a tail current
    plain, _ = _replan(ev, np.array([12e3, 0.0]), still, 0.3, 2, 2, push, 0.0, False, "SLSQP")
    updated, _ = _replan(ev, np.array([12e3, 0.0]), still, 0.3, 2, 2, push, 0.0, True, "SLSQP")
    assert updated < plain  # the re-plan expects the tail current it has been measuring
    # by hand, with the running-field rule (correction = deviation / section time, weighted by the
    # planned distance still to go over the planned 12 km, accumulated):
    t1 = 4000.0 / 0.3  # first third; arrives at 4400 m
    c1 = 400.0 / t1 * (8000.0 / 12000.0)  # 0.02 m/s
    t2 = 7600.0 / (0.3 + c1) / 2  # half the re-planned 7600 m; arrives at 4400 + 3800 + 400 m
    c2 = c1 + 400.0 / t2 * (3800.0 / 12000.0)
    t3 = 3400.0 / (0.3 + c2)
    assert updated == pytest.approx(t1 + t2 + t3, rel=1e-4)
    assert plain == pytest.approx(t1 + 7600.0 / 0.3 / 2 + 3400.0 / 0.3, rel=1e-4)
