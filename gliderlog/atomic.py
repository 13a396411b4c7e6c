"""Write-then-rename, so a killed run never leaves a half-written output in place.

Temporary files are made with the mode an ordinary `open()` would give (0666 less the umask):
mkstemp's private 0600 would otherwise be renamed into place and lock the group's other readers
(a web server, ERDDAP, a colleague) out of every output.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path


class UnsafePath(ValueError):
    """An output path built from names in the input would leave the output folder."""


def inside(root: Path, *parts: str) -> Path:
    """`root/parts...`, checked to lie inside `root` before anything is created there. Names come
    from file headers (checked against Slocum's alphabet when read); this is the last line."""
    base = Path(root).resolve()
    path = base.joinpath(*parts)
    if any(p in ("", ".", "..") or "/" in p or "\0" in p for p in parts) or not path.resolve().is_relative_to(base):
        raise UnsafePath(f"{'/'.join(parts)!r} would leave the output folder {root}")
    return path


def _umask() -> int:
    """The process umask, read without changing it where the kernel tells it (Linux >= 4.7): the
    set-and-restore fallback briefly widens the mask for every other thread."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: what `temp_file` names look like (mkstemp's eight characters): the clean-up of a killed run
#: removes these and leaves any other hidden file an output folder may also hold
_OURS = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp")


def is_temp_name(name: str) -> bool:
    """`name` is what `temp_path_beside` makes: `.<output name>.<8 random characters>.tmp`."""
    return _OURS.fullmatch(name) is not None


def temp_file(folder: Path, prefix: str) -> Path:
    """A new empty file `folder/<prefix>.<random>.tmp`, readable as the umask allows."""
    fd, name = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
    finally:
        os.close(fd)
    return Path(name)


def temp_path_beside(final: Path) -> Path:
    final.parent.mkdir(parents=True, exist_ok=True)
    return temp_file(final.parent, f".{final.name}.")


def write_json(final: Path, obj) -> None:
    tmp = temp_path_beside(final)
    try:
        tmp.write_text(json.dumps(obj, indent=2, default=str) + "\n")
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
