"""README, What comes out: "A glider's files more than 5 days apart start a new deployment", and
`[ingest] deployment_gap_days` in a pipeline file changes the 5.

Two simulated half-day missions of the same glider (sim_unit_01), written as real Slocum files into
one inbox; the second starts an hour more, or an hour less, than 5 days after the last file of the
first was opened (the headers' fileopen_time, which the rule compares)."""

from __future__ import annotations

from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest

from gliderlog.cli import main
from gliderlog.ingest.slocum_header import fileopen_to_unix, parse_ascii_header
from gliderlog.simulate.files import simulate_to_folder

A_START = datetime(2025, 5, 1, tzinfo=timezone.utc)
FIVE_DAYS = timedelta(days=5)


def _open_times(folder: Path) -> list[float]:
    return sorted(fileopen_to_unix(parse_ascii_header(p.read_bytes())[0]["fileopen_time"]) for p in (folder / "dbd").iterdir())


def _two_missions(inbox: Path, gap: timedelta) -> tuple[str, str]:
    """Mission A, then mission B opening its first file `gap` after A's last file opened; their
    deployment names (glider-YYYYMMDDTHHMM of the first record)."""
    simulate_to_folder(inbox / "a", days=0.5, seed=1, start=A_START.strftime("%Y-%m-%dT%H:%M:%SZ"))
    a_last = datetime.fromtimestamp(_open_times(inbox / "a")[-1], timezone.utc)
    b_start = a_last + gap
    simulate_to_folder(inbox / "b", days=0.5, seed=2, start=b_start.strftime("%Y-%m-%dT%H:%M:%SZ"))
    measured = _open_times(inbox / "b")[0] - _open_times(inbox / "a")[-1]
    assert measured == pytest.approx(gap.total_seconds(), abs=2.0), "the simulator did not open B's first file at its start"
    return f"sim_unit_01-{A_START:%Y%m%dT%H%M}", f"sim_unit_01-{b_start:%Y%m%dT%H%M}"


def _deployments(out: Path) -> list[str]:
    return sorted(d.name for d in out.iterdir() if d.is_dir() and not d.name.startswith("."))


def test_files_more_than_5_days_apart_start_a_new_deployment(tmp_path):
    a, b = _two_missions(tmp_path / "inbox", FIVE_DAYS + timedelta(hours=1))
    assert main(["ingest", str(tmp_path / "inbox"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert _deployments(tmp_path / "out") == [a, b]


def test_files_less_than_5_days_apart_stay_one_deployment(tmp_path):
    a, _ = _two_missions(tmp_path / "inbox", FIVE_DAYS - timedelta(hours=1))
    assert main(["ingest", str(tmp_path / "inbox"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert _deployments(tmp_path / "out") == [a]


@pytest.mark.parametrize("gap_days, gap_hours, split", [(4.9, -1, True), (5.1, +1, False)])
def test_the_pipelines_deployment_gap_days_replaces_the_5(tmp_path, gap_days, gap_hours, split):
    """A 4 d 23 h gap splits under `deployment_gap_days = 4.9` (4 d 21.6 h); a 5 d 1 h gap stays one
    deployment under 5.1 (5 d 2.4 h)."""
    a, b = _two_missions(tmp_path / "inbox", FIVE_DAYS + timedelta(hours=gap_hours))
    pipeline = tmp_path / "gap.toml"
    pipeline.write_text(f"[ingest]\ndeployment_gap_days = {gap_days}\n")
    out = tmp_path / "out"
    assert main(["process", str(tmp_path / "inbox"), "--out", str(out), "--pipeline", str(pipeline), "--quiet"]) == 0
    assert _deployments(out) == ([a, b] if split else [a])
