"""Checks written tables against the machine-readable conventions in `schemas/`."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from gliderlog.resources import schemas_dir

SCHEMAS = schemas_dir()


def load(name: str) -> dict:
    return json.loads((SCHEMAS / f"{name}.json").read_text())


def _value_ok(spec: dict, value: str) -> bool:
    kind = spec.get("type")
    if "equals" in spec:
        return value == spec["equals"]
    if "one_of" in spec:
        return value in spec["one_of"]
    if kind == "json":
        try:
            json.loads(value)
        except ValueError:
            return False
    if kind == "integer":
        return value.isdigit()
    if kind == "hex64":
        return re.fullmatch(r"[0-9a-f]{64}", value) is not None
    return True


def raw_problems(path: Path) -> list[str]:
    """What a raw Parquet file breaks of `schemas/raw.json`; empty when it conforms."""
    spec = load("raw")
    schema = pq.read_schema(path)
    meta = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    problems = []
    for key, rule in spec["metadata"].items():
        if key not in meta:
            if rule.get("required"):
                problems.append(f"metadata {key} missing")
        elif not _value_ok(rule, meta[key]):
            problems.append(f"metadata {key} = {meta[key][:40]!r} breaks {rule}")
    for name, rule in spec["columns"].items():
        if name not in schema.names:
            problems.append(f"column {name} missing")
        elif str(schema.field(name).type) != rule["type"]:
            problems.append(f"column {name} is {schema.field(name).type}, not {rule['type']}")
    allowed = set(spec["sensor_types"].get(meta.get("gliderlog.adapter", ""), []))
    listed = {s[0] for s in json.loads(meta.get("gliderlog.sensors", "[]"))}
    for field in schema:
        if field.name in spec["columns"]:
            continue
        if str(field.type) not in allowed:
            problems.append(f"column {field.name} has type {field.type}, allowed {sorted(allowed)}")
        if field.name not in listed:
            problems.append(f"column {field.name} is not in gliderlog.sensors")
    if not re.fullmatch(re.escape(meta.get("gliderlog.segment", "")) + r"\.[a-z0-9]+\.parquet", path.name):
        problems.append(f"file name {path.name} is not <segment>.<ext>.parquet")
    return problems


def table_problems(path: Path, name: str) -> list[str]:
    """What a navigation table breaks of `schemas/<name>.json`: missing or mistyped columns."""
    spec = load(name)
    schema = pq.read_schema(path)
    problems = []
    for column, rule in spec["columns"].items():
        if column not in schema.names:
            problems.append(f"column {column} missing")
        elif str(schema.field(column).type) != rule["type"]:
            problems.append(f"column {column} is {schema.field(column).type}, not {rule['type']}")
    extra = set(schema.names) - set(spec["columns"])
    if extra:
        problems.append(f"columns not in the schema: {sorted(extra)}")
    return problems


ARROW_TYPES = {
    "timestamp[ns, tz=UTC]": pa.timestamp("ns", tz="UTC"),
    "double": pa.float64(),
    "int64": pa.int64(),
    "bool": pa.bool_(),
    "string": pa.string(),
}


def arrow_schema(name: str) -> pa.Schema:
    """The Arrow schema of `schemas/<name>.json`, columns in their documented order."""
    spec = load(name)
    return pa.schema([pa.field(c, ARROW_TYPES[r["type"]]) for c, r in spec["columns"].items()],
                     metadata={"gliderlog.format": spec["name"]})
