"""Finding sensor-list caches (`<crc>.cac`, LZ4 `.ccc`) and handing the decoder clean copies.

Users keep caches in many shapes: upper-case names, CRLF line endings, compressed `.ccc`, in a
`cache/` folder beside the logs or further up. The decoder wants one folder of `<crc>.cac`
files, so each cache found is normalised once into a private scratch folder. That folder also
receives the caches xarray-dbd writes for files with an inline sensor list, so nothing is ever
written into the user's folders.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

from gliderlog.ingest.base import RejectedFile
from gliderlog.ingest.slocum_header import lz4_blocks

CACHE_SUFFIXES = (".cac", ".ccc")


@lru_cache(maxsize=4096)
def _listing(folder: Path) -> dict[str, Path]:
    """Lower-cased name -> path for the files of a folder (empty when it is not one)."""
    try:
        return {e.name.lower(): Path(e.path) for e in os.scandir(folder) if e.is_file()}
    except OSError:
        return {}


@lru_cache(maxsize=4096)
def _cache_subfolders(folder: Path) -> tuple[Path, ...]:
    try:
        return tuple(Path(e.path) for e in os.scandir(folder) if e.is_dir() and e.name.lower() == "cache")
    except OSError:
        return ()


def search_folders(log: Path, cache_dirs: tuple[Path, ...]) -> list[Path]:
    """Where a log's cache may be: every --cache-dir, then `cache/` beside the log and above it."""
    folders = list(cache_dirs)
    for parent in [log.parent, *log.parent.parents]:
        folders.extend(_cache_subfolders(parent))
    return folders


def find_cache(crc: str, log: Path, cache_dirs: tuple[Path, ...]) -> Path:
    """The cache file for `crc`, or RejectedFile naming the CRC and every folder searched."""
    folders = search_folders(log.resolve(), tuple(cache_dirs))
    for folder in folders:
        listing = _listing(folder)
        for suffix in CACHE_SUFFIXES:
            hit = listing.get(crc.lower() + suffix)
            if hit is not None:
                return hit
    where = ", ".join(str(f) for f in folders) or "(no cache folder found beside or above the file)"
    raise RejectedFile(
        f"sensor-list cache {crc.lower()}.cac (or .ccc) not found; searched: {where}. "
        "Copy the glider's cache files there or pass --cache-dir"
    )


def materialise(crc: str, source: Path, scratch: Path) -> Path:
    """Write `<crc>.cac` (plain, LF line endings) from `source` into a folder of the scratch space
    kept for that source, once per run, and return the folder to hand the decoder. One folder per
    source: two caches of one CRC in different places (one of them damaged, or another group's)
    must each serve only the logs that found them."""
    folder = scratch / hashlib.sha256(str(source.resolve()).encode()).hexdigest()[:16]
    targets = {folder / f"{crc.lower()}.cac", folder / f"{crc}.cac"}
    if all(t.exists() for t in targets):
        return folder
    folder.mkdir(exist_ok=True)
    raw = source.read_bytes()
    if source.suffix.lower() == ".ccc":
        try:
            raw = b"".join(lz4_blocks(raw))
        except RejectedFile as exc:
            raise RejectedFile(f"cache {source} is damaged: {exc}") from None
    raw = raw.replace(b"\r\n", b"\n")
    for target in targets:
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        tmp.write_bytes(raw)
        os.replace(tmp, target)
    return folder
