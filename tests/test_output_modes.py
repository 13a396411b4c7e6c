"""Outputs honour the umask (DESIGN.md: readable by the group's other services), for every file
`process` and `watch` leave behind, state included."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _modes(root: Path) -> dict[str, int]:
    return {p.relative_to(root).as_posix(): stat.S_IMODE(p.stat().st_mode) for p in root.rglob("*")}


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_process_and_watch_outputs_follow_the_umask(tmp_path, umask):
    def run(*args):
        done = subprocess.run([sys.executable, "-m", "gliderlog", *map(str, args), "--quiet"], cwd=tmp_path,
                              preexec_fn=lambda: os.umask(umask), capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr

    run("process", REPO / "sample_logs", "--out", tmp_path / "processed")
    run("watch", REPO / "sample_logs", "--out", tmp_path / "watched", "--once", "--settle", "0")
    for out in ("processed", "watched"):
        modes = _modes(tmp_path / out)
        files = {p: m for p, m in modes.items() if (tmp_path / out / p).is_file()}
        folders = {p: m for p, m in modes.items() if (tmp_path / out / p).is_dir()}
        assert any(p.endswith(".mcap") for p in files) and any(p.endswith("report.json") for p in files)
        assert {p: oct(m) for p, m in files.items() if m != 0o666 & ~umask} == {}, out
        assert {p: oct(m) for p, m in folders.items() if m != 0o777 & ~umask} == {}, out
