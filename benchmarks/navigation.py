"""Benchmark: navigation throughput on a 30-day mission, next to the ingest time of the same mission.

    python benchmarks/navigation.py [--days 30] [--rounds 5] [--work bench_out]

Ingests the simulated mission once (timed, as `gliderlog ingest`), then times reading the flight
records back (`flight_records`) and `navigate` for each method, best of --rounds. Prints records/s
and navigation time as a fraction of ingest time. Not a test.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import ingested, simulated_mission  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=float, default=30)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--work", type=Path, default=REPO / "bench_out")
    args = ap.parse_args()

    from gliderlog.nav.inputs import flight_records
    from gliderlog.nav.methods import METHODS
    from gliderlog.nav.navigate import NavParams, navigate

    deployment, ingest_s = ingested(simulated_mission(args.work, args.days), args.work / "nav-bench-out")
    raw = deployment / "raw"

    t = time.perf_counter()
    records, _ = flight_records(raw)
    read_s = time.perf_counter() - t
    n = len(records)
    print(f"{n} flight records, {len(records.segment_names)} segments; ingest {ingest_s:.2f} s; reading them back {read_s:.2f} s")
    print(f"{'method':8s} {'navigate s':>10s} {'records/s':>12s} {'(read+navigate)/ingest':>24s}")
    for method in METHODS:
        best = min(_timed(navigate, records, NavParams(method=method)) for _ in range(args.rounds))
        print(f"{method:8s} {best:10.3f} {n / best:12.3g} {(read_s + best) / ingest_s:24.3f}")


def _timed(fn, *a) -> float:
    t = time.perf_counter()
    fn(*a)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
