"""sample_logs/ is what its README's command generates, and small enough to ship.

The simulator's doubles come from numpy/libm, whose last bits differ between machines and library
builds (and pymap3d's iterative geodesy amplifies them to ~1e-9 of a value), so regenerated logs
are compared decoded, not byte for byte: the same files, headers, sensor lists, record counts and
integer values exactly, and every float within REL_TOL of the largest magnitude in its column (a
position column of kilometres to a micrometre, latitude to 4 mm); any real change to the simulator
moves values by far more.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from gliderlog.cli import main
from gliderlog.ingest.slocum_header import parse_ascii_header

SAMPLE = Path(__file__).resolve().parents[1] / "sample_logs"
REL_TOL = 1e-9
TIME_TOL_NS = 1_000  # m_present_time is a double: one ULP at 1.7e9 s is 238 ns


def _regenerate(out: Path) -> None:
    command = next(l.strip() for l in (SAMPLE / "README.md").read_text().splitlines() if l.strip().startswith("gliderlog simulate"))
    args = command.split()[1:]
    args[args.index("--out") + 1] = str(out)
    assert main([*args, "--quiet"]) == 0


def _decoded(logs: Path, out: Path) -> dict[str, pq.ParquetFile]:
    assert main(["ingest", str(logs / "dbd"), "--out", str(out), "--quiet"]) == 0
    return {p.name: pq.ParquetFile(p) for p in out.glob("*/raw/*.parquet")}


def _assert_close(name: str, column: str, got: np.ndarray, want: np.ndarray) -> None:
    assert got.dtype == want.dtype, (name, column)
    if np.issubdtype(want.dtype, np.floating):
        finite = np.abs(want[np.isfinite(want)])
        scale = float(finite.max()) if len(finite) else 0.0
        np.testing.assert_allclose(got, want, rtol=0, atol=REL_TOL * scale, equal_nan=True, err_msg=f"{name}:{column}")
    else:
        np.testing.assert_array_equal(got, want, err_msg=f"{name}:{column}")


def test_sample_logs_regenerate_from_their_command(tmp_path):
    _regenerate(tmp_path / "logs")
    committed = sorted(p.relative_to(SAMPLE) for p in SAMPLE.rglob("*") if p.is_file() and p.suffix in {".dbd", ".ebd", ".cac"})
    regenerated = sorted(p.relative_to(tmp_path / "logs") for p in (tmp_path / "logs").rglob("*")
                         if p.is_file() and p.suffix in {".dbd", ".ebd", ".cac"})
    assert regenerated == committed and len(committed) >= 10
    for rel in committed:
        if rel.suffix == ".cac":  # sensor lists are text: exact
            assert (tmp_path / "logs" / rel).read_bytes() == (SAMPLE / rel).read_bytes(), rel
        else:
            header = [parse_ascii_header((root / rel).read_bytes()[:4096])[0] for root in (tmp_path / "logs", SAMPLE)]
            assert header[0] == header[1], rel

    want, got = _decoded(SAMPLE, tmp_path / "want"), _decoded(tmp_path / "logs", tmp_path / "got")
    assert sorted(got) == sorted(want) and len(want) == sum(1 for r in committed if r.suffix != ".cac")
    for name, source in want.items():
        a, b = got[name].read(), source.read()
        assert a.schema.names == b.schema.names, name
        assert a.num_rows == b.num_rows, name
        assert a.schema.metadata[b"gliderlog.sensors"] == b.schema.metadata[b"gliderlog.sensors"], name
        for column in b.schema.names:
            if column == "time":
                dt = a.column(column).cast("int64").to_numpy() - b.column(column).cast("int64").to_numpy()
                assert np.abs(dt).max() <= TIME_TOL_NS, name
                continue
            _assert_close(name, column, a.column(column).to_numpy(), b.column(column).to_numpy())

    for name in ("truth.parquet", "truth_currents.parquet"):
        a, b = pd.read_parquet(tmp_path / "logs" / name), pd.read_parquet(SAMPLE / name)
        assert list(a.columns) == list(b.columns) and len(a) == len(b), name
        for column in b.columns:
            if column in ("time", "t_start", "t_end"):
                dt = a[column].astype("int64").to_numpy() - b[column].astype("int64").to_numpy()
                assert np.abs(dt).max() <= TIME_TOL_NS, (name, column)
            else:
                _assert_close(name, column, a[column].to_numpy(), b[column].to_numpy())


def test_sample_logs_stay_small():
    assert sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file()) < 3_000_000
