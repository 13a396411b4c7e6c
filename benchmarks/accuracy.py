"""Benchmark: navigation accuracy against the simulator's truth.

    python benchmarks/accuracy.py [--days 10] [--seeds 1 2 3 4 5]

For each seed a mission with the default errors (stale first fixes, outliers, surface drift,
compass bias, speed-scale error, tides and shear) is simulated and navigated with each method.
Printed per estimator, pooled over the seeds: RMS, p95 and max horizontal position error of
underwater records (m), RMS error of the per-dive depth-averaged current (cm/s) against the
time-mean current the glider felt, and the median prediction error at surfacing (m): where
dead reckoning with the previous dive's current put the glider, against where it surfaced.
Raw DR predicts with no current; the glider's own figure is its logged m_dr_x/y_ini_err.
Nowcast: the records cut just before a surfacing's first valid fix (every NOWCAST_EVERY-th
surfacing), as a watch pass sees the glider that has just come up, and each method navigated on
them alone: the error of its last position (the open dive's end, extrapolated with what the method
knows) against the truth; median and RMS over the cuts. Lagged (smoother): each dive's underwater
track as the smoother gave it when the N-th surfacing after the dive was in (the records cut at that
surfacing's end), against the truth: what a watch pass shows N surfacings on, and what a fixed-lag
smoother freezing each segment's navigation after N surfacings would write. Not a test.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _measure  # noqa: E402, F401  this checkout's gliderlog

from gliderlog.evaluate.truth import Truth, current_error, horizontal_error_m, truth_errors, truth_positions  # noqa: E402
from gliderlog.nav.arrays import ffill  # noqa: E402
from gliderlog.nav.geodesy import enu_m_to_geodetic, nmea_to_deg  # noqa: E402
from gliderlog.nav.navigate import NavParams, navigate  # noqa: E402
from gliderlog.nav.records import FlightRecords, concat_segments  # noqa: E402
from gliderlog.simulate.mission import simulate_mission  # noqa: E402

NOWCAST_EVERY = 6  # surfacings between nowcast cuts (~1 in 6: a dozen per 10-day seed)
NOWCAST_BEFORE_S = 5.0  # the cut: this long before the surfacing's first valid fix
LAGS = (1, 2, 4, 8)  # surfacings after a dive, for the lagged figures


def records_before(records: FlightRecords, t_s: float) -> FlightRecords:
    """The deployment as logged up to t_s (a watch pass at that moment)."""
    keep = records.time_s <= t_s
    return FlightRecords(records.time_s[keep], records.segment[keep], records.segment_names,
                         {k: v[keep] for k, v in records.sensors.items()})


def nowcast_errors(records: FlightRecords, truth, fixes: pd.DataFrame, method: str) -> np.ndarray:
    """Per cut, the distance (m) from the method's last position to the true one (module doc)."""
    valid = fixes[fixes["valid"]]
    firsts = valid.groupby("surfacing")["time"].min().sort_index()
    out = []
    for t in firsts.iloc[1::NOWCAST_EVERY]:
        part = records_before(records, t.value / 1e9 - NOWCAST_BEFORE_S)
        traj = navigate(part, NavParams(method=method)).trajectory
        lat_t, lon_t = truth_positions(truth, part.time_s[-1:])
        out.append(horizontal_error_m(traj["lat"].to_numpy()[-1:], traj["lon"].to_numpy()[-1:], lat_t, lon_t)[0])
    return np.array(out)


def lagged_errors(records: FlightRecords, lat_t, lon_t, res) -> dict[int, np.ndarray]:
    """Per lag N: the errors (m) of every closed dive's underwater records as the smoother placed
    them with the records up to the end of the N-th surfacing after the dive (module doc)."""
    dives, surf = res.phases.dives, res.phases.surfacings
    under = (res.trajectory["phase"] == "underwater").to_numpy()
    cuts = {}  # surfacing -> (lat, lon) of the records up to its end
    out = {n: [] for n in LAGS}
    closed = dives[(dives.surfacing_before >= 0) & (dives.surfacing_after >= 0)]
    for i0, i1, sa in closed[["i_start", "i_end", "surfacing_after"]].itertuples(index=False):
        for n in LAGS:
            c = min(sa + n - 1, len(surf) - 1)
            if c not in cuts:
                traj = navigate(records_before(records, records.time_s[surf.i_end.iat[c]]), NavParams()).trajectory
                cuts[c] = traj["lat"].to_numpy(), traj["lon"].to_numpy()
            lat, lon = cuts[c]
            r = np.arange(i0, i1 + 1)[under[i0:i1 + 1]]
            out[n].append(horizontal_error_m(lat[r], lon[r], lat_t[r], lon_t[r]))
    return {n: np.concatenate(v) if v else np.zeros(0) for n, v in out.items()}


def one_seed(days: float, seed: int) -> dict[str, dict[str, np.ndarray]]:
    mission = simulate_mission(days, seed)
    records = concat_segments([(s.name, s.flight.columns["m_present_time"], s.flight.columns) for s in mission.segments])
    truth = Truth(mission.truth, mission.truth_currents)
    lat_t, lon_t = truth_positions(mission.truth, records.time_s)
    out = {}
    for method in ("linear", "surface", "smoother"):
        res = navigate(records, NavParams(method=method))
        traj = res.trajectory
        under = (traj["phase"] == "underwater").to_numpy()
        per_dive = pd.DataFrame(res.report["per_dive"])
        err = truth_errors(res, records.time_s, truth)  # the figures `gliderlog evaluate` gives a simulated mission
        out[method] = {
            "pos": err["pos_m"],
            "cur": err["current_mps"],
            "pred": per_dive["prediction_error_m"].to_numpy(float),
            "now": nowcast_errors(records, mission.truth, res.fixes, method),
        }
        if method == "smoother":  # its posterior: the share of records / dives within 1 sigma
            out[method]["lag"] = lagged_errors(records, lat_t, lon_t, res)
            pos_err = traj["pos_err_m"].to_numpy(float)[under]
            c = res.currents
            t_mid = c["time_uv"].to_numpy()
            tc = mission.truth_currents
            idx = np.clip(np.searchsorted(tc["t_start"].to_numpy(), t_mid, side="right") - 1, 0, None)
            cerr = np.hypot(c["u_mps"].to_numpy(float) - tc["u_mps"].to_numpy()[idx],
                            c["v_mps"].to_numpy(float) - tc["v_mps"].to_numpy()[idx])
            out[method]["pos_in"] = out[method]["pos"] <= pos_err
            out[method]["cur_in"] = (cerr <= c["err_mps"].to_numpy(float))[np.isfinite(cerr)]
            given = np.array(res.report["smoother"]["err_given_calibration_mps"], float)
            out[method]["cur_in_given"] = (cerr <= given)[np.isfinite(cerr)]
            s = res.report["smoother"]
            out[method]["cal"] = np.array([[s["compass_bias_deg"] - np.degrees(mission.params["compass_bias_rad"]),
                                            s["compass_bias_err_deg"],
                                            s["speed_factor"] * mission.params["speed_scale"] - 1, s["speed_factor_err"]]])
        if method == "surface":  # raw DR and the glider's own figures do not depend on the method
            lat_dr, lon_dr = enu_m_to_geodetic(traj["dr_east_m"].to_numpy(), traj["dr_north_m"].to_numpy(), *res.origin)
            out["raw DR"] = {
                "pos": horizontal_error_m(lat_dr, lon_dr, lat_t, lon_t)[under],
                "cur": current_error(res.currents, mission.truth_currents, "", ""),
                "pred": per_dive["closing_error_m"].to_numpy(float),
            }
            glat = nmea_to_deg(ffill(records.get("m_lat")))
            glon = nmea_to_deg(ffill(records.get("m_lon")))
            out["glider m_lat/m_lon"] = {
                "pos": horizontal_error_m(glat, glon, lat_t, lon_t)[under],
                "cur": current_error(res.currents, mission.truth_currents, "glider_u_mps", "glider_v_mps"),
                "pred": per_dive["glider_ini_err_m"].to_numpy(float),
            }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=float, default=10)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    args = ap.parse_args()
    pooled: dict[str, dict[str, list]] = {}
    for seed in args.seeds:
        for name, figs in one_seed(args.days, seed).items():
            for k, v in figs.items():
                pooled.setdefault(name, {}).setdefault(k, []).append(v)
    print(f"{len(args.seeds)} seeds x {args.days:g} days, default simulated errors")
    print(f"{'estimator':20s} {'RMS m':>8s} {'p95 m':>8s} {'max m':>8s} {'current RMS cm/s':>17s} {'prediction median m':>20s}"
          f" {'nowcast median m':>17s} {'nowcast RMS m':>14s}")
    for name in ("raw DR", "glider m_lat/m_lon", "linear", "surface", "smoother"):
        pos = np.concatenate(pooled[name]["pos"])
        pos = pos[np.isfinite(pos)]
        cur = np.concatenate(pooled[name]["cur"])
        pred = np.concatenate(pooled[name]["pred"])
        pred = pred[np.isfinite(pred)]
        now = np.concatenate(pooled[name]["now"]) if "now" in pooled[name] else np.zeros(0)
        now = now[np.isfinite(now)]
        nowcast = f"{np.median(now):17.1f} {np.sqrt(np.mean(now ** 2)):14.1f}" if len(now) else f"{'n/a':>17s} {'n/a':>14s}"
        print(f"{name:20s} {np.sqrt(np.mean(pos ** 2)):8.1f} {np.percentile(pos, 95):8.1f} {pos.max():8.1f} "
              f"{100 * np.sqrt(np.mean(cur ** 2)):17.2f} {np.median(pred):20.1f} {nowcast}")
    sm = pooled["smoother"]
    lagged = []
    for n in LAGS:
        e = np.concatenate([d[n] for d in sm["lag"]])
        e = e[np.isfinite(e)]
        lagged.append(f"{n}: {np.sqrt(np.mean(e ** 2)):.1f} / {np.percentile(e, 95):.1f} / {e.max():.1f}")
    print("smoother lagged, the track as given N surfacings after its dive (RMS / p95 / max m): N = " + "; ".join(lagged))
    print(f"smoother posterior: {100 * np.mean(np.concatenate(sm['pos_in'])):.0f} % of underwater records within "
          f"1 pos_err_m, {100 * np.mean(np.concatenate(sm['cur_in'])):.0f} % of dives within 1 err_mps, "
          f"{100 * np.mean(np.concatenate(sm['cur_in_given'])):.0f} % within 1 err_mps given the calibration "
          "(report.json: err_given_calibration_mps)")
    for seed, (db, sb, dk, sk) in zip(args.seeds, np.concatenate(sm["cal"])):
        print(f"  seed {seed}: compass bias error {db:+.2f} deg (posterior 1-sigma {sb:.2f}), "
              f"speed factor x true scale - 1 {100 * dk:+.2f} % (1-sigma {100 * sk:.2f} %)")


if __name__ == "__main__":
    main()
