"""One deployment's flight records, the input of every navigation function.

Navigation needs the flight computer's records in time order with the sensors of SLOCUM.md §4.
They come from several raw files per segment (full-resolution .dbd, decimated .sbd, their LZ4
forms, DBA or CSV renderings of the same data); `FlightRecords` is the one shape they are brought
to, so navigation never sees where they came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gliderlog.nav.arrays import NOT_UPDATED_INTS

# Readings no Slocum glider can log, whatever its mission: damage (bit flips, garbled DBA numbers).
# They are set to NaN (not updated) before navigation and counted in the report; GPS positions have
# their own quality control with a reason per fix (nav/fixes.py).
PHYSICAL_LIMITS = {  # sensor: (lowest, highest) in its logged units
    "m_depth": (-10.0, 1500.0),  # m; rated to 1000 m, pressure noise reads a few metres above the surface
    "m_speed": (-3.0, 3.0),  # m/s through water (~0.3); slightly negative values do occur
    "m_avg_speed": (-3.0, 3.0),
    "m_depth_rate": (-5.0, 5.0),  # m/s
    "m_pitch": (-math.pi / 2, math.pi / 2),  # rad
    "m_roll": (-math.pi, math.pi),
    "m_heading": (-2 * math.pi, 2 * math.pi),  # rad, logged 0..2pi
    "m_gps_mag_var": (-math.pi / 2, math.pi / 2),
}


@dataclass
class FlightRecords:
    """Flight records of one deployment, strictly increasing in time.

    sensors: Slocum sensor name -> float64 array (NaN where the record did not update it), in
    the units the glider logs them: `m_gps_lat/lon`, `m_lat/lon` NMEA, angles in radians,
    `m_water_vx/vy` in magnetic axes. Inputs that carry a fix accuracy in metres add
    `gps_accuracy_m`. segment: index into `segment_names` per record.
    """

    time_s: np.ndarray
    segment: np.ndarray
    segment_names: list[str]
    sensors: dict[str, np.ndarray] = field(default_factory=dict)
    impossible: dict[str, int] = field(default_factory=dict)  # sensor -> readings outside PHYSICAL_LIMITS, dropped

    def __post_init__(self) -> None:
        n = len(self.time_s)
        bad = [k for k, v in self.sensors.items() if len(v) != n]
        if bad or len(self.segment) != n:
            raise ValueError(f"columns not aligned with time ({n} records): {bad or ['segment']}")

    def __len__(self) -> int:
        return len(self.time_s)

    def get(self, name: str) -> np.ndarray:
        """A sensor, or all-NaN when the deployment never logged it."""
        col = self.sensors.get(name)
        return np.full(len(self.time_s), np.nan) if col is None else col

    def has(self, name: str) -> bool:
        col = self.sensors.get(name)
        return col is not None and bool(np.isfinite(col).any())


def concat_segments(parts: list[tuple[str, np.ndarray, dict[str, np.ndarray]]]) -> FlightRecords:
    """Join per-segment (name, time_s, sensors) in the order given; drop records whose time does
    not increase (a repeated or backwards clock) so that time is strictly increasing."""
    names = [p[0] for p in parts]
    lengths = [len(p[1]) for p in parts]
    bounds = np.r_[0, np.cumsum(lengths, dtype=np.int64)]
    n = int(bounds[-1])
    time_s = np.empty(n)
    for p, a, b in zip(parts, bounds[:-1], bounds[1:]):
        time_s[a:b] = p[1]
    segment = np.repeat(np.arange(len(parts), dtype=np.int32), lengths)
    finite = np.isfinite(time_s)
    running_max = np.maximum.accumulate(np.where(finite, time_s, -np.inf)) if n else time_s
    keep = finite & (time_s >= running_max) & np.r_[True, time_s[1:] > running_max[:-1]] if n else finite
    kept = None if keep.all() else np.flatnonzero(keep)  # the usual case keeps every record: no copies
    sensors = {}
    for k in sorted({k for p in parts for k in p[2]}):
        col = np.full(n, np.nan)  # each column filled in place, in float64, one part at a time
        for p, a, b in zip(parts, bounds[:-1], bounds[1:]):
            if k in p[2]:
                col[a:b] = _not_updated_as_nan(p[2][k])
        sensors[k] = col if kept is None else col[kept]
    if kept is not None:
        time_s, segment = time_s[kept], segment[kept]
    return FlightRecords(time_s, segment, names, sensors, drop_impossible(sensors))


def _not_updated_as_nan(values: np.ndarray) -> np.ndarray:
    """xarray-dbd's not-updated marks in integer sensors (-127, -32768) as NaN, here once, so no
    navigation function has to know them."""
    values = np.asarray(values)
    if values.dtype.kind not in "iu":
        return values
    out = values.astype("float64")
    out[np.isin(values, NOT_UPDATED_INTS)] = np.nan
    return out


def drop_impossible(sensors: dict[str, np.ndarray]) -> dict[str, int]:
    """Set readings outside PHYSICAL_LIMITS to NaN, in place; the count per sensor that had any."""
    counts = {}
    for name, (lo, hi) in PHYSICAL_LIMITS.items():
        col = sensors.get(name)
        if col is None:
            continue
        bad = (col < lo) | (col > hi)  # NaN compares false: not updated stays not updated
        if bad.any():
            col[bad] = np.nan
            counts[name] = int(bad.sum())
    return counts
