"""The tracking store (gearml.tracking.store): unusable stores give one-line StoreErrors naming the file and
what to do; prediction never creates a store; training still creates a missing one.

Issue 12 rows: a read-only tracking directory and an ``mlflow.db`` that is not a database gave
PermissionError / DatabaseError tracebacks in train and predict; predict with a new SQLite tracking URI
left an empty store behind before failing; the legacy file-store message was several lines.

The read-only tests change the permission bits. Root ignores them (it can write there, so training as
root would work): as root the tests also make ``os.access`` answer as it does for other users.
"""

from __future__ import annotations

import os
import sqlite3
import stat
from pathlib import Path

import pytest

from gearml.cli import run_command
from gearml.errors import InputError, StoreError
from gearml.tracking.store import (
    LegacyFileStoreError,
    check_not_legacy,
    ensure_store,
    open_store,
)


def _uri(db: Path) -> str:
    return f"sqlite:///{db}"


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text
    return text


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "rec.csv"
    path.write_text("a,b\n" + "\n".join(f"{i % 7},{i % 5}" for i in range(4096)) + "\n")
    return path


def test_file_that_is_not_a_database(tmp_path, recording, capsys):
    db = tmp_path / "mlruns" / "mlflow.db"
    db.parent.mkdir()
    db.write_text("these are my notes, not a database\n")
    for open_it in (ensure_store, open_store):  # train, predict
        with pytest.raises(StoreError) as info:
            open_it(_uri(db))
        text = _one_line(info.value)
        assert str(db) in text and "is not an SQLite database" in text and "MLFLOW_TRACKING_URI" in text
    assert db.read_text() == "these are my notes, not a database\n"  # untouched
    rc = run_command("predict", [str(recording), "--tracking-uri", _uri(db)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "is not an SQLite database" in err[0]


def test_sqlite_database_of_something_else(tmp_path):
    db = tmp_path / "mlflow.db"
    with sqlite3.connect(db) as connection:
        connection.execute("CREATE TABLE invoices (id INTEGER)")
    for open_it in (ensure_store, open_store):
        with pytest.raises(StoreError, match=r"SQLite database but not an MLflow tracking store .*invoices"):
            open_it(_uri(db))
    with sqlite3.connect(db) as connection:  # no MLflow table was added
        tables = {r[0] for r in connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert tables == {"invoices"}


def test_out_of_date_schema_is_one_line(tmp_path):
    import shutil

    ensure_store(_uri(tmp_path / "current.db"))
    db = tmp_path / "mlflow.db"  # a copy: MLflow checks the schema of a URI once per process
    shutil.copy(tmp_path / "current.db", db)
    with sqlite3.connect(db) as connection:
        connection.execute("UPDATE alembic_version SET version_num = 'deadbeef0000'")
    for open_it in (ensure_store, open_store):
        with pytest.raises(StoreError, match=rf"tracking store {db} cannot be opened: .*schema") as info:
            open_it(_uri(db))
        _one_line(info.value)


def _read_only(monkeypatch, folder: Path) -> None:
    """Make ``folder`` and its files read-only (permission bits; for root also ``os.access``)."""
    for path in [folder, *folder.rglob("*")]:
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    if os.geteuid() == 0:
        real_access = os.access
        root = folder.resolve()

        def access(path, mode, *args, **kwargs):
            p = Path(path).resolve()
            if mode & os.W_OK and (p == root or root in p.parents):
                return False
            return real_access(path, mode, *args, **kwargs)

        monkeypatch.setattr(os, "access", access)


@pytest.fixture
def writable_again(tmp_path):
    yield
    for path in [tmp_path, *tmp_path.rglob("*")]:
        path.chmod(path.stat().st_mode | stat.S_IWUSR)


def test_read_only_tracking_directory(tmp_path, monkeypatch, writable_again):
    existing = tmp_path / "shared" / "mlruns" / "mlflow.db"
    ensure_store(_uri(existing))
    _read_only(monkeypatch, tmp_path / "shared")
    # train: refused before any work, naming what is not writable
    with pytest.raises(StoreError) as info:
        ensure_store(_uri(existing))
    text = _one_line(info.value)
    assert str(existing) in text and "is not writable" in text and "MLFLOW_TRACKING_URI" in text
    # predict: reading a read-only store is fine
    assert open_store(_uri(existing)).uri == _uri(existing)
    # train into a new store below a read-only folder: refused, nothing created
    new = tmp_path / "shared" / "other" / "mlflow.db"
    with pytest.raises(StoreError, match=rf"the folder {tmp_path / 'shared'} is not writable"):
        ensure_store(_uri(new))
    assert not new.parent.exists()


def test_predict_never_creates_a_store(tmp_path, recording, capsys, monkeypatch):
    from gearml.tracking.loading import load_model

    db = tmp_path / "new" / "mlruns" / "mlflow.db"
    with pytest.raises(InputError, match=rf"no tracking store at {db}, train first"):
        open_store(_uri(db))
    with pytest.raises(InputError, match=rf"models:/x@champion: no tracking store at {db}, train first"):
        load_model("models:/x@champion", tracking_uri=_uri(db))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", _uri(db))  # the store from the environment
    rc = run_command("predict", [str(recording)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "no tracking store at" in err[0] and "train first" in err[0]
    assert not (tmp_path / "new").exists()
    empty = tmp_path / "empty.db"  # an empty file: MLflow would fill it with its schema
    empty.touch()
    with pytest.raises(InputError, match="no tracking store at"):
        open_store(_uri(empty))
    assert empty.stat().st_size == 0


def test_train_creates_a_missing_store_that_predict_then_opens(tmp_path):
    db = tmp_path / "a" / "b" / "mlflow.db"
    store = ensure_store(_uri(db))
    assert store.created and db.stat().st_size > 0 and store.artifact_root == db.parent / "artifacts"
    assert store.artifact_root.is_dir()
    opened = open_store(_uri(db))
    assert opened.uri == store.uri and not opened.created
    assert not ensure_store(_uri(db)).created


def test_legacy_file_store_message_is_one_line(tmp_path):
    (tmp_path / "mlruns" / "0").mkdir(parents=True)
    (tmp_path / "mlruns" / "0" / "meta.yaml").write_text("name: Default\n")
    target = _uri(tmp_path / "mlruns" / "mlflow.db")
    with pytest.raises(LegacyFileStoreError) as info:
        check_not_legacy(target)
    text = _one_line(info.value)
    command = f"mlflow migrate-filestore --source {(tmp_path / 'mlruns').resolve()} --target {target}"
    assert info.value.command == command
    assert text.endswith(f"; migrate it with: {command}")
    assert isinstance(info.value, StoreError)
    with pytest.raises(LegacyFileStoreError):
        open_store(target)
