"""Fuzz suite: `process` and `watch --once` over 1,040 seeded mutants of every input kind.

Eight batches of 130 mutants (four of simulator output, always run; four of the real files in
real_logs, skipped when absent), each in a sandbox:

    sandbox/inbox/batch/mNNNNN/<file>[, cache/]   the mutants (see tests/fuzzing.py)
    sandbox/d0/.../d7/{process,watch}             --out, deep enough that `../` names stay in the sandbox
    sandbox/abs/                                  where an absolute-path name points

For each batch, `gliderlog process BATCH --out OUT` and `gliderlog watch BATCH --out OUT2 --once --settle 0`
run as subprocesses with a time limit (TIME_LIMIT_S each) and an address-space limit, and must:

* exit 0 or 1 (not killed at the limit, not 2, not a signal), with no Python traceback on stderr, and
  within fuzzing.MEMORY_LIMIT of address space (no bad_alloc / MemoryError: memory stays bounded);
* have no stage failure: no "navigation failed" / "replay failed" on stderr or in any report.json;
* account for every mutant's log exactly once in the reports: a `files` entry (ingested, or flagged)
  of a deployment's report.json, or a `rejects` entry with a reason there or in OUT/report.json;
* name every deployment `<glider>-<YYYYMMDDTHHMM>` (or `-undated`) from a first record in 1990..next
  year, with first/last_record_utc in that range too: a damaged clock (0, 1923, 1e308) names nothing;
* write nothing outside --out: the inputs byte-identical, the rest of the sandbox unchanged.

A failure names the batch seed and every mutant concerned with its source, mutation and seed;
`tests/fuzzing.py::build_batch(..., indices=[i])` rebuilds one.

A second test processes a clean simulated deployment with `watch --once`, then drops damaged copies
of one of its files (every mutation kind of that file, twice) into the inbox and runs one more pass:
the deployment keeps its name, its raw/ and navigation/ folders stay byte-identical, its report gains
only reject entries for the copies, and its MCAP only the matching /events messages.
"""

from __future__ import annotations

import collections
import json
import os
import shutil
import time
from pathlib import Path

import pytest

from tests import fuzzing as fz

PER_BATCH = 130
TIME_LIMIT_S = 240.0  # per command and batch: a clean batch takes ~10 s here; absurd counts must not take minutes
SIM_SEEDS = (9101, 9102, 9103, 9104)
REAL_SEEDS = (9201, 9202, 9203, 9204)
BATCHES = [("sim", s) for s in SIM_SEEDS] + [("real", s) for s in REAL_SEEDS]
assert len(BATCHES) * PER_BATCH >= 1000


@pytest.fixture(scope="session")
def sim_roots(tmp_path_factory) -> list[Path]:
    """Simulator output, small: factored binaries + DBA + CSV, LZ4 binaries, binaries with inline sensor lists."""
    return fz.simulate(tmp_path_factory.mktemp("fuzz_sim"))


@pytest.fixture(scope="session")
def sim_sources(sim_roots) -> list[fz.Source]:
    sources = fz.collect_sources(sim_roots)
    assert {s.kind for s in sources} == set(fz.LOG_KINDS)
    return sources


@pytest.fixture(scope="session")
def real_sources(real_logs) -> list[fz.Source]:
    sources = fz.collect_sources([real_logs])
    assert {s.kind for s in sources} == set(fz.LOG_KINDS)
    return sources


def sandbox_for(tmp_path: Path) -> tuple[Path, Path, Path]:
    """(sandbox, batch folder, folder of the --out folders) laid out as the module docstring says."""
    sandbox = tmp_path / "sandbox"
    batch = sandbox / "inbox" / "batch"
    outs = sandbox.joinpath(*[f"d{i}" for i in range(fz.MAX_UP + 2)])
    outs.mkdir(parents=True)
    (sandbox / "abs").mkdir()
    return sandbox, batch, outs


@pytest.mark.parametrize("origin,seed", BATCHES, ids=[f"{o}-{s}" for o, s in BATCHES])
def test_process_and_watch_survive_a_batch_of_mutants(origin, seed, request, tmp_path):
    sources = request.getfixturevalue("sim_sources" if origin == "sim" else "real_sources")
    sandbox, batch, outs = sandbox_for(tmp_path)
    manifest = fz.build_batch(sources, batch, PER_BATCH, seed, abs_root=sandbox / "abs")
    fz.write_manifest(tmp_path / "manifest.json", manifest, seed=seed, origin=origin)
    inputs = fz.digest_tree(batch)
    problems = []
    runs = {
        "process": ["process", str(batch), "--out", str(outs / "process"), "--quiet"],
        "watch": ["watch", str(batch), "--out", str(outs / "watch"), "--once", "--settle", "0", "--quiet"],
    }
    for label, args in runs.items():
        out = outs / label
        before = fz.digest_tree(sandbox, skip=out)
        run = fz.run_gliderlog(args, TIME_LIMIT_S, cwd=sandbox)
        problems += fz.check_run(run, manifest, batch, out, inputs, sandbox, before, label).problems
    assert not problems, (f"batch {origin} seed {seed} ({PER_BATCH} mutants, manifest {tmp_path / 'manifest.json'}): "
                          f"{len(problems)} problems\n" + fz.summarise(problems, manifest))


# ----------------------------------------------------------------------------------------------
# a damaged copy arriving for a deployment already processed


def mcap_topics(path: Path) -> collections.Counter:
    import mcap.reader

    with path.open("rb") as f:
        return collections.Counter(ch.topic for _, ch, _ in mcap.reader.make_reader(f).iter_messages())


TARGETS = {"flight-dbd": "plain/dbd/*-0-0.dbd", "science-ebd": "plain/dbd/*-0-1.ebd", "dba": "plain/dba/*-0-0.dba",
           "csv": "plain/csv/*-0-1.csv"}


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_a_damaged_copy_leaves_a_processed_deployment_unchanged(target, sim_roots, tmp_path):
    base = sim_roots[0].parent
    [original] = sorted(base.glob(TARGETS[target]))
    sandbox, _, outs = sandbox_for(tmp_path)
    inbox, out = sandbox / "inbox", outs / "watch"
    shutil.copytree(sim_roots[0], inbox / "mission", ignore=shutil.ignore_patterns("truth*.parquet"))
    first = fz.run_gliderlog(["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--quiet"],
                             TIME_LIMIT_S, cwd=sandbox)
    assert first.status == 0, first.stderr
    [dep] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    before = fz.digest_tree(dep)
    report_before = json.loads((dep / "report.json").read_text())
    topics_before = mcap_topics(dep / "replay" / f"{dep.name}.mcap")
    assert not report_before["rejects"] and "error" not in report_before.get("replay", {})

    # Damaged copies: every mutation of the file's kind, two seeds each, each in a folder of its own
    # with the clean cache its header asks for; the copy keeps its name and its glider.
    kind = fz.input_kind(original)
    ctx = fz.Ctx(abs_root=str(sandbox / "abs"))
    late = inbox / "late"
    copies = {}
    cache = inbox / "mission" / "cache"
    for mutation in sorted(fz.MUTATORS[kind]):
        for k in range(2):
            seed = [k, 77, len(copies)]
            folder = late / f"{mutation}-{k}"
            folder.mkdir(parents=True)
            (folder / original.name).write_bytes(fz.mutate(original.read_bytes(), kind, mutation, seed, ctx))
            if kind == "binary":
                shutil.copytree(cache, folder / "cache")
            copies[os.path.realpath(folder / original.name)] = f"{kind}:{mutation} seed={seed}"
    when = time.time() - fz.OLD_S  # settled, and past watch's grace for streams still arriving
    for p in late.rglob("*"):
        os.utime(p, (when, when))
    inputs = fz.digest_tree(inbox)
    outside = fz.digest_tree(sandbox, skip=out)

    second = fz.run_gliderlog(["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--quiet"],
                              TIME_LIMIT_S, cwd=sandbox)
    problems = []
    if second.status not in (0, 1):
        problems.append(f"exit status {second.status}")
    problems += [f"traceback: {tb}" for tb in fz.tracebacks(second.stderr)]
    problems += [f"stage failure: {l}" for l in second.stderr.splitlines() if fz.STAGE_FAILURE.search(l)]
    if fz.digest_tree(inbox) != inputs:
        problems.append("the inbox changed")
    if fz.digest_tree(sandbox, skip=out) != outside:
        problems.append("written outside --out")
    seen, report_problems = fz.accounting(out)
    problems += [str(p) for p in report_problems]
    for path, what in copies.items():
        if len(seen.get(path, [])) != 1:
            problems.append(f"damaged copy accounted for {len(seen.get(path, []))} times: {what}")
    problems += unchanged_problems(dep, before, report_before, topics_before, copies, seen)
    outcome = "\n".join(f"  {what}: {[(o.state, o.deployment, o.detail[:80]) for o in seen.get(p, [])]}"
                        for p, what in copies.items())
    assert not problems, f"{target}: " + "\n".join(problems) + "\nthe damaged copies:\n" + outcome


def unchanged_problems(dep: Path, before: dict, report_before: dict, topics_before: collections.Counter,
                       copies: dict[str, str], seen: dict) -> list[str]:
    """How the deployment processed before the damaged copies arrived differs from what it was, beyond new rejects
    (and copies skipped, for a mutation that changed nothing)."""
    if not dep.is_dir():
        return [f"{dep.name} is gone (renamed or removed): now {sorted(p.name for p in dep.parent.iterdir())}"]
    problems = []
    after = fz.digest_tree(dep)
    # Same name, same raw and navigation files byte for byte (footers included).
    for folder in ("raw", "navigation"):
        old = {k: v for k, v in before.items() if k.split(os.sep)[0] == folder}
        new = {k: v for k, v in after.items() if k.split(os.sep)[0] == folder}
        changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        if changed:
            problems.append(f"{dep.name}/{folder} changed: {changed}")
    # Its report: only reject entries for damaged copies may be added.
    report_after = json.loads((dep / "report.json").read_text())
    new_rejects = [r for r in report_after["rejects"] if r not in report_before["rejects"]]
    strays = [r for r in new_rejects if os.path.realpath(r["source"]) not in copies]
    if strays:
        problems.append(f"rejects of files that are not damaged copies: {strays}")
    if not all(r in report_after["rejects"] for r in report_before["rejects"]):
        problems.append("rejects lost")

    # a mutation that left the file as it was makes a byte-identical copy: skipped, and listed
    skipped = [c for c in report_after.get("copies_skipped", []) if c not in report_before.get("copies_skipped", [])]
    strays = [c for c in skipped if os.path.realpath(c["source"]) not in copies]
    if strays:
        problems.append(f"copies skipped that are not damaged copies: {strays}")

    def comparable(r: dict) -> dict:
        r = {k: v for k, v in r.items() if k not in ("generated_utc", "rejects", "copies_skipped")}
        r["counts"] = {k: v for k, v in r["counts"].items() if k not in ("rejected", "copies_skipped")}
        return r

    a, b = comparable(report_after), comparable(report_before)
    if a != b:
        problems.append(f"the report changed beyond its rejects: keys {sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))}")
    if report_after["counts"]["rejected"] != len(report_after["rejects"]):
        problems.append(f"counts.rejected {report_after['counts']['rejected']} != {len(report_after['rejects'])} rejects")
    # Its replay: the same messages on every topic, and one /events message per new reject.
    mcap = dep / "replay" / f"{dep.name}.mcap"
    topics_after = mcap_topics(mcap) if mcap.is_file() else collections.Counter()
    expected = topics_before.copy()
    expected["/events"] += len(new_rejects)
    if topics_after != expected:
        diff = {t: (expected.get(t, 0), topics_after.get(t, 0)) for t in set(expected) | set(topics_after)
                if expected.get(t, 0) != topics_after.get(t, 0)}
        problems.append(f"MCAP messages per topic changed (expected, got): {diff}")
    return problems


def test_a_damaged_cache_in_one_folder_does_not_decide_for_a_clean_one(sim_roots, tmp_path):
    """Batches mix damaged and clean caches of one CRC in different folders; each log must be read with its own.

    Two copies of one factored log (gliders of their own), each beside a cache folder: the first's cache
    truncated to 5 of its sensor lines, the second's whole. The second must be ingested, whatever the first.
    """
    [log] = sorted((sim_roots[0] / "dbd").glob("*-0-0.dbd"))
    crc = fz.header_value(log.read_bytes()[:4096], "sensor_list_crc")
    cache = (sim_roots[0] / "cache" / f"{crc}.cac").read_bytes()
    inputs = tmp_path / "in"
    for name, body in (("a", b"\n".join(cache.split(b"\n")[:5])), ("b", cache)):
        (inputs / name / "cache").mkdir(parents=True)
        (inputs / name / log.name).write_bytes(fz.retag(log.read_bytes(), "binary", ord(name)))
        (inputs / name / "cache" / f"{crc}.cac").write_bytes(body)
    out = tmp_path / "out"
    run = fz.run_gliderlog(["process", str(inputs), "--out", str(out), "--workers", "1", "--quiet"], TIME_LIMIT_S)
    assert run.status in (0, 1) and not fz.tracebacks(run.stderr), run.stderr
    seen, _ = fz.accounting(out)
    [good] = seen[os.path.realpath(inputs / "b" / log.name)]
    assert good.state == "ingested", f"the log beside the whole cache was {good.state}: {good.detail}"
