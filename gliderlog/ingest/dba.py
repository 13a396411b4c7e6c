"""ASCII Slocum logs: `dbd2asc` / `dba_merge` output (any extension), read with pyarrow's CSV reader.
Each computer's first cycle, which those tools print, is dropped as the binary adapter drops it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from gliderlog.ingest.base import (DecodedLog, LogIdentity, ReadContext, RejectedFile, kind_of_ext, name_from_stem,
                                   parse_long_name)
from gliderlog.ingest.columns import (TIME_SENSORS, clock_flags, first_cycle_rows, merged_time, name_flags,
                                      time_from_seconds, without_rows)
from gliderlog.ingest.slocum_header import fileopen_to_unix, parse_ascii_header

ARROW_OF_SIZE = {1: pa.int8(), 2: pa.int16(), 4: pa.float32(), 8: pa.float64()}
BOM = b"\xef\xbb\xbf"  # an editor's UTF-8 mark before the header
MAX_LABEL_BYTES = 1 << 24  # ~2,700 sensors of a full-resolution merged log take ~80 kB; a header is no more


def _labels(data: bytes, end: int) -> tuple[list[str], list[str], list[int], int]:
    """The three label lines after the header: names, units, byte sizes; and where data starts."""
    lines, pos = [], end
    for _ in range(3):
        nl = data.find(b"\n", pos)
        if nl < 0:
            raise RejectedFile("truncated: the sensor name, unit and size lines are incomplete")
        lines.append(data[pos:nl].decode("latin-1").split())
        pos = nl + 1
    names, units, sizes = lines
    if not (len(names) == len(units) == len(sizes)):
        raise RejectedFile(f"label lines disagree: {len(names)} names, {len(units)} units, {len(sizes)} sizes")
    try:
        size_ints = [int(s) for s in sizes]
    except ValueError:
        raise RejectedFile("the third label line is not byte sizes") from None
    return names, units, size_ints, pos


def _single_spaced(body: bytes) -> bytes:
    """Rows as dbd2asc writes them (one space between values): tabs, runs of blanks and blanks
    leading a line (a file passed through an editor or `column`) are made so; rows already so
    are not copied."""
    if b"\t" not in body and b"  " not in body and not body.startswith(b" ") and b"\n " not in body:
        return body
    return re.sub(rb"(?m)^ +", b"", re.sub(rb"[ \t]+", b" ", body))


def _no_rows(names: list[str], types: dict[str, pa.DataType]) -> pa.Table:
    clocks = {t: np.zeros(0) for t in TIME_SENSORS if t in names}
    columns = [pa.array([], type=types[n]) for n in names]
    return pa.Table.from_arrays([time_from_seconds(merged_time(clocks)), *columns], names=["time", *names])


class DbaAdapter:
    name = "dba"

    def sniff(self, path: Path, head: bytes) -> bool:
        first = head.removeprefix(BOM).split(b"\n", 1)[0]
        return first.startswith(b"dbd_label:") and b"DBD_ASC" in first

    def identify(self, path: Path, head: bytes) -> LogIdentity:
        head = head.removeprefix(BOM)
        fields, end = parse_ascii_header(head)
        if head.count(b"\n", end) < 3:  # the label lines go on past the head read to sniff it
            with path.open("rb") as f:
                head = f.read(MAX_LABEL_BYTES).removeprefix(BOM)
        long_name = fields.get("filename") or fields.get("segment_filename_0") or name_from_stem(path.stem)
        parsed = parse_long_name(long_name)
        glider, key = parsed if parsed else (None, ())
        try:
            names = _labels(head, end)[0]
        except RejectedFile:
            names = []  # labels beyond the first read; read() will say what is wrong
        flight = "m_present_time" in names
        science = "sci_m_present_time" in names
        kind = "merged" if flight and science else kind_of_ext(fields.get("filename_extension", ""))
        return LogIdentity(
            path=path,
            adapter=self.name,
            segment=long_name,
            ext=path.suffix[1:].lower() or "dba",
            kind=kind,
            glider=glider,
            order_key=key,
            fileopen_s=fileopen_to_unix(fields.get("fileopen_time", "")),
            header=fields,
        )

    def read(self, ident: LogIdentity, ctx: ReadContext) -> DecodedLog:
        data = ident.path.read_bytes().removeprefix(BOM)
        fields, end = parse_ascii_header(data)
        names, units, sizes, start = _labels(data, end)
        if len(set(names)) != len(names):
            raise RejectedFile("duplicate sensor names in the label line")
        if not any(t in names for t in TIME_SENSORS):
            raise RejectedFile("no m_present_time or sci_m_present_time column")
        types = {n: ARROW_OF_SIZE.get(s, pa.float64()) for n, s in zip(names, sizes)}
        for t in TIME_SENSORS:  # the text has the clock to the millisecond: a label saying 4 bytes would cost minutes
            if t in types:
                types[t] = pa.float64()
        # Lines end with a space, which the CSV reader sees as one more, empty, column (before the
        # '\r' of a file written on Windows, which the reader takes as part of the line end)
        body = _single_spaced(data[start:])
        if not body.strip():  # cut short after its labels (dbd2asc prints a first cycle even for a log of no record)
            return DecodedLog(table=_no_rows(names, types), sensors=list(zip(names, units, sizes)), header=fields,
                              flags=["no records: the label lines and nothing after them"])
        trailing = (body[: body.find(b"\n")] if b"\n" in body else body).rstrip(b"\r").endswith(b" ")
        column_names = names + (["__trailing__"] if trailing else [])
        try:
            table = pacsv.read_csv(
                pa.py_buffer(body),
                read_options=pacsv.ReadOptions(column_names=column_names, use_threads=True),
                parse_options=pacsv.ParseOptions(delimiter=" "),
                convert_options=pacsv.ConvertOptions(column_types=types, include_columns=names),
            )
        except pa.ArrowInvalid as exc:
            raise RejectedFile(f"unreadable data line: {exc}") from None
        table = without_rows(table, first_cycle_rows(table))
        arrays = []
        for name in names:
            col = table.column(name).combine_chunks()
            if pa.types.is_floating(col.type):
                col = pc.fill_null(col, np.nan)  # not updated is NaN in float columns, as from binaries
            arrays.append(col)
        clocks = {t: table.column(t).to_numpy(zero_copy_only=False).astype("float64") for t in TIME_SENSORS if t in names}
        seconds = merged_time(clocks)
        out = pa.Table.from_arrays([time_from_seconds(seconds), *arrays], names=["time", *names])
        if ident.kind == "merged":  # flight rows, then science rows: each clock on its own
            flags = [f for t, column in clocks.items() for f in clock_flags(column, t)]
        else:
            flags = clock_flags(seconds)
        flags += name_flags(names)
        segments = fields.get("num_segments", "1").strip()
        if segments.isdigit() and int(segments) > 1:  # dbd2asc of several logs at once: no row marks where each begins
            flags.append(f"{segments} segments in one file: the first cycle of the first is dropped, those of the "
                         f"others (each repeating its previous log's values) are kept as records")
        return DecodedLog(table=out, sensors=list(zip(names, units, sizes)), header=fields, flags=flags)
