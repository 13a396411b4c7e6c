"""What the current's depth structure leaves in a track navigated with depth-averaged currents.

The fixes give each dive's depth-mean current and nothing below the surface. A glider crossing a
current u(z) at vertical speed w is carried, from the surface to depth z, by
(1/w) integral_0^z u dz' rather than by the depth mean's share of it: the track's error from the
structure is a function of depth within each yo, zero at the surface and at the yo's bottom (where
the whole column has been crossed) and largest between. For a profile departing from its depth mean
by sigma RMS over a column of depth D (a linear shear: the simplest structure the fixes cannot see),
the error per axis at depth z is sqrt(12)/8 sigma (D / w) 4 h (1 - h), h = z / D: it grows with the
time a glider takes to cross the column, so a deep, slow or shallow-pitched glider errs more, a
shelf glider's many short yos hardly at all.

The simulator's currents (6-12 cm/s at the surface decaying to a third at depth, and a baroclinic
tide) left the smoother's underwater records in error by 0.0050-0.0062 D/w m RMS for D from 60 to
1,000 m and w from 0.10 to 0.21 m/s (2 seeds x 6 days each): the scaling holds, and it is what a
structure near 1 cm/s gives. The posterior of the rest (the current's change within a dive,
the surfacings' positions) is added to it, independent.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["depth_structure_sigma_m"]

# the peak of the error over a yo, per unit of sigma x (D / w): linear shear over the column
_PEAK = math.sqrt(12.0) / 8.0


def depth_structure_sigma_m(time_s, depth_m, dive, sigma_mps) -> np.ndarray:
    """Per record, the 1-sigma horizontal error (m, both axes) that a depth structure of sigma_mps
    RMS per axis (one for all dives, or one per dive id) leaves (module doc); 0 outside dives.
    dive: per record, its dive id 0.. (-1 at the surface), each dive's records consecutive. D is
    the dive's deepest record, w its vertical distance over its time (inflections and hovering
    count as time)."""
    t = np.asarray(time_s, "float64")
    dive = np.asarray(dive)
    out = np.zeros(len(t))
    in_dive = dive >= 0
    if not in_dive.any():
        return out
    sig = np.broadcast_to(np.asarray(sigma_mps, "float64"), (int(dive.max()) + 1,))
    z = np.where(in_dive, np.clip(np.nan_to_num(np.asarray(depth_m, "float64"), nan=0.0), 0.0, None), 0.0)
    # runs of one dive: each dive's records, then whatever follows it up to the next dive's
    first = np.flatnonzero(in_dive & np.r_[True, dive[1:] != dive[:-1]])
    deepest = np.maximum.reduceat(z, first)
    same = np.r_[False, (dive[1:] == dive[:-1]) & in_dive[1:]]
    climb = np.add.reduceat(np.where(same, np.abs(np.diff(z, prepend=0.0)), 0.0), first)
    took = np.add.reduceat(np.where(same, np.maximum(np.diff(t, prepend=t[0]), 0.0), 0.0), first)  # a clock jumping back takes none
    crossing_s = np.where(climb > 0, deepest * took / np.where(climb > 0, climb, 1.0), 0.0)  # D / w
    run = np.searchsorted(first, np.arange(len(t)), side="right") - 1
    k = np.flatnonzero(in_dive)
    deep = deepest[run[k]]
    h = np.where(deep > 0, z[k] / np.where(deep > 0, deep, 1.0), 0.0)
    out[k] = math.sqrt(2.0) * _PEAK * sig[dive[k]] * crossing_s[run[k]] * 4.0 * h * (1.0 - h)
    return out
