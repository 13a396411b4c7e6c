"""What the job knows between passes: every input file seen, and the deployments to re-derive.

`DIR/.gliderlog/ledger.sqlite` (SQLite in WAL mode). A file row keeps the header identity and the
decode summary (records, first/last record time, flags), so later passes group, name and report a
deployment without reading its old files again. Every change is its own transaction, made only
after (or, for intent, before) the file-system step it describes.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from gliderlog.atomic import temp_file
from gliderlog.ingest.base import LogIdentity
from gliderlog.ingest.run import FileResult

SCHEMA = """
CREATE TABLE IF NOT EXISTS files(
    path TEXT PRIMARY KEY,
    size INTEGER,
    mtime_ns INTEGER,
    sha256 TEXT,
    status TEXT CHECK(status IN ('done','deferred','rejected')),
    reason TEXT,
    deployment TEXT,
    outputs TEXT,            -- JSON list of output paths relative to DIR
    updated_utc TEXT,
    identity TEXT,           -- JSON: adapter, segment, ext, kind, glider, order_key, fileopen_s, header; NULL if none
    records INTEGER,
    columns INTEGER,
    t_first REAL,            -- first and last record time, Unix seconds
    t_last REAL,
    flags TEXT,              -- JSON list of damage survived
    moving_to TEXT,          -- intent: the deployment this file's raw Parquet is being moved to
    pair TEXT,               -- JSON list of partner outputs written in its raw Parquet footer
    ctime_ns INTEGER         -- inode change time: content rewritten in place with size and mtime kept is still noticed
);
CREATE TABLE IF NOT EXISTS deployments(
    name TEXT PRIMARY KEY,
    dirty INTEGER NOT NULL,  -- 1: its outputs must be re-derived (set before any change, cleared after all are in place)
    updated_utc TEXT
);
CREATE TABLE IF NOT EXISTS meta(
    key TEXT PRIMARY KEY,    -- derived_with: the digest of the pipeline sections and version the outputs were derived with
    value TEXT
);
"""

COLUMNS = ("path", "size", "mtime_ns", "sha256", "status", "reason", "deployment", "outputs", "updated_utc",
           "identity", "records", "columns", "t_first", "t_last", "flags", "moving_to", "pair", "ctime_ns")


def _now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


@dataclass
class FileRow:
    path: str
    size: int
    mtime_ns: int
    status: str
    sha256: str | None = None
    reason: str | None = None
    deployment: str | None = None
    outputs: list[str] = field(default_factory=list)
    identity: dict | None = None
    records: int = 0
    columns: int = 0
    t_first: float | None = None
    t_last: float | None = None
    flags: list[str] = field(default_factory=list)
    moving_to: str | None = None
    updated_utc: str | None = None
    pair: list[str] = field(default_factory=list)
    ctime_ns: int | None = None

    def ident(self) -> LogIdentity | None:
        if self.identity is None:
            return None
        i = self.identity
        return LogIdentity(Path(self.path), i["adapter"], i["segment"], i["ext"], i["kind"], i["glider"],
                           tuple(i["order_key"]), i["fileopen_s"], i["header"])

    def result(self) -> FileResult:
        """The decode summary as ingest's `FileResult` (already placed: no staged file)."""
        return FileResult(self.ident(), None, self.records or 0, self.columns or 0, self.t_first, self.t_last,
                          list(self.flags), self.reason if self.status == "rejected" else None, self.sha256 or "",
                          size=self.size, placed=self.status == "done" and bool(self.outputs))


def identity_json(ident: LogIdentity) -> dict:
    return {"adapter": ident.adapter, "segment": ident.segment, "ext": ident.ext, "kind": ident.kind,
            "glider": ident.glider, "order_key": list(ident.order_key), "fileopen_s": ident.fileopen_s,
            "header": ident.header}


def _create(path: Path) -> None:
    """A new ledger with its tables, in place in one rename: a pass killed while creating it leaves
    no database without tables (which the next pass would open, and other readers of the ledger
    choke on), only a temporary file, removed here next time. Made by us so the umask decides its
    mode (SQLite creates 0644 whatever the umask); its -wal and -shm files take the database's."""
    for stale in path.parent.glob(f"{path.name}.*.tmp"):
        stale.unlink(missing_ok=True)
    tmp = temp_file(path.parent, f"{path.name}.")
    try:
        db = sqlite3.connect(tmp)
        try:
            db.executescript(SCHEMA)
            db.commit()
        finally:
            db.close()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class Ledger:
    def __init__(self, path: Path):
        """Open the ledger at `path`, made with its tables if absent. The caller holds the pass lock."""
        if not path.exists():
            _create(path)
        self.db = sqlite3.connect(path, isolation_level=None, timeout=60)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(SCHEMA)

    def close(self) -> None:
        self.db.close()

    def files(self) -> dict[str, FileRow]:
        rows = self.db.execute(f"SELECT {', '.join(COLUMNS)} FROM files").fetchall()
        out = {}
        for values in rows:
            r = dict(zip(COLUMNS, values))
            out[r["path"]] = FileRow(
                r["path"], r["size"], r["mtime_ns"], r["status"], r["sha256"], r["reason"], r["deployment"],
                json.loads(r["outputs"] or "[]"), json.loads(r["identity"]) if r["identity"] else None,
                r["records"] or 0, r["columns"] or 0, r["t_first"], r["t_last"], json.loads(r["flags"] or "[]"),
                r["moving_to"], r["updated_utc"], json.loads(r["pair"] or "[]"), r["ctime_ns"])
        return out

    def put(self, rows: list[FileRow], forget: list[str] = ()) -> None:
        """Insert or replace the rows and delete those of the paths in `forget`, in one transaction."""
        if not rows and not forget:
            return
        with self._tx():
            self._put(rows, forget)

    def rename(self, moved: dict[str, tuple[str, FileRow]], dirty: set[str]) -> None:
        """Files found at new paths (new path -> (old path, row at the new path)) and the deployments
        whose reports name them, dirty: one transaction, so a kill leaves the old rows or the new."""
        with self._tx():
            self._put([row for _, row in moved.values()], [old for old, _ in moved.values()])
            self._mark_dirty(dirty)

    def _put(self, rows: list[FileRow], forget) -> None:
        self.db.executemany("DELETE FROM files WHERE path = ?", [(p,) for p in forget])
        now = _now_iso()
        values = [(r.path, r.size, r.mtime_ns, r.sha256, r.status, r.reason, r.deployment, json.dumps(r.outputs), now,
                   json.dumps(r.identity) if r.identity is not None else None, r.records, r.columns, r.t_first,
                   r.t_last, json.dumps(r.flags), r.moving_to, json.dumps(r.pair), r.ctime_ns) for r in rows]
        self.db.executemany(f"INSERT OR REPLACE INTO files({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})", values)

    def dirty(self) -> list[str]:
        return [n for (n,) in self.db.execute("SELECT name FROM deployments WHERE dirty = 1 ORDER BY name")]

    def mark_dirty(self, names, moves: dict[str, str] | None = None) -> None:
        """Record intent, in one transaction: these deployments need re-deriving; these files are being moved."""
        with self._tx():
            self._mark_dirty(names)
            self.db.executemany("UPDATE files SET moving_to = ? WHERE path = ?", [(d, p) for p, d in (moves or {}).items()])

    def _mark_dirty(self, names) -> None:
        now = _now_iso()
        self.db.executemany("INSERT INTO deployments(name, dirty, updated_utc) VALUES (?, 1, ?) "
                            "ON CONFLICT(name) DO UPDATE SET dirty = 1, updated_utc = excluded.updated_utc",
                            [(n, now) for n in sorted(set(names))])

    def meta(self, key: str) -> str | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def set_meta(self, key: str, value: str) -> None:
        with self._tx():
            self.db.execute("INSERT INTO meta(key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                            (key, value))

    def clear_dirty(self, name: str) -> None:
        with self._tx():
            self.db.execute("UPDATE deployments SET dirty = 0, updated_utc = ? WHERE name = ?", (_now_iso(), name))

    def _tx(self):
        return _Transaction(self.db)


class _Transaction:
    def __init__(self, db: sqlite3.Connection):
        self.db = db

    def __enter__(self):
        for attempt in range(100):
            try:
                self.db.execute("BEGIN IMMEDIATE")
                return self
            except sqlite3.OperationalError:
                time.sleep(0.05)
        self.db.execute("BEGIN IMMEDIATE")
        return self

    def __exit__(self, kind, exc, tb):
        self.db.execute("COMMIT" if kind is None else "ROLLBACK")
