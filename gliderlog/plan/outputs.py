"""What `plan` and `scan-plan` write into their output folder, from one `Plan` description:

* `plan.geojson`: RFC 7946 (longitude, latitude in degrees), a FeatureCollection with the route
  (LineString), the waypoints (Points, with their planned arrival), and the layers the command adds
  (straight line, checkpoints, points of interest, scan lines), each feature named by `properties.role`;
* `plan.json`: the command's summary (times, distances, method, parameters);
* `goto_l10.ma`: the waypoints as a Slocum goto_list (`gliderlog.plan.waypoints`);
* `plan.mcap`: the plan for Rerun/Foxglove, written with the replay's bulk writer (`gliderlog.plan.mcap`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gliderlog.plan.errors import PlanError
from gliderlog.plan.field import Frame
from gliderlog.plan.waypoints import write_goto_list, write_text

__all__ = ["Layer", "Plan", "clean_json", "geojson", "write_plan"]


@dataclass
class Layer:
    """Extra geometry to show: `kind` "line" (one LineString), "lines" (a list of (n, 2) arrays:
    MultiLineString) or "points" (one Point feature per row, `properties[i]` each)."""

    role: str
    kind: str
    points_m: object
    properties: list[dict] | dict = field(default_factory=dict)


@dataclass
class Plan:
    frame: Frame
    route_m: np.ndarray  # (n, 2) the path, finely sampled
    route_t_s: np.ndarray  # (n,) planned time at each sample, seconds from start_epoch_s
    waypoints_m: np.ndarray  # (w, 2) what the glider is given, destination last (start not included)
    waypoint_t_s: np.ndarray  # (w,) planned arrival at each
    start_epoch_s: float
    summary: dict
    layers: list[Layer] = field(default_factory=list)
    field: object | None = None  # a current field to draw as arrows (None: a scan without currents)
    wpt_dist_m: float = 100.0


def _lonlat(frame: Frame, pts) -> list[list[float]]:
    pts = np.asarray(pts, "float64").reshape(-1, 2)
    lat, lon = frame.to_geodetic(pts[:, 0], pts[:, 1])
    return [[round(float(x), 7), round(float(y), 7)] for x, y in zip(np.atleast_1d(lon), np.atleast_1d(lat))]


def _line(coords: list[list[float]]) -> dict:
    """A LineString, or where it crosses the antimeridian a MultiLineString cut there (RFC 7946
    3.1.9: maps draw a line from 179.99 to -179.99 deg round the globe), the crossing's latitude
    interpolated."""
    parts, part = [], [coords[0]] if coords else []
    for (x0, y0), (x1, y1) in zip(coords, coords[1:]):
        if abs(x1 - x0) > 180.0:  # the short way round is across 180
            edge = 180.0 if x0 > 0 else -180.0
            x1u = x1 + (360.0 if x0 > 0 else -360.0)
            y = y0 + (y1 - y0) * (edge - x0) / (x1u - x0)
            part.append([edge, round(y, 7)])
            parts.append(part)
            part = [[-edge, round(y, 7)]]
        part.append([x1, y1])
    parts.append(part)
    if len(parts) == 1:
        return {"type": "LineString", "coordinates": parts[0]}
    return {"type": "MultiLineString", "coordinates": parts}


def _iso(epoch_s: float) -> str | None:
    if not np.isfinite(epoch_s):
        return None  # never reached: a leg before it cannot be made
    return str(np.datetime64(int(round(epoch_s * 1e3)), "ms")) + "Z"


def geojson(plan: Plan) -> dict:
    fr = plan.frame
    feats = [{"type": "Feature", "geometry": _line(_lonlat(fr, plan.route_m)),
              "properties": {"role": "route", "time_s": float(plan.route_t_s[-1] - plan.route_t_s[0]),
                             "start_utc": _iso(plan.start_epoch_s)}}]
    for i, (p, t) in enumerate(zip(plan.waypoints_m, plan.waypoint_t_s)):
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": _lonlat(fr, p)[0]},
                      "properties": {"role": "waypoint", "index": i + 1, "eta_s": float(t),
                                     "eta_utc": _iso(plan.start_epoch_s + float(t))}})
    for layer in plan.layers:
        if layer.kind == "line":
            feats.append({"type": "Feature", "geometry": _line(_lonlat(fr, layer.points_m)),
                          "properties": {"role": layer.role, **layer.properties}})
        elif layer.kind == "lines":
            cut = [_line(_lonlat(fr, ln)) for ln in layer.points_m]
            feats.append({"type": "Feature", "geometry": {"type": "MultiLineString", "coordinates": [
                          c for g in cut for c in (g["coordinates"] if g["type"] == "MultiLineString"
                                                   else [g["coordinates"]])]},
                          "properties": {"role": layer.role, **layer.properties}})
        else:
            props = layer.properties if isinstance(layer.properties, list) else [layer.properties] * len(layer.points_m)
            for p, extra in zip(np.asarray(layer.points_m).reshape(-1, 2), props):
                feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": _lonlat(fr, p)[0]},
                              "properties": {"role": layer.role, **extra}})
    return {"type": "FeatureCollection", "features": feats}


def write_plan(out: Path, plan: Plan, *, comment: str = "") -> dict[str, Path]:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise PlanError(f"--out {out} is a file, not a folder for the plan's outputs")
    out.mkdir(parents=True, exist_ok=True)
    # every output made in a staging folder, then moved in: a failure leaves an earlier plan whole,
    # never half of each
    staging = Path(tempfile.mkdtemp(prefix=".plan.", suffix=".tmp", dir=out))
    try:
        paths = _write_all(staging, plan, comment)
        final = {k: out / p.name for k, p in paths.items()}
        for k, p in paths.items():
            os.replace(p, final[k])
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final


def _write_all(out: Path, plan: Plan, comment: str) -> dict[str, Path]:
    from gliderlog.plan.mcap import write_plan_mcap

    paths = {"geojson": out / "plan.geojson", "json": out / "plan.json", "goto_list": out / "goto_l10.ma",
             "mcap": out / "plan.mcap"}
    # JSON has no inf or NaN (a leg that cannot be made, a time never reached): null, as in plan.json
    write_text(paths["geojson"], json.dumps(clean_json(geojson(plan)), allow_nan=False) + "\n")
    lat, lon = plan.frame.to_geodetic(plan.waypoints_m[:, 0], plan.waypoints_m[:, 1])
    names = [f"waypoint {i + 1}, " + (f"eta +{t / 3600:.2f} h" if np.isfinite(t) else "not reached: a leg before it cannot be made")
             for i, t in enumerate(plan.waypoint_t_s)]
    names[-1] = names[-1].replace(f"waypoint {len(names)}", "destination")
    write_goto_list(paths["goto_list"], lat, lon, names=names, wpt_dist_m=plan.wpt_dist_m, comment=comment)
    write_plan_mcap(paths["mcap"], plan)
    summary = dict(plan.summary)
    summary["start_utc"] = _iso(plan.start_epoch_s)
    summary["outputs"] = {k: p.name for k, p in paths.items()}
    write_text(paths["json"], json.dumps(clean_json(summary), indent=2, allow_nan=False) + "\n")
    return paths


def clean_json(x):
    """JSON values: arrays as lists, numpy scalars as Python ones, inf/NaN (a leg that cannot be
    made, a time never reached) as null, since JSON has no such numbers."""
    if isinstance(x, dict):
        return {str(k): clean_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [clean_json(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x
