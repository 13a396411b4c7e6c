"""Benchmark: the whole pipeline on a simulated deployment, every figure a ratio measured in one run.

    python benchmarks/end_to_end.py [--days 30 90] [--rounds 2] [--extra-sensors 1650] [--work DIR] [--python NAME=PY]...

For each mission length (the shared simulated deployment, `WORK/sim<days>d-<extra>x`, made
once: lean logs, or with `--extra-sensors 1650` flight logs as wide as real full-resolution ones), per round and in this order, so that every step sees the same machine load as its baseline:

* bare decode: `xarray_dbd.read_dbd_file` over every binary in one process (the baseline), and the
  same with glibc keeping its freed heap between files as ingest's workers do (what decoding costs
  without the page faults of glibc's defaults);
* `gliderlog ingest`;
* `gliderlog process` with the default pipeline (navigation `smoother`), then with method `surface`,
  then the default with `[ingest] raw_compression = "zstd"` (raw Parquet size against the input);
* a `watch --once` pass that adds the last segment (flight + science file) to an output folder
  already watched with all the others (restored before each round), then a pass with nothing new;
  the same pass with method `surface` (whose corrections are local, so its replay windows are
  copied); the segment's flight log alone, then its science log in a pass of its own (which keeps
  navigation: navigation reads no science log);
* writing the replay MCAP alone (`deployment_to_mcap`, from scratch) and `gliderlog view --save`.

Prints medians, each step's ratio to the bare decode (pooled over every code's runs of it where
they all decode with one xarray-dbd: it runs no gliderlog code), the watch pass against a full `process`,
`view --save` against writing the MCAP, and the peak RSS of each step's process tree.
`--python NAME=PY` (repeatable) runs gliderlog with the given interpreters (e.g. another
checkout's virtual environment, for the code before a change), each step for each in turn. Not a test: timings on shared machines are
noisy; read the ratios, and the load printed with them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import WORK, checkout_env, interpreters, positive, run, simulated_mission  # noqa: E402

from gliderlog.ingest.base import kind_of_ext  # noqa: E402
BARE = r"""
import sys, time, xarray_dbd
files, cache = sys.argv[2:], sys.argv[1]
n = 0
for f in files:
    n += xarray_dbd.read_dbd_file(f, cache_dir=cache)["n_records"]
print(n)
"""
# the same decode with the heap kept between files (gliderlog.allocator.keep_freed_heap, which ingest's
# workers call), set here through ctypes so that any code's interpreter runs it: the baseline without
# the page faults that glibc's defaults cost a file-after-file decode
BARE_KEPT = "import ctypes; ctypes.CDLL(None).mallopt(-3, 32 << 20); ctypes.CDLL(None).mallopt(-1, 64 << 20)\n" + BARE
MCAP_ALONE = r"""
import inspect, json, sys
from pathlib import Path
from gliderlog.pipeline import load_pipeline
from gliderlog.replay.build import deployment_to_mcap
dep = Path(sys.argv[1]); config = load_pipeline()
kw = {"reuse": False} if "reuse" in inspect.signature(deployment_to_mcap).parameters else {}
deployment_to_mcap(dep, sensors=list(config["replay"]["sensors"]), report=json.loads((dep / "report.json").read_text()),
                   pipeline=config, **kw)
"""


def segment_number(path: Path) -> tuple[int, ...]:
    """(year, day, mission, segment) from the long name `<glider>-<year>-<day>-<mission>-<segment>`."""
    return tuple(int(x) for x in path.stem.rsplit("-", 4)[1:])


def place(src: Path, inbox: Path) -> None:
    dest = inbox / src.name
    dest.unlink(missing_ok=True)
    try:
        os.link(src, dest)
    except OSError:
        shutil.copy2(src, dest)


def deployment(out: Path) -> Path:
    [d] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return d


def du(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


class Steps:
    """Times and peak RSS per (code, step), over rounds."""

    def __init__(self, cwd: Path, env: dict | None):
        self.cwd = cwd  # not a checkout: `python -m`/`-c` put the working folder first on sys.path
        self.env = env
        self.wall: dict[tuple[str, str], list[float]] = {}
        self.rss: dict[tuple[str, str], int] = {}

    def run(self, code: str, step: str, cmd: list[str], ok=(0,)) -> None:
        wall, rss, res = run(cmd, cwd=self.cwd, env=self.env)
        assert res.returncode in ok, f"{code} {step}: exit {res.returncode}\n{res.stderr[-3000:]}"
        self.wall.setdefault((code, step), []).append(wall)
        self.rss[code, step] = max(self.rss.get((code, step), 0), rss)
        print(f"    {code:>6s} {step}: {wall:.2f} s, {rss / 2**20:.0f} MiB", flush=True)

    def median(self, code: str, step: str) -> float:
        return statistics.median(self.wall[code, step])

    def has(self, code: str, step: str) -> bool:
        return (code, step) in self.wall


def knows_zstd(py: str, cwd: Path, env: dict | None) -> bool:
    _, _, res = run([py, "-c", "from gliderlog.pipeline import load_pipeline; print('raw_compression' in load_pipeline()['ingest'])"],
                    cwd=cwd, env=env)
    return res.stdout.strip() == "True"


def decoder_of(py: str, cwd: Path, env: dict | None) -> str:
    """The xarray-dbd an interpreter decodes with (its version and where it lives)."""
    _, _, res = run([py, "-c", "import xarray_dbd; print(xarray_dbd.__version__, xarray_dbd.__file__)"], cwd=cwd, env=env)
    return res.stdout.strip()


def mission_bench(codes: dict[str, str], env: dict | None, days: float, rounds: int, work: Path, extra: int = 0) -> None:
    """`env`: the environment of every command (this checkout's, or None for `--python` interpreters)."""
    sim = simulated_mission(work, days, extra)
    cache = sim / "cache"
    logs = sorted((p for p in (sim / "dbd").iterdir() if p.is_file()), key=lambda p: (segment_number(p), p.suffix))
    last = max(segment_number(p) for p in logs)
    new = [p for p in logs if segment_number(p) == last]
    assert len(new) == 2, new  # its flight and science file
    size_in = sum(p.stat().st_size for p in logs)
    tag = f"{days:g}d"
    pipelines = {}
    for name, text in (("surface", '[navigation]\nmethod = "surface"\n'), ("zstd", '[ingest]\nraw_compression = "zstd"\n')):
        pipelines[name] = work / f"e2e-{name}.toml"
        pipelines[name].write_text(text)
    scratch = cache  # the simulator's caches are plain <crc>.cac files, as the decoder wants them
    zstd = {code: knows_zstd(py, work, env) for code, py in codes.items()}

    # an inbox watched with every segment but the last, by each code
    inbox = work / f"e2e-inbox-{tag}"
    shutil.rmtree(inbox, ignore_errors=True)
    inbox.mkdir(parents=True)
    for p in logs:
        if segment_number(p) != last:
            place(p, inbox)

    def watch(py, o, variant="default"):
        extra = ["--pipeline", str(pipelines[variant])] if variant in pipelines else []
        return [py, "-m", "gliderlog", "watch", str(inbox), "--out", str(o), "--once", "--settle", "0",
                "--cache-dir", str(cache), "--quiet", *extra]

    for code, py in codes.items():
        for variant in ("default", "surface"):
            watched = work / f"e2e-watched-{variant}-{tag}-{code}"
            shutil.rmtree(watched, ignore_errors=True)
            wall, rss, res = run(watch(py, watched, variant), cwd=work, env=env)
            assert res.returncode == 0, res.stderr[-3000:]
            print(f"  {tag} {code}: first watch pass ({variant}) over {len(logs) - 2} files {wall:.1f} s", flush=True)

    s = Steps(work, env)
    outs = {(c, k): work / f"e2e-{k}-{tag}-{c}" for c in codes
            for k in ("ingest", "default", "surface", "zstd", "watch-default", "watch-surface", "watch-split")}
    flight_science = [str(p) for p in logs if p.suffix in (".dbd", ".ebd")]
    for r in range(rounds):
        print(f"  round {r + 1} (load {os.getloadavg()[0]:.1f})", flush=True)
        for code, py in codes.items():  # each step for every code in turn: the same load for both
            s.run(code, "bare decode", [py, "-c", BARE, str(scratch), *flight_science])
        for code, py in codes.items():
            s.run(code, "bare decode, heap kept", [py, "-c", BARE_KEPT, str(scratch), *flight_science])
        for code, py in codes.items():
            shutil.rmtree(outs[code, "ingest"], ignore_errors=True)
            s.run(code, "ingest", [py, "-m", "gliderlog", "ingest", str(sim / "dbd"), "--out", str(outs[code, "ingest"]),
                                   "--cache-dir", str(cache), "--quiet"])
        for k in ("default", "surface", "zstd"):
            for code, py in codes.items():
                if k == "zstd" and not zstd[code]:
                    continue
                shutil.rmtree(outs[code, k], ignore_errors=True)
                extra = ["--pipeline", str(pipelines[k])] if k in pipelines else []
                s.run(code, f"process ({k})", [py, "-m", "gliderlog", "process", str(sim / "dbd"), "--out",
                                               str(outs[code, k]), "--cache-dir", str(cache), "--quiet", *extra])
        for variant in ("default", "surface"):
            for code, py in codes.items():
                out = outs[code, f"watch-{variant}"]
                shutil.rmtree(out, ignore_errors=True)
                shutil.copytree(work / f"e2e-watched-{variant}-{tag}-{code}", out, symlinks=True)
                for p in new:
                    place(p, inbox)
                s.run(code, f"watch pass adding a segment ({variant})", watch(py, out, variant))
                if variant == "default":
                    s.run(code, "watch pass, nothing new", watch(py, out))
                for p in new:
                    (inbox / p.name).unlink()
        for code, py in codes.items():  # the segment's flight log in one pass, its science log in the next
            out = outs[code, "watch-split"]
            shutil.rmtree(out, ignore_errors=True)
            shutil.copytree(work / f"e2e-watched-default-{tag}-{code}", out, symlinks=True)
            [science] = [p for p in new if kind_of_ext(p.suffix[1:]) == "science"]
            [flight] = [p for p in new if p is not science]
            place(flight, inbox)
            s.run(code, "watch pass, its flight log only", watch(py, out))
            place(science, inbox)
            s.run(code, "watch pass, then its science log", watch(py, out))
            for p in new:
                (inbox / p.name).unlink()
        for code, py in codes.items():
            s.run(code, "replay MCAP alone", [py, "-c", MCAP_ALONE, str(deployment(outs[code, "default"]))])
        for code, py in codes.items():
            s.run(code, "view --save", [py, "-m", "gliderlog", "view", str(deployment(outs[code, "default"])), "--save",
                                        str(work / f"e2e-{tag}-{code}.rrd")])

    # The bare decode runs no gliderlog code: where every interpreter decodes with the same
    # xarray-dbd, its runs are one baseline (this machine's noise put 12 % between two codes' runs of it)
    pooled = len({decoder_of(py, work, env) for py in codes.values()}) == 1
    bare_runs = [w for code in codes for w in s.wall[code, "bare decode"]]
    bare = {code: statistics.median(bare_runs) if pooled else s.median(code, "bare decode") for code in codes}
    print(f"\n{tag}: {len(logs)} files, {size_in / 1e6:.0f} MB in; load {os.getloadavg()[0]:.1f} at the end; "
          f"medians of {rounds}; x bare = this step / "
          + ("the bare decode's median over every code's runs (one xarray-dbd)" if pooled else
             "the same code's bare decode in the same rounds"))
    steps = list(dict.fromkeys(step for _, step in s.wall))
    print(f"{'step':30s}" + "".join(f" {code + ' s':>9s} {'x bare':>7s} {'RSS MiB':>8s}" for code in codes))
    for step in steps:
        row = f"{step:30s}"
        for code in codes:
            if s.has(code, step):
                m = s.median(code, step)
                row += f" {m:9.2f} {m / bare[code]:7.2f} {s.rss[code, step] / 2**20:8.0f}"
            else:
                row += f" {'-':>9s} {'-':>7s} {'-':>8s}"
        print(row)
    for code in codes:
        for variant in ("default", "surface"):
            full = s.median(code, f"process ({variant})")
            got, want = deployment(outs[code, f"watch-{variant}"]), deployment(outs[code, variant])
            same = all((got / "navigation" / f"{t}.parquet").read_bytes() == (want / "navigation" / f"{t}.parquet").read_bytes()
                       for t in ("trajectory", "currents"))
            same_mcap = (got / "replay" / f"{got.name}.mcap").read_bytes() == (want / "replay" / f"{want.name}.mcap").read_bytes()
            print(f"{code}: watch pass adding a segment / process ({variant}) = "
                  f"{s.median(code, f'watch pass adding a segment ({variant})') / full:.3f} (aim <= 0.1); "
                  f"watched navigation tables byte-equal to process: {same}, MCAP: {same_mcap}")
        print(f"{code}: watch pass bringing only a science log / process (default) = "
              f"{s.median(code, 'watch pass, then its science log') / s.median(code, 'process (default)'):.3f}")
        print(f"{code}: view --save / replay MCAP alone = "
              f"{s.median(code, 'view --save') / s.median(code, 'replay MCAP alone'):.2f} (aim <= 1)")
        full = s.median(code, "process (default)")
        lz4 = du(deployment(outs[code, "default"]) / "raw")
        line = f"{code}: raw Parquet / input: lz4 {lz4 / size_in:.2f}"
        if zstd[code]:
            z = du(deployment(outs[code, "zstd"]) / "raw")
            line += f", zstd {z / size_in:.2f} (process with zstd / with lz4: {s.median(code, 'process (zstd)') / full:.2f})"
        print(line)
    print(flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=positive(float), nargs="+", default=[30, 90], help="mission lengths (default: %(default)s)")
    ap.add_argument("--rounds", type=positive(int), default=2, help="rounds of every step (default: %(default)s)")
    ap.add_argument("--work", type=Path, default=WORK, help="work folder, kept between runs (default: %(default)s)")
    ap.add_argument("--extra-sensors", type=int, default=0,
                    help="pad the flight logs with this many rarely updated sensors (1650: the width of a real "
                         "full-resolution .dbd, as benchmarks/ingest.py); default 0, the simulator's lean logs")
    ap.add_argument("--python", action="append", metavar="NAME=PY",
                    help="an interpreter that runs its own installed gliderlog, e.g. before=../main/.venv/bin/python "
                         "(PY on PATH or from the current folder); several are measured side by side, step by step "
                         "(default: this interpreter on this checkout, as 'this')")
    args = ap.parse_args()
    codes = interpreters(ap, args.python) or {"this": sys.executable}
    env = None if args.python else checkout_env()
    args.work = args.work.resolve()
    args.work.mkdir(parents=True, exist_ok=True)
    print(f"gliderlog run by {codes}; {os.cpu_count()} CPUs; load {os.getloadavg()}", flush=True)
    for code, py in codes.items():
        _, _, res = run([py, "-c", "import gliderlog; print(gliderlog.__file__)"], cwd=args.work, env=env)
        print(f"  {code}: {res.stdout.strip()}", flush=True)
    for days in args.days:
        mission_bench(codes, env, days, args.rounds, args.work, args.extra_sensors)

if __name__ == "__main__":
    main()
