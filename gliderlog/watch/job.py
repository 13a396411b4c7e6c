"""One pass of the scheduled job: new or changed logs in INBOX -> the outputs of `gliderlog process`.

Only files that are new or changed (size, mtime, then sha256) and settled are decoded; everything
else a deployment needs (identity, first record, counts) comes from the ledger. Order of work,
so that a pass killed at any moment leaves a consistent state that the next pass completes:

1. stale temporary files and staging folders of a killed run are removed;
2. interrupted folder/file moves recorded in the ledger are finished;
3. the inbox is listed; a known log found at a new path (its old one gone) is re-keyed with its
   deployment dirty, in one transaction; unsettled files are `deferred`, settled new ones decoded
   into staging; a log gone from the inbox whose output a new decoded log claims (other content,
   the same segment and extension: a complete copy put elsewhere) is replaced by it;
4. intent is recorded (one transaction): affected deployments dirty, files to move;
5. moves are made (a whole folder is renamed when a deployment's name changes), staged raw files
   renamed into place (a replaced log's output removed where the new one's is elsewhere), and only
   then their files marked done and the replaced rows dropped, in one transaction;
6. each dirty deployment is re-derived (report, navigation, replay, each write-then-rename), and
   marked clean only after all its outputs are in place.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.parquet as pq

from gliderlog import __version__
from gliderlog.atomic import inside, temp_path_beside
from gliderlog.ingest.base import LogIdentity, RejectedFile
from gliderlog.ingest.catalog import Deployment, Reject, group_deployments, no_logs_reason
from gliderlog.ingest.narrow import companion_path, narrow_dir, prune
from gliderlog.ingest.parquet import codec_of, write_raw
from gliderlog.ingest.registry import identify
from gliderlog.ingest.place import place_files, stale_reason
from gliderlog.ingest.report import ingest_report, reject_json, write_unassigned
from gliderlog.ingest.run import (STATE_DIR, FileResult, clean_stale, decode_logs, file_sha256,
                                  named_deployments, pairs)
from gliderlog.executors import Executor
from gliderlog.executors.local import LocalExecutor
from gliderlog.pipeline import derive_deployments, nav_params, narrow_columns, raw_compression, release_workers
from gliderlog.watch.inbox import incomplete_deployments, moved_files, replaced_rows, scan_inbox
from gliderlog.watch.ledger import FileRow, Ledger, identity_json

YOUNG_S = 86400.0  # a compressed stream ending mid-block is still arriving until it is this old


@dataclass
class PassResult:
    decoded: list[str] = field(default_factory=list)
    deferred: dict[str, str] = field(default_factory=dict)  # path -> why
    rejected: dict[str, str] = field(default_factory=dict)  # rejected in this pass: path -> reason
    copies: dict[str, str] = field(default_factory=dict)  # byte-identical copies skipped: path -> the log placed
    errors: dict[str, str] = field(default_factory=dict)  # of those, failures of ours (bugs): path -> reason
    derived: list[str] = field(default_factory=list)  # deployments re-derived
    failed: dict[str, str] = field(default_factory=dict)  # deployments whose navigation or replay failed: why
    removed: list[str] = field(default_factory=list)  # deployment folders removed (all their files moved)
    moved: dict[str, str] = field(default_factory=dict)  # logs found at a new path: new path -> old
    replaced: dict[str, str] = field(default_factory=dict)  # logs gone, their output now another's: new -> old

    @property
    def nothing_new(self) -> bool:
        return not (self.decoded or self.rejected or self.derived or self.removed or self.moved)

    @property
    def ok(self) -> bool:
        return not self.rejected and not self.failed


def ends_mid_block(reason: str) -> bool:
    """The reason `lz4_blocks` gives for a compressed stream that stops inside a block."""
    return "LZ4 stream" in reason and ("claims" in reason or "stray byte" in reason)


def _raw_name(output: str) -> str:
    return output.rsplit("/", 1)[-1]


def apply_moves(ledger: Ledger, out: Path) -> set[str]:
    """Finish the moves recorded in the ledger; returns the deployments touched. Safe to repeat."""
    rows = ledger.files()
    moving = [r for r in rows.values() if r.moving_to]
    if not moving:
        return set()
    # A deployment renamed as a whole (its name got earlier): one atomic folder rename.
    sources = {r.deployment for r in moving}
    for src in sources:
        members = [r for r in rows.values() if r.deployment == src and r.status == "done"]
        targets = {r.moving_to for r in members}
        dst = next(iter(targets))
        if len(targets) == 1 and dst and (out / src).is_dir() and not (out / dst).exists():
            os.rename(out / src, out / dst)
            stale = out / dst / "replay" / f"{src}.mcap"
            stale.unlink(missing_ok=True)
    # Anything else file by file (deployments merged by a file that closes a gap).
    updated = []
    for r in moving:
        name = _raw_name(r.outputs[0]) if r.outputs else None
        if name:
            s, d = out / r.deployment / "raw" / name, out / r.moving_to / "raw" / name
            if s.exists():
                d.parent.mkdir(parents=True, exist_ok=True)
                os.replace(s, d)
            r.outputs = [f"{r.moving_to}/raw/{name}"]
        r.deployment, r.moving_to = r.moving_to, None
        updated.append(r)
    ledger.put(updated)
    return sources | {r.deployment for r in updated}


def inbox_to_outputs(inbox: Path, out: Path, *, config: dict, cache_dirs: tuple[Path, ...] = (),
                     settle_s: float = 30.0, quiet: bool = False, workers: int | None = None,
                     executor: Executor | None = None, now: float | None = None) -> PassResult:
    """One pass: bring every new or changed settled log under `inbox` into `out`, as `process` would.

    The caller holds the lock (`lock.pass_lock`). Never raises for bad input: rejects are in the result.
    Units (a file to decode, a deployment to derive) run on `executor`, default this machine's
    processes (`workers` of them); only this process writes the ledger.
    """
    # The ledger keys files by absolute path: a cron line and a unit file that spell the inbox
    # differently must see the same files.
    inbox, out = Path(inbox).resolve(), Path(out).resolve()
    state = out / STATE_DIR
    state.mkdir(parents=True, exist_ok=True)
    clean_stale(out)  # what a killed run left: the caller holds the lock, so no run is writing now
    ledger = Ledger(state / "ledger.sqlite")
    try:
        with nullcontext(executor) if executor else LocalExecutor(workers) as run:
            return _pass(inbox, out, ledger, config, tuple(Path(c).resolve() for c in cache_dirs), settle_s, quiet, run,
                         time.time() if now is None else now)
    finally:
        ledger.close()
        clean_stale(out)  # the pass's empty staging folder; what a kill leaves is removed at the next start


def _pass(inbox, out, ledger, config, cache_dirs, settle_s, quiet, executor, now) -> PassResult:
    result = PassResult()
    gap_s = float(config["ingest"]["deployment_gap_days"]) * 86400.0
    touched = apply_moves(ledger, out)  # a killed pass's moves; their deployments are already dirty
    rows = ledger.files()
    candidates, quiet_rows, result.deferred, order = scan_inbox(inbox, rows, settle_s, now, cache_dirs, out)
    ledger.put(quiet_rows)
    moved = moved_files(candidates, rows, set(order))
    if moved:  # the same logs at new paths (the inbox reorganised or moved): the ledger follows them
        for new_path, (old_path, row) in moved.items():  # the footer names its source, as `process` would
            if Path(new_path).name != Path(old_path).name and row.outputs and (out / row.outputs[0]).is_file():
                rewrite_footer(out / row.outputs[0], {"gliderlog.source_file": Path(new_path).name})
        ledger.rename(moved, {row.deployment for _, row in moved.values() if row.deployment})
        result.moved = {new: old for new, (old, _) in moved.items()}
        candidates = [(p, st) for p, st in candidates if str(p) not in moved]
        rows = ledger.files()

    # Identify the candidates (headers only).
    new: dict[str, LogIdentity] = {}
    stats = {str(p): st for p, st in candidates}
    settled_rows, unplaced = [], []  # unplaced: placed logs that are no log any more (no output now)
    for path, st in candidates:
        key, age = str(path), now - st.st_mtime_ns / 1e9
        base = FileRow(key, st.st_size, st.st_mtime_ns, "done", ctime_ns=st.st_ctime_ns)
        try:
            ident = identify(path)
        except (RejectedFile, OSError) as exc:
            reason = str(exc) if isinstance(exc, RejectedFile) else f"cannot read: {exc.strerror or exc}"
            if ends_mid_block(reason) and age < YOUNG_S:
                result.deferred[key] = f"compressed stream ends mid-block (still arriving?): {reason}"
                base.status, base.reason = "deferred", result.deferred[key]
            else:
                base.status, base.reason, base.sha256 = "rejected", reason, _sha_or_none(path)
                result.rejected[key] = reason
                unplaced.append(key)
            settled_rows.append(base)
            continue
        if ident is None:  # a note, a table...: skipped, as ingest skips it (cheap to look at again)
            unplaced.append(key)
            continue
        new[key] = ident
    gone = [rows[k] for k in unplaced if k in rows and rows[k].status == "done" and rows[k].outputs]
    if gone:  # overwritten with what is no log (an error page): `process` would have no output of it
        ledger.mark_dirty({r.deployment for r in gone if r.deployment})  # intent first
        for r in gone:
            (out / r.outputs[0]).unlink(missing_ok=True)
    settled = {b.path for b in settled_rows}
    ledger.put(settled_rows, forget=[r.path for r in gone if r.path not in settled])  # a skipped file: no row
    rows = ledger.files()
    if unplaced and not new and not result.deferred and not any(r.status in ("done", "rejected") for r in rows.values()):
        # files, settled, and never a log among them: the wrong folder in a scheduled command, named as
        # `process` names it (an inbox with no file yet is the usual start of a mission, and is not)
        result.rejected[str(inbox)] = no_logs_reason(len(unplaced))
    folder_reject = (Reject(inbox, result.rejected[str(inbox)]),) if str(inbox) in result.rejected else ()

    broken = incomplete_deployments(out, rows)
    if broken:
        ledger.mark_dirty(broken)
    derived_with = derivation_digest(config)
    same_pipeline = ledger.meta("derived_with") == derived_with
    if not same_pipeline:  # another pipeline or version: `process` would write other outputs
        ledger.mark_dirty({r.deployment for r in rows.values() if r.deployment and r.status == "done"})
    dirty = set(ledger.dirty())
    if not new and not dirty and not touched:
        _write_unassigned(out, inbox, rows, order, folder_reject)
        if not same_pipeline:  # a quiet pass writes nothing
            ledger.set_meta("derived_with", derived_with)
        return result

    # Every known log, old ones from the ledger; pairing and grouping come from all of them.
    replaced: dict[str, str] = {}

    def known() -> dict[str, LogIdentity]:
        idents = {k: r.ident() for k, r in rows.items()
                  if r.identity is not None and r.status != "deferred" and k not in new and k not in replaced}
        return idents | new

    staged_results: dict[str, FileResult] = {}
    if new:
        deps = group_deployments(list(known().values()), gap_s)
        paired = {str(p): v for d in deps for p, v in pairs(d).items()}
        decoded, _ = decode_logs({ident.path: (ident, paired[k]) for k, ident in new.items()}, out / STATE_DIR,
                                 cache_dirs=cache_dirs, executor=executor, quiet=quiet, desc="watch",
                                 raw_compression=raw_compression(config), narrow=narrow_columns(config))
        staged_results = {str(path): r for path, r in decoded.items()}  # the staging folder goes with clean_stale
        for key, r in list(staged_results.items()):
            st = stats[key]
            if r.reason and ends_mid_block(r.reason) and now - st.st_mtime_ns / 1e9 < YOUNG_S:
                why = f"compressed stream ends mid-block (still arriving?): {r.reason}"
                result.deferred[key] = why
                if r.staged is not None:
                    r.staged.unlink(missing_ok=True)
                ledger.put([FileRow(key, st.st_size, st.st_mtime_ns, "deferred", reason=why, ctime_ns=st.st_ctime_ns)])
                del staged_results[key], new[key]
        rows = ledger.files()
        replaced = replaced_rows(new, {k for k, r in staged_results.items() if r.reason is None}, rows, set(order))
        result.replaced = {n: o for o, n in replaced.items()}

    # The deployments as process would find them, named by their first record. A folder that
    # holds tables of logs the ledger does not know (another mission's, made by `process`) is left
    # as it was, as `process` leaves it, and the new logs bound for it wait for the next pass.
    placed_by_passes = {r.outputs[0].casefold() for r in rows.values() if r.outputs}
    while True:  # each round drops logs from `new`: it ends
        idents = known()
        results = {Path(k): (staged_results[k] if k in staged_results else rows[k].result()) for k in idents}
        deps = group_deployments(list(idents.values()), gap_s)
        named = named_deployments(deps, results, gap_s)
        target = {str(log.path): name for name, d in named.items() for log in d.logs}
        foreign = {name: _foreign_tables(out, name, placed_by_passes, [i for k, i in new.items() if target[k] == name])
                   for name in {target[k] for k in new}}
        foreign = {name: stale for name, stale in foreign.items() if stale}
        if not foreign:
            break
        for name, stale in foreign.items():
            result.rejected[str(inside(out, name))] = stale_reason(stale)
        for key in [k for k in new if target[k] in foreign]:
            r = staged_results.pop(key, None)
            if r is not None and r.staged is not None:
                r.staged.unlink(missing_ok=True)
            del new[key]
        replaced = {old: claimant for old, claimant in replaced.items() if claimant in new}
        result.replaced = {n: o for o, n in replaced.items()}

    # Intent: dirty deployments and moves, in one transaction, before any file moves.
    moves = {k: target[k] for k, r in rows.items()
             if r.status != "deferred" and r.deployment and k in target and k not in new and r.deployment != target[k]}
    dirty |= {target[k] for k in new} | set(moves.values()) | {rows[k].deployment for k in moves}
    dirty |= {rows[k].deployment for k in new if k in rows and rows[k].deployment}
    dirty |= {rows[k].deployment for k in replaced if rows[k].deployment}
    ledger.mark_dirty(dirty, moves)
    apply_moves(ledger, out)
    rows = ledger.files()

    # New raw files into place, then their rows.
    lists: dict[str, tuple[list[FileResult], list[Reject]]] = {}
    for name in sorted(dirty):
        if name in named:
            lists[name] = place_files(named[name], results, inside(out, name) / "raw")
    placed = []
    owned = {f"{name}/raw/{f.ident.output_name}" for name, (files, _, _) in lists.items() for f in files}
    superseded = [rows[k] for k in replaced]  # rows whose output no log of theirs writes any more
    for key, r in staged_results.items():
        old = rows.get(key)
        name = target[key]
        st = stats[key]
        row = FileRow(key, st.st_size, st.st_mtime_ns, status="done" if r.reason is None else "rejected",
                      sha256=r.sha256 or _sha_or_none(r.ident.path), reason=r.reason, deployment=name,
                      outputs=[] if r.reason or r.same_as else [f"{name}/raw/{r.ident.output_name}"],
                      identity=identity_json(r.ident),
                      records=r.records, columns=r.columns, t_first=r.t_first, t_last=r.t_last, flags=list(r.flags),
                      pair=paired[key], ctime_ns=st.st_ctime_ns)
        if old and old.status == "done" and old.outputs and old.outputs != row.outputs:
            superseded.append(old)  # a changed file whose output name changed
        if r.reason is None:
            result.decoded.append(key)
            if r.same_as is not None:
                result.copies[key] = str(r.same_as)
        else:
            result.rejected[key] = r.reason
            if r.traceback:
                result.errors[key] = r.reason
        placed.append(row)
    for old in superseded:  # its output goes, unless a log placed now wrote over it
        if old.outputs[0] not in owned:
            (out / old.outputs[0]).unlink(missing_ok=True)
    ledger.put(placed, forget=list(replaced))
    _repair_pairs(ledger, out, named)
    if staged_results:  # a changed or replaced log's companion is no one's now
        prune(narrow_dir(out), [companion_path(narrow_dir(out), r.sha256, _raw_name(r.outputs[0]))
                                for r in ledger.files().values() if r.status == "done" and r.sha256 and r.outputs])

    # Re-derive every dirty deployment; clean only once all its outputs are in place.
    release_workers(executor)
    params = nav_params(config)
    for name in sorted(d for d in dirty if d not in named):
        shutil.rmtree(inside(out, name), ignore_errors=True)  # all its files now belong to another deployment
        result.removed.append(name)
        ledger.clear_dirty(name)
    todo = [(inside(out, name), ingest_report(name, named[name], *lists[name], raw=inside(out, name) / "raw"))
            for name in sorted(d for d in dirty if d in named)]
    for folder, reason in derive_deployments(todo, config, params, executor, quiet):
        name = folder.name
        if reason:  # left dirty: the next pass derives it again (a full disk or a folder made read-only, since mended)
            result.failed[name] = reason
        for mcap in (folder / "replay").glob("*.mcap"):
            if mcap.name != f"{name}.mcap":
                mcap.unlink()
        result.derived.append(name)
        if not reason:
            ledger.clear_dirty(name)
    result.derived.sort()
    result.failed = dict(sorted(result.failed.items()))
    _write_unassigned(out, inbox, ledger.files(), order)
    if not same_pipeline:  # the failed stay dirty: derived again, with it
        ledger.set_meta("derived_with", derived_with)
    return result


def derivation_digest(config: dict) -> str:
    """What a deployment's outputs are derived with besides its logs: the pipeline's navigation,
    replay and export sections and the version (its ingest section decides the logs' tables)."""
    text = json.dumps({k: config.get(k) for k in ("navigation", "replay", "export")}, sort_keys=True, default=str)
    return hashlib.sha256(f"{__version__}\n{text}".encode()).hexdigest()


def _foreign_tables(out: Path, name: str, placed: set[str], arriving: list[LogIdentity]) -> list[str]:
    """The raw tables in `name`'s folder that no pass placed (`placed`: the ledger's outputs,
    casefolded) and no log arriving now writes: another run's, which navigation would mix in."""
    raw = inside(out, name) / "raw"
    if not raw.is_dir():
        return []
    ours = placed | {f"{name}/raw/{i.output_name}".casefold() for i in arriving}
    return sorted(p.name for p in raw.glob("*.parquet") if f"{name}/raw/{p.name}".casefold() not in ours)


def _repair_pairs(ledger: Ledger, out: Path, named: dict[str, Deployment]) -> None:
    """A late partner changes a placed file's `gliderlog.pair`: rewrite that footer (write-then-rename), not the records."""
    rows = ledger.files()
    fixed = []
    for dep in named.values():
        for path, pair in pairs(dep).items():
            r = rows.get(str(path))
            if r is None or r.status != "done" or r.pair == pair or not r.outputs:
                continue
            rewrite_footer(out / r.outputs[0], {"gliderlog.pair": json.dumps(pair)})
            r.pair = pair
            fixed.append(r)
    ledger.put(fixed)


def rewrite_footer(path: Path, updates: dict[str, str]) -> None:
    """A raw table's footer with `updates` (write-then-rename; the records as they are)."""
    table = pq.read_table(path)
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    meta.update(updates)
    tmp = temp_path_beside(path)
    try:
        write_raw(table.replace_schema_metadata(None), meta, tmp, codec_of(path))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _sha_or_none(path: Path) -> str | None:
    try:
        return file_sha256(path)
    except OSError:
        return None


def _write_unassigned(out: Path, inbox: Path, rows: dict[str, FileRow], order: list[str],
                      extra: tuple[Reject, ...] = ()) -> None:
    """`out/report.json`: this inbox's rejects that belong to no deployment (`write_unassigned`),
    and `extra` (the inbox itself, when it holds no log)."""
    rank = {k: i for i, k in enumerate(order)}
    lost = sorted((r for r in rows.values() if r.status == "rejected" and r.identity is None),
                  key=lambda r: (rank.get(r.path, len(rank)), r.path))
    write_unassigned(out, [reject_json(r) for r in extra] + [reject_json(Reject(Path(r.path), r.reason)) for r in lost],
                     [inbox])
