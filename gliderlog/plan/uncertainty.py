"""Arrival-time uncertainty with checkpoints and re-planning (the seed's 4.3), and the current-map
update from what the checkpoints show (4.4).

The experiment, per run (M runs, one random generator seeded for the whole set):

* the route is cut at K checkpoints, evenly in planned time; at each the glider arrives at a random
  point uniform in the disc of radius R around the planned one (what a pilot sees at a surfacing:
  the current was not what the map said), at the planned time;
* **blind**: it carries on as a `goto_list` would, from where it is through the plan's remaining
  waypoints, and is displaced again at the next checkpoint;
* **replan**: the rest of the route is re-planned from the reached point (same waypoint count,
  started from the straight line and from the old plan's remainder; never slower than the blind
  continuation), and the next checkpoint is on the new plan, the remaining ones again evenly in time;
* **replan_updated**: as replan, but first the deviation reached - planned over the section just
  flown is booked as a current correction (deviation / section time) with the running-field rule
  of navigation (`gliderlog.nav.currents.running_field`: weighted by the planned distance still to go
  over the whole planned distance, accumulated), and the re-plan uses the corrected field.

Each run's arrival time is the sum of the sections' planned times in the field in use. All three
modes see the same draws, so they differ only by what the pilot does with them.
"""

from __future__ import annotations

import numpy as np

from gliderlog.nav.currents import running_field
from gliderlog.plan.field import Shifted
from gliderlog.plan.route import Evaluation, evaluate, plan_route

__all__ = ["checkpoints", "monte_carlo"]


def _along(ev: Evaluation) -> np.ndarray:
    """Distance along the path of each sample of the evaluation."""
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(ev.sample_m, axis=0).T))]


def checkpoints(ev: Evaluation, k: int, t0_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K points along the evaluated path evenly in planned time: (points (K, 2), time from t0 (K,),
    distance along the path (K,))."""
    frac = np.arange(1, k + 1) / (k + 1)
    t = t0_s + frac * ev.time_s
    tt = ev.sample_t_s
    s = np.interp(t, tt, _along(ev))
    pts = np.column_stack([np.interp(t, tt, ev.sample_m[:, 0]), np.interp(t, tt, ev.sample_m[:, 1])])
    return pts, t - t0_s, s


def _section(ev: Evaluation, s0: float, s1: float, p0, p1) -> np.ndarray:
    """[p0, the path's waypoints strictly between along-distances s0 and s1, p1]."""
    cum = np.r_[0.0, np.cumsum(ev.leg_distance_m)]
    inner = ev.points_m[1:-1][(cum[1:-1] > s0) & (cum[1:-1] < s1)]
    return np.vstack([p0, inner, p1])


def _resample(poly: np.ndarray, n: int) -> np.ndarray:
    """n points evenly by arc length strictly inside the polyline (a warm start of n waypoints)."""
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(poly, axis=0).T))]
    q = s[-1] * np.arange(1, n + 1) / (n + 1)
    return np.column_stack([np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])])


def _disc(rng, n, radius):
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))  # sqrt: uniform over the area, not the radius
    a = rng.uniform(0.0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _blind(plan: Evaluation, b, fld, speed, k, deltas, t0_s):
    cps, _, s = checkpoints(plan, k, t0_s)
    pos, t = plan.points_m[0], 0.0
    bounds = np.r_[0.0, s, np.inf]
    ends = np.vstack([cps, b])
    for j in range(k + 1):
        ev = evaluate(_section(plan, bounds[j], bounds[j + 1], pos, ends[j]), fld, speed, t0_s + t)
        t += ev.time_s
        if j < k:
            pos = cps[j] + deltas[j]
    return t


def _replan(plan: Evaluation, b, fld, speed, n_wp, k, deltas, t0_s, update, method):
    total_m = plan.distance_m
    pos, t = plan.points_m[0], 0.0
    current, du, dv, dist_left = plan, [], [], []
    in_use = fld
    for j in range(k):
        cp, dt_cp, s_cp = (x[0] for x in checkpoints(current, k - j, t0_s + t))
        t += float(dt_cp)
        reached = cp + deltas[j]
        remainder = _section(current, s_cp, np.inf, cp, b)
        if update:  # the deviation over the section just flown, booked as a current
            du.append(deltas[j][0] / dt_cp)
            dv.append(deltas[j][1] / dt_cp)
            dist_left.append(current.distance_m - s_cp)
            fu, fv = running_field(np.array(du), np.array(dv), np.array(dist_left), total_m)
            in_use = Shifted(fld, float(fu[-1]), float(fv[-1]))
        blind = evaluate(np.vstack([reached, remainder[1:]]), in_use, speed, t0_s + t)
        route = plan_route(reached, b, in_use, speed, n_wp, t0_s=t0_s + t, method=method, bulges=False,
                           extra_starts=[("old plan's remainder", _resample(remainder, n_wp))] if n_wp else ())
        current = min((route.best, blind), key=lambda e: (not e.feasible, e.time_s))
        pos = reached
    return t + current.time_s, pos


def monte_carlo(plan: Evaluation, b, fld, speed_mps, n_waypoints, k, radius_m, runs, *, t0_s=0.0,
                seed=0, method="SLSQP") -> dict:
    """The arrival-time distribution of `runs` runs per mode (blind, replan, replan_updated), with
    the planned checkpoints; times in seconds from the start."""
    rng = np.random.default_rng(seed)
    draws = [_disc(rng, k, radius_m) for _ in range(runs)]
    out = {"blind": [], "replan": [], "replan_updated": []}
    for deltas in draws:
        out["blind"].append(_blind(plan, b, fld, speed_mps, k, deltas, t0_s))
        out["replan"].append(_replan(plan, b, fld, speed_mps, n_waypoints, k, deltas, t0_s, False, method)[0])
        out["replan_updated"].append(_replan(plan, b, fld, speed_mps, n_waypoints, k, deltas, t0_s, True, method)[0])
    cps, t_cp, _ = checkpoints(plan, k, t0_s)
    summary = {}
    for mode, times in out.items():
        a = np.asarray(times, "float64")
        fin = a[np.isfinite(a)]
        summary[mode] = {
            "arrival_s": [float(x) if np.isfinite(x) else None for x in a],
            "infeasible_runs": int((~np.isfinite(a)).sum()),
            **({"mean_s": float(fin.mean()), "std_s": float(fin.std()), "p05_s": float(np.percentile(fin, 5)),
                "p50_s": float(np.percentile(fin, 50)), "p95_s": float(np.percentile(fin, 95)),
                "min_s": float(fin.min()), "max_s": float(fin.max())} if fin.size else {}),
        }
    return {"checkpoints_m": cps, "checkpoint_time_s": t_cp, "runs": runs, "radius_m": radius_m, "seed": seed,
            "modes": summary, "displacements_m": np.array(draws)}
