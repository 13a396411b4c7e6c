"""`gliderlog process`: ingest + navigation for every deployment, outputs in their schemas."""

from __future__ import annotations

import json
import os
import re
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.atomic import temp_path_beside
from gliderlog.cli import main
from gliderlog.schemas import table_problems
from tests.mcap_check import assert_matches_tables

REPO = Path(__file__).resolve().parents[1]
TABLES = ("fixes", "trajectory", "currents")


@pytest.fixture(scope="module")
def sample_processed(tmp_path_factory):
    out = tmp_path_factory.mktemp("sample_processed")
    status = main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"])
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    return status, deployment


def test_process_writes_every_navigation_table_in_its_schema(sample_processed):
    status, deployment = sample_processed
    assert status == 0
    assert_matches_tables(deployment)
    for name in TABLES:
        path = deployment / "navigation" / f"{name}.parquet"
        assert table_problems(path, name) == [], name
    trajectory = pd.read_parquet(deployment / "navigation" / "trajectory.parquet")
    raw_flight = sum(pq.read_metadata(p).num_rows for p in (deployment / "raw").glob("*.dbd.parquet"))
    assert len(trajectory) == raw_flight
    assert trajectory["time"].is_monotonic_increasing
    assert set(trajectory["phase"]) == {"surface", "underwater"}
    assert trajectory[["lat", "lon", "north_m", "east_m"]].notna().all().all()
    currents = pd.read_parquet(deployment / "navigation" / "currents.parquet")
    truth = pd.read_parquet(REPO / "sample_logs" / "truth_currents.parquet")
    assert len(currents) == len(truth)
    assert (currents["t_start"] < currents["time_uv"]).all() and (currents["time_uv"] < currents["t_end"]).all()


def test_report_gains_navigation_figures(sample_processed):
    _, deployment = sample_processed
    report = json.loads((deployment / "report.json").read_text())
    nav = report["navigation"]
    assert nav["parameters"]["method"] == "smoother"  # the default
    assert nav["smoother"]["calibrated"] is False  # 5-6 dives: fewer than a calibration needs
    assert "error" not in nav
    assert report["counts"]["files"] == 10  # the ingest part is still there
    # the raw tables' size against the logs' (issue 12: reported, not only benchmarked)
    assert report["counts"]["input_bytes"] == sum(Path(f["source"]).stat().st_size for f in report["files"])
    assert report["counts"]["raw_bytes"] == sum(p.stat().st_size for p in (deployment / "raw").glob("*.parquet"))


def test_report_per_dive_figures_are_those_of_currents_parquet(sample_processed):
    """report.json navigation.per_dive: one entry per row of currents.parquet, the same dive, start,
    end and closing error; the closing error is the current times the underwater time."""
    _, deployment = sample_processed
    nav = json.loads((deployment / "report.json").read_text())["navigation"]
    cur = pd.read_parquet(deployment / "navigation" / "currents.parquet")
    per = pd.DataFrame(nav["per_dive"])
    assert nav["dives"] == len(per) == len(cur) == 5
    assert per["dive"].tolist() == cur["dive"].tolist()
    for col in ("t_start", "t_end"):
        assert (pd.to_datetime(per[col]) == cur[col]).all(), col
        # RFC 3339 in UTC, as the report's other times ("2025-05-01T00:07:09.031004928Z"), which
        # strict parsers take; the standard library's reads it to the microsecond
        for text, want in zip(per[col], cur[col]):
            assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?Z", text), text
            assert abs(datetime.fromisoformat(text).timestamp() - want.timestamp()) < 2e-6  # truncated to the microsecond
    np.testing.assert_allclose(per["closing_error_m"], cur["closing_error_m"], rtol=1e-12)
    assert ((per["underwater_s"] > 0) & (per["underwater_s"] <= (cur["t_end"] - cur["t_start"]).dt.total_seconds() + 60)).all()


def test_closing_error_is_current_times_underwater_time_for_the_spreading_methods(surface_pipeline, tmp_path):
    """linear and surface: the current is the closing error over the underwater time. (The
    smoother's is not: its current comes from the calibrated dead reckoning, its closing error
    from the raw one, as the glider's own.)"""
    assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "out"), "--pipeline", str(surface_pipeline),
                 "--quiet"]) == 0
    [deployment] = [d for d in (tmp_path / "out").iterdir() if d.is_dir() and not d.name.startswith(".")]
    nav = json.loads((deployment / "report.json").read_text())["navigation"]
    assert nav["parameters"]["method"] == "surface"
    cur = pd.read_parquet(deployment / "navigation" / "currents.parquet")
    per = pd.DataFrame(nav["per_dive"])
    np.testing.assert_allclose(np.hypot(cur["u_mps"], cur["v_mps"]) * per["underwater_s"], cur["closing_error_m"], rtol=1e-9)


def test_report_summaries_are_those_of_its_per_dive_figures(sample_processed):
    _, deployment = sample_processed
    nav = json.loads((deployment / "report.json").read_text())["navigation"]
    per = pd.DataFrame(nav["per_dive"])
    for key in ("closing_error_m", "prediction_error_m", "glider_ini_err_m"):
        values = per[key].dropna().to_numpy()
        s = nav[key]
        assert s["n"] == len(values) > 0, key
        assert s["median"] == pytest.approx(float(np.median(values)), rel=1e-12), key
        assert s["max"] == pytest.approx(float(values.max()), rel=1e-12), key


def test_report_fix_counts_are_those_of_fixes_parquet(sample_processed):
    _, deployment = sample_processed
    nav = json.loads((deployment / "report.json").read_text())["navigation"]
    fixes = pd.read_parquet(deployment / "navigation" / "fixes.parquet")
    rejected = fixes.loc[~fixes["valid"], "reject_reason"].value_counts().to_dict()
    assert nav["fixes"] == {"total": len(fixes), "valid": int(fixes["valid"].sum()), "rejected": rejected}
    assert nav["fixes"]["rejected"] == {"sentinel": 1, "speed": 3}  # the sample mission's, as simulated


def test_fixes_table_keeps_rejected_fixes_with_reasons(sample_processed):
    _, deployment = sample_processed
    fixes = pd.read_parquet(deployment / "navigation" / "fixes.parquet")
    raw = pd.concat([pd.read_parquet(p, columns=["m_gps_lat"]) for p in sorted((deployment / "raw").glob("*.dbd.parquet"))])
    assert len(fixes) == int(raw["m_gps_lat"].notna().sum())
    assert fixes["valid"].any() and (~fixes["valid"]).any()
    assert (fixes.loc[~fixes["valid"], "reject_reason"].str.len() > 0).all()
    assert (fixes.loc[fixes["valid"], "reject_reason"].fillna("") == "").all()
    first_valid = fixes[fixes["valid"]].iloc[0]
    assert abs(first_valid["north_m"]) < 1e-6 and abs(first_valid["east_m"]) < 1e-6


def test_pipeline_file_selects_the_method_and_unknown_keys_are_refused(tmp_path, capsys):
    linear = tmp_path / "linear.toml"
    linear.write_text('[navigation]\nmethod = "linear"\n')
    out = tmp_path / "out"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--pipeline", str(linear), "--quiet"]) == 0
    [report] = out.glob("*/report.json")
    assert json.loads(report.read_text())["navigation"]["parameters"]["method"] == "linear"
    bad = tmp_path / "bad.toml"
    bad.write_text("[navigation]\nmethd = 'surface'\n")
    assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "o2"), "--pipeline", str(bad), "--quiet"]) == 2
    assert "methd" in capsys.readouterr().err


@pytest.mark.parametrize("text, named", [
    ("[navigation]\nmax_speed_mps = -3.0", "max_speed_mps = -3.0: must be a finite number above 0"),
    ("[navigation]\nmax_speed_mps = nan", "max_speed_mps = nan"),
    ("[navigation]\nmax_speed_mps = '3.0'", "must be a number, not text"),
    ("[navigation]\nuse_x_dr_state = 'no'", "use_x_dr_state = 'no': must be true or false"),
    ("[navigation]\nqc_neighbours = 1000000000", "qc_neighbours = 1000000000"),
    ("[navigation]\nqc_neighbours = 2.5", "must be an integer"),
    ("[navigation]\nsmoother_knot_s = 0.001", "smoother_knot_s = 0.001"),
    ("[navigation]\nmethod = 'kalman'", "method must be one of"),
    ("[navigation]\ndeclination_deg = 'east'", "declination_deg must be a number"),
    ("navigation = 'linear'", "must be a section, [navigation]"),
    ("[ingest]\ndeployment_gap_days = 0", "deployment_gap_days = 0"),
    ("[replay]\nsensors = 'm_depth'", "must be a list of names"),
    ("[replay]\nsensors = ['m_depth', 'm_depth']", "names a sensor twice"),
    ("[export]\nprofile_min_points = -5", "profile_min_points = -5"),
])
def test_a_pipeline_value_of_the_wrong_type_or_range_is_refused_before_any_log_is_read(tmp_path, capsys, text, named):
    """Each of these had decoded every log and then failed as an internal error (exit 5), run
    with nonsense and exit 0 (a negative max_speed_mps rejected every fix; "no" meant yes), or
    allocated until the machine ran out of memory. Exit 2 naming the file, key and why; no output."""
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n")
    out = tmp_path / "out"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--pipeline", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and named in err, err
    assert not out.exists()


def test_a_pipeline_file_that_is_not_text_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\xff\xfe[navigation]\n")
    assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "o"), "--pipeline", str(bad), "--quiet"]) == 2
    assert "utf-8" in capsys.readouterr().err


def test_every_real_deployment_processes_without_an_error(real_logs, tmp_path, capsys):
    out = tmp_path / "out"
    status = main(["process", str(real_logs), "--out", str(out), "--quiet"])
    assert status == 1  # the two damaged files are rejected
    err = capsys.readouterr().err
    assert "failed" not in err
    deployments = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    assert len(deployments) >= 9
    for d in deployments:
        report = json.loads((d / "report.json").read_text())
        assert "error" not in report["navigation"], (d.name, report["navigation"])
        for name in TABLES:
            assert table_problems(d / "navigation" / f"{name}.parquet", name) == [], (d.name, name)
        trajectory = pd.read_parquet(d / "navigation" / "trajectory.parquet")
        assert trajectory["time"].is_monotonic_increasing
        assert np.isfinite(trajectory["depth_m"]).any()
        assert_matches_tables(d)


def test_default_pipeline_names_every_navigation_parameter_with_its_default():
    import dataclasses

    from gliderlog.nav.navigate import NavParams
    from gliderlog.pipeline import load_pipeline

    section = load_pipeline()["navigation"]
    defaults = {f.name: f.default for f in dataclasses.fields(NavParams)}
    assert section == defaults


def test_a_deployment_whose_every_file_is_rejected_still_gets_its_outputs(real_logs, tmp_path, capsys):
    import shutil

    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(real_logs / "smerckel__dbdreader" / "amadeus-2014-204-05-002.sbd", logs)  # its cache is elsewhere
    out = tmp_path / "out"
    assert main(["process", str(logs), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "093bd5ed.cac" in err and "failed" not in err
    [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    report = json.loads((deployment / "report.json").read_text())
    assert report["counts"]["rejected"] == 1 and "error" not in report["navigation"]
    assert (deployment / "replay" / f"{deployment.name}.mcap").is_file()


_LATEST = re.compile(r"last fix (\S+ \S+) UTC at ([\d.]+)°([NS]) ([\d.]+)°([EW])(?:; dive (\d+): current ([\d.]+)"
                     r"(?: ± ([\d.]+)(?: \(fixes' share\))?)? m/s toward (\d+)°)?")


def _latest_says(line: str) -> dict:
    m = _LATEST.search(line)
    assert m, line
    t, lat, ns, lon, ew, dive, speed, err, toward = m.groups()
    return {"time": pd.Timestamp(t, tz="UTC"), "lat": float(lat) * (1 if ns == "N" else -1),
            "lon": float(lon) * (1 if ew == "E" else -1), "dive": None if dive is None else int(dive),
            "speed": None if speed is None else float(speed), "toward": None if toward is None else float(toward)}


def test_the_current_s_plus_minus_says_when_it_is_the_fixes_share_alone(tmp_path, capsys):
    """`surface` and `linear` have no posterior: their err_mps is the fix uncertainty's share, and
    `current 0.158 ± 0.000 m/s` beside the smoother's ± 0.040 read as an exact current."""
    pipeline = tmp_path / "surface.toml"
    pipeline.write_text('[navigation]\nmethod = "surface"\n')
    for name, extra, said in (("s", ["--pipeline", str(pipeline)], True), ("m", [], False)):
        assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / name), *extra]) == 0
        line = next(ln for ln in capsys.readouterr().out.splitlines() if "m/s toward" in ln)
        assert ("(fixes' share) m/s" in line) is said, line


def test_process_says_where_the_glider_was_last_seen_and_its_last_current(real_logs, tmp_path, capsys):
    """Per deployment, after its line: the latest valid fix (time, position) and the current of the
    latest dive that has one, as the navigation tables hold them; nothing for a deployment with no fix."""
    out = tmp_path / "out"
    main(["process", str(REPO / "sample_logs"), str(real_logs), "--out", str(out)])
    lines = capsys.readouterr().out.splitlines()
    checked = 0
    for i, line in enumerate(lines):
        if not line.startswith(str(out)) or "written" not in line:
            continue
        folder = Path(line.split(":")[0])
        fixes = pd.read_parquet(folder / "navigation" / "fixes.parquet")
        valid = fixes[fixes["valid"]]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if valid.empty:
            assert not nxt.startswith("  last fix"), (folder.name, nxt)
            continue
        said = _latest_says(nxt)
        last = valid.loc[valid["time"].idxmax()]
        assert said["time"] == last["time"].floor("min"), (folder.name, nxt)
        assert abs(said["lat"] - last["lat"]) < 6e-5 and abs(said["lon"] - last["lon"]) < 6e-5, (folder.name, nxt)
        cur = pd.read_parquet(folder / "navigation" / "currents.parquet").dropna(subset=["u_mps", "v_mps"])
        if cur.empty:
            assert said["dive"] is None, (folder.name, nxt)
        else:
            c = cur.iloc[-1]
            assert said["dive"] == c["dive"]
            assert said["speed"] == pytest.approx(np.hypot(c["u_mps"], c["v_mps"]), abs=6e-4)
            toward = np.degrees(np.arctan2(c["u_mps"], c["v_mps"])) % 360
            assert abs((said["toward"] - toward + 180) % 360 - 180) <= 0.5 + 1e-9, (folder.name, nxt)
        checked += 1
    assert checked >= 8


def test_process_and_watch_print_what_navigation_had_to_assume(tmp_path, capsys):
    """A log without heading or magnetic variation (the glider_export CSV) is navigated on
    assumptions the report files as warnings; the operator sees each under the deployment's line,
    from process and from a watch pass alike. Logs that need none print none."""
    from gliderlog.simulate.files import simulate_to_folder

    sim = tmp_path / "sim"
    simulate_to_folder(sim, days=1.0, seed=2, formats=["csv"])
    out = tmp_path / "out"
    assert main(["process", str(sim / "csv"), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    [dep] = [p for p in out.iterdir() if (p / "report.json").is_file()]
    filed = json.loads((dep / "report.json").read_text())["navigation"]["warnings"]
    assert any("m_heading never logged" in w for w in filed) and any("declination_deg" in w for w in filed)
    assert [ln[len("  note: "):] for ln in lines if ln.startswith("  note: ")] == filed

    watched = tmp_path / "watched"
    assert main(["watch", str(sim / "csv"), "--out", str(watched), "--once", "--settle", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split(": note: ", 1)[1] for ln in lines if ": note: " in ln] == filed

    assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "sample")]) == 0
    assert not [ln for ln in capsys.readouterr().out.splitlines() if "note:" in ln]


def test_process_and_watch_say_each_derive_stage_on_stderr_unless_quiet(tmp_path, capsys):
    """After ingest's bar, navigation and the replay take most of a run's seconds: each says so as
    it starts (the replay with a bar over its windows, counting those copied); a run that has
    nothing to re-navigate says nothing of navigation; --quiet says none of it."""
    out = tmp_path / "out"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    [dep] = [p for p in out.iterdir() if (p / "report.json").is_file()]
    segments = len(json.loads((dep / "report.json").read_text())["segments"])
    assert f"{dep.name}: navigation (smoother) over {segments} segments" in err
    assert re.search(rf"{re.escape(dep.name)}: replay: 100%\|[^|]*\| (\d+)/\1 ", err), err[-500:]
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out)]) == 0  # the same logs again
    err = capsys.readouterr().err
    assert "navigation (" not in err and re.search(r"replay: 100%.*copied", err), err[-500:]
    watched = tmp_path / "watched"
    assert main(["watch", str(REPO / "sample_logs"), "--out", str(watched), "--once", "--settle", "0"]) == 0
    assert f"{dep.name}: navigation (smoother)" in capsys.readouterr().err
    assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "quiet"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "navigation (" not in err and "replay:" not in err


def test_process_removes_what_a_killed_run_left_but_not_what_a_running_one_is_writing(tmp_path):
    """A killed `process` leaves its staging folder (the raw files decoded so far), scratch caches
    and temporary files in --out; `process` holds no lock, so the next one removes those an hour
    old and leaves newer ones, which may be a concurrent run's. Hidden files not named as ours
    are left, whatever their age."""
    import os
    import time as clock

    out = tmp_path / "out"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    [dep] = [p for p in out.iterdir() if (p / "report.json").is_file()]
    state = out / ".gliderlog"
    made = {}
    for age, tag in ((7200, "old"), (60, "new")):
        staging = state / f"staging-{tag}"
        (staging / "x.dbd.parquet.abc").parent.mkdir(parents=True)
        (staging / "x.dbd.parquet.abc").write_bytes(b"partial")
        (state / f"scratch-{tag}").mkdir()
        (state / "narrow").mkdir(exist_ok=True)
        tmps = [state / "narrow" / f".{tag}.parquet.tmp", temp_path_beside(dep / "navigation" / f"{tag}.parquet"),
                temp_path_beside(out / f"{tag}.json")]
        for t in tmps:
            t.write_bytes(b"cut short")
        made[tag] = [staging, state / f"scratch-{tag}", *tmps]
        stamp = clock.time() - age
        for p in [*made[tag], staging / "x.dbd.parquet.abc"]:
            os.utime(p, (stamp, stamp))
    # hidden files of other kinds in --out are someone else's, however old
    others = [out / ".notes.tmp", dep / ".draft.tmp", dep / "navigation" / ".trajectory.parquet.tmp"]
    for p in others:
        p.write_bytes(b"not ours")
        os.utime(p, (clock.time() - 7200,) * 2)
    before = (dep / "navigation" / "trajectory.parquet").read_bytes()
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    assert [p for p in made["old"] if p.exists()] == []
    assert all(p.exists() for p in made["new"])
    assert all(p.exists() for p in others)
    assert (dep / "navigation" / "trajectory.parquet").read_bytes() == before


def test_a_deployment_whose_every_log_is_rejected_says_so_in_one_note(tmp_path, capsys):
    """Logs copied without their cache: every one rejected, and under the deployment's line four
    notes on sensors never read (no valid GPS fix, no m_gps_mag_var, no m_speed, no m_heading). One
    note says what happened; the (empty) outputs are still written, by process and watch alike."""
    import shutil

    logs = tmp_path / "logs"
    logs.mkdir()
    for f in (REPO / "sample_logs" / "dbd").glob("*.dbd"):
        shutil.copy(f, logs)
    for name, args in (("p", ["process", str(logs), "--out", str(tmp_path / "p")]),
                       ("w", ["watch", str(logs), "--out", str(tmp_path / "w"), "--once", "--settle", "0"])):
        capsys.readouterr()
        assert main(args) == 1
        notes = [ln for ln in capsys.readouterr().out.splitlines() if "note:" in ln]
        assert len(notes) == 1 and "no flight record decoded (every log rejected" in notes[0], notes
        [dep] = [d for d in (tmp_path / name).iterdir() if d.is_dir() and not d.name.startswith(".")]
        assert (dep / "replay" / f"{dep.name}.mcap").is_file()


def test_ctrl_c_stops_process_with_one_line_and_leaves_what_finished_whole(tmp_path):
    """Ctrl-C (SIGINT to the terminal's process group: the command and its decode workers) printed
    a traceback from the command and one from every worker. One line now, status 130, and a run
    of the same command after it equals a run never stopped."""
    import signal
    import subprocess
    import sys
    import time

    logs = tmp_path / "logs"
    assert main(["simulate", "--out", str(logs), "--days", "1", "--format", "dbd", "--quiet"]) == 0
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "gliderlog", "process", str(logs), "--out", str(out), "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    first = proc.stderr.read(1)  # the ingest bar: past the imports, decoding
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)
    err = (first + proc.stderr.read()).decode()
    # 130, or the interpreter ending itself by the signal after the line (CPython does so where it
    # saw the KeyboardInterrupt leave code it ran): a shell's $? is 130 either way
    assert proc.wait(timeout=120) in (130, -signal.SIGINT), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "gliderlog process: stopped" in err
    assert main(["process", str(logs), "--out", str(out), "--quiet"]) == 0
    clean = tmp_path / "clean"
    assert main(["process", str(logs), "--out", str(clean), "--quiet"]) == 0
    for name in ("trajectory", "currents", "fixes"):
        [a] = out.glob(f"*/navigation/{name}.parquet")
        [b] = clean.glob(f"*/navigation/{name}.parquet")
        assert pq.read_table(a).equals(pq.read_table(b)), name


_INTERRUPT_AS_THE_POOL_STARTS = """
import os, signal, sys, time
import concurrent.futures.process as cfp
from gliderlog.cli import main

launch = cfp.ProcessPoolExecutor._launch_processes
fired = []

def launched(self):  # the workers forked (and ignoring Ctrl-C), the pool's manager thread not yet started
    launch(self)
    if not fired:
        fired.append(1)
        time.sleep(0.5)
        os.killpg(0, signal.SIGINT)  # the terminal's Ctrl-C, to this session's process group
        time.sleep(5)

cfp.ProcessPoolExecutor._launch_processes = launched
raise SystemExit(main(sys.argv[1:]))
"""


def test_ctrl_c_as_the_worker_pool_starts_still_stops(tmp_path):
    """Ctrl-C landing after the pool forked its workers (which ignore it) and before its manager
    thread ran: the command printed its line and then waited for ever on workers that never got
    their stop, and killed, left them orphaned. They are stopped with the command."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", _INTERRUPT_AS_THE_POOL_STARTS, "process", str(REPO / "sample_logs"),
                             "--out", str(out), "--workers", "2", "--quiet"],
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "gliderlog process: stopped" in err and "Traceback" not in err, err
    left = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True).stdout.split()
    for pid in left:
        os.kill(int(pid), signal.SIGKILL)
    assert not left, "workers left running"
