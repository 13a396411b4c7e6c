"""What a watch pass finds in its inbox, against the ledger: the files to identify (new, or
changed in size, mtime or content, and settled), the ones still being written (deferred), known
logs found at a new path (moved), and logs gone whose output a new log claims (replaced)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from gliderlog.ingest.base import LogIdentity
from gliderlog.ingest.cache import cache_found, missing_cache
from gliderlog.ingest.catalog import walk
from gliderlog.ingest.run import file_sha256
from gliderlog.status import refused
from gliderlog.watch.ledger import FileRow

__all__ = ["moved_files", "replaced_rows", "scan_inbox"]


def scan_inbox(inbox: Path, rows: dict[str, FileRow], settle_s: float, now: float, cache_dirs: tuple[Path, ...] = (),
               out: Path | None = None):
    """(candidates to identify, rows to write without decoding, deferred reasons, listing order).
    A log rejected for want of its sensor-list cache is a candidate again once the cache can be
    found (caches often arrive after the logs that need them); so is a log whose raw table under
    `out` is gone (a deployment folder removed by hand), and one the machine refused to write
    (a full disk: each pass tries again until there is room)."""
    files, _ = walk([inbox])
    candidates, quiet_rows, deferred, order = [], [], {}, []
    for path in files:
        key = str(path)
        try:
            st = path.stat()
        except OSError:
            continue  # gone since the listing
        order.append(key)
        row = rows.get(key)
        seen = row is not None and (row.size, row.mtime_ns) == (st.st_size, st.st_mtime_ns)
        if row is not None and row.status != "deferred" and not _cache_now_found(row, path, cache_dirs) \
                and not _output_gone(row, out) and not _machine_refused(row):
            if seen and row.ctime_ns in (None, st.st_ctime_ns):
                continue
            if row.sha256 and row.size == st.st_size and file_sha256(path) == row.sha256:
                row.mtime_ns, row.ctime_ns = st.st_mtime_ns, st.st_ctime_ns  # touched, same content
                quiet_rows.append(row)
                continue
        age = now - st.st_mtime_ns / 1e9
        why = None
        if age < settle_s:
            why = f"still being written: modified {max(age, 0):.0f} s ago (settle time {settle_s:g} s)"
        elif row is not None and row.status == "deferred" and not seen:
            why = "still being written: size or mtime changed since the last pass"
        if why is None:
            candidates.append((path, st))
            continue
        deferred[key] = why
        if not (row is not None and row.status == "deferred" and seen and row.reason == why):
            quiet_rows.append(FileRow(key, st.st_size, st.st_mtime_ns, "deferred", reason=why, ctime_ns=st.st_ctime_ns))
    return candidates, quiet_rows, deferred, order


def moved_files(candidates, rows: dict[str, FileRow], listed: set[str]) -> dict[str, tuple[str, FileRow]]:
    """Candidates that are a known log gone from its path: same size and sha256 as a row whose
    path the listing no longer has (done or rejected). new path -> (old path, its row at the new
    path). A name kept through the move is matched first, so that a log and its byte-identical
    copy, moved together, each keep their own row."""
    gone: dict[tuple[int, str], list[str]] = {}
    for key, row in rows.items():
        if key not in listed and row.status in ("done", "rejected") and row.sha256:
            gone.setdefault((row.size, row.sha256), []).append(key)
    sizes = {size for size, _ in gone}
    out = {}
    for path, st in candidates:
        if st.st_size not in sizes:
            continue
        try:
            olds = gone.get((st.st_size, file_sha256(path)))
        except OSError:
            continue
        if not olds:
            continue
        old = next((o for o in olds if Path(o).name == path.name), olds[0])
        olds.remove(old)
        out[str(path)] = (old, replace(rows[old], path=str(path), mtime_ns=st.st_mtime_ns,
                                       ctime_ns=st.st_ctime_ns))
    return out


def replaced_rows(new: dict[str, LogIdentity], ok: set[str], rows: dict[str, FileRow],
                   listed: set[str]) -> dict[str, str]:
    """Logs gone from the inbox whose output a new log of other content claims (the same output
    name: segment and extension), the new one decoded: old path -> new path. A partial download
    later replaced by the complete file put in another folder; `process` over the inbox would read
    the new one alone. A claimant that failed to decode replaces nothing: the old output stays."""
    claims = {new[k].output_name.casefold(): k for k in sorted(ok)}
    out = {}
    for key, row in rows.items():
        if key in listed or key in new or row.status != "done" or not row.outputs or row.identity is None:
            continue
        claimant = claims.get(row.ident().output_name.casefold())
        if claimant is not None:
            out[key] = claimant
    return out


def _cache_now_found(row: FileRow, path: Path, cache_dirs: tuple[Path, ...]) -> bool:
    crc = missing_cache(row.reason) if row.status == "rejected" else None
    return crc is not None and cache_found(crc, path, cache_dirs)


def _machine_refused(row: FileRow) -> bool:
    return row.status == "rejected" and refused(row.reason or "")


def _output_gone(row: FileRow, out: Path | None) -> bool:
    return out is not None and row.status == "done" and bool(row.outputs) and not (out / row.outputs[0]).is_file()


def incomplete_deployments(out: Path, rows: dict[str, FileRow]) -> set[str]:
    """The deployments the ledger knows whose derived outputs are not all there (removed by hand,
    or a derivation that failed): the pass derives them again."""
    names = {r.deployment for r in rows.values() if r.deployment and r.status in ("done", "rejected")}
    wanted = ("report.json", "navigation/fixes.parquet", "navigation/trajectory.parquet",
              "navigation/currents.parquet")
    return {n for n in names
            if not all((out / n / w).is_file() for w in wanted) or not (out / n / "replay" / f"{n}.mcap").is_file()}
