"""SIGKILL during `gliderlog process` and `gliderlog ingest` (README, Bad input: "Every output is
written under a temporary name and renamed into place, so a killed or failed run leaves earlier
outputs whole").

A 1-day simulated mission (14 files) is processed once uninterrupted (the reference, and its time).
Then `python -m gliderlog <command>` runs as a subprocess in its own session and its whole process
group (the pass and any workers) gets SIGKILL at seeded random moments, one in each third of the
reference time, either into an empty --out or over a --out holding the reference's outputs. After
each kill: every output present is whole (each Parquet reads completely, report.json is valid JSON,
the MCAP reads to its end); over earlier outputs, every one of them is still there and equal to the
reference (a re-run writes the same content, so "equal or replaced whole" is "equal"); and one more
run completes to outputs equal to the reference. GLIDERLOG_KILL_SEED=<seed> replays the kill moments (as
fractions of the reference run's time) that a failure message names."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gliderlog.cli import main
from tests.outputs_check import assert_same_outputs, read_whole, visible_files

REPO = Path(__file__).resolve().parents[1]
TRIALS = 3


@pytest.fixture(scope="module")
def mission(tmp_path_factory) -> Path:
    sim = tmp_path_factory.mktemp("kill_sim")
    assert main(["simulate", "--out", str(sim), "--days", "1", "--seed", "5", "--quiet"]) == 0
    return sim


def _cmd(command: str, sim: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "gliderlog", command, str(sim), "--out", str(out), "--quiet"]


@pytest.fixture(scope="module")
def references(mission, tmp_path_factory) -> dict[str, tuple[Path, float]]:
    """Per command: its uninterrupted output folder and how long the subprocess took."""
    refs = {}
    for command in ("process", "ingest"):
        out = tmp_path_factory.mktemp(f"kill_ref_{command}")
        t = time.perf_counter()
        res = subprocess.run(_cmd(command, mission, out), cwd=REPO, capture_output=True, text=True)
        refs[command] = (out, time.perf_counter() - t)
        assert res.returncode == 0, res.stderr
    return refs


def _check_whole(out: Path) -> None:
    for name in visible_files(out):
        read_whole(out / name)  # raises on a half-written Parquet, JSON or MCAP


@pytest.mark.parametrize("over_earlier", [False, True], ids=["into_empty_out", "over_earlier_outputs"])
@pytest.mark.parametrize("command", ["process", "ingest"])
def test_a_killed_run_leaves_whole_outputs_and_a_rerun_completes(mission, references, tmp_path, command, over_earlier):
    ref, t_ref = references[command]
    seed = int(os.environ.get("GLIDERLOG_KILL_SEED", random.SystemRandom().randrange(2**32)))
    rng = random.Random(seed)
    delays = [(k + rng.random()) / TRIALS * t_ref for k in range(TRIALS)]
    replay = (f"GLIDERLOG_KILL_SEED={seed}; SIGKILL after (s): " + ", ".join(f"{d:.3f}" for d in delays)
              + f" of an uninterrupted {t_ref:.2f} s")
    failures = []
    for i, delay in enumerate(delays):
        out = tmp_path / f"kill{i}"
        if over_earlier:
            shutil.copytree(ref, out)
        proc = subprocess.Popen(_cmd(command, mission, out), cwd=REPO, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        where = f"trial {i}, SIGKILL after {delay:.3f} s"
        stage = "killing"
        try:
            time.sleep(delay)
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            stage = "after the kill, an output present is not whole"
            if out.exists():
                _check_whole(out)
            if over_earlier:  # nothing earlier lost or half-written
                stage = "after the kill, an earlier output is missing or not what it was"
                assert_same_outputs(out, ref, files=visible_files(ref))
            stage = "the re-run"
            res = subprocess.run(_cmd(command, mission, out), cwd=REPO, capture_output=True, text=True)
            assert res.returncode == 0, f"exited {res.returncode}: {res.stderr[-1000:]}"
            stage = "after the re-run, outputs differ from the uninterrupted run's"
            assert_same_outputs(out, ref)
        except Exception as exc:  # every trial runs; all failures are reported together
            failures.append(f"{where}: {stage}: {type(exc).__name__}: {exc}")
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            shutil.rmtree(out, ignore_errors=True)
    assert not failures, f"{len(failures)} of {TRIALS} trials failed ({replay}):\n" + "\n".join(failures)
