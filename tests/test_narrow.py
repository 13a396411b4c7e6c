"""Narrow companions of wide raw files (`ingest.narrow`): written for full-width flight logs only,
the same arrays as the raw file, and navigation and the replay read from them exactly what they
read from the raw files: outputs byte for byte the same with them, without them, with a damaged
one, and with a pipeline asking for a sensor they were not cut for."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from gliderlog.cli import main
from gliderlog.export.observations import CTD
from gliderlog.ingest.narrow import MIN_FACTOR, narrow_dir
from gliderlog.pipeline import derive_deployment, load_pipeline, narrow_columns

NAV_TABLES = ("fixes", "trajectory", "currents")


def deployment(out: Path) -> Path:
    [d] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return d


def rederive(dep: Path, config: dict | None = None) -> None:
    """Navigation and replay of `dep` again from its raw files (the tables removed, so that
    navigation cannot keep them)."""
    for name in NAV_TABLES:
        (dep / "navigation" / f"{name}.parquet").unlink()
    (dep / "replay" / f"{dep.name}.mcap").unlink()
    report = json.loads((dep / "report.json").read_text())
    report.pop("navigation", None)
    assert derive_deployment(dep, report, config or load_pipeline()) is None


def _ipc_bytes(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table.combine_chunks())
    return sink.getvalue().to_pybytes()


def outputs(dep: Path) -> dict[str, bytes]:
    files = {f"navigation/{n}": pq.read_table(dep / "navigation" / f"{n}.parquet") for n in NAV_TABLES}
    got = {k: _ipc_bytes(t.replace_schema_metadata(None)) for k, t in files.items()}
    got["mcap"] = (dep / "replay" / f"{dep.name}.mcap").read_bytes()
    return got


@pytest.fixture(scope="module")
def wide(tmp_path_factory):
    """A day of flight logs as wide as real full-resolution ones (relative to what is read back), processed."""
    sim = tmp_path_factory.mktemp("wide_sim")
    assert main(["simulate", "--out", str(sim), "--days", "1", "--seed", "3", "--extra-sensors", "300", "--quiet"]) == 0
    out = tmp_path_factory.mktemp("wide_out")
    assert main(["process", str(sim / "dbd"), "--out", str(out), "--cache-dir", str(sim / "cache"), "--quiet"]) == 0
    return out


def test_a_wide_flight_log_gets_a_companion_of_the_columns_read_back_and_a_lean_log_none(wide):
    dep = deployment(wide)
    raws = sorted((dep / "raw").glob("*.parquet"))
    flight = [p for p in raws if p.name.endswith(".dbd.parquet")]
    science = [p for p in raws if p.name.endswith(".ebd.parquet")]
    assert flight and science
    companions = {p.name.split("-", 1)[1]: p for p in narrow_dir(wide).glob("*.parquet")}
    assert sorted(companions) == sorted(p.name for p in flight)  # the science logs are narrow already
    wanted = narrow_columns(load_pipeline())
    assert set(CTD.values()) <= wanted  # the exports read them back too
    for raw in flight:
        full, cut = pq.read_table(raw), pq.read_table(companions[raw.name])
        assert full.num_columns >= MIN_FACTOR * cut.num_columns
        assert cut.column_names == [c for c in full.column_names if c in wanted]
        assert cut.to_pandas().equals(full.select(cut.column_names).to_pandas())  # NaN marks "not updated"
        meta = pq.read_schema(companions[raw.name]).metadata
        assert meta[b"gliderlog.source_sha256"] == pq.read_schema(raw).metadata[b"gliderlog.source_sha256"]
        assert {s[0] for s in json.loads(meta[b"gliderlog.sensors"])} == set(cut.column_names) - {"time"}


def test_outputs_are_the_same_with_the_companions_without_them_and_with_a_damaged_one(wide, tmp_path):
    first = outputs(deployment(wide))
    out = tmp_path / "out"
    shutil.copytree(wide, out)
    dep = deployment(out)
    rederive(dep)  # with the companions
    assert outputs(dep) == first
    companions = sorted(narrow_dir(out).glob("*.parquet"))
    damaged = companions[len(companions) // 2]
    damaged.write_bytes(damaged.read_bytes()[:-100])  # cut short: its footer is gone
    rederive(dep)
    assert outputs(dep) == first
    shutil.rmtree(narrow_dir(out))
    rederive(dep)
    assert outputs(dep) == first


def test_a_replay_sensor_the_companions_were_not_cut_for_is_read_from_the_raw_files(wide, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(wide, out)
    dep = deployment(out)
    extra = next(s for s in pq.read_schema(next((dep / "raw").glob("*.dbd.parquet"))).names if s.startswith("u_sim_extra"))
    config = load_pipeline()
    config["replay"]["sensors"] = [*config["replay"]["sensors"], extra]
    rederive(dep, config)
    with open(dep / "replay" / f"{dep.name}.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: c.id for c in summary.channels.values()}
    assert f"/sensors/{extra}" in topics
    assert summary.statistics.channel_message_counts[topics[f"/sensors/{extra}"]] > 0
    assert outputs(dep)["navigation/trajectory"] == outputs(deployment(wide))["navigation/trajectory"]


def _expected_companions(dep: Path) -> list[str]:
    return sorted(f"{pq.read_schema(p).metadata[b'gliderlog.source_sha256'].decode()[:32]}-{p.name}"
                  for p in (dep / "raw").glob("*.dbd.parquet"))


def test_a_watch_pass_writes_the_companions_and_drops_those_of_a_changed_log(tmp_path):
    sims = {seed: tmp_path / f"sim{seed}" for seed in (3, 4)}
    for seed, sim in sims.items():
        assert main(["simulate", "--out", str(sim), "--days", "0.6", "--seed", str(seed), "--extra-sensors", "300",
                     "--quiet"]) == 0
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    shutil.copytree(sims[3] / "dbd", inbox)
    watch = ["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--cache-dir", str(sims[3] / "cache"),
             "--quiet"]
    assert main(watch) == 0
    before = sorted(p.name for p in narrow_dir(out).glob("*.parquet"))
    assert before and before == _expected_companions(deployment(out))
    changed = sorted(inbox.glob("*.dbd"))[0]
    shutil.copy(sims[4] / "dbd" / changed.name, changed)  # the same segment, other content (a re-sent file)
    assert main(watch) == 0
    after = sorted(p.name for p in narrow_dir(out).glob("*.parquet"))
    assert after == _expected_companions(deployment(out))
    assert len(set(before) - set(after)) == 1  # the changed log's old companion, and only it


def test_evaluate_scores_the_same_from_the_companions(wide, tmp_path):
    from gliderlog.evaluate import evaluate

    out = tmp_path / "out"
    shutil.copytree(wide, out)
    dep = deployment(out)
    with_them = evaluate([dep], tmp_path / "e1", every=3, methods=["linear", "smoother"], min_surfacings=3, quiet=True)
    shutil.rmtree(narrow_dir(out))
    without = evaluate([dep], tmp_path / "e2", every=3, methods=["linear", "smoother"], min_surfacings=3, quiet=True)
    a, b = (e.report["deployments"][0]["methods"] for e in (with_them, without))
    assert a["smoother"]["withheld"]["n"] > 0
    assert a == b



def test_process_drops_the_companions_no_deployment_names_once_an_hour_old(tmp_path):
    """Re-running `process` into the same --out after a log was replaced (the same segment, other
    content) removes the old log's companion, if it is an hour old (a concurrent run may be writing
    one not reported yet); every deployment's own companions stay, and nothing is removed while a
    deployment folder's report cannot be read."""
    import os
    import time

    sims = {seed: tmp_path / f"sim{seed}" for seed in (3, 4)}
    for seed, sim in sims.items():
        assert main(["simulate", "--out", str(sim), "--days", "0.6", "--seed", str(seed), "--extra-sensors", "300",
                     "--quiet"]) == 0
    logs, out = sims[3] / "dbd", tmp_path / "out"
    run = ["process", str(logs), "--out", str(out), "--cache-dir", str(sims[3] / "cache"), "--quiet"]
    assert main(run) == 0
    dep = deployment(out)
    before = _expected_companions(dep)
    assert sorted(p.name for p in narrow_dir(out).glob("*.parquet")) == before
    changed = sorted(logs.glob("*.dbd"))[-1]
    shutil.copy(sims[4] / "dbd" / changed.name, changed)  # the same segment, other content (a re-sent file)
    new_stray = narrow_dir(out) / f"{'0' * 32}-another.dbd.parquet"  # a concurrent run's, not reported yet
    new_stray.write_bytes(b"PAR1")
    hour_ago = time.time() - 3700
    for p in narrow_dir(out).glob("*.parquet"):
        if p != new_stray:
            os.utime(p, (hour_ago, hour_ago))

    broken = out / "other-20250101T0000"  # another deployment whose report cannot be read
    (broken / "raw").mkdir(parents=True)
    (broken / "report.json").write_text("{cut")
    assert main(run) == 0
    assert len(list(narrow_dir(out).glob("*.parquet"))) == len(before) + 2  # the changed log's new one; none removed

    shutil.rmtree(broken)
    assert main(run) == 0
    after = sorted(p.name for p in narrow_dir(out).glob("*.parquet") if p != new_stray)
    assert after == _expected_companions(dep)
    assert len(after) == len(before) and len(set(before) - set(after)) == 1  # the old content's, and only it
    assert new_stray.exists()
