"""The smoother's posterior: exact variances of the linear functionals its outputs need.

`functionals` builds them (per dive its mean current x duration, positions at points along each
surfacing and dive, the globals); `quadratic_forms` evaluates diag(L H^-1 L^T) from a banded
Cholesky in time order (the inverse inside its band) with a Schur complement for the unknowns
that touch every dive;
`posterior_errors` turns them into the outputs' err_mps and pos_err_m.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve

from gliderlog.nav.smoother.banded import Factor
from gliderlog.nav.smoother.banded import factor as factorise
from gliderlog.nav.smoother.problem import Problem
from gliderlog.nav.smoother.rows import NG, Rows
from gliderlog.nav.smoother.system import partial_sums

__all__ = ["EVAL_FRACTIONS", "functionals", "posterior_errors", "quadratic_forms"]

EVAL_FRACTIONS = np.array([0.1, 0.3, 0.5, 0.7, 0.9])  # of a dive's moving time, for pos_err_m


def functionals(p: Problem, J, steps):
    """Rows of a sparse matrix, each a linear functional of the unknowns whose posterior variance
    the outputs need: per dive its mean current x duration (east, north), per evaluation point
    the position (east, north), the globals. J, steps: `dr_sums` at the solution's globals."""
    ns, nk, nb, nd, iP, iD, iQ, iC, iG = p.ns, p.nk, p.nb, p.nd, p.iP, p.iD, p.iQ, p.iC, p.iG
    sb, sa, tau, T, W, closed = p.sb, p.sa, p.tau, p.T, p.W, p.closed
    cu, start, end, t, ta, td, kj, kf, dt, dstep = p.cu, p.start, p.end, p.t, p.pieces.ta, p.pieces.td, p.kj, p.kf, p.dt, p.dstep
    R = Rows()
    nx = p.nx
    out = {}
    # dive currents: (P_sa - B - D(g)) per axis
    rows_cur = []
    kk = np.flatnonzero(closed)
    for ax in (0, 1):
        rows = R.new(nd)
        rows_cur.append(rows)
        R.add(rows[kk], iP(sa[kk], ax), 1.0)
        R.add(rows[kk], iP(sb[kk], ax), -1.0)
        R.add(rows[kk], iD(sb[kk], ax), -tau[sb[kk]])
        R.add(rows[kk], iQ(sb[kk], ax), -p.bend(sb[kk], tau[sb[kk]]))
        R.add(rows[kk][:, None], iG + np.arange(NG)[None, :], -J[kk, ax, :])
    out["cur"] = np.stack(rows_cur, 1).ravel()
    # positions at the surfacings: arrival, middle, departure
    pos_rows, pos_t = [], []
    if ns:
        for frac in (0.0, 0.5, 1.0):
            tt = ta + frac * (td - ta)
            pair = []
            for ax in (0, 1):
                rows = R.new(ns)
                R.add(rows, iP(np.arange(ns), ax), 1.0)
                R.add(rows, iD(np.arange(ns), ax), tt - ta)
                R.add(rows, iQ(np.arange(ns), ax), p.bend(np.arange(ns), tt - ta))
                pair.append(rows)
            pos_rows.append(np.stack(pair, 1))
            pos_t.append(tt)
    # positions inside the dives, at fractions of their moving time
    if nd:
        nf = len(EVAL_FRACTIONS)
        target = cu[start][:, None] + EVAL_FRACTIONS[None, :] * T[:, None]  # (nd, nf) moving time
        rec = np.searchsorted(cu, target.ravel(), side="left").reshape(nd, nf)
        rec = np.clip(rec, start[:, None], end[:, None])
        f = np.where(T[:, None] > 0, (cu[rec] - cu[start][:, None]) / np.where(T > 0, T, 1.0)[:, None], 0.0)
        phi = np.where((sb < 0)[:, None], 1.0, np.where((sa < 0)[:, None], 0.0, f))
        # the partial DR derivative and the partial knot weights up to each evaluation record
        def calibration_columns(rows):  # both axes of each derivative, from one rotation of the steps
            turned = steps.rotated(rows)
            return [c for q in "basl" for c in steps.of(q, rows, turned)]

        Jp = partial_sums(calibration_columns, p.n, start, rec).reshape(nd, nf, 4, 2)
        Jp = Jp.transpose(0, 1, 3, 2)  # (nd, nf, 2, 4): axis, then derivative
        # partial knot weights: each dive step to the evaluation intervals it precedes
        st = p.st
        kd = dstep[st]
        # evaluation points before the step: it counts for those after (a point at a time: rec[kd]
        # at once was nf int64 per record, 77 MiB per 90 days)
        interval = kd * (nf + 1)
        for m in range(nf):
            interval += st > rec[kd, m]
        Wint = sp.csr_matrix((np.r_[(1 - kf[st]) * dt[st], kf[st] * dt[st]],
                              (np.r_[interval, interval], np.r_[kj[st], kj[st] + 1])), shape=(nd * (nf + 1), nb))
        del interval
        # point m of dive k sums intervals 0..m
        pm, pq = np.array([(m, q) for m in range(nf) for q in range(m + 1)]).T
        ko = np.repeat(np.arange(nd), len(pm))
        Tm = sp.csr_matrix((np.ones(len(ko)), (ko * nf + np.tile(pm, nd), ko * (nf + 1) + np.tile(pq, nd))),
                           shape=(nd * nf, nd * (nf + 1)))
        Wp = (Tm @ Wint).tocoo()
        Wk = W.tocoo()
        Tp = partial_sums(lambda rows: (col * dt[rows] for col in p.tide_columns(rows)), p.n, start,
                          rec)  # (nd, nf, 2 nq)
        # every dive with a surfacing at either end reckons its DR and current from it (`tracks`):
        # an open one (the glider still down, a log starting underwater) carries their whole error
        lv = ((sb >= 0) | (sa >= 0)).astype(float)
        kb, mb = np.nonzero(np.broadcast_to((sb >= 0)[:, None], (nd, nf)))
        ka, ma = np.nonzero(np.broadcast_to((sa >= 0)[:, None], (nd, nf)))
        kr = np.repeat(Wk.row, nf)
        mm = np.tile(np.arange(nf), len(Wk.row))
        pair = []
        for ax in (0, 1):
            rows = R.new(nd * nf).reshape(nd, nf)
            # the start (the surfacing before, at its departure) and the end (the one after)
            R.add(rows[kb, mb], iP(sb[kb], ax), 1 - phi[kb, mb])
            R.add(rows[kb, mb], iD(sb[kb], ax), (1 - phi[kb, mb]) * tau[sb[kb]])
            R.add(rows[kb, mb], iQ(sb[kb], ax), (1 - phi[kb, mb]) * p.bend(sb[kb], tau[sb[kb]]))
            R.add(rows[ka, ma], iP(sa[ka], ax), phi[ka, ma])
            # globals: the partial DR's derivative minus phi x the whole dive's
            Jx = (Jp[:, :, ax, :] - phi[:, :, None] * J[:, None, ax, :]) * lv[:, None, None]
            R.add(rows[:, :, None], iG + np.arange(NG)[None, None, :], Jx)
            # knots: the partial weights minus phi x the whole dive's
            R.add(rows.ravel()[Wp.row], iC(Wp.col, ax), Wp.data * lv[Wp.row // nf])
            R.add(rows[kr, mm], iC(np.repeat(Wk.col, nf), ax), -np.repeat(Wk.data, nf) * phi[kr, mm] * lv[kr])
            if nb > nk:  # tides: their partial integrals (the whole dive's is in W)
                R.add(rows[:, :, None], iC(np.arange(nk, nb), ax)[None, None, :], Tp * lv[:, None, None])
            pair.append(rows.ravel())
        pos_rows.append(np.stack(pair, 1))
        pos_t.append(t[rec].ravel())
    glob = R.new(NG)
    R.add(glob, iG + np.arange(NG), 1.0)
    out["glob"] = glob
    out["pos"] = np.concatenate([p.reshape(-1, 2) for p in pos_rows]).ravel() if pos_rows else np.zeros(0, np.int64)
    out["pos_t"] = np.concatenate(pos_t) if pos_t else np.zeros(0)
    out["matrix"] = R.matrix(nx)[0]
    return out


def posterior_errors(p: Problem, H, F, J, steps):
    """1-sigma from the normal matrix H at the solution: per dive err_mps (NaN where it has no
    current) and the same given the calibration, per record pos_err_m (interpolated in time
    between evaluation points), and the globals' variances (rad^2, the speed factor's unitless)."""
    L = functionals(p, J, steps)
    var = quadratic_forms(H, L["matrix"], p.band_time(), ng=p.n_border, factor=F)
    per_s = 1.0 / np.where(p.T > 0, p.T, np.nan)
    cvar = var[L["cur"]].reshape(-1, 2).sum(1) if p.nd else np.zeros(0)
    err = np.where(p.live, np.sqrt(cvar) * per_s, np.nan)
    # the same with the compass and speed calibration known: the dive's own share of err, the rest
    # is the calibration's, shared by every dive
    err_given = np.zeros(0)
    if p.nd:
        gvar = quadratic_forms(H, L["matrix"][L["cur"]], p.band_time(), ng=p.n_border, factor=F, given=NG)
        err_given = np.where(p.live, np.sqrt(gvar.reshape(-1, 2).sum(1)) * per_s, np.nan)
    pv = var[L["pos"]].reshape(-1, 2).sum(1)  # of the track with depth-mean currents (`stages.with_depth_structure` adds the rest)
    pos_err = np.full(p.n, np.nan)
    if len(pv):
        o = np.argsort(L["pos_t"], kind="stable")
        pos_err = np.sqrt(np.interp(p.t, L["pos_t"][o], pv[o]))
    return err, err_given, pos_err, var[L["glob"]]


# of each dense block of right-hand sides (and of its solution) for the rows the band cannot take:
# smaller blocks cost time (90 days, when every row went this way: 8.5 s with 4 MiB, 4.6 s with 16,
# ~4 s with 32 or 64); 32 MiB stays under navigation's other peaks
_BLOCK_BYTES = 1 << 25


def quadratic_forms(H, L, unknown_time, ng: int = NG, factor: Factor | None = None, given: int = 0) -> np.ndarray:
    """diag(L H^-1 L^T) for the rows of sparse L (the posterior variances of the functionals);
    with `given`, the variances conditional on the last `given` unknowns (of the border) as known:
    their rows and columns of H left out, L's columns for them ignored.

    With H factored as `banded` does (its band in time order, the last `ng` unknowns a dense
    border; `factor` if already done), var = lb' Hb^-1 lb + z' S^-1 z, z = lg - Hgb Hb^-1 lb =
    lg - Y' lb, S = Hgg - Hgb Hb^-1 Hbg. A functional whose band unknowns lie within the band's
    width (every one the smoother makes: a point of a dive touches that dive's surfacings and
    knots) needs only the entries of Hb^-1 inside the band (`Factor.band_of_inverse`), summed over
    its pairs of unknowns. Any other row is solved as before: a triangular sweep, |C^-1 lb|^2 (Hb =
    C C'), many right-hand sides at once in blocks of _BLOCK_BYTES (dense over all band unknowns,
    so that sweep costs O(n) per functional: 4.3 s of navigation's posterior on 90 days)."""
    F = factor if factor is not None else factorise(H, unknown_time, ng)
    nb = F.nb
    Lb = L[:, :nb][:, F.perm].tocsr() if nb else sp.csr_matrix((L.shape[0], 0))
    Lb.sort_indices()
    z = L[:, nb:].toarray() - (Lb @ F.Y if nb else 0.0)
    if given:  # S's block of the other border unknowns is S of H without the given ones
        c = np.tril(F.S[0])  # `banded.factor` keeps S's Cholesky lower
        z, S = z[:, :-given], (c @ c.T)[:-given, :-given]
        out = np.einsum("ij,ij->i", z, cho_solve(cho_factor(S, lower=True), z.T).T) if len(S) else np.zeros(len(z))
    else:
        out = np.einsum("ij,ij->i", z, cho_solve(F.S, z.T).T)
    if not nb:
        return out
    width = F.cb.shape[0] - 1
    k = np.diff(Lb.indptr)
    row = np.repeat(np.arange(L.shape[0]), k)
    first, last = np.full(L.shape[0], 0), np.full(L.shape[0], 0)
    has = k > 0
    first[has], last[has] = Lb.indices[Lb.indptr[:-1][has]], Lb.indices[Lb.indptr[1:][has] - 1]
    local = (last - first) <= width
    # every pair (a, b) of a local row's entries: Hb^-1[a, b] from the band, |a - b| below
    pick = local[row]
    e = np.flatnonzero(pick)
    reps = k[row[e]]
    ea = np.repeat(e, reps)
    eb = Lb.indptr[row[ea]] + (np.arange(len(ea)) - np.repeat(np.cumsum(reps) - reps, reps))
    ia, ib = Lb.indices[ea], Lb.indices[eb]
    band = F.band_of_inverse()
    out += np.bincount(row[ea], Lb.data[ea] * Lb.data[eb] * band[np.abs(ia - ib), np.minimum(ia, ib)],
                       minlength=L.shape[0])
    wide = np.flatnonzero(~local)
    if len(wide):
        Lw = Lb[wide].T.tocsc()
        chunk = max(1, _BLOCK_BYTES // (8 * nb))
        for a in range(0, len(wide), chunk):
            X = F.half_band(Lw[:, a:a + chunk].toarray())
            out[wide[a:a + chunk]] += np.einsum("ij,ij->j", X, X)
    return out
