"""Leave-surfacing-out: which fixes to withhold in each rotation, the denied records, the scores.

From a full run, the *eligible* surfacings are those with at least one valid (QC-passed) fix,
numbered 0, 1, ... in time. Rotation r of K withholds eligible surfacings r, r+K, r+2K, ...: every
fix logged in them (valid or not) is blanked in the flight records, as if the GPS had failed
there, and each method is run again on the denied records. Scored are the withheld surfacings'
valid fixes except the first valid one of each surfacing: the first fix after a dive is often
stale (the receiver's last position before it), so it is not a trustworthy truth. A fix is scored
at the record where navigation places it (a fix logged seconds into the descent at the last
surface record, `dives.fix_nav_record`), so the track is compared with the fix where and when it
was taken.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gliderlog.evaluate.truth import horizontal_error_m
from gliderlog.nav.dives import Phases, fix_nav_record
from gliderlog.nav.records import FlightRecords

__all__ = ["GPS_SENSORS", "SIGMA_COLUMN", "Plan", "plan", "deny", "errors_at", "sigma_at", "metrics", "truth_metrics", "FIRST_FIX_RULE"]

# what a fix is made of in FlightRecords: withholding a surfacing blanks all of it at its fixes
GPS_SENSORS = ("m_gps_lat", "m_gps_lon", "m_gps_status", "m_gps_uncertainty", "gps_accuracy_m")
# a method that estimates its own uncertainty writes it in this trajectory column (1 sigma, metres)
SIGMA_COLUMN = "pos_err_m"
FIRST_FIX_RULE = "the first valid fix of each withheld surfacing is not scored (likely stale)"


@dataclass
class Plan:
    """Per row of the full run's fixes table: `record` (where it was logged), `nav_record` (where it
    is scored), `lat`/`lon` (degrees), `surfacing`, `valid`, `rotation` (-1: never withheld),
    `scored`. `eligible`: the eligible surfacings' ids in time order."""

    every: int
    record: np.ndarray
    nav_record: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    surfacing: np.ndarray
    valid: np.ndarray
    rotation: np.ndarray
    scored: np.ndarray
    eligible: np.ndarray

    def withheld(self, r: int) -> np.ndarray:
        """Rows of the fixes withheld in rotation r."""
        return np.flatnonzero(self.rotation == r)

    def scored_in(self, r: int) -> np.ndarray:
        """Rows of the fixes scored in rotation r."""
        return np.flatnonzero(self.scored & (self.rotation == r))

    def surfacings_in(self, r: int) -> list[int]:
        return self.eligible[r:: self.every].tolist()


def plan(records: FlightRecords, fixes: pd.DataFrame, phases: Phases | None, every: int) -> Plan:
    """The K = `every` rotations over a full run's fixes and phases (see module doc); a method that
    returns no phases has its fixes scored where they were logged."""
    if every < 2:
        raise ValueError(f"every must be at least 2 (1 would withhold every fix), not {every}")
    # the fixes table has one row per record where m_gps_lat or m_gps_lon was logged, in order
    # (nav/fixes.py): its record indices are recovered from the records, not from float times
    record = np.flatnonzero(np.isfinite(records.get("m_gps_lat")) | np.isfinite(records.get("m_gps_lon")))
    if len(record) != len(fixes):
        raise ValueError(f"the fixes table has {len(fixes)} rows for {len(record)} fix records")
    surfacing = fixes["surfacing"].to_numpy(np.int64)
    valid = fixes["valid"].to_numpy(bool)
    usable = valid & (surfacing >= 0)  # a fix no surfacing claims is not withheld with any
    eligible, first = np.unique(surfacing[usable], return_index=True)
    # rank of each surfacing among the eligible; one spare slot at the end stays -1, so that
    # rank[-1] (a fix of no surfacing) reads "not eligible" without a branch
    rank = np.full(int(surfacing.max(initial=-1)) + 2, -1, np.int64)
    rank[eligible] = np.arange(len(eligible))
    rank = rank[surfacing]
    rotation = np.where(rank >= 0, rank % every, -1)
    scored = usable.copy()
    scored[np.flatnonzero(usable)[first]] = False
    nav_record = record if phases is None else fix_nav_record(phases, record, surfacing)
    return Plan(every, record, nav_record, fixes["lat"].to_numpy(float),
                fixes["lon"].to_numpy(float), surfacing, valid, rotation, scored, eligible)


def deny(records: FlightRecords, fix_records: np.ndarray) -> FlightRecords:
    """The records with every GPS sensor blanked (NaN: not logged) at `fix_records`; the other
    sensors are shared, not copied."""
    sensors = dict(records.sensors)
    for name in GPS_SENSORS:
        if name in sensors:
            col = sensors[name].copy()
            col[fix_records] = np.nan
            sensors[name] = col
    return dataclasses.replace(records, sensors=sensors)


def errors_at(trajectory: pd.DataFrame, nav_record: np.ndarray, lat, lon) -> np.ndarray:
    """Distance (m) from the trajectory at each record to the fix (lat, lon); NaN where the
    trajectory has no position there."""
    t_lat = trajectory["lat"].to_numpy(float)[nav_record]
    t_lon = trajectory["lon"].to_numpy(float)[nav_record]
    err = np.full(len(nav_record), np.nan)
    ok = np.isfinite(t_lat) & np.isfinite(t_lon)
    if ok.any():
        err[ok] = horizontal_error_m(t_lat[ok], t_lon[ok], np.asarray(lat)[ok], np.asarray(lon)[ok])
    return err


def sigma_at(trajectory: pd.DataFrame, nav_record: np.ndarray) -> np.ndarray | None:
    """The method's own 1-sigma position error at each record, None when it gives none (no column,
    or NaN throughout: methods without a posterior write the column empty)."""
    if SIGMA_COLUMN not in trajectory.columns:
        return None
    sigma = trajectory[SIGMA_COLUMN].to_numpy(float)[nav_record]
    return sigma if np.isfinite(sigma).any() else None


def _num(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def metrics(err_m: np.ndarray, sigma_m: np.ndarray | None = None) -> dict:
    """RMS, median and p95 (m) of the errors with a position; with the method's 1-sigma, the share
    within 1 and 2 sigma (of the fixes that have one). `unpositioned`: scored fixes where the
    track had no position: they count against no figure, so they are reported beside them."""
    err_m = np.asarray(err_m, float)
    ok = np.isfinite(err_m)
    e = err_m[ok]
    out = {"n": int(ok.sum()), "unpositioned": int((~ok).sum()),
           "rms_m": None, "median_m": None, "p95_m": None, "within_1sigma": None, "within_2sigma": None, "n_sigma": 0}
    if len(e):
        out.update(rms_m=float(np.sqrt(np.mean(e ** 2))), median_m=float(np.median(e)), p95_m=float(np.percentile(e, 95)))
    if sigma_m is not None:
        s = np.asarray(sigma_m, float)[ok]
        has = np.isfinite(s)
        out["n_sigma"] = int(has.sum())
        if has.any():
            out["within_1sigma"] = float(np.mean(e[has] <= s[has]))
            out["within_2sigma"] = float(np.mean(e[has] <= 2 * s[has]))
    return out


def truth_metrics(pos_m: np.ndarray, current_mps: np.ndarray) -> dict:
    """Track RMS/p95/max (m) over underwater records and current RMS (cm/s) over dives: the figures
    of benchmarks/accuracy.py."""
    pos = pos_m[np.isfinite(pos_m)]
    cur = current_mps[np.isfinite(current_mps)]
    return {
        "records": int(len(pos)), "track_rms_m": _num(np.sqrt(np.mean(pos ** 2))) if len(pos) else None,
        "track_p95_m": _num(np.percentile(pos, 95)) if len(pos) else None,
        "track_max_m": _num(pos.max()) if len(pos) else None,
        "dives": int(len(cur)), "current_rms_cmps": _num(100 * np.sqrt(np.mean(cur ** 2))) if len(cur) else None,
    }
