"""Benchmark: how well the smoother's pos_err_m and err_mps cover its errors on gliders and oceans
other than the simulator's default.

    python benchmarks/coverage.py [--days 6] [--seeds 1 2] [--variants default "0.2 m/s" ...] [--workers 2]

Each variant is the default simulated mission with some knobs changed (`VARIANTS`: the glider's
dive depth, pitch and speed, the currents' strength, surface intervals, GPS, sensor errors). Per
variant and seed: the underwater track's RMS error (m) for `linear` and `smoother`, and the share
of underwater records within 1 `pos_err_m` and of dives within 1 `err_mps` (aim 60-80 %). Not a
test: it shows where the posterior's priors fit and where they do not.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _measure  # noqa: E402, F401  this checkout's gliderlog

from gliderlog.evaluate.truth import Truth, truth_errors, truth_positions  # noqa: E402
from gliderlog.nav.navigate import NavParams, navigate  # noqa: E402
from gliderlog.nav.records import concat_segments  # noqa: E402
from gliderlog.simulate.mission import simulate_mission  # noqa: E402

VARIANTS = {
    "default": {},
    "bias -3 deg, scale -5 %": dict(compass_bias_deg=-3.0, speed_scale_error=-0.05),
    "variation +16.5 deg": dict(mag_var_deg=16.5, compass_bias_deg=3.0),
    "150 m dives, 0.5-1 h": dict(target_depth_m=150.0, dive_hours=(0.5, 1.0)),
    "60 m yos": dict(target_depth_m=60.0, seafloor_m=(200.0, 50.0)),
    "300 m yos": dict(target_depth_m=300.0),
    "1000 m yos": dict(target_depth_m=1000.0, seafloor_m=(1500.0, 200.0)),
    "1000 m, 6-8 h dives": dict(target_depth_m=1000.0, dive_hours=(6.0, 8.0), seafloor_m=(1500.0, 200.0)),
    "pitch 18 deg": dict(pitch_deg=18.0),
    "pitch 35 deg": dict(pitch_deg=35.0),
    "0.2 m/s": dict(speed_mps=0.2),
    "0.4 m/s": dict(speed_mps=0.4),
    "currents x0.5": dict(current_scale=0.5),
    "currents x2.5": dict(current_scale=2.5),
    "1-4 min surfacings": dict(surface_minutes=(1.0, 4.0)),
    "fix every 10 s": dict(gps_interval_s=10.0),
    "no x_dr_state, 3 m offset": dict(log_x_dr_state=False, surface_depth_offset_m=3.0),
    "outliers x5, stale x2": dict(p_outlier=0.05, p_stale=0.6),
}


def one(args) -> dict:
    name, seed, days = args
    m = simulate_mission(days, seed, **VARIANTS[name])
    records = concat_segments([(s.name, s.flight.columns["m_present_time"], s.flight.columns) for s in m.segments])
    truth = Truth(m.truth, m.truth_currents)
    lat_t, _ = truth_positions(m.truth, records.time_s)
    out = {"variant": name, "seed": seed}
    for method in ("linear", "smoother"):
        res = navigate(records, NavParams(method=method))
        err = truth_errors(res, records.time_s, truth)
        out[method] = float(np.sqrt(np.mean(err["pos_m"] ** 2)))
        if method == "smoother":
            tr = res.trajectory
            under = (tr["phase"] == "underwater").to_numpy() & np.isfinite(lat_t)
            out["pos_in"] = float(np.mean(err["pos_m"] <= tr["pos_err_m"].to_numpy(float)[under]))
            c, tc = res.currents, m.truth_currents
            k = np.clip(np.searchsorted(tc["t_start"].to_numpy(), c["time_uv"].to_numpy(), side="right") - 1, 0, None)
            ce = np.hypot(c["u_mps"].to_numpy(float) - tc["u_mps"].to_numpy()[k],
                          c["v_mps"].to_numpy(float) - tc["v_mps"].to_numpy()[k])
            ok = np.isfinite(ce)
            out["cur_in"] = float(np.mean(ce[ok] <= c["err_mps"].to_numpy(float)[ok]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=float, default=6.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS), metavar="VARIANT",
                    help="of (default: all) " + ", ".join(f"'{v}'" for v in VARIANTS).replace("%", "%%"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    jobs = [(v, s, args.days) for v in args.variants for s in args.seeds]
    print(f"{len(args.seeds)} seeds x {args.days:g} days per variant; per seed: track RMS (m), "
          "share within 1 pos_err_m (records) / 1 err_mps (dives)")
    print(f"{'variant':28s} {'linear m':>16s} {'smoother m':>16s} {'pos_err_m':>14s} {'err_mps':>14s}")
    rows: dict[str, list[dict]] = {}
    with ProcessPoolExecutor(args.workers) as ex:
        for r in ex.map(one, jobs):
            rows.setdefault(r["variant"], []).append(r)
            if len(rows[r["variant"]]) == len(args.seeds):
                rs = rows[r["variant"]]

                def col(key, fmt):
                    return " / ".join(fmt.format(x[key]) for x in rs)

                print(f"{r['variant']:28s} {col('linear', '{:.1f}'):>16s} {col('smoother', '{:.1f}'):>16s} "
                      f"{col('pos_in', '{:.0%}'):>14s} {col('cur_in', '{:.0%}'):>14s}", flush=True)


if __name__ == "__main__":
    main()
