"""Where the glider was last seen and the water it last flew through, from a deployment's navigation
tables: the line `process` and `watch` print per deployment, what a pilot looks for first after
each surfacing's files come in; and what navigation had to assume (its report's warnings: no
declination logged, no heading...), printed under it so that it is seen, not only filed."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

__all__ = ["deployment_lines", "latest_line", "navigation_notes"]


def _deg(value: float, pos: str, neg: str) -> str:
    return f"{abs(value):.4f}°{pos if value >= 0 else neg}"


def deployment_lines(folder: Path) -> tuple[str | None, list[str]]:
    """The deployment's line (`latest_line`) and the notes printed under it: what navigation had
    to assume and what its export left undone, its report.json read once."""
    from gliderlog.export.base import export_notes

    try:
        report = json.loads((folder / "report.json").read_text())
    except (OSError, ValueError):
        report = {}
    report = report if isinstance(report, dict) else {}
    nav = report.get("navigation") if isinstance(report.get("navigation"), dict) else {}
    return latest_line(folder, nav.get("method")), [*navigation_notes(nav), *export_notes(report)]


def latest_line(folder: Path, method: str | None = None) -> str | None:
    """'last fix <UTC> at <lat> <lon>; dive <n>: current <speed> ± <err> m/s toward <deg>°' (the
    latest valid fix; the latest dive with a current) for the deployment in `folder`, each part only
    where its table has one (None: neither); `method` the navigation method that made them."""
    nav = folder / "navigation"
    parts = []
    try:
        fixes = pq.read_table(nav / "fixes.parquet", columns=["time", "lat", "lon", "valid"])
        fixes = fixes.filter(pc.fill_null(fixes["valid"], False))
        if fixes.num_rows:
            at = int(np.argmax(fixes["time"].cast("int64").to_numpy()))
            last = fixes.slice(at, 1).to_pylist()[0]
            parts.append(f"last fix {last['time']:%Y-%m-%d %H:%M} UTC at {_deg(last['lat'], 'N', 'S')} "
                         f"{_deg(last['lon'], 'E', 'W')}")
        cur = pq.read_table(nav / "currents.parquet", columns=["dive", "u_mps", "v_mps", "err_mps"])
        u, v, err = (cur[c].to_numpy(zero_copy_only=False).astype(float) for c in ("u_mps", "v_mps", "err_mps"))
        dive = cur["dive"].to_numpy(zero_copy_only=False)
    except (OSError, ValueError, KeyError, pa.ArrowException):  # no navigation (its stage failed), not ours
        return None
    known = np.flatnonzero(np.isfinite(u) & np.isfinite(v))
    if len(known):
        k = known[-1]
        toward = math.degrees(math.atan2(u[k], v[k])) % 360.0
        sigma = f" ± {err[k]:.3f}" if np.isfinite(err[k]) else ""
        if sigma and method != "smoother":  # their err_mps is the fixes' share alone: read as a bound
            sigma += " (fixes' share)"
        parts.append(f"dive {dive[k]}: current {math.hypot(u[k], v[k]):.3f}{sigma} m/s toward {toward:03.0f}°")
    return "; ".join(parts) or None


def navigation_notes(nav: dict) -> list[str]:
    """The warnings of a report's navigation section (none where it has none)."""
    warnings = nav.get("warnings")
    return [str(w) for w in warnings] if isinstance(warnings, list) else []
