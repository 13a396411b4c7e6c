"""The Slocum waypoint file a pilot uploads: a `goto_l10.ma` for the `goto_list` behavior.

Layout, as the glider reads it: `behavior_name=goto_list`, a `<start:b_arg>` ... `<end:b_arg>` block
of `b_arg: name(units) value` lines, and a `<start:waypoints>` ... `<end:waypoints>` block with one
waypoint a line, **longitude first**, both in NMEA [-]DDMM.MMMM (degrees times 100 plus decimal
minutes; -7040.2710 is 70° 40.2710' W). Four decimals of a minute are 0.2 m: finer than the glider
navigates. The list starts with the first waypoint to head for (the start point, where the glider
is, is left out) and ends at the destination, which it traverses once (`num_legs_to_run -2`) and
where it stops (`list_stop_when 7`, within `list_when_wpt_dist` metres of it).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from gliderlog import __version__
from gliderlog.atomic import temp_path_beside
from gliderlog.nav.geodesy import deg_to_nmea, nmea_to_deg

__all__ = ["goto_list_text", "write_goto_list", "read_goto_list", "write_text"]


def write_text(path: Path, text: str) -> None:
    """Write `text` to `path` whole or not at all (a temporary beside it, renamed into place)."""
    path = Path(path)
    tmp = temp_path_beside(path)
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def goto_list_text(lat_deg, lon_deg, *, names=None, wpt_dist_m: float = 100.0, loop: bool = False,
                   comment: str = "") -> str:
    lat = np.asarray(lat_deg, "float64")
    lon = np.asarray(lon_deg, "float64")
    if lat.size == 0:
        raise ValueError("a goto_list needs at least one waypoint")
    names = names or [f"waypoint {i + 1}" for i in range(lat.size)]
    lines = ["behavior_name=goto_list", f"# goto_l10.ma written by gliderlog {__version__}"]
    lines += [f"# {c}" for c in comment.splitlines()]
    lines += [
        "",
        "<start:b_arg>",
        f"    b_arg: num_legs_to_run(nodim) {-1 if loop else -2:<6d} # {'-1 loop forever' if loop else '-2 traverse list once (stop at last in list)'}",
        "    b_arg: start_when(enum) 0         # BAW_IMMEDIATELY",
        "    b_arg: list_stop_when(enum) 7     # BAW_WHEN_WPT_DIST",
        "    b_arg: initial_wpt(enum) 0        # the first in the list",
        f"    b_arg: num_waypoints(nodim) {lat.size}",
        f"    b_arg: list_when_wpt_dist(m) {wpt_dist_m:g}  # a waypoint is reached within this distance",
        "<end:b_arg>",
        "",
        "<start:waypoints>",
        "#      LON          LAT       name",
    ]
    for x, y, name in zip(deg_to_nmea(lon, 4), deg_to_nmea(lat, 4), names):
        lines.append(f"{x:12.4f} {y:11.4f}   # {name}")
    lines.append("<end:waypoints>")
    return "\n".join(lines) + "\n"


def write_goto_list(path: Path, lat_deg, lon_deg, **options) -> Path:
    write_text(Path(path), goto_list_text(lat_deg, lon_deg, **options))
    return Path(path)


_B_ARG = re.compile(r"^\s*b_arg:\s*(\S+\(\S*\))\s+(\S+)")


def read_goto_list(path: Path) -> dict:
    """A goto_list file back: {"behavior": ..., "b_args": {name(units): value}, "lat_deg", "lon_deg"}.
    Raises ValueError for a file the glider would not read as one."""
    text = Path(path).read_text()
    lines = [ln.split("#", 1)[0].rstrip() for ln in text.splitlines()]
    if not lines or lines[0].strip() != "behavior_name=goto_list":
        raise ValueError(f"{path}: first line is not behavior_name=goto_list")
    args, wpts, block = {}, [], None
    for ln in lines[1:]:
        s = ln.strip()
        if s.startswith("<start:") or s.startswith("<end:"):
            block = s[7:-1] if s.startswith("<start:") else None
            continue
        if not s:
            continue
        if block == "b_arg":
            m = _B_ARG.match(ln)
            if not m:
                raise ValueError(f"{path}: not a b_arg line: {ln!r}")
            args[m.group(1)] = float(m.group(2))
        elif block == "waypoints":
            lon, lat = (float(x) for x in s.split()[:2])
            wpts.append((lat, lon))
    lat_nmea, lon_nmea = np.array(wpts).T if wpts else (np.zeros(0), np.zeros(0))
    return {"behavior": "goto_list", "b_args": args, "lat_deg": nmea_to_deg(lat_nmea), "lon_deg": nmea_to_deg(lon_nmea)}
