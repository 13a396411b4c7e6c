"""The pipeline file's values checked against the default pipeline's, before any log is read.

Each value must have its default's type (a number where the default is a number, an integer where
it is an integer, true/false, text, a list of names) and lie in its key's range: most numbers are
finite and not negative, some must be positive or bounded (`BOUNDS`). Where a value was wrong a run
had decoded every log and then failed as an internal error, or run silently with nonsense (a
negative `max_speed_mps` rejected every fix; `use_x_dr_state = "no"` meant yes), or allocated
without limit (`qc_neighbours = 1e9`, `smoother_knot_s = 0.001`).
"""

from __future__ import annotations

import math

__all__ = ["BOUNDS", "check_values"]

# (section, key) -> (low, high, low open): the value must lie in [low, high], (low, high] if open.
# Keys not named here take numbers >= 0.
_POSITIVE = (0.0, math.inf, True)
BOUNDS = {
    ("ingest", "deployment_gap_days"): _POSITIVE,
    **{("navigation", k): _POSITIVE for k in (
        "accuracy_max_m", "hdop_max", "max_speed_mps", "uere_m", "min_surface_s", "fit_window_s",
        "smoother_current_change_mps", "smoother_current_curvature_mps", "smoother_current_sigma_mps",
        "smoother_unmeasured_current_sigma_mps", "smoother_drift_sigma_mps", "smoother_drift_change_mps", "smoother_drift_rate_mps2",
        "smoother_fix_sigma_m", "smoother_first_fix_sigma_m", "smoother_dr_sigma_frac",
        "smoother_bias_sigma_deg", "smoother_deviation_sigma_deg", "smoother_speed_sigma")},
    ("navigation", "qc_neighbours"): (1, 50, False),
    ("navigation", "min_fit_fixes"): (1, 1000, False),
    ("navigation", "angle_of_attack_deg"): (-45.0, 45.0, False),
    ("navigation", "min_pitch_deg"): (0.0, 90.0, False),
    ("navigation", "max_unknown_dr_fraction"): (0.0, 1.0, False),
    ("navigation", "smoother_deviation_max_r2"): (0.0, 1.0, False),
    ("navigation", "declination_deg"): (-180.0, 180.0, False),
    # the knots and pieces are per this many seconds of a deployment: a minute at least
    ("navigation", "smoother_knot_s"): (60.0, math.inf, False),
    ("navigation", "smoother_drift_piece_s"): (60.0, math.inf, False),
    ("export", "profile_min_points"): (1, 1_000_000, False),
    ("export", "profile_min_rate_mps"): _POSITIVE,
    ("export", "profile_max_gap_s"): _POSITIVE,
}
# keys whose default is text but which may be a number instead
_TEXT_OR_NUMBER = {("navigation", "declination_deg")}


def _kind(v) -> str:
    if isinstance(v, bool):
        return "true or false"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a number"
    if isinstance(v, str):
        return "text"
    if isinstance(v, list):
        return "a list"
    return type(v).__name__


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def check_values(given: dict, default: dict) -> list[str]:
    """What is wrong with the values of `given` (sections already known), as "[section] key: why"."""
    problems = []
    for section, values in given.items():
        for key, v in values.items():
            d = default[section][key]
            where = f"[{section}] {key} = {v!r}"
            if isinstance(d, bool):
                if not isinstance(v, bool):
                    problems.append(f"{where}: must be true or false, not {_kind(v)}")
                continue
            if isinstance(d, list):
                if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v):
                    problems.append(f"{where}: must be a list of names")
                elif len(set(v)) != len(v):
                    problems.append(f"{where}: names a sensor twice")
                continue
            if isinstance(d, str) and not (_number(v) and (section, key) in _TEXT_OR_NUMBER):
                if not isinstance(v, str):
                    problems.append(f"{where}: must be text, not {_kind(v)}")
                continue
            if isinstance(d, int) and not isinstance(v, int) or isinstance(v, bool) or not _number(v):
                problems.append(f"{where}: must be {_kind(d)}, not {_kind(v)}")
                continue
            low, high, open_low = BOUNDS.get((section, key), (0.0, math.inf, False))
            if not math.isfinite(v) or v < low or v > high or (open_low and v == low):
                rng = f"{'above' if open_low else 'at least'} {low:g}" + (f" and at most {high:g}" if high < math.inf else "")
                problems.append(f"{where}: must be a finite number {rng}")
    return problems
