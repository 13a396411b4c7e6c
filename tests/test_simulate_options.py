"""The simulator's issue-11 options, for dive detection without the glider's own state: x_dr_state
left out, the depth sensor reading deep at the surface, short surfacings, fixes logged seconds into
a descent. Each option changes only what it names: the rest is the default mission of that seed."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.simulate.mission import FLIGHT_SENSORS, simulate_mission

DAYS, SEED = 0.6, 3


def frame(m) -> pd.DataFrame:
    df = pd.concat([pd.DataFrame(s.flight.columns) for s in m.segments], ignore_index=True)
    for key in ("underwater", "dive"):
        df[key] = m.aux[key].to_numpy()
    return df


@pytest.fixture(scope="module")
def default():
    return simulate_mission(DAYS, SEED)


def test_no_x_dr_state_drops_only_that_sensor(default):
    m = simulate_mission(DAYS, SEED, log_x_dr_state=False)
    for a, b in zip(default.segments, m.segments):
        assert [s.name for s in b.flight.sensors] == [s.name for s in FLIGHT_SENSORS if s.name != "x_dr_state"]
        for name, col in b.flight.columns.items():
            np.testing.assert_array_equal(col, a.flight.columns[name], err_msg=name)
    pd.testing.assert_frame_equal(m.truth, default.truth)


def test_surface_depth_offset(default):
    m = simulate_mission(DAYS, SEED, surface_depth_offset_m=3.0)
    fa, fb = frame(default), frame(m)
    under = fb["underwater"].to_numpy()
    np.testing.assert_array_equal(fb["m_depth"][under], fa["m_depth"][under])
    extra = (fb["m_depth"] - fa["m_depth"])[~under].to_numpy()
    assert extra.min() >= -1e-6 and extra.max() <= 3.0 + 1e-6
    # some surface records read near the truth, others 2-3 m deep (issue 11's real glider)
    assert np.mean(extra < 0.3) > 0.05 and np.mean(extra > 2.0) > 0.2
    pd.testing.assert_frame_equal(m.truth, default.truth)


def test_short_surfacings_still_have_fixes():
    m = simulate_mission(DAYS, SEED, surface_minutes=(1.0, 1.0), gps_interval_s=10.0)
    f = frame(m)
    under = f["underwater"].to_numpy()
    t = f["m_present_time"].to_numpy()
    good = (f["m_gps_status"] == 0).to_numpy() & f["m_gps_lat"].notna().to_numpy()
    starts = np.flatnonzero(~under[1:] & under[:-1]) + 1
    counts = []
    for s in starts:
        rest = np.flatnonzero(under[s:])
        e = s + int(rest[0]) if len(rest) else len(f)
        assert (t[e - 1] - t[s]) < 70.0
        counts.append(good[s:e].sum())
    assert min(counts) >= 1 and np.mean(counts) >= 2  # (an odd fix is an outlier or bad status)


def test_descent_fixes(default):
    m = simulate_mission(DAYS, SEED, p_descent_fix=1.0)
    f = frame(m)
    # the first dive flies the same (later ones steer from a DR restarted at the fix)
    first = (m.aux["dive"] <= 0).to_numpy() & (m.aux["segment"] == 0).to_numpy()
    pd.testing.assert_frame_equal(m.truth[first], default.truth[first])
    under = f["underwater"].to_numpy()
    fix = f["m_gps_lat"].notna().to_numpy() & (f["m_gps_status"] == 0).to_numpy()
    t = f["m_present_time"].to_numpy()
    starts = np.flatnonzero(under[1:] & ~under[:-1]) + 1
    assert len(starts) >= 3
    for a in starts:
        k = np.flatnonzero(fix[a:a + 10] & under[a:a + 10])
        assert len(k) == 1
        i = a + int(k[0])
        assert 0 < t[i] - t[a - 1] <= 12.0 + 4.5 and f["x_dr_state"][i] == 1 and f["m_depth"][i] < 1.5
        # the firmware restarts its DR at the fix
        assert f["m_x_lmc"][i] == f["m_gps_x_lmc"][i] and f["m_y_lmc"][i] == f["m_gps_y_lmc"][i]


def test_cli_flags(tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", "--out", str(out), "--days", "0.3", "--seed", "2", "--quiet", "--no-x-dr-state",
                 "--surface-depth-offset", "2.5", "--surface-minutes", "1,5", "--descent-fixes", "0.5",
                 "--gps-interval", "15"]) == 0
    p = json.loads(pq.read_schema(out / "truth.parquet").metadata[b"gliderlog.sim_params"])
    assert p["log_x_dr_state"] is False and p["surface_depth_offset_m"] == 2.5
    assert p["surface_minutes"] == [1.0, 5.0] and p["p_descent_fix"] == 0.5 and p["gps_interval_s"] == 15.0
    [flight_list] = [t for t in (c.read_text() for c in (out / "cache").glob("*.cac")) if " m_depth " in t]
    assert " x_dr_state " not in flight_list


def test_simulating_into_a_folder_holding_a_mission_is_refused(tmp_path, capsys):
    """A second mission into the same folder kept the first's logs beside the second's truth (26
    .dbd files for 14 written, the .dba of the first whole): evaluate then scored the mix against
    one truth, 1.6 km RMS for 0.46 km."""
    out = tmp_path / "sim"
    assert main(["simulate", "--out", str(out), "--days", "0.2", "--seed", "1", "--quiet"]) == 0
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main(["simulate", "--out", str(out), "--days", "0.2", "--seed", "7", "--quiet"]) == 2
    assert "already holds a simulated mission" in capsys.readouterr().err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    (tmp_path / "afile").write_text("x")
    assert main(["simulate", "--out", str(tmp_path / "afile"), "--days", "0.2", "--quiet"]) == 2
    assert main(["simulate", "--out", str(tmp_path / "new"), "--days", "0.2", "--format", ",", "--quiet"]) == 2
    assert not (tmp_path / "new").exists()


def test_two_missions_for_one_inbox_are_told_apart_by_their_glider(tmp_path):
    """Every simulated mission was sim_unit_01 starting 2025-05-01: two in one inbox shared their
    segment names, and process read 18 files of one and 14 of the other (26 rejected as clashes)."""
    for name, start in (("unit_101", "2025-05-01T00:00"), ("unit_102", "2025-05-01T00:00")):
        assert main(["simulate", "--out", str(tmp_path / "inbox" / name), "--days", "0.3", "--glider", name,
                     "--start", start, "--quiet"]) == 0
    out = tmp_path / "out"
    assert main(["process", str(tmp_path / "inbox"), "--out", str(out), "--quiet"]) == 0
    deployments = sorted(d.name.split("-")[0] for d in out.iterdir() if d.is_dir() and not d.name.startswith("."))
    assert deployments == ["unit_101", "unit_102"]
    with pytest.raises(SystemExit) as exc:  # a name that would not parse back out of a segment name
        main(["simulate", "--out", str(tmp_path / "x"), "--glider", "a-b", "--quiet"])
    assert exc.value.code == 2
