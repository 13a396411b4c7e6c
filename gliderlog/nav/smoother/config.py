"""The smoother's priors and settings, apart from the code that uses them: NavParams builds one
from its smoother_* fields, the problem's rows and the noise search read it."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SmootherConfig"]


@dataclass(frozen=True)
class SmootherConfig:
    """The smoother's priors and settings (NavParams' smoother_* fields, units in the names)."""

    knot_s: float = 3600.0
    tide_sigma_mps: float = 0.3  # prior on each tidal harmonic's amplitude (cos and sin, per axis)
    current_change_mps: float = 0.03  # random walk of the current per sqrt(hour)
    current_curvature_mps: float = 0.01  # its second difference per hour squared (an M2 tide of 4 cm/s: 1 cm/s)
    current_sigma_mps: float = 10.0  # zero-mean prior on the current: only keeps empty knots defined
    # the same where no dive measures the current (a log of its first dive, a glider without a
    # compass): nothing to bias, so it is what pos_err_m takes instead of metres per second; the
    # open ocean's depth-averaged currents, ~0.1 m/s typical, boundary currents up to 1
    unmeasured_current_sigma_mps: float = 0.3
    drift_sigma_mps: float = 10.0  # likewise for the drift (its random walk does the work)
    drift_change_mps: float = 0.3  # random walk of the surface drift between surfacings
    # the drift's change within a surfacing (m/s per s): a tide turning the surface current over a
    # surfacing of hours (a 20 cm/s M2 turns at up to 3e-5); 2 m at the end of a 10-minute one
    drift_rate_mps2: float = 1e-5
    # a surfacing drifting longer than this drifts in pieces no longer than it (`pieces`): one
    # bend follows an hour of a tide's turn to decimetres, three hours to a metre or two, not a half day
    drift_piece_s: float = 3600.0
    fix_sigma_m: float = 15.0
    first_fix_sigma_m: float = 60.0
    dr_sigma_frac: float = 0.005  # of the distance through water, per dive
    bias_sigma_deg: float = 5.0
    deviation_sigma_deg: float = 2.0
    deviation_max_r2: float = 0.5  # |mean exp(2ih)| above this: no deviation estimated
    speed_sigma: float = 0.1
    # surfacings further apart tie nothing, not a dive's DR nor the drift's change: a gap in the
    # records (a clock jump mid-file) whose knots the normal matrix's band would otherwise span
    max_tie_s: float = 5 * 86400.0
    max_iter: int = 30
    noise_passes: int = 2  # re-solves with the current's and DR's noise scaled by their marginal likelihood
    noise_scale_min: float = 1.0  # the priors are the least noise believed in
    noise_scale_max: float = 16.0  # DR missing 8 % of its distance is a failed dive, not noise
