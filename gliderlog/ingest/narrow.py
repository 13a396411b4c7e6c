"""Narrow companions of wide raw files: the columns navigation and the replay read back, alone.

A full-resolution .dbd stores ~1,700 sensors, and Parquet parses a footer entry per column before
it reads any: ~6 ms and ~3 MB of metadata per such file, however few columns are read. Deriving a
30-day deployment of them (navigation reads ~45 sensors of every flight log, the replay ~10 of
every log) spent more time in footers than in its own work, and held over a GiB of them. So where
ingest writes a raw file with at least `MIN_FACTOR` times the columns those stages ask for, it
writes those columns again (the same arrays; the footer's sensor list cut to them) to
`OUT/.gliderlog/narrow/<source sha256>-<raw name>`. Keyed by the source's content and name, a
companion is never stale when deployments are renamed or merged, and never has to move. A reader
takes it only where it was cut for every column asked for and names the same source; else, or if
it is missing or unreadable, the raw file (`open_raw`). Not an output: deleting the folder costs
time, not results.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from gliderlog.atomic import temp_path_beside
from gliderlog.ingest.parquet import footer_of, write_raw

__all__ = ["MIN_FACTOR", "companion_path", "companions", "narrow_dir", "open_raw", "prune", "prune_orphans",
           "write_companion"]

MIN_FACTOR = 4  # a raw file with fewer columns than this many times the companion's is read as it is
_KEY_CHARS = 32  # of the sha256, in the companion's name


def narrow_dir(out: Path) -> Path:
    """Where the companions of the deployments under `out` are."""
    from gliderlog.ingest.run import STATE_DIR

    return out / STATE_DIR / "narrow"


def companion_path(folder: Path, sha256: str, raw_name: str) -> Path:
    return folder / f"{sha256[:_KEY_CHARS]}-{raw_name}"


def write_companion(table: pa.Table, meta: dict[str, str], folder: Path, raw_name: str,
                    columns: frozenset[str], compression: str) -> Path | None:
    """The companion of the raw file `raw_name` (table and footer as written), cut for `columns`;
    None where the raw file is narrow enough to read as it is, or is a mapped export (its column
    names are the export's, not the sensors')."""
    if "gliderlog.sensor_of_column" in meta:
        return None
    keep = [name for name in table.column_names if name in columns]
    if table.num_columns < MIN_FACTOR * max(len(keep), 1):
        return None
    cut = dict(meta)
    cut["gliderlog.sensors"] = json.dumps([s for s in json.loads(meta.get("gliderlog.sensors", "[]")) if s[0] in columns])
    cut["gliderlog.narrow_for"] = json.dumps(sorted(columns))
    final = companion_path(folder, meta["gliderlog.source_sha256"], raw_name)
    tmp = temp_path_beside(final)
    try:
        write_raw(table.select(keep), cut, tmp, compression)
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    return final


def companions(out: Path, report: dict) -> dict[str, Path]:
    """raw file name -> where its companion would be, for every file of a deployment's report
    (its `files`: output and sha256; none where the report is not one)."""
    folder = narrow_dir(out)
    found = {}
    files = report.get("files", []) if isinstance(report, dict) else []
    for f in files if isinstance(files, list) else []:
        if not isinstance(f, dict):
            continue
        sha, output = f.get("sha256"), f.get("output")
        if isinstance(sha, str) and isinstance(output, str) and sha:
            name = Path(output).name
            found[name] = companion_path(folder, sha, name)
    return found


def open_raw(path: Path, narrow: dict[str, Path] | None, wanted: Iterable[str]) -> pq.ParquetFile:
    """The raw file `path` to read the `wanted` columns from: its companion in `narrow` where that
    was cut for all of them and is of the same source, else the file itself."""
    companion = (narrow or {}).get(path.name)
    if companion is not None:
        try:
            source = pq.ParquetFile(companion)
            meta = footer_of(source.schema_arrow)
            cut_for = set(json.loads(meta.get("gliderlog.narrow_for", "[]")))
            same = companion.name == f"{meta.get('gliderlog.source_sha256', '')[:_KEY_CHARS]}-{path.name}"
            if same and set(wanted) <= cut_for:
                return source
        except (OSError, ValueError, pa.ArrowException):  # missing, or cut short: the raw file has it all
            pass
    return pq.ParquetFile(path)


def prune(folder: Path, keep: Iterable[Path]) -> int:
    """Remove the companions in `folder` not in `keep` (logs since replaced or gone); how many."""
    wanted = {p.name for p in keep}
    gone = [p for p in folder.glob("*.parquet") if p.name not in wanted]
    for p in gone:
        p.unlink(missing_ok=True)
    return len(gone)


def prune_orphans(out: Path, reports: dict[str, dict], older_than_s: float) -> int:
    """Remove the companions that no deployment under `out` names (logs since replaced or gone
    from the inputs of a `process` into the same folder); how many. `reports`: the deployments
    placed now (folder name -> report); every other deployment folder's own report.json counts
    too, and if one cannot be read nothing is removed. Companions newer than `older_than_s` are
    left: a concurrent run may be writing a deployment not reported yet."""
    folder = narrow_dir(out)
    if not folder.is_dir():
        return 0
    keep = set()
    for d in out.iterdir():
        if d.name.startswith(".") or not (d / "raw").is_dir():
            continue
        report = reports.get(d.name)
        if report is None:
            try:
                report = json.loads((d / "report.json").read_text())
            except (OSError, ValueError):
                return 0  # what this deployment's raw files need is not known
        keep.update(p.name for p in companions(out, report).values())
    cutoff = time.time() - older_than_s
    gone = 0
    for p in folder.glob("*.parquet"):
        try:
            if p.name not in keep and p.stat().st_mtime < cutoff:
                p.unlink()
                gone += 1
        except OSError:  # gone meanwhile
            pass
    return gone
