"""`gliderlog view`: a replay MCAP becomes a Rerun recording with its layout, read back from the .rrd.

The test MCAPs are written here with the standard mcap-protobuf writer: the project's messages
(gliderlog.proto's generated module) and the foxglove schemas, on the topics gliderlog.replay writes.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gliderlog.cli import main
from gliderlog.replay import gliderlog_pb2
from gliderlog.replay.layout import DEPTH_VIEW
from tests.mcap_check import blueprint_timeline, blueprint_views

WHOLE = [("timestamp", "Infinite", "Infinite")]  # a visible time range over the whole mission

T0_NS = 1_700_000_000 * 10**9
LAT0, LON0 = 27.5, -83.0
SENSORS = {"m_depth": "m", "m_pitch": "deg", "m_roll": "deg", "m_heading": "deg", "m_speed": "m/s"}  # as replay writes them


def _east(i):
    return 9.0 * i


def _north(i):  # a meander, so that the track spans both axes
    return 2.0 * i + 300.0 * np.sin(i / 40.0)


def write_mcap(path: Path, *, records: int = 240, currents: bool = True, fixes: bool = True, lon0: float = LON0) -> Path:
    """A small deployment: records every 30 s on a meandering eastward track with yo depth, a fix
    before and after each of three dives (one rejected), one current per dive; starting at lon0
    (longitudes wrapped to [-180, 180), as navigation writes them)."""
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
    from google.protobuf.timestamp_pb2 import Timestamp
    from mcap_protobuf.writer import Writer

    ScalarSample, DepthAveragedCurrent = gliderlog_pb2.ScalarSample, gliderlog_pb2.DepthAveragedCurrent
    m_per_deg = math.pi * 6371000.0 / 180.0

    def ts(ns):
        t = Timestamp()
        t.FromNanoseconds(int(ns))
        return t

    def geo(east, north):
        lon = lon0 + east / (m_per_deg * math.cos(math.radians(LAT0)))
        return LAT0 + north / m_per_deg, (lon + 180.0) % 360.0 - 180.0

    def at(i):  # geo position of (fractional) record i
        return geo(_east(i), _north(i))

    xyz = [PackedElementField(name=n, offset=4 * k, type=PackedElementField.FLOAT32) for k, n in enumerate("xyz")]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        w = Writer(fh)
        for i in range(records):
            ns = T0_NS + i * 30 * 10**9
            east, north = _east(i), _north(i)
            depth = 100.0 * abs(math.sin(math.pi * 3 * i / records))
            lat, lon = geo(east, north)
            for topic, (la, lo) in (("/track/reconstructed", (lat, lon)), ("/track/dead_reckoning", geo(east * 1.05, north))):
                w.write_message(topic, LocationFix(timestamp=ts(ns), frame_id="wgs84", latitude=la, longitude=lo,
                                                   altitude=-depth), log_time=ns, publish_time=ns)
            data = np.array([east, north, -depth], dtype="<f4").tobytes()
            w.write_message("/track/local", PointCloud(timestamp=ts(ns), frame_id="local", point_stride=12, fields=xyz,
                                                       data=data), log_time=ns, publish_time=ns)
            values = {"m_depth": depth, "m_pitch": -23.0 if i % 80 < 40 else 23.0, "m_roll": 0.5,
                      "m_heading": 77.0, "m_speed": 0.3}
            for name, units in SENSORS.items():
                w.write_message(f"/sensors/{name}", ScalarSample(timestamp=ts(ns), value=values[name], units=units),
                                log_time=ns, publish_time=ns)
        dive_s = records * 30 / 3
        for d in range(3):
            start, end = T0_NS + int(d * dive_s * 1e9), T0_NS + int((d + 1) * dive_s * 1e9) - 1
            mid = (start + end) // 2
            if fixes:
                for k, t in enumerate((start, end)):
                    lat, lon = at((t - T0_NS) / 30e9)
                    topic = "/gps/rejected" if (d, k) == (1, 1) else "/gps/fix"
                    w.write_message(topic, LocationFix(timestamp=ts(t), latitude=lat, longitude=lon), log_time=t, publish_time=t)
            if currents:
                lat, lon = at((mid - T0_NS) / 30e9)
                w.write_message("/currents/dac", DepthAveragedCurrent(
                    timestamp=ts(mid), dive=d, u_mps=0.1, v_mps=-0.05 * d, err_mps=0.01, t_start=ts(start), t_end=ts(end),
                    lat_uv=lat, lon_uv=lon, glider_u_mps=0.09, glider_v_mps=0.0, closing_error_m=40.0),
                    log_time=mid, publish_time=mid)
                w.write_message("/currents/location", LocationFix(timestamp=ts(mid), latitude=lat, longitude=lon),
                                log_time=mid, publish_time=mid)
        w.write_message("/events", Log(timestamp=ts(T0_NS), level=Log.INFO, message="deployment start", name="gliderlog"),
                        log_time=T0_NS, publish_time=T0_NS)
        w._writer.add_metadata("deployment", {"name": path.stem, "glider": "test-glider"})
        w.finish()
    return path


def _read_rrd(rrd: Path) -> dict[str, dict]:
    """entity -> {"components": set, "timelines": set, "rows": temporal rows, "chunks": [...]} of the recording."""
    out: dict[str, dict] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        e = out.setdefault(chunk.entity_path, {"components": set(), "timelines": set(), "rows": 0, "chunks": []})
        rb = chunk.to_record_batch()
        e["components"].update(n for n in rb.schema.names if ":" in n)
        e["timelines"].update(chunk.timeline_names)
        e["chunks"].append(rb)
        if not chunk.is_static:
            e["rows"] += chunk.num_rows
    return out


@pytest.fixture(scope="module")
def deployment(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("out") / "sim_0001"
    write_mcap(folder / "replay" / "sim_0001.mcap")
    return folder


@pytest.fixture(scope="module")
def saved(deployment, tmp_path_factory):
    rrd = tmp_path_factory.mktemp("rrd") / "mission.rrd"
    assert main(["view", str(deployment), "--save", str(rrd)]) == 0
    return rrd, _read_rrd(rrd)


def test_save_writes_the_archetypes_and_a_blueprint(saved):
    rrd, e = saved
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1
    for name in ("m_depth", "m_pitch", "m_heading", "m_speed", "m_roll"):
        assert "Scalars:scalars" in e[f"/sensors/{name}"]["components"], name
        assert e[f"/sensors/{name}"]["rows"] == 240
    assert "SeriesLines:names" in e["/sensors/m_depth"]["components"]
    for entity in ("/currents/dac/u", "/currents/dac/v"):
        assert "Scalars:scalars" in e[entity]["components"] and e[entity]["rows"] == 3
    assert "Arrows3D:vectors" in e["/currents/arrows"]["components"] and e["/currents/arrows"]["rows"] == 3
    assert "GeoLineStrings:line_strings" in e["/currents/arrows_geo"]["components"]
    for entity in ("/track/reconstructed", "/track/dead_reckoning", "/gps/fix", "/gps/rejected", "/currents/location"):
        assert "GeoPoints:positions" in e[entity]["components"], entity
    assert e["/gps/fix"]["rows"] == 5 and e["/gps/rejected"]["rows"] == 1
    assert "Points3D:positions" in e["/track/local"]["components"] and e["/track/local"]["rows"] == 240
    assert "TextLog:text" in e["/events"]["components"]
    assert "TextDocument:text" in e["/deployment"]["components"]


def test_blueprint_lays_out_map_3d_and_time_series(saved):
    rrd, _ = saved
    views = blueprint_views(rrd)  # read through the blueprint archetypes' public descriptors
    classes = {name: v.get("class") for name, v in views.items()}
    queries = [v.get("query", set()) for v in views.values()]
    assert blueprint_timeline(rrd) == "timestamp"
    assert [v for k, v in classes.items() if k.startswith("map")] == ["Map"] and classes["events"] == "TextLog"
    assert [k for k, v in classes.items() if v == "3D"][0].startswith("track: east, north, depth")
    assert {DEPTH_VIEW, "pitch / roll", "heading", "speed", "current (u east, v north)"} <= {
        k for k, v in classes.items() if v == "TimeSeries"}
    geo = {"/track/reconstructed", "/track/dead_reckoning", "/gps/fix", "/gps/rejected", "/currents/arrows_geo"}
    assert geo in [q & geo for q in queries]
    assert {"/track/local", "/currents/arrows"} in queries
    assert {"/currents/dac/u", "/currents/dac/v"} in queries


def test_map_shows_the_whole_mission_fitted_to_the_deployment(saved):
    rrd, e = saved
    [m] = [v for v in blueprint_views(rrd).values() if v.get("class") == "Map"]
    geo = {"/track/reconstructed", "/track/dead_reckoning", "/gps/fix", "/gps/rejected", "/currents/location",
           "/currents/arrows_geo"}
    assert geo <= m["query"]
    for entity in geo:  # not Rerun's latest-at (one point) nor "up to the cursor" (nothing at the start)
        assert m["entity_ranges"][entity] == WHOLE, entity
    track = np.array([row[0] for rb in e["/track/reconstructed"]["chunks"] if "GeoPoints:positions" in rb.schema.names
                      for row in rb.column("GeoPoints:positions").to_pylist()])
    width_pt = 256 * 2 ** m["zoom"] * np.ptp(track[:, 1]) / 360  # the track's east-west extent on screen
    assert 100 < width_pt < 600, (m["zoom"], width_pt)  # neither a dot nor off the view


def test_a_track_over_the_antimeridian_is_mapped_the_short_way_round(tmp_path):
    """A deployment crossing 180 deg (its positions 179.99 and -179.99 deg east): the map draws
    it as one short line and is zoomed to it. Its box had been the whole world (zoom 1) and the
    viewer, which centres the map on the points' box, showed an empty stretch of ocean."""
    folder = tmp_path / "out" / "sim_0180"
    write_mcap(folder / "replay" / "sim_0180.mcap", lon0=179.99)
    rrd = tmp_path / "m.rrd"
    assert main(["view", str(folder), "--save", str(rrd)]) == 0
    e = _read_rrd(rrd)
    [m] = [v for v in blueprint_views(rrd).values() if v.get("class") == "Map"]
    drawn = {}
    for entity in ("/track/reconstructed", "/gps/fix", "/currents/location"):
        drawn[entity] = np.array([p for rb in e[entity]["chunks"] if "GeoPoints:positions" in rb.schema.names
                                  for row in rb.column("GeoPoints:positions").to_pylist() for p in row])
    arrows = np.array([p for rb in e["/currents/arrows_geo"]["chunks"] if "GeoLineStrings:line_strings" in rb.schema.names
                       for row in rb.column("GeoLineStrings:line_strings").to_pylist() for line in row for p in line])
    lon = np.concatenate([d[:, 1] for d in drawn.values()] + [arrows[:, 1]])
    assert np.ptp(lon) < 0.1, (lon.min(), lon.max())  # the track spans 0.025 deg
    assert (lon > 180.0).any()  # east of 180 drawn as such, beside the start
    width_pt = 256 * 2 ** m["zoom"] * np.ptp(drawn["/track/reconstructed"][:, 1]) / 360
    assert 100 < width_pt < 600, (m["zoom"], width_pt)


def test_time_series_span_the_whole_mission_with_angles_in_degrees_and_depth_down(saved):
    rrd, e = saved
    series = {k: v for k, v in blueprint_views(rrd).items() if v.get("class") == "TimeSeries"}
    for name, v in series.items():
        assert v["ranges"] == WHOLE and v["axis_x"] == [("axis", "Infinite", "Infinite")], name
    shown = set().union(*(v["query"] for v in series.values()))
    assert {f"/sensors/{n}" for n in SENSORS} <= shown
    for name in ("m_pitch", "m_roll", "m_heading"):
        [label] = [rb.column("SeriesLines:names")[0][0].as_py() for rb in e[f"/sensors/{name}"]["chunks"]
                   if "SeriesLines:names" in rb.schema.names]
        assert label == f"{name} [deg]"
    depth = np.array([v[0] if isinstance(v, list) else v for rb in e["/sensors/m_depth"]["chunks"]
                      if "Scalars:scalars" in rb.schema.names for v in rb.column("Scalars:scalars").to_pylist()], float)
    assert depth.max() <= 0 and depth.min() == pytest.approx(-100.0, abs=0.5)  # deeper is lower on the plot


def test_spatial_views_show_every_record_and_current_arrows_are_visible(saved):
    rrd, e = saved
    [v3] = [v for v in blueprint_views(rrd).values() if v.get("class") == "3D"]
    assert v3["ranges"] == WHOLE
    rb = next(rb for rb in e["/currents/arrows"]["chunks"] if "Arrows3D:vectors" in rb.schema.names)
    vectors = np.array([row[0] for row in rb.column("Arrows3D:vectors").to_pylist()])
    span_m = 9.0 * 239  # the track's east-west extent
    length_per_10cms = np.linalg.norm(vectors[0]) / np.hypot(0.1, 0.0) * 0.1  # dive 0: u = 0.1, v = 0
    assert 0.05 * span_m < length_per_10cms < 0.5 * span_m


def test_one_utc_timeline_from_the_message_times(saved):
    _, e = saved
    timelines = set().union(*(v["timelines"] for v in e.values()))
    assert timelines == {"timestamp"}
    depth = [rb for rb in e["/sensors/m_depth"]["chunks"] if "Scalars:scalars" in rb.schema.names]
    t = np.concatenate([rb.column("timestamp").cast("int64").to_numpy() for rb in depth])
    assert t.min() == T0_NS and t.max() == T0_NS + 239 * 30 * 10**9
    assert str(depth[0].schema.field("timestamp").type) == "timestamp[ns]"


def test_current_arrows_sit_on_the_track_in_both_frames(saved):
    _, e = saved
    rb = next(rb for rb in e["/currents/arrows"]["chunks"] if "Arrows3D:vectors" in rb.schema.names)
    origins = np.array([row[0] for row in rb.column("Arrows3D:origins").to_pylist()])
    vectors = np.array([row[0] for row in rb.column("Arrows3D:vectors").to_pylist()])
    t = (rb.column("timestamp").cast("int64").to_numpy() - T0_NS) / 30e9  # record number at mid-dive
    np.testing.assert_allclose(origins[:, 0], _east(t), atol=1.0)  # local east/north of lat_uv/lon_uv
    np.testing.assert_allclose(origins[:, 1], _north(t), atol=1.0)
    np.testing.assert_allclose(vectors[:, 0], 0.1 * 3600, rtol=1e-5)  # an hour of drift
    np.testing.assert_allclose(vectors[:, 1], [0.0, -180.0, -360.0], atol=1e-3)
    geo = next(rb for rb in e["/currents/arrows_geo"]["chunks"] if "GeoLineStrings:line_strings" in rb.schema.names)
    line = np.array(geo.column("GeoLineStrings:line_strings").to_pylist()[0][0])
    assert line.shape == (5, 2)  # shaft start, tip, barb, tip, barb
    east_m = (line[1, 1] - line[0, 1]) * math.pi * 6371000 / 180 * math.cos(math.radians(line[0, 0]))
    assert east_m == pytest.approx(360.0, rel=1e-3)


def test_saved_recording_verifies(saved):
    rrd, _ = saved
    done = subprocess.run([_rerun(), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]


def test_deployment_without_currents_or_fixes_still_views(tmp_path):
    mcap = write_mcap(tmp_path / "bare.mcap", records=60, currents=False, fixes=False)
    rrd = tmp_path / "bare.rrd"
    assert main(["view", str(mcap), "--save", str(rrd)]) == 0
    e = _read_rrd(rrd)
    assert "Points3D:positions" in e["/track/local"]["components"]
    assert "Scalars:scalars" in e["/sensors/m_depth"]["components"]
    assert not any(k.startswith("/currents") or k.startswith("/gps") for k in e)
    assert len(RrdReader(rrd).blueprints()) == 1


def test_missing_or_unreadable_input_is_exit_1_naming_the_path(deployment, tmp_path, capsys):
    missing = tmp_path / "nowhere" / "x.mcap"
    assert main(["view", str(missing), "--save", str(tmp_path / "a.rrd")]) == 1
    assert str(missing) in capsys.readouterr().err
    empty_deployment = tmp_path / "dep"
    (empty_deployment / "replay").mkdir(parents=True)
    assert main(["view", str(empty_deployment), "--save", str(tmp_path / "b.rrd")]) == 1
    assert str(empty_deployment) in capsys.readouterr().err
    # the output folder rather than one of its deployments: named as such, with one to view
    assert main(["view", str(deployment.parent), "--save", str(tmp_path / "d.rrd")]) == 1
    assert f"an output folder of 1 deployment(s); view one, e.g. {deployment}" in capsys.readouterr().err
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap at all")
    assert main(["view", str(garbage), "--save", str(tmp_path / "c.rrd")]) == 1
    assert str(garbage) in capsys.readouterr().err
    assert not (tmp_path / "c.rrd").exists()


def _chunk_index_sizes_at(data: bytes) -> list[int]:
    """Offsets of the uncompressed_size field of each Chunk Index record (its last 8 bytes)."""
    import struct

    summary_start = struct.unpack("<Q", data[-37 + 9:-37 + 17])[0]
    at, found = summary_start, []
    while at < len(data) - 37:
        op, length = data[at], struct.unpack("<Q", data[at + 1:at + 9])[0]
        if op == 0x08:
            found.append(at + 9 + length - 8)
        at += 9 + length
    return found


def test_a_damaged_mcap_is_exit_1_and_an_earlier_recording_is_kept(deployment, tmp_path, capsys):
    """Bytes damaged inside a chunk (a bad disk, a partial copy) were zstandard's traceback (exit
    5), and a chunk index claiming 1 TiB allocated it; either left a partial .rrd in place of the
    one asked for."""
    import struct

    good = (deployment / "replay" / "sim_0001.mcap").read_bytes()
    rrd = tmp_path / "mission.rrd"
    assert main(["view", str(deployment), "--save", str(rrd)]) == 0
    before = rrd.read_bytes()
    sizes = _chunk_index_sizes_at(good)
    assert sizes
    from mcap.reader import make_reader

    with open(deployment / "replay" / "sim_0001.mcap", "rb") as f:
        [ci, *_] = make_reader(f).get_summary().chunk_indexes
    assert ci.compression == "zstd"
    damaged = bytearray(good)
    mid = ci.chunk_start_offset + ci.chunk_length // 2
    damaged[mid:mid + 8] = b"\xde\xad\xbe\xef" * 2
    huge = bytearray(good)
    huge[sizes[0]:sizes[0] + 8] = struct.pack("<Q", 1 << 40)
    for name, data in (("damaged", damaged), ("huge", huge)):
        bad = tmp_path / f"{name}.mcap"
        bad.write_bytes(bytes(data))
        capsys.readouterr()
        assert main(["view", str(bad), "--save", str(rrd)]) == 1, name
        err = capsys.readouterr().err
        assert f"{bad}: cannot read as MCAP" in err and "Traceback" not in err, err
        assert rrd.read_bytes() == before
        assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no partial recording


def test_save_onto_its_input_or_a_folder_is_refused_and_the_input_kept(deployment, tmp_path, capsys):
    """`view X.mcap --save X.mcap` truncated the input and then removed it; a folder, or a place
    that cannot be written, was Rerun's RuntimeError (exit 5)."""
    mcap = tmp_path / "copy.mcap"
    mcap.write_bytes((deployment / "replay" / "sim_0001.mcap").read_bytes())
    before = mcap.read_bytes()
    assert main(["view", str(mcap), "--save", str(mcap)]) == 1
    assert "is the MCAP being read" in capsys.readouterr().err
    assert mcap.read_bytes() == before
    assert main(["view", str(mcap), "--save", str(tmp_path)]) == 1
    assert "a folder" in capsys.readouterr().err
    assert main(["view", str(mcap), "--save", "/proc/gliderlog-cannot.rrd"]) == 1
    assert "cannot write it" in capsys.readouterr().err


def test_a_stop_while_saving_leaves_no_partial_recording(deployment, tmp_path):
    """SIGTERM (a service manager's stop, `timeout`) left the hidden .rrd being written; Ctrl-C did not."""
    import signal
    import time

    rrd = tmp_path / "stopped.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "gliderlog", "view", str(deployment), "--save", str(rrd)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline and not list(tmp_path.glob(".stopped.rrd.*.tmp")):
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:  # it had finished: the recording is whole
        assert rrd.is_file()
    else:
        assert proc.returncode == 130 and "stopped; nothing saved" in err, (proc.returncode, err)
        assert not rrd.exists()
    assert not list(tmp_path.glob(".*.tmp"))


def test_without_a_display_view_exits_with_its_own_status_and_points_to_save(deployment, monkeypatch, capsys):
    from gliderlog.cli import NO_VIEWER

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert NO_VIEWER not in (0, 1, 2, 3)  # success, rejected input, usage, watch's busy lock
    assert main(["view", str(deployment)]) == NO_VIEWER
    err = capsys.readouterr().err
    assert "no display" in err and "--save" in err


def _rerun() -> str:
    """The `rerun` CLI rerun-sdk installs beside this interpreter (or on PATH): a hard dependency."""
    exe = shutil.which("rerun", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    assert exe is not None, "the rerun CLI that rerun-sdk installs is neither beside the interpreter nor on PATH"
    return exe


def test_rerun_cli_converts_the_mcap(deployment, tmp_path):
    mcap = deployment / "replay" / "sim_0001.mcap"
    out = tmp_path / "converted.rrd"
    done = subprocess.run([_rerun(), "mcap", "convert", str(mcap), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert out.stat().st_size > 0
    assert len(RrdReader(out).recordings()) == 1
