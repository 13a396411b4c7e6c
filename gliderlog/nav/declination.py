"""The magnetic declination for logs that never carry m_gps_mag_var.

m_heading is magnetic; the glider logs the GPS's magnetic variation only at the surface, and
decimated or exported files often leave it out altogether. Taken as 0, every heading is off by
the declination: 7.2 deg west off Cape Canaveral in 2019 (usf-sam; usf-bass 6.9 in 2016), 12.7 deg east
off Monterey in 2025. The International Geomagnetic Reference Field (IGRF-14, through `ppigrf`)
gives it at each valid fix on the deployment's first date (the field drifts ~0.1 deg a year),
interpolated in time between fixes, so that a long transect follows the declination's change.
"""

from __future__ import annotations

import datetime as _dt
import math

import numpy as np

__all__ = ["IGRF", "declination_deg"]

IGRF = "igrf"  # the pipeline's setting for "from the IGRF"
# the coefficient file's span (ppigrf's IGRF14.shc): a date outside it is taken at its nearer end
_FIRST, _LAST = _dt.datetime(1900, 1, 1), _dt.datetime(2030, 1, 1)


def declination_deg(setting, time_s, fix_time_s, fix_lat_deg, fix_lon_deg) -> tuple[np.ndarray, str]:
    """Per record (time_s, Unix seconds), the declination in degrees (east positive) for records
    without m_gps_mag_var, and where it comes from: `setting` when it is a number; else the
    IGRF's at the valid fixes (time, lat, lon), interpolated in time (held beyond the first and
    last); 0 without a fix. The text starts with the value (or the fixes' range)."""
    t = np.asarray(time_s, "float64")
    if setting != IGRF:
        return np.full(len(t), float(setting)), f"{float(setting):+.1f} deg, [navigation] declination_deg"
    ft = np.asarray(fix_time_s, "float64")
    if not len(ft) or not len(t):
        return np.zeros(len(t)), "+0.0 deg: no valid fix to place the IGRF at"
    import ppigrf

    when = _dt.datetime.fromtimestamp(float(t[0]), _dt.timezone.utc).replace(tzinfo=None)
    at = min(max(when, _FIRST), _LAST)
    be, bn, _ = ppigrf.igrf(np.asarray(fix_lon_deg, "float64"), np.asarray(fix_lat_deg, "float64"), 0.0, at)
    dec = np.nan_to_num(np.degrees(np.arctan2(np.ravel(be), np.ravel(bn))))  # no NaN from a field the model lacks
    order = np.argsort(ft, kind="stable")
    per_record = np.interp(t, ft[order], dec[order])
    lo, hi = float(dec.min()), float(dec.max())
    where = f"{lo:+.1f} deg" if math.isclose(lo, hi, abs_tol=0.05) else f"{lo:+.1f} to {hi:+.1f} deg"
    span = "" if at == when else f", the model's {'first' if at == _FIRST else 'last'} date"
    return per_record, f"{where}, IGRF-14 at the valid fixes, {at:%Y-%m-%d}{span}"
