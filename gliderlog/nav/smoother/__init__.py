"""Navigation method `smoother`: the whole deployment estimated at once, glider errors included.

Unknowns (never per record: per-record dead reckoning is summed per dive first):

* per surfacing s: the position P_s (east, north, m, deployment frame) when the glider came up,
  its surface drift d_s (m/s) then and the drift's change over the surfacing (the bend q_s), so the
  surface track is P_s + d_s (t - ta_s) + q_s ((t - ta_s) / tau_s)^2 between the moment
  through-water motion ended (ta_s) and the moment the next dive's began (td_s). The drift is not
  tied to the underwater current (real surface drift is wind- and wave-driven, 0.4-0.5 m/s, and
  reverses between surfacings); its prior is weak, with a random walk between surfacings. A
  surfacing of more than `drift_piece_s` has these per piece (`pieces`), joined in position and drift;
* the depth-averaged current c(t), piecewise linear in time with knots every `knot_s`, with a
  random-walk prior on its change between knots (`current_change_mps` per sqrt hour) and a weak
  zero-mean prior;
* the glider's own errors, shared by every dive: compass bias beta and one-cycle deviation
  a cos(h) + b sin(h) of the magnetic heading h (the true heading is the one dead reckoning used
  minus beta minus the deviation), and a speed factor k = 1 + lam (through-water speed = k x the
  speed used). The deviation is estimated only where headings are spread round the compass: on a
  back-and-forth line (2h nearly constant) it cannot be told from a constant current and is held
  at 0.

Observations and priors (each a weighted residual of one sparse least-squares problem):

* every valid fix of a surfacing: P_s + d_s (t_f - ta_s) = fix, 1-sigma per axis
  max(accuracy, `fix_sigma_m`) (the floor is the surface drift not being a straight line), the
  first valid fix of each surfacing `first_fix_sigma_m` (often stale); soft-L1 robust loss,
  solved by iteratively reweighted least squares;
* every dive k from surfacing s to s': P_s' = P_s + d_s (td_s - ta_s) + k R(beta + dev - conv)
  DR_k + integral of c over the dive, 1-sigma `dr_sigma_frac` x distance through water (what
  the calibrated DR still gets wrong), where conv turns the local north of the dive into the
  frame's north (meridian convergence). The globals enter non-linearly: Gauss-Newton, the DR sums
  and their derivatives recomputed from the records at each iteration;
* a dive without a usable compass or speed (`blind`) only ties its two surfacings loosely
  (1 m/s x its duration): its track is interpolated between them and it has no current.

How noisy the deployment is, is estimated from it (empirical Bayes): after the calibration has
converged, the marginal likelihood of the data (misfit + log det of the normal matrix - log det
of the noise and prior covariances) chooses a factor on the current's random walk and one on the
dives' DR sigma, by coordinate search in factors of 2 between 1 (the priors are the least noise
we believe in) and 16 (DR missing 8 % of its distance is a failed dive, not noise), and the
problem is solved again with them. Real decimated files choose 8-16 for DR (usf-sam, usf-bass,
speed from pitch), a clean simulator 1; without it pos_err_m covered 36-38 % of withheld real
fixes.

The posterior covariance (the inverse of the normal matrix, `banded`) gives `err_mps` per
dive (root-sum-square of the east and north 1-sigma of its mean current) and `pos_err_m` per
record (the same for position, evaluated exactly at points along each dive and surfacing and
interpolated in time between them). Positions whose posterior is still the weak prior's (no fix
reaches them) are NaN.

Here the Gauss-Newton / IRLS loop that ties the parts: `problem` (the unknowns' layout),
`system` (the rows at given globals, and their solve), `noise` (the empirical-Bayes search), `tracks` (the solution per record and per dive),
`posterior` (its variances), `banded` (the normal matrix factored); `config` holds the priors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from gliderlog.nav.smoother.config import SmootherConfig
from gliderlog.nav.smoother.noise import search_noise
from gliderlog.nav.smoother.posterior import posterior_errors, quadratic_forms
from gliderlog.nav.smoother.problem import build_problem
from gliderlog.nav.smoother.rows import NG
from gliderlog.nav.smoother.system import assemble, dr_sums, solve
from gliderlog.nav.smoother.tracks import surfacings_of, tracks, unknowns

__all__ = ["SmootherConfig", "SmootherResult", "smooth", "quadratic_forms", "surfacings_of"]

_UNKNOWN_M = 1e5  # a posterior 1-sigma above this is the prior's: no position


@dataclass
class SmootherResult:
    """Per record: east_m, north_m (deployment frame), pos_err_m, dr_east_m, dr_north_m (raw DR
    restarted at each dive's start), kind (0 surface with a fix in its surfacing, 1 surface
    without, 2 underwater between two surfacings, 3 underwater dead-reckoned from one, 4
    interpolated). Per dive: u_mps, v_mps, err_mps, df_e_m, df_n_m (raw DR discrepancy),
    duration_s (moving time). info: the calibration and the solve, for the report."""

    east_m: np.ndarray
    north_m: np.ndarray
    pos_err_m: np.ndarray
    dr_east_m: np.ndarray
    dr_north_m: np.ndarray
    kind: np.ndarray
    u_mps: np.ndarray
    v_mps: np.ndarray
    err_mps: np.ndarray
    df_e_m: np.ndarray
    df_n_m: np.ndarray
    duration_s: np.ndarray
    info: dict = field(default_factory=dict)


def smooth(time_s, moving, ve_mps, vn_mps, heading_mag_rad, dive_of_step, dives, surfacings, blind,
           fix_time_s, fix_e_m, fix_n_m, fix_sigma_m, fix_surfacing, conv_rad, *, step_shift: int,
           config: SmootherConfig = SmootherConfig()) -> SmootherResult:
    """Solve the deployment (see module doc).

    Per record (the step (t_{i-1}, t_i] that ends at it, as `deadreckon.moving_steps` gives):
    moving, ve/vn (raw true-heading through-water velocity, m/s), heading_mag_rad (compass reading
    of that step, for the deviation), dive_of_step (-1 where not moving). dives/surfacings: the
    `Phases` tables; blind: per dive, no usable DR. Fixes: valid ones only, time (s), east/north in
    the deployment frame, sigma (m, accuracy), surfacing id. conv_rad: per dive, the azimuth of the
    local north in the frame. step_shift: 1 for the forward DR step (a dive's moving steps end one
    record later), else 0."""
    p = build_problem(time_s, moving, ve_mps, vn_mps, heading_mag_rad, dive_of_step, dives, surfacings, blind,
                      fix_time_s, fix_e_m, fix_n_m, fix_sigma_m, fix_surfacing, conv_rad, step_shift=step_shift,
                      config=config)
    cfg, fs, ftau, fz, fsig, iP, iD, iQ, iG = p.cfg, p.fs, p.ftau, p.fz, p.fsig, p.iP, p.iD, p.iQ, p.iG
    fbend = p.bend(fs, ftau)
    g = np.zeros(NG)
    wfix = np.ones(len(fs))
    x = np.zeros(p.nx)
    iters = 0
    noise = (1.0, 1.0)
    D, J, steps = dr_sums(p, g)
    for npass in range(1, 2 + cfg.noise_passes):
        for iters in range(1, cfg.max_iter + 1):
            A, b, _ = assemble(p, g, wfix, D, J, noise)
            H, F, x = solve(p, A, b)
            g_new = x[iG:]
            # robust weights of the fixes (soft-L1 on each fix's 2-D residual)
            if len(fs):
                re = x[iP(fs, 0)] + x[iD(fs, 0)] * ftau + x[iQ(fs, 0)] * fbend - fz[:, 0]
                rn = x[iP(fs, 1)] + x[iD(fs, 1)] * ftau + x[iQ(fs, 1)] * fbend - fz[:, 1]
                w_new = 1.0 / np.sqrt(1.0 + (re * re + rn * rn) / (2.0 * fsig * fsig))
            else:
                w_new = wfix
            done = np.max(np.abs(g_new - g)) < 1e-9 and np.max(np.abs(w_new - wfix), initial=0.0) < 1e-4
            g, wfix = g_new, w_new
            D, J, steps = dr_sums(p, g)
            if done:
                break
        if npass > cfg.noise_passes or not np.any(p.live):
            break
        # the noise of the deployment itself (empirical Bayes), at the converged calibration
        best = search_noise(p, noise, g, wfix, D, J)
        if best == noise:
            break
        noise = best

    tr = tracks(p, x, steps)
    if not p.calibrated:
        # held at 0 for the solve (a handful of dives only trade them against the current), the
        # compass bias and speed factor are still unknown: their priors belong in every error
        # (a 1-day mission's err_mps had been 6-15x too small, its currents off by the sensors' bias)
        p = replace(p, g_sigma=p.g_sigma_believed)
        A, b, _ = assemble(p, g, wfix, D, J, noise)
        H, F, _ = solve(p, A, b)
    err, err_given, pos_err, gvar = posterior_errors(p, H, F, J, steps)
    unknown = ~(pos_err <= _UNKNOWN_M)
    for a in (tr.east_m, tr.north_m, tr.dr_east_m, tr.dr_north_m, pos_err):
        a[unknown] = np.nan

    _, d, _, C = unknowns(p, x)
    nk, tides = p.nk, p.tides
    deg = math.degrees
    info = {
        "compass_bias_deg": deg(g[0]), "compass_bias_err_deg": deg(math.sqrt(gvar[0])),
        "calibrated": bool(p.calibrated), "deviation_estimated": bool(p.with_dev), "heading_r2": p.r2,
        "deviation_cos_deg": deg(g[1]), "deviation_cos_err_deg": deg(math.sqrt(gvar[1])),
        "deviation_sin_deg": deg(g[2]), "deviation_sin_err_deg": deg(math.sqrt(gvar[2])),
        "speed_factor": 1.0 + g[3], "speed_factor_err": math.sqrt(gvar[3]),
        # whether the last pass's Gauss-Newton met its tolerance (1e-9 on the globals, 1e-4 on the
        # fixes' robust weights) before max_iter: usf-sam and usf-bass stop at 30, 2e-4 deg off
        "iterations": iters, "converged": bool(done), "passes": npass,
        "current_noise_factor": noise[0], "dr_noise_factor": noise[1], "knots": nk, "unknowns": p.nx, "tides": tides,
        "tide_amplitude_mps": {q: float(np.hypot(*C[nk + i]) + np.hypot(*C[nk + len(tides) + i])) / np.sqrt(2)
                               for i, q in enumerate(tides)},
        "fixes": int(len(fs)), "fixes_downweighted": int(np.sum(wfix < 0.2)),
        "downweighted_fix_index": np.flatnonzero(wfix < 0.2).tolist(),
        # per surfacing, its drift on arrival (its first piece's)
        "surface_drift_mps": np.hypot(*d[p.pieces.first].T).tolist() if p.ns else [],
        # per dive: err_mps with the calibration known (the dive's own share; the rest is the
        # calibration's uncertainty, common to every dive); null where a dive has no current
        "err_given_calibration_mps": [None if not np.isfinite(e) else float(e) for e in err_given],
    }
    return SmootherResult(tr.east_m, tr.north_m, pos_err, tr.dr_east_m, tr.dr_north_m, tr.kind, tr.current_mps[:, 0],
                          tr.current_mps[:, 1], err, tr.df_m[:, 0], tr.df_m[:, 1], p.T, info)
