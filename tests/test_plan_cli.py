"""`gliderlog plan` end to end on real files: a processed deployment's currents and field files in,
GeoJSON, plan.json, a Slocum goto_list and MCAP out, each read back (issue 15)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gliderlog.cli import main
from gliderlog.plan.waypoints import read_goto_list

from .mcap_check import load

REPO = Path(__file__).resolve().parents[1]

BAND = """
[[component]]
kind = "band"
direction_deg = 90
speed_mps = -0.08
width_m = 1500

[[component]]
kind = "band"
direction_deg = 90
speed_mps = 0.12
width_m = 1500
north_m = 3500
"""


@pytest.fixture(scope="module")
def deployment(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("processed")
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    (dep,) = [p for p in out.iterdir() if (p / "navigation" / "currents.parquet").is_file()]
    return dep


@pytest.fixture(scope="module")
def deployment_plan(deployment, tmp_path_factory):
    cur = pd.read_parquet(deployment / "navigation" / "currents.parquet")
    lat, lon = float(cur["lat_uv"].iloc[-1]), float(cur["lon_uv"].iloc[-1])
    out = tmp_path_factory.mktemp("plan")
    start, end = (lat, lon), (lat - 0.12, lon + 0.05)  # 14 km south-south-east, with the current
    status = main(["plan", "--currents", str(deployment), "--from", f"{start[0]},{start[1]}", "--to", f"{end[0]},{end[1]}",
                   "--speed", "0.3", "--waypoints", "4", "--checkpoints", "2", "--uncertainty-m", "300", "--runs", "3",
                   "--out", str(out), "--quiet"])
    return status, out, start, end


def test_plan_from_deployment_currents_writes_every_output(deployment_plan):
    status, out, start, end = deployment_plan
    assert status == 0
    summary = json.loads((out / "plan.json").read_text())
    assert summary["feasible"] and summary["field"]["kind"] == "deployment currents" and summary["field"]["dives"] == 5  # sample_logs: 5 dives
    # the sample deployment's current runs south at ~0.12 m/s: going south-south-east is faster than still water
    assert summary["time_s"] < summary["distance_m"] / 0.3
    assert summary["time_s"] <= summary["straight_line"]["time_s"] * (1 + 1e-6)
    assert sum(leg["time_s"] for leg in summary["legs"]) == pytest.approx(summary["time_s"])
    assert sum(leg["distance_m"] for leg in summary["legs"]) == pytest.approx(summary["distance_m"])
    u = summary["uncertainty"]
    assert len(u["checkpoints"]) == 2 and set(u["modes"]) == {"blind", "replan", "replan_updated"}
    assert all(len(m["arrival_s"]) == 3 for m in u["modes"].values())


def test_plan_geojson_reads_back(deployment_plan):
    _, out, start, end = deployment_plan
    gj = json.loads((out / "plan.geojson").read_text())
    assert gj["type"] == "FeatureCollection"
    by_role = {}
    for f in gj["features"]:
        by_role.setdefault(f["properties"]["role"], []).append(f)
    (route,) = by_role["route"]
    coords = np.array(route["geometry"]["coordinates"])
    assert route["geometry"]["type"] == "LineString"
    assert coords[0] == pytest.approx([start[1], start[0]], abs=1e-6)  # RFC 7946: longitude first
    assert coords[-1] == pytest.approx([end[1], end[0]], abs=1e-6)
    assert len(by_role["waypoint"]) == 5 and len(by_role["checkpoints"]) == 2
    etas = [f["properties"]["eta_s"] for f in by_role["waypoint"]]
    assert np.all(np.diff(etas) > 0)


WAYPOINT_LINE = re.compile(r"^\s*(-?\d{3,5}\.\d{4})\s+(-?\d{3,4}\.\d{4})\s*(#.*)?$")


def test_plan_goto_list_is_what_a_slocum_reads(deployment_plan):
    _, out, start, end = deployment_plan
    text = (out / "goto_l10.ma").read_text()
    lines = text.splitlines()
    assert lines[0] == "behavior_name=goto_list"
    b_args = text[text.index("<start:b_arg>"):text.index("<end:b_arg>")]
    for arg in ("num_legs_to_run(nodim) -2", "start_when(enum) 0", "list_stop_when(enum) 7", "num_waypoints(nodim) 5",
                "list_when_wpt_dist(m) 100", "initial_wpt(enum) 0"):
        assert re.search(r"b_arg: " + re.escape(arg).replace(r"\ ", r"\s+") + r"(\s|$)", b_args), arg
    block = text[text.index("<start:waypoints>") + len("<start:waypoints>"):text.index("<end:waypoints>")]
    rows = [ln for ln in block.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert len(rows) == 5 and all(WAYPOINT_LINE.match(r) for r in rows), rows
    # longitude first, NMEA DDMM.MMMM: the last row is the destination
    lon_nmea, lat_nmea = (float(x) for x in WAYPOINT_LINE.match(rows[-1]).groups()[:2])
    deg = lambda x: np.sign(x) * (np.trunc(abs(x) / 100) + (abs(x) % 100) / 60)  # noqa: E731
    assert deg(lat_nmea) == pytest.approx(end[0], abs=2e-6) and deg(lon_nmea) == pytest.approx(end[1], abs=2e-6)
    parsed = read_goto_list(out / "goto_l10.ma")
    gj = json.loads((out / "plan.geojson").read_text())
    wp = np.array([f["geometry"]["coordinates"] for f in gj["features"] if f["properties"]["role"] == "waypoint"])
    assert parsed["b_args"]["num_waypoints(nodim)"] == len(parsed["lat_deg"]) == 5
    assert np.allclose(parsed["lon_deg"], wp[:, 0], atol=2e-6) and np.allclose(parsed["lat_deg"], wp[:, 1], atol=2e-6)


def test_plan_mcap_loads_in_rerun_with_route_over_current_arrows(deployment_plan, tmp_path):
    _, out, _, _ = deployment_plan
    archetypes, rows, times = load(out / "plan.mcap")
    for entity in ("/track/reconstructed", "/plan/waypoints", "/plan/checkpoints", "/currents/location"):
        assert "GeoPoints" in archetypes[entity], entity
    assert rows["/plan/waypoints"] == 5 and rows["/currents/location"] == 144
    t = times["/track/reconstructed"]
    summary = json.loads((out / "plan.json").read_text())
    assert (t[-1] - t[0]) / 1e9 == pytest.approx(summary["time_s"], abs=1e-3)  # the route at its planned times
    from gliderlog.replay.view import mcap_to_recording

    result = mcap_to_recording(out / "plan.mcap", save=tmp_path / "plan.rrd")
    assert {"/track/reconstructed", "/currents/arrows_geo"} <= set(result.entities)  # route and arrows on one map


def test_plan_field_file_head_tail_currents(tmp_path):
    field = tmp_path / "band.toml"
    field.write_text(BAND)
    out = tmp_path / "out"
    # 11 km east at 41 N, the field's origin at the start
    assert main(["plan", "--currents", str(field), "--from", "41.0,-70.0", "--to", "41.0,-69.869", "--speed", "0.35",
                 "--start", "2025-06-01T00:00", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "plan.json").read_text())
    assert s["start_utc"].startswith("2025-06-01T00:00")
    assert s["time_s"] < 0.9 * s["straight_line"]["time_s"] and s["saving_s"] > 3600


def test_plan_infeasible_is_exit_1_with_the_legs_said(tmp_path, capsys):
    field = tmp_path / "head.json"
    field.write_text(json.dumps({"kind": "uniform", "u_mps": -0.6}))
    out = tmp_path / "out"
    assert main(["plan", "--currents", str(field), "--from", "41.0,-70.0", "--to", "41.0,-69.9", "--speed", "0.3",
                 "--waypoints", "2", "--out", str(out)]) == 1
    assert "cannot make" in capsys.readouterr().err
    s = json.loads((out / "plan.json").read_text())  # valid JSON: no Infinity
    assert s["feasible"] is False and s["straight_line"]["time_s"] is None
    assert any(not leg["feasible"] for leg in s["legs"])
    assert all(leg["heading_deg"] is None for leg in s["legs"] if not leg["feasible"])  # it read 180
    # the GeoJSON too (it held Infinity and NaN, which strict parsers such as a browser's refuse)
    json.loads((out / "plan.geojson").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in plan.geojson"))
    # checkpoints asked for: none to plan around, said, the outputs still written (it was exit 2, nothing)
    out2 = tmp_path / "out2"
    assert main(["plan", "--currents", str(field), "--from", "41.0,-70.0", "--to", "41.0,-69.9", "--speed", "0.3",
                 "--waypoints", "2", "--checkpoints", "2", "--out", str(out2)]) == 1
    s = json.loads((out2 / "plan.json").read_text())
    assert "no checkpoints" in s["uncertainty"]["skipped"]
    assert sorted(p.name for p in out2.iterdir()) == ["goto_l10.ma", "plan.geojson", "plan.json", "plan.mcap"]


def test_the_readme_s_field_file_plans_as_written(tmp_path):
    """Copied from the README as it stood, the block was refused ('radius_m'): every kind with a value."""
    block = re.search(r"```toml\n(sigma_mps = 0.03.*?)```", (REPO / "README.md").read_text(), re.S).group(1)
    field = tmp_path / "field.toml"
    field.write_text(block)
    assert main(["plan", "--currents", str(field), "--from", "41,-70", "--to", "41.1,-70", "--speed", "0.3",
                 "--out", str(tmp_path / "o"), "--quiet"]) == 0


def test_plan_southern_and_western_positions_are_typed_as_written(tmp_path):
    """`--from -33.9,151.3` was argparse's 'expected one argument': a value starting with '-' and
    holding a comma reads as an option. Only `--from=-33.9,151.3` worked, and nothing said so."""
    field = tmp_path / "f.json"
    field.write_text('{"kind": "uniform"}')
    out = tmp_path / "o"
    assert main(["plan", "--currents", str(field), "--from", "-33.9,151.3", "--to", "-34.0,151.4", "--speed", "0.3",
                 "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "plan.json").read_text())
    assert s["from"] == [-33.9, 151.3] and s["to"] == [-34.0, 151.4]


def test_plan_geojson_lines_are_cut_at_the_antimeridian(tmp_path):
    """RFC 7946 3.1.9: a line from 179.99 to -179.99 deg is drawn round the globe by most maps."""
    field = tmp_path / "f.json"
    field.write_text('{"kind": "uniform"}')
    out = tmp_path / "o"
    assert main(["plan", "--currents", str(field), "--from", "-16.5,179.9", "--to", "-16.5,-179.9", "--speed", "0.3",
                 "--out", str(out), "--quiet"]) == 0
    lines = [f["geometry"] for f in json.loads((out / "plan.geojson").read_text())["features"]
             if f["geometry"]["type"] != "Point"]
    assert lines and all(g["type"] == "MultiLineString" for g in lines)
    for g in lines:
        west, east = g["coordinates"]
        assert west[0][0] == 179.9 and west[-1][0] == 180.0 and east[0][0] == -180.0 and east[-1][0] == -179.9
        assert west[-1][1] == east[0][1] == pytest.approx(-16.5, abs=1e-3)
        for part in g["coordinates"]:
            assert max(abs(b[0] - a[0]) for a, b in zip(part, part[1:])) < 1.0


def test_plan_too_long_for_its_flat_map_is_refused_and_an_earlier_plan_kept(tmp_path, capsys):
    """The route is planned in the tangent plane at its start: 1,113 km along the equator came out
    0.5 % short, a destination 40 deg away 5.9 km off, an antipodal one at 0 km; and a start the
    MCAP could not hold (1969) failed after half the outputs were written."""
    field = tmp_path / "f.json"
    field.write_text('{"kind": "uniform"}')
    out = tmp_path / "o"
    assert main(["plan", "--currents", str(field), "--from", "0,0", "--to", "0,1", "--speed", "0.3", "--out", str(out),
                 "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for to, start in (("0,10", "2025-01-01T00:00"), ("0,180", "2025-01-01T00:00"), ("0,1", "1969-12-31T00:00")):
        capsys.readouterr()
        assert main(["plan", "--currents", str(field), "--from", "0,0", "--to", to, "--speed", "0.3", "--start", start,
                     "--out", str(out)]) == 2, to
        assert "too far for one plan" in capsys.readouterr().err or start.startswith("1969")
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # a short route far from a field file's own origin errs a share of its length, but metres: planned
    far = tmp_path / "far.json"
    far.write_text('{"kind": "uniform", "u_mps": 0.05, "origin": {"lat": 36.0, "lon": -122.0}}')
    assert main(["plan", "--currents", str(far), "--from", "40.0,-122.0", "--to", "40.05,-122.0", "--speed", "0.3",
                 "--out", str(tmp_path / "far"), "--quiet"]) == 0
    # and the heading to steer is from the true north where the glider is, not the plane's (6.8 deg
    # off 840 km from the origin)
    far.write_text('{"kind": "uniform", "origin": {"lat": 41.0, "lon": -70.0}}')
    assert main(["plan", "--currents", str(far), "--from", "41.0,-60.0", "--to", "41.03,-59.97", "--speed", "0.3",
                 "--waypoints", "0", "--out", str(tmp_path / "far2"), "--quiet"]) == 0
    from pymap3d.vincenty import vdist

    s = json.loads((tmp_path / "far2" / "plan.json").read_text())
    assert abs(s["legs"][0]["heading_deg"] - float(vdist(*s["from"], *s["to"])[1])) < 0.5


@pytest.mark.parametrize("text, named", [
    ("[1, 2]", "expected a table"),  # AttributeError, exit 5
    ('{"kind": "gyre", "radius_m": 0, "speed_mps": 0.1}', "radius_m = 0: must be above 0"),  # ZeroDivisionError
    ('{"kind": "tidal", "period_s": 0, "u_amp_mps": 0.1}', "period_s = 0: must be above 0"),
    ('{"kind": "uniform", "origin": {"lat": 95, "lon": 0}}', "latitude beyond"),  # planned 7.1 km for 11.1
    ('{"kind": "uniform", "sigma_mps": -1}', "sigma_mps = -1"),  # a negative time sigma
    ('{"kind": "uniform", "u_mps": NaN}', "u_mps = nan: not a finite number"),  # "cannot make it", exit 1
    ('{"kind": "gyre"}', "component 1 (gyre) lacks radius_m, speed_mps"),  # a bare KeyError: 'radius_m'
])
def test_a_field_file_that_cannot_be_a_current_is_a_usage_error_naming_why(tmp_path, capsys, text, named):
    field = tmp_path / "f.json"
    field.write_text(text)
    assert main(["plan", "--currents", str(field), "--from", "41,-70", "--to", "41.1,-70", "--speed", "0.3",
                 "--out", str(tmp_path / "o")]) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args", [["--from", "91,0"], ["--from", "north"], ["--speed", "0"]])
def test_plan_bad_arguments_are_usage_errors(tmp_path, args, capsys):
    field = tmp_path / "f.json"
    field.write_text('{"kind": "uniform"}')
    base = {"--currents": str(field), "--from": "41,-70", "--to": "41.1,-70", "--speed": "0.3", "--out": str(tmp_path / "o")}
    base.update(dict(zip(args[::2], args[1::2])))
    assert main(["plan", *[x for kv in base.items() for x in kv]]) == 2
    assert "gliderlog plan:" in capsys.readouterr().err
