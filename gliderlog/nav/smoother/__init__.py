"""Navigation method `smoother`: the whole deployment estimated at once, glider errors included.

Unknowns (never per record: per-record dead reckoning is summed per dive first):

* per surfacing s: the position P_s (east, north, m, deployment frame) when the glider came up and
  its surface drift d_s (m/s), so the surface track is P_s + d_s (t - ta_s) between the moment
  through-water motion ended (ta_s) and the moment the next dive's began (td_s). The drift is not
  tied to the underwater current (real surface drift is wind- and wave-driven, 0.4-0.5 m/s, and
  reverses between surfacings); its prior is weak, with a random walk between surfacings;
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

The posterior covariance (the inverse of the normal matrix, by sparse LU) gives `err_mps` per
dive (root-sum-square of the east and north 1-sigma of its mean current) and `pos_err_m` per
record (the same for position, evaluated exactly at points along each dive and surfacing and
interpolated in time between them). Positions whose posterior is still the weak prior's (no fix
reaches them) are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from gliderlog.nav.smoother.posterior import functionals, quadratic_forms
from gliderlog.nav.smoother.rows import NG as _NG, Rows as _Rows, rot as _rot

__all__ = ["SmootherConfig", "SmootherResult", "smooth", "quadratic_forms"]

_P_PRIOR_M = 1e6  # weak prior on surfacing positions: only a surfacing no fix reaches feels it
_UNKNOWN_M = 1e5  # a posterior 1-sigma above this is the prior's: no position
MIN_CALIBRATION_DIVES = 10  # dives between two surfacings with DR, for a compass bias and speed factor
_BLIND_MPS = 1.0  # a dive without dead reckoning ties its surfacings this loosely per second
# tidal constituents (period h) and the record length (days) from which each is told from the
# ones before it (Rayleigh: 1 / frequency difference; M2 from the mean, K1 from M2, S2 from M2,
# O1 from K1)
TIDES = {"M2": (12.4206012, 1.0), "K1": (23.9344697, 2.0), "S2": (12.0, 15.0), "O1": (25.8193417, 15.0)}


@dataclass(frozen=True)
class SmootherConfig:
    """The smoother's priors and settings (NavParams' smoother_* fields, units in the names)."""

    knot_s: float = 3600.0
    tide_sigma_mps: float = 0.3  # prior on each tidal harmonic's amplitude (cos and sin, per axis)
    current_change_mps: float = 0.03  # random walk of the current per sqrt(hour)
    current_curvature_mps: float = 0.01  # its second difference per hour squared (an M2 tide of 4 cm/s: 1 cm/s)
    current_sigma_mps: float = 10.0  # zero-mean prior on the current: only keeps empty knots defined
    drift_sigma_mps: float = 10.0  # likewise for the drift (its random walk does the work)
    drift_change_mps: float = 0.3  # random walk of the surface drift between surfacings
    fix_sigma_m: float = 15.0
    first_fix_sigma_m: float = 60.0
    dr_sigma_frac: float = 0.005  # of the distance through water, per dive
    unresolved_current_mps: float = 0.005  # current the model cannot follow (depth structure within a yo)
    unresolved_tau_s: float = 1800.0  # its correlation time (half a yo)
    bias_sigma_deg: float = 5.0
    deviation_sigma_deg: float = 2.0
    deviation_max_r2: float = 0.5  # |mean exp(2ih)| above this: no deviation estimated
    speed_sigma: float = 0.1
    max_iter: int = 30
    noise_passes: int = 2  # re-solves with the current's and DR's noise scaled by their marginal likelihood
    noise_scale_min: float = 1.0  # the priors are the least noise believed in
    noise_scale_max: float = 16.0  # DR missing 8 % of its distance is a failed dive, not noise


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
    cfg = config
    t = np.asarray(time_s, "float64")
    n = len(t)
    mv = np.asarray(moving, bool)
    dt = np.where(mv, np.diff(t, prepend=t[:1]) if n else t, 0.0)
    dstep = np.where(mv, np.asarray(dive_of_step, np.int64), -1)
    nd, ns = len(dives), len(surfacings)
    blind = np.asarray(blind, bool) if nd else np.zeros(0, bool)
    dstep = np.where((dstep >= 0) & ~blind[np.maximum(dstep, 0)] if nd else False, dstep, -1)
    ok_step = dstep >= 0
    ve = np.where(ok_step, ve_mps, 0.0)
    vn = np.where(ok_step, vn_mps, 0.0)
    hm = np.where(ok_step, np.nan_to_num(np.asarray(heading_mag_rad, "float64")), 0.0)
    ch, sh = np.cos(hm), np.sin(hm)
    cu = np.cumsum(dt)  # moving time

    # dives: where their DR starts and ends, and their surfacings' timing
    i0 = dives.i_start.to_numpy().astype(np.int64) if nd else np.zeros(0, np.int64)
    i1 = dives.i_end.to_numpy().astype(np.int64) if nd else np.zeros(0, np.int64)
    start = np.maximum(i0 - 1 + step_shift, 0)
    end = np.minimum(i1 + step_shift, n - 1)
    T = cu[end] - cu[start] if nd else np.zeros(0)
    sb = dives.surfacing_before.to_numpy().astype(np.int64) if nd else np.zeros(0, np.int64)
    sa = dives.surfacing_after.to_numpy().astype(np.int64) if nd else np.zeros(0, np.int64)
    lo = surfacings.i_start.to_numpy().astype(np.int64) if ns else np.zeros(0, np.int64)
    hi = surfacings.i_end.to_numpy().astype(np.int64) if ns else np.zeros(0, np.int64)
    ta, td = t[lo].copy() if ns else np.zeros(0), t[hi].copy() if ns else np.zeros(0)
    ta[sa[sa >= 0]] = t[end[sa >= 0]]
    td[sb[sb >= 0]] = t[start[sb >= 0]]
    tau = td - ta  # each surfacing's drift time

    # the current's knots, and each dive's integral of c over its moving steps (sparse nd x K)
    tm = t - 0.5 * dt
    if ok_step.any():
        k_t0 = float(tm[ok_step].min())
        nk = int(math.ceil((float(tm[ok_step].max()) - k_t0) / cfg.knot_s)) + 2
    else:
        k_t0, nk = (float(t[0]) if n else 0.0), 2
    u = (tm - k_t0) / cfg.knot_s
    kj = np.clip(np.floor(u), 0, nk - 2).astype(np.int64)
    kf = np.clip(u - kj, 0.0, 1.0)
    st = np.flatnonzero(ok_step)
    # tidal harmonics of the current (cos, sin per constituent resolved by the record length): the
    # tide is the fastest part of the current; as a free curve it would swallow the calibration
    length_d = (float(tm[ok_step].max() - tm[ok_step].min()) / 86400.0) if ok_step.any() else 0.0
    tides = [name for name, (_, min_d) in TIDES.items() if length_d >= min_d and cfg.tide_sigma_mps > 0]
    omega = np.array([2 * np.pi / (TIDES[q][0] * 3600.0) for q in tides])
    ph = np.outer(np.where(ok_step, tm - k_t0, 0.0), omega)
    TB = np.concatenate([np.cos(ph), np.sin(ph)], 1) * ok_step[:, None]  # (n, 2 nq) per step
    nb = nk + TB.shape[1]  # the current's basis: knots, then tidal columns
    Wt = np.stack([np.bincount(dstep[st], TB[st, c] * dt[st], minlength=nd) for c in range(TB.shape[1])], 1) \
        if TB.shape[1] else np.zeros((nd, 0))
    W = sp.hstack([sp.csr_matrix((np.r_[(1 - kf[st]) * dt[st], kf[st] * dt[st]],
                                  (np.r_[dstep[st], dstep[st]], np.r_[kj[st], kj[st] + 1])), shape=(nd, nk)),
                   sp.csr_matrix(Wt)]).tocsr()

    # whether headings spread round the compass enough for a deviation (2nd harmonic's resultant)
    wsum = dt[st].sum()
    r2 = float(np.abs(np.sum(dt[st] * np.exp(2j * hm[st]))) / wsum) if wsum > 0 else 1.0

    # fixes
    fs = np.asarray(fix_surfacing, np.int64)
    ftime = np.asarray(fix_time_s, "float64")
    order = np.lexsort((ftime, fs))
    first = np.zeros(len(fs), bool)
    if len(fs):
        fo = fs[order]
        first[order[np.r_[True, fo[1:] != fo[:-1]]]] = True
    fsig = np.maximum(np.nan_to_num(np.asarray(fix_sigma_m, "float64"), nan=cfg.fix_sigma_m),
                      np.where(first, cfg.first_fix_sigma_m, cfg.fix_sigma_m))
    fz = np.stack([np.asarray(fix_e_m, "float64"), np.asarray(fix_n_m, "float64")], 1)
    ftau = ftime - ta[fs] if len(fs) else np.zeros(0)

    # unknowns: P (ns x 2), d (ns x 2), the current's basis (knots, tides; nb x 2), globals
    iP = lambda s, ax: 2 * s + ax  # noqa: E731
    iD = lambda s, ax: 2 * ns + 2 * s + ax  # noqa: E731
    iC = lambda j, ax: 4 * ns + 2 * j + ax  # noqa: E731
    iG = 4 * ns + 2 * nb
    nx = iG + _NG
    closed = (sb >= 0) & (sa >= 0)
    live = closed & ~blind & (T > 0)
    # a calibration needs many dives: from a handful the compass bias and speed factor only trade
    # against the current within their priors (osu684's two dives moved its current by 2 cm/s
    # off the glider's own); below MIN_CALIBRATION_DIVES they are held at 0, like the deviation
    # where headings do not spread
    calibrated = int(np.sum(live)) >= MIN_CALIBRATION_DIVES
    with_dev = calibrated and r2 <= cfg.deviation_max_r2
    held = 1e-9
    g_sigma = np.array([math.radians(cfg.bias_sigma_deg) if calibrated else held,
                        *(2 * [math.radians(cfg.deviation_sigma_deg) if with_dev else held]),
                        cfg.speed_sigma if calibrated else held])
    dist = np.bincount(dstep[st], np.hypot(ve[st], vn[st]) * dt[st], minlength=nd) if nd else np.zeros(0)
    csig = np.where(live, np.maximum(cfg.dr_sigma_frac * dist, 1.0), _BLIND_MPS * np.maximum(T, 1.0))
    conv = np.asarray(conv_rad, "float64")

    def dr_sums(g):
        """Per dive: calibrated DR (nd, 2) and its derivative by the globals (nd, 2, 4); per
        step the calibrated displacement (e, n) and its derivatives, for the records."""
        ang = g[0] + g[1] * ch + g[2] * sh - (conv[dstep] if nd else 0.0)
        re, rn = _rot(ve * dt, vn * dt, np.where(ok_step, ang, 0.0))
        k = 1.0 + g[3]
        steps = {"v": (k * re, k * rn), "b": (-k * rn, k * re)}  # d/dbeta: J R v (J = +90 deg)
        steps["a"] = (steps["b"][0] * ch, steps["b"][1] * ch)
        steps["s"] = (steps["b"][0] * sh, steps["b"][1] * sh)
        steps["l"] = (re, rn)
        bc = lambda x: np.bincount(dstep[st], x[st], minlength=nd)  # noqa: E731
        D = np.stack([bc(steps["v"][0]), bc(steps["v"][1])], 1)
        J = np.stack([np.stack([bc(steps[q][ax]) for q in "basl"], 1) for ax in (0, 1)], 1)
        return D, J, steps

    def assemble(g, wfix, D, J, noise):
        """The whitened rows at the globals g and fix weights wfix: (A, b, the sum over rows of the
        log of the weights that `noise` = (current, dr) scales, for the evidence)."""
        q_scale, r_scale = noise
        R = _Rows()
        logw = 0.0
        # fixes
        if len(fs):
            sw = np.sqrt(wfix) / fsig
            for ax in (0, 1):
                rows = R.new(len(fs))
                R.add(rows, iP(fs, ax), sw)
                R.add(rows, iD(fs, ax), sw * ftau)
                R.rhs(rows, sw * fz[:, ax])
        # dives
        kc = np.flatnonzero(closed)
        if len(kc):
            Wc = W[kc].tocoo()
            lv = live[kc]
            w = 1.0 / (np.where(lv, r_scale, 1.0) * csig[kc])
            logw += 2 * float(np.sum(np.log(w[lv])))
            for ax in (0, 1):
                rows = R.new(len(kc))
                R.add(rows, iP(sa[kc], ax), w)
                R.add(rows, iP(sb[kc], ax), -w)
                R.add(rows, iD(sb[kc], ax), -w * tau[sb[kc]])
                R.add(rows[Wc.row], iC(Wc.col, ax), -w[Wc.row] * Wc.data * lv[Wc.row])
                R.add(rows[:, None], iG + np.arange(_NG)[None, :], -(w * lv)[:, None] * J[kc, ax, :])
                R.rhs(rows, w * lv * (D[kc, ax] - J[kc, ax, :] @ g))
        # priors: drift, its change, the current's change, the current, positions, globals
        wq = 1.0 / (q_scale * cfg.current_change_mps * math.sqrt(cfg.knot_s / 3600.0))
        wa = 1.0 / (q_scale * cfg.current_curvature_mps * (cfg.knot_s / 3600.0) ** 1.5)
        logw += 2 * ((nk - 1) * math.log(wq) + max(nk - 2, 0) * math.log(wa))
        for ax in (0, 1):
            rows = R.new(ns)
            R.add(rows, iD(np.arange(ns), ax), 1.0 / cfg.drift_sigma_mps)
            if ns > 1:
                rows = R.new(ns - 1)
                R.add(rows, iD(np.arange(1, ns), ax), 1.0 / cfg.drift_change_mps)
                R.add(rows, iD(np.arange(ns - 1), ax), -1.0 / cfg.drift_change_mps)
            rows = R.new(nk - 1)
            R.add(rows, iC(np.arange(1, nk), ax), wq)
            R.add(rows, iC(np.arange(nk - 1), ax), -wq)
            if nk > 2:  # curvature: a tide is smooth; a step at a corner of the track is the compass
                rows = R.new(nk - 2)
                R.add(rows, iC(np.arange(2, nk), ax), wa)
                R.add(rows, iC(np.arange(1, nk - 1), ax), -2 * wa)
                R.add(rows, iC(np.arange(nk - 2), ax), wa)
            rows = R.new(nk)
            R.add(rows, iC(np.arange(nk), ax), 1.0 / cfg.current_sigma_mps)
            if nb > nk:
                rows = R.new(nb - nk)
                R.add(rows, iC(np.arange(nk, nb), ax), 1.0 / cfg.tide_sigma_mps)
            rows = R.new(ns)
            R.add(rows, iP(np.arange(ns), ax), 1.0 / _P_PRIOR_M)
        rows = R.new(_NG)
        R.add(rows, iG + np.arange(_NG), 1.0 / g_sigma)
        A, b = R.matrix(nx)
        return A, b, logw

    def solve(A, b):
        H = (A.T @ A).tocsc()
        lu = splu(H)
        return H, lu, lu.solve(A.T @ b)

    def evidence(noise, g, wfix, D, J):
        """-2 log of the marginal likelihood of the data under the noise scales (up to a constant):
        the misfit, plus log det of the normal matrix, less twice the log of the whitening weights
        (log det of the noise and prior covariances)."""
        A, b, logw = assemble(g, wfix, D, J, noise)
        H, lu, x = solve(A, b)
        r = A @ x - b
        return float(r @ r) + float(np.sum(np.log(np.abs(lu.U.diagonal())))) - 2.0 * logw

    g = np.zeros(_NG)
    wfix = np.ones(len(fs))
    x = np.zeros(nx)
    iters = 0
    noise = (1.0, 1.0)
    D, J, steps = dr_sums(g)
    for npass in range(1, 2 + cfg.noise_passes):
        for iters in range(1, cfg.max_iter + 1):
            A, b, _ = assemble(g, wfix, D, J, noise)
            H, lu, x = solve(A, b)
            g_new = x[iG:]
            # robust weights of the fixes (soft-L1 on each fix's 2-D residual)
            if len(fs):
                re = x[iP(fs, 0)] + x[iD(fs, 0)] * ftau - fz[:, 0]
                rn = x[iP(fs, 1)] + x[iD(fs, 1)] * ftau - fz[:, 1]
                w_new = 1.0 / np.sqrt(1.0 + (re * re + rn * rn) / (2.0 * fsig * fsig))
            else:
                w_new = wfix
            done = np.max(np.abs(g_new - g)) < 1e-9 and np.max(np.abs(w_new - wfix), initial=0.0) < 1e-4
            g, wfix = g_new, w_new
            D, J, steps = dr_sums(g)
            if done:
                break
        if npass > cfg.noise_passes or not np.any(live):
            break
        # the noise of the deployment itself (empirical Bayes): how fast its current changes and
        # how far its dead reckoning misses, each a factor on the priors', chosen by the marginal
        # likelihood at the converged calibration (coordinate search in factors of 2). Real decimated
        # files miss far more than the priors say; a clean simulator less.
        best, e_best = noise, evidence(noise, g, wfix, D, J)
        moved = True
        while moved:
            moved = False
            for cand in ((best[0] * 2, best[1]), (best[0] / 2, best[1]), (best[0], best[1] * 2), (best[0], best[1] / 2)):
                if not all(cfg.noise_scale_min <= c <= cfg.noise_scale_max for c in cand):
                    continue
                e = evidence(cand, g, wfix, D, J)
                if e < e_best - 1e-6:
                    best, e_best, moved = cand, e, True
        if best == noise:
            break
        noise = best

    # the solution per record
    P = x[:2 * ns].reshape(ns, 2)
    d = x[2 * ns:4 * ns].reshape(ns, 2)
    C = x[4 * ns:iG].reshape(nb, 2)
    ck = C[kj] * (1 - kf)[:, None] + C[np.minimum(kj + 1, nk - 1)] * kf[:, None] + TB @ C[nk:]
    cum_c = np.cumsum(np.where(ok_step[:, None], ck * dt[:, None], 0.0), 0)
    cum_d = np.cumsum(np.stack(steps["v"], 1), 0)
    B = np.where((sb >= 0)[:, None], P[np.maximum(sb, 0)] + d[np.maximum(sb, 0)] * tau[np.maximum(sb, 0)][:, None]
                 if ns else 0.0, 0.0)
    Pa = P[np.maximum(sa, 0)] if ns else np.zeros((nd, 2))
    Ck = (cum_c[end] - cum_c[start]) if nd else np.zeros((0, 2))
    Dk = (cum_d[end] - cum_d[start]) if nd else np.zeros((0, 2))
    east, north = np.full(n, np.nan), np.full(n, np.nan)
    kind = np.full(n, 3, np.int8)
    under = np.zeros(n, bool)
    rec_dive = np.full(n, -1, np.int64)
    if nd:
        lens = i1 - i0 + 1
        rec_dive_idx = np.repeat(np.arange(nd), lens)
        recs = np.repeat(i0, lens) + np.arange(lens.sum()) - np.repeat(np.cumsum(lens) - lens, lens)
        rec_dive[recs] = rec_dive_idx
        under[recs] = True
    r = np.flatnonzero(under)
    k = rec_dive[r]
    phi = _phi(k, sb, sa, cu[r] - cu[start[k]], T)
    pos = ((1 - phi)[:, None] * B[k] + phi[:, None] * Pa[k] + (cum_d[r] - cum_d[start[k]]) - phi[:, None] * Dk[k]
           + (cum_c[r] - cum_c[start[k]]) - phi[:, None] * Ck[k]) if len(r) else np.zeros((0, 2))
    none = (sb[k] < 0) & (sa[k] < 0)
    pos[none] = np.nan
    east[r], north[r] = pos[:, 0], pos[:, 1]
    kind[r] = np.where(blind[k], 4, np.where(closed[k], 2, 3))
    # raw DR restarted at each dive's start (at its end for a dive without a surfacing before)
    cre, crn = np.cumsum(ve * dt), np.cumsum(vn * dt)
    raw = np.stack([cre, crn], 1)
    dr = np.where((sb[k] >= 0)[:, None], B[k] + raw[r] - raw[start[k]], Pa[k] - (raw[end[k]] - raw[r])) \
        if len(r) else np.zeros((0, 2))
    dr[none] = np.nan
    dr_e, dr_n = east.copy(), north.copy()
    dr_e[r], dr_n[r] = dr[:, 0], dr[:, 1]
    srf = np.flatnonzero(~under)
    s_of = np.asarray(surfacings_of(srf, lo, hi), np.int64)
    if len(srf) and ns:
        okr = s_of >= 0
        ss = s_of[okr]
        sr = srf[okr]
        east[sr] = P[ss, 0] + d[ss, 0] * (t[sr] - ta[ss])
        north[sr] = P[ss, 1] + d[ss, 1] * (t[sr] - ta[ss])
        dr_e[sr], dr_n[sr] = east[sr], north[sr]
        has_fix = np.zeros(ns, bool)
        has_fix[fs] = True
        kind[sr] = np.where(has_fix[ss], 0, 1)

    # per dive: current, raw discrepancy
    Tsafe = np.where(T > 0, T, np.nan)
    disc = Pa - B  # where the dive went, from its start
    cur = (disc - Dk) / Tsafe[:, None] if nd else np.zeros((0, 2))
    cur[~live] = np.nan
    raw_k = (raw[end] - raw[start]) if nd else np.zeros((0, 2))
    df = np.where(closed[:, None], disc - raw_k, np.nan) if nd else np.zeros((0, 2))

    # the posterior: exact variances of linear functionals of x
    L = functionals(ns, nk, nb, iP, iD, iC, iG, nd, sb, sa, tau, T, J, W, TB, live, closed, cu, start, end, t, ta,
                     td, kj, kf, dt, ok_step, dstep, steps)
    ut = np.r_[ta, ta, k_t0 + cfg.knot_s * np.arange(nk)]  # banded part: ordered by time
    var = quadratic_forms(H, L["matrix"], np.repeat(ut, 2), ng=_NG + 2 * (nb - nk))
    cvar = var[L["cur"]].reshape(-1, 2).sum(1) if nd else np.zeros(0)
    err = np.where(live, np.sqrt(cvar) / Tsafe, np.nan)
    pv = var[L["pos"]].reshape(-1, 2).sum(1)
    # what the smooth current cannot follow inside a dive (the current's depth structure as the glider
    # yos through it) wanders mid-dive and is pinned at both ends: a Brownian bridge, both axes
    pv = pv + L["bridge"] * 2 * (2 * cfg.unresolved_current_mps ** 2 * cfg.unresolved_tau_s)
    pos_err = np.full(n, np.nan)
    if len(pv):
        o = np.argsort(L["pos_t"], kind="stable")
        pos_err = np.sqrt(np.interp(t, L["pos_t"][o], pv[o]))
    unknown = ~(pos_err <= _UNKNOWN_M)
    for a in (east, north, dr_e, dr_n, pos_err):
        a[unknown] = np.nan

    gvar = var[L["glob"]]
    deg = math.degrees
    info = {
        "compass_bias_deg": deg(g[0]), "compass_bias_err_deg": deg(math.sqrt(gvar[0])),
        "calibrated": bool(calibrated), "deviation_estimated": bool(with_dev), "heading_r2": r2,
        "deviation_cos_deg": deg(g[1]), "deviation_cos_err_deg": deg(math.sqrt(gvar[1])),
        "deviation_sin_deg": deg(g[2]), "deviation_sin_err_deg": deg(math.sqrt(gvar[2])),
        "speed_factor": 1.0 + g[3], "speed_factor_err": math.sqrt(gvar[3]),
        "iterations": iters, "passes": npass,
        "current_noise_factor": noise[0], "dr_noise_factor": noise[1], "knots": nk, "unknowns": nx, "tides": tides,
        "tide_amplitude_mps": {q: float(np.hypot(*C[nk + i]) + np.hypot(*C[nk + len(tides) + i])) / np.sqrt(2)
                               for i, q in enumerate(tides)},
        "fixes": int(len(fs)), "fixes_downweighted": int(np.sum(wfix < 0.2)),
        "downweighted_fix_index": np.flatnonzero(wfix < 0.2).tolist(),
        "surface_drift_mps": np.hypot(d[:, 0], d[:, 1]).tolist() if ns else [],
    }
    return SmootherResult(east, north, pos_err, dr_e, dr_n, kind, cur[:, 0], cur[:, 1], err, df[:, 0], df[:, 1],
                          T, info)


def _phi(k, sb, sa, elapsed_s, T):
    """Per dive record: the share of the dive's end (vs its start) in its position: the fraction of
    moving time between two surfacings, 1 with none before (reckoned back from the end), 0 with
    none after (reckoned forward)."""
    f = np.where(T[k] > 0, elapsed_s / np.where(T[k] > 0, T[k], 1.0), 0.0)
    return np.where(sb[k] < 0, 1.0, np.where(sa[k] < 0, 0.0, f))


def surfacings_of(records, lo, hi):
    """The surfacing holding each (surface) record, -1 if none."""
    if len(lo) == 0:
        return np.full(len(records), -1)
    j = np.searchsorted(lo, records, side="right") - 1
    ok = (j >= 0) & (records <= hi[np.maximum(j, 0)])
    return np.where(ok, j, -1)
