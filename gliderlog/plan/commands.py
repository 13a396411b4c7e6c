"""`gliderlog plan`: from a current field and two positions to the written plan (the CLI parses only)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from gliderlog.plan.errors import PlanError
from gliderlog.plan.field import Frame, load_currents, load_field_file
from gliderlog.plan.outputs import Layer, Plan, write_plan
from gliderlog.plan.route import plan_route
from gliderlog.plan.uncertainty import monte_carlo

__all__ = ["PlanError", "parse_position", "parse_time", "open_field", "run_plan"]


def parse_position(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(x) for x in text.split(","))
    except ValueError:
        raise PlanError(f"{text!r}: a position is LAT,LON in decimal degrees, e.g. 41.5,-70.7") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        raise PlanError(f"{text!r}: latitude beyond ±90 or longitude beyond ±180")
    return lat, lon


def parse_time(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        t = np.datetime64(text.rstrip("Z"), "ns")
    except ValueError:
        t = np.datetime64("NaT")
    if np.isnat(t) or not np.datetime64("1990-01-01") <= t < np.datetime64("2100-01-01"):
        raise PlanError(f"{text!r}: a start time is ISO 8601 UTC between 1990 and 2100, e.g. 2025-05-02T06:00")
    return float(t.astype("int64")) / 1e9


def open_field(source: Path, start: tuple[float, float], start_epoch_s: float | None):
    """(field, frame, start epoch, description) for a deployment folder, a currents.parquet or a
    TOML/JSON field file. The frame's origin is the plan's start, or the field file's own origin."""
    source = Path(source)
    if source.is_dir() or source.suffix == ".parquet":
        frame = Frame(*start)
        try:
            fld, t0 = load_currents(source, frame, start_epoch_s)
        except (OSError, ValueError, KeyError) as exc:
            raise PlanError(f"{source}: no usable currents ({exc})") from exc
        return fld, frame, t0, {"kind": "deployment currents", "source": str(source), "dives": int(len(fld.u_mps)),
                                "kernel_length_m": fld.length_m, "kernel_time_s": fld.time_s,
                                "prior_u_mps": fld.prior_u, "prior_v_mps": fld.prior_v, "prior_sigma_mps": fld.prior_sigma}
    try:
        fld, origin = load_field_file(source)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PlanError(f"{source}: not a current field ({exc})") from exc
    t0 = start_epoch_s if start_epoch_s is not None else float(int(time.time() // 60 * 60))
    return fld, Frame(*(origin or start)), t0, {"kind": "analytic", "source": str(source), "components": fld.components,
                                                 "sigma_mps": fld.sigma_mps}


# the plan's one tangent plane errs as the square of the distance from its origin: 0.1 % at ~500 km;
# an error under PLANE_MAX_ERROR_M is taken whatever its share (a short route far from a field's origin)
PLANE_MAX_ERROR = 1e-3
PLANE_MAX_ERROR_M = 100.0


def _within_the_plane(frame, start, end, a, b) -> None:
    """A route is planned in the tangent plane at its start: refused where that plane misplaces the
    destination or shortens the distance beyond PLANE_MAX_ERROR (long transits: plan them in legs)."""
    import logging

    from pymap3d.vincenty import vdist

    root = logging.getLogger()
    level, root.level = root.level, logging.ERROR  # its note on antipodal points: the check refuses them anyway
    try:
        geodesic_m = float(vdist(*start, *end)[0]) if start != end else 0.0
    finally:
        root.level = level
    plane_m = float(np.hypot(*(b - a)))
    back = frame.to_geodetic(b[0], b[1])
    missed_m = float(vdist(*end, float(back[0]), float(back[1]))[0]) if geodesic_m else 0.0
    off_m = abs(plane_m - geodesic_m)
    if geodesic_m and ((off_m > PLANE_MAX_ERROR * geodesic_m and off_m > PLANE_MAX_ERROR_M) or missed_m > 1.0):
        origin = (float(frame.lat0_deg), float(frame.lon0_deg))
        far = "" if np.allclose(origin, start) else \
            f" (its origin is the field file's, {float(vdist(*origin, *start)[0]) / 1000:.0f} km from the start)"
        why = f"misplaces the destination by {missed_m:.0f} m" if missed_m > 1.0 else \
            f"errs {off_m / geodesic_m:.2%} in distance there (the most it may is {PLANE_MAX_ERROR:.2%}, ~500 km from " \
            "its origin)"
        raise PlanError(f"a route of {geodesic_m / 1000:.0f} km is too far for one plan: its flat map{far} {why}; "
                        "plan the transit in legs")


def _north_in_plane_deg(frame, lat, lon) -> np.ndarray:
    """Where true north points in the plan's plane at each (lat, lon), degrees clockwise from the
    plane's north: 0 at its origin, growing with the distance from it (6.8 deg 840 km away)."""
    e0, n0 = frame.to_enu(lat, lon)
    e1, n1 = frame.to_enu(np.minimum(lat + 1e-4, 90.0), lon)
    return np.degrees(np.arctan2(e1 - e0, n1 - n0))


def _leg_table(frame, ev):
    lat, lon = frame.to_geodetic(ev.points_m[:, 0], ev.points_m[:, 1])
    # a heading in the plane is one from its north: the compass needs it from the local true north
    heading = (np.asarray(ev.heading_deg, float) - _north_in_plane_deg(frame, lat[:-1], lon[:-1])) % 360.0
    return [{"from": [float(lat[i]), float(lon[i])], "to": [float(lat[i + 1]), float(lon[i + 1])],
             "distance_m": float(ev.leg_distance_m[i]), "time_s": float(ev.leg_time_s[i]),
             # no heading to hold on a leg that cannot be made or goes nowhere (it read 180)
             "heading_deg": float(heading[i]) if ev.leg_feasible[i] and ev.leg_distance_m[i] > 0 else None,
             "feasible": bool(ev.leg_feasible[i])}
            for i in range(len(ev.leg_distance_m))]


def run_plan(currents: Path, start: tuple[float, float], end: tuple[float, float], speed_mps: float, out: Path, *,
             waypoints: int = 5, checkpoints: int = 0, uncertainty_m: float = 0.0, runs: int = 20,
             start_time: str | None = None, method: str = "SLSQP", seed: int = 0, wpt_dist_m: float = 100.0) -> dict:
    """Plan, write the outputs to `out`, return the summary (`plan.json`)."""
    if not speed_mps > 0 or not math.isfinite(speed_mps):  # NaN too
        raise PlanError("--speed must be positive (m/s through water)")
    if waypoints < 0 or checkpoints < 0 or runs < 1 or uncertainty_m < 0:
        raise PlanError("--waypoints and --checkpoints must not be negative, --runs at least 1, --uncertainty-m >= 0")
    fld, frame, t0, described = open_field(currents, start, parse_time(start_time))
    a = np.array(frame.to_enu(*start), "float64")
    b = np.array(frame.to_enu(*end), "float64")
    _within_the_plane(frame, start, end, a, b)
    route = plan_route(a, b, fld, speed_mps, waypoints, method=method)
    best, straight = route.best, route.straight
    cum = np.r_[0.0, np.cumsum(best.leg_time_s)]
    summary = {
        "command": "plan", "from": list(start), "to": list(end), "speed_mps": speed_mps, "waypoints": route.waypoints,
        "method": method, "feasible": best.feasible, "time_s": best.time_s, "time_h": best.time_s / 3600,
        "distance_m": best.distance_m, "time_sigma_s": best.sigma_time_s,
        "straight_line": {"time_s": straight.time_s, "distance_m": straight.distance_m, "feasible": straight.feasible},
        "saving_s": straight.time_s - best.time_s if straight.feasible else None,
        "legs": _leg_table(frame, best), "starts": route.starts, "field": described,
    }
    layers = [Layer("straight_line", "line", straight.points_m, {"time_s": straight.time_s}),
              Layer("start", "points", a[None], {"name": "start"})]
    if checkpoints and not best.feasible:  # the outputs still say which legs cannot be made
        summary["uncertainty"] = {"skipped": "the route cannot be made against the current: no checkpoints"}
    elif checkpoints:
        mc = monte_carlo(best, b, fld, speed_mps, waypoints, checkpoints, uncertainty_m, runs, seed=seed, method=method)
        cps = mc.pop("checkpoints_m")
        lat, lon = frame.to_geodetic(cps[:, 0], cps[:, 1])
        mc["checkpoints"] = [{"lat": float(la), "lon": float(lo), "eta_s": float(t)}
                             for la, lo, t in zip(lat, lon, mc["checkpoint_time_s"])]
        mc.pop("displacements_m")
        summary["uncertainty"] = mc
        layers.append(Layer("checkpoints", "points", cps, [{"index": i + 1, "eta_s": float(t), "radius_m": uncertainty_m}
                                                          for i, t in enumerate(mc["checkpoint_time_s"])]))
    plan = Plan(frame=frame, route_m=best.sample_m, route_t_s=best.sample_t_s, waypoints_m=best.points_m[1:],
                waypoint_t_s=cum[1:], start_epoch_s=t0, summary=summary, layers=layers, field=fld, wpt_dist_m=wpt_dist_m)
    comment = (f"plan from {start[0]:.5f},{start[1]:.5f} to {end[0]:.5f},{end[1]:.5f} at {speed_mps:g} m/s: "
               f"{best.time_s / 3600:.2f} h (straight line {straight.time_s / 3600:.2f} h)")
    summary["paths"] = {k: str(p) for k, p in write_plan(out, plan, comment=comment).items()}
    return summary
