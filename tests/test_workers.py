"""`--workers 1` and `--workers N` write the same outputs (README, Commands: --workers N)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gliderlog.cli import main
from tests.outputs_check import assert_same_outputs, visible_files

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("command", ["ingest", "process"])
def test_one_worker_and_two_write_equal_outputs(tmp_path, command):
    """Every raw and navigation table (values and footer), every MCAP topic (message count and the
    messages' bytes and times), report.json apart from generated_utc."""
    outs = {}
    for n in (1, 2):
        outs[n] = tmp_path / f"workers{n}"
        assert main([command, str(REPO / "sample_logs"), "--out", str(outs[n]), "--workers", str(n), "--quiet"]) == 0
    assert len(visible_files(outs[1])) == 10 + (1 + 3 + 1 if command == "process" else 1)  # raw, report, nav, replay
    assert_same_outputs(outs[2], outs[1])


def test_real_logs_process_equally_with_one_worker_and_two(real_logs, tmp_path):
    """All real deployments, with the two damaged files rejected (exit 1 both times): the same outputs,
    the rejects in the same order in every report."""
    outs = {}
    for n in (1, 2):
        outs[n] = tmp_path / f"workers{n}"
        assert main(["process", str(real_logs), "--out", str(outs[n]), "--workers", str(n), "--quiet"]) == 1
    assert_same_outputs(outs[2], outs[1])
