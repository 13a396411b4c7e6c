"""Write-then-rename, so a killed run never leaves a half-written output in place."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def temp_path_beside(final: Path) -> Path:
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    return Path(name)


def write_json(final: Path, obj) -> None:
    tmp = temp_path_beside(final)
    try:
        tmp.write_text(json.dumps(obj, indent=2, default=str) + "\n")
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
