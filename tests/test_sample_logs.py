"""sample_logs/ is what its README's command generates, and small enough to ship."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from gliderlog.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "sample_logs"


def test_sample_logs_regenerate_from_their_command(tmp_path):
    command = next(l.strip() for l in (SAMPLE / "README.md").read_text().splitlines() if l.strip().startswith("gliderlog simulate"))
    args = command.split()[1:]
    args[args.index("--out") + 1] = str(tmp_path)
    assert main([*args, "--quiet"]) == 0
    logs = sorted(p.relative_to(SAMPLE) for p in SAMPLE.rglob("*") if p.is_file() and p.suffix in {".dbd", ".ebd", ".cac"})
    assert len(logs) >= 10
    for rel in logs:
        assert (tmp_path / rel).read_bytes() == (SAMPLE / rel).read_bytes(), rel
    for name in ("truth.parquet", "truth_currents.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / name), pd.read_parquet(SAMPLE / name))


def test_sample_logs_stay_small():
    assert sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file()) < 3_000_000
