"""The one place formats are registered. A new format is one new module plus one line here."""

from __future__ import annotations

from pathlib import Path

from gliderlog.ingest.base import Adapter, LogIdentity, RejectedFile
from gliderlog.ingest.binary import BinaryAdapter
from gliderlog.ingest.csv import CsvAdapter
from gliderlog.ingest.dba import DbaAdapter

ADAPTERS: dict[str, Adapter] = {a.name: a for a in (BinaryAdapter(), DbaAdapter(), CsvAdapter())}
HEAD_BYTES = 1 << 16  # enough for any header and label lines, and the first LZ4 block


def adapter_for(path: Path, head: bytes) -> Adapter | None:
    for adapter in ADAPTERS.values():
        if adapter.sniff(path, head):
            return adapter
    return None


def identify(path: Path) -> LogIdentity | None:
    """The file's identity; None when no adapter claims it; RejectedFile when one does but cannot read it."""
    with path.open("rb") as f:
        head = f.read(HEAD_BYTES)
    adapter = adapter_for(path, head)
    return None if adapter is None else adapter.identify(path, head)
