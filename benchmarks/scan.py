"""The scan-plan comparison of the README: the chapter-5 methods against a lawnmower survey and a
TSP tour, on route length and the largest point-to-route distance, on random and clustered sets.

    python benchmarks/scan.py [--points 120] [--seed 0]

Prints a Markdown table (lengths in km; distance as a fraction of the threshold D). --seed fixes
the points and every column but `tsp`: python-tsp's local search draws from Python's unseeded
`random` and stops at a wall-clock budget, so its length varies by a few km from run to run (327
to 335 km on the first row here). Without python-tsp (`pip install 'gliderlog[tsp]'`) that
column is left out, said on stderr.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _measure  # noqa: E402, F401  this checkout's gliderlog

from gliderlog.plan.scan import METHODS, scale_m, scan_route  # noqa: E402

CLUSTERS = 5


def point_sets(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = 40e3  # a 40 km box
    k = CLUSTERS
    centres = rng.uniform(0.15 * side, 0.85 * side, (k, 2))
    return {
        "random": rng.uniform(0, side, (n, 2)),
        "clustered": np.vstack([c + rng.normal(0, 0.04 * side, (n // k, 2)) for c in centres]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=120, help="points in each set (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="default: %(default)s")
    args = ap.parse_args()
    if args.points < CLUSTERS:
        ap.error(f"--points {args.points}: at least {CLUSTERS} (the clustered set has {CLUSTERS} clusters)")
    methods = METHODS + ("lawnmower",)
    if importlib.util.find_spec("python_tsp"):
        methods += ("tsp",)
    else:
        print("python-tsp not installed (pip install 'gliderlog[tsp]'): no tsp column", file=sys.stderr)
    print("| set | D | " + " | ".join(methods) + " |")
    print("| --- | --- | " + " | ".join("---" for _ in methods) + " |")
    for name, p in point_sets(args.points, args.seed).items():
        for fraction in (0.1, 0.2):
            d = fraction * scale_m(p)
            cells = []
            for m in methods:
                t = time.perf_counter()
                r = scan_route(p, d, m)
                cells.append(f"{r.length_m / 1e3:.0f} km / {r.max_distance_m / d:.2f} D ({time.perf_counter() - t:.2f} s)")
            print(f"| {name} ({len(p)}) | {fraction:g} ({d / 1e3:.1f} km) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
