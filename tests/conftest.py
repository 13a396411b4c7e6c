"""Shared fixtures: where the real Slocum files are, and one ingest of all of them per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REAL_LOGS = Path(os.environ.get("GLIDERLOG_REAL_LOGS", REPO.parent / "shared" / "real_logs"))


@pytest.fixture(scope="session")
def real_logs() -> Path:
    if not (REAL_LOGS / "PROVENANCE.md").is_file():
        pytest.skip(f"real glider files not found at {REAL_LOGS}")
    return REAL_LOGS


@pytest.fixture(scope="session")
def surface_pipeline(tmp_path_factory) -> Path:
    """A pipeline file choosing navigation method `surface` (the rest the default's), for tests of
    what holds for a method whose corrections are local to each dive."""
    path = tmp_path_factory.mktemp("pipelines") / "surface.toml"
    path.write_text('[navigation]\nmethod = "surface"\n')
    return path


@pytest.fixture(scope="session")
def real_ingest(real_logs, tmp_path_factory):
    """`gliderlog ingest` over every real file, once: (exit status, output folder)."""
    from gliderlog.cli import main

    out = tmp_path_factory.mktemp("real_ingest")
    status = main(["ingest", str(real_logs), "--out", str(out), "--quiet"])
    return status, out
