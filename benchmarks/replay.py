"""Benchmark: writing the replay MCAP and `view --save`, next to ingesting the same deployment.

    python benchmarks/replay.py [--days 30] [--work bench_out]

Uses the simulated deployment of benchmarks/navigation.py (generated if absent): times
`gliderlog ingest`, then navigation, then `deployment_to_mcap` (the replay stage alone) and
`gliderlog view --save` (MCAP -> laid-out .rrd), and prints messages/s. Not a test.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import ingested, run, simulated_mission  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=float, default=30)
    ap.add_argument("--work", type=Path, default=REPO / "bench_out")
    args = ap.parse_args()

    from gliderlog.pipeline import load_pipeline, nav_params, raw_to_navigation
    from gliderlog.replay.build import deployment_to_mcap
    import rerun.chunk as rc

    deployment, ingest_s = ingested(simulated_mission(args.work, args.days), args.work / "replay-bench-out")
    config = load_pipeline()
    t = time.perf_counter()
    raw_to_navigation(deployment, nav_params(config))
    nav_s = time.perf_counter() - t
    import json

    report = json.loads((deployment / "report.json").read_text())
    t = time.perf_counter()
    mcap = deployment_to_mcap(deployment, sensors=list(config["replay"]["sensors"]), pipeline=config)
    mcap_s = time.perf_counter() - t
    messages = rc.McapReader(mcap).info().message_count
    rrd = args.work / "replay-bench.rrd"
    view_s, view_rss, res = run([sys.executable, "-m", "gliderlog", "view", str(deployment), "--save", str(rrd)])
    assert res.returncode == 0, res.stderr
    print(f"deployment: {report['counts']['files']} files, {report['counts']['records']} records")
    print(f"{'step':34s} {'seconds':>8s} {'messages/s':>12s}")
    print(f"{'gliderlog ingest':34s} {ingest_s:8.2f}")
    print(f"{'navigation':34s} {nav_s:8.2f}")
    print(f"{'replay MCAP ({:,} messages, {:.0f} MB)'.format(messages, mcap.stat().st_size / 1e6):34s} {mcap_s:8.2f} {messages / mcap_s:12.3g}")
    print(f"{'gliderlog view --save (.rrd)':34s} {view_s:8.2f} {messages / view_s:12.3g}   peak RSS {view_rss / 2**20:.0f} MiB")
    print(f"MCAP writing / ingest = {mcap_s / ingest_s:.2f}")


if __name__ == "__main__":
    main()
