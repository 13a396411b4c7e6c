"""What the benchmarks share: the checkout they measure, their work folder, the `--python`
interpreters, and the wall time and peak RSS of a command's whole process tree (from /proc)."""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

PAGE = os.sysconf("SC_PAGE_SIZE")
REPO = Path(__file__).resolve().parents[1]
# One per checkout (gitignored): the simulated deployments every script shares are made once, and
# two checkouts benchmarked at the same time on one machine never delete each other's outputs
WORK = REPO / "bench_out"

# Importing this module makes the scripts measure the checkout beside them, not whatever gliderlog
# the interpreter has installed (an editable install of another checkout, say)
sys.path.insert(0, str(REPO))


def positive(kind):
    """An argparse type: a finite number above 0 (0 leaves nothing to measure, inf never ends)."""

    def parse(text: str):
        value = kind(text)
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"{text}: must be a finite number above 0")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in "invalid int value"
    return parse


def checkout_env() -> dict[str, str]:
    """The environment of a subprocess that is to run this checkout's gliderlog (`-m gliderlog` from
    another folder would import the installed one); not for `--python` interpreters, which run their own."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    return env


def interpreters(ap, given: list[str] | None) -> dict[str, str]:
    """NAME -> interpreter for each `--python NAME=PY`, PY found now (on PATH, or against the current
    folder: the scripts run their commands from --work)."""
    codes = {}
    for item in given or []:
        name, eq, py = item.partition("=")
        if not (name and eq and py):
            ap.error(f"--python {item!r}: give NAME=PY, e.g. before=../main/.venv/bin/python")
        # abspath, not resolve: a virtual environment's python is a symlink whose target has no venv
        found = shutil.which(py) if os.sep not in py else (os.path.abspath(py) if shutil.which(py, path="") else None)
        if found is None:
            ap.error(f"--python {item}: no interpreter {py}")
        if name in codes:
            ap.error(f"--python {item}: the name {name} is given twice")
        codes[name] = found
    return codes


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
    # the sum of each process's RSS: pages a forked worker shares with its parent count once per
    # process, so this is an upper bound of the tree's memory (its PSS is lower)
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
    shutil.rmtree(out, ignore_errors=True)
    wall, _, res = run([sys.executable, "-m", "gliderlog", "ingest", str(sim), "--out", str(out), "--quiet"],
                       env=checkout_env())
    assert res.returncode == 0, res.stderr
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return deployment, wall


def real_logs() -> Path | None:
    """The real glider files (../shared/real_logs, or $GLIDERLOG_REAL_LOGS as for the tests), or None,
    said on stderr so that a table without them is not mistaken for one with them."""
    path = Path(os.environ.get("GLIDERLOG_REAL_LOGS", REPO.parent / "shared" / "real_logs"))
    if (path / "PROVENANCE.md").is_file():
        return path
    print(f"real_logs not found at {path}: skipped", file=sys.stderr)
    return None
