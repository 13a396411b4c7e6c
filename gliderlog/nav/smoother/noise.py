"""How noisy the deployment is, from the deployment itself (empirical Bayes): factors on the
current's random walk and on the dives' DR sigma, chosen by the marginal likelihood of the data."""

from __future__ import annotations

from gliderlog.nav.smoother.problem import Problem
from gliderlog.nav.smoother.system import assemble, solve

__all__ = ["evidence", "search_noise"]


def evidence(p: Problem, noise, g, wfix, D, J) -> float:
    """-2 log of the marginal likelihood of the data under the noise scales (up to a constant):
    the misfit, plus log det of the normal matrix, less twice the log of the whitening weights
    (log det of the noise and prior covariances)."""
    A, b, logw = assemble(p, g, wfix, D, J, noise)
    H, F, x = solve(p, A, b)
    r = A @ x - b
    return float(r @ r) + F.logdet() - 2.0 * logw


def search_noise(p: Problem, noise, g, wfix, D, J):
    """The (current, dr) noise factors of least `evidence` at the converged calibration, by
    coordinate search in factors of 2 from `noise`, each kept within the config's bounds. Real
    decimated files miss far more than the priors say; a clean simulator less."""
    cfg = p.cfg
    best, e_best = noise, evidence(p, noise, g, wfix, D, J)
    moved = True
    while moved:
        moved = False
        for cand in ((best[0] * 2, best[1]), (best[0] / 2, best[1]), (best[0], best[1] * 2), (best[0], best[1] / 2)):
            if not all(cfg.noise_scale_min <= c <= cfg.noise_scale_max for c in cand):
                continue
            e = evidence(p, cand, g, wfix, D, J)
            if e < e_best - 1e-6:
                best, e_best, moved = cand, e, True
    return best
