"""Method `linear`, the reference method: every valid fix is an anchor at its own position
(`correct.linear_anchors`), the discrepancy at the next one spread linearly in time."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gliderlog.nav.correct import linear_anchors
from gliderlog.nav.methods.base import Correction, from_anchors

if TYPE_CHECKING:
    from gliderlog.nav.dives import Phases
    from gliderlog.nav.navigate import NavParams
    from gliderlog.nav.stages import DeadReckoning, Fixes


def correct(phases: Phases, fixes: Fixes, dr: DeadReckoning, params: NavParams) -> Correction:
    f = fixes.table
    anchors = linear_anchors(fixes.record, f.lat.to_numpy(), f.lon.to_numpy(), f.accuracy_m.to_numpy(dtype="float64"),
                             fixes.valid)
    return from_anchors(anchors, phases, fixes, dr)
