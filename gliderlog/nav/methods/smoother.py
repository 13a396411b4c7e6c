"""Method `smoother`: the whole deployment estimated at once (`gliderlog.nav.smoother`), in the
deployment frame, with the glider's compass and speed errors; its currents and position errors are
the posterior's."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gliderlog.nav.correct import CORRECTED, DEAD_RECKONED, INTERPOLATED, SURFACE_FIT, Spread
from gliderlog.nav.deadreckon import moving_steps
from gliderlog.nav.geodesy import enu_m_to_geodetic_runs, geodetic_to_enu_m
from gliderlog.nav.methods.base import Correction
from gliderlog.nav.smoother import smooth

if TYPE_CHECKING:
    import pandas as pd

    from gliderlog.nav.dives import Phases
    from gliderlog.nav.navigate import NavParams
    from gliderlog.nav.stages import DeadReckoning, Fixes

# the smoother's record kinds (`SmootherResult.kind`) as trajectory sources
_SOURCE = np.array([SURFACE_FIT, INTERPOLATED, CORRECTED, DEAD_RECKONED, INTERPOLATED], np.int8)


def _convergence_rad(time_s, dives: pd.DataFrame, fixes: Fixes, used) -> np.ndarray:
    """Per dive, the azimuth of the local north in the deployment frame at the fix nearest
    mid-dive: each dive's DR is reckoned from local north, the solve is in the frame's."""
    conv = np.zeros(len(dives))
    if fixes.origin is None or not used.any() or not len(dives):
        return conv
    t = time_s
    ft = t[fixes.record[used]]
    mid = 0.5 * (t[dives.i_start.to_numpy()] + t[dives.i_end.to_numpy()])
    j = np.clip(np.searchsorted(ft, mid), 0, len(ft) - 1)
    j = np.where((j > 0) & (np.abs(ft[np.maximum(j - 1, 0)] - mid) < np.abs(ft[j] - mid)), j - 1, j)
    la, lo = fixes.table.lat.to_numpy()[used][j], fixes.table.lon.to_numpy()[used][j]
    e0, n0 = geodetic_to_enu_m(la, lo, *fixes.origin)
    e1, n1 = geodetic_to_enu_m(la + 1e-3, lo, *fixes.origin)
    return np.arctan2(e1 - e0, n1 - n0)


def correct(phases: Phases, fixes: Fixes, dr: DeadReckoning, params: NavParams) -> Correction:
    t, origin, f = dr.time_s, fixes.origin, fixes.table
    n, nd = len(t), len(phases.dives)
    used = fixes.valid & (f.surfacing.to_numpy() >= 0)  # the fixes it is given: valid ones of a surfacing
    conv = _convergence_rad(t, phases.dives, fixes, used)
    given = used if origin is not None else np.zeros_like(used)
    # int32 and the float steps dropped: per-record arrays held while the smoother runs
    dive_step = moving_steps(phases.underwater, phases.dive + 1.0, phases.dive + 1.0, params.dr_step)[1]
    dive_step = dive_step.astype(np.int32) - 1
    sm = smooth(t, dr.moving, dr.ve_mps, dr.vn_mps, dr.heading_mag_rad, dive_step, phases.dives,
                phases.surfacings, dr.blind, t[fixes.record[given]], f.east_m.to_numpy()[given],
                f.north_m.to_numpy()[given], f.accuracy_m.to_numpy(dtype="float64")[given],
                f.surfacing.to_numpy()[given], conv, step_shift=1 if params.dr_step == "forward" else 0,
                config=params.smoother_config())
    if origin is None:  # no fix: nothing is placed
        for a in (sm.east_m, sm.north_m, sm.dr_east_m, sm.dr_north_m, sm.pos_err_m, sm.u_mps, sm.v_mps, sm.err_mps,
                  sm.df_e_m, sm.df_n_m):
            a[:] = np.nan
    elif nd:  # a dive no fix follows (or none precedes) has the prior's current, not a measured one:
        # 0 +- 2.8 m/s from a deployment of one fix, which the DAC export would have passed on as 0
        ft = t[fixes.record[given]]
        out = np.ones(nd, bool) if not len(ft) else \
            (t[phases.dives.i_start.to_numpy()] < ft.min()) | (t[phases.dives.i_end.to_numpy()] > ft.max())
        for a in (sm.u_mps, sm.v_mps, sm.err_mps, sm.df_e_m, sm.df_n_m):
            a[out] = np.nan
    nan = np.full(n, np.nan)
    if origin is not None and n:
        lat, lon, _, _ = enu_m_to_geodetic_runs(np.column_stack([sm.east_m, sm.dr_east_m]),
                                                np.column_stack([sm.north_m, sm.dr_north_m]), [0],
                                                [origin[0]], [origin[1]])
        (lat, dlat), (lon, dlon) = lat.T, lon.T
    else:
        lat, lon, dlat, dlon = nan, nan.copy(), nan.copy(), nan.copy()
    span = np.where(phases.dive >= 0, phases.dive, -1)  # one span per dive
    dur = sm.duration_s
    sp = Spread(lat, lon, dlat, dlon, _SOURCE[sm.kind], span, sm.df_e_m, sm.df_n_m, dur, sm.err_mps * dur,
                sm.east_m, sm.north_m, sm.dr_east_m, sm.dr_north_m)
    outliers = sorted(fixes.record[used][sm.info.pop("downweighted_fix_index")].tolist())
    return Correction(sp, np.arange(nd), dur, sm.pos_err_m, outliers, currents_mps=(sm.u_mps, sm.v_mps, sm.err_mps),
                      report={"smoother": sm.info})
