"""Benchmark: fleet throughput of `gliderlog process` on the local and the Dask executor.

    python benchmarks/fleet.py [--deployments 4] [--days 3] [--workers 1 2] [--work DIR]

A small fleet (N simulated deployments of different gliders, made once) is processed from
scratch with each executor and worker count, side by side in one run: `--executor local
--workers W`, and `--executor dask` on a distributed.LocalCluster of W single-threaded worker
processes started beforehand (as `dask scheduler` / `dask worker` would be on a cluster), so its
start-up is not counted. Prints files/s, MB/s and deployments/min, the speed against local with
the fewest workers given, and the peak RSS of the command's process tree (local only: the Dask
workers are not its children). The per-unit cost that decides how far a cluster scales is in the
README, "Fleet". Not a test.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import WORK, checkout_env, positive, run  # noqa: E402


def fleet(work: Path, n: int, days: float) -> Path:
    from gliderlog.simulate.files import simulate_to_folder

    root = work / f"fleet{n}x{days:g}d"
    for k in range(n):
        folder = root / f"glider{k}"
        if not (folder / "truth.parquet").exists():
            shutil.rmtree(folder, ignore_errors=True)  # a run killed mid-way: the simulator writes only into a new folder
            print(f"simulating {folder} ...", flush=True)
            simulate_to_folder(folder, days=days, seed=100 + k, glider=f"sim_unit_{k:02d}")
    return root


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--deployments", type=positive(int), default=4, help="default: %(default)s")
    ap.add_argument("--days", type=positive(float), default=3.0, help="default: %(default)s")
    ap.add_argument("--workers", type=positive(int), nargs="+", default=[1, 2], help="default: %(default)s")
    ap.add_argument("--work", type=Path, default=WORK, help="default: %(default)s")
    args = ap.parse_args()
    env = checkout_env()  # the LocalCluster's workers, started from here, get it from our sys.path
    root = fleet(args.work, args.deployments, args.days)
    logs = [p for p in root.rglob("*") if p.is_file() and p.suffix.lower()[1:] in {"dbd", "ebd", "dcd", "ecd"}]
    mb = sum(p.stat().st_size for p in logs) / 1e6
    rows = []
    for workers in args.workers:
        for executor in ("local", "dask"):
            out = args.work / f"fleet_out_{executor}{workers}"
            shutil.rmtree(out, ignore_errors=True)
            cmd = [sys.executable, "-m", "gliderlog", "process", str(root), "--out", str(out), "--quiet",
                   "--executor", executor]
            if executor == "local":
                cmd += ["--workers", str(workers)]
                wall, peak, res = run(cmd, env=env)
            else:
                from distributed import LocalCluster

                with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
                    wall, _, res = run(cmd + ["--scheduler", c.scheduler_address], env=env)
                peak = None  # the work is in the cluster's workers, which the command's tree does not hold
            assert res.returncode == 0, res.stderr[-2000:]
            rows.append((executor, workers, wall, peak))
            print(f"{executor:5} {workers} worker(s): {wall:6.1f} s", flush=True)
    fewest = min(args.workers)
    base = next(w for e, n, w, _ in rows if e == "local" and n == fewest)
    print(f"\n{args.deployments} deployments x {args.days:g} days, {len(logs)} files, {mb:.0f} MB; peak RSS of the "
          "command's process tree, n/a for dask (its workers are the cluster's processes, not the command's children)")
    print(f"| executor | workers | seconds | files/s | MB/s | deployments/min | speed vs local x{fewest} | peak RSS (MiB) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for executor, workers, wall, peak in rows:
        print(f"| {executor} | {workers} | {wall:.1f} | {len(logs) / wall:.1f} | {mb / wall:.1f} | "
              f"{60 * args.deployments / wall:.1f} | {base / wall:.2f} | {'n/a' if peak is None else f'{peak / 2**20:.0f}'} |")


if __name__ == "__main__":
    main()
