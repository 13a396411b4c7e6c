"""The smoother's least-squares problem (the package doc gives the model): what its rows are built
from and where each unknown sits in x.

Everything that does not change between Gauss-Newton iterations is computed once, by
`build_problem`, into a frozen `Problem`; what does change (the globals g, the fixes' robust
weights, the noise scales) is passed to `system.dr_sums` and `system.assemble`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gliderlog.nav.smoother.config import SmootherConfig
from gliderlog.nav.smoother.pieces import Pieces, drift_pieces
from gliderlog.nav.smoother.rows import NG

__all__ = ["MIN_CALIBRATION_DIVES", "TIDES", "Problem", "build_problem"]

MIN_CALIBRATION_DIVES = 10  # dives between two surfacings with DR, for a compass bias and speed factor
_BLIND_MPS = 1.0  # a dive without dead reckoning ties its surfacings this loosely per second
BEND_MIN_S = 60.0  # a surfacing shorter than this bends as one of this length (by millimetres)
# tidal constituents (period h) and the record length (days) from which each is told from the
# ones before it (Rayleigh: 1 / frequency difference; M2 from the mean, K1 from M2, S2 from M2,
# O1 from K1)
TIDES = {"M2": (12.4206012, 1.0), "K1": (23.9344697, 2.0), "S2": (12.0, 15.0), "O1": (25.8193417, 15.0)}


@dataclass(frozen=True)
class Problem:
    """The fixed part of the problem. Unknowns in x: per surfacing piece (`pieces`: a surfacing
    is one unless it drifts for hours) its position P at arrival, its drift d then and its bend q
    (ns x 2 each: the glider at t is P + d s + q (s / tau)^2, s = t - ta, tau the piece's drift
    time, `bend`), the current's basis (nb x 2: nk knots, then the tidal columns), the NG globals;
    `iP`/`iD`/`iQ`/`iC` give the column of a piece's / knot's axis, `iG` the first global's.
    Surfacing indices below (sb, sa, fs, lo, hi, ta, td, tau, ns) are pieces'."""

    cfg: SmootherConfig
    # per record, for the step (t_{i-1}, t_i] that ends at it
    t: np.ndarray
    dt: np.ndarray  # moving time of the step, s (0 where not moving)
    dstep: np.ndarray  # its dive, -1 where not moving or the dive is blind
    ok_step: np.ndarray
    st: np.ndarray  # flatnonzero(ok_step)
    ve_mps: np.ndarray  # as given (dead reckoning's own arrays, not copies): `velocity` masks them
    vn_mps: np.ndarray
    ch: np.ndarray  # cos, sin of the magnetic heading (for the deviation)
    sh: np.ndarray
    cu: np.ndarray  # cumulative moving time, s
    # per dive: its records, its DR's first and last step, moving time, surfacings either side
    nd: int
    i0: np.ndarray
    i1: np.ndarray
    start: np.ndarray
    end: np.ndarray
    T: np.ndarray
    sb: np.ndarray
    sa: np.ndarray
    blind: np.ndarray
    closed: np.ndarray  # a surfacing on both sides
    live: np.ndarray  # closed, with DR and moving time: the dives that see the current and the globals
    csig: np.ndarray  # 1-sigma of its DR closure, m (before the noise scale)
    conv: np.ndarray
    # per surfacing piece: its records lo..hi, when its drift began (ta) and ended (td) (`pieces`,
    # which also says which surfacing each is of and which join), its drift time
    ns: int
    pieces: Pieces
    tau: np.ndarray
    # the current's basis: knots from k_t0 every cfg.knot_s, then tides; per record its knot
    # interval kj and fraction kf, its tidal columns (`tide_columns`); per dive the integral of each basis
    # function over its moving steps (W, nd x nb)
    k_t0: float
    nk: int
    kj: np.ndarray
    kf: np.ndarray
    tides: list
    omega: np.ndarray  # rad/s per tide
    nb: int
    W: sp.csr_matrix
    # valid fixes: surfacing, 1-sigma (m), east/north (m), time since the surfacing's ta (s)
    fs: np.ndarray
    fsig: np.ndarray
    fz: np.ndarray
    ftau: np.ndarray
    # the globals: whether estimated (else held at 0 by a tiny prior) and their prior 1-sigma
    r2: float
    calibrated: bool
    with_dev: bool
    g_sigma: np.ndarray
    # as believed of the glider, held or not: what its uncertainty adds to the outputs' errors
    g_sigma_believed: np.ndarray

    @property
    def n(self) -> int:
        return len(self.t)

    def velocity(self, rows=slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """ve, vn (m/s) of the steps `rows`, 0 where a step is no (seeing) dive's."""
        ok = self.ok_step[rows]
        return np.where(ok, self.ve_mps[rows], 0.0), np.where(ok, self.vn_mps[rows], 0.0)

    @property
    def nt(self) -> int:
        """The current's tidal columns: cos of each constituent, then sin."""
        return 2 * len(self.omega)

    def tide_columns(self, rows=slice(None)) -> Iterator[np.ndarray]:
        """The tidal columns of the basis at the steps `rows` (0 where a step is no dive's), made
        when asked for, one at a time: the (n, nt) array held was 124 MiB per 90 days."""
        return _tide_columns(self.t, self.dt, self.ok_step, self.k_t0, self.omega, rows)

    def tide_basis(self, rows=slice(None)) -> np.ndarray:
        """The tidal columns at the steps `rows`, (len, nt)."""
        return np.stack(list(self.tide_columns(rows)), 1) if self.nt else np.zeros((len(self.t[rows]), 0))

    def iP(self, s, ax):
        return 2 * s + ax

    def iD(self, s, ax):
        return 2 * self.ns + 2 * s + ax

    def iQ(self, s, ax):
        return 4 * self.ns + 2 * s + ax

    def bend(self, s, s_s):
        """The bend's weight in the position s_s seconds after surfacing s's arrival: the drift's
        change over the surfacing (a rate r gives q = r tau^2 / 2), in metres at its departure, so
        that a surfacing of days (a glider logging on deck) stays well conditioned."""
        return (s_s / np.maximum(self.tau[s], BEND_MIN_S)) ** 2

    def bend_rate(self, s, s_s):
        """d bend / d s_s: the bend's share of the drift s_s seconds after arrival, per metre of q."""
        return 2.0 * s_s / np.maximum(self.tau[s], BEND_MIN_S) ** 2

    def bend_sigma_m(self) -> np.ndarray:
        """Per surfacing piece, the bend's prior 1-sigma (m): the drift's rate prior over its drift
        time; a gap in the records bends no more than a piece of the piece length (it has no
        records to follow, and its drift is tied to nothing either side)."""
        tau = np.maximum(self.tau, BEND_MIN_S)
        if self.cfg.drift_piece_s > 0:
            tau = np.where(self.pieces.gap, np.minimum(tau, self.cfg.drift_piece_s), tau)
        return 0.5 * self.cfg.drift_rate_mps2 * tau ** 2

    def iC(self, j, ax):
        return 6 * self.ns + 2 * j + ax

    @property
    def iG(self) -> int:
        return 6 * self.ns + 2 * self.nb

    @property
    def nx(self) -> int:
        return self.iG + NG

    @property
    def n_border(self) -> int:
        """The unknowns that touch every dive, last in x: the tidal columns and the globals."""
        return 2 * (self.nb - self.nk) + NG

    def band_time(self) -> np.ndarray:
        """The time of each other unknown (per axis): a surfacing's arrival, a knot's time."""
        ta = self.pieces.ta
        return np.repeat(np.r_[ta, ta, ta, self.k_t0 + self.cfg.knot_s * np.arange(self.nk)], 2)


def _tide_columns(t, dt, ok_step, k_t0, omega, rows) -> Iterator[np.ndarray]:
    """cos of each tide's phase at mid-step, then sin of each, 0 where the step is no dive's: one
    column at a time (all of them over a deployment's steps were 124 MiB per 90 days)."""
    ok = ok_step[rows]
    mid = np.where(ok, (t[rows] - 0.5 * dt[rows]) - k_t0, 0.0)
    for f in (np.cos, np.sin):
        for w in omega:
            yield f(mid * w) * ok


def build_problem(time_s, moving, ve_mps, vn_mps, heading_mag_rad, dive_of_step, dives, surfacings, blind,
                  fix_time_s, fix_e_m, fix_n_m, fix_sigma_m, fix_surfacing, conv_rad, *, step_shift: int,
                  config: SmootherConfig) -> Problem:
    """The problem of `smooth`'s arguments (see there)."""
    cfg = config
    t = np.asarray(time_s, "float64")
    n = len(t)
    mv = np.asarray(moving, bool)
    dt = np.where(mv, np.diff(t, prepend=t[:1]) if n else t, 0.0)
    dstep = np.where(mv, np.asarray(dive_of_step, np.int32), np.int32(-1))  # int32: per record, like kj, st
    nd, ns = len(dives), len(surfacings)
    blind = np.asarray(blind, bool) if nd else np.zeros(0, bool)
    dstep = np.where((dstep >= 0) & ~blind[np.maximum(dstep, 0)] if nd else False, dstep, -1)
    ok_step = dstep >= 0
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
    closed = (sb >= 0) & (sa >= 0)
    pc = drift_pieces(t, lo, hi, ta, td, cfg.drift_piece_s)
    lo, hi, ta, td = pc.lo, pc.hi, pc.ta, pc.td
    if ns:  # a dive leaves a surfacing's last piece and comes up into the next one's first
        sb = np.where(sb >= 0, pc.last[np.maximum(sb, 0)], -1)
        sa = np.where(sa >= 0, pc.first[np.maximum(sa, 0)], -1)
    if nd and ns:  # from the piece it leaves: a long stay at the surface before it (days adrift,
        # a gap in the files) is that surfacing's, in pieces; a clock jump at its start is not
        closed &= ta[sa] - ta[sb] <= cfg.max_tie_s
    ns = len(lo)
    tau = td - ta  # each piece's drift time

    # the current's knots, and each dive's integral of c over its moving steps (sparse nd x K)
    tm = t - 0.5 * dt
    if ok_step.any():
        k_t0 = float(tm[ok_step].min())
        nk = int(math.ceil((float(tm[ok_step].max()) - k_t0) / cfg.knot_s)) + 2
    else:
        k_t0, nk = (float(t[0]) if n else 0.0), 2
    u = (tm - k_t0) / cfg.knot_s
    kj = np.clip(np.floor(u), 0, nk - 2).astype(np.int32)
    kf = np.clip(u - kj, 0.0, 1.0)
    st = np.flatnonzero(ok_step).astype(np.int32)
    # tidal harmonics of the current (cos, sin per constituent resolved by the record length): the
    # tide is the fastest part of the current; as a free curve it would swallow the calibration
    length_d = (float(tm[ok_step].max() - tm[ok_step].min()) / 86400.0) if ok_step.any() else 0.0
    tides = [name for name, (_, min_d) in TIDES.items() if length_d >= min_d and cfg.tide_sigma_mps > 0]
    omega = np.array([2 * np.pi / (TIDES[q][0] * 3600.0) for q in tides])
    nb = nk + 2 * len(omega)  # the current's basis: knots, then tidal columns
    Wt = np.stack([np.bincount(dstep[st], col * dt[st], minlength=nd)
                   for col in _tide_columns(t, dt, ok_step, k_t0, omega, st)], 1) if len(omega) else np.zeros((nd, 0))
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
    fs = pc.of_fixes(fs, ftime)  # the first fix was its surfacing's; its piece from here on
    ftau = ftime - ta[fs] if len(fs) else np.zeros(0)

    live = closed & ~blind & (T > 0)
    # a calibration needs many dives: from a handful the compass bias and speed factor only trade
    # against the current within their priors (osu684's two dives moved its current by 2 cm/s
    # off the glider's own); below MIN_CALIBRATION_DIVES they are held at 0, like the deviation
    # where headings do not spread
    calibrated = int(np.sum(live)) >= MIN_CALIBRATION_DIVES
    with_dev = calibrated and r2 <= cfg.deviation_max_r2
    held = 1e-9
    believed = np.array([math.radians(cfg.bias_sigma_deg),
                         *(2 * [math.radians(cfg.deviation_sigma_deg) if r2 <= cfg.deviation_max_r2 else held]),
                         cfg.speed_sigma])
    g_sigma = np.where([calibrated, with_dev, with_dev, calibrated], believed, held)
    ve, vn = np.asarray(ve_mps, "float64")[st], np.asarray(vn_mps, "float64")[st]  # moving steps of seeing dives
    dist = np.bincount(dstep[st], np.hypot(ve, vn) * dt[st], minlength=nd) if nd else np.zeros(0)
    del ve, vn
    csig = np.where(live, np.maximum(cfg.dr_sigma_frac * dist, 1.0), _BLIND_MPS * np.maximum(T, 1.0))
    conv = np.asarray(conv_rad, "float64")
    return Problem(cfg=cfg, t=t, dt=dt, dstep=dstep, ok_step=ok_step, st=st, ve_mps=np.asarray(ve_mps, "float64"),
                   vn_mps=np.asarray(vn_mps, "float64"), ch=ch, sh=sh, cu=cu,
                   nd=nd, i0=i0, i1=i1, start=start, end=end, T=T, sb=sb, sa=sa, blind=blind, closed=closed,
                   live=live, csig=csig, conv=conv, ns=ns, pieces=pc, tau=tau, k_t0=k_t0, nk=nk,
                   kj=kj, kf=kf, tides=tides, omega=omega, nb=nb, W=W, fs=fs, fsig=fsig, fz=fz, ftau=ftau, r2=r2,
                   calibrated=calibrated, with_dev=with_dev, g_sigma=g_sigma, g_sigma_believed=believed)

