"""The replay written window by window: an unchanged window is copied from the previous file, and
the result is byte for byte the file written from scratch (by `process` or by a `watch` pass)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader

from gliderlog.cli import main
from gliderlog.pipeline import load_pipeline, nav_params, raw_to_navigation
from gliderlog.replay.build import INDEX, write_replay

SENSORS = list(load_pipeline()["replay"]["sensors"])


def segment_number(path: Path) -> int:
    return int(path.stem.rsplit("-", 1)[1])


def deployment(out: Path) -> Path:
    [d] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return d


def mcap_bytes(dep: Path) -> bytes:
    return (dep / "replay" / f"{dep.name}.mcap").read_bytes()


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    """A 2-day mission: every file, and the last segment's two files."""
    sim = tmp_path_factory.mktemp("win_sim")
    assert main(["simulate", "--out", str(sim), "--days", "2", "--seed", "7", "--quiet"]) == 0
    files = sorted(p for p in (sim / "dbd").iterdir() if p.is_file())
    last = max(segment_number(p) for p in files)
    return sim, files, [p for p in files if segment_number(p) == last]


@pytest.fixture(scope="module")
def full(mission, tmp_path_factory):
    sim, _, _ = mission
    out = tmp_path_factory.mktemp("win_full")
    assert main(["process", str(sim / "dbd"), "--out", str(out), "--cache-dir", str(sim / "cache"), "--quiet"]) == 0
    return deployment(out)


def test_a_watch_pass_adding_a_segment_writes_the_bytes_of_a_full_process(mission, full, tmp_path):
    sim, files, last = mission
    inbox, out = tmp_path / "inbox", tmp_path / "out"
    inbox.mkdir()
    for p in files:
        if p not in last:
            shutil.copy2(p, inbox / p.name)
    watch = ["watch", str(inbox), "--out", str(out), "--once", "--settle", "0", "--cache-dir", str(sim / "cache"), "--quiet"]
    assert main(watch) == 0
    before = mcap_bytes(deployment(out))
    for p in last:
        shutil.copy2(p, inbox / p.name)
    assert main(watch) == 0
    after = mcap_bytes(deployment(out))
    assert after != before
    assert after == mcap_bytes(full)


def test_windows_of_unchanged_segments_are_copied_and_the_file_is_the_same_as_written_anew(mission, surface_pipeline,
                                                                                          tmp_path):
    """With a method whose corrections are local to each dive (`surface`): a new segment changes only
    the windows it reaches. (The default smoother solves the deployment at once, so each pass moves
    every record's track a little and re-encodes every window: README, Benchmarks.)"""
    sim, files, last = mission
    surface = surface_pipeline
    full_out = tmp_path / "full"
    assert main(["process", str(sim / "dbd"), "--out", str(full_out), "--cache-dir", str(sim / "cache"),
                 "--pipeline", str(surface), "--quiet"]) == 0
    full = deployment(full_out)
    # a deployment processed without its last segment, as a watch pass finds it
    part_in, part_out = tmp_path / "in", tmp_path / "out"
    part_in.mkdir()
    for p in files:
        if p not in last:
            shutil.copy2(p, part_in / p.name)
    assert main(["process", str(part_in), "--out", str(part_out), "--cache-dir", str(sim / "cache"),
                 "--pipeline", str(surface), "--quiet"]) == 0
    dep = deployment(part_out)
    first = write_replay(dep, sensors=SENSORS, reuse=False, segments_per_window=2)
    assert first.windows >= 4 and first.reused == 0
    again = write_replay(dep, sensors=SENSORS, segments_per_window=2)
    assert (again.windows, again.reused) == (first.windows, first.windows)  # nothing changed: all copied

    # the last segment arrives: its raw files, the navigation re-derived
    for raw in (full / "raw").glob("*.parquet"):
        if not (dep / "raw" / raw.name).exists():
            shutil.copy2(raw, dep / "raw" / raw.name)
    raw_to_navigation(dep, nav_params(load_pipeline(surface)))
    grown = write_replay(dep, sensors=SENSORS, segments_per_window=2)
    assert grown.windows >= first.windows
    assert grown.reused >= first.windows - 2  # only the windows the new segment reaches are encoded
    copied = mcap_bytes(dep)
    anew = write_replay(dep, sensors=SENSORS, reuse=False, segments_per_window=2)
    assert anew.reused == 0
    assert mcap_bytes(dep) == copied

    # every CRC holds (the data section's was combined from the copied windows' own) and the
    # index says where each window is
    with open(dep / "replay" / f"{dep.name}.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        n = sum(1 for _ in reader.iter_messages())
        [index] = [m for m in reader.iter_metadata() if m.name == INDEX]
    assert n == make_reader(open(dep / "replay" / f"{dep.name}.mcap", "rb")).get_summary().statistics.message_count
    assert index.metadata["format"] == "gliderlog.replay/2"


def test_a_damaged_previous_replay_is_written_anew_not_reused(full, tmp_path):
    dep = tmp_path / full.name
    shutil.copytree(full, dep)
    mcap = dep / "replay" / f"{dep.name}.mcap"
    want = mcap.read_bytes()
    for damage in (want[: len(want) // 2], b"not an mcap at all", want[:-40] + bytes(40)):
        mcap.write_bytes(damage)
        result = write_replay(dep, sensors=SENSORS, pipeline=load_pipeline())  # as process writes it
        assert result.reused == 0
        assert mcap.read_bytes() == want


def test_a_raw_file_that_fails_to_read_mid_replay_fails_the_replay_and_keeps_the_old_file(full, tmp_path):
    """Windows are read and encoded a window ahead, in a thread: a failure there is the replay's
    failure, raised where it is written, and the replay already in place is left as it was."""
    dep = tmp_path / full.name
    shutil.copytree(full, dep)
    mcap = dep / "replay" / f"{dep.name}.mcap"
    want = mcap.read_bytes()
    raws = sorted((dep / "raw").glob("*.parquet"))
    late = raws[-3]  # read for one of the last windows, well after the first was written
    data = bytearray(late.read_bytes())
    footer = int.from_bytes(data[-8:-4], "little")
    data[4:-8 - footer] = b"\xff" * (len(data) - 12 - footer)  # its footer reads, its pages do not
    late.write_bytes(bytes(data))
    with pytest.raises(OSError, match="page header"):
        write_replay(dep, sensors=SENSORS, pipeline=load_pipeline(), reuse=False)
    assert mcap.read_bytes() == want
    assert sorted(p.name for p in mcap.parent.iterdir()) == [mcap.name]  # no temporary left beside it


def test_a_sensor_added_to_the_replay_reaches_an_existing_deployment(full, tmp_path):
    """Each raw file's row (which replay sensors it stores) was taken from the previous replay's
    index whenever the log was the same, whatever sensors that replay had been asked for: a sensor
    added to [replay] sensors never appeared in an existing deployment (nor, after an upgrade, a
    mapped CSV's columns). The result equals a replay written anew."""
    from tests.mcap_check import load

    dep = tmp_path / full.name
    shutil.copytree(full, dep)
    more = [*SENSORS, "m_altitude"]
    write_replay(dep, sensors=more, pipeline=load_pipeline())
    _, rows, _ = load(dep / "replay" / f"{dep.name}.mcap")
    assert rows["/sensors/m_altitude"] > 0
    fresh = tmp_path / "fresh" / full.name
    shutil.copytree(full, fresh)
    (fresh / "replay" / f"{fresh.name}.mcap").unlink()
    write_replay(fresh, sensors=more, pipeline=load_pipeline())
    assert mcap_bytes(dep) == mcap_bytes(fresh)
