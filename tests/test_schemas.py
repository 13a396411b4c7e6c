"""Written raw tables follow schemas/raw.json."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq

from gliderlog.schemas import raw_problems


def test_every_real_raw_file_conforms(real_ingest):
    _, out = real_ingest
    files = sorted(out.glob("*/raw/*.parquet"))
    assert len(files) > 100
    for path in files:
        assert raw_problems(path) == [], path


def test_the_check_catches_a_nonconforming_file(tmp_path):
    bad = tmp_path / "x.dbd.parquet"
    pq.write_table(pa.table({"time": pa.array([1.0]), "m_depth": pa.array([1], pa.int32())}), bad)
    problems = raw_problems(bad)
    assert any("gliderlog.format" in p for p in problems)
    assert any("column time" in p for p in problems)
