"""One deployment's flight records, the input of every navigation function.

Navigation needs the flight computer's records in time order with the sensors of SLOCUM.md §4.
They come from several raw files per segment (full-resolution .dbd, decimated .sbd, their LZ4
forms, DBA or CSV renderings of the same data); `FlightRecords` is the one shape they are brought
to, so navigation never sees where they came from.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection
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
    # records dropped as their clock did not advance: how many, the largest step back (s), per segment name
    clock_dropped: dict[str, int] = field(default_factory=dict)
    clock_back_s: float = 0.0
    # per segment, the sensors its log lists, updated in it or not (None: not known, as if every one
    # did): a sensor logged on change holds through a segment that lists it, not one that does not
    segment_sensors: tuple[frozenset[str], ...] | None = None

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

    def carried(self, name: str) -> np.ndarray:
        """Per record, whether its segment's log lists the sensor (updated in it or not)."""
        if self.segment_sensors is None:
            return np.ones(len(self.time_s), bool)
        return np.array([name in s for s in self.segment_sensors], bool)[self.segment]


def concat_segments(parts: list[tuple[str, np.ndarray, dict[str, np.ndarray]]]) -> FlightRecords:
    """Join per-segment (name, time_s, sensors) in the order given (`join_segments`)."""
    return join_segments([p[0] for p in parts], [p[1] for p in parts], lambda i: parts[i][2])


def join_segments(names: list[str], times: list[np.ndarray], read: Callable[[int], dict[str, np.ndarray]],
                  keep: Collection[str] | None = None, listed: list[frozenset[str]] | None = None) -> FlightRecords:
    """One deployment's records from its segments' times (in the order given) and `read(i)`:
    segment i's sensors, aligned with times[i], asked for once each, in order, so that only one
    segment's values are held besides the joined float64 columns. Records whose time does not
    increase (a repeated or backwards clock) are dropped so that time is strictly increasing.
    Only the sensors in `keep` (all by default) are kept; the readings outside PHYSICAL_LIMITS of
    every sensor read are counted, kept or not, so the report does not depend on what is kept.
    `listed`: per segment, the sensors its log lists (updated in it or not); with the sensors read,
    what `FlightRecords.carried` answers from."""
    lengths = [len(t) for t in times]
    bounds = np.r_[0, np.cumsum(lengths, dtype=np.int64)]
    n = int(bounds[-1])
    time_s = np.empty(n)
    for t, a, b in zip(times, bounds[:-1], bounds[1:]):
        time_s[a:b] = t
    segment = np.repeat(np.arange(len(names), dtype=np.int32), lengths)
    finite = np.isfinite(time_s)
    running_max = np.maximum.accumulate(np.where(finite, time_s, -np.inf)) if n else time_s
    kept = finite & (time_s >= running_max) & np.r_[True, time_s[1:] > running_max[:-1]] if n else finite
    clock_dropped, clock_back_s = {}, 0.0
    if not kept.all():  # the usual case keeps every record: nothing is taken apart
        back = finite & ~kept
        if back.any():
            clock_back_s = float(np.max(np.maximum(running_max, np.r_[-np.inf, running_max[:-1]])[back] - time_s[back]))
            per = np.bincount(segment[back], minlength=len(names))
            clock_dropped = {names[i]: int(per[i]) for i in np.flatnonzero(per)}
        time_s, segment = time_s[kept], segment[kept]
    out = np.r_[0, np.cumsum([np.count_nonzero(kept[a:b]) for a, b in zip(bounds[:-1], bounds[1:])],
                             dtype=np.int64)]
    sensors: dict[str, np.ndarray] = {}
    impossible: dict[str, int] = {}
    carried = []
    for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        rows = kept[a:b]
        part_sensors = read(i)
        carried.append(frozenset(part_sensors) | (listed[i] if listed is not None else frozenset()))
        for k, values in part_sensors.items():
            values = _not_updated_as_nan(values)
            values = values if rows.all() else values[rows]
            if keep is None or k in keep:
                col = sensors.get(k)
                if col is None:  # each column filled in place, in float64, one segment at a time
                    col = sensors[k] = np.full(len(time_s), np.nan)
                part = col[out[i]:out[i + 1]]
                part[:] = values
            elif k in PHYSICAL_LIMITS:
                part = np.array(values, "float64")  # counted only
            else:
                continue
            for name, count in drop_impossible({k: part}).items():
                impossible[name] = impossible.get(name, 0) + count
    return FlightRecords(time_s, segment, names, dict(sorted(sensors.items())),
                         {k: impossible[k] for k in PHYSICAL_LIMITS if k in impossible}, clock_dropped, clock_back_s,
                         tuple(carried))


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
