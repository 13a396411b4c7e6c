"""The ingest stage: Slocum logs in, one raw Parquet file per log out, a report per deployment.

Files are decoded and written by a pool of worker processes, one file at a time each, so memory
is bounded by the largest file, not the mission. Each output is written under a temporary name
and renamed into `OUT/<deployment>/raw/` once its deployment's name (from its first record) is
known; a run that is killed leaves every earlier output whole.
"""

from __future__ import annotations

import hashlib
import importlib
import shutil
import sys
import tempfile
import time
import traceback
from collections import Counter
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pyarrow as pa
from tqdm import tqdm

from gliderlog.allocator import keep_freed_heap
from gliderlog.atomic import inside, is_temp_name, temp_file, write_json
from gliderlog.executors import Executor
from gliderlog.executors.local import LocalExecutor
from gliderlog.ingest.base import DecodedLog, LogIdentity, ReadContext, RejectedFile
from gliderlog.ingest.catalog import Catalog, Deployment, Reject, build_catalog
from gliderlog.ingest.narrow import narrow_dir, prune_orphans, write_companion
from gliderlog.ingest.parquet import footer, write_raw
from gliderlog.ingest.place import DeploymentResult, place_deployment, stale_raw, stale_reason
from gliderlog.ingest.registry import ADAPTERS
from gliderlog.ingest.report import reject_json, write_unassigned
from gliderlog.ingest.timecheck import implausible_times
from gliderlog.status import machine_refusal

STATE_DIR = ".gliderlog"
STALE_S = 3600.0  # what a run without the watch lock takes for a killed run's leftovers: nothing newer


@dataclass
class FileResult:
    ident: LogIdentity
    staged: Path | None = None
    records: int = 0
    columns: int = 0
    t_first: float | None = None
    t_last: float | None = None
    flags: list[str] = field(default_factory=list)
    reason: str | None = None  # set when rejected
    sha256: str = ""
    traceback: str | None = None  # set when the failure is ours (a bug), not the input's
    size: int = 0  # of the input file, bytes
    same_as: Path | None = None  # the log this is a byte-identical copy of, placed instead (not a reject)
    placed: bool = False  # its output is in place from an earlier pass (watch), not staged now


@dataclass
class IngestResult:
    deployments: list[DeploymentResult]
    rejects: list[Reject]  # every reject, with or without a deployment

    @property
    def ok(self) -> bool:
        return not self.rejects

    @property
    def internal_errors(self) -> list[Reject]:
        return [r for r in self.rejects if r.traceback]


def internal_error(exc: BaseException) -> tuple[str, str]:
    """(reason, traceback) for an exception no input check named: a bug of ours, reported as one,
    unless the machine refused (`status.machine_refusal`: a full disk is not a bug to report)."""
    trace = "".join(traceback.format_exception(exc))
    refused = machine_refusal(exc)
    if refused:
        return refused, trace
    return f"internal error (a gliderlog bug, please report it with this file): {type(exc).__name__}: {exc}", trace


def file_sha256(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def clean_stale(out: Path, older_than_s: float = 0.0) -> None:
    """Remove what a killed run may have left in `out`: staging and scratch folders, the temporary
    files our writers name (`atomic.is_temp_name`; a hidden file of another kind is left alone).
    `watch` holds the folder's lock alone and removes all of them (0); `process` and `ingest` runs
    share it, so they leave what changed in the last `older_than_s` seconds, which may be another
    run's."""
    cutoff = time.time() - older_than_s

    def old(p: Path) -> bool:
        try:
            return older_than_s <= 0 or max([p.stat().st_mtime, *(c.stat().st_mtime for c in p.rglob("*"))]) < cutoff
        except OSError:  # gone meanwhile
            return False

    state = out / STATE_DIR
    for d in list(state.glob("staging-*")) + list(state.glob("scratch-*")):
        if old(d):
            shutil.rmtree(d, ignore_errors=True)
    for tmp in state.glob("narrow/.*.tmp"):  # a companion cut short (ingest.narrow)
        if old(tmp):
            tmp.unlink(missing_ok=True)
    for pattern in (".*.tmp", "*/.*.tmp", "*/*/.*.tmp"):  # ours only: --out may hold others' files
        for tmp in out.glob(pattern):
            inside_state = any(part.startswith(".") for part in tmp.relative_to(out).parts[:-1])  # .gliderlog/
            if not inside_state and is_temp_name(tmp.name) and old(tmp):
                tmp.unlink(missing_ok=True)


def _refuse_repeated_names(decoded: DecodedLog) -> None:
    """A header may name two sensors alike, or one `time` (the column every raw table starts
    with): a table cannot hold both under one name, and which is meant cannot be told."""
    names = decoded.table.column_names
    if len(set(names)) == len(names):
        return
    twice = sorted(n for n, k in Counter(names).items() if k > 1)
    why = "; `time` is the column every raw table starts with" if "time" in twice else ""
    raise RejectedFile(f"sensor name(s) given twice: {', '.join(twice[:5])}{' ...' if len(twice) > 5 else ''}{why}")


def _drop_implausible_times(decoded: DecodedLog, ident: LogIdentity) -> None:
    """Records whose time cannot be the file's leave the table here, so no later stage (the
    deployment's name, the split, navigation, the replay) ever sees them; the file is flagged."""
    time_col = decoded.table.column("time")
    ns = time_col.cast("int64").to_numpy(zero_copy_only=False)
    seconds = np.where(time_col.is_null().to_numpy(zero_copy_only=False), np.nan, ns / 1e9)
    drop, counts, flags = implausible_times(seconds, ident.fileopen_s)
    if len(drop) and drop.all():  # nothing of the file could be placed in time: no data, say why
        detail = ", ".join(f"{n} {why}" for why, n in counts.items())
        raise RejectedFile(f"no record has a usable time: all {len(drop)} dropped ({detail})")
    decoded.flags.extend(flags)
    if drop.any():
        decoded.table = decoded.table.filter(pa.array(~drop))


def ingest_one(ident: LogIdentity, ctx: ReadContext, staging: Path, pair: list[str]) -> FileResult:
    """Decode one log and write its raw Parquet under `staging`; never raises for bad input."""
    keep_freed_heap()  # a worker decodes log after log: the next reuses this one's freed buffers
    result = FileResult(ident)
    try:
        decoded = ADAPTERS[ident.adapter].read(ident, ctx)
        _refuse_repeated_names(decoded)
        _drop_implausible_times(decoded, ident)
        result.sha256 = file_sha256(ident.path)
        result.size = ident.path.stat().st_size
        meta = footer(decoded, ident, result.sha256, result.size, pair)
        result.staged = temp_file(staging, ident.output_name + ".")
        write_raw(decoded.table, meta, result.staged, ctx.raw_compression)
        if ctx.narrow and ctx.narrow_dir is not None:
            try:
                write_companion(decoded.table, meta, ctx.narrow_dir, ident.output_name, ctx.narrow, ctx.raw_compression)
            except OSError:  # the raw file holds it all: a disk too full for the companion costs time only
                pass
    except RejectedFile as exc:
        result.reason = str(exc)
        return result
    except Exception as exc:  # not a reason we can name: a bug of ours; the run goes on, the exit says so
        result.reason, result.traceback = internal_error(exc)
        if result.staged:
            result.staged.unlink(missing_ok=True)
            result.staged = None
        return result
    t = decoded.table.column("time")
    valid = t.drop_null()
    if len(valid):
        ns = valid.cast("int64").to_numpy()
        result.t_first, result.t_last = float(ns.min()) / 1e9, float(ns.max()) / 1e9
    result.records = decoded.table.num_rows
    result.columns = decoded.table.num_columns - 1
    result.flags = decoded.flags
    return result


def placed_logs(dep: Deployment, results: dict[Path, FileResult]) -> list[LogIdentity]:
    """The logs of `dep` that `place_files` will place: decoded, and the first of any that share an
    output name (in letter case or not). The deployment is named from these alone, so a rejected
    duplicate with a damaged clock cannot rename it."""
    taken, out = set(), []
    for log in dep.logs:
        key = log.output_name.casefold()
        if results[log.path].reason is None and key not in taken:
            taken.add(key)
            out.append(log)
    return out


def deployment_name(dep: Deployment, results: dict[Path, FileResult]) -> str:
    """`<glider>-<YYYYMMDDTHHMM>` of the deployment's first record (UTC), as the IOOS DAC names them."""
    firsts = [results[log.path].t_first for log in placed_logs(dep, results) if results[log.path].t_first is not None]
    t0 = min(firsts) if firsts else next((log.fileopen_s for log in dep.logs if log.fileopen_s is not None), None)
    stamp = "undated" if t0 is None else datetime.fromtimestamp(t0, timezone.utc).strftime("%Y%m%dT%H%M")
    return f"{dep.glider}-{stamp}"


def named_deployments(deps: list[Deployment], results: dict[Path, FileResult], gap_s: float) -> dict[str, Deployment]:
    """The deployments by name, as `process` and `watch` both make them from the catalog's.

    Headers group logs before decoding; their records then split a deployment again where a log
    lies more than `gap_s` from the others (open times missing or damaged: logs years apart had
    made one deployment, and navigation a problem the size of the years between). Deployments
    that come to one name (parts whose first records fall in the same minute) share one folder, so
    they are one deployment: placed, reported and navigated together."""
    named: dict[str, Deployment] = {}
    for dep in (part for d in deps for part in _split_by_records(d, results, gap_s)):
        name = deployment_name(dep, results)
        named[name] = named[name].joined(dep) if name in named else dep
    return named


def _split_by_records(dep: Deployment, results: dict[Path, FileResult], gap_s: float) -> list[Deployment]:
    """`dep` cut, in segment order, before each log whose records begin more than `gap_s` after all
    those so far end, or end more than `gap_s` before they begin (logs without records stay put)."""
    parts, lo, hi = [Deployment(dep.glider)], None, None
    for log in dep.logs:
        r = results.get(log.path)
        t0, t1 = (r.t_first, r.t_last) if r is not None and r.reason is None else (None, None)
        if t0 is not None and t1 is not None:
            if lo is not None and (t0 - hi > gap_s or lo - t1 > gap_s):
                parts.append(Deployment(dep.glider))
                lo = hi = None
            lo, hi = (t0, t1) if lo is None else (min(lo, t0), max(hi, t1))
        parts[-1].logs.append(log)
    return [p for p in parts if p.logs]


def pairs(dep: Deployment) -> dict[Path, list[str]]:
    out = {}
    for logs in dep.segments().values():
        for log in logs:
            # each partner output once: a damaged second copy of a partner is the same output name
            out[log.path] = sorted({o.output_name for o in logs if o is not log and o.kind != log.kind})
    return out


def _decoder_crashed(task: tuple, why: str) -> FileResult:
    """A file whose decoder kills its process (a crash in the C++ parser on damaged bytes): rejected
    with that reason, the other files decoded as usual."""
    ident = task[0]
    return FileResult(ident, reason=f"the decoder crashed on it ({why}): damaged beyond reading")


def decode_logs(logs: dict[Path, tuple[LogIdentity, list[str]]], state: Path, *, cache_dirs: tuple[Path, ...] = (),
                executor: Executor | None = None, workers: int | None = None, quiet: bool = False,
                desc: str = "ingest", raw_compression: str = "lz4",
                narrow: frozenset[str] = frozenset()) -> tuple[dict[Path, FileResult], Path]:
    """Decode each log (path -> (identity, pair)) into a new staging folder under `state`, one unit
    per file on `executor` (default: this machine's processes, `workers` of them), largest file
    first, each wide one with its companion cut for `narrow` (`ingest.narrow`; none if empty).
    Returns the results by path and the staging folder, which the caller empties by placing
    the files and then removes. `ingest`, `process` and `watch` all decode through here."""
    for name in sorted({lib for ident, _ in logs.values() for lib in getattr(ADAPTERS[ident.adapter], "libraries", ())}):
        importlib.import_module(name)  # before the workers fork: one import they share (`base.Adapter`)
    # every path a unit is given is absolute: a Dask worker started in another folder resolves a
    # relative one in its own (every log an internal error, an earlier run's tables removed)
    state = Path(state).absolute()
    staging = Path(tempfile.mkdtemp(prefix="staging-", dir=state))
    scratch = Path(tempfile.mkdtemp(prefix="scratch-", dir=state))  # caches normalised for the decoder
    try:
        ctx = ReadContext(cache_dirs=tuple(Path(c).absolute() for c in cache_dirs), scratch_cache=scratch,
                          raw_compression=raw_compression, narrow=frozenset(narrow),
                          narrow_dir=narrow_dir(state.parent) if narrow else None)
        given = {ident.path.absolute(): ident for ident, _ in logs.values()}
        tasks = sorted(((replace(ident, path=ident.path.absolute()), ctx, staging, pair) for ident, pair in logs.values()),
                       key=lambda t: -_size(t[0].path))
        with tqdm(total=len(tasks), unit="file", desc=desc, disable=quiet or not tasks, file=sys.stderr) as progress, \
                (nullcontext(executor) if executor else LocalExecutor(workers)) as run:
            results = {}
            for r in run.map_unordered(ingest_one, tasks, on_crash=_decoder_crashed):
                r.ident = given[r.ident.path]  # the path as the run was given it, in its reports
                results[r.ident.path] = r
                progress.update()
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return results, staging


def logs_to_raw_parquet(inputs: list[Path], out: Path, **kw) -> IngestResult:
    """`gliderlog ingest`: raw Parquet for every log in `inputs`, and each deployment's report.json."""
    from gliderlog.watch.lock import run_lock

    with run_lock(out / STATE_DIR / "lock", kw.get("quiet", False)):
        result = raw_parquet_of(inputs, out, **kw)
        for d in result.deployments:
            write_json(d.folder / "report.json", d.report)
    return result


def raw_parquet_of(
    inputs: list[Path],
    out: Path,
    *,
    cache_dirs: tuple[Path, ...] = (),
    workers: int | None = None,
    executor: Executor | None = None,
    quiet: bool = False,
    catalog: Catalog | None = None,
    raw_compression: str = "lz4",
    narrow: frozenset[str] = frozenset(),
) -> IngestResult:
    """Every log found in `inputs` decoded into `out/<deployment>/raw/`; the deployments' reports
    are returned, not written (process writes each once, whole, after its navigation and replay:
    a kill between the stages must not leave an earlier run's full report.json cut short)."""
    out.mkdir(parents=True, exist_ok=True)
    clean_stale(out, older_than_s=STALE_S)
    catalog = catalog or build_catalog(inputs)
    state = out / STATE_DIR
    state.mkdir(exist_ok=True)
    logs = {}
    for dep in catalog.deployments:
        paired = pairs(dep)
        logs.update({log.path: (log, paired[log.path]) for log in dep.logs})
    results, staging = decode_logs(logs, state, cache_dirs=cache_dirs, executor=executor, workers=workers, quiet=quiet,
                                   raw_compression=raw_compression, narrow=narrow)
    deployments, unplaced = [], []
    try:
        for name, dep in named_deployments(catalog.deployments, results, catalog.gap_s).items():
            stale = stale_raw(inside(out, name) / "raw", dep)
            if stale:
                unplaced.append(Reject(inside(out, name), stale_reason(stale)))
            else:
                deployments.append(place_deployment(name, dep, results, out))
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    prune_orphans(out, {d.folder.name: d.report for d in deployments}, older_than_s=STALE_S)

    outside = list(catalog.rejects) + unplaced
    all_rejects = list(outside)
    for d in deployments:
        all_rejects.extend(d.rejects)
    # no deployment could be told for these, or theirs was left as it was; an earlier run's, no
    # longer true, go
    write_unassigned(out, [reject_json(r) for r in outside], [*inputs, out])
    for reject in all_rejects:
        print(f"gliderlog: rejected {reject.path}: {reject.reason}", file=sys.stderr)
    return IngestResult(deployments, all_rejects)


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


