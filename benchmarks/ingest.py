"""Benchmark: `gliderlog ingest` against bare `xarray_dbd.read_dbd_file` over the same files.

    python benchmarks/ingest.py [--days 30] [--rounds 3] [--work DIR]

Datasets: a simulated full-resolution deployment (default 30 days, over 300 .dbd/.ebd pairs,
generated once into --work) and the real files in ../shared/real_logs ($GLIDERLOG_REAL_LOGS, as
for the tests; without them their row is left out, said on stderr). For each, the baseline
(one process decoding every binary, all sensors, caches pre-normalised) and the ingest command
run alternately, `--rounds` times each; the medians are printed with their ratio and the peak
RSS of each process tree. Not a test: timings on shared machines are noisy.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import WORK, checkout_env, positive, real_logs, run, simulated_mission  # noqa: E402

BINARY = {p + s for p in "demnst" for s in ("bd", "cd")}

BASELINE = r"""
import sys, time, xarray_dbd
files, cache = sys.argv[2:], sys.argv[1]
t = time.perf_counter(); n = 0
for f in files:
    try:
        n += xarray_dbd.read_dbd_file(f, cache_dir=cache)["n_records"]
    except RuntimeError as exc:  # real files include damaged ones; say so rather than time nothing
        print(f"skipped {f}: {exc}", file=sys.stderr)
print(n, time.perf_counter() - t)
"""


def binaries(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.suffix[1:].lower() in BINARY and "cache" not in p.parts)


def normalised_caches(folder: Path, into: Path) -> None:
    from gliderlog.ingest.cache import materialise

    for c in folder.rglob("*"):
        if c.parent.name.lower() == "cache" and c.suffix.lower() in (".cac", ".ccc"):
            # materialise writes into a folder per source; the decoder here is given one folder
            for plain in materialise(c.stem, c, into).glob("*.cac"):
                shutil.copyfile(plain, into / plain.name)


def bench(label: str, folder: Path, rounds: int, work: Path) -> dict:
    files = binaries(folder)
    size = sum(f.stat().st_size for f in files)
    cache = Path(tempfile.mkdtemp(dir=work, prefix="cache-"))
    normalised_caches(folder, cache)
    base, ours, base_rss, ours_rss = [], [], 0, 0
    for r in range(rounds):
        wall, rss, res = run([sys.executable, "-c", BASELINE, str(cache), *map(str, files)])
        assert res.returncode == 0, res.stderr
        base.append(wall)
        base_rss = max(base_rss, rss)
        out = work / f"out-{label}"
        shutil.rmtree(out, ignore_errors=True)
        wall, rss, res = run([sys.executable, "-m", "gliderlog", "ingest", str(folder), "--out", str(out), "--quiet"],
                             env=checkout_env())
        assert res.returncode in (0, 1), res.stderr
        ours.append(wall)
        ours_rss = max(ours_rss, rss)
        print(f"  {label} round {r + 1}: baseline {base[-1]:.2f} s, ingest {ours[-1]:.2f} s", flush=True)
    shutil.rmtree(cache, ignore_errors=True)
    b, o = statistics.median(base), statistics.median(ours)
    return dict(label=label, files=len(files), mb=size / 1e6, base=b, ours=o, ratio=o / b, base_rss=base_rss, ours_rss=ours_rss)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=positive(float), default=30, help="default: %(default)s")
    ap.add_argument("--rounds", type=positive(int), default=3, help="default: %(default)s")
    ap.add_argument("--extra-sensors", type=int, default=1650,
                    help="pad flight logs to a real full-resolution width (~1700 sensors); 0 for the lean set")
    ap.add_argument("--work", type=Path, default=WORK, help="default: %(default)s")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    sim = simulated_mission(args.work, args.days, args.extra_sensors)
    real = real_logs()
    rows = [bench(f"sim-{args.days:g}d-{args.extra_sensors}x", sim, args.rounds, args.work)]
    if real:
        rows.append(bench("real_logs", real, args.rounds, args.work))
    print()
    print(f"{'dataset':18s} {'files':>6s} {'MB':>7s} {'bare decode s':>14s} {'ingest s':>9s} {'ratio':>6s} {'peak RSS bare':>14s} {'peak RSS ingest':>16s}")
    for r in rows:
        print(f"{r['label']:18s} {r['files']:6d} {r['mb']:7.1f} {r['base']:14.2f} {r['ours']:9.2f} {r['ratio']:6.2f} "
              f"{r['base_rss'] / 2**20:11.0f} MiB {r['ours_rss'] / 2**20:13.0f} MiB")


if __name__ == "__main__":
    main()
