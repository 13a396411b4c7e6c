"""Area-scan planning: a short route that passes within a threshold D of every point of interest
(the seed's chapter 5, whose text ends at its section titles; what each method does here is ours).

All chapter-5 methods partition the area into horizontal intervals, one east-west scan line each,
and fly the lines boustrophedon-wise (bottom to top, alternating direction, the first direction
whichever is shorter). A point belongs to its nearest line; a line is flown only over the stretch
its points need: a point h <= D off the line is within D of it over x +- sqrt(D² - h²), so the
line runs from the leftmost right end to the rightmost left end of those stretches (a single point
where they all overlap). A line without points is dropped. Coverage is always measured to the whole
route, turns included. The methods differ in how the partition is updated while some point is
further than D from the route (the "furthest point", p, whose nearest line is l):

* furthest-point: a new line through p.
* between-furthest: l's interval is recentred between its furthest points (its top and bottom
  point) if they are within 2 D of each other, else split at the middle between them, each half
  with its line between its own furthest points.
* furthest-line: l is moved towards p until p is D from it, if l's other points stay within D;
  else a new line D from p on l's side (it covers p and all between).
* step: one shot: intervals of 2 D from the southernmost point up, a line at the middle of each
  non-empty interval's furthest points (then furthest-point, should anything be left).

The threshold is given as a fraction of the normalised area: the points' bounding box scaled by its
larger side into the unit square (`scale_m`), so 0.1 is a tenth of the area's size.

Baselines for comparison (README): `lawnmower` (lines 2 D apart across the whole bounding box)
and `tsp` (an open tour through every point: nearest neighbour, then python-tsp's 2-opt local search).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["METHODS", "ScanRoute", "scale_m", "point_route_distance", "scan_route"]

METHODS = ("furthest-point", "between-furthest", "furthest-line", "step")
BASELINES = ("lawnmower", "tsp")


@dataclass
class ScanRoute:
    method: str
    route_m: np.ndarray  # (n, 2) vertices, flown in order
    lines_y_m: np.ndarray  # the scan lines' northings (empty for tsp)
    threshold_m: float
    distance_m: np.ndarray  # per point of interest: to the route
    iterations: int = 0

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.route_m, axis=0).T).sum()) if len(self.route_m) > 1 else 0.0

    @property
    def max_distance_m(self) -> float:
        return float(self.distance_m.max()) if self.distance_m.size else 0.0


def scale_m(points_m) -> float:
    """The larger side of the points' bounding box: the unit of the normalised area."""
    p = np.asarray(points_m, "float64")
    return float(np.max(p.max(axis=0) - p.min(axis=0)))


def point_route_distance(points_m, route_m) -> np.ndarray:
    """Distance of every point to the polyline (all point x segment pairs at once)."""
    p = np.asarray(points_m, "float64")[:, None, :]
    r = np.asarray(route_m, "float64")
    if len(r) == 1:
        return np.hypot(*(p[:, 0] - r[0]).T)
    a, b = r[:-1][None], r[1:][None]
    ab = b - a
    den = np.maximum((ab * ab).sum(-1), 1e-300)
    t = np.clip(((p - a) * ab).sum(-1) / den, 0.0, 1.0)
    d = p - (a + t[..., None] * ab)
    return np.sqrt((d * d).sum(-1).min(axis=1))


def _assign(y, lines):
    lines = np.sort(np.asarray(lines, "float64"))
    return lines, np.argmin(np.abs(y[:, None] - lines[None, :]), axis=1)


def _segments(p, lines, d):
    """(y, x_from, x_to) of every line that has points, x_from <= x_to: the stretch its points need."""
    lines, which = _assign(p[:, 1], lines)
    h = np.abs(p[:, 1] - lines[which])
    reach = np.sqrt(np.maximum(d * d - h * h, 0.0))
    n = len(lines)
    right_ends = np.full(n, np.inf)  # min over the line's points of x + reach
    left_ends = np.full(n, -np.inf)  # max of x - reach
    np.minimum.at(right_ends, which, p[:, 0] + reach)
    np.maximum.at(left_ends, which, p[:, 0] - reach)
    used = np.isfinite(right_ends)
    lo, hi = right_ends[used], left_ends[used]
    mid = 0.5 * (lo + hi)
    x0, x1 = np.where(lo <= hi, lo, mid), np.where(lo <= hi, hi, mid)
    return lines[used], x0, x1


def _boustrophedon(y, x0, x1):
    """Vertices flying each (y, x0..x1) bottom to top, alternating, starting on the shorter side."""
    best = None
    for first_east in (True, False):
        east = (np.arange(len(y)) % 2 == 0) == first_east
        a = np.where(east, x0, x1)
        b = np.where(east, x1, x0)
        v = np.column_stack([np.column_stack([a, b]).ravel(), np.repeat(y, 2)])
        keep = np.r_[True, np.any(np.diff(v, axis=0) != 0, axis=1)]  # a point-line adds one vertex
        v = v[keep]
        length = np.hypot(*np.diff(v, axis=0).T).sum()
        if best is None or length < best[0]:
            best = (length, v)
    return best[1]


def _route(p, lines, d):
    y, x0, x1 = _segments(p, lines, d)
    return _boustrophedon(y, x0, x1)


def _update(method, p, lines, j, d):
    """The partition after one update at the furthest point p[j]."""
    lines, which = _assign(p[:, 1], lines)
    yj = p[j, 1]
    k = which[j]
    yl = lines[k]
    band = p[which == k, 1]
    top, bottom = band.max(), band.min()
    if method == "furthest-point":
        return np.r_[lines, yj]
    if method == "between-furthest":
        rest = np.delete(lines, k)
        if top - bottom <= 2 * d:
            return np.r_[rest, 0.5 * (top + bottom)]
        cut = 0.5 * (top + bottom)
        lower, upper = band[band <= cut], band[band > cut]
        return np.r_[rest, 0.5 * (lower.max() + lower.min()), 0.5 * (upper.max() + upper.min())]
    if method == "furthest-line":
        side = np.sign(yj - yl)
        moved = yj - side * d
        others = band[np.sign(band - yl) != side] if np.any(np.sign(band - yl) != side) else np.array([yl])
        if np.all(np.abs(others - moved) <= d):
            return np.r_[np.delete(lines, k), moved]
        return np.r_[lines, moved]
    raise ValueError(method)


def _step_lines(p, d):
    y = p[:, 1]
    k = np.floor((y - y.min()) / (2 * d)).astype(int)
    lines = []
    for b in np.unique(k):  # one per non-empty interval: a handful, not per point
        yy = y[k == b]
        lines.append(0.5 * (yy.max() + yy.min()))
    return np.array(lines)


def _lawnmower(p, d):
    lo, hi = p.min(axis=0), p.max(axis=0)
    n = max(1, int(np.ceil((hi[1] - lo[1]) / (2 * d) - 1e-9)))
    y = lo[1] + d + 2 * d * np.arange(n)
    y = np.minimum(y, hi[1])  # the last line need not leave the box
    return y, _boustrophedon(y, np.full(n, lo[0]), np.full(n, hi[0]))


def _tsp(p):
    """An open tour through every point: a dummy node at zero distance from all closes it, so the
    tour's two neighbours of the dummy are the free ends. Started from a nearest-neighbour tour
    (from the south-westernmost point) and improved by python-tsp's 2-opt local search, within a
    time budget. (Its Lin-Kernighan, 0.5.0, did not return on clustered sets.)"""
    from python_tsp.heuristics import solve_tsp_local_search

    n = len(p)
    if n <= 2:
        return p.copy()
    dm = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    order = [int(np.argmin(p.sum(axis=1)))]
    free = np.ones(n, bool)
    free[order[0]] = False
    for _ in range(n - 1):  # greedy construction: one vectorised argmin per step
        row = np.where(free, dm[order[-1]], np.inf)
        order.append(int(np.argmin(row)))
        free[order[-1]] = False
    dm = np.pad(dm, ((0, 1), (0, 1)))
    perm, _ = solve_tsp_local_search(dm, x0=[n] + order, max_processing_time=2.0 + 0.02 * n)
    i = perm.index(n)
    return p[np.array(perm[i + 1:] + perm[:i])]


def scan_route(points_m, threshold_m: float, method: str = "furthest-line") -> ScanRoute:
    p = np.asarray(points_m, "float64").reshape(-1, 2)
    d = float(threshold_m)
    if d <= 0 or not len(p):
        raise ValueError("a scan needs points and a positive threshold")
    tol = d * (1 + 1e-9)
    if method == "lawnmower":
        y, route = _lawnmower(p, d)
        return ScanRoute(method, route, y, d, point_route_distance(p, route))
    if method == "tsp":
        route = _tsp(p)
        return ScanRoute(method, route, np.zeros(0), d, point_route_distance(p, route))
    if method not in METHODS:
        raise ValueError(f"unknown scan method {method!r}; choose from {', '.join(METHODS + BASELINES)}")
    lines = _step_lines(p, d) if method == "step" else np.array([0.5 * (p[:, 1].min() + p[:, 1].max())])
    rule = "furthest-point" if method == "step" else method
    it = 0
    while True:
        route = _route(p, lines, d)
        dist = point_route_distance(p, route)
        j = int(np.argmax(dist))
        if dist[j] <= tol:
            break
        it += 1
        # an update rule that moves lines might cycle; beyond 2n updates, add lines (which ends:
        # a point with a line through it is covered)
        lines = _update(rule if it <= 2 * len(p) else "furthest-point", p, lines, j, d)
    return ScanRoute(method, route, np.unique(_segments(p, lines, d)[0]), d, dist, it)
