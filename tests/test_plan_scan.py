"""Area-scan planning: every chapter-5 method covers every point within the threshold, and the
comparison with a lawnmower and a TSP tour holds on random and clustered sets (issue 15)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gliderlog.cli import main
from gliderlog.plan.scan import METHODS, point_route_distance, scale_m, scan_route
from gliderlog.plan.waypoints import read_goto_list

from .mcap_check import load


def _sets():
    rng = np.random.default_rng(7)
    rand = rng.uniform(0, 30e3, (80, 2))
    centres = rng.uniform(4e3, 26e3, (4, 2))
    clus = np.vstack([c + rng.normal(0, 1200, (20, 2)) for c in centres])
    return {"random": rand, "clustered": clus}


@pytest.mark.parametrize("name", ["random", "clustered"])
@pytest.mark.parametrize("fraction", [0.1, 0.2])
@pytest.mark.parametrize("method", METHODS)
def test_every_method_passes_within_the_threshold_of_every_point(name, fraction, method):
    p = _sets()[name]
    d = fraction * scale_m(p)
    r = scan_route(p, d, method)
    assert np.all(point_route_distance(p, r.route_m) <= d * (1 + 1e-9))
    assert r.max_distance_m <= d * (1 + 1e-9)
    lawn = scan_route(p, d, "lawnmower")
    assert lawn.max_distance_m <= d * (1 + 1e-9)
    # a partition fitted to the points is never much longer than sweeping the whole box
    assert r.length_m < 1.3 * lawn.length_m


def test_clustered_points_beat_the_lawnmower_and_the_tsp_tour():
    p = _sets()["clustered"]
    d = 0.1 * scale_m(p)
    lawn, tsp = scan_route(p, d, "lawnmower"), scan_route(p, d, "tsp")
    assert tsp.max_distance_m == pytest.approx(0.0, abs=1e-6)  # the tour visits every point
    best = min(scan_route(p, d, m).length_m for m in METHODS)
    assert best < lawn.length_m and best < tsp.length_m


def test_distance_to_route_is_to_segments_not_vertices():
    route = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    pts = np.array([[5.0, 3.0], [12.0, 5.0], [-4.0, -3.0]])
    assert point_route_distance(pts, route) == pytest.approx([3.0, 2.0, 5.0])


def test_scan_plan_cli_writes_the_outputs(tmp_path):
    rng = np.random.default_rng(2)
    lat, lon = 36.7 + rng.uniform(0, 0.25, 40), -122.2 + rng.uniform(0, 0.3, 40)
    csv = tmp_path / "stations.csv"
    csv.write_text("Name,Latitude,Longitude\n" + "".join(f"s{i},{a},{b}\n" for i, (a, b) in enumerate(zip(lat, lon))))
    out = tmp_path / "scan"
    assert main(["scan-plan", str(csv), "--threshold", "0.2", "--method", "between-furthest", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "plan.json").read_text())
    assert s["points"] == 40 and s["max_distance_m"] <= s["threshold_m"] * (1 + 1e-9)
    assert s["threshold_m"] == pytest.approx(0.2 * s["scale_m"])
    assert set(s["comparison"]) == set(METHODS) | {"lawnmower"}
    gj = json.loads((out / "plan.geojson").read_text())
    pois = [f for f in gj["features"] if f["properties"]["role"] == "points_of_interest"]
    assert len(pois) == 40 and max(f["properties"]["distance_m"] for f in pois) == pytest.approx(s["max_distance_m"])
    wl = read_goto_list(out / "goto_l10.ma")
    assert wl["b_args"]["num_waypoints(nodim)"] == s["waypoints"] == len(wl["lat_deg"])
    archetypes, rows, _ = load(out / "plan.mcap")
    assert rows["/plan/points_of_interest"] == 40 and "GeoPoints" in archetypes["/track/reconstructed"]


def test_scan_plan_rejects_a_csv_without_positions(tmp_path, capsys):
    csv = tmp_path / "bad.csv"
    csv.write_text("x,y\n1,2\n")
    assert main(["scan-plan", str(csv), "--out", str(tmp_path / "o")]) == 2
    assert "lat and a lon column" in capsys.readouterr().err


def test_stations_left_out_are_named_and_the_exit_is_1(tmp_path, capsys):
    """An NMEA-style position, text and an empty row were dropped with exit 0 and nothing said (only
    plan.json's count): a survey station missed without notice."""
    csv = tmp_path / "stations.csv"
    csv.write_text("\nlat,lon\n41.0,-70.0\n\n41.05,-70.1\n4100.5,-7010.2\nabc,def\n,\n  \n41.1,-70.05\n")
    out = tmp_path / "o"
    assert main(["scan-plan", str(csv), "--threshold-m", "500", "--out", str(out), "--quiet"]) == 1
    assert "3 row(s) without a position in decimal degrees left out of the route (lines 6, 7, 8)" in capsys.readouterr().err
    s = json.loads((out / "plan.json").read_text())
    assert s["points"] == 3 and s["skipped_lines"] == [6, 7, 8]  # blank lines are no stations, and are counted


def test_a_threshold_far_below_the_survey_s_size_is_refused(tmp_path, capsys):
    """0.001 m over a survey of kilometres: the lawnmower comparison tried to allocate 71 GiB."""
    csv = tmp_path / "stations.csv"
    csv.write_text("lat,lon\n41.0,-70.0\n41.1,-70.2\n41.05,-70.1\n")
    assert main(["scan-plan", str(csv), "--threshold-m", "0.001", "--out", str(tmp_path / "o")]) == 2
    assert "would make thousands of scan lines" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_survey_across_the_antimeridian_is_planned_in_its_own_plane(tmp_path):
    """Stations either side of 180 deg: the plane is centred among them (their longitudes'
    plain mean, 0 deg, put it on the other side of the Earth); the route is the one the same
    stations get at any other longitude."""
    rng = np.random.default_rng(2)
    lat, east = 36.7 + rng.uniform(0, 0.25, 40), rng.uniform(0, 0.3, 40)
    plans = {}
    for where, lon0 in (("pacific", 179.85), ("atlantic", -30.0)):
        lon = (lon0 + east + 180.0) % 360.0 - 180.0
        csv = tmp_path / f"{where}.csv"
        csv.write_text("Name,Latitude,Longitude\n" + "".join(f"s{i},{a},{b}\n" for i, (a, b) in enumerate(zip(lat, lon))))
        assert main(["scan-plan", str(csv), "--threshold", "0.2", "--out", str(tmp_path / where), "--quiet"]) == 0
        plans[where] = json.loads((tmp_path / where / "plan.json").read_text())
    assert plans["pacific"]["scale_m"] == pytest.approx(plans["atlantic"]["scale_m"], rel=1e-3)
    assert plans["pacific"]["max_distance_m"] <= plans["pacific"]["threshold_m"] * (1 + 1e-9)
    wl = read_goto_list(tmp_path / "pacific" / "goto_l10.ma")
    assert np.all(np.abs(np.asarray(wl["lon_deg"])) > 179.0)  # the waypoints are where the stations are
