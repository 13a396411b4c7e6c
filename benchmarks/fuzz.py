"""The long fuzz run: `process` and `watch --once` over 10,000+ seeded mutants, with the counts.

    python benchmarks/fuzz.py --mutants 10000 --seed 1 [--batch 150] [--work DIR] [--no-real] [--time-limit 240]

Mutants and checks are those of tests/test_fuzz.py (tests/fuzzing.py); batches alternate between
simulator output and the real files of ../shared/real_logs ($GLIDERLOG_REAL_LOGS, as for the tests;
when absent, simulator output only, said on stderr). Batch k has seed `seed * 1000 + k`, so
one batch is rebuilt with `fuzzing.build_batch(sources, folder, n, seed * 1000 + k, abs_root=...)`.

Prints, per input kind and mutation, how each mutant's log ended in each run (ingested clean / flagged
/ rejected / not accounted for), the top reject reasons, exit statuses, and every broken invariant
by category (tracebacks, stage failures, outside-out writes... 0 expected). Writes WORK/fuzz-SEED.json
(the counts) and WORK/fuzz-SEED-problems.txt (every problem with its mutant). Without --work, WORK
is a temporary folder, removed at the end unless a batch failed (its manifest, the counts and the
problems are kept there) or --keep was given (all of it kept); where, is said on stderr. Not a
test: exit 0.
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _measure import checkout_env, positive, real_logs  # noqa: E402  (and this checkout first on sys.path)

from tests import fuzzing as fz  # noqa: E402


def reason_key(reason: str) -> str:
    """A reject reason with its particulars (paths, numbers, quoted values) taken out, to count alike ones together."""
    r = re.sub(r"(/[^\s:;,'\"]+)+", "<path>", reason)
    r = re.sub(r"'[^']*'|\"[^\"]*\"", "<v>", r)
    r = re.sub(r"\b0x[0-9a-f]+\b|\b[0-9a-f]{8}\b|(?<![A-Za-z_])-?\d+(\.\d+)?(e[-+]?\d+)?", "N", r)
    return r[:110]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mutants", type=positive(int), default=10000, help="default: %(default)s")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--batch", type=positive(int), default=150, help="mutants a batch (default: %(default)s)")
    ap.add_argument("--work", type=Path, default=None,
                    help="work folder, kept (default: a new temporary one, removed at the end unless a batch failed "
                         "or --keep)")
    ap.add_argument("--no-real", action="store_true", help="simulator output only")
    ap.add_argument("--time-limit", type=positive(float), default=240.0, help="seconds per command and batch (default: %(default)s)")
    ap.add_argument("--keep", action="store_true", help="keep each batch's sandbox (default: only failing ones' manifests)")
    args = ap.parse_args(argv)

    work = args.work or Path(tempfile.mkdtemp(prefix="gliderlog-fuzz-"))
    work.mkdir(parents=True, exist_ok=True)
    env = checkout_env()
    origins = {"sim": fz.collect_sources(fz.simulate(work / "sim"))}
    real = None if args.no_real else real_logs()
    if real:
        origins["real"] = fz.collect_sources([real])
    names = sorted(origins)
    n_batches = -(-args.mutants // args.batch)
    print(f"{args.mutants} mutants in {n_batches} batches of {args.batch}, seed {args.seed}, sources: "
          + ", ".join(f"{o} ({len(origins[o])} logs)" for o in names) + f"; work {work}", flush=True)

    outcome = collections.defaultdict(collections.Counter)  # (run, kind, mutation) -> state -> n
    reasons = collections.defaultdict(collections.Counter)  # run -> reason key -> n
    statuses = collections.defaultdict(collections.Counter)  # run -> exit status -> n batches
    categories = collections.defaultdict(collections.Counter)  # run -> problem category -> n
    walls = collections.defaultdict(list)
    unexpected = collections.Counter()
    problems_log = (work / f"fuzz-{args.seed}-problems.txt").open("w")
    start = time.perf_counter()
    done = 0
    for k in range(n_batches):
        origin = names[k % len(names)]
        seed = args.seed * 1000 + k
        n = min(args.batch, args.mutants - done)
        box = work / f"batch-{seed}"
        shutil.rmtree(box, ignore_errors=True)
        sandbox = box / "sandbox"
        batch = sandbox / "inbox" / "batch"
        outs = sandbox.joinpath(*[f"d{i}" for i in range(fz.MAX_UP + 2)])
        outs.mkdir(parents=True)
        (sandbox / "abs").mkdir()
        manifest = fz.build_batch(origins[origin], batch, n, seed, abs_root=sandbox / "abs")
        fz.write_manifest(box / "manifest.json", manifest, seed=seed, origin=origin)
        inputs = fz.digest_tree(batch)
        batch_problems = []
        for label, extra in (("process", []), ("watch", ["--once", "--settle", "0"])):
            out = outs / label
            cmd = [label, str(batch), "--out", str(out), *extra, "--quiet"]
            before = fz.digest_tree(sandbox, skip=out)
            run = fz.run_gliderlog(cmd, args.time_limit, cwd=sandbox, env=env)
            walls[label].append(run.wall_s)
            statuses[label]["killed" if run.status is None else run.status] += 1
            check = fz.check_run(run, manifest, batch, out, inputs, sandbox, before, label)
            batch_problems += check.problems
            for p in check.problems:
                categories[label][p.category] += 1
            for m in manifest:
                outs_m = check.outcomes.get(m.index, [])
                state = outs_m[0].state if len(outs_m) == 1 else ("not accounted" if not outs_m else "twice")
                outcome[(label, m.kind, m.mutation)][state] += 1
                for o in outs_m:
                    if o.state == "rejected":
                        reasons[label][reason_key(o.detail)] += 1
                        if o.detail.startswith("unexpected "):
                            unexpected[(label, reason_key(o.detail))] += 1
        for p in batch_problems:
            m = next((x for x in manifest if x.index == p.mutant), None) if p.mutant is not None else fz.mutant_in(p.detail, manifest)
            problems_log.write(f"batch {seed} ({origin}) {p}" + (f"\n    mutant: {fz.describe(m)}" if m and p.mutant is None else "") + "\n")
        problems_log.flush()
        done += n
        if not (args.keep or batch_problems):
            shutil.rmtree(box)
        elif not args.keep:  # keep the manifest to rebuild the batch, not the gigabytes
            shutil.rmtree(sandbox)
        elapsed = time.perf_counter() - start
        print(f"batch {k + 1}/{n_batches} seed {seed} {origin}: {n} mutants, {len(batch_problems)} problems, "
              f"process {walls['process'][-1]:.0f} s, watch {walls['watch'][-1]:.0f} s; {done} done in {elapsed:.0f} s",
              flush=True)
    problems_log.close()
    total = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024

    print(f"\n== {done} mutants, seed {args.seed}, {total:.0f} s "
          f"(process {sum(walls['process']):.0f} s, watch {sum(walls['watch']):.0f} s; "
          f"slowest batch {max(walls['process']):.0f} / {max(walls['watch']):.0f} s); peak RSS of one process {peak / 2**20:.0f} MiB")
    states = ("ingested", "flagged", "copy", "rejected", "not accounted", "twice")
    for label in ("process", "watch"):
        print(f"\n-- {label}: outcome of each mutant's log, per input kind and mutation")
        print(f"   {'kind':6} {'mutation':22} {'n':>6} " + " ".join(f"{s:>13}" for s in states))
        tot = collections.Counter()
        for (run, kind, mutation), c in sorted(outcome.items()):
            if run != label:
                continue
            tot.update(c)
            print(f"   {kind:6} {mutation:22} {sum(c.values()):6d} " + " ".join(f"{c[s]:13d}" for s in states))
        print(f"   {'all':29} {sum(tot.values()):6d} " + " ".join(f"{tot[s]:13d}" for s in states))
        print(f"   exit statuses (batches): {dict(statuses[label])}")
        print("   broken invariants: " + (", ".join(f"{cat} {categories[label][cat]}" for cat in fz.CATEGORIES
                                                  if categories[label][cat]) or "none"))
        print("   top reject reasons:")
        for r, n in reasons[label].most_common(12):
            print(f"   {n:7d}  {r}")
    if unexpected:
        print("\n-- rejects by the catch-all ('unexpected ...': a decoder bug or unforeseen damage):")
        for (label, r), n in unexpected.most_common(15):
            print(f"   {n:6d} {label}: {r}")
    summary = {
        "mutants": done, "seed": args.seed, "batch": args.batch, "origins": names, "seconds": round(total, 1),
        "peak_rss_mib": round(peak / 2**20), "exit_statuses": {k: {str(s): n for s, n in v.items()} for k, v in statuses.items()},
        "problems": {k: dict(v) for k, v in categories.items()},
        "outcomes": {f"{r}/{k}/{m}": dict(c) for (r, k, m), c in sorted(outcome.items())},
        "top_reasons": {k: v.most_common(30) for k, v in reasons.items()},
    }
    (work / f"fuzz-{args.seed}.json").write_text(json.dumps(summary, indent=1) + "\n")
    if args.work is None:
        _tidy(work, args.keep)
    if work.exists():
        print(f"\ncounts: {work / f'fuzz-{args.seed}.json'}; every problem: {work / f'fuzz-{args.seed}-problems.txt'}")
    return 0


def _tidy(work: Path, keep: bool) -> None:
    """A temporary work folder at the end: kept whole with --keep, else removed, or only the sources
    left out where a batch failed (its manifest rebuilds it, and the sources are simulated again the same)."""
    if keep:
        print(f"kept in {work}: every batch's sandbox (--keep)", file=sys.stderr)
        return
    failed = sorted(p.name for p in work.glob("batch-*"))  # the clean ones were removed as they ended
    if not failed:
        shutil.rmtree(work)
        print(f"removed the work folder {work}: no batch failed", file=sys.stderr)
        return
    shutil.rmtree(work / "sim", ignore_errors=True)
    print(f"kept in {work}: the counts, every problem and the manifests of {', '.join(failed)}", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
