"""The one small interface every input format implements.

An adapter answers three questions about a file: is it mine (`sniff`, from the first bytes),
who is it (`identify`, header only: glider, segment, flight or science), and what does it hold
(`read`, the whole file as an Arrow table of sensors plus `time`). Adapters live one per module
in this package and are registered in `registry.py`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import pyarrow as pa

# A Slocum long name: glider-YYYY-DDD-M-S (the glider's own name may contain dashes).
LONG_NAME = re.compile(r"^(?P<glider>.+)-(?P<year>\d{4})-(?P<doy>\d{1,3})-(?P<mission>\d+)-(?P<segment>\d+)$")

# What a Slocum glider or segment name can be: letters, digits, `_`, `-` and `.`, not starting with
# a dot. Names become output paths (OUT/<glider>-<time>/raw/<segment>.<ext>.parquet), so anything
# else from a header (`../`, `/`, NUL, spaces) is refused rather than cleaned.
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
MAX_NAME_CHARS = 128  # real ones are under 40 (`usf-bass-2016-252-1-8`); file names allow 255 bytes

FLIGHT_EXTS = {"dbd", "sbd", "mbd", "dcd", "scd", "mcd"}
SCIENCE_EXTS = {"ebd", "tbd", "nbd", "ecd", "tcd", "ncd"}


class RejectedFile(Exception):
    """A file that cannot be ingested; the message is the reason, shown with the file's name."""


@dataclass(frozen=True)
class LogIdentity:
    """What the header (or the file name) says a log is, without decoding its records."""

    path: Path
    adapter: str
    segment: str  # the long name glider-YYYY-DDD-M-S when known, else the file's stem
    ext: str  # lower-case tag in the output name: dbd, sbd, dcd, dba, csv...
    kind: str  # "flight", "science", "merged" (flight and science in one table) or "unknown"
    glider: str | None = None
    order_key: tuple = ()  # (year, doy, mission, segment) from the header: segments sort by this
    fileopen_s: float | None = None  # header fileopen_time as Unix seconds
    header: dict[str, str] = field(default_factory=dict, hash=False, compare=False)

    @property
    def output_name(self) -> str:
        return f"{self.segment}.{self.ext}.parquet"


@dataclass
class DecodedLog:
    """A decoded file: sensors as columns in their own dtypes plus `time`, and what to keep of the file."""

    table: pa.Table
    sensors: list[tuple[str, str, int]]  # the file's full sensor list: (name, units, bytes)
    header: dict[str, str]
    flags: list[str] = field(default_factory=list)  # damage that was survived, e.g. a corrupt tail
    metadata: dict[str, str] = field(default_factory=dict)  # adapter-specific extras for the Parquet footer


@dataclass(frozen=True)
class ReadContext:
    """Run-wide settings an adapter may need."""

    cache_dirs: tuple[Path, ...] = ()  # folders given with --cache-dir, searched first
    scratch_cache: Path | None = None  # a private folder of normalised caches handed to the decoder
    raw_compression: str = "lz4"  # the raw Parquet codec: "lz4" or "zstd" ([ingest] raw_compression)
    narrow: frozenset[str] = frozenset()  # the columns the stages after ingest read back (`narrow`); none: no companions
    narrow_dir: Path | None = None  # where the companions go


class Adapter(Protocol):
    """One input format. An adapter may also name `libraries`: the modules its `read` imports
    (heavy ones are imported there, not at the top, so that a command that decodes nothing does
    not pay for them); the decode stage imports them before its workers fork, so that they share
    them instead of each importing its own."""

    name: str

    def sniff(self, path: Path, head: bytes) -> bool: ...

    def identify(self, path: Path, head: bytes) -> LogIdentity: ...

    def read(self, ident: LogIdentity, ctx: ReadContext) -> DecodedLog: ...


def parse_long_name(name: str) -> tuple[str, tuple] | None:
    """`usf-bass-2016-252-1-8` -> ("usf-bass", (2016, 252, 1, 8)); None when it is not one."""
    m = LONG_NAME.match(name.strip())
    if not m:
        return None
    key = tuple(int(m[g]) for g in ("year", "doy", "mission", "segment"))
    return m["glider"], key


def name_problem(name: str) -> str | None:
    """Why `name` cannot be a glider or segment name (and so a path part); None when it can."""
    if len(name) > MAX_NAME_CHARS:
        return f"{len(name)} characters (at most {MAX_NAME_CHARS})"
    if not SAFE_NAME.fullmatch(name):
        bad = sorted({c for c in name if not (c.isascii() and (c.isalnum() or c in "_-."))})
        if bad:
            return "characters a Slocum name never has: " + " ".join(repr(c) for c in bad)
        return "empty" if not name else "starts with a dot"
    return None


def check_identity(ident: LogIdentity) -> LogIdentity:
    """The identity, or RejectedFile when its glider or segment name could not be a safe path part."""
    for what, name in (("glider", ident.glider), ("segment", ident.segment)):
        if name is not None and (why := name_problem(name)):
            raise RejectedFile(f"unsafe {what} name {name[:80]!r}: {why}")
    return ident


def name_from_stem(stem: str) -> str:
    """A segment name from a file's own name (CSV exports, DBA without a header name): the operator's
    file name, with what a Slocum name cannot hold replaced by `_` (a file name holds no `/`)."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).lstrip(".")[:MAX_NAME_CHARS]
    return cleaned or "unnamed"


def kind_of_ext(ext: str) -> str:
    ext = ext.lower()
    if ext in FLIGHT_EXTS:
        return "flight"
    if ext in SCIENCE_EXTS:
        return "science"
    return "unknown"
