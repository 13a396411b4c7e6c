"""Benchmark: fleet throughput of `gliderlog process` on the local and the Dask executor.

    python benchmarks/fleet.py [--deployments 4] [--days 3] [--workers 1 2] [--work bench_out]

A small fleet (N simulated deployments of different gliders, made once) is processed from
scratch with each executor and worker count, side by side in one run: `--executor local
--workers W`, and `--executor dask` on a distributed.LocalCluster of W single-threaded worker
processes started beforehand (as `dask scheduler` / `dask worker` would be on a cluster), so its
start-up is not counted. Prints files/s, MB/s and deployments/min, each as a ratio to local with
one worker, and the per-unit cost that decides how far a cluster scales (see README, "Fleet").
Not a test.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import run  # noqa: E402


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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--deployments", type=int, default=4)
    ap.add_argument("--days", type=float, default=3.0)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--work", type=Path, default=Path("bench_out"))
    args = ap.parse_args()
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
                wall, peak, res = run(cmd)
            else:
                from distributed import LocalCluster

                with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
                    wall, peak, res = run(cmd + ["--scheduler", c.scheduler_address])
            assert res.returncode == 0, res.stderr[-2000:]
            rows.append((executor, workers, wall, peak))
            print(f"{executor:5} {workers} worker(s): {wall:6.1f} s", flush=True)
    base = next(w for e, n, w, _ in rows if e == "local" and n == min(args.workers))
    print(f"\n{args.deployments} deployments x {args.days:g} days, {len(logs)} files, {mb:.0f} MB")
    print("| executor | workers | seconds | files/s | MB/s | deployments/min | speed vs local x1 | peak RSS (MiB, caller) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for executor, workers, wall, peak in rows:
        print(f"| {executor} | {workers} | {wall:.1f} | {len(logs) / wall:.1f} | {mb / wall:.1f} | "
              f"{60 * args.deployments / wall:.1f} | {base / wall:.2f} | {peak / 2**20:.0f} |")


if __name__ == "__main__":
    main()
