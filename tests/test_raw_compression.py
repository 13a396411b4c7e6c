"""[ingest] raw_compression: the raw tables' codec, lz4 (default) or zstd; the tables are the same."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.pipeline import PipelineError, load_pipeline

REPO = Path(__file__).resolve().parents[1]


def raw_files(out: Path) -> dict[str, Path]:
    return {p.name: p for p in out.glob("*/raw/*.parquet")}


def codecs(path: Path) -> set[str]:
    meta = pq.read_metadata(path)
    return {meta.row_group(g).column(c).compression for g in range(meta.num_row_groups) for c in range(meta.num_columns)}


def test_zstd_raw_tables_hold_the_lz4_tables_in_fewer_bytes(tmp_path):
    pipeline = tmp_path / "zstd.toml"
    pipeline.write_text('[ingest]\nraw_compression = "zstd"\n')
    lz4, zstd = tmp_path / "lz4", tmp_path / "zstd"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(lz4), "--quiet"]) == 0
    assert main(["process", str(REPO / "sample_logs"), "--out", str(zstd), "--pipeline", str(pipeline), "--quiet"]) == 0
    a, b = raw_files(lz4), raw_files(zstd)
    assert a.keys() == b.keys() and a
    for name in a:
        assert codecs(a[name]) == {"LZ4_RAW"} or codecs(a[name]) == {"LZ4"}, (name, codecs(a[name]))
        assert codecs(b[name]) == {"ZSTD"}, (name, codecs(b[name]))
        ta, tb = pq.read_table(a[name]), pq.read_table(b[name])
        assert ta.schema == tb.schema, name
        pd.testing.assert_frame_equal(ta.to_pandas(), tb.to_pandas(), obj=name)  # NaN where NaN
        assert ta.schema.metadata == tb.schema.metadata, name
    assert sum(p.stat().st_size for p in b.values()) < 0.95 * sum(p.stat().st_size for p in a.values())


def test_an_unknown_codec_is_a_pipeline_error_naming_the_key(tmp_path):
    pipeline = tmp_path / "bad.toml"
    pipeline.write_text('[ingest]\nraw_compression = "brotli"\n')
    with pytest.raises(PipelineError, match="raw_compression"):
        load_pipeline(pipeline)
