"""The deployment metadata file (TOML or JSON): who, where, which instruments.

The data centres require attributes that no log holds (the institution, the WMO id, the CTD's
serial number and calibration, the people). They come from one file per deployment, documented in
`pipelines/metadata.example.toml`; a required one that is missing or empty is an error that names
it, and nothing is ever made up in its place. Sections:

* `[deployment]`: global attributes written into every export (extra keys pass through as they are);
* `[platform]`: the glider (`model`, `serial_number`);
* `[ctd]`: the CTD (`make_model`, `serial_number`, `calibration_date`, ...);
* `[ngdac]`, `[og1]`: global attributes written into that format only (they override `[deployment]`).
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

SECTIONS = ("deployment", "platform", "ctd", "ngdac", "og1")


class MetadataError(ValueError):
    """A metadata file that cannot be used; the message names the file and every missing key."""


@dataclass(frozen=True)
class Metadata:
    source: str  # the file it came from, for messages
    deployment: dict = field(default_factory=dict)
    platform: dict = field(default_factory=dict)
    ctd: dict = field(default_factory=dict)
    formats: dict = field(default_factory=dict)  # format name -> its own global attributes

    def global_attrs(self, fmt: str) -> dict:
        return {**self.deployment, **self.formats.get(fmt, {})}

    def require(self, fmt: str, required: dict[str, tuple[str, ...]]) -> None:
        """Raise MetadataError naming every `section.key` of `required` missing or empty."""
        missing = []
        for section, keys in required.items():
            have = self.global_attrs(fmt) if section == "deployment" else getattr(self, section)
            missing += [f"{section}.{k}" for k in keys if not str(have.get(k, "")).strip()]
        if missing:
            raise MetadataError(f"{self.source}: the {fmt} export needs {', '.join(missing)} "
                                f"(see pipelines/metadata.example.toml); none is ever invented")


def load_metadata(path: Path | str) -> Metadata:
    path = Path(path)
    try:
        text = path.read_text()
        raw = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise MetadataError(f"{path}: {exc}") from None
    if not isinstance(raw, dict):
        raise MetadataError(f"{path}: expected a table of sections {', '.join(SECTIONS)}")
    unknown = set(raw) - set(SECTIONS)
    if unknown:
        raise MetadataError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}; known: {', '.join(SECTIONS)}")
    for name, section in raw.items():
        if not isinstance(section, dict):
            raise MetadataError(f"{path}: [{name}] must be a table of keys")
        bad = [k for k, v in section.items() if not isinstance(v, (str, int, float)) or isinstance(v, bool)]
        if bad:  # NetCDF attributes are text or numbers
            raise MetadataError(f"{path}: [{name}] {', '.join(bad)}: values must be text or numbers")
    return Metadata(source=str(path), deployment=raw.get("deployment", {}), platform=raw.get("platform", {}),
                    ctd=raw.get("ctd", {}), formats={f: raw.get(f, {}) for f in ("ngdac", "og1")})
