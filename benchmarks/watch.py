"""Benchmark: a `gliderlog watch --once` pass that adds one segment, against a full `gliderlog process`.

    python benchmarks/watch.py [--days 30] [--rounds 3] [--work bench_out]

On the shared simulated deployment (`bench_out/sim30d-0x`, 336 segments, made once if absent):

1. times `gliderlog process` over the whole deployment from scratch;
2. fills an inbox with every segment but the last (hard links into the simulated folder), runs one
   `watch --once` pass over it (reported, not the figure of interest) and keeps that output folder;
3. per round: restores that watched folder, drops the last segment (flight + science file) into the
   inbox and times the `watch --once` pass that brings it in (decode two files, re-derive the
   deployment's navigation, report and MCAP); then a pass with nothing new.

Prints the times and the ratio incremental pass / full process (aim: under 0.1), and checks the
incremental result has the trajectory and raw tables of the full run. Not a test.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
from pathlib import Path

import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import run, simulated_mission  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def segment_number(path: Path) -> tuple[int, ...]:
    """(year, day, mission, segment) from the long name `<glider>-<year>-<day>-<mission>-<segment>`."""
    return tuple(int(x) for x in path.stem.rsplit("-", 4)[1:])


def place(src: Path, inbox: Path) -> None:
    dest = inbox / src.name
    try:
        os.link(src, dest)
    except OSError:
        shutil.copy2(src, dest)


def watch(inbox: Path, out: Path, cache: Path) -> tuple[float, str]:
    wall, _, res = run([sys.executable, "-m", "gliderlog", "watch", str(inbox), "--out", str(out), "--once",
                        "--settle", "0", "--cache-dir", str(cache)], cwd=REPO)
    assert res.returncode == 0, res.stderr[-3000:]
    return wall, res.stdout + res.stderr


def deployment(out: Path) -> Path:
    [d] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=float, default=30)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--work", type=Path, default=REPO / "bench_out")
    args = ap.parse_args()

    sim = simulated_mission(args.work, args.days)
    cache = sim / "cache"
    logs = sorted((p for p in (sim / "dbd").iterdir() if p.is_file()), key=lambda p: (segment_number(p), p.suffix))
    numbers = sorted({segment_number(p) for p in logs})
    last = numbers[-1]
    new = [p for p in logs if segment_number(p) == last]
    assert len(new) == 2, new  # its flight and science file

    # 1. one full process
    full_out = args.work / "watch-bench-process"
    shutil.rmtree(full_out, ignore_errors=True)
    process_s, _, res = run([sys.executable, "-m", "gliderlog", "process", str(sim), "--out", str(full_out), "--quiet"], cwd=REPO)
    assert res.returncode == 0, res.stderr[-3000:]
    print(f"{len(numbers)} segments, {len(logs)} files: gliderlog process {process_s:.2f} s", flush=True)

    # 2. an inbox already watched, holding all but the last segment
    inbox, watched = args.work / "watch-bench-inbox", args.work / "watch-bench-watched"
    for d in (inbox, watched):
        shutil.rmtree(d, ignore_errors=True)
    inbox.mkdir(parents=True)
    for p in logs:
        if segment_number(p) != last:
            place(p, inbox)
    first_s, _ = watch(inbox, watched, cache)
    print(f"first watch pass over {len(numbers) - 1} segments: {first_s:.2f} s", flush=True)

    # 3. the pass that adds one segment, and a pass with nothing new
    out = args.work / "watch-bench-out"
    add, idle = [], []
    for _ in range(args.rounds):
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(watched, out, symlinks=True)
        for p in new:
            (inbox / p.name).unlink(missing_ok=True)
            place(p, inbox)
        s, _ = watch(inbox, out, cache)
        add.append(s)
        s, text = watch(inbox, out, cache)
        assert "nothing new" in text.lower(), text[-2000:]
        idle.append(s)
        for p in new:
            (inbox / p.name).unlink()

    # the incremental result holds what the full run holds
    got, want = deployment(out), deployment(full_out)
    assert got.name == want.name, (got.name, want.name)
    raw = lambda d: {p.name: pq.read_metadata(p).num_rows for p in (d / "raw").glob("*.parquet")}  # noqa: E731
    assert raw(got) == raw(want)
    traj = lambda d: pq.read_metadata(d / "navigation" / "trajectory.parquet").num_rows  # noqa: E731
    assert traj(got) == traj(want), (traj(got), traj(want))

    best, med = min(add), statistics.median(add)
    print(f"watch --once adding one segment (flight + science): best {best:.2f} s, median {med:.2f} s of {args.rounds}")
    print(f"watch --once with nothing new: best {min(idle):.2f} s")
    print(f"ratio incremental pass / full process: {best / process_s:.3f} (best), {med / process_s:.3f} (median); aim < 0.1")


if __name__ == "__main__":
    main()
