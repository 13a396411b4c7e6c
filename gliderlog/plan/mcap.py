"""A plan as MCAP, with the replay's bulk writer and message encoders (`gliderlog.replay`).

Topics, all foxglove.LocationFix (Rerun's MCAP reader makes them GeoPoints) unless said:

* `/track/reconstructed`: the planned route, sampled along it at its planned times. It takes the
  topic of a deployment's track so that `gliderlog view plan.mcap` lays it out on the map, over the
  current arrows, exactly as a deployment's track;
* `/currents/dac` (gliderlog.DepthAveragedCurrent) and `/currents/location`: the current field on a
  grid over the plan (u, v, and its sigma as err), at the start time: `gliderlog view` draws them as
  the arrows on the map;
* `/plan/waypoints`, `/plan/<layer>` (checkpoints, straight line, points of interest, ...): shown
  when the MCAP is opened in Rerun or Foxglove directly;
* a metadata record "plan" with the summary as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gliderlog import __version__
from gliderlog.replay import messages as msg
from gliderlog.replay.gliderlog_pb2 import DepthAveragedCurrent
from gliderlog.replay.mcap_bulk import TopicMessages, file_descriptor_set, write_mcap

__all__ = ["write_plan_mcap"]

_GRID = 12  # arrows per side of the field's grid


def _location_fix_topic(topic, time_ns, lat, lon, frame_id):
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

    payload, offsets = msg.location_fixes(time_ns, lat, lon, 0.0, frame_id=frame_id)
    return TopicMessages(topic=topic, schema_name=LocationFix.DESCRIPTOR.full_name,
                         schema_data=file_descriptor_set(LocationFix.DESCRIPTOR),
                         log_time_ns=np.asarray(time_ns, "int64"), payload=payload, offsets=offsets)


def _ns(epoch_s) -> np.ndarray:
    return np.round(np.asarray(epoch_s, "float64") * 1e9).astype("int64")


def _field_grid(plan):
    """(east, north) of a grid over the plan's extent, 15 % wider on each side."""
    pts = [plan.route_m] + [np.asarray(x.points_m).reshape(-1, 2) for x in plan.layers if x.kind != "lines"]
    p = np.vstack(pts)
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = 0.15 * max(float(np.max(hi - lo)), 1.0)
    e, n = np.meshgrid(np.linspace(lo[0] - pad, hi[0] + pad, _GRID), np.linspace(lo[1] - pad, hi[1] + pad, _GRID))
    return e.ravel(), n.ravel()


def write_plan_mcap(path: Path, plan) -> Path:
    fr, t0 = plan.frame, plan.start_epoch_s
    topics = []
    lat, lon = fr.to_geodetic(plan.route_m[:, 0], plan.route_m[:, 1])
    t = np.where(np.isfinite(plan.route_t_s), plan.route_t_s, np.nan)
    ok = np.isfinite(t)  # beyond a leg that cannot be made there is no planned time
    topics.append(_location_fix_topic("/track/reconstructed", _ns(t0 + t[ok]), lat[ok], lon[ok], "plan"))
    wlat, wlon = fr.to_geodetic(plan.waypoints_m[:, 0], plan.waypoints_m[:, 1])
    wt = np.asarray(plan.waypoint_t_s, "float64")
    wt = np.where(np.isfinite(wt), wt, 0.0)
    topics.append(_location_fix_topic("/plan/waypoints", _ns(t0 + wt), wlat, wlon, "plan"))
    for layer in plan.layers:
        pts = np.vstack(layer.points_m) if layer.kind == "lines" else np.asarray(layer.points_m).reshape(-1, 2)
        if len(pts):
            la, lo = fr.to_geodetic(pts[:, 0], pts[:, 1])
            topics.append(_location_fix_topic(f"/plan/{layer.role}", _ns(np.full(len(pts), t0)), la, lo, "plan"))
    if plan.field is not None:
        e, n = _field_grid(plan)
        u, v = plan.field.velocity(e, n, np.zeros(e.shape))
        sig = plan.field.sigma(e, n, np.zeros(e.shape))
        glat, glon = fr.to_geodetic(e, n)
        tn = _ns(np.full(len(e), t0))
        payload, offsets = msg.depth_averaged_currents(
            tn, np.arange(len(e)), u, v, sig, tn, tn, glat, glon, np.full(len(e), np.nan), np.full(len(e), np.nan),
            np.full(len(e), np.nan))
        topics.append(TopicMessages(topic="/currents/dac", schema_name=DepthAveragedCurrent.DESCRIPTOR.full_name,
                                    schema_data=file_descriptor_set(DepthAveragedCurrent.DESCRIPTOR),
                                    log_time_ns=tn, payload=payload, offsets=offsets))
        topics.append(_location_fix_topic("/currents/location", tn, glat, glon, "current"))
    from gliderlog.plan.outputs import clean_json

    meta = {"plan": {"summary": json.dumps(clean_json(plan.summary)), "gliderlog_version": __version__,
                     "name": Path(path).parent.name or "plan"}}
    write_mcap(path, topics, meta)
    return Path(path)
