"""A log inside a general-purpose compressor (x.dbd.gz, x.dba.bz2, x.csv.zip): claimed only to be
rejected with what to do, instead of being passed over in silence as a file of no format. Only
names that say a log is inside are claimed (an archive of anything else stays skipped, as notes
are). Slocum's own LZ4 forms (.dcd, .ecd...) are binary logs, read by `binary`."""

from __future__ import annotations

from pathlib import Path

from gliderlog.ingest.base import LogIdentity, RejectedFile
from gliderlog.ingest.binary import EXTENSIONS

# magic bytes -> (compressor, how to undo it)
MAGIC = {
    b"\x1f\x8b": ("gzip", "gunzip"),
    b"BZh": ("bzip2", "bunzip2"),
    b"\xfd7zXZ\x00": ("xz", "unxz"),
    b"PK\x03\x04": ("zip", "unzip"),
    b"7z\xbc\xaf\x27\x1c": ("7-Zip", "7z x"),
    b"\x28\xb5\x2f\xfd": ("zstd", "unzstd"),
}
# a compressed log is called by its own name and extension, then the compressor's
SUFFIXES = {".gz", ".bz2", ".xz", ".zip", ".7z", ".zst"}
LOG_SUFFIXES = {f".{e}" for e in EXTENSIONS} | {".dba", ".asc", ".csv"}


class ArchiveAdapter:
    name = "archive"

    def sniff(self, path: Path, head: bytes) -> bool:
        inner = Path(path.stem).suffix.lower()
        return path.suffix.lower() in SUFFIXES and inner in LOG_SUFFIXES and any(head.startswith(m) for m in MAGIC)

    def identify(self, path: Path, head: bytes) -> LogIdentity:
        compressor, undo = next(v for m, v in MAGIC.items() if head.startswith(m))
        raise RejectedFile(f"{compressor}-compressed: gliderlog reads Slocum's own logs (and their LZ4 .?cd "
                           f"forms), not {compressor}; unpack it first ({undo} {path.name}) and give the result")

    def read(self, ident: LogIdentity, ctx) -> None:  # never reached: identify rejects every file it claims
        raise RejectedFile("a compressed archive, not a log")
