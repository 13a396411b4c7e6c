"""The raw table on disk: one Parquet file per input log, its provenance in the footer."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from gliderlog.ingest.base import DecodedLog, LogIdentity

FORMAT = "gliderlog.raw/1"
# Many narrow columns: per-column overhead dominates, so keep the cheap codec and skip
# dictionaries; statistics only on `time`, which readers filter on. Parquet's own logical types
# carry every dtype we write (int8, int16, timestamp[ns, UTC]), so the serialised Arrow schema,
# which would repeat the whole footer, is left out: a third smaller file for wide logs.
WRITE_OPTIONS = dict(compression="lz4", use_dictionary=False, write_statistics=["time"], store_schema=False)
# [ingest] raw_compression: LZ4 (default: the cheapest to write and read) or zstd (smaller files)
CODECS = {"lz4": dict(compression="lz4"), "zstd": dict(compression="zstd", compression_level=3)}


def footer(decoded: DecodedLog, ident: LogIdentity, sha256: str, size: int, pair: list[str]) -> dict[str, str]:
    meta = {
        "gliderlog.format": FORMAT,
        "gliderlog.source_file": ident.path.name,
        "gliderlog.source_sha256": sha256,
        "gliderlog.source_bytes": str(size),
        "gliderlog.adapter": ident.adapter,
        "gliderlog.glider": ident.glider or "",
        "gliderlog.segment": ident.segment,
        "gliderlog.kind": ident.kind,
        "gliderlog.pair": json.dumps(pair),
        "gliderlog.header": json.dumps(decoded.header),
        "gliderlog.sensors": json.dumps([list(s) for s in decoded.sensors]),
        "gliderlog.flags": json.dumps(decoded.flags),
    }
    meta.update({f"gliderlog.{k}": v for k, v in decoded.metadata.items()})
    return meta


def write_raw(table: pa.Table, meta: dict[str, str], path: Path, compression: str = "lz4") -> None:
    """Write in memory, then to disk in one call: the writer's many small writes cost a third of its time."""
    # Columns without nulls (floats mark "not updated" with NaN) need no definition levels.
    loose = {i for i, f in enumerate(table.schema) if f.nullable and table.column(i).null_count == 0}
    if loose:
        fields = [f.with_nullable(False) if i in loose else f for i, f in enumerate(table.schema)]
        table = pa.Table.from_arrays(table.columns, schema=pa.schema(fields))
    sink = pa.BufferOutputStream()
    with pq.ParquetWriter(sink, table.schema, **{**WRITE_OPTIONS, **CODECS[compression]}) as writer:
        writer.write_table(table)
        writer.add_key_value_metadata(meta)  # without store_schema this is the only place it goes
    with open(path, "wb") as f:
        f.write(sink.getvalue())


def codec_of(path: Path) -> str:
    """The codec a raw file was written with ("lz4" or "zstd"), to rewrite it the same way."""
    meta = pq.read_metadata(path)
    name = meta.row_group(0).column(0).compression.lower() if meta.num_row_groups and meta.num_columns else "lz4"
    return "zstd" if name == "zstd" else "lz4"


def footer_of(schema: pa.Schema) -> dict[str, str]:
    """The gliderlog key-value metadata of a raw file's schema, decoded from bytes."""
    kv = schema.metadata or {}
    return {k.decode(): v.decode() for k, v in kv.items() if k.startswith(b"gliderlog.")}


def read_footer(path: Path) -> dict[str, str]:
    """The gliderlog key-value metadata of a raw file."""
    return footer_of(pq.read_schema(path))


# A raw file's rank as the source of its segment's data: full resolution, then the decimated
# subsets, then text renderings of the same records.
_BINARY_RANK = {p + s: r for r, prefixes in enumerate(("de", "mn", "st")) for p in prefixes for s in ("bd", "cd")}
_TEXT_RANK = {"dba": 3, "csv": 4}


def source_rank(path: Path, meta: dict[str, str]) -> int:
    """Lower is richer: .dbd/.ebd (and LZ4 forms) 0, .mbd/.nbd 1, .sbd/.tbd 2, DBA 3, CSV 4."""
    ext = path.name[: -len(".parquet")].rsplit(".", 1)[-1]
    return _BINARY_RANK.get(ext, _TEXT_RANK.get(meta.get("gliderlog.adapter", ""), 5))
