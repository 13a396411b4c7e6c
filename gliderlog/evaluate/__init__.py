"""`gliderlog evaluate`: how well each navigation method predicts GPS fixes it was not given.

    result = evaluate([Path("logs/")], every=4, methods=["linear", "surface"])

Every deployment found in the inputs is navigated in full, then once per rotation with every K-th
surfacing's fixes withheld (`withhold.py`); each method is scored at the withheld fixes. A
deployment simulated by `gliderlog simulate` (truth.parquet beside its logs) is also scored
against its truth (`truth.py`: the figures of benchmarks/accuracy.py). Figures are pooled per
method per deployment and over all deployments: `table.py` prints them, `evaluation.json` keeps
every figure, the rotations and the methods' parameters.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gliderlog import __version__
from gliderlog.atomic import write_json
from gliderlog.evaluate.truth import find_truth, read_truth, truth_errors
from gliderlog.evaluate.withhold import (
    FIRST_FIX_RULE,
    GPS_SENSORS,
    SIGMA_COLUMN,
    deny,
    errors_at,
    metrics,
    plan,
    sigma_at,
    truth_metrics,
)
from gliderlog.ingest.narrow import companions
from gliderlog.ingest.run import IngestResult, internal_error, logs_to_raw_parquet
from gliderlog.nav.inputs import flight_records
from gliderlog.nav.methods import METHODS
from gliderlog.nav.navigate import NavParams, navigate
from gliderlog.pipeline import load_pipeline, narrow_columns
from gliderlog.status import machine_refusal

__all__ = ["EvaluateError", "Evaluation", "evaluate", "known_methods", "method_params", "DEFAULT_EVERY",
           "DEFAULT_MIN_SURFACINGS"]

DEFAULT_EVERY = 4
DEFAULT_MIN_SURFACINGS = 10  # the "enough surfacings": fewer make each rotation a handful of fixes
RESULT_NAME = "evaluation.json"


class EvaluateError(ValueError):
    """Arguments or inputs evaluate cannot work with; the message names them (exit status 2)."""


@dataclass
class Evaluation:
    report: dict  # the contents of evaluation.json
    path: Path  # where it was written
    ingest: IngestResult | None = None  # when logs were ingested first
    failed: dict[str, str] = field(default_factory=dict)  # deployments whose evaluation raised: why


def known_methods() -> list[str]:
    """The navigation methods registered in `nav/methods` (METHODS): a new method needs no change here."""
    return list(METHODS)


def default_methods(base: NavParams) -> list[str]:
    """Every known method, the reference `linear` first (the others are compared with it)."""
    names = list(dict.fromkeys([*known_methods(), base.method]))
    return sorted(names, key=lambda m: m != "linear")  # stable: the others keep the registry's order


def method_params(methods: list[str], base: NavParams) -> dict[str, NavParams]:
    """Each method's parameters: the pipeline's navigation parameters with its `method`. An
    unknown method is an EvaluateError naming the known ones."""
    params, unknown = {}, []
    for m in methods:
        try:
            params[m] = dataclasses.replace(base, method=m)
        except ValueError as exc:
            unknown.append((m, exc))
    if unknown:
        names = ", ".join(m for m, _ in unknown)
        raise EvaluateError(f"unknown method(s) {names}; known: {', '.join(known_methods())}")
    return params


def _is_deployment(path: Path) -> bool:
    return path.is_dir() and (path / "raw").is_dir()


def _resolve(inputs: list[Path]) -> tuple[list[Path], list[Path]]:
    """(deployment folders given, log inputs to ingest). A folder with raw/ is a deployment of
    `ingest`/`process`; a folder whose subfolders are (their --out) gives each; anything else is logs."""
    folders, logs = [], []
    for path in inputs:
        path = Path(path)
        if not path.exists():
            raise EvaluateError(f"{path}: no such file or folder")
        if _is_deployment(path):
            folders.append(path)
            continue
        children = sorted(p for p in path.iterdir() if _is_deployment(p)) if path.is_dir() else []
        if children:
            folders.extend(children)
        else:
            logs.append(path)
    return _once(folders), _once(logs)


def _once(paths: list[Path]) -> list[Path]:
    """Each path once, in order: a deployment named twice (itself and its --out) would be pooled twice."""
    seen: set[Path] = set()
    return [p for p in paths if not (p.resolve() in seen or seen.add(p.resolve()))]


def _sources(folder: Path) -> list[Path]:
    """The log files a deployment folder was ingested from (its report.json), to find a truth by."""
    try:
        report = json.loads((folder / "report.json").read_text())
        return [Path(f["source"]) for f in report.get("files", [])]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def _evaluate_deployment(folder: Path, params: dict[str, NavParams], every: int, min_surfacings: int,
                         progress: tqdm) -> tuple[dict, dict | None]:
    """One deployment's JSON entry, and per method the arrays pooled into the total (None when the
    deployment was skipped)."""
    methods = list(params)
    try:
        report = json.loads((folder / "report.json").read_text())
    except (OSError, ValueError):
        report = {}
    records, _ = flight_records(folder / "raw", narrow=companions(folder.parent, report))
    entry: dict = {"deployment": folder.name, "folder": str(folder), "records": len(records)}
    runs = len(methods) * (every + 1)
    if len(records) == 0:
        progress.update(runs)
        return {**entry, "skipped": "no flight records in raw/"}, None
    full = {}
    for m in methods:
        full[m] = navigate(records, params[m])
        progress.update()
    # the surfacings and their valid fixes come from one full run (the first method's), so that
    # every method is denied and scored at the same fixes
    ref = full[methods[0]]
    p = plan(records, ref.fixes, ref.phases, every)
    surfacings = len(ref.phases.surfacings) if ref.phases is not None else len(set(p.surfacing[p.surfacing >= 0]))
    entry.update(surfacings=surfacings, eligible_surfacings=len(p.eligible),
                 fixes=len(p.record), valid_fixes=int(p.valid.sum()), scored_fixes=int(p.scored.sum()))
    if len(p.eligible) < max(min_surfacings, 2):  # one withheld leaves none to navigate by
        progress.update(runs - len(methods))
        n = len(p.eligible)
        return {**entry, "skipped": f"{n} surfacing{'' if n == 1 else 's'} with a valid fix, fewer than "
                                    f"{max(min_surfacings, 2)}"}, None
    if len(p.eligible) < every:  # each rotation beyond them would withhold nothing
        progress.update(len(methods) * (every - len(p.eligible)))
        every = len(p.eligible)
        p = plan(records, ref.fixes, ref.phases, every)
        entry.update(scored_fixes=int(p.scored.sum()))
    entry["every"] = every
    truth_dir = find_truth(_sources(folder))
    entry["truth"] = str(truth_dir) if truth_dir else None

    pooled = {m: {"err": [], "sigma": [], "has_sigma": False} for m in methods}
    rotations, warnings = [], []
    for r in range(every):
        rows, sc = p.withheld(r), p.scored_in(r)
        denied = deny(records, p.record[rows])
        rot = {"rotation": r, "surfacings": p.surfacings_in(r), "withheld_fixes": len(rows),
               "scored_fixes": len(sc), "methods": {}}
        for m in methods:
            res = navigate(denied, params[m])
            err = errors_at(res.trajectory, p.nav_record[sc], p.lat[sc], p.lon[sc])
            sigma = sigma_at(res.trajectory, p.nav_record[sc])
            pooled[m]["err"].append(err)
            pooled[m]["sigma"].append(np.full(len(sc), np.nan) if sigma is None else sigma)
            pooled[m]["has_sigma"] |= sigma is not None
            # the denied run must not have seen a withheld fix: its fixes table is the full one less them
            if len(res.fixes) != len(p.record) - len(rows):
                raise RuntimeError(f"{folder.name} rotation {r} {m}: {len(res.fixes)} fixes in the denied run, "
                                   f"expected {len(p.record) - len(rows)}")
            found = len(res.phases.surfacings) if res.phases is not None else None
            rot["methods"][m] = {**metrics(err, sigma), "fixes_in_run": len(res.fixes), "surfacings_detected": found}
            if found is not None and found < entry["surfacings"]:
                # without its fixes a surfacing can read as part of a dive (decimated files log no depth
                # at the surface): the method is then also denied the knowledge that the glider surfaced
                warnings.append(f"rotation {r}, {m}: {found} of {entry['surfacings']} surfacings detected "
                                "without the withheld fixes")
            progress.update()
        rotations.append(rot)
    entry["rotations"] = rotations
    entry["warnings"] = warnings

    out, per_method = {}, {}
    truth = read_truth(truth_dir) if truth_dir else None
    all_scored = np.flatnonzero(p.scored)
    for m in methods:
        err = np.concatenate(pooled[m]["err"])
        sigma = np.concatenate(pooled[m]["sigma"]) if pooled[m]["has_sigma"] else None
        # the same fixes scored on the full run: how close the method stays to fixes it was given
        fit = errors_at(full[m].trajectory, p.nav_record[all_scored], p.lat[all_scored], p.lon[all_scored])
        arrays = {"err": err, "sigma": sigma, "fit": fit}
        per_method[m] = {"withheld": metrics(err, sigma), "full_run": metrics(fit)}
        if truth is not None:
            t = truth_errors(full[m], records.time_s, truth)
            arrays.update(truth_pos=t["pos_m"], truth_cur=t["current_mps"])
            per_method[m]["truth"] = truth_metrics(t["pos_m"], t["current_mps"])
        out[m] = arrays
    entry["methods"] = per_method
    return entry, out


def _total(methods: list[str], pooled: list[dict]) -> dict:
    """Figures over every evaluated deployment: the errors pooled, not the deployments' figures averaged."""
    total = {}
    for m in methods:
        err = np.concatenate([d[m]["err"] for d in pooled]) if pooled else np.zeros(0)
        with_sigma = [d[m]["sigma"] is not None for d in pooled]
        sigma = (np.concatenate([d[m]["sigma"] if d[m]["sigma"] is not None else np.full(len(d[m]["err"]), np.nan)
                                 for d in pooled]) if any(with_sigma) else None)
        fit = np.concatenate([d[m]["fit"] for d in pooled]) if pooled else np.zeros(0)
        total[m] = {"withheld": metrics(err, sigma), "full_run": metrics(fit)}
        sims = [d[m] for d in pooled if "truth_pos" in d[m]]
        if sims:
            total[m]["truth"] = truth_metrics(np.concatenate([s["truth_pos"] for s in sims]),
                                              np.concatenate([s["truth_cur"] for s in sims]))
    return total


def evaluate(
    inputs: list[Path],
    out: Path | None = None,
    *,
    every: int = DEFAULT_EVERY,
    methods: list[str] | None = None,
    min_surfacings: int = DEFAULT_MIN_SURFACINGS,
    base: NavParams | None = None,
    cache_dirs: tuple[Path, ...] = (),
    workers: int | None = None,
    quiet: bool = False,
) -> Evaluation:
    """Leave-surfacing-out evaluation of `methods` on every deployment in `inputs` (module doc).

    Logs among the inputs are ingested into `out` (kept) or a scratch folder (removed);
    evaluation.json is written in `out`, else in the current folder. `base`: the navigation
    parameters every method shares (the default pipeline's when None).
    """
    base = base or NavParams()
    if every < 2:
        raise EvaluateError(f"--every must be at least 2 (1 would withhold every fix), not {every}")
    if min_surfacings < 0:
        raise EvaluateError(f"--min-surfacings must not be negative, not {min_surfacings}")
    methods = list(dict.fromkeys(methods)) if methods else default_methods(base)
    params = method_params(methods, base)
    folders, logs = _resolve(inputs)

    ingest = None
    scratch = None if (out is not None or not logs) else tempfile.TemporaryDirectory(prefix="gliderlog-evaluate-")
    try:
        if logs:
            target = Path(out) if out is not None else Path(scratch.name)
            ingest = logs_to_raw_parquet(logs, target, cache_dirs=cache_dirs, workers=workers, quiet=quiet,
                                         narrow=narrow_columns(load_pipeline()))
            folders.extend(d.folder for d in ingest.deployments)
        if not folders:
            raise EvaluateError(f"no deployment found in {', '.join(str(p) for p in inputs)}")
        entries, pooled, failed = [], [], {}
        runs = len(folders) * len(methods) * (every + 1)
        with tqdm(total=runs, unit="run", desc="evaluate", disable=quiet, file=sys.stderr) as progress:
            for folder in folders:
                try:
                    entry, arrays = _evaluate_deployment(folder, params, every, min_surfacings, progress)
                except Exception as exc:  # a bug of ours: named with its traceback, the others still evaluated
                    why, trace = internal_error(exc)
                    print(f"gliderlog evaluate: {folder}: {why}" + ("" if machine_refusal(exc) else f"\n{trace}"),
                          file=sys.stderr)
                    entry, arrays = {"deployment": folder.name, "folder": str(folder), "error": why, "traceback": trace}, None
                    failed[folder.name] = why
                entries.append(entry)
                if arrays is not None:
                    pooled.append(arrays)
    finally:
        if scratch is not None:
            scratch.cleanup()

    evaluated = [e["deployment"] for e in entries if "methods" in e]
    report = {
        "gliderlog_version": __version__,
        "generated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "inputs": [str(p) for p in inputs],
        "every": every,
        "rotations": list(range(every)),
        "min_surfacings": min_surfacings,
        "methods": methods,
        "scoring": {"first_fix": FIRST_FIX_RULE, "sigma_column": SIGMA_COLUMN,
                    "withheld_sensors": list(GPS_SENSORS)},
        "parameters": {m: dataclasses.asdict(p) for m, p in params.items()},
        "deployments": entries,
        "total": {"deployments": evaluated, "methods": _total(methods, pooled)},
    }
    path = (Path(out) if out is not None else Path.cwd()) / RESULT_NAME
    write_json(path, report)
    return Evaluation(report, path, ingest, failed)
