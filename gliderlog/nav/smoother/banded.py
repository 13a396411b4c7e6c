"""The smoother's normal matrix factored as its structure allows.

Ordered by the time each unknown belongs to (a surfacing's arrival, a knot's time), the normal
matrix is banded except for a few unknowns that touch every dive (the globals and the tidal
columns): a banded Cholesky (LAPACK) of the band and a dense Schur complement for the border.
A general sparse LU of the same matrix takes ~0.2 s on 30 days and was most of each Gauss-Newton
iteration; this takes milliseconds. It also gives log det H for the marginal likelihood.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve, cho_solve_banded, cholesky_banded
from scipy.linalg.lapack import dtbtrs

__all__ = ["Factor", "factor"]


@dataclass(frozen=True)
class Factor:
    """H = [[Hb, Hbg], [Hgb, Hgg]] with Hb banded (in `perm` order): Hb's banded Cholesky `cb`,
    Y = Hb^-1 Hbg (so that Hgb Hb^-1 r = Y' r) and the Cholesky of S = Hgg - Hgb Y."""

    perm: np.ndarray  # the banded unknowns (the first nb of H) in time order
    cb: np.ndarray
    Y: np.ndarray
    S: tuple
    nb: int

    def solve_band(self, rhs_b):
        """Hb^-1 rhs for right-hand sides already in `perm` order (vector or columns)."""
        return cho_solve_banded((self.cb, True), rhs_b)

    def half_band(self, rhs_b):
        """C^-1 rhs for Hb = C C' (one triangular sweep): |C^-1 l|^2 = l' Hb^-1 l."""
        x, info = dtbtrs(self.cb, rhs_b, uplo="L")
        if info:
            raise np.linalg.LinAlgError(f"dtbtrs: {info}")
        return x

    def band_of_inverse(self) -> np.ndarray:
        """Hb^-1 inside the band of Hb, in the same storage as `cb`: out[d, j] = (Hb^-1)[j + d, j].
        Takahashi's recursion up the Cholesky factor (from L' Hb^-1 = L^-1, whose upper part is
        its diagonal): each column of the band needs only the band's columns after it, so it costs
        O(n bw^2) where the whole inverse (or a triangular sweep per functional) costs O(n^2)."""
        cb = self.cb
        p, n = cb.shape[0] - 1, cb.shape[1]
        out = np.zeros((p + 1, n))
        W = np.zeros((p, p))  # Hb^-1 over the p unknowns after column j's
        for j in range(n - 1, -1, -1):
            m = min(p, n - 1 - j)
            l, d = cb[1:m + 1, j], cb[0, j]
            v = W[:m, :m] @ l
            out[1:m + 1, j] = -v / d
            out[0, j] = (1.0 + l @ v) / (d * d)
            if p:
                W[1:, 1:] = W[:-1, :-1].copy()
                W[0, 0] = out[0, j]
                W[1:, 0] = W[0, 1:] = out[1:p, j]
        return out

    def solve(self, rhs):
        """H^-1 rhs (a vector in H's own order)."""
        nb, perm = self.nb, self.perm
        lb = rhs[:nb][perm]
        xg = cho_solve(self.S, rhs[nb:] - self.Y.T @ lb)
        xb = self.solve_band(lb) - self.Y @ xg
        x = np.empty_like(rhs, dtype="float64")
        x[perm] = xb
        x[nb:] = xg
        return x

    def logdet(self) -> float:
        return 2.0 * float(np.sum(np.log(self.cb[0])) + np.sum(np.log(self.S[0].diagonal())))


def factor(H, unknown_time, ng: int) -> Factor:
    """The factorisation of the symmetric positive definite sparse H whose last `ng` (> 0)
    unknowns are the dense border; unknown_time orders the others (their band)."""
    nb = H.shape[0] - ng
    perm = np.argsort(unknown_time, kind="stable")
    Hc = H.tocsr()
    Hp = Hc[perm]
    Hb = Hp[:, perm].tocoo()
    low = Hb.row >= Hb.col
    bw = int(np.max(Hb.row[low] - Hb.col[low], initial=0))
    ab = np.zeros((bw + 1, nb))
    ab[Hb.row[low] - Hb.col[low], Hb.col[low]] = Hb.data[low]
    cb = cholesky_banded(ab, lower=True)
    Hbg = Hp[:, nb:].toarray()
    Y = cho_solve_banded((cb, True), Hbg)
    S = cho_factor(Hc[nb:, nb:].toarray() - Hbg.T @ Y, lower=True)
    return Factor(perm, cb, Y, S, nb)
