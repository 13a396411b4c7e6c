"""The route optimiser against what is known: Zermelo's analytic optimum in linear shear, the
straight line in a uniform current, head/tail-current fields, infeasible legs (issue 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gliderlog.plan.field import AnalyticField
from gliderlog.plan.route import evaluate, path_times, plan_route, plan_sweep
from gliderlog.plan.zermelo import integrate_heading_law, zermelo_linear_shear

V = 0.3  # m/s through water, a Slocum's horizontal speed
K = 2e-5  # 1/s: the current grows 0.1 m/s every 5 km across


@pytest.mark.parametrize("end", [(40e3, 0.0), (30e3, 8e3), (40e3, -5e3)])
def test_zermelo_closed_form_is_where_the_navigation_law_leads(end):
    # the closed form and an ODE integration of dθ/dt = -k cos²θ from its initial heading agree
    z = zermelo_linear_shear(*end, V, K)
    got = integrate_heading_law(z["theta0_deg"], z["time_s"], V, K)
    assert np.hypot(*(got - np.array(end))) < 1.0  # metres, over 30-40 km


@pytest.mark.parametrize("end", [(40e3, 0.0), (30e3, 8e3), (40e3, -5e3)])
def test_zermelo_linear_shear_optimum_within_one_percent(end):
    fld = AnalyticField([{"kind": "linear", "du_dn_per_s": K}])
    exact = zermelo_linear_shear(*end, V, K)["time_s"]
    route = plan_route([0.0, 0.0], end, fld, V, 8)
    assert route.best.feasible
    err = route.best.time_s / exact - 1.0
    # a polyline cannot beat the smooth optimum (beyond the fine evaluation's 1e-6), and gets within 1 %
    assert -1e-6 < err < 0.01, f"{route.best.time_s:.0f} s vs analytic {exact:.0f} s ({100 * err:.3f} %)"
    assert route.best.time_s < route.straight.time_s


def test_uniform_current_straight_line_is_optimal():
    fld = AnalyticField([{"kind": "uniform", "u_mps": 0.12, "v_mps": -0.07}])
    a, b = np.array([0.0, 0.0]), np.array([25e3, 10e3])
    route = plan_route(a, b, fld, V, 5)
    # exact crabbing time on the straight line
    d = b - a
    e = d / np.hypot(*d)
    c = np.array([0.12, -0.07])
    g = c @ e + math.sqrt(V ** 2 - (c[0] * e[1] - c[1] * e[0]) ** 2)
    assert route.straight.time_s == pytest.approx(np.hypot(*d) / g, rel=1e-9)
    assert route.best.time_s == pytest.approx(route.straight.time_s, rel=1e-6)
    # and the waypoints lie on the line (within 0.1 % of the distance)
    w = route.best.points_m[1:-1]
    off = np.abs((w - a) @ np.array([-e[1], e[0]]))
    assert off.max() < 1e-3 * np.hypot(*d)


HEAD_TAIL = AnalyticField([  # a counter-current on the straight line, a jet 3.5 km north of it
    {"kind": "band", "direction_deg": 90, "speed_mps": -0.08, "width_m": 1500},
    {"kind": "band", "direction_deg": 90, "speed_mps": 0.12, "width_m": 1500, "north_m": 3500},
])


def test_head_and_tail_currents_plan_beats_straight_and_more_waypoints_never_slower():
    routes = plan_sweep([0.0, 0.0], [11e3, 0.0], HEAD_TAIL, 0.35, 7)
    times = np.array([r.best.time_s for r in routes])
    straight = routes[0].straight.time_s
    assert times[0] == pytest.approx(straight)
    assert 10.9 * 3600 < straight < 11.1 * 3600  # about the seed's 10 h 58.8 min, by construction
    assert times[5] < 0.9 * straight  # 5 waypoints: more than 10 % faster
    assert np.all(np.diff(times) <= 1e-6 * straight), times
    # the plan goes north into the jet
    assert routes[5].best.points_m[1:-1, 1].max() > 1500


def test_time_varying_current_sub_intervals_use_arrival_times():
    # a tidal current flips after half a period: a straight run east must feel the flood then the ebb
    period = 4 * 3600.0
    fld = AnalyticField([{"kind": "tidal", "u_amp_mps": 0.1, "period_s": period, "phase_deg": 0}])
    assert not fld.steady
    ev = evaluate(np.array([[0.0, 0.0], [0.3 * 0.5 * period, 0.0]]), fld, 0.3)
    # exact: dx/dt = 0.3 + 0.1 cos(2πt/P); solve x(T) = X by the integral
    X = 0.3 * 0.5 * period
    from scipy.optimize import brentq
    T = brentq(lambda t: 0.3 * t + 0.1 * period / (2 * np.pi) * np.sin(2 * np.pi * t / period) - X, 1, 3 * period)
    assert ev.time_s == pytest.approx(T, rel=1e-4)


def test_infeasible_leg_is_reported_not_a_crash():
    fld = AnalyticField([{"kind": "uniform", "u_mps": -0.5}])  # a 0.5 m/s head-current, glider 0.3 m/s
    route = plan_route([0.0, 0.0], [10e3, 0.0], fld, V, 3)
    assert not route.straight.feasible and math.isinf(route.straight.time_s)
    assert not route.best.feasible
    assert not route.best.leg_feasible.all()
    # a cross-current stronger than the glider: infeasible too (|c_perp| > s)
    cross = AnalyticField([{"kind": "uniform", "v_mps": 0.4}])
    dt, ok, *_ = path_times(np.array([[0.0, 0.0]]), np.array([[1000.0, 0.0]]), cross, V, exact=True)
    assert not ok[0] and math.isinf(dt[0])


def test_objective_batched_over_paths_equals_one_by_one():
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 1e4, (7, 30, 2))
    b = a + rng.uniform(-500, 500, (7, 30, 2))
    batch = path_times(a, b, HEAD_TAIL, 0.35)[0]
    single = np.stack([path_times(a[i], b[i], HEAD_TAIL, 0.35)[0] for i in range(7)])
    assert np.allclose(batch, single, rtol=0, atol=1e-9)


def test_trust_constr_agrees_with_slsqp_on_zermelo():
    fld = AnalyticField([{"kind": "linear", "du_dn_per_s": K}])
    exact = zermelo_linear_shear(40e3, 0.0, V, K)["time_s"]
    route = plan_route([0.0, 0.0], [40e3, 0.0], fld, V, 6, method="trust-constr", maxiter=100)
    assert route.best.time_s / exact - 1.0 < 0.01
