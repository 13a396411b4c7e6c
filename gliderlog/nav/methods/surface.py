"""Method `surface` (the default): each surfacing's valid fixes get a robust drift fit, and each
dive's ends are anchored on the fits extrapolated to the moments the glider left and regained the
surface (`correct.surface_anchors`), so surface drift and stale first fixes stay out of its current."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gliderlog.nav.correct import surface_anchors
from gliderlog.nav.methods.base import Correction, from_anchors

if TYPE_CHECKING:
    from gliderlog.nav.dives import Phases
    from gliderlog.nav.navigate import NavParams
    from gliderlog.nav.stages import DeadReckoning, Fixes


def correct(phases: Phases, fixes: Fixes, dr: DeadReckoning, params: NavParams) -> Correction:
    f = fixes.table
    anchors = surface_anchors(dr.time_s, dr.moving, phases.surfacings, fixes.record, f.surfacing.to_numpy(),
                              f.lat.to_numpy(), f.lon.to_numpy(), f.accuracy_m.to_numpy(dtype="float64"), fixes.valid,
                              fit_window_s=params.fit_window_s, reject_min_m=params.fit_reject_min_m,
                              reject_k=params.fit_reject_k, min_fit_fixes=params.min_fit_fixes)
    return from_anchors(anchors, phases, fixes, dr)
