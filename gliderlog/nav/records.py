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
    times = [np.asarray(p[1], dtype="float64") for p in parts]
    all_sensors = sorted({k for p in parts for k in p[2]})
    time_s = np.concatenate(times) if times else np.zeros(0)
    segment = np.concatenate([np.full(len(t), i, dtype=np.int32) for i, t in enumerate(times)]) if times else np.zeros(0, np.int32)
    sensors = {}
    for k in all_sensors:  # one float64 conversion per column, after joining the parts
        pieces = [_not_updated_as_nan(p[2][k]) if k in p[2] else np.full(len(t), np.nan, dtype="float32")
                  for p, t in zip(parts, times)]
        sensors[k] = np.concatenate(pieces).astype("float64", copy=False)
    finite = np.isfinite(time_s)
    running_max = np.maximum.accumulate(np.where(finite, time_s, -np.inf)) if len(time_s) else time_s
    keep = finite & (time_s >= running_max) & np.r_[True, time_s[1:] > running_max[:-1]] if len(time_s) else finite
    sensors = {k: v[keep] for k, v in sensors.items()}
    return FlightRecords(time_s[keep], segment[keep], names, sensors, drop_impossible(sensors))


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
