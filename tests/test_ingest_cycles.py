"""A binary log the decoder stops in is flagged with the bytes it left, however many of its cells
are "same value" ones (state 1, no bytes written, which the decoder fills with the value before:
a count of set cells had taken each for a written value, so a real little-endian log damaged in
its middle lost half its records with no flag, exit 0). Checked against a walk of the cycles
written here, one cycle at a time, from the format: tag 'd', two state bits per sensor (high
bits first), then the values of the sensors in state 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main
from gliderlog.ingest.parquet import read_footer
from gliderlog.ingest.slocum_header import plain_bytes
from tests.test_ingest_real import raw_files, real_binaries

FLAG = "corrupt tail: "


def _fields_and_end(plain: bytes) -> tuple[dict[str, str], int]:
    pos, fields = 0, {}
    count = None
    while count is None or len(fields) < count:
        nl = plain.index(b"\n", pos)
        key, _, value = plain[pos:nl].decode("ascii").partition(":")
        fields[key.strip()] = value.strip()
        if key.strip() == "num_ascii_tags":
            count = int(value)
        pos = nl + 1
    return fields, pos


def _sizes_in_cycle_order(lines: list[str]) -> list[int]:
    active = [ln.split() for ln in lines if ln.startswith("s:") and ln.split()[1] == "T"]
    return [int(parts[4]) for parts in sorted(active, key=lambda parts: int(parts[3]))]


def reference_walk(path: Path, cache: Path | None) -> tuple[bytes, list[int], int, int]:
    """(the cycles' bytes, each whole cycle's offset in them, where the whole cycles stop (a tag
    not 'd', a cycle cut short), the end of the data less a closing 'X')."""
    plain = plain_bytes(path.read_bytes(), path.suffix[1:])
    fields, pos = _fields_and_end(plain)
    total = int(fields["total_num_sensors"])
    if fields.get("sensor_list_factored", "0") == "1":
        lines = (cache / f"{fields['sensor_list_crc'].lower()}.cac").read_text().splitlines()
    else:
        lines = plain[pos:].split(b"\n", total)[:total]
        lines = [ln.decode("ascii") for ln in lines]
        pos += sum(len(ln) + 1 for ln in lines)
    sizes = _sizes_in_cycle_order(lines)
    data = plain[pos + 16:]  # past the known-bytes cycle
    state_bytes = (len(sizes) + 3) // 4
    offsets, at = [], 0
    while at + 1 + state_bytes <= len(data) and data[at] == ord("d"):
        states = [(data[at + 1 + i // 4] >> (6 - 2 * (i % 4))) & 3 for i in range(len(sizes))]
        length = 1 + state_bytes + sum(s for s, st in zip(sizes, states) if st == 2)
        if at + length > len(data):
            break
        offsets.append(at)
        at += length
    end = len(data.rstrip(b"\r\n"))
    end = end - 1 if data[:end].endswith(b"X") else len(data)
    return data, offsets, at, end


def _flags(raw: Path) -> list[str]:
    return json.loads(read_footer(raw)["gliderlog.flags"])


def _left(flags: list[str]) -> int:
    [flag] = [f for f in flags if f.startswith(FLAG)]
    return int(flag[len(FLAG):].split()[0])


def test_a_little_endian_log_damaged_in_its_middle_is_flagged_with_what_was_left(real_logs, tmp_path):
    source = real_logs / "smerckel__dbdreader" / "01600001.dcd"
    cache = real_logs / "smerckel__dbdreader" / "cache"
    plain = plain_bytes(source.read_bytes(), "dcd")
    data, offsets, stop, end = reference_walk(source, cache)
    assert stop == end and len(offsets) > 100  # the real file reads to its end
    middle = offsets[len(offsets) // 2]
    where = len(plain) - len(data) + middle
    (tmp_path / "in").mkdir()
    shutil.copytree(cache, tmp_path / "in" / "cache")
    damaged = tmp_path / "in" / "01600001.dbd"
    damaged.write_bytes(plain[:where] + b"\x00" + plain[where + 1:])

    assert main(["ingest", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    [raw] = raw_files(tmp_path / "out").values()
    assert _left(_flags(raw)) == end - middle
    assert pq.read_metadata(raw).num_rows == len(offsets) // 2 - 1  # the first cycle is never kept


def test_every_real_binary_log_is_flagged_exactly_as_far_as_its_cycles_go(real_ingest, real_logs):
    """test.tbd's damage had been put at 1749 bytes (1969 by the walk); the logs read to their end
    carry no flag."""
    _, out = real_ingest
    raws = raw_files(out)
    seen = 0
    names = [p.name for p in real_binaries(real_logs)]
    for path in real_binaries(real_logs):
        if path.name not in raws or names.count(path.name) > 1:
            continue  # rejected (test_ingest_real says which), or its name another's too
        cache = next((c for c in (path.parent / "cache", path.parent.parent / "cache") if c.is_dir()), None)
        try:
            _, _, stop, end = reference_walk(path, cache)
        except FileNotFoundError:
            continue  # its cache is elsewhere
        flags = _flags(raws[path.name])
        if stop == end:
            assert not any(f.startswith(FLAG) for f in flags), (path.name, flags)
        else:
            assert _left(flags) == end - stop, path.name
        seen += 1
    assert seen >= 20
    assert any(f.startswith(FLAG) for f in _flags(raws["test.tbd"]))


@pytest.mark.parametrize("state_one_share, unreadable_share", [(0.0, 0.0), (0.9, 0.0), (0.3, 0.5)])
def test_a_simulated_log_is_read_to_its_end_and_a_damaged_one_counted(state_one_share, unreadable_share):
    """The usual log costs one cycle's check, a last cycle of mostly 'same value' cells too; new
    values the decoder reads as unset (a NaN, an inf, its own -127 and -32768 marks: they took the
    walk astray, a damaged log then lost its tail silently) neither flag a whole log nor hide a damaged one's tail."""
    from gliderlog.ingest.cycles import undecoded_bytes

    rng = np.random.default_rng(3)
    sizes = np.array([8, 4, 4, 2, 1, 4, 8])
    unreadable = {8: np.nan, 4: np.inf, 2: -32768, 1: -127}
    n_cycles, state_bytes = 60, 2
    columns = [np.full(n_cycles, np.nan) for _ in sizes]
    prev = [None] * len(sizes)
    out, starts = bytearray(), []
    for k in range(n_cycles):
        states = []
        values = b""
        for i, size in enumerate(sizes):
            if prev[i] is not None and rng.random() < state_one_share:
                states.append(1)
                columns[i][k] = prev[i]
            elif rng.random() < 0.7 or k == 0:
                v = unreadable[int(size)] if rng.random() < unreadable_share else float(rng.integers(-100, 100))
                states.append(2)
                values += np.array([v], dtype=">" + {1: "i1", 2: "i2", 4: "f4", 8: "f8"}[int(size)]).tobytes()
                prev[i] = v
                columns[i][k] = v if np.isfinite(v) and v not in (-127, -32768) else np.nan  # what the decoder gives
            else:
                states.append(0)
        packed = bytes(sum(st << (6 - 2 * j) for j, st in enumerate(states[b * 4:b * 4 + 4])) for b in range(state_bytes))
        starts.append(len(out))
        out += b"d" + packed + values
    out += b"X"

    def left(data: bytes, n: int):
        last = np.array([c[n - 1] for c in columns])
        return undecoded_bytes(np.frombuffer(data, dtype=np.uint8), n, state_bytes, sizes, last, ~np.isfinite(last), "big")

    assert left(bytes(out), n_cycles) == 0
    assert left(bytes(out[:-1]) + b"d\x00", n_cycles) == 2  # a cycle begun, cut short
    damaged = bytearray(out)
    damaged[starts[45]] = 0  # the decoder stops there, with 45 cycles read
    assert left(bytes(damaged), 45) == len(out) - 1 - starts[45]
