"""The fastest route through a current field: the travel-time objective and its optimisation.

The objective is the seed's (eq. 4.8-4.10): the path runs start -> waypoints -> end; every leg is cut
into sub-intervals in which the current is taken constant (its value at the sub-interval's middle,
at the time the glider gets there). The glider holds its speed through water `s` and crabs: its
heading is chosen so that its velocity over ground, own + current, points along the sub-interval.
With the current split into c_par (along) and c_perp (across), the glider spends sqrt(s² - c_perp²)
of its speed on progress, so the speed over ground is

    g = c_par + sqrt(s² - c_perp²),    time = length / g,

and a sub-interval is infeasible when |c_perp| > s or g <= 0 (the current wins). The optimiser sees a
C1 continuation there (time keeps growing as g falls below a floor), so an infeasible start is pushed
back towards feasibility instead of crashing the solver; the reported times come from the exact
formula, and a leg that cannot be made is reported as such (`Evaluation.leg_feasible`).

All sub-intervals of all candidate paths are evaluated in one numpy call (a batch axis in front), so
a central-difference gradient is one call too. A field that changes in time is handled by a few
fixed-point passes over the arrival times (each pass vectorised), not by stepping sub-interval by
sub-interval.

Solved with scipy (SLSQP by default, or trust-constr) from several starts: the straight line, bulges
to either side, and any start given (a coarser plan with a waypoint added), keeping the fastest
by the fine evaluation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import Bounds, minimize

__all__ = ["Evaluation", "Route", "evaluate", "path_times", "plan_route", "plan_sweep", "insert_waypoint"]

_FLOOR = 0.05  # fraction of the speed through water below which the optimiser's time is continued linearly
_MIN_GROUND = 1e-3  # m/s: slower than this over ground counts as not making way at all
_FINE_STEPS = 2000  # sub-intervals of a fine evaluation, spread over the path by length
_PASSES, _EXACT_PASSES = 12, 60  # arrival-time passes in a field that changes in time


def _ground(dx, dy, u, v, speed):
    """Length, speed over ground and discriminant of sub-intervals (dx, dy) in currents (u, v)."""
    length = np.hypot(dx, dy)
    safe = np.where(length > 0, length, 1.0)
    ex, ey = dx / safe, dy / safe
    c_par = u * ex + v * ey
    c_perp = v * ex - u * ey
    disc = speed * speed - c_perp * c_perp
    g = c_par + np.sign(disc) * np.sqrt(np.abs(disc))  # continuous through disc = 0
    return length, g, disc, ex, ey


def _dt(length, g, disc, speed, exact):
    if exact:
        ok = (disc >= 0) & (g > _MIN_GROUND)
        return np.where(length > 0, np.where(ok, length / np.where(ok, g, 1.0), np.inf), 0.0), ok | (length == 0)
    gf = _FLOOR * speed
    t = np.where(g >= gf, length / np.maximum(g, gf), length / gf * (2.0 - g / gf))  # C1 at the floor
    return t, None


def path_times(a, b, fld, speed, t0_s=0.0, *, exact=False, passes=None):
    """Travel times of sub-intervals from a (..., M, 2) to b (..., M, 2), flown in order along the
    last-but-one axis from time t0_s. Returns (dt (..., M), feasible (..., M) or None, g, ex, ey, t_mid)."""
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    mx, my = 0.5 * (a[..., 0] + b[..., 0]), 0.5 * (a[..., 1] + b[..., 1])
    t_mid = t0_s + np.cumsum(np.hypot(dx, dy) / speed, axis=-1)  # first guess: still water
    # a steady field needs one pass; otherwise each pass corrects the arrival times by the previous
    # pass's sub-interval times (converging like (current / speed) x (time variation over the path)):
    # the optimiser takes a fixed number (a smooth objective), an exact evaluation runs to 1 ms
    if passes is None:
        passes = 1 if fld.steady else (_EXACT_PASSES if exact else _PASSES)
    for _ in range(passes):
        u, v = fld.velocity(mx, my, t_mid)
        length, g, disc, ex, ey = _ground(dx, dy, u, v, speed)
        dt, ok = _dt(length, g, disc, speed, exact)
        finite = np.where(np.isfinite(dt), dt, length / speed)  # an infeasible stretch: time it in still water
        before, t_mid = t_mid, t0_s + np.cumsum(finite, axis=-1) - 0.5 * finite
        if exact and np.max(np.abs(t_mid - before), initial=0.0) < 1e-3:
            break
    return dt, ok, g, ex, ey, t_mid


def _subdivide(points, steps):
    """Sub-interval ends of paths `points` (..., P, 2), each leg in `steps` equal parts."""
    f = (np.arange(steps) / steps)[:, None]
    p0, p1 = points[..., :-1, None, :], points[..., 1:, None, :]
    a = p0 + (p1 - p0) * f
    b = p0 + (p1 - p0) * (f + 1.0 / steps)
    shape = points.shape[:-2] + (-1, 2)
    return a.reshape(shape), b.reshape(shape)


@dataclass
class Evaluation:
    """A path timed finely (sub-intervals of at most path/2000 each), with the exact formula."""

    points_m: np.ndarray  # (P, 2) start, waypoints, end
    time_s: float  # inf when a leg cannot be made
    feasible: bool
    leg_time_s: np.ndarray
    leg_distance_m: np.ndarray
    leg_feasible: np.ndarray
    heading_deg: np.ndarray  # per leg: the mean compass heading through water the glider steers
    sample_m: np.ndarray  # (S + 1, 2) sub-interval ends along the path
    sample_t_s: np.ndarray  # (S + 1,) planned time at each, from t0 (NaN after an infeasible stretch)
    sigma_time_s: float = math.nan  # currents off by their sigma against the glider all along (correlated)

    @property
    def distance_m(self) -> float:
        return float(self.leg_distance_m.sum())


def evaluate(points_m, fld, speed_mps, t0_s=0.0, *, steps=_FINE_STEPS) -> Evaluation:
    pts = np.asarray(points_m, "float64")
    leg = np.hypot(*np.diff(pts, axis=0).T)
    total = float(leg.sum())
    n = np.maximum(1, np.ceil(leg / max(total, 1e-9) * steps)).astype(int) if total > 0 else np.ones(len(leg), int)
    which = np.repeat(np.arange(len(leg)), n)
    k = np.concatenate([np.arange(m) for m in n])
    f0, f1 = (k / n[which])[:, None], ((k + 1) / n[which])[:, None]
    a = pts[which] + (pts[which + 1] - pts[which]) * f0
    b = pts[which] + (pts[which + 1] - pts[which]) * f1
    dt, ok, g, ex, ey, t_mid = path_times(a, b, fld, speed_mps, t0_s, exact=True)
    u, v = fld.velocity(0.5 * (a[:, 0] + b[:, 0]), 0.5 * (a[:, 1] + b[:, 1]), t_mid)
    we, wn = g * ex - u, g * ey - v  # velocity through water = over ground - current
    starts = np.r_[0, np.cumsum(n)[:-1]]
    leg_t = np.add.reduceat(dt, starts)
    leg_ok = np.logical_and.reduceat(ok, starts)
    wdt = np.where(ok, dt, 0.0)  # an infeasible stretch has no heading that makes it
    heading = np.degrees(np.arctan2(np.add.reduceat(we * wdt, starts), np.add.reduceat(wn * wdt, starts))) % 360.0
    t_cum = t0_s + np.r_[0.0, np.cumsum(dt)]
    sigma = fld.sigma(0.5 * (a[:, 0] + b[:, 0]), 0.5 * (a[:, 1] + b[:, 1]), t_mid)
    # a head-current stronger by sigma: d(length/g)/dg = -length/g², summed (fully correlated)
    sig_t = float(np.sum(np.where(ok, (np.hypot(*(b - a).T) / np.where(ok, g, 1.0) ** 2) * sigma, 0.0)))
    return Evaluation(pts, float(leg_t.sum()), bool(leg_ok.all()), leg_t, leg, leg_ok, heading,
                      np.vstack([a[:1], b]), np.where(np.isfinite(t_cum), t_cum, np.nan), sig_t)


@dataclass
class Route:
    best: Evaluation
    straight: Evaluation
    waypoints: int
    method: str
    starts: list[dict] = field(default_factory=list)  # per start: its name, fine time, solver message


def _starts(a, b, n, extra):
    """Initial waypoints (n, 2): the straight line, bulges of 20 % and 45 % of the distance to
    either side (a current to use or avoid off the line), and the given ones."""
    f = (np.arange(1, n + 1) / (n + 1))[:, None]
    line = a + (b - a) * f
    d = b - a
    perp = np.array([-d[1], d[0]])
    out = [("straight", line)]
    for amp in (0.2, -0.2, 0.45, -0.45):
        out.append((f"bulge {amp:+.2f}", line + perp * amp * np.sin(np.pi * f)))
    return out + [(name, np.asarray(w, "float64")) for name, w in extra]


def plan_route(a, b, fld, speed_mps, n_waypoints=5, *, t0_s=0.0, method="SLSQP", extra_starts=(),
               steps_per_leg=None, bulges=True, maxiter=200) -> Route:
    """The fastest path from a to b (metres, in the field's plane) through `n_waypoints` free
    waypoints, at `speed_mps` through water, leaving at t0_s."""
    a, b = np.asarray(a, "float64"), np.asarray(b, "float64")
    dist = float(np.hypot(*(b - a)))
    straight = evaluate(np.vstack([a, b]), fld, speed_mps, t0_s)
    if n_waypoints == 0 or dist == 0.0:
        return Route(straight, straight, 0, method, [{"name": "straight", "time_s": straight.time_s}])
    n = int(n_waypoints)
    steps = steps_per_leg or max(4, math.ceil(96 / (n + 1)))
    scale_t = dist / speed_mps
    lo = np.minimum(a, b) - 0.75 * dist
    hi = np.maximum(a, b) + 0.75 * dist
    bounds = Bounds(np.tile((lo - a) / dist, n), np.tile((hi - a) / dist, n))

    def paths(x):  # x (B, 2n) in units of the distance from a -> (B, n + 2, 2) metres
        w = a + x.reshape(len(x), n, 2) * dist
        return np.concatenate([np.broadcast_to(a, (len(x), 1, 2)), w, np.broadcast_to(b, (len(x), 1, 2))], axis=1)

    def total(x):
        s0, s1 = _subdivide(paths(x), steps)
        return path_times(s0, s1, fld, speed_mps, t0_s)[0].sum(axis=-1) / scale_t

    h = 1e-6

    def fun_jac(x):
        # f(x) and its central differences in one batched evaluation
        e = np.eye(x.size) * h
        f = total(np.vstack([x[None], x + e, x - e]))
        return f[0], (f[1:x.size + 1] - f[x.size + 1:]) / (2 * h)

    cache = {}

    def fun(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = fun_jac(x)
        return cache[key][0]

    def jac(x):
        fun(x)
        return cache[x.tobytes()][1]

    candidates: list[tuple[Evaluation, dict]] = []
    starts = _starts(a, b, n, extra_starts) if bulges else _starts(a, b, n, ())[:1] + list(extra_starts)
    for name, w0 in starts:
        x0 = np.clip(((np.asarray(w0) - a) / dist).ravel(), bounds.lb, bounds.ub)
        if method.upper() == "SLSQP":
            res = minimize(fun, x0, jac=jac, method="SLSQP", bounds=bounds, options={"maxiter": maxiter, "ftol": 1e-10})
        else:
            res = minimize(fun, x0, jac=jac, method="trust-constr", bounds=bounds,
                           options={"maxiter": maxiter * 5, "gtol": 1e-9, "xtol": 1e-10})
        cache.clear()
        ev = evaluate(paths(res.x[None])[0], fld, speed_mps, t0_s)
        start_ev = evaluate(paths(x0[None])[0], fld, speed_mps, t0_s)
        if (not start_ev.feasible, start_ev.time_s) < (not ev.feasible, ev.time_s):
            ev = start_ev  # the solver stopped somewhere worse than it started: keep the start
        candidates.append((ev, {"name": name, "time_s": ev.time_s, "feasible": ev.feasible,
                                "iterations": int(getattr(res, "nit", 0)), "message": str(res.message)}))
    best = min(candidates, key=lambda c: (not c[0].feasible, c[0].time_s))[0]
    return Route(best, straight, n, method, [info for _, info in candidates])


def insert_waypoint(points_m) -> np.ndarray:
    """The interior waypoints of `points_m` (start, waypoints, end) with one more at the middle of
    the longest leg: the same path, so a plan started from it can only get faster."""
    pts = np.asarray(points_m, "float64")
    i = int(np.argmax(np.hypot(*np.diff(pts, axis=0).T)))
    mid = 0.5 * (pts[i] + pts[i + 1])
    return np.vstack([pts[1:i + 1], mid, pts[i + 1:-1]])


def plan_sweep(a, b, fld, speed_mps, max_waypoints, *, t0_s=0.0, method="SLSQP") -> list[Route]:
    """Plans with 0, 1, ..., max_waypoints waypoints, each also started from the previous plan with a
    waypoint added, so that more waypoints never come out slower."""
    routes = [plan_route(a, b, fld, speed_mps, 0, t0_s=t0_s, method=method)]
    for n in range(1, max_waypoints + 1):
        prev = routes[-1].best.points_m
        routes.append(plan_route(a, b, fld, speed_mps, n, t0_s=t0_s, method=method,
                                 extra_starts=[("previous + 1", insert_waypoint(prev))]))
    return routes
