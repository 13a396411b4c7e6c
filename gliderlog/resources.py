"""The files the package reads at run time: `pipelines/` and `schemas/`.

Both folders stay at the top level of the repository (where users and other tools look for them)
and are installed with the package: pyproject maps them to the data packages `gliderlog._pipelines`
and `gliderlog._schemas`, so one look-up through importlib.resources finds them in a wheel installed
anywhere and in an editable checkout alike.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["pipelines_dir", "schemas_dir"]


def _folder(package: str) -> Path:
    # wheels install unzipped, so the resource folder is a real directory
    return Path(str(files(package)))


def pipelines_dir() -> Path:
    """The installed `pipelines/` folder: default.toml and mappings/."""
    return _folder("gliderlog._pipelines")


def schemas_dir() -> Path:
    """The installed `schemas/` folder: the tables' JSON conventions and gliderlog.proto."""
    return _folder("gliderlog._schemas")
