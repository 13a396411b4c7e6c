"""What ingest tells the operator about a deployment: its report (the start of report.json) and
the lines on stderr for the copies it skipped. `ingest`, `process` and `watch` all report through here."""

from __future__ import annotations

import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gliderlog import __version__
from gliderlog.ingest.catalog import Deployment, Reject

if TYPE_CHECKING:
    from gliderlog.ingest.run import FileResult


#: copies named one by one on stderr; beyond, a count (a moved or copied inbox repeats every log)
COPIES_NAMED = 5


def say_copies(copies: list[tuple[Path, Path]]) -> None:
    """Name the byte-identical copies skipped on stderr, the first few of them, then how many more."""
    for path, same_as in copies[:COPIES_NAMED]:
        print(f"gliderlog: skipped {path}: a byte-identical copy of {same_as}", file=sys.stderr)
    more = len(copies) - COPIES_NAMED
    if more > 0:
        what = "copy of a log" if more == 1 else "copies of logs"
        print(f"gliderlog: skipped {more} more byte-identical {what} already read (each in report.json: "
              "copies_skipped)", file=sys.stderr)


def is_unassigned_report(path: Path) -> bool:
    """`out/report.json` as written for rejects of no deployment (and only that: never another file)."""
    try:
        return set(json.loads(path.read_text())) == {"rejects"}
    except (OSError, ValueError, TypeError):
        return False


def write_unassigned(out: Path, rejects: list[dict], looked_at: list[Path]) -> None:
    """`out/report.json`: the rejects that belong to no deployment, of every run into `out`. A run
    replaces the entries of what it looked at (sources under `looked_at`: a `process`'s inputs, a
    `watch` pass's inbox) and keeps the others' whose file is still there: a pass of one inbox had
    removed the list a `process` of other logs left in the same `--out`, and the other way round.
    Removed when no entry is left; written only if changed."""
    from gliderlog.atomic import write_json

    path = out / "report.json"
    old = None
    if path.exists() and is_unassigned_report(path):
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError):
            old = None
    roots = [Path(p).resolve() for p in looked_at]

    def others(r) -> bool:
        if not isinstance(r, dict) or not isinstance(r.get("source"), str):
            return False
        source = Path(r["source"]).resolve()
        return source.exists() and not any(source == root or source.is_relative_to(root) for root in roots)

    listed = old.get("rejects") if isinstance(old, dict) else None
    entries = [r for r in (listed if isinstance(listed, list) else []) if others(r)] + rejects
    if not entries:
        if old is not None:
            path.unlink(missing_ok=True)
        return
    if old != {"rejects": entries}:
        write_json(path, {"rejects": entries})


def reject_json(r: Reject) -> dict:
    return {"source": str(Path(r.path).absolute()), "reason": r.reason} | ({"traceback": r.traceback} if r.traceback else {})


def _iso(t: float | None) -> str | None:
    return None if t is None else datetime.fromtimestamp(t, timezone.utc).isoformat().replace("+00:00", "Z")


def _raw_bytes(raw: Path | None, files: list[FileResult]) -> int:
    """The placed raw tables' size on disk (those in `raw/`; 0 without the folder)."""
    total = 0
    for f in files if raw is not None else ():
        try:
            total += (raw / f.ident.output_name).stat().st_size
        except OSError:
            pass
    return total


def ingest_report(name: str, dep: Deployment, files: list[FileResult], rejects: list[Reject],
                  copies: list[FileResult] = (), raw: Path | None = None) -> dict:
    """The deployment's ingest report (the start of report.json); `raw`, its raw/ folder, for the
    tables' size against the logs' (`counts.raw_bytes` / `counts.input_bytes`)."""
    done = {f.ident.path for f in files}
    segments = []
    for seg, logs in dep.segments().items():
        kinds = {log.kind for log in logs if log.path in done}
        segments.append(
            {
                "segment": seg,
                "files": [f"raw/{log.output_name}" for log in logs if log.path in done],
                "paired": {"flight", "science"} <= kinds or "merged" in kinds,
            }
        )
    return {
        "deployment": name,
        "glider": dep.glider,
        "gliderlog_version": __version__,
        "generated_utc": _iso(time.time()),
        "counts": {
            "files": len(files),
            "records": int(np.sum([f.records for f in files])) if files else 0,
            "rejected": len(rejects),
            "copies_skipped": len(copies),
            "flagged": sum(1 for f in files if f.flags),
            "segments": len(segments),
            "input_bytes": int(sum(f.size for f in files)),
            "raw_bytes": _raw_bytes(raw, files),
        },
        "first_record_utc": _iso(min((f.t_first for f in files if f.t_first is not None), default=None)),
        "last_record_utc": _iso(max((f.t_last for f in files if f.t_last is not None), default=None)),
        "segments": segments,
        "files": [
            {
                "source": str(f.ident.path.absolute()),  # the provenance, wherever the run was started
                "output": f"raw/{f.ident.output_name}",
                "format": f.ident.adapter,
                "kind": f.ident.kind,
                "records": f.records,
                "sensors_stored": f.columns,
                "first_record_utc": _iso(f.t_first),
                "last_record_utc": _iso(f.t_last),
                "sha256": f.sha256,
                "flags": f.flags,
            }
            for f in files
        ],
        "rejects": [reject_json(r) for r in rejects],
        # byte-identical copies of a log read once (a backup beside the original, the same file in two folders)
        "copies_skipped": [{"source": str(c.ident.path.absolute()), "same_as": str(Path(c.same_as).absolute())}
                           for c in copies],
    }

