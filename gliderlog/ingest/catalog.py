"""What a set of inputs holds: every log's identity, grouped into deployments, segments in order.

Only headers are read here, so a catalogue of a whole mission folder is cheap.
"""

from __future__ import annotations

import math
import os
import stat
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gliderlog.ingest.base import LogIdentity, RejectedFile
from gliderlog.ingest.registry import identify

# A glider's files more than this far apart in time start a new deployment.
DEPLOYMENT_GAP_S = 5 * 86400.0


@dataclass
class Reject:
    path: Path
    reason: str
    traceback: str | None = None  # set for a failure of ours, not of the input (an internal error)


@dataclass
class Deployment:
    glider: str
    logs: list[LogIdentity] = field(default_factory=list)  # in segment order, flight before science

    def joined(self, other: "Deployment") -> "Deployment":
        """One deployment of both's logs, in segment order."""
        return Deployment(self.glider, sorted(self.logs + other.logs, key=_sort_key))

    def segments(self) -> dict[str, list[LogIdentity]]:
        """Files per segment, in order: a flight file and a science file of one segment are a pair."""
        out: dict[str, list[LogIdentity]] = {}
        for log in self.logs:
            out.setdefault(log.segment, []).append(log)
        return out


@dataclass
class Catalog:
    deployments: list[Deployment]
    rejects: list[Reject]  # files claimed by an adapter whose header cannot be read
    skipped: list[Path]  # files no adapter claims (caches, notes, ...)
    gap_s: float = DEPLOYMENT_GAP_S  # what split the deployments; their records split them again once decoded


def walk(inputs: list[Path]) -> tuple[list[Path], list[Reject]]:
    """Every file under the inputs (folders recursively, `cache` folders and hidden entries
    skipped), and the inputs that cannot be read as files (missing; a pipe or device)."""
    files, missing = [], []

    def add(path: Path) -> None:
        try:
            mode = path.stat().st_mode
        except OSError:  # a dangling link, or gone: identify() says why it cannot be read
            files.append(path)
            return
        if stat.S_ISREG(mode):
            files.append(path)
        else:  # opening a pipe would wait for a writer for ever
            missing.append(Reject(path, "not a regular file (a pipe, socket or device): not read"))

    for item in inputs:
        if item.is_dir():
            for root, dirs, names in os.walk(item):
                dirs[:] = sorted(d for d in dirs if d.lower() != "cache" and not d.startswith("."))
                for n in sorted(names):
                    if not n.startswith("."):
                        add(Path(root) / n)
        elif item.exists():
            add(item)
        else:
            missing.append(Reject(item, "no such file or folder"))
    seen, unique = set(), []
    for f in files:
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique, missing


def _sort_key(log: LogIdentity) -> tuple:
    kind_rank = {"flight": 0, "merged": 1, "science": 2}.get(log.kind, 3)
    order = log.order_key or (math.inf,)
    return (order, log.fileopen_s if log.fileopen_s is not None else math.inf, log.segment, kind_rank, log.ext)


def build_catalog(inputs: list[Path], explicit: set[Path] | None = None, gap_s: float = DEPLOYMENT_GAP_S) -> Catalog:
    """Identify every file; group each glider's logs into deployments by time gaps."""
    files, rejects = walk(inputs)
    explicit = {p.resolve() for p in (explicit or {p for p in inputs if p.is_file()})}
    by_glider: dict[str, list[LogIdentity]] = defaultdict(list)
    skipped = []
    for path in files:
        try:
            ident = identify(path)
        except RejectedFile as exc:
            rejects.append(Reject(path, str(exc)))
            continue
        except OSError as exc:
            rejects.append(Reject(path, f"cannot read: {exc.strerror or exc}"))
            continue
        if ident is None:
            if path.resolve() in explicit:
                rejects.append(Reject(path, "not a Slocum log this tool reads (binary, DBA or CSV)"))
            else:
                skipped.append(path)
            continue
        by_glider[ident.glider or "unknown"].append(ident)
    rejects += _folders_without_logs(inputs, [i.path for logs in by_glider.values() for i in logs]
                                     + [r.path for r in rejects], skipped)
    return Catalog(group_deployments([i for logs in by_glider.values() for i in logs], gap_s), rejects, skipped, gap_s)


def _folders_without_logs(inputs: list[Path], claimed: list[Path], skipped: list[Path]) -> list[Reject]:
    """A folder given as input holding no log (none read, none rejected) is named: the wrong folder
    in a scheduled command should not pass as a run with nothing to do."""
    out = []
    for item in (i for i in inputs if i.is_dir()):
        root = item.resolve()
        def under(p: Path) -> bool:
            return p.is_relative_to(item) or p.resolve().is_relative_to(root)
        if any(under(p) for p in claimed):
            continue
        out.append(Reject(item, no_logs_reason(sum(1 for p in skipped if under(p)))))
    return out


def no_logs_reason(others: int) -> str:
    """Why a folder given as input (or a watched inbox) is one: it holds `others` files, none a log."""
    what = f"{others} other file{'s' if others != 1 else ''}" if others else "no files"
    return (f"no glider logs in this folder ({what}; gliderlog reads Slocum binary logs .dbd/.ebd/.sbd/.tbd/.mbd/.nbd "
            "and their compressed .?cd, DBA and CSV)")


def group_deployments(idents: list[LogIdentity], gap_s: float = DEPLOYMENT_GAP_S) -> list[Deployment]:
    """Each glider's logs in segment order, split into deployments where files are more than `gap_s` apart."""
    by_glider: dict[str, list[LogIdentity]] = defaultdict(list)
    for ident in idents:
        # one glider whatever the letter case: deployment folders differing only in case would be
        # one folder on a case-insensitive file system
        by_glider[(ident.glider or "unknown").casefold()].append(ident)
    deployments = []
    for key in sorted(by_glider):
        logs = sorted(by_glider[key], key=_sort_key)
        glider = Counter(log.glider or "unknown" for log in logs).most_common(1)[0][0]
        opened = _without_lone_times([log.fileopen_s for log in logs], gap_s)
        current: Deployment | None = None
        last_t = None
        for log, t in zip(logs, opened):
            if current is None or (t is not None and last_t is not None and t - last_t > gap_s):
                current = Deployment(glider)
                deployments.append(current)
            current.logs.append(log)
            last_t = t if t is not None else last_t
    return deployments


def _without_lone_times(times: list[float | None], gap_s: float) -> list[float | None]:
    """The files' open times in segment order, with a time that jumps more than `gap_s` away from
    both its neighbours while they agree with each other set to None: one damaged header must
    not split a mission in two (the files after it would join it in a deployment of its own)."""
    t = np.array([np.nan if x is None else x for x in times], dtype="float64")
    known = np.flatnonzero(np.isfinite(t))
    if len(known) < 3:
        return list(times)
    k = t[known]
    prev, here, nxt = k[:-2], k[1:-1], k[2:]
    lone = (np.abs(here - prev) > gap_s) & (np.abs(nxt - here) > gap_s) & (np.abs(nxt - prev) <= gap_s)
    out = list(times)
    for i in known[1:-1][lone]:
        out[i] = None
    return out
