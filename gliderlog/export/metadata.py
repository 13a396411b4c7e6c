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
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

SECTIONS = ("deployment", "platform", "ctd", "ngdac", "og1")
GLOBAL_SECTIONS = ("deployment", "ngdac", "og1")  # their keys become global attribute names
# attributes each export computes from the data (per profile file or per deployment): a metadata
# file giving one would write a second attribute of the name, or silently replace the data's own
COMPUTED = frozenset({"id", "featureType", "date_created", "date_issued", "date_modified", "start_date",
                      "time_coverage_start", "time_coverage_end",
                      *(f"geospatial_{a}_{m}" for a in ("lat", "lon", "vertical") for m in ("min", "max"))})
# per format, attributes that say what the file is (OG1 1.0, a CF trajectory), not the deployment:
# the format's own whatever [deployment] says (there they are NGDAC's), and refused in its section
FIXED = {"og1": ("Conventions", "platform", "platform_vocabulary")}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.+@-]*\Z")  # NetCDF's names, without the odd characters it also allows
_INT32 = (-(2**31), 2**31 - 1)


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
        big = [k for k, v in section.items() if isinstance(v, int) and not _INT32[0] <= v <= _INT32[1]]
        if big:  # NetCDF-3 integers are 32-bit; an IMEI or a serial is an identifier, text
            raise MetadataError(f"{path}: [{name}] {', '.join(big)}: integers beyond 32 bits; write them as text "
                                f"(in quotes)")
        if name not in GLOBAL_SECTIONS:
            continue
        bad = [repr(k) for k in section if not _NAME.match(k)]
        if bad:
            raise MetadataError(f"{path}: [{name}] {', '.join(bad)}: not an attribute name (a letter or _, then "
                                f"letters, digits, _ . + @ -)")
        computed = sorted(set(section) & COMPUTED)
        if computed:
            raise MetadataError(f"{path}: [{name}] {', '.join(computed)}: computed from the data by each export; "
                                f"leave them out")
    for fmt, names in FIXED.items():
        fixed = sorted(set(raw.get(fmt, {})) & set(names))
        if fixed:
            raise MetadataError(f"{path}: [{fmt}] {', '.join(fixed)}: fixed by the {fmt} format; leave them out")
    for fmt in ("og1",):  # OG1 writes its attribute names lower case
        seen: dict[str, str] = {}
        given = {**raw.get("deployment", {}), **raw.get(fmt, {})}
        clash = [f"{seen[k.lower()]} and {k}" for k in given if seen.setdefault(k.lower(), k) != k]
        if clash:
            raise MetadataError(f"{path}: {'; '.join(clash)} are one attribute in {fmt} (its names are lower case)")
    return Metadata(source=str(path), deployment=raw.get("deployment", {}), platform=raw.get("platform", {}),
                    ctd=raw.get("ctd", {}), formats={f: raw.get(f, {}) for f in ("ngdac", "og1")})
