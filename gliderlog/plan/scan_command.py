"""`gliderlog scan-plan`: points of interest from a CSV to the written scan route."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from gliderlog.plan.commands import PlanError, parse_time
from gliderlog.plan.field import Frame
from gliderlog.plan.outputs import Layer, Plan, write_plan
from gliderlog.plan.scan import BASELINES, METHODS, scale_m, scan_route

__all__ = ["read_points", "run_scan"]

_LAT = ("lat", "latitude", "lat_deg")
_LON = ("lon", "longitude", "long", "lon_deg")


def read_points(path: Path):
    """(lat, lon, names) from a CSV with a latitude and a longitude column (decimal degrees; named
    lat/latitude and lon/longitude, any case) and optionally `name`."""
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise PlanError(f"{path}: not a readable CSV ({exc})") from exc
    cols = {c.strip().lower(): c for c in df.columns}
    lat_c = next((cols[c] for c in _LAT if c in cols), None)
    lon_c = next((cols[c] for c in _LON if c in cols), None)
    if lat_c is None or lon_c is None:
        raise PlanError(f"{path}: needs a lat and a lon column, has {', '.join(map(str, df.columns))}")
    lat = pd.to_numeric(df[lat_c], errors="coerce").to_numpy(float)
    lon = pd.to_numeric(df[lon_c], errors="coerce").to_numpy(float)
    ok = np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)
    lines = _data_lines(path)
    lines += list(range(len(lines) + 2, len(df) + 2))  # rows beyond what the lines could say (quoted line ends)
    if not ok.any():
        raise PlanError(f"{path}: no row with a valid position")
    names = df[cols["name"]].astype(str).to_numpy()[ok] if "name" in cols else np.array([f"point {i + 1}" for i in np.flatnonzero(ok)])
    return lat[ok], lon[ok], list(names), [lines[i] for i in np.flatnonzero(~ok)]


def _data_lines(path: Path) -> list[int]:
    """The file's line number (from 1) of each data row as pandas reads them: every line not
    blank, after the header's."""
    try:
        text = path.read_text(errors="replace").splitlines()
    except OSError:
        return []
    return [i + 1 for i, line in enumerate(text) if line.strip()][1:]


# a survey's scan lines are ~ its side / (2 D); beyond this many a threshold is a typo (0.001 m over
# 20 km tried to allocate 71 GiB)
MAX_SIDE_OVER_THRESHOLD = 10_000


def run_scan(points: Path, out: Path, *, threshold: float | None = None, threshold_m: float | None = None,
             method: str = "furthest-line", speed_mps: float = 0.3, start_time: str | None = None) -> dict:
    threshold = 0.1 if threshold is None and threshold_m is None else threshold
    if method not in METHODS + BASELINES:
        raise PlanError(f"unknown method {method!r}")
    if not all(x > 0 and math.isfinite(x) for x in (speed_mps, threshold if threshold_m is None else threshold_m)):  # NaN too
        raise PlanError("--speed and the threshold must be positive")
    lat, lon, names, skipped_rows = read_points(points)
    # the points' mean direction, not their longitudes' mean: across 180 deg that is 0 deg
    frame = Frame(float(np.mean(lat)), float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(lon)))))))
    p = np.column_stack(frame.to_enu(lat, lon))
    scale = scale_m(p)
    d = float(threshold_m) if threshold_m is not None else threshold * scale
    if d <= 0:
        raise PlanError("all points are at one place: give --threshold-m")
    if scale > MAX_SIDE_OVER_THRESHOLD * d:
        raise PlanError(f"a threshold of {d:g} m over a survey {scale / 1000:.3g} km across would make thousands of "
                        f"scan lines; give one of at least {scale / MAX_SIDE_OVER_THRESHOLD:.3g} m")
    if method == "tsp":
        try:
            import python_tsp  # noqa: F401
        except ImportError:
            raise PlanError("--method tsp needs python-tsp: pip install 'gliderlog[tsp]'") from None
    res = scan_route(p, d, method)
    compare = {}
    for m in METHODS + ("lawnmower",):  # cheap: a pilot sees what the others would have cost
        r = res if m == method else scan_route(p, d, m)
        compare[m] = {"length_m": r.length_m, "max_distance_m": r.max_distance_m, "lines": int(len(r.lines_y_m))}
    route = res.route_m
    # densified for the map and the MCAP's timed track: every 1/200 of the route
    seg = np.hypot(*np.diff(route, axis=0).T) if len(route) > 1 else np.zeros(0)
    cum = np.r_[0.0, np.cumsum(seg)]
    s = np.unique(np.r_[np.linspace(0.0, cum[-1], 201), cum])
    dense = np.column_stack([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])])
    t0 = parse_time(start_time)
    t0 = float(int(time.time() // 60 * 60)) if t0 is None else t0
    summary = {
        "command": "scan-plan", "method": method, "points": int(len(p)), "points_skipped": len(skipped_rows), "skipped_lines": skipped_rows,
        "threshold": None if threshold_m is not None else threshold, "threshold_m": d, "scale_m": scale,
        "length_m": res.length_m, "max_distance_m": res.max_distance_m, "lines": int(len(res.lines_y_m)),
        "lines_lat_deg": [float(x) for x in frame.to_geodetic(np.zeros(len(res.lines_y_m)), res.lines_y_m)[0]],
        "waypoints": int(len(route)), "speed_mps": speed_mps, "time_s": res.length_m / speed_mps,
        "updates": res.iterations, "comparison": compare,
    }
    layers = [Layer("points_of_interest", "points", p,
                    [{"name": n, "distance_m": float(x)} for n, x in zip(names, res.distance_m)])]
    plan = Plan(frame=frame, route_m=dense, route_t_s=s / speed_mps, waypoints_m=route, waypoint_t_s=cum / speed_mps,
                start_epoch_s=t0, summary=summary, layers=layers, field=None, wpt_dist_m=max(10.0, min(100.0, 0.1 * d)))  # a corner cut early costs coverage
    comment = f"scan-plan {method}: {len(p)} points within {d:.0f} m, {res.length_m / 1000:.1f} km"
    summary["paths"] = {k: str(v) for k, v in write_plan(out, plan, comment=comment).items()}
    return summary
