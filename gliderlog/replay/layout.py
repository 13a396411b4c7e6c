"""The Rerun layout (blueprint) of a deployment's recording, fitted to the deployment it shows.

What a pilot opens on: the map zoomed to the deployment with the whole reconstructed and
dead-reckoned tracks, valid and rejected fixes and each dive's current as an arrow; the 3D track
framed whole; every replayed sensor as a time series over the whole mission, angles in degrees
and depth drawn downwards (as −depth: a plot axis cannot be turned over); the event log. `Extent` carries the numbers the layout is fitted
to (spans, time range, depth exaggeration, arrow scale); `gliderlog.replay.view` measures them
while it converts the MCAP.

Spatial views show the whole mission, not the data up to the time cursor (Rerun's latest-at
default would show one point per entity, and "up to the cursor" shows nothing at the start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Extent", "SERIES", "build_blueprint", "map_zoom", "nice_drift_s", "nice_exaggeration", "styles"]

TIMELINE = "timestamp"
MAP_ENTITIES = {  # entity: (colour, radius in UI points)
    "/track/reconstructed": ((31, 119, 180), 2.0),
    "/track/dead_reckoning": ((150, 150, 150), 1.5),
    "/gps/fix": ((44, 160, 44), 4.0),
    "/gps/rejected": ((214, 39, 40), 4.0),
    "/currents/location": ((148, 103, 189), 3.0),
}
TRACK_3D = "/track/local"
CURRENT_U, CURRENT_V = "/currents/dac/u", "/currents/dac/v"
ARROWS_3D, ARROWS_GEO = "/currents/arrows", "/currents/arrows_geo"
EVENTS = "/events"
DEPLOYMENT_DOC = "/deployment"
DEPTH = "/sensors/m_depth"
DEPTH_VIEW = "depth (drawn downward, as −m_depth)"
ARROW_COLOUR = (148, 103, 189)
SERIES = (  # (view name, entities) of the time-series column, top to bottom
    ("depth", (DEPTH,)),
    ("pitch / roll", ("/sensors/m_pitch", "/sensors/m_roll")),
    ("heading", ("/sensors/m_heading",)),
    ("speed", ("/sensors/m_speed",)),
    ("current (u east, v north)", (CURRENT_U, CURRENT_V)),
    ("battery", ("/sensors/m_battery",)),
    ("vacuum", ("/sensors/m_vacuum",)),
    ("water temperature", ("/sensors/sci_water_temp",)),
    ("water pressure", ("/sensors/sci_water_pressure",)),
)
PAIRED = 5  # series from this index on share a row two by two: slow engineering and science channels
# the map view's size on a 1920x1080 screen in this layout, in UI points, less a margin
_MAP_VIEW_PT = (560.0, 520.0)
_TILE_PT = 256.0  # an OpenStreetMap tile at zoom 0 spans the world in 256 points


@dataclass
class Extent:
    """What the layout is fitted to; None where the recording has no such data."""

    start_ns: int | None = None  # first and last message time on TIMELINE
    end_ns: int | None = None
    lat_deg: tuple[float, float] | None = None  # (min, max) of what the map must show
    lon_deg: tuple[float, float] | None = None
    local_min_m: np.ndarray | None = None  # (x east, y north, z up) bounds of the 3D track, z unscaled
    local_max_m: np.ndarray | None = None
    depth_exaggeration: int = 1
    arrow_drift_s: float | None = None  # an arrow is the drift its current causes in this time


def nice_drift_s(span_m: float, *, reference_mps: float = 0.1, fraction: float = 0.1) -> float:
    """Seconds of drift, a 1-2-5 number of hours (at least one), that draw a `reference_mps` current
    as about `fraction` of the deployment's horizontal span: visible at the map's zoom."""
    want_h = fraction * max(span_m, 0.0) / reference_mps / 3600.0
    nice = [m * 10**e for e in range(0, 4) for m in (1, 2, 5)]
    return 3600.0 * max([n for n in nice if n <= want_h] or [1])


def nice_exaggeration(span_m) -> int:
    """A 1-2-5 vertical scale for the 3D view that makes the depth range of a box of (east, north,
    up) spans about a quarter of its horizontal extent (a glider goes kilometres for every hundred
    metres of depth), at least 1."""
    horizontal, vertical = max(span_m[0], span_m[1]), span_m[2]
    if vertical <= 0 or horizontal <= 4 * vertical:
        return 1
    nice = [m * 10**e for e in range(0, 6) for m in (1, 2, 5)]
    return int(max(n for n in nice if n <= horizontal / (4 * vertical)))


def map_zoom(lat_deg: tuple[float, float], lon_deg: tuple[float, float],
             view_pt: tuple[float, float] = _MAP_VIEW_PT) -> float:
    """The OpenStreetMap zoom level at which the box fits a map view of `view_pt` (Web Mercator)."""
    def mercator_y(lat):
        lat = math.radians(max(-85.0, min(85.0, lat)))
        return math.log(math.tan(math.pi / 4 + lat / 2))

    d_lon = max(lon_deg[1] - lon_deg[0], 1e-6) / 360.0  # fraction of the world's width
    d_y = max(mercator_y(lat_deg[1]) - mercator_y(lat_deg[0]), 1e-8) / (2 * math.pi)
    zoom = math.log2(min(view_pt[0] / (_TILE_PT * d_lon), view_pt[1] / (_TILE_PT * d_y)))
    return float(max(1.0, min(18.0, math.floor(zoom * 4) / 4)))  # quarter steps, rounded out


def _hours(seconds: float) -> str:
    h = seconds / 3600.0
    return f"{h:g} h"


def _eye(extent: Extent):
    """An orbit eye beside the track's long horizontal axis and above it (looking along the track
    would foreshorten it), far enough to see the whole box."""
    import rerun.blueprint as rrb

    lo = np.asarray(extent.local_min_m, float).copy()
    hi = np.asarray(extent.local_max_m, float).copy()
    lo[2] = min(lo[2], 0.0) * extent.depth_exaggeration  # the view draws z scaled (Transform3D on the track)
    hi[2] = max(hi[2], 0.0) * extent.depth_exaggeration
    centre = (lo + hi) / 2
    size = float(np.linalg.norm(hi - lo)) or 1.0
    span = hi - lo
    # from the south when the track runs east-west, else from the east; 45 degrees up
    side = np.array([0.0, -1.0]) if span[0] >= span[1] else np.array([1.0, 0.0])
    direction = np.array([side[0], side[1], math.tan(math.radians(45.0))])
    position = centre + direction / np.linalg.norm(direction) * 1.8 * size  # the view is narrower than tall
    return rrb.EyeControls3D(position=position.tolist(), look_target=centre.tolist(), eye_up=[0.0, 0.0, 1.0])


def styles(entities: set[str]) -> list[tuple[str, object]]:
    """(entity, archetype) of the colours and sizes to log, static, into the recording: in the data
    rather than as view overrides, because Rerun 0.46's map view draws nothing for an entity given
    a visualizer override (and so that any layout, e.g. the viewer's own, keeps them)."""
    import rerun as rr

    out = [(e, rr.GeoPoints.from_fields(colors=[c], radii=rr.Radius.ui_points(r)))
           for e, (c, r) in MAP_ENTITIES.items() if e in entities]
    if ARROWS_GEO in entities:
        out.append((ARROWS_GEO, rr.GeoLineStrings.from_fields(colors=[ARROW_COLOUR], radii=rr.Radius.ui_points(2.0))))
    if TRACK_3D in entities:
        out.append((TRACK_3D, rr.Points3D.from_fields(colors=[(31, 119, 180)], radii=rr.Radius.ui_points(1.5))))
    if ARROWS_3D in entities:
        out.append((ARROWS_3D, rr.Arrows3D.from_fields(colors=[ARROW_COLOUR], radii=rr.Radius.ui_points(2.0))))
    return out


def build_blueprint(entities: set[str], extent: Extent | None = None):
    """The layout for a recording with these entities (views without data are left out):
    map and 3D track side by side over events/deployment tabs, time series down the right."""
    import rerun as rr
    import rerun.blueprint as rrb

    extent = extent or Extent()
    whole = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rr.TimeRangeBoundary.infinite(),
                                  end=rr.TimeRangeBoundary.infinite())
    drift = f"arrows: {_hours(extent.arrow_drift_s)} of drift" if extent.arrow_drift_s else ""
    left = []
    geo = [e for e in [*MAP_ENTITIES, ARROWS_GEO] if e in entities]
    if geo:
        # a MapView has no view-wide time range: each entity gets the whole mission
        zoom = map_zoom(extent.lat_deg, extent.lon_deg) if extent.lat_deg and extent.lon_deg else None
        left.append(rrb.MapView(name="map" + (f" ({drift})" if drift and ARROWS_GEO in entities else ""),
                                origin="/", contents=geo, overrides={e: [whole] for e in geo}, zoom=zoom))
    if TRACK_3D in entities:
        contents = [TRACK_3D] + ([ARROWS_3D] if ARROWS_3D in entities else [])
        title = "track: east, north, depth"
        if extent.depth_exaggeration > 1:
            title += f" (depth ×{extent.depth_exaggeration})"
        if drift and ARROWS_3D in entities:
            title += f"; {drift}"
        eye = _eye(extent) if extent.local_min_m is not None else None
        left.append(rrb.Spatial3DView(name=title, origin="/", contents=contents, time_ranges=whole, eye_controls=eye))

    tabs = []
    if EVENTS in entities:
        tabs.append(rrb.TextLogView(name="events", origin=EVENTS))
    if DEPLOYMENT_DOC in entities:
        tabs.append(rrb.TextDocumentView(name="deployment", origin=DEPLOYMENT_DOC))
    parts = ([rrb.Horizontal(*left)] if left else []) + ([rrb.Tabs(*tabs)] if tabs else [])
    left_column = rrb.Vertical(*parts, row_shares=[3, 1] if len(parts) == 2 else None)

    series = _series_views(entities, extent, whole)
    layout = rrb.Horizontal(left_column, rrb.Vertical(*series), column_shares=[3, 2]) if series else left_column
    return rrb.Blueprint(
        layout,
        # a glider's day played at 1x would not seem to move; at 600x it takes a few minutes
        rrb.TimePanel(state="expanded", timeline=TIMELINE, playback_speed=600.0),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )


def _series_views(entities: set[str], extent: Extent, whole) -> list:
    """The time-series column: the known groups in SERIES order, then any other sensor on its own;
    from PAIRED on, two views to a row."""
    import rerun as rr
    import rerun.blueprint as rrb

    known = {e for _, members in SERIES for e in members}
    groups = [(name, [e for e in members if e in entities]) for name, members in SERIES]
    groups += [(e.rsplit("/", 1)[-1], [e]) for e in sorted(entities) if e.startswith("/sensors/") and e not in known]
    # the x axis spans the whole mission (Rerun's default is a minute around the time cursor)
    axis_x = rrb.TimeAxis(view_range=rr.TimeRange(start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.infinite()))
    views = []
    for name, present in groups:
        if not present:
            continue
        if present == [DEPTH]:
            name = DEPTH_VIEW  # the recording holds -depth (view.py): deeper is lower on screen
        views.append(rrb.TimeSeriesView(name=name, origin="/", contents=present, time_ranges=whole, axis_x=axis_x))
    head, tail = views[:PAIRED], views[PAIRED:]
    rows = head + [rrb.Horizontal(*tail[i:i + 2]) for i in range(0, len(tail), 2)]
    return rows

