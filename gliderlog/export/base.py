"""The one small interface every export format implements, and what they share.

An exporter turns a processed deployment (raw/ and navigation/) into files under
`OUT/<deployment>/export/<format>/`, given the deployment's metadata. Formats live one per module
in this package and are registered in `registry.py`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from gliderlog.atomic import write_json

if TYPE_CHECKING:
    from gliderlog.export.metadata import Metadata
    from gliderlog.export.observations import Observations
    from gliderlog.export.profiles import ProfileParams


class ExportError(ValueError):
    """A deployment that cannot be exported as asked (no CTD records, unknown units); the message
    says why. A bug of ours is any other exception."""


@dataclass
class ExportResult:
    folder: Path  # where the files are
    written: list[Path] = field(default_factory=list)
    unchanged: int = 0  # files left as they were: their content would be the same
    removed: list[Path] = field(default_factory=list)  # files of profiles that no longer exist
    unplaced: int = 0  # profiles left out: the track does not reach them (no position to give)

    def summary(self, root: Path) -> dict:
        out = {"folder": str(self.folder.relative_to(root)), "written": len(self.written),
               "unchanged": self.unchanged, "removed": len(self.removed)}
        if self.unplaced:
            out["left_out_without_position"] = self.unplaced
        return out


def export_notes(report: dict) -> list[str]:
    """What a deployment's export left undone, from its report (for the lines `process` and
    `watch` print under the deployment): profiles left out, formats not written."""
    section = report.get("export") or {}
    notes = []
    for fmt, summary in section.items() if isinstance(section, dict) else ():
        if not isinstance(summary, dict):
            continue
        if summary.get("left_out_without_position"):
            notes.append(f"{fmt} export: {summary['left_out_without_position']} profile(s) left out: the track does "
                         "not reach them (no flight log of their time)")
        if summary.get("skipped"):
            notes.append(f"{fmt} export not written: {summary['skipped']}")
    return notes


class Exporter(Protocol):
    name: str
    required: dict[str, tuple[str, ...]]  # metadata section -> keys that must be given

    def export(self, folder: Path, obs: Observations, meta: Metadata, *, profile_params: ProfileParams,
               workers: int | None = None) -> ExportResult:
        """Write this format's files for the deployment in `folder`; return what was done."""
        ...


class Manifest:
    """What the last export wrote into a folder: file name -> digest of its content (less the dates
    of writing). A file whose new digest equals the recorded one, and which is still there, is left
    as it is, so a re-export after new logs rewrites only the profiles that changed. Kept beside the
    format's folder (`export/<format>.manifest.json`) so that the folder holds only files to submit."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.path = folder.parent / f"{folder.name}.manifest.json"
        try:
            self.previous: dict[str, str] = json.loads(self.path.read_text())["files"]
        except (OSError, ValueError, KeyError, TypeError):
            self.previous = {}
        self.current: dict[str, str] = {}

    def unchanged(self, name: str, digest: str) -> bool:
        return self.previous.get(name) == digest and (self.folder / name).exists()

    def finish(self, result: ExportResult) -> None:
        """Remove the files of the last export that this one did not write again, then record this
        one. The folder is the export's: a file in it that this export did not write (one of a run
        killed before it recorded them, or of a manifest lost) is stale too, or it would be
        submitted beside the profile it overlaps."""
        held = {p.name for p in self.folder.glob("*.nc")} if self.folder.is_dir() else set()
        for name in sorted((set(self.previous) | held) - set(self.current)):
            stale = self.folder / name
            if stale.exists():
                stale.unlink()
                result.removed.append(stale)
        write_json(self.path, {"format": self.folder.name, "files": self.current,
                               "left_out_without_position": result.unplaced})
