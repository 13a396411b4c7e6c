"""`gliderlog evaluate`: leave-surfacing-out scoring of the navigation methods, and truth on a
simulated mission.

One small simulated mission (2 days, ~14 surfacings, with the simulator's stale first fixes,
outliers and bad-status fixes) is written and evaluated once per module; the real usf-sam
deployment (../shared/dev_deployments, or GLIDERLOG_DEV_DEPLOYMENTS) when it is there.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

from gliderlog.cli import main
from gliderlog.evaluate.truth import horizontal_error_m, read_truth, truth_positions
from gliderlog.evaluate.withhold import deny, errors_at, metrics, plan, sigma_at
from gliderlog.nav.inputs import flight_records
from gliderlog.nav.navigate import NavParams, navigate
from gliderlog.simulate.files import simulate_to_folder

REPO = Path(__file__).resolve().parents[1]
DEV_DEPLOYMENTS = Path(os.environ.get("GLIDERLOG_DEV_DEPLOYMENTS", REPO.parent / "shared" / "dev_deployments"))
DAYS, SEED, EVERY = 2.0, 5, 3


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """(simulated mission folder, evaluate's --out, exit status, evaluation.json)."""
    folder = tmp_path_factory.mktemp("sim")
    simulate_to_folder(folder, days=DAYS, seed=SEED)
    out = tmp_path_factory.mktemp("sim_eval")
    status = main(["evaluate", str(folder), "--every", str(EVERY), "--methods", "linear,surface",
                   "--min-surfacings", "4", "--out", str(out), "--quiet"])
    return folder, out, status, json.loads((out / "evaluation.json").read_text())


@pytest.fixture(scope="module")
def full_run(sim):
    """The simulated deployment's records, full linear run and its withholding plan."""
    _, out, _, report = sim
    [dep] = report["deployments"]
    records, _ = flight_records(Path(dep["folder"]) / "raw")
    result = navigate(records, NavParams(method="linear"))
    return records, result, plan(records, result.fixes, result.phases, EVERY)


def test_evaluation_json_has_every_figure(sim):
    _, out, status, report = sim
    assert status == 0
    assert report["every"] == EVERY and report["rotations"] == [0, 1, 2]
    assert report["methods"] == ["linear", "surface"]
    assert report["parameters"]["surface"]["method"] == "surface"
    assert report["parameters"]["linear"]["fit_window_s"] == NavParams().fit_window_s
    [dep] = report["deployments"]
    assert dep["truth"] is not None and dep["eligible_surfacings"] >= 10
    assert len(dep["rotations"]) == EVERY
    for m in ("linear", "surface"):
        w = dep["methods"][m]["withheld"]
        assert w["n"] == dep["scored_fixes"] > 20 and w["unpositioned"] == 0
        assert 0 < w["median_m"] <= w["p95_m"] and w["median_m"] < w["rms_m"]
        assert w["within_1sigma"] is None  # neither method gives pos_err_m
        assert sum(r["methods"][m]["n"] for r in dep["rotations"]) == w["n"]
        t = dep["methods"][m]["truth"]
        assert t["records"] > 10000 and t["dives"] >= 10
        assert 0 < t["track_rms_m"] < t["track_p95_m"] and 0 < t["current_rms_cmps"] < 10
        # one deployment: the total is its figures
        assert report["total"]["methods"][m]["withheld"] == w
        assert report["total"]["methods"][m]["truth"] == t


def test_rotations_cover_every_eligible_surfacing_exactly_once(sim, full_run):
    _, _, _, report = sim
    _, result, _ = full_run
    [dep] = report["deployments"]
    withheld = [s for r in dep["rotations"] for s in r["surfacings"]]
    fixes = result.fixes
    with_valid = sorted(set(fixes.surfacing[fixes.valid & (fixes.surfacing >= 0)].tolist()))
    assert sorted(withheld) == with_valid and len(withheld) == len(set(withheld))
    assert dep["eligible_surfacings"] == len(with_valid)
    # rotation r holds every K-th one, from the r-th
    for r in dep["rotations"]:
        assert r["surfacings"] == with_valid[r["rotation"]:: EVERY]


def test_withheld_fixes_are_absent_from_the_denied_run(full_run):
    records, result, p = full_run
    for r in range(EVERY):
        rows = p.withheld(r)
        denied = navigate(deny(records, p.record[rows]), NavParams(method="linear"))
        full_times = result.fixes.time.to_numpy()
        assert not np.isin(full_times[rows], denied.fixes.time.to_numpy()).any()
        assert len(denied.fixes) == len(result.fixes) - len(rows)
        # the fixes kept are the same fixes
        kept = np.setdiff1d(np.arange(len(result.fixes)), rows)
        assert (denied.fixes.time.to_numpy() == full_times[kept]).all()


def test_scoring_the_full_run_at_the_same_fixes_gives_smaller_errors(sim):
    """A method that was given the fixes stays closer to them than one that was denied them."""
    _, _, _, report = sim
    [dep] = report["deployments"]
    for m in ("linear", "surface"):
        denied, full = dep["methods"][m]["withheld"], dep["methods"][m]["full_run"]
        assert full["n"] == denied["n"]
        assert full["rms_m"] < 0.5 * denied["rms_m"] and full["median_m"] < 0.5 * denied["median_m"]


def test_the_first_valid_fix_of_a_surfacing_is_not_scored(sim, full_run):
    records, _, p = full_run
    usable = p.valid & (p.surfacing >= 0)
    first = []
    for s in p.eligible:
        rows = np.flatnonzero(usable & (p.surfacing == s))
        assert not p.scored[rows[0]]
        assert p.scored[rows[1:]].all()
        first.append(rows[0])
    assert not p.scored[~usable].any()  # rejected fixes are no truth
    assert p.scored.sum() == usable.sum() - len(p.eligible)
    # why: a stale first fix (100-500 m off, status 0) that QC lets through would be scored as
    # truth; on this mission one first valid fix is 169 m off, while every scored fix is within metres
    truth = read_truth(sim[0])
    lat_t, lon_t = truth_positions(truth.positions, records.time_s[p.record])
    err = horizontal_error_m(p.lat, p.lon, lat_t, lon_t)
    assert err[first].max() > 100 > 3 * err[p.scored].max()


def test_truth_figures_are_those_of_benchmarks_accuracy(sim):
    """The simulated mission from its files, through ingest, scores as benchmarks/accuracy.py scores
    the same mission in memory."""
    spec = importlib.util.spec_from_file_location("bench_accuracy", REPO / "benchmarks" / "accuracy.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    figs = bench.one_seed(DAYS, SEED)
    _, _, _, report = sim
    [dep] = report["deployments"]
    for m in ("linear", "surface"):
        pos, cur = figs[m]["pos"], figs[m]["cur"]
        t = dep["methods"][m]["truth"]
        assert t["records"] == np.isfinite(pos).sum() and t["dives"] == len(cur)
        assert t["track_rms_m"] == pytest.approx(np.sqrt(np.nanmean(pos ** 2)), rel=1e-6)
        assert t["track_p95_m"] == pytest.approx(np.nanpercentile(pos, 95), rel=1e-6)
        assert t["current_rms_cmps"] == pytest.approx(100 * np.sqrt(np.mean(cur ** 2)), rel=1e-6)


def test_an_ingested_deployment_folder_evaluates_as_its_logs(sim, tmp_path, monkeypatch):
    """INPUT may be the deployment folder evaluate (or ingest/process) wrote: the same figures, truth
    found through its report.json; without --out, evaluation.json goes to the current folder."""
    _, out, _, report = sim
    [dep] = report["deployments"]
    monkeypatch.chdir(tmp_path)
    assert main(["evaluate", dep["folder"], "--every", str(EVERY), "--methods", "linear,surface",
                 "--min-surfacings", "4", "--quiet"]) == 0
    again = json.loads((tmp_path / "evaluation.json").read_text())
    assert again["deployments"][0]["methods"] == dep["methods"]


def test_a_deployment_ingested_from_relative_paths_finds_its_truth_from_any_folder(tmp_path, monkeypatch):
    """report.json named its logs as typed (`sim/dbd/...`, relative to where `process` ran), so
    evaluate found the simulator's truth only when run from that same folder."""
    monkeypatch.chdir(tmp_path)
    simulate_to_folder(tmp_path / "sim", days=1.0, seed=SEED)
    assert main(["process", "sim", "--out", "out", "--quiet"]) == 0
    [dep] = [d for d in (tmp_path / "out").iterdir() if d.is_dir() and not d.name.startswith(".")]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["evaluate", str(dep), "--every", "2", "--methods", "linear", "--min-surfacings", "4", "--quiet"]) == 0
    [entry] = json.loads((elsewhere / "evaluation.json").read_text())["deployments"]
    assert entry["truth"] == str((tmp_path / "sim").resolve()) and "truth" in entry["methods"]["linear"]


def test_a_deployment_named_twice_is_scored_once_and_every_beyond_its_surfacings_is_capped(sim, tmp_path, capsys):
    """The same deployment given as itself and in its --out was pooled twice (twice its fixes in
    the total); --every above its surfacings ran rotations that withheld nothing."""
    _, out, _, report = sim
    [dep] = report["deployments"]
    n = dep["eligible_surfacings"]
    assert main(["evaluate", dep["folder"], str(Path(dep["folder"]).parent), "--every", str(n + 5), "--methods", "linear",
                 "--min-surfacings", "4", "--out", str(tmp_path)]) == 0
    again = json.loads((tmp_path / "evaluation.json").read_text())
    [entry] = again["deployments"]
    assert entry["every"] == n and len(entry["rotations"]) == n
    assert all(r["withheld_fixes"] > 0 for r in entry["rotations"])
    assert f"{n} rotations, each withholding one" in capsys.readouterr().out


def test_a_deployment_of_one_surfacing_with_fixes_is_skipped_not_scored(tmp_path):
    """Leave-one-out needs two surfacings with a valid fix: with one (and --min-surfacings 1) the
    cap on --every made one rotation and failed as an internal error (exit 5); before it, rotation 0
    withheld every fix and the others none, and its empty rows counted in the total."""
    main(["simulate", "--out", str(tmp_path / "sim"), "--days", "0.05", "--format", "dba", "--quiet"])
    [dba] = (tmp_path / "sim" / "dba").glob("*.dba")
    lines = dba.read_text().split("\n")
    head = int(next(line for line in lines if line.startswith("num_ascii_tags:")).split()[1])  # the names' line
    names = lines[head].split()
    lat, lon, depth = (names.index(n) for n in ("m_gps_lat", "m_gps_lon", "m_depth"))
    out, dove = lines[:head + 3], False
    for line in lines[head + 3:]:
        v = line.split()
        if v:
            dove |= v[depth] != "NaN" and float(v[depth]) > 5
            if dove:  # the GPS kept only before the first dive
                v[lat] = v[lon] = "NaN"
            line = " ".join(v)
        out.append(line)
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / dba.name).write_text("\n".join(out))
    assert main(["evaluate", str(logs), "--every", "4", "--methods", "linear", "--min-surfacings", "1",
                 "--out", str(tmp_path / "ev"), "--quiet"]) == 0
    report = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    [entry] = report["deployments"]
    assert entry["eligible_surfacings"] == 1 and entry["skipped"] == "1 surfacing with a valid fix, fewer than 2"
    assert report["total"]["deployments"] == []


def test_too_few_surfacings_is_skipped_not_scored(sim, tmp_path):
    _, out, _, report = sim
    [dep] = report["deployments"]
    assert main(["evaluate", dep["folder"], "--every", "4", "--methods", "linear", "--min-surfacings", "1000",
                 "--out", str(tmp_path), "--quiet"]) == 0
    again = json.loads((tmp_path / "evaluation.json").read_text())
    assert "surfacings with a valid fix, fewer than 1000" in again["deployments"][0]["skipped"]
    assert again["total"]["deployments"] == []


def test_unknown_method_is_a_usage_error_naming_the_known_ones(sim, tmp_path, capsys):
    folder = sim[0]
    assert main(["evaluate", str(folder), "--methods", "linear,kalman", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "kalman" in err and "linear" in err and "surface" in err
    assert not (tmp_path / "evaluation.json").exists()
    assert main(["evaluate", str(folder), "--every", "1", "--out", str(tmp_path)]) == 2
    assert main(["evaluate", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_within_sigma_shares_from_a_pos_err_m_column(full_run):
    """A method that writes `pos_err_m` in its trajectory gets the within-1/2-sigma shares: here a
    trajectory given a column of exactly half, then twice, the errors it makes."""
    records, result, p = full_run
    sc = np.flatnonzero(p.scored)
    traj = result.trajectory.copy()
    offset = traj.copy()
    offset["lat"] = offset["lat"] + 0.001  # ~111 m north everywhere
    err = errors_at(offset, p.nav_record[sc], p.lat[sc], p.lon[sc])
    assert sigma_at(offset, p.nav_record[sc]) is None
    traj_sigma = offset.assign(pos_err_m=np.nan)
    half = np.full(len(traj_sigma), np.nan)
    half[p.nav_record[sc]] = err * 0.6
    traj_sigma["pos_err_m"] = half
    got = metrics(err, sigma_at(traj_sigma, p.nav_record[sc]))
    assert got["n_sigma"] == len(sc) and got["within_1sigma"] == 0.0 and got["within_2sigma"] == 1.0


@pytest.fixture(scope="module")
def usf_sam():
    folder = DEV_DEPLOYMENTS / "usf-sam-20190909"
    if not (folder / "PROVENANCE.md").is_file():
        pytest.skip(f"real usf-sam deployment not found at {folder}")
    return folder


def test_real_usf_sam(usf_sam, tmp_path):
    """usf-sam, 9-11 Sep 2019 (decimated .sbd/.tbd, 2-4 fixes per surfacing): 19 surfacings of
    1.5-33 minutes, all with a valid fix; the fix its .sbd logs about 10 minutes into each descent
    (at 13-17 m, on a record without depth) is a late fix of the surfacing before, not a surfacing
    of its own (which had made 34, 15 of them one record long and gone when denied their fix).
    So every denied run finds every surfacing; 36 fixes are scorable (measured when this test was
    written), and a method errs by a few hundred metres at withheld fixes (linear 500 m RMS)."""
    status = main(["evaluate", str(usf_sam), "--every", "4", "--methods", "linear,surface", "--out", str(tmp_path),
                   "--quiet"])
    assert status == 0
    report = json.loads((tmp_path / "evaluation.json").read_text())
    [dep] = report["deployments"]
    assert dep["surfacings"] == dep["eligible_surfacings"] == 19 and dep["scored_fixes"] == 36
    assert not dep["warnings"]
    for rot in dep["rotations"]:
        for m in ("linear", "surface"):
            assert rot["methods"][m]["fixes_in_run"] == dep["fixes"] - rot["withheld_fixes"]
            assert rot["methods"][m]["surfacings_detected"] == 19
    for m in ("linear", "surface"):
        w = dep["methods"][m]["withheld"]
        assert w["n"] == 36 and 50 < w["rms_m"] < 2000
        assert dep["methods"][m]["full_run"]["rms_m"] < w["rms_m"]
        assert "truth" not in dep["methods"][m]


def test_a_glider_carried_during_a_gap_in_its_records_is_not_explained_by_a_current(real_logs, tmp_path):
    """amadeus (real_logs) sits 31.7 h in one surfacing whose records stop meanwhile, and is carried
    66 km by boat. With that surfacing's fixes withheld (every 2nd), the smoother carried the drift
    from before the gap across it, bent the gap's path by 26 km and put the rest down to a 5 m/s
    current through the next six dives (withheld-fix RMS 11,936 m, 7.3x linear's). A gap is now
    the straight line between its ends, its drift tied to nothing either side: 1,190 m, below
    linear's 1,643, and a current of 6 cm/s."""
    logs = sorted((real_logs / "smerckel__dbdreader").glob("amadeus-*"))
    out = tmp_path / "ev"
    assert main(["evaluate", *map(str, logs), "--every", "2", "--min-surfacings", "3",
                 "--methods", "linear,smoother", "--out", str(out), "--quiet"]) == 0
    [dep] = json.loads((out / "evaluation.json").read_text())["deployments"]
    w = {m: dep["methods"][m]["withheld"] for m in ("linear", "smoother")}
    assert w["smoother"]["n"] == w["linear"]["n"] > 100
    assert w["smoother"]["rms_m"] <= w["linear"]["rms_m"] and w["smoother"]["p95_m"] <= w["linear"]["p95_m"]


def test_the_note_on_denied_runs_counts_rotations_and_method_runs_apart():
    """usf-bass: one rotation lost a surfacing for each of its 3 methods; the note said '3 denied
    run(s)' where the README says one rotation."""
    from gliderlog.evaluate.table import render

    warnings = [f"rotation 2, {m}: 18 of 19 surfacings detected without the withheld fixes"
                for m in ("linear", "surface", "smoother")]
    report = {"methods": ["linear"], "every": 4, "total": {"deployments": [], "methods": {}},
              "deployments": [{"deployment": "d", "warnings": warnings, "skipped": "for the test"}]}
    assert "note d: in 1 rotation(s), 3 method run(s) found fewer surfacings" in render(report)
