"""Comparing two output folders as a user would: Parquet values and footers, MCAP messages per topic,
report.json apart from when it was generated. Shared by the workers, kill and watch-loop tests."""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
from mcap.reader import make_reader

VOLATILE_REPORT_KEYS = {"generated_utc"}


def visible_files(out: Path) -> list[str]:
    """Every output file under out, relative, hidden ones (state, temporaries) left aside."""
    return sorted(str(p.relative_to(out)) for p in out.rglob("*")
                  if p.is_file() and not any(part.startswith(".") for part in p.relative_to(out).parts))


def hidden_files(out: Path) -> list[str]:
    """Temporaries: hidden files outside the watcher's own state folder."""
    return sorted(str(p.relative_to(out)) for p in out.rglob("*")
                  if p.is_file() and ".gliderlog" not in p.relative_to(out).parts
                  and any(part.startswith(".") for part in p.relative_to(out).parts))


def mcap_messages(path: Path) -> dict[str, tuple[int, str]]:
    """Per topic: message count and a sha256 of every (log time, publish time, data), in file order."""
    digests, counts = defaultdict(hashlib.sha256), defaultdict(int)
    with open(path, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            d = digests[channel.topic]
            d.update(m.log_time.to_bytes(8, "little") + m.publish_time.to_bytes(8, "little") + m.data)
            counts[channel.topic] += 1
    return {t: (counts[t], digests[t].hexdigest()) for t in counts}


def report_without_volatile(path: Path) -> dict:
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in VOLATILE_REPORT_KEYS}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    return strip(json.loads(path.read_text()))


def read_whole(path: Path):
    """Read one output completely (raises on a half-written file): a comparable value."""
    if path.suffix == ".parquet":
        t = pq.read_table(path)
        return ("parquet", t.schema, t.schema.metadata, t.to_pandas())
    if path.suffix == ".mcap":
        return ("mcap", mcap_messages(path))
    if path.suffix == ".json":
        return ("json", report_without_volatile(path))
    return ("bytes", path.read_bytes())


def assert_equal_output(a: Path, b: Path, what: str) -> None:
    """One output file equal to another in content (see read_whole)."""
    x, y = read_whole(a), read_whole(b)
    assert x[0] == y[0], what
    if x[0] == "parquet":
        assert x[1] == y[1], f"{what}: schema"
        assert x[2] == y[2], f"{what}: footer metadata"
        pd.testing.assert_frame_equal(x[3], y[3], obj=what)
    else:
        assert x[1:] == y[1:], what


def assert_same_outputs(got: Path, want: Path, *, files: list[str] | None = None) -> None:
    """got holds the outputs want holds (the same visible files unless `files` names which), each equal."""
    names = visible_files(want) if files is None else files
    if files is None:
        assert visible_files(got) == names, {"extra": sorted(set(visible_files(got)) - set(names)),
                                             "missing": sorted(set(names) - set(visible_files(got)))}
    for name in names:
        assert_equal_output(got / name, want / name, name)
