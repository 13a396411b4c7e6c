"""LZ4 sensor-list caches (`<crc>.ccc`) decode their logs exactly as the plain `<crc>.cac` does.

README, Formats: "Sensor-list caches (`<crc>.cac`, or LZ4 `.ccc`) are looked for in every
`--cache-dir`...". The real files below are logs whose sensor list is factored into a cache that
their source repository ships both as .cac and as .ccc; each log is ingested once with only the
.ccc caches on hand and once with only the .cac ones, and every raw table must be the same.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import lz4.block
import pandas as pd
import pyarrow.parquet as pq
import pytest

from gliderlog.cli import main

REPO = Path(__file__).resolve().parents[1]

# (folder in real_logs, logs, the caches they need): mousebrains__dbd2netcdf-python's osu684
# flight .dbd/.dcd and science .scd, smerckel__dbdreader's 01600001 pair
REAL_SETS = {
    "osu684": ("mousebrains__dbd2netcdf-python", ["01330001.dbd", "01330001.dcd", "01330001.scd"], ["e699db92", "8d3aed90"]),
    "dbdreader": ("smerckel__dbdreader", ["01600001.dcd", "01600001.ecd"], ["06a36d4e", "daad1b20"]),
}


def _ingest(logs: list[Path], caches: list[Path], work: Path) -> dict[str, pq.ParquetFile]:
    """Ingest copies of `logs` with only `caches` in the --cache-dir: {raw table name: table}."""
    inbox, cache, out = work / "logs", work / "cache", work / "out"
    inbox.mkdir(parents=True), cache.mkdir()
    for p in logs:
        shutil.copy(p, inbox)
    for c in caches:
        shutil.copy(c, cache)
    status = main(["ingest", str(inbox), "--out", str(out), "--cache-dir", str(cache), "--quiet"])
    assert status == 0, f"ingest with caches {[c.name for c in caches]} exited {status}"
    return {p.name: pq.read_table(p) for p in sorted(out.glob("*/raw/*.parquet"))}


def _sensor_list(table) -> list:
    return json.loads(table.schema.metadata[b"gliderlog.sensors"])


def _assert_same_decoding(with_ccc: dict, with_cac: dict) -> None:
    assert sorted(with_ccc) == sorted(with_cac)
    for name in with_cac:
        a, b = with_ccc[name], with_cac[name]
        assert a.schema == b.schema, name
        # every value, NaN (not updated) where the other has NaN
        pd.testing.assert_frame_equal(a.to_pandas(), b.to_pandas(), obj=f"{name} decoded with the .ccc vs the .cac")
        assert _sensor_list(a) == _sensor_list(b), name


@pytest.mark.parametrize("which", sorted(REAL_SETS))
def test_real_ccc_caches_decode_like_their_cac(real_logs, tmp_path, which):
    folder, names, crcs = REAL_SETS[which]
    logs = [real_logs / folder / n for n in names]
    ccc = [real_logs / folder / "cache" / f"{c}.ccc" for c in crcs]
    cac = [real_logs / folder / "cache" / f"{c}.cac" for c in crcs]
    assert all(p.is_file() for p in logs + ccc + cac)
    assert all(a.read_bytes() != b.read_bytes() for a, b in zip(ccc, cac))  # the .ccc really is compressed
    with_ccc = _ingest(logs, ccc, tmp_path / "ccc")
    with_cac = _ingest(logs, cac, tmp_path / "cac")
    assert len(with_cac) == len(logs)
    _assert_same_decoding(with_ccc, with_cac)


def _slocum_lz4(data: bytes, block: int = 128) -> bytes:
    """Slocum's LZ4 framing: each block of at most `block` bytes compressed on its own (no size
    prefix), preceded by its compressed length as 2 bytes big-endian."""
    out = bytearray()
    for at in range(0, len(data), block):
        c = lz4.block.compress(data[at:at + block], store_size=False)
        out += len(c).to_bytes(2, "big") + c
    return bytes(out)


def test_a_ccc_made_from_the_sample_cac_decodes_like_it(tmp_path):
    """The bundled sample's caches compressed as Slocum does (several blocks each), named in upper case."""
    logs = sorted((REPO / "sample_logs" / "dbd").glob("*-0-0.*"))
    cac = sorted((REPO / "sample_logs" / "cache").glob("*.cac"))
    made = tmp_path / "made"
    made.mkdir()
    ccc = []
    for c in cac:
        data = c.read_bytes()
        assert len(data) > 128, c.name  # so that the framing has more than one block
        p = made / f"{c.stem.upper()}.CCC"
        p.write_bytes(_slocum_lz4(data))
        ccc.append(p)
    _assert_same_decoding(_ingest(logs, ccc, tmp_path / "ccc"), _ingest(logs, cac, tmp_path / "cac"))
