"""The scan-plan comparison of the README: the chapter-5 methods against a lawnmower survey and a
TSP tour, on route length and the largest point-to-route distance, on random and clustered sets.

    python benchmarks/scan.py [--points 120] [--seed 0]

Prints a Markdown table (lengths in km; distance as a fraction of the threshold D).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gliderlog.plan.scan import METHODS, scale_m, scan_route


def point_sets(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = 40e3  # a 40 km box
    k = 5
    centres = rng.uniform(0.15 * side, 0.85 * side, (k, 2))
    return {
        "random": rng.uniform(0, side, (n, 2)),
        "clustered": np.vstack([c + rng.normal(0, 0.04 * side, (n // k, 2)) for c in centres]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=120)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    methods = METHODS + ("lawnmower", "tsp")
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
