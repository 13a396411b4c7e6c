"""The smoother's linear system at given globals g, fix weights and noise scales (what changes
between Gauss-Newton iterations; `problem.Problem` holds the rest): the calibrated DR steps and
their sums per dive, the whitened rows, and their solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gliderlog.nav.smoother.banded import Factor, factor
from gliderlog.nav.smoother.problem import Problem
from gliderlog.nav.smoother.rows import NG, Rows, rot

__all__ = ["Steps", "assemble", "dr_sums", "partial_sums", "solve"]

_P_PRIOR_M = 1e6  # weak prior on surfacing positions: only a surfacing no fix reaches feels it
# how tightly consecutive pieces of a surfacing's drift meet (`pieces`): a path, not two
_JOIN_M = 0.1
_JOIN_MPS = 1e-3
# a blind glider's velocity over ground, from one dive to the next (a turn at a waypoint included)
_BLIND_TURN_MPS = 0.3


@dataclass(frozen=True)
class Steps:
    """Per record, its step's calibrated displacement at the globals g (`steps["v"]`: east, north,
    m) and the derivatives of it by the globals ("b" the compass bias, "a"/"s" the deviation's cos
    and sin terms, "l" the speed factor), each computed when asked for: the ten per-record arrays
    held together were 150 MiB per 90 days for the two readers that need each once."""

    p: Problem
    g: np.ndarray

    def __getitem__(self, q: str) -> tuple[np.ndarray, np.ndarray]:
        return self.of(q, slice(None))

    def rotated(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """The raw DR steps of `rows` turned by the compass's calibration."""
        p, g = self.p, self.g
        ang = g[0] + g[1] * p.ch[rows] + g[2] * p.sh[rows] - (p.conv[p.dstep[rows]] if p.nd else 0.0)
        ve, vn = p.velocity(rows)
        dt = p.dt[rows]
        return rot(ve * dt, vn * dt, np.where(p.ok_step[rows], ang, 0.0))

    def of(self, q: str, rows, rotated=None) -> tuple[np.ndarray, np.ndarray]:
        """steps[q] of `rows` only; `rotated`: theirs, if already made."""
        re, rn = self.rotated(rows) if rotated is None else rotated
        k = 1.0 + self.g[3]
        if q == "v":
            return k * re, k * rn
        if q == "l":
            return re, rn
        b = (-k * rn, k * re)  # d/dbeta: J R v (J = +90 deg)
        if q == "b":
            return b
        c = self.p.ch[rows] if q == "a" else self.p.sh[rows]
        return b[0] * c, b[1] * c


def dr_sums(p: Problem, g):
    """Per dive: calibrated DR (nd, 2) and its derivative by the globals (nd, 2, 4); and the
    per-step displacements and their derivatives (`Steps`), for the records."""
    steps = Steps(p, g)
    rotated = steps.rotated(p.st)  # the sums need the dives' moving steps only
    dst = p.dstep[p.st]
    bc = lambda x: np.bincount(dst, x, minlength=p.nd)  # noqa: E731
    D = np.stack([bc(x) for x in steps.of("v", p.st, rotated)], 1)
    sums = {q: [bc(x) for x in steps.of(q, p.st, rotated)] for q in "basl"}
    J = np.stack([np.stack([sums[q][ax] for q in "basl"], 1) for ax in (0, 1)], 1)
    return D, J, steps


_CHUNK = 1 << 16


def partial_sums(columns_of, n: int, start, rec) -> np.ndarray:
    """Per dive k and evaluation record rec[k, m], the sum of each per-record column over the
    records (start[k], rec[k, m]]: (nd, nf, columns). `columns_of(rows)` gives the columns at the
    records `rows` (a slice): they are made and summed a chunk of records at a time, each chunk's
    running sum continued from the last (the same sums, in the same order, as one cumulative sum
    over all records), so no column is held whole."""
    at_rec = at_start = carry = None
    for a in range(0, n, _CHUNK):
        rows = slice(a, min(a + _CHUNK, n))
        cols = list(columns_of(rows))
        if at_rec is None:
            at_rec, at_start = np.empty((*rec.shape, len(cols))), np.empty((len(start), len(cols)))
        in_rec = (rec >= rows.start) & (rec < rows.stop)
        in_start = (start >= rows.start) & (start < rows.stop)
        for c, x in enumerate(cols):
            cs = np.cumsum(x) if carry is None else np.cumsum(np.r_[carry[c], x])[1:]
            at_rec[in_rec, c] = cs[rec[in_rec] - rows.start]
            at_start[in_start, c] = cs[start[in_start] - rows.start]
            cols[c] = cs[-1]
        carry = cols
    if at_rec is None:
        return np.zeros((*rec.shape, 0))
    return at_rec - at_start[:, None, :]


def assemble(p: Problem, g, wfix, D, J, noise):
    """The whitened rows at the globals g and fix weights wfix: (A, b, the sum over rows of the
    log of the weights that `noise` = (current, dr) scales, for the evidence)."""
    cfg, ns, nk, nb, fs, iP, iD, iQ, iC, iG = p.cfg, p.ns, p.nk, p.nb, p.fs, p.iP, p.iD, p.iQ, p.iC, p.iG
    q_scale, r_scale = noise
    R = Rows()
    logw = 0.0
    # fixes
    if len(fs):
        sw = np.sqrt(wfix) / p.fsig
        for ax in (0, 1):
            rows = R.new(len(fs))
            R.add(rows, iP(fs, ax), sw)
            R.add(rows, iD(fs, ax), sw * p.ftau)
            R.add(rows, iQ(fs, ax), sw * p.bend(fs, p.ftau))
            R.rhs(rows, sw * p.fz[:, ax])
    # dives
    kc = np.flatnonzero(p.closed)
    if len(kc):
        sa, sb = p.sa[kc], p.sb[kc]
        Wc = p.W[kc].tocoo()
        lv = p.live[kc]
        w = 1.0 / (np.where(lv, r_scale, 1.0) * p.csig[kc])
        logw += 2 * float(np.sum(np.log(w[lv])))
        for ax in (0, 1):
            rows = R.new(len(kc))
            R.add(rows, iP(sa, ax), w)
            R.add(rows, iP(sb, ax), -w)
            R.add(rows, iD(sb, ax), -w * p.tau[sb])
            R.add(rows, iQ(sb, ax), -w * p.bend(sb, p.tau[sb]))
            R.add(rows[Wc.row], iC(Wc.col, ax), -w[Wc.row] * Wc.data * lv[Wc.row])
            R.add(rows[:, None], iG + np.arange(NG)[None, :], -(w * lv)[:, None] * J[kc, ax, :])
            R.rhs(rows, w * lv * (D[kc, ax] - J[kc, ax, :] @ g))
    _blind_velocity_rows(p, R)
    # priors: drift, its change, the current's change, the current, positions, globals
    wq = 1.0 / (q_scale * cfg.current_change_mps * math.sqrt(cfg.knot_s / 3600.0))
    wa = 1.0 / (q_scale * cfg.current_curvature_mps * (cfg.knot_s / 3600.0) ** 1.5)
    logw += 2 * ((nk - 1) * math.log(wq) + max(nk - 2, 0) * math.log(wa))
    for ax in (0, 1):
        rows = R.new(ns)
        R.add(rows, iD(np.arange(ns), ax), 1.0 / cfg.drift_sigma_mps)
        rows = R.new(ns)
        R.add(rows, iQ(np.arange(ns), ax), 1.0 / p.bend_sigma_m())
        tied = np.flatnonzero((np.diff(p.pieces.ta) <= cfg.max_tie_s) & ~p.pieces.joined[:-1]) if ns > 1 \
            else np.zeros(0, np.int64)
        if len(tied):
            rows = R.new(len(tied))
            R.add(rows, iD(tied + 1, ax), 1.0 / cfg.drift_change_mps)
            R.add(rows, iD(tied, ax), -1.0 / cfg.drift_change_mps)
        rows = R.new(nk - 1)
        R.add(rows, iC(np.arange(1, nk), ax), wq)
        R.add(rows, iC(np.arange(nk - 1), ax), -wq)
        if nk > 2:  # curvature: a tide is smooth; a step at a corner of the track is the compass
            rows = R.new(nk - 2)
            R.add(rows, iC(np.arange(2, nk), ax), wa)
            R.add(rows, iC(np.arange(1, nk - 1), ax), -2 * wa)
            R.add(rows, iC(np.arange(nk - 2), ax), wa)
        rows = R.new(nk)
        R.add(rows, iC(np.arange(nk), ax), 1.0 / (cfg.current_sigma_mps if p.live.any()
                                                 else cfg.unmeasured_current_sigma_mps))
        if nb > nk:
            rows = R.new(nb - nk)
            R.add(rows, iC(np.arange(nk, nb), ax), 1.0 / cfg.tide_sigma_mps)
        rows = R.new(ns)
        R.add(rows, iP(np.arange(ns), ax), 1.0 / _P_PRIOR_M)
        # a surfacing's pieces meet: the next begins where and as fast as this one ends
        jk = np.flatnonzero(p.pieces.joined)
        if len(jk):
            rows = R.new(len(jk))
            R.add(rows, iP(jk + 1, ax), 1.0 / _JOIN_M)
            R.add(rows, iP(jk, ax), -1.0 / _JOIN_M)
            R.add(rows, iD(jk, ax), -p.tau[jk] / _JOIN_M)
            R.add(rows, iQ(jk, ax), -p.bend(jk, p.tau[jk]) / _JOIN_M)
            # in drift too, except into and out of a gap in the records: what the glider did there is
            # not known (amadeus was carried 66 km in 31.7 h), so the gap is the straight line
            # between its ends; held to the drift before it, its drift was carried across the gap
            # and the rest put down to a current of metres per second
            jd = jk[~(p.pieces.gap[jk] | p.pieces.gap[jk + 1])]
            rows = R.new(len(jd))
            R.add(rows, iD(jd + 1, ax), 1.0 / _JOIN_MPS)
            R.add(rows, iD(jd, ax), -1.0 / _JOIN_MPS)
            R.add(rows, iQ(jd, ax), -p.bend_rate(jd, p.tau[jd]) / _JOIN_MPS)
    rows = R.new(NG)
    R.add(rows, iG + np.arange(NG), 1.0 / p.g_sigma)
    A, b = R.matrix(p.nx)
    return A, b, logw


def _blind_velocity_rows(p: Problem, R: Rows) -> None:
    """Two dives in a row without dead reckoning, either side of one surfacing: the glider's
    velocity over ground carries on (the second's displacement over its time less the first's,
    per _BLIND_TURN_MPS), so that a surfacing no fix reaches between them lies where the glider's
    pace puts it, as `linear` interpolates in time, rather than pulled towards the nearer end."""
    if p.nd < 2:
        return
    pc, sa, sb, iP, iD, iQ = p.pieces, p.sa, p.sb, p.iP, p.iD, p.iQ
    blind = p.closed & p.blind
    k = np.flatnonzero(blind[:-1] & blind[1:])
    k = k[pc.surfacing[sa[k]] == pc.surfacing[sb[k + 1]]]
    if not len(k):
        return
    for ax in (0, 1):
        rows = R.new(len(k))
        for kk, sign in ((k + 1, 1.0), (k, -1.0)):  # + the second dive's velocity, - the first's
            a, b = sa[kk], sb[kk]
            w = sign / (np.maximum(pc.ta[a] - pc.td[b], 1.0) * _BLIND_TURN_MPS)
            R.add(rows, iP(a, ax), w)
            R.add(rows, iP(b, ax), -w)
            R.add(rows, iD(b, ax), -w * p.tau[b])
            R.add(rows, iQ(b, ax), -w * p.bend(b, p.tau[b]))


def solve(p: Problem, A, b) -> tuple[object, Factor, np.ndarray]:
    """The normal matrix H = A'A, its factorisation (`banded`), and the least-squares solution."""
    H = (A.T @ A).tocsr()
    F = factor(H, p.band_time(), p.n_border)
    return H, F, F.solve(A.T @ b)
