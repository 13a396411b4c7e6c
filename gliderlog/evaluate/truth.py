"""Navigation against a simulated mission's truth: the one definition of the accuracy figures.

`benchmarks/accuracy.py` and `gliderlog evaluate` (on a folder written by `gliderlog simulate`)
both score with these functions, so the README's two accuracy tables measure the same thing:
position error of underwater records against the truth position at the same time, and per-dive
current error against the time-mean current the glider felt in the truth dive holding the
estimate's mid-time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from gliderlog.nav.geodesy import geodetic_to_enu_m

__all__ = ["Truth", "horizontal_error_m", "current_error", "truth_positions", "truth_errors", "find_truth",
           "read_truth"]

TRUTH_FILES = ("truth.parquet", "truth_currents.parquet")
# a record and its truth row carry the same clock; float64 seconds against datetime64[ns] rounds
# by far less than this, and the simulator's records are >= 1 s apart
MATCH_TOLERANCE_S = 1e-3


@dataclass
class Truth:
    positions: pd.DataFrame  # truth.parquet: one row per flight record (time, lat, lon, ...)
    currents: pd.DataFrame  # truth_currents.parquet: one row per dive (t_start, t_end, u_mps, v_mps)
    folder: Path | None = None


def horizontal_error_m(lat, lon, lat_true, lon_true) -> np.ndarray:
    """Horizontal distance (m) of each point from its true position (degrees in)."""
    e, n = geodetic_to_enu_m(lat, lon, lat_true, lon_true)
    return np.hypot(e, n)


def current_error(currents: pd.DataFrame, truth: pd.DataFrame, u_col: str, v_col: str) -> np.ndarray:
    """Vector error (m/s) per estimated dive, matched to the truth dive containing its mid-time.
    An empty column name stands for a zero estimate (raw dead reckoning's "no current")."""
    t_mid = currents["time_uv"].to_numpy()
    idx = np.searchsorted(truth["t_start"].to_numpy(), t_mid, side="right") - 1
    ok = (idx >= 0) & (t_mid <= truth["t_end"].to_numpy()[np.clip(idx, 0, None)])
    u = currents[u_col].to_numpy(float)[ok] if u_col else np.zeros(ok.sum())
    v = currents[v_col].to_numpy(float)[ok] if v_col else np.zeros(ok.sum())
    du = u - truth["u_mps"].to_numpy()[idx[ok]]
    dv = v - truth["v_mps"].to_numpy()[idx[ok]]
    err = np.hypot(du, dv)
    return err[np.isfinite(err)]


def truth_positions(truth: pd.DataFrame, time_s) -> tuple[np.ndarray, np.ndarray]:
    """Truth (lat, lon) at each record time; NaN where no truth row has that time (a record the
    files gained or lost: ingest drops repeated clocks). Nearest row, so that the float seconds of
    a decoded record and the truth's nanoseconds may differ by rounding."""
    t_true = truth["time"].astype("int64").to_numpy() / 1e9
    t = np.asarray(time_s, "float64")
    lat, lon = np.full(len(t), np.nan), np.full(len(t), np.nan)
    if len(t_true) == 0:
        return lat, lon
    lo = np.clip(np.searchsorted(t_true, t) - 1, 0, len(t_true) - 1)  # the row at or before...
    hi = np.minimum(lo + 1, len(t_true) - 1)  # ...and the one after: the nearer of the two
    j = np.where(np.abs(t_true[lo] - t) <= np.abs(t_true[hi] - t), lo, hi)
    ok = np.abs(t_true[j] - t) <= MATCH_TOLERANCE_S
    lat[ok], lon[ok] = truth["lat"].to_numpy()[j[ok]], truth["lon"].to_numpy()[j[ok]]
    return lat, lon


def truth_errors(result, time_s, truth: Truth) -> dict[str, np.ndarray]:
    """A navigation result against the truth: `pos_m`, the horizontal error of every underwater
    record that has a truth row, and `current_mps`, the vector current error of every dive."""
    traj = result.trajectory
    lat_t, lon_t = truth_positions(truth.positions, time_s)
    under = (traj["phase"] == "underwater").to_numpy() & np.isfinite(lat_t)
    pos = horizontal_error_m(traj["lat"].to_numpy()[under], traj["lon"].to_numpy()[under], lat_t[under], lon_t[under])
    return {"pos_m": pos, "current_mps": current_error(result.currents, truth.currents, "u_mps", "v_mps")}


def read_truth(folder: Path) -> Truth:
    positions, currents = (pd.read_parquet(folder / name) for name in TRUTH_FILES)
    return Truth(positions, currents, folder)


def find_truth(sources: list[Path]) -> Path | None:
    """The simulated mission's folder the logs came from: `gliderlog simulate` writes OUT/<format>/
    <segment>.<ext> beside OUT/truth.parquet, so the logs' folder or its parent. None unless every
    log leads to the same one (logs of several missions, or real ones, have no single truth)."""
    found = set()
    for src in sources:
        hit = next((d for d in (src.parent, src.parent.parent) if all((d / n).is_file() for n in TRUTH_FILES)), None)
        if hit is None:
            return None
        found.add(hit.resolve())
    return found.pop() if len(found) == 1 else None
