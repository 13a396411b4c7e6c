"""Regenerate docs/navigation.png: `python docs/navigation_figure.py` (needs matplotlib: `pip install -e '.[docs]'`).

Simulates 3 days (seed 1, the simulator's default errors), processes them twice with the real
command line (the default `smoother`, then `method = "linear"`, the reference method), and draws
what the README's Navigation section says in numbers: the tracks of a few dives against the truth,
each method's underwater error against the truth over the deployment with the smoother's own
`pos_err_m`, and every dive's current against the one the glider flew through, with `err_mps`.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pymap3d  # noqa: E402

from gliderlog.evaluate.truth import horizontal_error_m, truth_positions  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DAYS, SEED = 3, 1
WINDOW_M = 800.0  # the map's width
COLOURS = {"truth": "black", "smoother": "tab:blue", "linear": "tab:orange"}


def _gliderlog(*args) -> None:
    subprocess.run([sys.executable, "-m", "gliderlog", *map(str, args), "--quiet"], check=True)


def _nav(out: Path, table: str) -> pd.DataFrame:
    (folder,) = [p for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")]
    return pd.read_parquet(folder / "navigation" / f"{table}.parquet")


def _seconds(col: pd.Series) -> np.ndarray:
    return col.astype("int64").to_numpy() / 1e9


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _gliderlog("simulate", "--out", tmp / "sim", "--days", DAYS, "--seed", SEED)
        (tmp / "linear.toml").write_text('[navigation]\nmethod = "linear"\n')
        _gliderlog("process", tmp / "sim", "--out", tmp / "smoother")
        _gliderlog("process", tmp / "sim", "--out", tmp / "linear", "--pipeline", tmp / "linear.toml")
        truth = pd.read_parquet(tmp / "sim" / "truth.parquet")
        truth_cur = pd.read_parquet(tmp / "sim" / "truth_currents.parquet")
        traj = {m: _nav(tmp / m, "trajectory") for m in ("smoother", "linear")}
        cur = {m: _nav(tmp / m, "currents") for m in ("smoother", "linear")}
        fixes = _nav(tmp / "smoother", "fixes")

    t0 = _seconds(truth["time"])[0]
    lat0, lon0 = float(truth["lat"].iloc[0]), float(truth["lon"].iloc[0])

    def enu(lat, lon):
        e, n, _ = pymap3d.geodetic2enu(np.asarray(lat, float), np.asarray(lon, float), 0.0, lat0, lon0, 0.0)
        return e / 1e3, n / 1e3

    fig = plt.figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1, 1.25))
    ax_map, ax_err, ax_u = fig.add_subplot(grid[:, 0]), fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])

    # errors against the truth, under water (drawn on the right; the map is centred on linear's worst)
    errs, ts_of = {}, {}
    for m in ("linear", "smoother"):
        t = traj[m]
        ts = _seconds(t["time"])
        lat_t, lon_t = truth_positions(truth, ts)
        err = horizontal_error_m(t["lat"].to_numpy(float), t["lon"].to_numpy(float), lat_t, lon_t)
        errs[m] = np.where(t["phase"].to_numpy() == "underwater", err, np.nan)
        ts_of[m] = ts

    # the map: a window round the point where linear errs most, every track through it
    worst = int(np.nanargmax(errs["linear"]))
    dive = int(traj["linear"]["dive"].iloc[worst])
    ce, cn = enu(traj["linear"]["lat"].iloc[worst], traj["linear"]["lon"].iloc[worst])
    half = WINDOW_M / 2e3
    ax_map.plot(*enu(truth["lat"], truth["lon"]), color=COLOURS["truth"], lw=2.4, label="truth")
    for m in ("linear", "smoother"):
        t = traj[m]
        under = (t["phase"].to_numpy() == "underwater")
        e, n = enu(t["lat"], t["lon"])
        ax_map.plot(np.where(under, e, np.nan), np.where(under, n, np.nan), color=COLOURS[m], lw=1.4, label=m)
    f = fixes["valid"].to_numpy(bool)
    ax_map.plot(*enu(fixes["lat"][f], fixes["lon"][f]), "k.", ms=5, label="valid GPS fixes")
    ax_map.set_xlim(ce - half, ce + half)
    ax_map.set_ylim(cn - half, cn + half)
    ax_map.set_aspect("equal")
    ax_map.set_xlabel("east (km)")
    ax_map.set_ylabel("north (km)")
    ax_map.set_title(f"dive {dive}, {WINDOW_M:.0f} m round linear's worst point")
    ax_map.legend(loc="best")

    for m in ("linear", "smoother"):
        days = (ts_of[m] - t0) / 86400
        if m == "smoother":
            t = traj[m]
            sig = np.where(t["phase"].to_numpy() == "underwater", t["pos_err_m"].to_numpy(float), np.nan)
            ax_err.fill_between(days, 0, sig, color=COLOURS[m], alpha=0.25, lw=0, label="smoother pos_err_m (1 sigma)")
        rms = np.sqrt(np.nanmean(errs[m] ** 2))
        ax_err.plot(days, errs[m], color=COLOURS[m], lw=0.8, label=f"{m}: RMS {rms:.0f} m")
    ax_err.set_xlabel("days")
    ax_err.set_ylabel("position error (m)")
    ax_err.set_title("under water, against the truth")
    ax_err.set_ylim(bottom=0)
    ax_err.legend(loc="upper left")

    # per-dive currents, east component and north component
    tc = truth_cur.set_index("dive")
    for comp, style in (("u", "-"), ("v", "--")):
        mid = (_seconds(tc["t_start"]) + _seconds(tc["t_end"])) / 2
        ax_u.plot((mid - t0) / 86400, tc[f"{comp}_mps"] * 100, style, color=COLOURS["truth"], lw=2,
                  label=f"{comp} truth")
        for m in ("linear", "smoother"):
            c = cur[m]
            x = (_seconds(c["time_uv"]) - t0) / 86400
            y = c[f"{comp}_mps"].to_numpy(float) * 100
            e = c["err_mps"].to_numpy(float) * 100 if m == "smoother" else None
            ax_u.errorbar(x, y, yerr=e, fmt="o" if comp == "u" else "s", ms=3.5, color=COLOURS[m], lw=0.8,
                          capsize=2, label=f"{comp} {m}" + (" ± err_mps" if e is not None else ""))
    ax_u.set_xlabel("days")
    ax_u.set_ylabel("depth-averaged current (cm/s)")
    ax_u.set_title("each dive's current: east (u) and north (v)")
    ax_u.legend(loc="best", ncol=2, fontsize="small")

    fig.suptitle(f"gliderlog navigation on a simulated {DAYS}-day mission (seed {SEED}; 5 % speed, 2° compass errors)")
    out = REPO / "docs" / "navigation.png"
    fig.savefig(out, dpi=90)
    print(out)


if __name__ == "__main__":
    main()
