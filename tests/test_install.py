"""A wheel installed outside the checkout runs every command: the package carries its own
pipelines/ and schemas/ (DESIGN.md, "Packaging and trust")."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pyarrow.parquet as pq
import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(cmd: list, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    done = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"{cmd} exited {done.returncode}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", out, REPO], cwd=out, env=dict(os.environ))
    (found,) = out.glob("gliderlog-*.whl")
    return found


def test_wheel_carries_every_module_and_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    modules = {p.relative_to(REPO).as_posix() for p in (REPO / "gliderlog").rglob("*.py")}
    assert modules - names == set(), "modules missing from the wheel (add their package to pyproject)"
    for folder, package in (("pipelines", "gliderlog/_pipelines"), ("schemas", "gliderlog/_schemas")):
        data = {p.relative_to(REPO / folder).as_posix() for p in (REPO / folder).rglob("*")
                if p.is_file() and p.suffix in {".toml", ".json", ".proto"}}
        assert data and {f"{package}/{d}" for d in data} <= names, folder


def test_wheel_in_a_fresh_venv_processes_views_and_watches_from_another_folder(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", venv], check=True)
    env = {k: v for k, v in os.environ.items() if k not in {"PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME"}}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    _run([venv / "bin" / "python", "-m", "pip", "install", "--quiet", wheel], cwd=tmp_path, env=env)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run([venv / "bin" / "python", "-c", "import gliderlog, sys; print(gliderlog.__file__)"], cwd=elsewhere, env=env)
    assert Path(where.stdout.strip()).is_relative_to(venv), where.stdout  # not the checkout

    gliderlog = venv / "bin" / "gliderlog"
    _run([gliderlog, "process", REPO / "sample_logs", "--out", "out", "--quiet"], cwd=elsewhere, env=env)
    (deployment,) = (elsewhere / "out").glob("sim_unit_01-*")
    for table in ("fixes", "trajectory", "currents"):
        assert pq.read_metadata(deployment / "navigation" / f"{table}.parquet").num_rows > 0, table
    assert (deployment / "replay" / f"{deployment.name}.mcap").stat().st_size > 0

    # the CSV mappings come from the installed pipelines/mappings too
    _run([gliderlog, "simulate", "--out", "sim", "--days", "0.2", "--format", "csv", "--quiet"], cwd=elsewhere, env=env)
    _run([gliderlog, "ingest", "sim/csv", "--out", "csv_out", "--quiet"], cwd=elsewhere, env=env)
    assert list((elsewhere / "csv_out").glob("*/raw/*.csv.parquet"))

    _run([gliderlog, "view", deployment, "--save", "mission.rrd"], cwd=elsewhere, env=env)
    assert (elsewhere / "mission.rrd").stat().st_size > 0

    _run([gliderlog, "watch", REPO / "sample_logs", "--out", "watched", "--once", "--settle", "0", "--quiet"],
         cwd=elsewhere, env=env)
    (watched,) = (elsewhere / "watched").glob("sim_unit_01-*")
    assert watched.name == deployment.name
    assert pq.read_table(watched / "navigation" / "currents.parquet").equals(pq.read_table(deployment / "navigation" / "currents.parquet"))


@pytest.mark.parametrize("args", [
    ["watch", ".", "--out", "o", "--once", "--interval", "nan"],  # had polled without pause
    ["watch", ".", "--out", "o", "--once", "--interval", "inf"],  # had crashed the loop (OverflowError)
    ["watch", ".", "--out", "o", "--once", "--settle", "nan"],
    ["simulate", "--out", "o", "--days", "nan"],  # had filled the memory
    ["simulate", "--out", "o", "--days", "0"],  # had been a traceback
    ["simulate", "--out", "o", "--extra-sensors", "-5"],
    ["simulate", "--out", "o", "--seed", "-1"],  # had been numpy's traceback
    ["simulate", "--out", "o", "--gps-interval", "1e-9"],  # had tried to allocate 4.3 TiB
    ["simulate", "--out", "o", "--surface-minutes", "5,inf"],  # had been a MemoryError
    ["plan", "--currents", "f.toml", "--from", "0,0", "--to", "0,1", "--speed", "0.3", "--out", "o", "--uncertainty-m", "inf"],
    ["plan", "--currents", "f.toml", "--from", "0,0", "--to", "0,1", "--speed", "0.3", "--out", "o", "--wpt-dist", "-5"],
    ["scan-plan", "p.csv", "--out", "o", "--threshold", "0.1", "--threshold-m", "500"],  # one or the other
    ["process", ".", "--out", "o", "--workers", "0"],
    ["ingest", ".", "--out", "o", "--workers", "-2"],
])
def test_numbers_a_command_cannot_use_are_usage_errors(tmp_path, monkeypatch, capsys, args):
    """NaN, infinities and out-of-range counts are refused by the parser (exit 2, naming the
    option) before anything runs."""
    from gliderlog.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {[a for a in args if a.startswith('--') and a not in ('--out', '--once')][-1]}" in err, err
    assert not (tmp_path / "o").exists()


def test_the_version_is_asked_as_usual(capsys):
    from gliderlog import __version__
    from gliderlog.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"gliderlog {__version__}"
