"""Dead reckoning: the glider's velocity through water from its compass and speed, integrated.

Velocity east/north = speed x (sin h, cos h) with h the TRUE heading, h = m_heading - m_gps_mag_var
(SLOCUM.md section 4). m_gps_mag_var is logged only at the surface: it is carried forward, and
back to the records before its first value; where it was never logged, h = m_heading +
`declination_deg` (declination positive east, i.e. mag_var = -declination). Every sensor is carried
forward over the records that did not update it.

Integration, only over underwater records (the glider does not swim at the surface), by one of two
rectangle rules (`moving_steps`): "forward" (the default: the firmware's, measured on real osu684
files, see `gliderlog.nav.glider`, and the simulator's) -- the velocity of record i acts over
(t_i, t_{i+1}]; or "backward" -- over (t_{i-1}, t_i], `displacement_i = sum_{k<=i} v_k (t_k - t_{k-1})`. Cumulative sums make every restart a difference of two entries.
"""

from __future__ import annotations

import math

import numpy as np

from gliderlog.nav.arrays import ffill, ffill_bfill

__all__ = [
    "magnetic_variation_rad",
    "true_heading_rad",
    "speed_from_m_speed",
    "speed_from_pitch",
    "water_velocity_mps",
    "moving_steps",
    "dive_step_bounds",
    "cumulative_displacement_m",
    "underwater_time_s",
]


def magnetic_variation_rad(mag_var_rad, n: int, declination_deg=0.0) -> np.ndarray:
    """m_gps_mag_var (radians, logged at the surface) per record of n, carried both ways; where a
    deployment never logs it, the declination (degrees, positive east: mag_var = -declination;
    one, or one per record)."""
    mv = np.full(n, np.nan) if mag_var_rad is None else ffill_bfill(mag_var_rad)
    return np.where(np.isfinite(mv), mv, -np.radians(declination_deg))


def true_heading_rad(m_heading_rad, mag_var_rad=None, declination_deg=0.0) -> np.ndarray:
    """True heading (radians) per record from the magnetic m_heading and m_gps_mag_var."""
    h = ffill(m_heading_rad)
    return h - magnetic_variation_rad(mag_var_rad, len(h), declination_deg)


def speed_from_m_speed(m_speed_mps) -> np.ndarray:
    """Horizontal speed through water (m/s) from m_speed, carried forward; negative values (logged
    now and then by real gliders) count as 0."""
    s = ffill(m_speed_mps)
    return np.where(np.isfinite(s), np.maximum(s, 0.0), np.nan)


def speed_from_pitch(time_s, depth_m, pitch_rad, *, angle_of_attack_deg: float = 0.0,
                     min_pitch_deg: float = 5.0, max_speed_mps: float = 1.0) -> np.ndarray:
    """Horizontal speed through water (m/s) from the vertical speed and the glide angle:
    |dz/dt| / tan(|pitch| + angle_of_attack) (the glide path is steeper than the body by the angle
    of attack). Depth rate: central differences of the depth interpolated linearly in time between
    its logged values (decimated files log it on a record in three: carried forward instead, the
    whole descent between two values fell into the records next to the second, and a rectangle
    rule then weighted it by their steps, not by the time it took). The pitch of a record
    is the last one logged in its direction of travel (nose down while the depth grows, up while it
    shrinks): decimated files log pitch once in a few minutes, and a climb's pitch carried into the
    next descent (typically 25 deg against 16 deg) makes that descent's speed wrong by half.
    Records pitched less than `min_pitch_deg` (inflections, surface) get 0; results are capped at
    `max_speed_mps`. Without any logged depth or pitch the speed is unknown (NaN), not 0."""
    t = np.asarray(time_s, "float64")
    d = np.asarray(depth_m, "float64")
    ok = np.isfinite(d)
    if len(t) < 2 or not ok.any():
        return np.full(len(t), np.nan)
    z = np.interp(t, t[ok], d[ok])  # held at the first and last logged value beyond them
    w = np.gradient(z, t)
    raw = np.asarray(pitch_rad, "float64")
    down = ffill_bfill(np.where(raw < 0, raw, np.nan))
    up = ffill_bfill(np.where(raw > 0, raw, np.nan))
    p = np.abs(np.where(w >= 0, down, up))
    p = np.where(np.isfinite(p), p, np.abs(ffill_bfill(raw)))  # one direction never logged
    glide = p + math.radians(angle_of_attack_deg)
    with np.errstate(all="ignore"):
        u = np.abs(w) / np.tan(glide)
    u = np.where((p >= math.radians(min_pitch_deg)) & np.isfinite(u), u, 0.0)
    return np.where(np.isfinite(p), np.minimum(u, max_speed_mps), np.nan)


def water_velocity_mps(speed_mps, heading_true_rad) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) velocity through water, m/s; 0 where speed or heading is unknown."""
    ve = speed_mps * np.sin(heading_true_rad)
    vn = speed_mps * np.cos(heading_true_rad)
    return np.nan_to_num(ve), np.nan_to_num(vn)


def moving_steps(underwater, ve_mps, vn_mps, step: str = "backward"):
    """(moving, ve, vn) per record for the step (t_{i-1}, t_i] that ends at it: with "backward"
    the record's own values, with "forward" the previous record's (so that the cumulative sums of
    `cumulative_displacement_m` serve both rules). `moving`: the glider swims during that step."""
    under = np.asarray(underwater, bool)
    if step == "backward":
        return under, ve_mps, vn_mps
    if step != "forward":
        raise ValueError(f"step must be 'backward' or 'forward', not {step!r}")
    shift = lambda x, fill: np.concatenate([[fill], np.asarray(x)[:-1]]) if len(x) else np.asarray(x)  # noqa: E731
    return shift(under, False).astype(bool), shift(ve_mps, 0.0), shift(vn_mps, 0.0)


def dive_step_bounds(i_start, i_end, n: int, step: str = "forward") -> tuple[np.ndarray, np.ndarray]:
    """Per dive (its first and last underwater record): the records (left, came_up) whose times
    bound its moving steps, (t[left], t[came_up]]: (i_start - 1, i_end) with the backward step,
    (i_start, i_end + 1) with the forward one (the step into the first underwater record is still
    surface drift; the last underwater record's velocity holds until the first surface record).
    Differences of the cumulative sums at these records are the dive's."""
    shift = 1 if step == "forward" else 0
    top = max(n - 1, 0)
    return (np.clip(np.asarray(i_start, np.int64) - 1 + shift, 0, top),
            np.clip(np.asarray(i_end, np.int64) + shift, 0, top))


def cumulative_displacement_m(time_s, ve_mps, vn_mps, moving) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative (east_m, north_m): sum over steps (t_{i-1}, t_i] where `moving` of v_i dt_i."""
    t = np.asarray(time_s, "float64")
    dt = np.diff(t, prepend=t[:1]) if len(t) else t
    w = np.where(moving, dt, 0.0)
    return np.cumsum(ve_mps * w), np.cumsum(vn_mps * w)


def underwater_time_s(time_s, moving) -> np.ndarray:
    """Cumulative time (s) of the moving steps: a current c moves the glider c x a difference."""
    t = np.asarray(time_s, "float64")
    dt = np.diff(t, prepend=t[:1]) if len(t) else t
    return np.cumsum(np.where(moving, dt, 0.0))
