"""Tracking stores that fail while they are used (gearml.tracking.store, gearml.train): a store copied with
``cp -r``, a store locked by a writer, an unreachable or silent tracking server, Ctrl-C (a real SIGINT
to the process group) and a full disk while a run is logged: one line, exit 130 / 1, no run left
RUNNING."""

from __future__ import annotations

import errno
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from factories import example_dataset

from gearml.errors import StoreError
from gearml.tracking import store as store_module
from gearml.tracking.store import check_store, open_store

EXPERIMENT = """
[experiment]
name = "gearml-faults"
seed = 0

[dataset]
name = "example"

[features]
set = "paper"

[evaluation]
schemes = ["grouped_cv", "leave_one_load_out"]
cv_folds = 3

[[models]]
name = "lda"
"""


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("faults")
    example_dataset(root / "datasets")
    (root / "experiments").mkdir()
    (root / "experiments" / "faults.toml").write_text(EXPERIMENT)
    return root


def _train_argv(root: Path, db: Path, *more: str) -> list[str]:
    return [
        "--config", str(root / "experiments" / "faults.toml"), "--datasets-dir", str(root / "datasets"),
        "--tracking-uri", f"sqlite:///{db}", "--workers", "1", "--no-progress", *more,
    ]  # fmt: skip


def _train(capsys, root, db, *more):
    from gearml.commands.train import main

    rc = main(_train_argv(root, db, *more))
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _runs(db: Path) -> list[tuple[str, str]]:
    connection = sqlite3.connect(db)
    try:
        return connection.execute("SELECT name, status FROM runs ORDER BY start_time").fetchall()
    finally:
        connection.close()


def test_a_copied_store_is_refused_before_it_writes_into_the_original(project, tmp_path, capsys):
    original = tmp_path / "mlruns"
    rc, _, err = _train(capsys, project, original / "mlflow.db")
    assert rc == 0, err
    copy = tmp_path / "copy"
    shutil.copytree(original, copy)
    before = sorted(p.name for p in (original / "artifacts").rglob("*"))
    rc, out, err = _train(capsys, project, copy / "mlflow.db")
    assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1
    assert "experiment 'gearml-faults' keeps its artifacts in" in err and "outside the store's folder" in err
    assert "a store copied with cp -r" in err
    assert sorted(p.name for p in (original / "artifacts").rglob("*")) == before  # nothing written there
    assert len(_runs(copy / "mlflow.db")) == 1  # nor a run added to the copy


def test_a_locked_store_is_called_locked_within_the_timeout(tmp_path, monkeypatch):
    from gearml.tracking.store import ensure_store

    db = tmp_path / "mlflow.db"
    ensure_store(f"sqlite:///{db}")
    monkeypatch.setattr(store_module, "LOCK_TIMEOUT_S", 0.5)
    writer = sqlite3.connect(db, isolation_level=None)
    writer.execute("BEGIN EXCLUSIVE")  # a writer holding the database
    try:
        for check in (check_store, open_store):
            start = time.perf_counter()
            with pytest.raises(StoreError, match=r"is locked by another process writing to it .* for 0.5 s"):
                check(f"sqlite:///{db}")
            assert time.perf_counter() - start < 5
    finally:
        writer.execute("ROLLBACK")
        writer.close()
    check_store(f"sqlite:///{db}")  # free again


def test_an_unreachable_tracking_server_is_named_within_seconds(monkeypatch):
    retries = os.environ.get("MLFLOW_HTTP_REQUEST_MAX_RETRIES")
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    port = closed.getsockname()[1]
    closed.close()  # nothing listens there
    start = time.perf_counter()
    with pytest.raises(StoreError, match=rf"cannot reach the tracking server http://127.0.0.1:{port} within"):
        check_store(f"http://127.0.0.1:{port}")
    with pytest.raises(StoreError, match="cannot reach the tracking server"):
        open_store(f"http://127.0.0.1:{port}")
    assert time.perf_counter() - start < 5
    silent = socket.socket()  # accepts connections, never answers
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    monkeypatch.setattr(store_module, "SERVER_TIMEOUT_S", 1.0)
    try:
        start = time.perf_counter()
        with pytest.raises(StoreError, match="cannot be opened"):
            check_store(f"http://127.0.0.1:{silent.getsockname()[1]}")
        assert time.perf_counter() - start < 10  # one request of 1 s, no retries (MLflow's: minutes)
    finally:
        silent.close()
    assert os.environ.get("MLFLOW_HTTP_REQUEST_MAX_RETRIES") == retries  # only the probe went without


DRIVER = """
import sys, threading, time
from pathlib import Path
import mlflow

marker = Path(sys.argv[1])
original = mlflow.log_input

def slow_log_input(*args, **kwargs):  # the run is logging: say so, then take a while
    marker.write_text("logging")
    time.sleep(30)
    return original(*args, **kwargs)

mlflow.log_input = slow_log_input
from gearml.cli import exit_process
from gearml.commands.train import main
exit_process(main(sys.argv[2:]))
"""


def test_ctrl_c_while_a_run_is_logged_is_one_line_exit_130_and_the_run_killed(project, tmp_path):
    db = tmp_path / "mlruns" / "mlflow.db"
    marker = tmp_path / "logging"
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    process = subprocess.Popen(
        [sys.executable, str(driver), str(marker), *_train_argv(project, db)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=tmp_path,
    )
    deadline = time.monotonic() + 120
    while not marker.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert marker.exists(), process.communicate()[1]
    os.killpg(process.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert err.strip().splitlines() == ["python -m gearml.train: interrupted"] or err.strip().endswith(
        "gearml train: interrupted"
    ), err
    assert "Traceback" not in err
    assert _runs(db) == [("lda", "KILLED")]


def test_a_full_disk_while_a_run_is_logged_is_one_line_and_the_run_failed(
    project, tmp_path, capsys, monkeypatch
):
    import mlflow

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(mlflow, "log_figure", full)
    db = tmp_path / "mlruns" / "mlflow.db"
    rc, out, err = _train(capsys, project, db)
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert f"tracking store sqlite:///{db}: no space left on the device (No space left on device)" in err
    assert "marked FAILED" in err and "Traceback" not in err
    assert _runs(db) == [("lda", "FAILED")]


def test_a_store_error_while_logging_is_one_line(project, tmp_path, capsys, monkeypatch):
    """MLflow's error over a database that fails (here: locked) while a run is logged."""
    import mlflow
    from mlflow.exceptions import MlflowException

    def failing(*args, **kwargs):
        raise MlflowException("(sqlite3.OperationalError) database is locked") from sqlite3.OperationalError(
            "database is locked"
        )

    monkeypatch.setattr(mlflow, "log_metrics", failing)
    rc, _, err = _train(capsys, project, tmp_path / "mlruns" / "mlflow.db")
    assert rc == 1 and "the database stayed locked by another process while logging" in err, err


def test_a_database_uri_without_its_driver_is_one_line_without_the_password(monkeypatch):
    """postgresql:// with psycopg missing was MLflow's ModuleNotFoundError traceback; the URI's password
    is not echoed."""
    import importlib.util

    from gearml.tracking.store import resolve_tracking_uri

    if importlib.util.find_spec("psycopg2") or importlib.util.find_spec("psycopg"):
        pytest.skip("a PostgreSQL driver is installed here")
    uri = "postgresql://user:hunter2@127.0.0.1:9/db"
    with pytest.raises(
        StoreError, match=r"postgresql://\.\.\.: its database driver \(psycopg2?\) is not"
    ) as e:
        resolve_tracking_uri(uri)
    assert "hunter2" not in str(e.value)
    from gearml.commands.predict import main

    assert main(["rec.csv", "--fs-hz", "1024", "--tracking-uri", uri]) == 1
    assert resolve_tracking_uri("sqlite:///x/mlflow.db") == "sqlite:///x/mlflow.db"  # others untouched
