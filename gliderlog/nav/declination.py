"""The magnetic declination for logs that never carry m_gps_mag_var.

m_heading is magnetic; the glider logs the GPS's magnetic variation only at the surface, and
decimated or exported files often leave it out altogether. Taken as 0, every heading is off by
the declination: 5.3 deg west on the West Florida Shelf in 2019 (usf-sam, usf-bass), 12.7 deg east
off Monterey in 2025. The International Geomagnetic Reference Field (IGRF-14, through `ppigrf`)
gives it at the deployment's first valid fix and first record's date, to a fraction of a degree
away from magnetic anomalies.
"""

from __future__ import annotations

import datetime as _dt
import math

__all__ = ["IGRF", "declination_deg"]

IGRF = "igrf"  # the pipeline's setting for "from the IGRF"
# the coefficient file's span (ppigrf's IGRF14.shc): a date outside it is taken at its nearer end
_FIRST, _LAST = _dt.datetime(1900, 1, 1), _dt.datetime(2030, 1, 1)


def declination_deg(setting, origin: tuple[float, float] | None, time_s: float | None) -> tuple[float, str]:
    """(declination in degrees, east positive; where it comes from) for records without
    m_gps_mag_var: `setting` when it is a number, else the IGRF's at `origin` (lat, lon in
    degrees: the first valid fix) on the date of `time_s` (Unix seconds); 0 without a fix."""
    if setting != IGRF:
        return float(setting), "[navigation] declination_deg"
    if origin is None or time_s is None or not math.isfinite(time_s):
        return 0.0, "no valid fix to place the IGRF at"
    import ppigrf

    when = _dt.datetime.fromtimestamp(time_s, _dt.timezone.utc).replace(tzinfo=None)
    at = min(max(when, _FIRST), _LAST)
    lat, lon = origin
    be, bn, _ = ppigrf.igrf(lon, lat, 0.0, at)
    dec = math.degrees(math.atan2(float(be.ravel()[0]), float(bn.ravel()[0])))
    span = "" if at == when else f", the model's {'first' if at == _FIRST else 'last'} date"
    return dec, f"IGRF-14 at the first fix, {at:%Y-%m-%d}{span}"
