"""The one place export formats are registered, and the stage that runs them for a deployment."""

from __future__ import annotations

from pathlib import Path

from gliderlog.export.base import ExportError, Exporter
from gliderlog.export.metadata import Metadata, MetadataError, load_metadata
from gliderlog.export.ngdac import NgdacExporter
from gliderlog.export.og1 import Og1Exporter
from gliderlog.export.observations import build_observations
from gliderlog.export.profiles import ProfileParams

EXPORTERS: dict[str, Exporter] = {e.name: e for e in (NgdacExporter(), Og1Exporter())}
PROFILE_KEYS = {"profile_prominence_m": "prominence_m", "profile_min_rate_mps": "min_rate_mps",
                "profile_min_span_m": "min_span_m", "profile_min_points": "min_points",
                "profile_smooth_s": "smooth_s", "profile_max_gap_s": "max_gap_s"}


def exporters_for(formats) -> list[Exporter]:
    unknown = [f for f in formats if f not in EXPORTERS]
    if unknown:
        raise MetadataError(f"unknown export format(s) {', '.join(unknown)}; known: {', '.join(EXPORTERS)}")
    return [EXPORTERS[f] for f in formats]


def checked_metadata(formats, metadata: Path | str | None) -> Metadata | None:
    """The metadata file, loaded and checked for every attribute each format requires, before any
    work is done: a run that would fail at its end fails at its start, naming what is missing."""
    chosen = exporters_for(formats)
    if not chosen:
        return None
    if not metadata:
        raise MetadataError(f"the {', '.join(formats)} export needs a metadata file "
                            "(--metadata, or [export] metadata in the pipeline); see pipelines/metadata.example.toml")
    meta = load_metadata(metadata)
    for exporter in chosen:
        meta.require(exporter.name, exporter.required)
    return meta


def profile_params(section: dict) -> ProfileParams:
    return ProfileParams(**{PROFILE_KEYS[k]: v for k, v in section.items() if k in PROFILE_KEYS})


def export_deployment(folder: Path, formats, meta: Metadata, *, params: ProfileParams = ProfileParams(),
                      workers: int | None = None, report: dict | None = None) -> dict:
    """Write each format's files for the processed deployment in `folder` (of `report`, where the
    caller holds one newer than its report.json); the report's export section.

    A deployment a format cannot be made from (no CTD records) is reported with the reason and
    raises nothing; any other exception is a bug of ours and propagates."""
    section = {}
    try:
        obs = build_observations(folder, report)
    except ExportError as exc:
        return {f: {"skipped": str(exc)} for f in formats}
    for exporter in exporters_for(formats):
        try:
            section[exporter.name] = exporter.export(folder, obs, meta, profile_params=params, workers=workers).summary(folder)
        except ExportError as exc:
            section[exporter.name] = {"skipped": str(exc)}
    return section


def export_unit(folder: Path, formats, meta: Metadata, params: ProfileParams, workers: int | None) -> tuple[Path, dict]:
    """One deployment's export as a unit of work for an executor: (folder, its report section)."""
    return folder, export_deployment(folder, formats, meta, params=params, workers=workers)
