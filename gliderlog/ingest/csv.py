"""CSV logs: dbd2csv output (a header row of Slocum sensor names) and mapped exports.

Exports name their columns their own way; a mapping in `pipelines/mappings/*.toml` says which
column is the time and which Slocum sensor each column stands for. The raw table keeps the
CSV's own names and values; the mapping travels in the Parquet metadata.
"""

from __future__ import annotations

import csv
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from gliderlog.ingest.binary import BinaryAdapter
from gliderlog.ingest.base import DecodedLog, LogIdentity, ReadContext, RejectedFile, name_from_stem, parse_long_name
from gliderlog.ingest.columns import (TIME_SENSORS, clock_flags, first_cycle_rows, merged_time, name_flags,
                                      time_from_seconds, without_rows)
from gliderlog.resources import pipelines_dir

MAPPINGS_DIR = pipelines_dir() / "mappings"
LONG_NAME_IN = re.compile(r"(.+?-\d{4}-\d{1,3}-\d+-\d+)")


def load_mappings(folder: Path | None = None) -> list[dict]:
    """The CSV column mappings (`pipelines/mappings/*.toml`), each checked: a broken one had failed
    the whole run with a traceback; now each CSV that needs the mappings is rejected naming it."""
    return [_checked_mapping(p) for p in sorted((folder or MAPPINGS_DIR).glob("*.toml"))]


def _checked_mapping(path: Path) -> dict:
    try:
        m = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise RejectedFile(f"the CSV mapping {path} cannot be read: {exc}") from None
    columns = m.get("columns")
    why = None
    if not isinstance(columns, dict) or not columns:
        why = "it has no [columns.NAME] tables"
    elif not all(isinstance(spec, dict) and isinstance(spec.get("sensor"), str) and spec["sensor"]
                 for spec in columns.values()):
        why = "a [columns.NAME] table lacks its sensor = \"...\""
    elif not isinstance(m.get("time"), str) or m["time"] not in columns:
        why = "its time = \"...\" names none of its columns"
    if why:
        raise RejectedFile(f"the CSV mapping {path} cannot be used: {why}")
    return m | {"_file": path.name}


_PADDED = re.compile(rb"[ \t],|,[ \t]")
_PADDING = re.compile(rb"[ \t]*,[ \t]*")


def _header_row(head: bytes) -> list[str]:
    line = head.split(b"\n", 1)[0]
    try:
        first = line.decode("utf-8-sig").strip()
    except UnicodeDecodeError as exc:
        # Arrow names the columns from these bytes and cannot give back a name that is not text
        raise RejectedFile(f"the header row is not UTF-8 text: byte 0x{line[exc.start]:02x} at offset {exc.start} "
                           "of the column names (a damaged file)") from None
    # the csv module reads the row as Arrow will: quoted names ("m_depth"), commas inside quotes
    return [c.strip() for c in next(csv.reader([first]), [])]


def _choose(columns: list[str]) -> dict | None:
    """dbd2csv when the header names a Slocum clock; else the mapping that shares most columns."""
    if any(t in columns for t in TIME_SENSORS):
        return None
    mappings = load_mappings()
    scored = [(len(set(m["columns"]) & set(columns)), m) for m in mappings]
    scored = [s for s in scored if s[0] > 0]
    if not scored:
        if len(columns) == 1 and (sep := next((d for d in (";", "\t", "|") if d in columns[0]), None)):
            raise RejectedFile(f"CSV header is one column holding {sep!r}: gliderlog reads comma-separated "
                               "files (export with ',' as the delimiter and '.' as the decimal mark)")
        known = ", ".join(f"{m['_file']} (time column {m['time']!r})" for m in mappings)
        raise RejectedFile(
            f"CSV header names no Slocum clock (m_present_time/sci_m_present_time) and matches no mapping; "
            f"known mappings: {known or 'none'}"
        )
    mapping = max(scored, key=lambda s: s[0])[1]
    missing = [c for c, spec in mapping["columns"].items() if spec.get("required") and c not in columns]
    if missing:
        raise RejectedFile(f"CSV lacks required columns of mapping {mapping['_file']}: {', '.join(missing)}")
    return mapping


class CsvAdapter:
    name = "csv"

    def sniff(self, path: Path, head: bytes) -> bool:
        return path.suffix.lower() == ".csv"

    def identify(self, path: Path, head: bytes) -> LogIdentity:
        columns = _header_row(head)
        mapping = _choose(columns)
        stem = path.name[: -len(path.suffix)]
        safe = name_from_stem(stem)  # the operator's file name, not a header: made safe rather than refused
        glider, key, segment = None, (), safe
        fileopen = None
        found = LONG_NAME_IN.search(safe)
        sibling = path.with_name(stem)  # dbd2csv writes x.sbd.csv beside x.sbd
        if found and parse_long_name(found[1]):
            segment = found[1]
            glider, key = parse_long_name(segment)
        elif sibling.is_file() and BinaryAdapter().sniff(sibling, b""):
            try:
                twin = BinaryAdapter().identify(sibling, sibling.open("rb").read(65536))
                segment, glider, key, fileopen = twin.segment, twin.glider, twin.order_key, twin.fileopen_s
            except RejectedFile:
                pass
        kind = "merged" if mapping is None and all(t in columns for t in TIME_SENSORS) else "flight"
        if mapping is None and "m_present_time" not in columns:
            kind = "science"
        return LogIdentity(
            path=path,
            adapter=self.name,
            segment=segment,
            ext="csv",
            kind=kind,
            glider=glider,
            order_key=key,
            fileopen_s=fileopen,
            header={"csv_mapping": mapping["_file"] if mapping else "dbd2csv"},
        )

    def read(self, ident: LogIdentity, ctx: ReadContext) -> DecodedLog:
        data = ident.path.read_bytes()
        columns = _header_row(data)
        if len(set(columns)) != len(columns):
            raise RejectedFile("duplicate column names in the header row")
        mapping = _choose(columns)
        if _PADDED.search(data.split(b"\n", 1)[0]):  # "a, b, c": Arrow would keep the spaces in names and values
            data = _PADDING.sub(b",", data)
        try:
            table = pacsv.read_csv(pa.py_buffer(data), read_options=pacsv.ReadOptions(use_threads=True))
        except pa.ArrowInvalid as exc:
            raise RejectedFile(f"unreadable CSV: {exc}") from None
        arrays, garbled = [], {}
        for name in table.column_names:
            col = table.column(name).combine_chunks()
            if pa.types.is_null(col.type):
                col = pa.array(np.full(len(col), np.nan))
            elif pa.types.is_string(col.type) or pa.types.is_large_string(col.type) or pa.types.is_binary(col.type) \
                    or pa.types.is_large_binary(col.type):
                # a column of numbers with text in it (a modem's garbage, not even UTF-8): the numbers
                # kept, the rest not updated, and the file flagged; no string sensor goes downstream
                import pandas as pd  # only for such a column: pandas costs every command 0.25 s to import

                raw = col.cast(pa.large_binary()).to_numpy(zero_copy_only=False).astype("S")
                values = pd.to_numeric(pd.Series(np.char.decode(raw, "latin-1")), errors="coerce").to_numpy("float64")
                garbled[name] = int(np.sum(~np.isfinite(values) & col.is_valid().to_numpy(zero_copy_only=False)))
                col = pa.array(values)
            elif pa.types.is_floating(col.type):
                col = pc.fill_null(col, np.nan)
            elif pa.types.is_timestamp(col.type) or pa.types.is_date(col.type):
                # ISO 8601 text (Arrow reads it as instants, UTC): seconds since 1970, as a Slocum clock
                ns = col.cast(pa.timestamp("ns", "UTC")).cast(pa.int64()).to_numpy(zero_copy_only=False)
                col = pa.array(np.where(col.is_valid().to_numpy(zero_copy_only=False), ns / 1e9, np.nan))
            arrays.append(col)
        table = pa.Table.from_arrays(arrays, names=[n.strip() for n in table.column_names])
        rows_in_file = table.num_rows
        if mapping is None:  # dbd2csv prints each computer's first cycle too (a mapped export is its own)
            table = without_rows(table, first_cycle_rows(table))
            clocks = {t: table.column(t).to_numpy(zero_copy_only=False).astype("float64") for t in TIME_SENSORS if t in columns}
            seconds = merged_time(clocks)
            units = {}
            metadata = {"csv_style": "dbd2csv"}
        else:
            seconds = table.column(mapping["time"]).to_numpy(zero_copy_only=False).astype("float64")
            units = {c: spec.get("units", "") for c, spec in mapping["columns"].items()}
            sensors_of = {c: spec["sensor"] for c, spec in mapping["columns"].items() if c in columns}
            metadata = {"csv_style": "mapped", "csv_mapping": mapping["_file"], "sensor_of_column": json.dumps(sensors_of)}
        out = pa.Table.from_arrays([time_from_seconds(seconds), *table.columns], names=["time", *table.column_names])
        flags = clock_flags(seconds)
        if not rows_in_file:  # a binary log of no record is an idle computer; a CSV of none, an export cut short
            flags.append("no records: the file holds its header row only")
        if mapping is None:  # dbd2csv: Slocum's names (a mapped export names its columns its own way)
            flags += name_flags(list(table.column_names))
        garbled = {k: v for k, v in garbled.items() if v}
        if garbled:
            flags.append("values that are not numbers, kept as not updated: "
                         + ", ".join(f"{n} in {c}" for c, n in sorted(garbled.items())))
        sizes = {pa.int8(): 1, pa.int16(): 2, pa.float32(): 4}
        sensors = [(c, units.get(c, ""), sizes.get(table.column(c).type, 8)) for c in table.column_names]
        return DecodedLog(table=out, sensors=sensors, header=ident.header, flags=flags, metadata=metadata)
