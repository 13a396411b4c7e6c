"""`gliderlog process`: ingest, navigation, then replay, for every deployment found.

Each stage is a function of files to files; this module only chains them and reads the
pipeline file (`pipelines/default.toml`, or another with the same shape). The navigation and
replay stages are imported where they run: a `watch` pass with nothing new (the scheduled job's
usual pass) reads this module for the pipeline file and should not pay their libraries' imports.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow.parquet as pq

from gliderlog.allocator import large_blocks_mapped, return_freed_memory
from gliderlog.atomic import write_json
from gliderlog.executors import Executor, make_executor
from gliderlog.executors.local import LocalExecutor
from gliderlog.ingest.catalog import build_catalog
from gliderlog.ingest.parquet import CODECS
from gliderlog.ingest.run import STATE_DIR, IngestResult, internal_error, raw_parquet_of
from gliderlog.pipeline_values import check_values
from gliderlog.status import UsageError
from gliderlog.resources import pipelines_dir
from gliderlog.watch.lock import run_lock

if TYPE_CHECKING:
    from gliderlog.nav.navigate import NavParams

DEFAULT_PIPELINE = pipelines_dir() / "default.toml"
# [export]'s metadata file as read when the pipeline was loaded (its sections, as `Metadata` holds them)
METADATA_CONTENT = "metadata_content"


class PipelineError(UsageError, ValueError):
    """A pipeline file that cannot be used; the message names the file and the key."""


def load_pipeline(path: Path | None = None) -> dict:
    """The default pipeline, with the sections and keys of `path` (if any) laid over it."""
    config = tomllib.loads(DEFAULT_PIPELINE.read_text())
    if path is None:
        return config
    try:
        given = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise PipelineError(f"{path}: {exc}") from None
    for section, values in given.items():
        if section not in config:
            raise PipelineError(f"{path}: unknown section [{section}]; known: {', '.join(config)}")
        if not isinstance(values, dict):
            raise PipelineError(f"{path}: {section} = {values!r} must be a section, [{section}]")
        unknown = set(values) - set(config[section])
        if unknown:
            raise PipelineError(f"{path}: unknown key(s) {', '.join(sorted(unknown))} in [{section}]")
    problems = check_values(given, config)
    if problems:
        raise PipelineError(f"{path}: " + "; ".join(problems))
    for section, values in given.items():
        config[section] = {**config[section], **values}
    meta = config["export"].get("metadata", "")
    if meta and not Path(meta).is_absolute():  # relative to the pipeline file, wherever the run starts
        config["export"]["metadata"] = str(Path(path).resolve().parent / meta)
    check_export(config, path)
    raw_compression(config)
    try:
        nav_params(config)  # its choices (method, dr_step, ...), before any log is read
    except (TypeError, ValueError) as exc:
        raise PipelineError(f"{path}: [navigation] {exc}") from None
    return config


def check_export(config: dict, path: Path | None = None) -> None:
    """The [export] formats are known and the metadata file gives all they require: checked before
    any log is read, so that a run does not fail at its end for a missing attribute."""
    from gliderlog.export.metadata import MetadataError
    from gliderlog.export.registry import checked_metadata, profile_params

    section = config["export"]
    try:
        meta = checked_metadata(list(section["formats"]), section.get("metadata") or None)
        profile_params(section)
    except (MetadataError, TypeError) as exc:
        raise PipelineError(f"{path or DEFAULT_PIPELINE}: [export] {exc}") from None
    if meta is not None:  # read once, as the pipeline is: a unit never meets a file edited since
        section[METADATA_CONTENT] = dataclasses.asdict(meta)


def raw_compression(config: dict) -> str:
    codec = config["ingest"].get("raw_compression", "lz4")
    if codec not in CODECS:
        raise PipelineError(f"[ingest] raw_compression = {codec!r}: one of {', '.join(CODECS)}")
    return codec


def narrow_columns(config: dict) -> frozenset[str]:
    """The raw columns navigation, the replay and the exports read back: what a wide raw file's
    companion holds (`ingest.narrow`)."""
    from gliderlog.export.observations import CTD
    from gliderlog.nav.inputs import NAV_SENSORS
    from gliderlog.nav.navigate import SENSORS
    from gliderlog.nav.records import PHYSICAL_LIMITS

    return frozenset(("time", "m_present_time", "sci_m_present_time", *NAV_SENSORS, *SENSORS, *PHYSICAL_LIMITS,
                      *CTD.values(), *config["replay"]["sensors"]))


def nav_params(config: dict) -> NavParams:
    from gliderlog.nav.navigate import NavParams

    names = {f.name for f in dataclasses.fields(NavParams)}
    section = config.get("navigation", {})
    unknown = set(section) - names
    if unknown:
        raise PipelineError(f"[navigation] key(s) {', '.join(sorted(unknown))} are not navigation parameters")
    return NavParams(**section)


def raw_to_navigation(deployment: Path, params: NavParams, inputs: str = "", narrow: dict[str, Path] | None = None) -> dict:
    """`deployment/raw/*.parquet` -> `deployment/navigation/{fixes,trajectory,currents}.parquet`;
    `inputs` (a digest of what they are made from) goes in their metadata; `narrow`: the raw
    files' companions (`ingest.narrow`), read instead where they hold what navigation reads.

    Returns the report's navigation section.
    """
    from gliderlog.nav.inputs import flight_records
    from gliderlog.nav.navigate import SENSORS, navigate
    from gliderlog.nav.records import PHYSICAL_LIMITS
    from gliderlog.tables import write_frame

    with large_blocks_mapped():
        records, used = flight_records(deployment / "raw", SENSORS, narrow)
        return_freed_memory()
        impossible = {name: {"dropped": n, "limits": PHYSICAL_LIMITS[name]} for name, n in records.impossible.items()}
        result = navigate(records, params)
        del records  # the tables are written without the deployment's sensors held
        out = deployment / "navigation"
        out.mkdir(exist_ok=True)
        meta = {"gliderlog.pipeline": json.dumps(dataclasses.asdict(params)), **({"gliderlog.inputs": inputs} if inputs else {})}
        write_frame(result.fixes, out / "fixes.parquet", "fixes", meta)
        write_frame(result.trajectory, out / "trajectory.parquet", "trajectory", meta)
        write_frame(result.currents, out / "currents.parquet", "currents", meta)
        report = {"sources": used, "impossible_readings": impossible, **result.report}
        del result
    return_freed_memory()  # the replay starts from what navigation leaves
    return report


def navigation_of(folder: Path, report: dict, params: NavParams, progress: bool = False) -> dict:
    """The report's navigation section, with the navigation tables in place: the previous
    derivation's when what navigation reads is unchanged since (a `watch` pass bringing only a
    science log: navigation reads none) and its tables are whole; else `raw_to_navigation` anew
    (said on stderr with `progress`). Its "inputs_digest" says what it was made from (`report`'s
    files, the version, `params`)."""
    from gliderlog.nav.inputs import navigation_digest

    digest = navigation_digest(report.get("files", []), dataclasses.asdict(params))
    try:
        previous = json.loads((folder / "report.json").read_text()).get("navigation")
    except (OSError, ValueError, AttributeError):
        previous = None
    if isinstance(previous, dict) and previous.get("inputs_digest") == digest and _tables_made_from(folder / "navigation", digest):
        return previous
    from gliderlog.ingest.narrow import companions

    if progress:  # no bar: the solve is one call; a line, so that seconds of silence are explained
        print(f"{folder.name}: navigation ({params.method}) over {len(report.get('segments', []))} segments",
              file=sys.stderr, flush=True)
    return {**raw_to_navigation(folder, params, inputs=digest, narrow=companions(folder.parent, report)),
            "inputs_digest": digest}


def _tables_made_from(nav: Path, digest: str) -> bool:
    """Each navigation table is whole and says it was made from `digest` (a pass killed between the
    tables and the report leaves tables newer than the report)."""
    try:
        return all((pq.read_metadata(nav / f"{name}.parquet").metadata or {}).get(b"gliderlog.inputs") == digest.encode()
                   for name in ("fixes", "trajectory", "currents"))
    except (OSError, ValueError):  # absent, or not a Parquet file to its footer
        return False


def process(
    inputs: list[Path],
    out: Path,
    *,
    pipeline: Path | None = None,
    cache_dirs: tuple[Path, ...] = (),
    workers: int | None = None,
    executor: str = "local",
    scheduler: str | None = None,
    quiet: bool = False,
) -> tuple[IngestResult, dict[str, str]]:
    """Ingest every log under `inputs`, then derive each deployment's navigation and replay; units
    (a file, a deployment) run on `executor` ("local" processes or "dask", at `scheduler`).

    Returns the ingest result and the deployments whose navigation or replay failed, each with why
    (named on stderr and in their report); the other deployments are still processed.
    """
    config = load_pipeline(pipeline)
    params = nav_params(config)
    gap_s = float(config["ingest"]["deployment_gap_days"]) * 86400.0
    catalog = build_catalog(inputs, gap_s=gap_s)
    with run_lock(out / STATE_DIR / "lock", quiet), \
            make_executor(executor, workers=workers, scheduler=scheduler, quiet=quiet) as run:
        ingest = raw_parquet_of(inputs, out, cache_dirs=cache_dirs, executor=run, quiet=quiet, catalog=catalog,
                                raw_compression=raw_compression(config), narrow=narrow_columns(config))
        release_workers(run)
        failed = dict(sorted((folder.name, reason) for folder, reason in
                             derive_deployments([(d.folder, d.report) for d in ingest.deployments], config, params, run,
                                                quiet) if reason))
    return ingest, failed


def release_workers(executor: Executor) -> None:
    """The local pool's decode workers exit before the derive stage (their memory back for it; one
    deployment is derived in this process): the pool starts again if several deployments need it."""
    if isinstance(executor, LocalExecutor):
        executor.close()


def derive_deployments(deployments: list[tuple[Path, dict]], config: dict, params: NavParams,
                       executor: Executor, quiet: bool = True) -> Iterator[tuple[Path, str | None]]:
    """`derive_deployment` for each (folder, ingest report), one unit each on the executor:
    (folder, None or why it failed) as each finishes, a failure named on stderr; the stages'
    progress on stderr unless `quiet`."""
    given = {Path(folder).absolute(): folder for folder, _ in deployments}  # a Dask worker has its own cwd
    units = [(Path(folder).absolute(), report, config, params, not quiet) for folder, report in deployments]
    for folder, reason in executor.map_unordered(derive_unit, units):
        folder = given.get(folder, folder)
        if reason:
            print(f"gliderlog: {folder.name}: {reason} (traceback in its report.json)", file=sys.stderr)
        yield folder, reason


def derive_unit(folder: Path, report: dict, config: dict, params: NavParams,
                progress: bool = False) -> tuple[Path, str | None]:
    return folder, derive_deployment(folder, report, config, params, progress=progress)


def export_stage(folder: Path, section: dict, report: dict) -> dict:
    from gliderlog.export.metadata import Metadata
    from gliderlog.export.registry import checked_metadata, export_deployment, profile_params

    formats = list(section["formats"])
    given = section.get(METADATA_CONTENT)
    meta = Metadata(**given) if given else checked_metadata(formats, section.get("metadata") or None)
    return export_deployment(folder, formats, meta, params=profile_params(section), report=report)


def derive_deployment(folder: Path, report: dict, config: dict, params: NavParams | None = None,
                      progress: bool = False) -> str | None:
    """A deployment's ingest report (over all its files) -> navigation/, replay/, export/ (the
    pipeline's [export] formats, if any) and the full report.json; with `progress`, each stage
    said on stderr as it starts (the replay with a bar over its windows).

    Every output is written under a temporary name and renamed into place. Returns None, or the reason
    navigation, replay or export failed (with its traceback in the report, which is still written).
    """
    from gliderlog.replay.build import deployment_to_mcap

    params = params or nav_params(config)
    report = dict(report)
    stage, reason = "navigation", None
    try:
        report["navigation"] = navigation_of(folder, report, params, progress)
        stage = "replay"
        mcap = deployment_to_mcap(folder, sensors=list(config["replay"]["sensors"]), report=report, pipeline=config,
                                  progress=progress)
        report["replay"] = {"mcap": str(mcap.relative_to(folder))}
        formats = list(config.get("export", {}).get("formats", []))
        if formats:  # watch re-derives only dirty deployments, so it re-exports only what changed
            stage = "export"
            report["export"] = export_stage(folder, config["export"], report)
    except Exception as exc:  # a bug of ours (input problems are rejects or flags by now): report it, go on
        why, trace = internal_error(exc)  # or the machine's: a full disk, a folder made read-only
        reason = f"{stage} failed: {why}"
        report[stage] = {"error": reason, "traceback": trace}
    write_json(folder / "report.json", report)
    return reason
