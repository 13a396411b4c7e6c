"""Wall time and peak RSS of a command's whole process tree, sampled from /proc."""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

PAGE = os.sysconf("SC_PAGE_SIZE")


def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                todo.extend(int(c) for c in Path(f"/proc/{p}/task/{task}/children").read_text().split())
        except OSError:
            pass
    return out


def _rss(pid: int) -> int:
    total = 0
    for p in _tree(pid):
        try:
            total += int(Path(f"/proc/{p}/statm").read_text().split()[1]) * PAGE
        except (OSError, IndexError, ValueError):
            pass
    return total


def run(cmd: list[str], **kw) -> tuple[float, int, subprocess.CompletedProcess]:
    """(wall seconds, peak RSS bytes of the tree, result) for `cmd`."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    peak = [0]

    def sample():
        while proc.poll() is None:
            peak[0] = max(peak[0], _rss(proc.pid))
            time.sleep(0.02)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    out, err = proc.communicate()
    wall = time.perf_counter() - start
    sampler.join()
    return wall, peak[0], subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def simulated_mission(work: Path, days: float, extra_sensors: int = 0) -> Path:
    """The simulated deployment the navigation, replay and watch benchmarks share (made once): lean
    logs, or flight logs padded with `extra_sensors` rarely updated ones (the same folder as
    benchmarks/ingest.py's for the same width)."""
    from gliderlog.simulate.files import simulate_to_folder

    sim = work / f"sim{days:g}d-{extra_sensors}x"
    if not (sim / "truth.parquet").exists():
        shutil.rmtree(sim, ignore_errors=True)  # a run killed mid-way: the simulator writes only into a new folder
        print(f"simulating {days:g} days, {extra_sensors} extra sensors, into {sim} ...", flush=True)
        simulate_to_folder(sim, days=days, seed=30, dive_hours=(1.5, 2.5), extra_sensors=extra_sensors)
    return sim


def ingested(sim: Path, out: Path) -> tuple[Path, float]:
    """`gliderlog ingest sim --out out` from scratch: (the deployment folder, wall seconds)."""
    import shutil
    import sys

    shutil.rmtree(out, ignore_errors=True)
    wall, _, res = run([sys.executable, "-m", "gliderlog", "ingest", str(sim), "--out", str(out), "--quiet"])
    assert res.returncode == 0, res.stderr
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return deployment, wall
