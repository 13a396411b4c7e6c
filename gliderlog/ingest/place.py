"""Placing a deployment's decoded tables: each staged file renamed into `OUT/<deployment>/raw/`
once the deployment is named, byte-identical copies read once, clashing names rejected, and a
folder holding tables of other logs left as it was."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from gliderlog.atomic import UnsafePath, inside
from gliderlog.ingest.catalog import Deployment, Reject
from gliderlog.ingest.report import ingest_report, say_copies

if TYPE_CHECKING:
    from gliderlog.ingest.run import FileResult


@dataclass
class DeploymentResult:
    name: str
    folder: Path
    files: list[FileResult]
    rejects: list[Reject]
    report: dict  # its ingest report, the start of report.json


def stale_raw(raw: Path, dep: Deployment) -> list[str]:
    """The raw tables in `raw/` that no log of `dep` writes: left by an earlier run over other
    logs (another mission whose first record fell in the same minute, a log since removed from
    the input). Navigation and replay read every table there, so they would mix them in."""
    if not raw.is_dir():
        return []
    ours = {log.output_name.casefold() for log in dep.logs}
    return sorted(p.name for p in raw.glob("*.parquet") if p.name.casefold() not in ours)


def stale_reason(stale: list[str]) -> str:
    shown = ", ".join(stale[:3]) + (f" and {len(stale) - 3} more" if len(stale) > 3 else "")
    return (f"left as it was: its raw/ holds {len(stale)} table(s) of logs not among this run's inputs "
            f"({shown}), which would be navigated with them (an earlier run over other logs, or another "
            "mission starting the same minute). Process into another --out, or remove the folder, or "
            "those tables, first")


def place_deployment(name: str, dep: Deployment, results: dict[Path, FileResult], out: Path) -> DeploymentResult:
    """Rename a deployment's staged files into place; its report is made, not written."""
    folder = inside(out, name)
    files, rejects, copies = place_files(dep, results, folder / "raw")
    say_copies([(c.ident.path, c.same_as) for c in copies])
    return DeploymentResult(name, folder, files, rejects, ingest_report(name, dep, files, rejects, copies, folder / "raw"))


def _remove_earlier(raw: Path, name: str) -> None:
    try:
        inside(raw, name).unlink(missing_ok=True)
    except UnsafePath:  # never written, then
        pass


def place_files(dep: Deployment, results: dict[Path, FileResult],
                raw: Path) -> tuple[list[FileResult], list[Reject], list[FileResult]]:
    """Rename each staged file of `dep` into `raw/`; a result without a staged file is already in place.
    A rejected log's table from an earlier run goes (`process` over the inputs would have none),
    unless another log of the same output name is placed or the failure was ours (an internal error).
    A byte-identical copy of a log placed before it is neither placed nor rejected: its result's
    `same_as` names that log.

    Returns the deployment's files, rejects and copies in segment order, as its report lists them.
    """
    raw.mkdir(parents=True, exist_ok=True)
    files, rejects, copies, taken = [], [], [], {}
    # a log in place from an earlier watch pass keeps its output: a copy arriving later is the copy
    for log in sorted(dep.logs, key=lambda log: not results[log.path].placed):
        r = results[log.path]
        # keyed without case: two names differing only in case would be one file on a
        # case-insensitive file system (macOS, Windows shares), the second silently replacing the first
        key = log.output_name.casefold()
        if r.reason is None and key in taken:
            first, name = taken[key]
            if name == log.output_name and r.sha256 and r.sha256 == results[first].sha256:
                # a backup copy of the same file, often beside it: nothing to choose between
                r.same_as = first
                if r.staged is not None:
                    r.staged.unlink(missing_ok=True)
                    r.staged = None
                copies.append(r)
                continue
            if name == log.output_name:
                r.reason = (f"same segment and extension as {first}, with other content: {name} is written "
                            "once (remove the copy that is not the glider's)")
            else:
                r.reason = (f"{log.output_name} differs only in letter case from {name} of {first} "
                            "(one file on a case-insensitive file system): written once")
            if r.staged is not None:
                r.staged.unlink(missing_ok=True)
        if r.reason is not None:
            rejects.append(Reject(log.path, r.reason, r.traceback))
            # its table from an earlier run: the log it came from is no more; unless the failure was
            # ours (an internal error says nothing of the log: its good table stays)
            if key not in taken and not r.traceback:
                _remove_earlier(raw, log.output_name)
            continue
        if r.staged is not None:
            try:
                dest = inside(raw, log.output_name)
            except UnsafePath as exc:
                r.staged.unlink(missing_ok=True)
                r.staged, r.reason = None, str(exc)
                rejects.append(Reject(log.path, r.reason))
                continue
            os.replace(r.staged, dest)
            r.staged = None
        r.same_as = None
        taken[key] = (log.path, log.output_name)
        files.append(r)
    at = {log.path: i for i, log in enumerate(dep.logs)}
    files.sort(key=lambda r: at[r.ident.path])
    rejects.sort(key=lambda r: at[r.path])
    copies.sort(key=lambda r: at[r.ident.path])
    return files, rejects, copies

