"""Benchmark: peak RSS of `process` and of a `watch --once` pass adding a segment, default pipeline.

    python benchmarks/memory.py [--days 30 90] [--extra-sensors 1650] [--work DIR] [--python NAME=PY]...

The two steps of `end_to_end.py` that issue 12's memory aim is about, alone (end_to_end.py at 90
days takes long): on the shared simulated deployment (lean, or as wide as real full-resolution
logs with `--extra-sensors 1650`), for each interpreter given in turn,
`process` from scratch, then a watch pass adding the last segment (flight + science file) to an
output folder already watched with all the others (from the work folder: a checkout as the
current directory would shadow the interpreter's own gliderlog). Prints wall time, peak RSS of the process tree
and the load, and whether the watched navigation tables are byte-equal to `process`'s.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import WORK, checkout_env, interpreters, positive, run, simulated_mission  # noqa: E402
from end_to_end import place, segment_number  # noqa: E402

MIB = 2**20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=positive(float), nargs="+", default=[30], help="mission lengths (default: %(default)s)")
    ap.add_argument("--work", type=Path, default=WORK, help="work folder, shared with end_to_end.py (default: %(default)s)")
    ap.add_argument("--python", action="append", metavar="NAME=PY",
                    help="an interpreter that runs its own installed gliderlog (PY on PATH or from the current folder); "
                         "repeatable (default: this interpreter on this checkout, as 'this')")
    ap.add_argument("--extra-sensors", type=int, default=0,
                    help="flight logs padded to this many more sensors (1650: a real full-resolution .dbd's width)")
    args = ap.parse_args()
    args.work = args.work.resolve()
    codes = interpreters(ap, args.python) or {"this": sys.executable}
    env = None if args.python else checkout_env()
    for days in args.days:
        sim = simulated_mission(args.work, days, args.extra_sensors)
        cache, tag = sim / "cache", f"{days:g}d-{args.extra_sensors}x"
        logs = sorted((p for p in (sim / "dbd").iterdir() if p.is_file()), key=lambda p: (segment_number(p), p.suffix))
        last = max(segment_number(p) for p in logs)
        inbox = args.work / f"mem-inbox-{tag}"
        for code, py in codes.items():
            common = ["--cache-dir", str(cache), "--quiet"]
            out = args.work / f"mem-process-{tag}-{code}"
            shutil.rmtree(out, ignore_errors=True)
            wall, peak, res = run([py, "-m", "gliderlog", "process", str(sim / "dbd"), "--out", str(out), *common], cwd=args.work, env=env)
            assert res.returncode == 0, res.stderr
            print(f"{tag} {code:8s} process        {wall:7.1f} s  peak RSS {peak / MIB:6.0f} MiB  "
                  f"load {os.getloadavg()[0]:.1f}", flush=True)
            shutil.rmtree(inbox, ignore_errors=True)
            inbox.mkdir(parents=True)
            for p in logs:
                if segment_number(p) != last:
                    place(p, inbox)
            watched = args.work / f"mem-watch-{tag}-{code}"
            shutil.rmtree(watched, ignore_errors=True)
            watch = [py, "-m", "gliderlog", "watch", str(inbox), "--out", str(watched), "--once", "--settle", "0", *common]
            _, _, res = run(watch, cwd=args.work, env=env)
            assert res.returncode == 0, res.stderr
            for p in logs:
                if segment_number(p) == last:
                    place(p, inbox)
            wall, peak, res = run(watch, cwd=args.work, env=env)
            assert res.returncode == 0, res.stderr
            [dep] = [d.name for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
            same = all((out / dep / "navigation" / f).read_bytes() == (watched / dep / "navigation" / f).read_bytes()
                       for f in ("fixes.parquet", "trajectory.parquet", "currents.parquet"))
            print(f"{tag} {code:8s} watch, +1 seg  {wall:7.1f} s  peak RSS {peak / MIB:6.0f} MiB  "
                  f"load {os.getloadavg()[0]:.1f}  navigation byte-equal to process: {same}", flush=True)


if __name__ == "__main__":
    main()
