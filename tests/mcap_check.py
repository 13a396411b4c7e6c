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
