"""Finding sensor-list caches (`<crc>.cac`, LZ4 `.ccc`) and handing the decoder clean copies.

Users keep caches in many shapes: upper-case names, CRLF line endings, compressed `.ccc`, beside
the logs or in a folder beside them or further up: `cache/`, pyglider's `cac/`, dbdreader's
`.dinkumcache/`, or a flight card's `STATE/CACHE/` (beside its `LOGS/`). The decoder wants one folder of `<crc>.cac`
files, so each cache found is normalised once into a private scratch folder. That folder also
receives the caches xarray-dbd writes for files with an inline sensor list, so nothing is ever
written into the user's folders.
"""

from __future__ import annotations

import hashlib
import os
import re
import zlib
from functools import lru_cache
from pathlib import Path

from gliderlog.ingest.base import RejectedFile
from gliderlog.ingest.slocum_header import lz4_blocks

CACHE_SUFFIXES = (".cac", ".ccc")
CACHE_FOLDERS = {"cache", "cac", ".dinkumcache"}  # lower case; and state/cache, as on the glider's card


def _version(folder: Path) -> int | None:
    """The folder's mtime: it changes as entries come and go, so a memo keyed by it never holds a
    listing from before a cache arrived (a watch loop, or a Dask worker, lives for weeks)."""
    try:
        return os.stat(folder).st_mtime_ns
    except OSError:
        return None


def _listing(folder: Path) -> dict[str, Path]:
    """Lower-cased name -> path for the files of a folder (empty when it is not one)."""
    return _listing_at(folder, _version(folder))


@lru_cache(maxsize=4096)
def _listing_at(folder: Path, version: int | None) -> dict[str, Path]:
    try:
        return {e.name.lower(): Path(e.path) for e in os.scandir(folder) if e.is_file()}
    except OSError:
        return {}


def _cache_subfolders(folder: Path) -> tuple[Path, ...]:
    return _cache_subfolders_at(folder, _version(folder))


@lru_cache(maxsize=4096)
def _cache_subfolders_at(folder: Path, version: int | None) -> tuple[Path, ...]:
    found = []
    try:
        for e in sorted(os.scandir(folder), key=lambda e: e.name):
            if not e.is_dir():
                continue
            if e.name.lower() in CACHE_FOLDERS:
                found.append(Path(e.path))
            elif e.name.lower() == "state":  # one level down only: a `state` link to its own folder loops
                found.extend(Path(c.path) for c in sorted(os.scandir(e.path), key=lambda c: c.name)
                             if c.is_dir() and c.name.lower() == "cache")
    except OSError:
        pass
    return tuple(found)


def search_folders(log: Path, cache_dirs: tuple[Path, ...]) -> list[Path]:
    """Where a log's cache may be: every --cache-dir, the log's own folder, then the cache
    folders (`CACHE_FOLDERS`, `state/cache`) beside the log and above it."""
    folders = [*cache_dirs, log.parent]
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
    where = ", ".join(str(f) for f in folders)
    raise RejectedFile(
        f"sensor-list cache {crc.lower()}.cac (or .ccc) not found; searched: {where}. "
        "Copy the glider's cache files there or pass --cache-dir"
    )


_MISSING = re.compile(r"sensor-list cache ([0-9a-f]{8})\.cac \(or \.ccc\) not found")


def missing_cache(reason: str | None) -> str | None:
    """The CRC of the cache a reject `reason` says was not found (`find_cache`'s), else None."""
    m = _MISSING.match(reason or "")
    return m.group(1) if m else None


def cache_found(crc: str, log: Path, cache_dirs: tuple[Path, ...]) -> bool:
    try:
        find_cache(crc, log, cache_dirs)
        return True
    except RejectedFile:
        return False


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


SENSOR_SIZES = {1, 2, 4, 8}


@lru_cache(maxsize=64)  # a mission's files share one list: parsing 1,700 lines a file cost a fifth of decoding it
def list_crc(data: bytes) -> str:
    """Slocum's CRC of sensor-list bytes (8 lowercase hex): the CRC-32 register without its final
    inversion, ``zlib.crc32(data) ^ 0xFFFFFFFF``. It names real ``.cac`` files (their whole
    content) and is the ``sensor_list_crc`` of real files with inline lists (all ``s:`` lines)."""
    return f"{zlib.crc32(data) ^ 0xFFFFFFFF:08x}"


def check_sensor_list(listing: bytes, total: int, per_cycle: int, where: str) -> None:
    """RejectedFile unless `listing` (the `s: T i j size name units` lines of a cache or an inline
    list) is a list a glider could write for a header of `total` sensors, `per_cycle` in the file:
    a line per sensor (or, as some decoders write caches, per sensor in the file), numbered in
    increasing order below total, in-file indices 0..per_cycle-1 once each (-1: not in the file),
    sizes of 1, 2, 4 or 8 bytes. The decoder sizes its buffers from these numbers: a garbled line
    reading index 99999999 had it allocate 22 GiB."""
    try:
        listing.decode("utf-8")
    except UnicodeDecodeError as exc:  # the decoder names its columns with text only
        line = listing.count(b"\n", 0, exc.start) + 1
        raise RejectedFile(f"{where} has a byte that is not text (0x{listing[exc.start]:02x}, line {line} of its "
                           "sensor list): a damaged cache") from None
    lines = [line.split() for line in listing.decode("latin-1").splitlines() if line.startswith("s:")]
    if len(lines) not in (total, per_cycle):
        raise RejectedFile(f"{where} has {len(lines)} sensor lines but the header says total_num_sensors {total} "
                           f"(sensors_per_cycle {per_cycle}): a damaged or foreign cache")
    try:
        numbers = [(int(f[2]), int(f[3]), int(f[4])) for f in lines if len(f) >= 6]
    except ValueError:
        numbers = []
    if len(numbers) != len(lines):
        raise RejectedFile(f"{where} has malformed sensor lines (a damaged cache)")
    index, in_file, size = (list(x) for x in zip(*numbers)) if numbers else ([], [], [])
    if any(b <= a for a, b in zip(index, index[1:])) or (index and not 0 <= index[0] <= index[-1] < total):
        raise RejectedFile(f"{where} numbers its sensors out of order or beyond total_num_sensors {total} (a damaged cache)")
    used = [j for j in in_file if j >= 0]
    if any(j < -1 for j in in_file) or used != list(range(per_cycle)):
        raise RejectedFile(f"{where} has in-file indices that do not fit sensors_per_cycle {per_cycle} (a damaged cache)")
    if not set(size) <= SENSOR_SIZES:
        raise RejectedFile(f"{where} has sensor sizes {sorted(set(size) - SENSOR_SIZES)} (only 1, 2, 4, 8 bytes exist)")
