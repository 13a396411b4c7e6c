"""`--executor dask`: the same outputs as the local executor on a real distributed.LocalCluster
(processes, 2 workers), through worker deaths, with rejects reported as locally (issue 13)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from distributed import LocalCluster

from gliderlog.cli import main
from tests.outputs_check import assert_same_outputs

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        yield c


@pytest.fixture(scope="module")
def mission(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mission")
    assert main(["simulate", "--out", str(out), "--days", "1", "--format", "dbd", "--compress", "--quiet"]) == 0
    return out


def test_dask_writes_what_local_writes_for_every_real_deployment_and_a_simulated_mission(real_logs, mission, cluster, tmp_path):
    inputs = [str(real_logs), str(mission)]
    local, dask = tmp_path / "local", tmp_path / "dask"
    status = main(["process", *inputs, "--out", str(local), "--quiet"])
    assert status == 1  # two real files are damaged beyond reading: rejected, the rest processed
    assert main(["process", *inputs, "--out", str(dask), "--executor", "dask", "--scheduler", cluster.scheduler_address,
                 "--quiet"]) == status
    names = {d.name for d in dask.iterdir() if d.is_dir() and not d.name.startswith(".")}
    assert len(names) == 11 and any(n.startswith("sim_unit_01-") for n in names)  # ten real deployments + one
    assert_same_outputs(dask, local)


def test_without_a_scheduler_dask_starts_a_local_cluster_and_reads_the_environment(mission, tmp_path, monkeypatch, cluster, capsys):
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main(["process", str(mission), "--out", str(local), "--quiet"]) == 0
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster.scheduler_address)
    assert main(["process", str(mission), "--out", str(dask), "--executor", "dask", "--workers", "2"]) == 0
    assert cluster.scheduler_address in capsys.readouterr().err  # where the work went, and the dashboard
    assert_same_outputs(dask, local)


def test_workers_in_another_folder_are_given_absolute_paths(mission, tmp_path, monkeypatch):
    """`process mission --out out --cache-dir ...` typed with relative paths, on workers started
    in another folder (a `dask worker` of a unit file, another machine): the outputs are the local
    run's. The paths went out as typed: every log an internal error, exit 5, and into an --out of
    a good earlier run its raw tables removed and its trajectory rewritten empty."""
    import shutil

    monkeypatch.chdir(tmp_path)
    rel = os.path.relpath(mission, tmp_path)
    local = tmp_path / "local"
    assert main(["process", rel, "--out", "local", "--cache-dir", os.path.join(rel, "cache"), "--quiet"]) == 0
    shutil.copytree(local, tmp_path / "out")  # the good earlier run
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c, \
            c.get_client() as client:
        client.run(os.chdir, str(elsewhere))
        assert set(client.run(os.getcwd).values()) == {str(elsewhere)}
        assert main(["process", rel, "--out", "out", "--cache-dir", os.path.join(rel, "cache"),
                     "--executor", "dask", "--scheduler", c.scheduler_address, "--quiet"]) == 0
        assert_same_outputs(tmp_path / "out", local)
        # export too (its deployment had gone as typed: "no CTD records", exit 1)
        [dep] = [d.name for d in (tmp_path / "out").iterdir() if d.is_dir() and not d.name.startswith(".")]
        assert main(["export", os.path.join("out", dep), "--format", "ngdac", "--metadata",
                     str(REPO / "pipelines" / "metadata.example.toml"), "--executor", "dask",
                     "--scheduler", c.scheduler_address, "--quiet"]) == 0
        assert list((tmp_path / "out" / dep / "export" / "ngdac").glob("*.nc"))


def test_a_worker_killed_mid_run_leaves_the_same_outputs(mission, tmp_path):
    """SIGKILL one worker process while units run: Dask re-runs what it held, outputs are whole."""
    local = tmp_path / "local"
    assert main(["process", str(mission), "--out", str(local), "--quiet"]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        out = tmp_path / "dask"
        run = subprocess.Popen([sys.executable, "-m", "gliderlog", "process", str(mission), "--out", str(out),
                                "--executor", "dask", "--scheduler", c.scheduler_address, "--quiet"],
                               stderr=subprocess.PIPE, text=True)
        killed = []

        def kill_one_when_busy():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and run.poll() is None:
                busy = [w for w, tasks in c.scheduler.workers.items() if c.scheduler.workers[w].processing]
                if busy:
                    pid = c.scheduler.workers[busy[0]].pid
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
                time.sleep(0.02)

        killer = threading.Thread(target=kill_one_when_busy)
        killer.start()
        _, err = run.communicate(timeout=600)
        killer.join()
        assert killed, "no worker was busy to be killed"
        assert run.returncode == 0, err
    assert_same_outputs(out, local)


def test_a_scheduler_lost_mid_run_is_its_own_exit_status_and_a_rerun_completes(mission, tmp_path):
    """The scheduler stops while units run: one line saying so and how far the run got, exit 6
    (it was exit 5 with Dask's traceback, "a bug of ours"); what finished is whole, and the same
    command run again (here locally) brings the outputs to a clean run's."""
    local = tmp_path / "local"
    assert main(["process", str(mission), "--out", str(local), "--quiet"]) == 0
    out = tmp_path / "dask"
    c = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        run = subprocess.Popen([sys.executable, "-m", "gliderlog", "process", str(mission), "--out", str(out),
                                "--executor", "dask", "--scheduler", c.scheduler_address, "--quiet"],
                               stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and run.poll() is None and \
                not any(w.processing for w in c.scheduler.workers.values()):
            time.sleep(0.02)
        assert run.poll() is None, "the run ended before the scheduler could be stopped"
    finally:
        c.close()
    _, err = run.communicate(timeout=300)
    assert run.returncode == 6, err
    assert "lost the Dask scheduler at " in err and "run the command again to finish" in err
    assert "Traceback" not in err and "internal error" not in err
    assert main(["process", str(mission), "--out", str(out), "--quiet"]) == 0
    assert_same_outputs(out, local)


def test_bad_input_is_a_reject_with_dask_exactly_as_locally(real_logs, cluster, tmp_path):
    damaged = [real_logs / "smerckel__dbdreader" / "02450137.tcd", real_logs / "mousebrains__dbd2netcdf-python" / "01330005.tcd"]
    good = real_logs / "SECOORA__GUTILS"
    local, dask = tmp_path / "local", tmp_path / "dask"
    args = [str(good), *map(str, damaged)]
    assert main(["process", *args, "--out", str(local), "--quiet"]) == 1
    assert main(["process", *args, "--out", str(dask), "--executor", "dask", "--scheduler", cluster.scheduler_address,
                 "--quiet"]) == 1
    assert_same_outputs(dask, local)


def test_export_on_dask_writes_the_files_local_writes(cluster, tmp_path):
    """`export --executor dask`: one unit per deployment, the same files with the same values."""
    import xarray as xr

    out = tmp_path / "out"
    assert main(["process", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    (deployment,) = [d for d in out.iterdir() if d.is_dir() and not d.name.startswith(".")]
    copy = tmp_path / "copy" / deployment.name
    import shutil
    shutil.copytree(deployment, copy)
    example = REPO / "pipelines" / "metadata.example.toml"
    assert main(["export", str(deployment), "--format", "ngdac,og1", "--metadata", str(example), "--quiet"]) == 0
    assert main(["export", str(copy), "--format", "ngdac,og1", "--metadata", str(example), "--quiet",
                 "--executor", "dask", "--scheduler", cluster.scheduler_address]) == 0
    local = sorted(p.relative_to(deployment) for p in (deployment / "export").rglob("*.nc"))
    assert local and sorted(p.relative_to(copy) for p in (copy / "export").rglob("*.nc")) == local
    for rel in local:
        with xr.open_dataset(deployment / rel) as a, xr.open_dataset(copy / rel) as b:
            xr.testing.assert_identical(a.drop_attrs(deep=False) if hasattr(a, "drop_attrs") else a,
                                        b.drop_attrs(deep=False) if hasattr(b, "drop_attrs") else b)


def _double_or_die(x: int) -> int:
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)  # as a decoder crashing in C++ on a damaged file would
    return 2 * x


@pytest.mark.parametrize("workers", [1, 2])
def test_a_unit_that_kills_its_process_is_handed_to_on_crash_and_the_rest_go_on(workers):
    from gliderlog.executors.local import LocalExecutor

    with LocalExecutor(workers) as run:
        got = sorted(run.map_unordered(_double_or_die, [(x,) for x in range(8)],
                                       on_crash=lambda task, why: ("crashed", task[0])), key=str)
    assert got == sorted([2 * x for x in range(8) if x != 3] + [("crashed", 3)], key=str)


_CRASH_ON: list[Path] = []  # set by the test before the pool forks


def _decoder_that_dies_on_one_file(ident, *rest):
    from gliderlog.ingest.run import FileResult  # noqa: F401 (the real decoder below returns one)
    from gliderlog.ingest import run as ingest_run

    if ident.path in _CRASH_ON:
        os.kill(os.getpid(), signal.SIGKILL)
    return ingest_run.__dict__["_real_ingest_one"](ident, *rest)


def test_a_decoder_crash_is_a_reject_naming_the_file(tmp_path, monkeypatch):
    """Through the real decode path: one file's decoder dies (as xarray-dbd's C++ parser may on a
    damaged file), that file is rejected with the reason, the others are decoded and placed."""
    from gliderlog.ingest import run as ingest_run

    target = sorted((REPO / "sample_logs" / "dbd").glob("*.dbd"))[2]
    monkeypatch.setattr(ingest_run, "_real_ingest_one", ingest_run.ingest_one, raising=False)
    monkeypatch.setattr(ingest_run, "ingest_one", _decoder_that_dies_on_one_file)
    monkeypatch.setattr(sys.modules[__name__], "_CRASH_ON", [target])
    out = tmp_path / "out"
    result = ingest_run.logs_to_raw_parquet([REPO / "sample_logs"], out, workers=2, quiet=True)
    (reject,) = result.rejects
    assert reject.path == target and "the decoder crashed on it" in reject.reason and not reject.traceback
    assert len(list(out.glob("*/raw/*.parquet"))) == len(list((REPO / "sample_logs" / "dbd").iterdir())) - 1


def test_an_internal_error_keeps_the_log_s_earlier_table(tmp_path, monkeypatch):
    """A log a run fails on through a bug of ours (exit 5) says nothing of the log: the table an
    earlier run made of it stays in raw/ (a rejected log's goes). It had been removed, with the
    earlier run's navigation remade without it."""
    from gliderlog.ingest import run as ingest_run
    from gliderlog.ingest.registry import ADAPTERS

    out = tmp_path / "out"
    assert main(["ingest", str(REPO / "sample_logs"), "--out", str(out), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.glob("*/raw/*.parquet")}
    target = sorted((REPO / "sample_logs" / "dbd").glob("*.dbd"))[2]
    real = ADAPTERS["binary"].read

    def broken(ident, ctx):
        if ident.path.name == target.name:
            raise RuntimeError("a bug")
        return real(ident, ctx)

    monkeypatch.setattr(ADAPTERS["binary"], "read", broken)
    result = ingest_run.logs_to_raw_parquet([REPO / "sample_logs"], out, workers=1, quiet=True)
    (reject,) = result.rejects
    assert reject.traceback and "internal error" in reject.reason
    assert {p.name: p.read_bytes() for p in out.glob("*/raw/*.parquet")} == before


def test_where_the_work_cannot_go_is_a_usage_error_naming_it(tmp_path, monkeypatch, capsys):
    """A scheduler address that is none, or one with no worker (which had held the run, and the
    folder's lock, for ever), --scheduler on a local run, an --out that cannot hold outputs: exit 2
    with a line naming it; they had been tracebacks with exit 1, the status of a rejected input."""
    from gliderlog.executors import dask as gl_dask

    logs = str(REPO / "sample_logs")
    assert main(["process", logs, "--out", str(tmp_path / "o"), "--executor", "dask", "--scheduler", "notanaddress"]) == 2
    assert "cannot reach the Dask scheduler at 'notanaddress'" in capsys.readouterr().err
    monkeypatch.setattr(gl_dask, "WORKERS_S", 2.0)
    with LocalCluster(n_workers=0, processes=True, dashboard_address=":0") as empty:
        assert main(["process", logs, "--out", str(tmp_path / "o"), "--executor", "dask",
                     "--scheduler", empty.scheduler_address, "--quiet"]) == 2
        assert f"no worker joined the Dask scheduler at {empty.scheduler_address}" in capsys.readouterr().err
    assert main(["process", logs, "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "is for --executor dask" in capsys.readouterr().err
    (tmp_path / "a file").write_text("")
    assert main(["watch", logs, "--out", str(tmp_path / "a file"), "--once", "--quiet"]) == 2
    assert "cannot hold the outputs: Not a directory" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").glob("*/raw"))


def test_an_error_no_command_names_is_exit_5_with_its_traceback(tmp_path, monkeypatch, capsys):
    """Anything a command does not catch is a bug of ours: exit 5 (INTERNAL_ERROR, which
    monitoring watches for), with the traceback; it was Python's 1, a rejected input's status."""
    import gliderlog.pipeline as pipeline

    def boom(*a, **k):
        raise RuntimeError("a bug")

    monkeypatch.setattr(pipeline, "build_catalog", boom)
    assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "o"), "--quiet"]) == 5
    err = capsys.readouterr().err
    assert "RuntimeError: a bug" in err and "internal error" in err


def test_the_dask_client_s_log_keeps_each_exception_on_one_line(caplog):
    """Its log of a lost scheduler came with a traceback before the command's own line; with the
    traceback gone, each record still says what was raised (a message of none is its type)."""
    import logging

    from gliderlog.executors.dask import _OneLine

    log = logging.getLogger("distributed.client")
    one = _OneLine()
    log.addFilter(one)
    try:
        with caplog.at_level(logging.ERROR, logger="distributed.client"):
            for exc, args in ((ValueError("boom"), ("Error in callback %s of %s:", "cb", "<Future>")),
                              (RuntimeError(), (None,))):
                try:
                    raise exc
                except Exception as e:  # noqa: BLE001
                    log.exception(*((e,) if args == (None,) else args))
    finally:
        log.removeFilter(one)
    assert [r.getMessage() for r in caplog.records] == ["Error in callback cb of <Future>: (ValueError: boom)",
                                                       "RuntimeError"]
    assert all(r.exc_info is None for r in caplog.records)


def _server(reply: bytes | None):
    """A TCP port that accepts and then says `reply` (None: nothing, ever): the dashboard's port
    typed for the scheduler's, or another service there."""
    import socket

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            held.append(conn)
            if reply is not None:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return srv, f"tcp://127.0.0.1:{srv.getsockname()[1]}"


@pytest.mark.parametrize("reply", [None, b"SSH-2.0-OpenSSH_9.6\r\n" * 64])
def test_a_scheduler_address_where_no_scheduler_answers_is_a_usage_error_in_bounded_time(reply, tmp_path, monkeypatch,
                                                                                            capsys):
    """A port that accepts but never answers (the dashboard's 8787 typed for 8786) held `process`
    and every cron pass of `watch` for ever (Dask bounds the connect, not its handshake); one where
    another service answers was exit 5 after a 3 EiB allocation. Both: exit 2 naming the address."""
    from gliderlog.executors import dask as gl_dask

    monkeypatch.setattr(gl_dask, "CONNECT_S", 2.0)
    srv, address = _server(reply)
    try:
        started = time.monotonic()
        assert main(["process", str(REPO / "sample_logs"), "--out", str(tmp_path / "o"), "--executor", "dask",
                     "--scheduler", address, "--quiet"]) == 2
        assert time.monotonic() - started < 30
        assert f"cannot reach the Dask scheduler at {address!r}" in capsys.readouterr().err
    finally:
        srv.close()


def _dies_on_dask_workers(x: int) -> int:
    """Kills the Dask worker running it (as a worker's memory limit or its machine would) for x = 1,
    and any process for x = 2 (as a decoder crashing on a damaged file would)."""
    from distributed import get_worker

    try:
        get_worker()
        on_worker = True
    except ValueError:
        on_worker = False
    if x == 2 or (x == 1 and on_worker):
        os.kill(os.getpid(), signal.SIGKILL)
    return 10 * x


def test_a_unit_whose_dask_workers_die_is_confirmed_alone_before_it_counts_as_a_crash(monkeypatch):
    """Dask gives up on a unit whose workers die (KilledWorker) whatever killed them: a memory limit
    made good logs "damaged beyond reading", rejected for good (watch never reads a reject again),
    and a deployment's derivation exit 5. The unit runs once more alone in a process here: its
    result if that lives, on_crash only if it dies too; without on_crash the run fails naming it."""
    import dask

    from gliderlog.executors.dask import DaskExecutor

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with DaskExecutor(workers=1, quiet=True) as run:
            got = list(run.map_unordered(_dies_on_dask_workers, [(0,), (1,), (2,), (3,)],
                                         on_crash=lambda task, why: ("crashed", task[0], why)))
            assert sorted(g for g in got if isinstance(g, int)) == [0, 10, 30], got
            [crashed] = [g for g in got if isinstance(g, tuple)]
            assert crashed[:2] == ("crashed", 2) and "so did a process of this machine" in crashed[2]
            with pytest.raises(RuntimeError, match="so did a process of this machine"):
                list(run.map_unordered(_dies_on_dask_workers, [(2,)]))


def test_dask_s_own_log_handlers_print_each_exception_on_one_line():
    """A lost scheduler is logged by more of Dask than its client (its batched stream's
    CommClosedError came with 10 lines of traceback before the command's exit-6 line): the filter
    is on the handlers of Dask's log too (the one Dask sets up prints to stderr), so whatever
    module logs, each record is one line."""
    import io
    import logging

    from gliderlog.executors.dask import _one_line_logs

    dask_log = logging.getLogger("distributed")
    printed = io.StringIO()
    handler = logging.StreamHandler(printed)
    dask_log.addHandler(handler)
    try:
        _one_line_logs()
        try:
            raise ConnectionError("Stream is closed")
        except ConnectionError:
            logging.getLogger("distributed.batched").exception("Error in batched write")
    finally:
        dask_log.removeHandler(handler)
    assert printed.getvalue() == "Error in batched write (ConnectionError: Stream is closed)\n"
