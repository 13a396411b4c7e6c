"""A deployment's replay MCAP in the Rerun viewer, with a ready layout.

`mcap_to_recording` reads `OUT/<deployment>/replay/<deployment>.mcap` a few chunks at a time
(`mcap_read`), decodes each channel's messages all at once with numpy (`decode_topics`) and sends
them as columns (`recording.RecordingBuilder`), as the archetypes Rerun's own MCAP loader makes of them:

* foxglove.LocationFix -> GeoPoints, foxglove.PointCloud -> Points3D (`/track/local`: x east,
  y north, z up, in its entity's own frame), foxglove.Log -> TextLog, foxglove.FrameTransform ->
  Transform3D, each on the entity of its topic, with the channel and schema as the loader records them;
* `/sensors/<name>` (gliderlog.ScalarSample) -> Scalars at `/sensors/<name>`, named with its units
  (`m_depth` as -depth, named `−m_depth`, so that deeper is lower on the plot);
* `/currents/dac` (gliderlog.DepthAveragedCurrent) -> Scalars at `/currents/dac/u` and
  `/currents/dac/v`, Arrows3D at `/currents/arrows` (local east/north frame, at the surface) and
  GeoLineStrings at `/currents/arrows_geo` (the same arrows on the map). An arrow is the drift the
  current would cause in a time scaled to the deployment (`layout.nice_drift_s`), so that a 10 cm/s
  current is a tenth of the track's span.

Topics of other schemas are not drawn. Everything is on one timeline, `timestamp` (UTC, each
message's MCAP log time: the replay writer sets it to the message's own time), and sent with the
blueprint of `gliderlog.replay.layout`, fitted to the extent measured while the batches pass:
map, 3D track, time series, events. Going through `rerun.chunk.McapReader` and lenses instead
(which decode message by message) cost ~2.4-4.7x writing the MCAP; this costs less than writing it.
"""

from __future__ import annotations

import os
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gliderlog.replay.layout import DEPLOYMENT_DOC, TIMELINE, TRACK_3D, build_blueprint, styles
from gliderlog.replay.mcap_read import McapError, read_summary
from gliderlog.replay.protobuf_decode import DecodeError
from gliderlog.replay.recording import RecordingBuilder

__all__ = ["TIMELINE", "NoViewer", "ViewError", "ViewResult", "build_blueprint", "find_mcap", "mcap_to_recording"]

APPLICATION_ID = "gliderlog"


class ViewError(Exception):
    """The input cannot be viewed (missing, unreadable, not an MCAP) or no viewer can be opened."""


class NoViewer(ViewError):
    """No viewer can be opened here (no display, or the viewer will not start); `--save` still works."""


@dataclass
class ViewResult:
    mcap: Path
    rrd: Path | None  # the file written by `save`, else None
    entities: dict[str, int] = field(default_factory=dict)  # entity -> temporal rows sent


def find_mcap(path: str | Path) -> Path:
    """The MCAP for PATH: the file itself, or a deployment folder's `replay/<name>.mcap` (else the
    only `*.mcap` in `replay/` or in the folder)."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        own = path / "replay" / f"{path.resolve().name}.mcap"
        if own.is_file():
            return own
        for folder in (path / "replay", path):
            found = sorted(folder.glob("*.mcap")) if folder.is_dir() else []
            if len(found) == 1:
                return found[0]
            if len(found) > 1:
                raise ViewError(f"{folder}: several MCAP files ({', '.join(f.name for f in found)}); name one")
        inside = sorted(c for c in path.iterdir() if (c / "replay" / f"{c.name}.mcap").is_file())
        if inside:  # an output folder: its deployments are what can be viewed
            raise ViewError(f"{path}: an output folder of {len(inside)} deployment(s); view one, e.g. {inside[0]}")
        raise ViewError(f"{path}: no replay MCAP found (looked for {own})")
    raise ViewError(f"{path}: no such file or folder")


def mcap_to_recording(mcap_path: str | Path, *, save: Path | None = None, spawn: bool = True) -> ViewResult:
    """Send a deployment's replay MCAP (or its deployment folder) to Rerun with the layout.

    save: write the recording and its blueprint to this .rrd and open no viewer (works headless).
    Otherwise spawn (default) starts a viewer, or joins the one already listening on the default
    port; spawn=False streams to a viewer already running there. Raises ViewError with the path
    when the input is missing or unreadable, or when no display is available for a viewer.
    """
    import rerun as rr

    mcap = find_mcap(mcap_path)
    try:
        summary, metadata = read_summary(mcap)
    except Exception as exc:  # the reader raises plain ValueError/OSError (or its own errors) with the cause
        raise ViewError(f"{mcap}: cannot read as MCAP ({exc})") from exc
    if save is None and spawn and not _has_display():
        raise NoViewer("no display to open the Rerun viewer on; use --save FILE.rrd and open it where there is one")

    recording_id = uuid.uuid4()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    partial = None
    if save is not None:
        save = Path(save)
        if save.exists() and (save.is_dir() or save.samefile(mcap)):
            raise ViewError(f"--save {save}: " + ("a folder; name the .rrd file" if save.is_dir()
                                                  else "is the MCAP being read; name another file"))
        # written beside, renamed into place once whole: a failure leaves an earlier .rrd as it was
        partial = save.parent / f".{save.name}.{recording_id.hex[:8]}.tmp"
    try:  # from the first byte of the file on: a stop anywhere leaves no half recording behind
        _open_sink(rec, save, partial, spawn)
        collect = _send(rec, mcap, summary, metadata)
        if save is None:
            _cursor_to_start(f"Recording:{APPLICATION_ID}:{recording_id}", collect.time_ns[0])
    except BaseException:
        if partial is not None:
            rec.disconnect()
            partial.unlink(missing_ok=True)
        raise
    if partial is not None:
        rec.disconnect()  # closes the file: footer and manifest written
        os.replace(partial, save)
    return ViewResult(mcap=mcap, rrd=save, entities=dict(collect.rows))


def _open_sink(rec, save: Path | None, partial: Path | None, spawn: bool) -> None:
    """Where the recording goes: the partial file beside `save`, else a viewer (spawned, or the one listening)."""
    if partial is not None:
        try:
            save.parent.mkdir(parents=True, exist_ok=True)
            rec.save(partial)
        except (OSError, RuntimeError) as exc:  # Rerun's "Failed to create file"
            raise ViewError(f"--save {save}: cannot write it ({str(exc).splitlines()[0]})") from None
        return
    try:
        rec.spawn() if spawn else rec.connect_grpc()
    except RuntimeError as exc:  # e.g. no `rerun` on PATH: say so instead of a traceback
        raise NoViewer(f"cannot open the Rerun viewer ({str(exc).splitlines()[0]}); --save FILE.rrd works without one") from exc


def _send(rec, mcap: Path, summary, metadata: dict) -> RecordingBuilder:
    """Every message of the MCAP, its records, what is derived from them, the styles and the layout."""
    import rerun as rr
    from google.protobuf.message import DecodeError as ProtobufDecodeError

    collect = RecordingBuilder(rec)
    collect.deployment = dict(metadata.get("deployment", {}))
    name = collect.deployment.get("name") or collect.deployment.get("deployment") or mcap.stem
    try:
        collect.send_messages(mcap, summary)
    except (McapError, DecodeError, ProtobufDecodeError) as exc:
        raise ViewError(f"{mcap}: cannot read as MCAP ({exc})") from exc
    collect.send_mcap_records(summary, metadata)
    collect.send_derived()
    exaggeration = collect.depth_exaggeration()
    if exaggeration > 1:
        rec.log(TRACK_3D, rr.Transform3D(scale=[1.0, 1.0, float(exaggeration)]), static=True)
    doc = collect.deployment_markdown()
    if doc:
        rec.log(DEPLOYMENT_DOC, rr.TextDocument(doc, media_type="text/markdown"), static=True)
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # x east, y north, z up
    for entity, style in styles(set(collect.rows)):
        rec.log(entity, style, static=True)
    rec.send_recording_name(name)
    entities = set(collect.rows) | ({DEPLOYMENT_DOC} if doc else set())
    rec.send_blueprint(build_blueprint(entities, collect.extent()), make_active=True, make_default=True)
    rec.flush()
    return collect


def _cursor_to_start(store_id: str, start_ns: int | None) -> None:
    """A viewer that watched the data stream in follows its end; a pilot starts at the mission's
    start, paused. (A saved .rrd opens at its start by itself.) Best effort: an older viewer
    without the control API keeps its own cursor."""
    import rerun as rr

    if start_ns is None:
        return
    try:
        rr.Viewer.connect().set_time(TIMELINE, timestamp=np.datetime64(start_ns, "ns"), play_state="paused",
                                     recording=store_id)
    except Exception as exc:  # the viewer answers over gRPC; failing here must not fail the view
        print(f"gliderlog view: could not move the time cursor to the start ({exc})", file=sys.stderr)


def _has_display() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True
