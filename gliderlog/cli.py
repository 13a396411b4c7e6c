"""The `gliderlog` command: argument parsing only; every command calls one stage function."""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from gliderlog.executors.registry import EXECUTORS
from gliderlog.status import (EXECUTOR_LOST, INTERNAL_ERROR, LOCK_BUSY, MACHINE, NO_VIEWER, OK, REJECTED, USAGE,
                              ExecutorLost, UsageError, failure_status, machine_refusal, refused)


def _ingest(args) -> int:
    from gliderlog.ingest.run import logs_to_raw_parquet

    result = logs_to_raw_parquet(
        args.inputs, args.out, cache_dirs=tuple(args.cache_dir), workers=args.workers, quiet=args.quiet
    )
    if not args.quiet:
        for d in result.deployments:
            n = sum(f.records for f in d.files)
            print(f"{d.folder}: {len(d.files)} files, {n} records, {len(d.rejects)} rejected")
    return _status(result, {})


def _status(ingest, failed: dict[str, str]) -> int:
    files = [r.reason for r in ingest.internal_errors]
    stages = list(failed.values())
    status = failure_status([*files, *stages])

    def counts(of_the_machine: bool) -> str:
        return (f"{sum(refused(r) == of_the_machine for r in files)} file(s), "
                f"{sum(refused(r) == of_the_machine for r in stages)} deployment stage(s)")

    if status == MACHINE:
        print(f"gliderlog: the machine refused a write or read ({counts(True)}; each named above and in its "
              "report): what finished is in place; free space or mend the folder, then run the same command again",
              file=sys.stderr)
    elif status is not None:
        also = f"; the machine refused {counts(True)} more" if any(map(refused, [*files, *stages])) else ""
        print(f"gliderlog: internal error (a bug of ours, not of the input; traceback in the report): "
              f"{counts(False)}{also}", file=sys.stderr)
    return status if status is not None else (OK if ingest.ok else REJECTED)


def _process(args) -> int:
    from gliderlog.pipeline import PipelineError, process

    try:
        ingest, failed = process(
            args.inputs, args.out, pipeline=args.pipeline, cache_dirs=tuple(args.cache_dir),
            workers=args.workers, executor=args.executor, scheduler=args.scheduler, quiet=args.quiet,
        )
    except PipelineError as exc:
        print(f"gliderlog process: {exc}", file=sys.stderr)
        return USAGE
    if not args.quiet:
        from gliderlog.nav.latest import deployment_lines

        for d in ingest.deployments:
            state = "FAILED (see report.json)" if d.name in failed else "navigation/ and replay/ written"
            n = len(d.files)
            print(f"{d.folder}: {n} file{'' if n == 1 else 's'}, {len(d.rejects)} rejected; {state}")
            line, notes = deployment_lines(d.folder) if d.name not in failed else (None, [])
            if line:
                print(f"  {line}")
            for note in notes:
                print(f"  note: {note}")
    return _status(ingest, failed)


def _watch(args) -> int:
    from gliderlog.pipeline import PipelineError
    from gliderlog.watch.lock import LockBusy
    from gliderlog.watch.loop import watch

    if not args.inbox.is_dir():
        print(f"gliderlog watch: {args.inbox} is not a folder", file=sys.stderr)
        return USAGE
    try:
        return watch(args.inbox, args.out, once=args.once, interval_s=args.interval, settle_s=args.settle,
                     wait=args.wait, pipeline=args.pipeline, cache_dirs=tuple(args.cache_dir), quiet=args.quiet,
                     executor=args.executor, scheduler=args.scheduler)
    except PipelineError as exc:
        print(f"gliderlog watch: {exc}", file=sys.stderr)
        return USAGE
    except LockBusy as exc:
        print(f"gliderlog watch: {exc}", file=sys.stderr)
        return LOCK_BUSY


def _export(args) -> int:
    from gliderlog.export.metadata import MetadataError
    from gliderlog.executors import make_executor
    from gliderlog.export.registry import checked_metadata, export_unit, profile_params
    from gliderlog.pipeline import PipelineError, load_pipeline

    formats = [f.strip() for spec in args.format for f in spec.split(",") if f.strip()]
    try:
        section = load_pipeline(args.pipeline)["export"]
        meta = checked_metadata(formats, args.metadata or section.get("metadata") or None)
    except (PipelineError, MetadataError) as exc:
        print(f"gliderlog export: {exc}", file=sys.stderr)
        return USAGE
    unprocessed = [d for d in args.deployments if not (d / "navigation" / "trajectory.parquet").exists()]
    if unprocessed:
        inside = sorted(c for d in unprocessed if d.is_dir() for c in d.iterdir()
                        if (c / "navigation" / "trajectory.parquet").exists())
        hint = f"; it holds deployments: name them, e.g. {inside[0]}" if inside else "; run process first"
        print(f"gliderlog export: not processed deployment(s) (no navigation/): "
              f"{', '.join(map(str, unprocessed))}{hint}", file=sys.stderr)
        return USAGE
    inner = args.workers if args.executor == "local" and len(args.deployments) == 1 else 1  # one pool level
    given = {d.absolute(): d for d in args.deployments}  # a Dask worker has its own working folder
    units = [(d, formats, meta, profile_params(section), inner) for d in given]
    skipped = False
    with make_executor(args.executor, workers=args.workers, scheduler=args.scheduler, quiet=args.quiet) as run:
        for folder, result in run.map_unordered(export_unit, units):
            folder = given.get(folder, folder)
            for fmt, summary in result.items():
                if "skipped" in summary:
                    skipped = True
                    print(f"gliderlog export: {folder}: {fmt}: not written: {summary['skipped']}", file=sys.stderr)
                else:
                    if summary.get("left_out_without_position"):
                        print(f"gliderlog export: {folder}: {fmt}: {summary['left_out_without_position']} profile(s) "
                              "left out: the track does not reach them (no flight log of their time)", file=sys.stderr)
                    if not args.quiet:
                        print(f"{folder / summary['folder']}: {summary['written']} written, "
                              f"{summary['unchanged']} unchanged, {summary['removed']} removed")
    return REJECTED if skipped else OK


def _simulate(args) -> int:
    from gliderlog.simulate.files import SimulateError

    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    unknown = set(formats) - {"dbd", "dba", "csv"}
    if unknown or not formats:
        print(f"gliderlog simulate: unknown format(s) {', '.join(sorted(unknown)) or 'none given'}; choose from dbd, "
              "dba, csv", file=sys.stderr)
        return USAGE
    try:
        written = _simulated(args, formats)
    except SimulateError as exc:
        print(f"gliderlog simulate: {exc}", file=sys.stderr)
        return USAGE
    if not args.quiet:
        print(f"{args.out}: {written} files")
    return 0


def _simulated(args, formats) -> int:
    from gliderlog.simulate.files import simulate_to_folder

    return simulate_to_folder(
        args.out,
        days=args.days,
        seed=args.seed,
        formats=formats,
        byte_order=args.byte_order,
        factored=not args.inline_sensor_list,
        compress=args.compress,
        ideal=args.ideal,
        extra_sensors=args.extra_sensors,
        glider=args.glider,
        start=args.start,
        **_simulate_knobs(args),
    )


def _simulate_knobs(args) -> dict:
    """The SimKnobs the simulate flags set (only those given: the rest keep the simulator's defaults)."""
    knobs = {}
    if args.no_x_dr_state:
        knobs["log_x_dr_state"] = False
    if args.surface_depth_offset is not None:
        knobs["surface_depth_offset_m"] = args.surface_depth_offset
    if args.surface_minutes is not None:
        knobs["surface_minutes"] = args.surface_minutes
    if args.descent_fixes is not None:
        knobs["p_descent_fix"] = args.descent_fixes
    if args.gps_interval is not None:
        knobs["gps_interval_s"] = args.gps_interval
    return knobs


def _number(low: float, high: float, low_open: bool = True, kind=float):
    """An argparse type: a finite number of `kind` in (low, high], or in [low, high] when not
    `low_open`; NaN and infinities had passed checks such as `<= 0` (a watch loop polling without
    pause, a simulated mission of NaN days filling the memory)."""
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None
        if not math.isfinite(v) or v < low or v > high or (low_open and v == low):
            raise argparse.ArgumentTypeError(f"{text!r}: expected {'above' if low_open else 'at least'} {low:g} "
                                             f"and at most {high:g}")
        return v
    return parse


_COUNT = _number(1, 100_000, low_open=False, kind=int)  # processes, runs...
_WEEK_S = 7 * 86400.0


def _glider_name(text: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_]{1,32}", text):  # segment names are <glider>-<year>-<day>-<mission>-<segment>
        raise argparse.ArgumentTypeError(f"{text!r}: letters, digits and _ only (Slocum names such as unit_123)")
    return text


def _utc(text: str) -> str:
    from datetime import datetime, timezone

    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00") if text.endswith("Z") else text)
    except ValueError:
        t = None
    if t is not None:
        t = (t if t.tzinfo else t.replace(tzinfo=timezone.utc)).astimezone(timezone.utc)  # an offset: its UTC
    if t is None or not 1990 <= t.year < 2100:
        raise argparse.ArgumentTypeError(f"{text!r}: an ISO 8601 UTC time between 1990 and 2100, e.g. 2025-05-01T00:00")
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def _minutes_range(text: str) -> tuple[float, float]:
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) == 1:
        parts *= 2
    if len(parts) != 2 or not 0 < parts[0] <= parts[1] <= 24 * 60:  # NaN and inf too
        raise argparse.ArgumentTypeError(f"expected MIN[,MAX] minutes with 0 < MIN <= MAX <= 1440, not {text!r}")
    return (parts[0], parts[1])


def _view(args) -> int:
    from gliderlog.replay.view import NoViewer, ViewError, mcap_to_recording

    import signal

    def stop(signum, frame):  # a service manager's stop: as Ctrl-C, so that a half .rrd is removed
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        result = mcap_to_recording(args.path, save=args.save, spawn=args.save is None)
    except KeyboardInterrupt:
        print("gliderlog view: stopped; nothing saved" if args.save is not None else "gliderlog view: stopped",
              file=sys.stderr)
        return 130
    except NoViewer as exc:
        print(f"gliderlog view: {exc}", file=sys.stderr)
        return NO_VIEWER
    except ViewError as exc:  # the path names nothing viewable, or no readable MCAP
        print(f"gliderlog view: {exc}", file=sys.stderr)
        return REJECTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    if args.save is not None:
        print(f"{result.rrd}: recording and layout of {result.mcap} (open with: rerun {result.rrd})")
    return 0


def _evaluate(args) -> int:
    from gliderlog.evaluate import EvaluateError, evaluate
    from gliderlog.evaluate.table import render
    from gliderlog.pipeline import PipelineError, load_pipeline, nav_params

    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
    try:
        result = evaluate(args.inputs, args.out, every=args.every, methods=methods, min_surfacings=args.min_surfacings,
                          base=nav_params(load_pipeline(args.pipeline)), cache_dirs=tuple(args.cache_dir),
                          workers=args.workers, quiet=args.quiet)
    except (EvaluateError, PipelineError) as exc:
        print(f"gliderlog evaluate: {exc}", file=sys.stderr)
        return USAGE
    print(render(result.report))
    if not args.quiet:
        print(f"{result.path}: every figure, the rotations and the methods' parameters")
    if result.ingest is not None:
        return _status(result.ingest, result.failed)
    status = failure_status(result.failed.values())
    return OK if status is None else status


def _plan(args) -> int:
    from gliderlog.plan.commands import PlanError, parse_position, run_plan

    try:
        summary = run_plan(args.currents, parse_position(args.from_), parse_position(args.to), args.speed, args.out,
                           waypoints=args.waypoints, checkpoints=args.checkpoints, uncertainty_m=args.uncertainty_m,
                           runs=args.runs, start_time=args.start, method=args.method, seed=args.seed,
                           wpt_dist_m=args.wpt_dist)
    except PlanError as exc:
        print(f"gliderlog plan: {exc}", file=sys.stderr)
        return USAGE
    straight = summary["straight_line"]["time_s"]
    if not summary["feasible"]:
        print(f"gliderlog plan: the glider cannot make {args.to} at {args.speed} m/s against these currents "
              f"(legs marked infeasible in {args.out / 'plan.json'})", file=sys.stderr)
        return REJECTED
    if not args.quiet:
        print(f"{args.out}: {summary['time_s'] / 3600:.2f} h over {summary['distance_m'] / 1000:.1f} km with "
              f"{summary['waypoints']} waypoints (straight line {straight / 3600:.2f} h)")
    return OK


def _scan_plan(args) -> int:
    from gliderlog.plan.commands import PlanError
    from gliderlog.plan.scan_command import run_scan

    try:
        summary = run_scan(args.points, args.out, threshold=args.threshold, threshold_m=args.threshold_m,
                           method=args.method, speed_mps=args.speed, start_time=args.start)
    except PlanError as exc:
        print(f"gliderlog scan-plan: {exc}", file=sys.stderr)
        return USAGE
    if not args.quiet:
        print(f"{args.out}: {summary['method']} route {summary['length_m'] / 1000:.1f} km, "
              f"{summary['waypoints']} waypoints, every point within {summary['max_distance_m']:.0f} m "
              f"(threshold {summary['threshold_m']:.0f} m)")
    if summary["skipped_lines"]:  # a station missed must not go unnoticed
        lines = summary["skipped_lines"]
        print(f"gliderlog scan-plan: {args.points}: {len(lines)} row(s) without a position in decimal degrees left "
              f"out of the route (line{'s' if len(lines) > 1 else ''} {', '.join(map(str, lines[:20]))}"
              f"{', ...' if len(lines) > 20 else ''})", file=sys.stderr)
        return REJECTED
    return OK


def _log_inputs(p: argparse.ArgumentParser) -> None:
    """The arguments every command that reads Slocum logs takes."""
    p.add_argument("inputs", nargs="+", type=Path, metavar="INPUT", help="log files or folders (searched recursively)")
    p.add_argument("--out", required=True, type=Path, help="output folder; one subfolder per deployment")
    p.add_argument("--cache-dir", action="append", default=[], type=Path, metavar="DIR",
                   help="folder of sensor-list caches (.cac/.ccc); may repeat. Also searched: cache/ beside or above the logs")
    p.add_argument("--workers", type=_COUNT, default=None, help="decoding processes (default: one per core)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def _executor_options(p: argparse.ArgumentParser) -> None:
    """Where the units of work run (gliderlog/executors/)."""
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local: this machine's processes (default); dask: a Dask cluster")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="with --executor dask: a running scheduler (tcp://host:8786; default $DASK_SCHEDULER_ADDRESS, "
                        "else a LocalCluster with one worker per core)")


def build_parser() -> argparse.ArgumentParser:
    from gliderlog import __version__

    parser = argparse.ArgumentParser(prog="gliderlog", description="Slocum glider logs to Parquet, tracks, currents and replay.")
    parser.add_argument("--version", action="version", version=f"gliderlog {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("ingest", help="decode every Slocum log (binary, DBA, CSV) into raw Parquet")
    _log_inputs(p)
    p.set_defaults(func=_ingest)

    p = sub.add_parser("process", help="ingest, then rebuild each deployment's track and currents")
    _log_inputs(p)
    p.add_argument("--pipeline", type=Path, default=None, help="pipeline TOML (default: pipelines/default.toml)")
    _executor_options(p)
    p.set_defaults(func=_process)

    p = sub.add_parser("watch", help="the scheduled job: bring new logs arriving in INBOX into the outputs")
    p.add_argument("inbox", type=Path, metavar="INBOX", help="folder the logs arrive in (searched recursively)")
    p.add_argument("--out", required=True, type=Path, help="output folder, as for process; its state in DIR/.gliderlog/")
    p.add_argument("--once", action="store_true", help="one pass, then exit (for cron or a systemd timer)")
    p.add_argument("--interval", type=_number(0.0, _WEEK_S), default=60.0, metavar="S", help="seconds between polls when not woken by file events (default 60)")
    p.add_argument("--settle", type=_number(0.0, _WEEK_S, low_open=False), default=30.0, metavar="S", help="a file modified less than S seconds ago is still arriving (default 30)")
    p.add_argument("--wait", action="store_true", help="wait for another pass holding the lock instead of exiting 3")
    p.add_argument("--pipeline", type=Path, default=None, help="pipeline TOML (default: pipelines/default.toml)")
    p.add_argument("--cache-dir", action="append", default=[], type=Path, metavar="DIR",
                   help="folder of sensor-list caches (.cac/.ccc); may repeat")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    _executor_options(p)
    p.set_defaults(func=_watch)

    p = sub.add_parser("export", help="write a processed deployment's files for the data centres (IOOS glider DAC, OG1)")
    p.add_argument("deployments", nargs="+", type=Path, metavar="DEPLOYMENT",
                   help="processed deployment folders (OUT/<deployment>), one unit of work each")
    p.add_argument("--format", action="append", required=True, metavar="FORMAT",
                   help="ngdac (one NGDAC v2 file per profile) or og1 (one OG1 trajectory file); may repeat or be comma-separated")
    p.add_argument("--metadata", type=Path, default=None, metavar="FILE",
                   help="deployment metadata, TOML or JSON (pipelines/metadata.example.toml); default: the pipeline's [export] metadata")
    p.add_argument("--pipeline", type=Path, default=None, help="pipeline TOML whose [export] section sets the profile splitting")
    p.add_argument("--workers", type=_COUNT, default=None,
                   help="processes (default: one per core): writing one deployment's profile files, or one deployment each")
    p.add_argument("--quiet", action="store_true")
    _executor_options(p)
    p.set_defaults(func=_export)

    p = sub.add_parser("simulate", help="write a synthetic deployment as real Slocum files, with its ground truth")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--days", type=_number(0.0, 400.0), default=1.0, help="length of the mission (default 1)")
    p.add_argument("--seed", type=_number(0, 2**32 - 1, low_open=False, kind=int), default=0,
                   help="the same seed writes the same files (default 0)")
    p.add_argument("--format", default="dbd", help="comma-separated: dbd (binary .dbd/.ebd + cache), dba, csv (default dbd)")
    p.add_argument("--byte-order", choices=["little", "big"], default="little")
    p.add_argument("--inline-sensor-list", action="store_true", help="write the sensor list in each file instead of a .cac cache")
    p.add_argument("--compress", action="store_true", help="write LZ4-compressed .dcd/.ecd instead of .dbd/.ebd")
    p.add_argument("--ideal", action="store_true", help="no sensor or GPS errors and a constant current (exactness tests)")
    p.add_argument("--extra-sensors", type=_number(0, 60_000, low_open=False, kind=int), default=0, metavar="N",
                   help="pad flight logs with N rarely updated sensors, to the width of a real full-resolution .dbd (~1700)")
    p.add_argument("--no-x-dr-state", action="store_true", help="leave x_dr_state out of the flight logs (as many exports do)")
    p.add_argument("--surface-depth-offset", type=_number(0.0, 100.0, low_open=False), default=None, metavar="M",
                   help="each surface record's m_depth reads up to M metres deep (uniform 0..M), as real pressure sensors do")
    p.add_argument("--surface-minutes", type=_minutes_range, default=None, metavar="MIN[,MAX]",
                   help="length of each surface interval after a dive, minutes (default 10,20)")
    p.add_argument("--descent-fixes", type=_number(0.0, 1.0, low_open=False), default=None, metavar="P",
                   help="probability per dive of a good fix logged a few seconds into the descent (default 0)")
    p.add_argument("--gps-interval", type=_number(1.0, 86400.0, low_open=False), default=None, metavar="S",
                   help="seconds between surface fixes (default 60)")
    p.add_argument("--glider", type=_glider_name, default="sim_unit_01", metavar="NAME",
                   help="the glider's name in the files (default sim_unit_01): two missions meant for one inbox need two")
    p.add_argument("--start", type=_utc, default="2025-05-01T00:00:00Z", metavar="UTC",
                   help="when the mission starts, ISO 8601 UTC (default 2025-05-01T00:00)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_simulate)

    p = sub.add_parser(
        "evaluate", help="score navigation methods at GPS fixes withheld from them (leave-surfacing-out)",
        description="Withhold every K-th surfacing's GPS fixes (each of the K rotations), navigate the denied "
        "records with each method and score the track at the withheld fixes (RMS, median, p95, share within 1 "
        "and 2 pos_err_m where a method gives it; the first valid fix of a surfacing is not scored). A mission "
        "written by `gliderlog simulate` is also scored against its truth. Prints a table; writes evaluation.json "
        "in --out (else the current folder).")
    p.add_argument("inputs", nargs="+", type=Path, metavar="INPUT",
                   help="log files or folders (ingested first, into --out or a scratch folder), or deployment "
                        "folders already ingested or processed (OUT/<deployment> with raw/), or such an OUT")
    p.add_argument("--every", type=int, default=4, metavar="K", help="withhold every K-th surfacing (K rotations; default 4)")
    p.add_argument("--methods", default=None, metavar="M1,M2",
                   help="comma-separated navigation methods (default: every known method)")
    p.add_argument("--min-surfacings", type=int, default=10, metavar="N",
                   help="skip deployments with fewer surfacings that have a valid fix (default 10)")
    p.add_argument("--out", type=Path, default=None, help="folder for the ingested logs and evaluation.json (kept)")
    p.add_argument("--pipeline", type=Path, default=None, help="pipeline TOML whose [navigation] parameters every method shares")
    p.add_argument("--cache-dir", action="append", default=[], type=Path, metavar="DIR",
                   help="folder of sensor-list caches (.cac/.ccc); may repeat")
    p.add_argument("--workers", type=_COUNT, default=None, help="decoding processes (default: one per core)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (the table is still printed)")
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("view", help="open a deployment's replay MCAP in the Rerun viewer, laid out")
    p.add_argument("path", type=Path, metavar="PATH", help="a deployment folder (OUT/<deployment>) or its replay .mcap")
    p.add_argument("--save", type=Path, default=None, metavar="FILE.rrd",
                   help="write the recording and layout to FILE.rrd instead of opening a viewer")
    p.set_defaults(func=_view)

    p = sub.add_parser("plan", help="the fastest waypoints from A to B through estimated or analytic currents")
    p.add_argument("--currents", required=True, type=Path, metavar="SOURCE",
                   help="a processed deployment OUT/<deployment> (its navigation/currents.parquet) or a TOML/JSON current field")
    p.add_argument("--from", dest="from_", required=True, metavar="LAT,LON", help="start, decimal degrees")
    p.add_argument("--to", required=True, metavar="LAT,LON", help="destination, decimal degrees")
    p.add_argument("--speed", required=True, type=float, metavar="MPS", help="the glider's horizontal speed through water, m/s")
    p.add_argument("--waypoints", type=_number(0, 200, low_open=False, kind=int), default=5, metavar="N",
                   help="free waypoints between start and destination (default 5)")
    p.add_argument("--checkpoints", type=_number(0, 200, low_open=False, kind=int), default=0, metavar="K",
                   help="checkpoints for the arrival-time uncertainty (default none)")
    p.add_argument("--uncertainty-m", type=_number(0.0, 1e6, low_open=False), default=500.0, metavar="R",
                   help="radius of the arrival error at a checkpoint (default 500 m)")
    p.add_argument("--runs", type=_COUNT, default=20, metavar="M", help="Monte Carlo runs of the checkpoint experiment (default 20)")
    p.add_argument("--start", default=None, metavar="UTC", help="departure time, ISO 8601 (default: the last dive's, or now for a field file)")
    p.add_argument("--method", choices=["SLSQP", "trust-constr"], default="SLSQP")
    p.add_argument("--seed", type=_number(0, 2**32 - 1, low_open=False, kind=int), default=0,
                   help="random seed of the Monte Carlo runs")
    p.add_argument("--wpt-dist", type=_number(0.0, 1e5), default=100.0, metavar="M",
                   help="list_when_wpt_dist of the goto_list (default 100 m)")
    p.add_argument("--out", required=True, type=Path, help="output folder: plan.geojson, plan.json, goto_l10.ma, plan.mcap")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_plan)

    p = sub.add_parser("scan-plan", help="a short route passing within a threshold of every point of a survey")
    p.add_argument("points", type=Path, metavar="POINTS.csv", help="points of interest: columns lat, lon (decimal degrees)")
    given = p.add_mutually_exclusive_group()
    given.add_argument("--threshold", type=_number(0.0, 10.0), default=None, metavar="D",
                       help="pass within D x the larger side of the points' bounding box (default 0.1)")
    given.add_argument("--threshold-m", type=_number(0.0, 1e7), default=None, metavar="M",
                       help="the threshold in metres instead")
    p.add_argument("--method", default="furthest-line",
                   choices=["furthest-point", "between-furthest", "furthest-line", "step", "lawnmower", "tsp"])
    p.add_argument("--speed", type=float, default=0.3, metavar="MPS", help="for the planned times (default 0.3 m/s)")
    p.add_argument("--start", default=None, metavar="UTC", help="departure time, ISO 8601 (default now)")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_scan_plan)
    return parser


_POSITION_OPTIONS = ("--from", "--to")


def _joined_positions(argv: list[str]) -> list[str]:
    """`--from -33.9,151.3` as `--from=-33.9,151.3`: argparse takes a value starting with '-' and
    holding a comma for an option, so a southern or western start could not be typed."""
    out, k = [], 0
    while k < len(argv):
        if argv[k] in _POSITION_OPTIONS and k + 1 < len(argv) and re.match(r"-[\d.]", argv[k + 1]):
            out.append(f"{argv[k]}={argv[k + 1]}")
            k += 2
        else:
            out.append(argv[k])
            k += 1
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(_joined_positions(sys.argv[1:] if argv is None else list(argv)))
    try:
        return args.func(args)
    except UsageError as exc:  # an executor, an output folder...: what each command does not name itself
        print(f"gliderlog {args.command}: {exc}", file=sys.stderr)
        return USAGE
    except ExecutorLost as exc:
        print(f"gliderlog {args.command}: {exc}", file=sys.stderr)
        return EXECUTOR_LOST
    except KeyboardInterrupt:  # Ctrl-C: every output is written whole under a temporary name or not at all
        print(f"gliderlog {args.command}: stopped; what finished is in place, run the same command again to finish",
              file=sys.stderr)
        return 130
    except Exception as exc:  # a bug of ours: its own status, which monitoring tells from a rejected input (1)
        import traceback

        refused = machine_refusal(exc)
        if refused:  # a full disk is not a bug to report
            print(f"gliderlog {args.command}: {refused}: what finished is in place; free space or mend the folder, "
                  "then run the same command again", file=sys.stderr)
            return MACHINE

        traceback.print_exc()
        print("gliderlog: internal error (a bug of ours, please report it with the traceback above)", file=sys.stderr)
        return INTERNAL_ERROR


if __name__ == "__main__":
    raise SystemExit(main())
