"""The one place formats are registered. A new format is one new module plus one line here."""

from __future__ import annotations

import calendar
import dataclasses
import time
from pathlib import Path

from gliderlog.ingest.archive import ArchiveAdapter
from gliderlog.ingest.base import Adapter, LogIdentity, check_identity
from gliderlog.ingest.binary import BinaryAdapter
from gliderlog.ingest.csv import CsvAdapter
from gliderlog.ingest.dba import DbaAdapter
from gliderlog.ingest.timecheck import AFTER_OPEN_S, BEFORE_OPEN_S, plausible_epoch

ADAPTERS: dict[str, Adapter] = {a.name: a for a in (BinaryAdapter(), DbaAdapter(), CsvAdapter(), ArchiveAdapter())}
HEAD_BYTES = 1 << 16  # enough for any header and label lines, and the first LZ4 block


def adapter_for(path: Path, head: bytes) -> Adapter | None:
    for adapter in ADAPTERS.values():
        if adapter.sniff(path, head):
            return adapter
    return None


def identify(path: Path) -> LogIdentity | None:
    """The file's identity; None when no adapter claims it; RejectedFile when one does but cannot read
    it, or when the names it gives could not be safe output path parts."""
    with path.open("rb") as f:
        head = f.read(HEAD_BYTES)
    adapter = adapter_for(path, head)
    return None if adapter is None else trusted_fileopen(check_identity(adapter.identify(path, head)))


def trusted_fileopen(ident: LogIdentity) -> LogIdentity:
    """The identity without its header `fileopen_time` where that cannot be true: not a plausible
    epoch, or before the mission day its long name gives (glider-YYYY-DDD-M-S), or over
    AFTER_OPEN_S after it. Such a time must not order, split or name a deployment."""
    t = ident.fileopen_s
    if t is None:
        return ident
    ok = plausible_epoch(t)
    if ok and len(ident.order_key) == 4:
        year, doy = ident.order_key[:2]
        first_day = time.gmtime(t).tm_year - 1  # a long name's mission day may be in the year before
        if first_day <= year <= first_day + 1 and 1 <= doy <= 366:
            day = calendar.timegm((year, 1, 1, 0, 0, 0)) + (doy - 1) * 86400.0
            ok = day - BEFORE_OPEN_S <= t <= day + AFTER_OPEN_S
        else:
            ok = False
    return ident if ok else dataclasses.replace(ident, fileopen_s=None)
