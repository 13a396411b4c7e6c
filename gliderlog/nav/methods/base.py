"""The one small interface every navigation method implements.

A method turns the deployment's phases, its checked fixes and its dead reckoning (`nav/stages.py`)
into a `Correction`: a position for every record and, per dive, the span of dead reckoning whose
discrepancy is its current. Methods live one per module in this package and are registered in
`__init__.py`; `navigate` does the rest (frame, currents, trajectory, report) the same for all.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from gliderlog.nav.correct import Anchors, Spread, span_discrepancies, spread

if TYPE_CHECKING:
    from gliderlog.nav.dives import Phases
    from gliderlog.nav.navigate import NavParams
    from gliderlog.nav.stages import DeadReckoning, Fixes


@dataclass
class Correction:
    """What a method gives navigate.

    spread: every record's position (lat/lon, and east/north in the deployment frame when there
    is one), its raw DR, source and span, and per span its discrepancy, duration and sigma.
    span_of_dive: per dive, the span holding it (-1: none). span_moving_s: per span, its
    through-water time. pos_err_m: per record, the 1-sigma horizontal position error (NaN for a
    method without a posterior). currents_mps: per dive (u, v, err) for a method that estimates
    currents itself (None: each dive takes its span's discrepancy rate). report: sections the
    method adds to the navigation report, by name."""

    spread: Spread
    span_of_dive: np.ndarray
    span_moving_s: np.ndarray
    pos_err_m: np.ndarray
    fit_outlier_records: list[int]
    currents_mps: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    report: dict = field(default_factory=dict)


class Method(Protocol):
    def __call__(self, phases: Phases, fixes: Fixes, dr: DeadReckoning, params: NavParams) -> Correction: ...


def from_anchors(anchors: Anchors, phases: Phases, fixes: Fixes, dr: DeadReckoning) -> Correction:
    """The correction of a method that reduces to anchors (`correct`): DR restarted at each
    anchor, its discrepancy at the next spread linearly in time; after the last anchor, DR with
    the last dive's rate (the glider's practice)."""
    t = dr.time_s
    cum_e, cum_n = dr.cum_east_north_m()
    cum_s = dr.cum_moving_s()
    disc = span_discrepancies(t, cum_e, cum_n, anchors)
    df_e, df_n, dur, _ = disc
    span_of_dive = np.searchsorted(anchors.index, phases.dives.i_start.to_numpy(), side="right") - 1
    k0 = span_of_dive[(span_of_dive >= 0) & (span_of_dive < len(df_e))]
    tail = (float(df_e[k0[-1]] / dur[k0[-1]]), float(df_n[k0[-1]] / dur[k0[-1]])) if len(k0) else (0.0, 0.0)
    sp = spread(t, cum_e, cum_n, phases.underwater, anchors, cum_under_s=cum_s,
                tail_current_mps=tail, frame_deg=fixes.origin, discrepancies=disc)
    a = anchors.index
    span_moving_s = cum_s[a[1:]] - cum_s[a[:-1]] if len(a) > 1 else np.zeros(0)
    outliers = list((anchors.info or {}).get("fit_outlier_records", []))
    return Correction(sp, span_of_dive, span_moving_s, np.full(len(t), np.nan), outliers)
