"""Benchmark: navigation throughput on a 30-day mission, next to the ingest time of the same mission.

    python benchmarks/navigation.py [--days 30] [--rounds 5] [--work DIR]

Times, best of --rounds each: `gliderlog ingest` of the simulated mission (a command from scratch,
so its interpreter start and imports included, ~1.4 s here), reading the flight records back
(`flight_records`) and `navigate` for each method (in this process, warm). Prints records/s and
navigation time as a fraction of ingest time. In-process times: no peak RSS. Not a test.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import WORK, ingested, positive, simulated_mission  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=positive(float), default=30, help="default: %(default)s")
    ap.add_argument("--rounds", type=positive(int), default=5, help="default: %(default)s")
    ap.add_argument("--work", type=Path, default=WORK, help="default: %(default)s")
    args = ap.parse_args()

    from gliderlog.nav.inputs import flight_records
    from gliderlog.nav.methods import METHODS
    from gliderlog.nav.navigate import NavParams, navigate

    sim = simulated_mission(args.work, args.days)
    ingests = [ingested(sim, args.work / "nav-bench-out") for _ in range(args.rounds)]
    deployment, ingest_s = ingests[-1][0], min(wall for _, wall in ingests)
    raw = deployment / "raw"
    records, _ = flight_records(raw)
    read_s = min(_timed(flight_records, raw) for _ in range(args.rounds))
    n = len(records)
    print(f"{n} flight records, {len(records.segment_names)} segments; best of {args.rounds}: ingest {ingest_s:.2f} s "
          f"(the command, interpreter start included), reading them back {read_s:.2f} s")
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
