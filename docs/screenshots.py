"""Regenerate docs/view.png and docs/mcap_direct.png: `python docs/screenshots.py`.

Processes `sample_logs/`, saves the laid-out recording with `gliderlog view --save`, then shows it
(and, second, the replay MCAP opened directly) in the Rerun viewer on a virtual X display and
captures the screen. Needs Xvfb and ImageMagick (`apt install xvfb imagemagick`), a Vulkan driver
(Mesa's lavapipe, `mesa-vulkan-drivers`, will do) and `rerun` from rerun-sdk on PATH. The map has
no tiles without internet access; the tracks, fixes and arrows are drawn all the same.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DISPLAY = ":97"
SIZE = "1920x1080"
RENDER_S = 25  # software Vulkan needs 10-20 s to load and draw


def _run(*cmd, **kw):
    subprocess.run([str(c) for c in cmd], check=True, **kw)


def _shoot(target: Path, png: Path, env: dict) -> None:
    """Open `target` in a new viewer, wait for it to draw, capture the screen as a small PNG."""
    viewer = subprocess.Popen([shutil.which("rerun", path=env["PATH"]), "--port", "auto", "--window-size", SIZE, str(target)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(RENDER_S)
        raw = png.with_suffix(".raw.png")
        _run("import", "-display", DISPLAY, "-window", "root", raw)
        # a third smaller and 128 colours: a few hundred KB, still legible
        _run("convert", raw, "-resize", "1440x810", "-colors", "128", "-strip", png)
        raw.unlink()
    finally:
        viewer.terminate()
        viewer.wait(10)


def main() -> int:
    for tool in ("Xvfb", "import", "convert", "rerun"):
        if shutil.which(tool) is None:
            print(f"screenshots.py: {tool} is not on PATH", file=sys.stderr)
            return 1
    env = dict(os.environ, DISPLAY=DISPLAY, PYTHONPATH=str(REPO))
    xvfb = subprocess.Popen(["Xvfb", DISPLAY, "-screen", "0", f"{SIZE}x24", "-extension", "Composite"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out"
            _run(sys.executable, "-m", "gliderlog", "process", REPO / "sample_logs", "--out", out, "--quiet", env=env)
            [deployment] = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
            rrd = Path(tmp) / "mission.rrd"
            _run(sys.executable, "-m", "gliderlog", "view", deployment, "--save", rrd, env=env)
            time.sleep(2)  # Xvfb up
            _shoot(rrd, REPO / "docs" / "view.png", env)
            _shoot(deployment / "replay" / f"{deployment.name}.mcap", REPO / "docs" / "mcap_direct.png", env)
    finally:
        xvfb.terminate()
        xvfb.wait(10)
    print("wrote docs/view.png and docs/mcap_direct.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
