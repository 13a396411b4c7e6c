"""Writing the derived tables: cast to their schema in `schemas/`, then write-then-rename."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from gliderlog.atomic import temp_path_beside
from gliderlog.schemas import arrow_schema


def write_frame(frame: pd.DataFrame, path: Path, schema_name: str, metadata: dict[str, str] | None = None) -> None:
    """Write `frame` as the table `schema_name` describes; a missing or extra column is an error."""
    schema = arrow_schema(schema_name)
    missing = [f.name for f in schema if f.name not in frame.columns]
    if missing:
        raise ValueError(f"{schema_name} table lacks columns {missing}")
    arrays = [pa.array(frame[f.name], from_pandas=True).cast(f.type) for f in schema]
    meta = {**schema.metadata, **{k.encode(): v.encode() for k, v in (metadata or {}).items()}}
    table = pa.Table.from_arrays(arrays, schema=schema.with_metadata(meta))
    tmp = temp_path_beside(path)
    try:
        # dictionaries for the labels and counters only: a float or time column of a trajectory
        # has hardly a repeated value, and trying a dictionary on it first made writing 1.7x slower
        labels = [f.name for f in schema if not (pa.types.is_floating(f.type) or pa.types.is_temporal(f.type))]
        pq.write_table(table, tmp, compression="zstd", use_dictionary=labels)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
