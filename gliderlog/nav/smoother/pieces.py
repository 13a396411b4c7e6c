"""A long surfacing's drift in pieces: the smoother's unknowns are per piece, not per surfacing.

One drift with one rate of change (the bend) follows a surface path over an hour or three (a tide
turns the surface current slowly); over a glider's half day or days at the surface it cannot
(measured: 233 m RMS off its own fixes after two days, most of them then set aside by the robust
loss). A surfacing whose drift time exceeds the piece length is cut, at records, into equal pieces
no longer than it; each piece has its own position, drift and bend, and `system.assemble` joins
consecutive pieces in position and drift. A gap in a surfacing's records longer than a piece is a
piece of its own (the records either side keep their own drift), joined to them in position only:
what the glider did there is not known (it may have been carried on deck), so the gap is the
straight line between its ends (its bend held as a piece's). A surfacing shorter than the piece
length, with no such gap, is one piece: its rows are what they were.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Pieces", "drift_pieces"]


@dataclass(frozen=True)
class Pieces:
    """Per piece: its records lo..hi, its drift's start ta and end td (s), its surfacing, whether
    the next piece continues the same surfacing (`joined`) and whether it is a gap in the records
    (`gap`: from the last record before the gap). Per surfacing: its first and last piece."""

    lo: np.ndarray
    hi: np.ndarray
    ta: np.ndarray
    td: np.ndarray
    surfacing: np.ndarray
    joined: np.ndarray
    gap: np.ndarray
    first: np.ndarray
    last: np.ndarray

    def of_fixes(self, fix_surfacing, fix_time_s) -> np.ndarray:
        """The piece of each fix: of its surfacing, the last one that began at or before it."""
        fs = np.asarray(fix_surfacing, np.int64)
        if not len(fs):
            return fs
        j = np.searchsorted(self.ta, np.asarray(fix_time_s, "float64"), side="right") - 1
        return np.clip(j, self.first[fs], self.last[fs])


def drift_pieces(t, lo, hi, ta, td, piece_s: float) -> Pieces:
    """Cut each surfacing (records lo..hi, drift from ta to td, s) longer than piece_s into
    ceil(drift time / piece_s) pieces of equal time, each boundary moved to the first record at or
    after it; and where its records stop for longer than piece_s (files missing, a clock jump), the
    gap is a piece of its own, from the last record before it, so that the records either side keep
    a drift of their own. Boundaries that meet, or fall outside the surfacing's records, are
    dropped: a piece holds at least one record. A piece's drift ends where the next one's begins."""
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    ta, td = np.asarray(ta, "float64"), np.asarray(td, "float64")
    t = np.asarray(t, "float64")
    ns = len(lo)
    m = np.ones(ns, np.int64)
    gap = np.zeros(0, np.int64)
    if ns and piece_s > 0:
        m = np.maximum(np.ceil((td - ta) / piece_s), 1).astype(np.int64)
        gap = np.flatnonzero(np.diff(t) > piece_s)  # the last record before each gap
    # candidate boundaries: surfacing s's j-th of m_s - 1, as a record; then the gaps'
    s_of = np.repeat(np.arange(ns), m - 1)
    j = np.arange(len(s_of)) - np.repeat(np.cumsum(m - 1) - (m - 1), m - 1) + 1
    b = np.searchsorted(t, ta[s_of] + j * (td[s_of] - ta[s_of]) / m[s_of], side="left")
    g_of = np.searchsorted(lo, gap, side="right") - 1
    s_of, b = np.r_[s_of, g_of], np.r_[b, gap]
    ok = s_of >= 0
    s_of, b = s_of[ok], b[ok]
    keep = (b > lo[s_of]) & (b <= hi[s_of])
    s_of, b = s_of[keep], b[keep]
    # pieces in time order: every surfacing's start, then its boundaries, each once
    starts = np.r_[lo, b]
    surf = np.r_[np.arange(ns), s_of]
    order = np.lexsort((starts, surf))
    starts, surf = starts[order], surf[order]
    once = np.r_[True, (starts[1:] != starts[:-1]) | (surf[1:] != surf[:-1])] if len(starts) else np.zeros(0, bool)
    starts, surf = starts[once], surf[once]
    npc = len(starts)
    joined = np.r_[surf[1:] == surf[:-1], False] if npc else np.zeros(0, bool)
    nxt = np.minimum(np.arange(npc) + 1, npc - 1)
    first = np.searchsorted(surf, np.arange(ns), side="left")
    last = np.searchsorted(surf, np.arange(ns), side="right") - 1
    is_first = np.zeros(npc, bool)
    is_first[first] = True
    p_ta = np.where(is_first, ta[surf], t[starts])
    return Pieces(lo=starts, hi=np.where(joined, starts[nxt] - 1, hi[surf]), ta=p_ta,
                  td=np.where(joined, p_ta[nxt], td[surf]), surfacing=surf, joined=joined,
                  gap=np.isin(starts, gap), first=first, last=last)
