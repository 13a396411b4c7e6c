"""Reading a written MCAP back the way Rerun does, for the tests."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np


def load(mcap: Path):
    """Per entity path: the archetypes of its data chunks, its row count, and its `timestamp` values (ns)."""
    import rerun.chunk as rc

    archetypes, rows, times = defaultdict(set), defaultdict(int), defaultdict(list)
    for chunk in rc.McapReader(mcap).stream():
        if chunk.is_static or chunk.entity_path.startswith("/__"):
            continue  # channel/schema descriptions and file properties, not messages
        batch = chunk.to_record_batch()
        kinds = {n.split(":")[0] for n in batch.schema.names if ":" in n} - {"CoordinateFrame"}
        archetypes[chunk.entity_path] |= kinds
        rows[chunk.entity_path] += chunk.num_rows
        # foxglove messages get their own `timestamp` timeline; ours keep the log time, which is theirs
        clock = "timestamp" if "timestamp" in batch.schema.names else "message_log_time"
        times[chunk.entity_path].append(batch.column(clock).cast("int64").to_numpy())
    return archetypes, rows, {k: np.sort(np.concatenate(v)) for k, v in times.items()}


def assert_matches_tables(deployment: Path) -> None:
    """The replay of a processed deployment holds one row per fix and per trajectory record."""
    import pandas as pd

    archetypes, rows, _ = load(deployment / "replay" / f"{deployment.name}.mcap")
    traj = pd.read_parquet(deployment / "navigation" / "trajectory.parquet")
    fixes = pd.read_parquet(deployment / "navigation" / "fixes.parquet")
    assert rows["/track/reconstructed"] == rows["/track/local"] == len(traj), deployment.name
    assert rows.get("/gps/fix", 0) == int(fixes["valid"].sum()), deployment.name
    if len(traj):
        assert "GeoPoints" in archetypes["/track/reconstructed"] and "Points3D" in archetypes["/track/local"]


def _boundaries(ranges) -> list[tuple[str, str, str]]:
    """(timeline, start kind, end kind) of a VisibleTimeRanges column's first row, kinds being the
    union variants' names (Infinite, CursorRelative, Absolute): to_pylist drops which one it is."""
    import pyarrow as pa

    if isinstance(ranges, pa.ChunkedArray):
        ranges = ranges.combine_chunks()
    row = ranges.flatten() if pa.types.is_list(ranges.type) else ranges
    row = row.slice(ranges.offsets[0].as_py(), ranges.offsets[1].as_py() - ranges.offsets[0].as_py())
    out = []
    for i in range(len(row)):
        span = row.field("range")
        kinds = []
        for side in ("start", "end"):
            union = span.field(side)
            code = union.type_codes[i].as_py()
            kinds.append(union.type[union.type.type_codes.index(code)].name)
        out.append((row.field("timeline")[i].as_py(), *kinds))
    return out


def blueprint_views(rrd: Path) -> dict[str, dict]:
    """The saved blueprint's views by display name: class, query, map zoom, the view's visible time
    ranges, each entity's visible time ranges, and whether the time axis spans everything.

    Column names come from the blueprint archetypes' public descriptors. Which entity of the
    blueprint store belongs to which view is not public API: a view's properties sit under
    `/view/<id>/<Archetype>` and its per-entity overrides under
    `/view/<id>/ViewContents/overrides/<entity>/visualizers`, the layout the SDK writes; the only
    public reader of a blueprint is a running viewer (`rerun.Viewer.get_blueprint`)."""
    import rerun.blueprint as rrb
    from rerun.chunk import RrdReader

    a = rrb.archetypes
    name_col, class_col = (a.ViewBlueprint.descriptor_display_name().component,
                           a.ViewBlueprint.descriptor_class_identifier().component)
    query_col, zoom_col = a.ViewContents.descriptor_query().component, a.MapZoom.descriptor_zoom().component
    ranges_col, axis_col = a.VisibleTimeRanges.descriptor_ranges().component, a.TimeAxis.descriptor_view_range().component
    by_id: dict[str, dict] = {}
    reader = RrdReader(rrd)
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] != "view" or len(parts) < 2:
            continue
        v = by_id.setdefault(parts[1], {"entity_ranges": {}})
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if name_col in names:
            v["name"], v["class"] = rb.column(name_col)[0][0].as_py(), rb.column(class_col)[0][0].as_py()
        if query_col in names:
            v["query"] = set(rb.column(query_col)[0].as_py())
        if zoom_col in names:
            v["zoom"] = rb.column(zoom_col)[0][0].as_py()
        if axis_col in names:
            v["axis_x"] = _boundaries(pa_struct_as_ranges(rb.column(axis_col)))
        if ranges_col in names:
            ranges = _boundaries(rb.column(ranges_col))
            if len(parts) > 4 and parts[2:4] == ["ViewContents", "overrides"]:
                v["entity_ranges"]["/" + "/".join(parts[4:-1])] = ranges
            else:
                v["ranges"] = ranges
    return {v.get("name", k): v for k, v in by_id.items()}


def blueprint_timeline(rrd: Path) -> str | None:
    """The time panel's timeline in the saved blueprint, by the TimePanelBlueprint public descriptor."""
    import rerun.blueprint as rrb
    from rerun.chunk import RrdReader

    col = rrb.archetypes.TimePanelBlueprint.descriptor_timeline().component
    reader = RrdReader(rrd)
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = chunk.to_record_batch()
        if col in rb.schema.names:
            return rb.column(col)[0][0].as_py()
    return None


def pa_struct_as_ranges(column):
    """A TimeAxis view_range column (list of {start, end}) as VisibleTimeRanges-shaped rows."""
    import pyarrow as pa

    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    spans = column.flatten()
    rows = pa.StructArray.from_arrays([pa.array(["axis"] * len(spans)), spans], names=["timeline", "range"])
    return pa.ListArray.from_arrays(column.offsets, rows)
